"""A short scheduler time slice for the thread that streams setpoints (Linux 6.12 and later).

Linux's fair scheduler (EEVDF) lets a task that wakes up preempt the one running only when its virtual
deadline is earlier, which it reckons from the task's time slice (about 1.4 ms by default on 2 cores): on a busy
machine a streaming loop woken for a tick waited behind the running task for up to a slice or two. A thread may ask
for a shorter slice for itself (``sched_setattr`` with ``sched_runtime``, no privilege needed, its nice value kept):
it then preempts at once when it wakes, and is preempted sooner when it runs long. Elsewhere (another system,
an older kernel) nothing changes. The request is the thread's own: nothing else in the process or the machine changes.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
from collections.abc import Iterator
from contextlib import contextmanager

SLICE = 0.0001
"""Wall s: the slice the streaming thread asks for (the kernel's least)."""
_SYSCALLS = {"x86_64": (314, 315), "aarch64": (274, 275)}
"""``sched_setattr`` and ``sched_getattr`` by machine."""


class _SchedAttr(ctypes.Structure):
    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32), ("sched_flags", ctypes.c_uint64),
                ("sched_nice", ctypes.c_int32), ("sched_priority", ctypes.c_uint32), ("sched_runtime", ctypes.c_uint64),
                ("sched_deadline", ctypes.c_uint64), ("sched_period", ctypes.c_uint64)]


def _current() -> tuple[ctypes.CDLL, int, _SchedAttr] | None:
    """libc, the number of ``sched_setattr`` and the calling thread's attributes, when it runs under the normal
    policy on Linux (None otherwise)."""
    numbers = _SYSCALLS.get(platform.machine()) if sys.platform == "linux" else None
    if numbers is None:
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None
    attr = _SchedAttr()
    if libc.syscall(numbers[1], 0, ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0 or attr.sched_policy != os.SCHED_OTHER:
        return None
    return libc, numbers[0], attr


def thread_slice() -> float | None:
    """Wall s of the calling thread's time slice under the normal policy (None: not known here)."""
    now = _current()
    return now[2].sched_runtime * 1e-9 if now is not None and now[2].sched_runtime else None


def request_slice(seconds: float = SLICE) -> bool:
    """Ask for a time slice of ``seconds`` (wall s) for the calling thread under the normal policy, its nice value
    kept; whether the kernel took it (False on other systems, older kernels or another policy: nothing changed)."""
    now = _current()
    if now is None:
        return False
    libc, put, attr = now
    attr.size = ctypes.sizeof(attr)
    attr.sched_flags = 0
    attr.sched_runtime = round(seconds * 1e9)
    return bool(libc.syscall(put, 0, ctypes.byref(attr), 0) == 0)


@contextmanager
def short_slice(seconds: float = SLICE) -> Iterator[bool]:
    """The calling thread on a time slice of ``seconds`` (wall s) while the block runs (:func:`request_slice`; yields
    whether it took), its own slice back after."""
    before = thread_slice()
    took = before is not None and request_slice(seconds)
    try:
        yield took
    finally:
        if took and before is not None:
            request_slice(before)
