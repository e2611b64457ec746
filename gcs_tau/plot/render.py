"""Figures to files: PNG, SVG or a self-contained HTML page, written atomically.

Rendering uses matplotlib's object-oriented API (:class:`matplotlib.figure.Figure` drawn
by the Agg/SVG canvases), never ``pyplot``: nothing needs a display, no global backend is
switched, and a GUI program importing gcs-tau keeps its own backend.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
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


def html_page(title: str, png: bytes, facts: Sequence[tuple[str, str]]) -> str:
    """A self-contained HTML page: the facts as a table and the PNG embedded as a data URI."""
    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in facts)
    data = base64.b64encode(png).decode("ascii")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{html.escape(title)}</title>\n"
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse;margin-bottom:1em}"
        "th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}img{max-width:100%}</style>\n"
        "</head>\n<body>\n"
        f"<h1>{html.escape(title)}</h1>\n<table>\n{rows}\n</table>\n"
        f"<img alt=\"{html.escape(title)}\" src=\"data:image/png;base64,{data}\">\n"
        "<p><small>made by gcs-tau plot</small></p>\n</body>\n</html>\n"
    )


def save_figure(fig: Figure, out_path: str | Path, title: str = "", facts: Sequence[tuple[str, str]] = ()) -> Path:
    """Write ``fig`` to ``out_path`` (format from the suffix), atomically; returns the path.

    ``title`` and ``facts`` (key, value) are the heading and table of an ``.html`` page.
    """
    out = Path(out_path)
    fmt = output_format(out)
    if fmt == ".html":
        data = html_page(title, render(fig, ".png"), facts).encode("utf-8")
    else:
        data = render(fig, fmt)
    atomic_write_bytes(out, data)
    return out
