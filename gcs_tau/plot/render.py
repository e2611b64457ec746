"""Figures to files: PNG or SVG, written atomically (``.html`` is the interactive page, :mod:`gcs_tau.plot.interactive`).

Rendering uses matplotlib's object-oriented API (:class:`matplotlib.figure.Figure` drawn
by the Agg/SVG canvases), never ``pyplot``: nothing needs a display, no global backend is
switched, and a GUI program importing gcs-tau keeps its own backend.
"""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.figure import Figure

from gcs_tau.core.errors import InputError
from gcs_tau.core.fileio import atomic_write_bytes

FORMATS: tuple[str, ...] = (".png", ".svg", ".html")
"""Output formats, chosen by the output file's suffix."""

DPI = 100
"""Dots per inch of every PNG (a figure of 15 x 17 in is 1500 x 1700 px)."""


def output_format(out_path: str | Path) -> str:
    """The output format of ``out_path`` from its suffix; ``InputError`` if unsupported."""
    suffix = Path(out_path).suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"output {str(out_path)!r}: unsupported file type {suffix or '(none)'!r}; "
                         f"expected one of {', '.join(FORMATS)}")
    return suffix


def render(fig: Figure, fmt: str) -> bytes:
    """Figure -> bytes of ``.png`` (no Software tag) or ``.svg`` (no Date)."""
    buf = io.BytesIO()
    if fmt == ".svg":
        fig.savefig(buf, format="svg", metadata={"Date": None})
    else:
        fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def save_figure(fig: Figure, out_path: str | Path) -> Path:
    """Write ``fig`` to ``out_path`` as ``.png`` or ``.svg`` (from the suffix), atomically; returns the path.

    ``.html`` is not a figure: it is the interactive page (:mod:`gcs_tau.plot.interactive`)."""
    out = Path(out_path)
    fmt = output_format(out)
    if fmt == ".html":
        raise InputError(f"output {str(out)!r}: this figure is written as .png or .svg (.html is the interactive "
                         "page of a plan or a flight)")
    atomic_write_bytes(out, render(fig, fmt))
    return out
