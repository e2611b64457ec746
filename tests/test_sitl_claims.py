"""Real-stack instances are claimed across processes (:mod:`gcs_tau.sitl.stacks`): two fleets
starting at once never pick the same instance, and a stack keeps its instance while it restarts."""

from __future__ import annotations

import subprocess
import sys

from gcs_tau.sitl import stacks


def test_an_instance_claimed_by_one_process_is_refused_to_another_until_released(tmp_path, monkeypatch):
    monkeypatch.setattr(stacks, "CLAIMS_DIR", tmp_path)
    fd = stacks._claim("px4", 3)
    assert fd is not None and fd >= 0
    assert stacks._claim("px4", 3) is None  # a second fleet in this process
    probe = ("import sys; from pathlib import Path; from gcs_tau.sitl import stacks; "
             f"stacks.CLAIMS_DIR = Path({str(tmp_path)!r}); "
             "print(stacks._claim('px4', 3) is None, stacks._claim('px4', 4) is None)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True).stdout.split()
    assert out == ["True", "False"]  # another process: instance 3 taken, 4 free
    stacks._release(fd)
    again = stacks._claim("px4", 3)
    assert again is not None and again >= 0
    stacks._release(again)
