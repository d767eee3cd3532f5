"""The work items of a batch and the output folder each one gets."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..io.sources import parse_spec


@dataclass(frozen=True)
class BatchInput:
    """One recording, live source or dataset of a batch.

    Attributes:
        spec: what ``clearway run`` / ``clearway eval`` would be given (a path is made absolute, so workers on
            other nodes or in other working directories see the same file).
        name: unique, file-system-safe name: the output folder ``OUT/<name>/`` and the report's row label.
        live: a camera or stream (runs until stopped), not a file.
    """

    spec: str
    name: str
    live: bool = False


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "input"


def plan_inputs(specs: list[str], *, datasets: bool = False) -> list[BatchInput]:
    """Work items for ``specs`` in the given order: names from the file stems (``walk``, ``walk-2``, ...).

    ``specs`` are run sources (files, folders, stream URLs, camera indices), or with ``datasets=True``
    evaluation datasets (files or folders). A missing local file is an :class:`~clearway.errors.InputError`
    before anything starts.
    """
    from ..errors import InputError, SourceError

    if not specs:
        raise InputError("a batch needs at least one input")
    items: list[BatchInput] = []
    used: set[str] = set()
    for spec in specs:
        if datasets:
            if not Path(spec).exists():
                raise InputError(f"batch dataset not found: {spec}")
            live = False
        else:
            try:
                live = parse_spec(spec).live
            except SourceError as exc:
                raise InputError(f"batch input {spec}: {exc}") from None
        if live:
            base, full = _slug(str(spec).split("://")[-1]), str(spec)
        else:
            path = Path(spec)
            base = _slug(path.stem if path.suffix else path.name)
            full = str(path.resolve()) if path.exists() else str(spec)
        name, k = base, 2
        while name in used:
            name, k = f"{base}-{k}", k + 1
        used.add(name)
        items.append(BatchInput(full, name, live))
    return items
