"""Plain-text forms of results: strictly valid JSON values and Markdown tables.

* :func:`jsonable` makes a copy that ``json.dumps(..., allow_nan=False)`` accepts: NaN and
  +/-infinity become ``None`` (JSON ``null``), numpy scalars and arrays become Python numbers and
  lists, paths and other unknown objects their ``str``, mapping keys ``str``.
* :func:`markdown_table` renders a header and rows as a GitHub-flavoured Markdown table;
  :func:`number_cell` formats a number for one (``-`` when missing or NaN).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import PurePath
from typing import Any

import numpy as np


def jsonable(obj: Any) -> Any:
    """A strictly JSON-valid copy of ``obj`` (non-finite floats -> ``None``, unknown objects -> ``str``)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.ndarray, np.generic)):
        return jsonable(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return str(obj)


def json_default(obj: Any) -> Any:
    """``default=`` for ``json.dumps``: numpy scalars / arrays to Python, paths to ``str``; else ``TypeError``.

    It cannot remove NaN (``json.dumps`` writes floats itself): dump with ``allow_nan=False`` and fall
    back to :func:`jsonable` on ``ValueError``, as ``clearway.io.outputs.JsonlSink`` does.
    """
    if isinstance(obj, (np.ndarray, np.generic)):
        return obj.tolist()
    if isinstance(obj, PurePath):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table: ``header`` cells, then one line per row (cells ``str``-ed, stripped, ``|`` escaped)."""

    def cell(c: Any) -> str:
        return str(c).strip().replace("|", "\\|")

    out = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def number_cell(v: Any, pct: bool = False) -> str:
    """``v`` for a table cell: ``-`` for ``None`` / NaN, ``12.3 %`` for a fraction when ``pct``, else two decimals."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{100 * v:.1f} %" if pct else f"{v:.2f}"
