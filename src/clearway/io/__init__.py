"""Frame sources, drawing, outputs and the run loop (``clearway run``).

Python equivalent of ``clearway run walk.mp4 --jsonl out.jsonl``::

    from clearway.config import load_config
    from clearway.io import run

    cfg = load_config(preset="desktop", overrides={"output": {"jsonl": "out.jsonl"}})
    summary = run("walk.mp4", cfg)
    print(summary.format())

Submodules are imported on first use so ``import clearway.io`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "open_source": "clearway.io.sources",
    "Source": "clearway.io.sources",
    "SourceStats": "clearway.io.sources",
    "OutputsStage": "clearway.io.outputs",
    "Runner": "clearway.io.runner",
    "RunSummary": "clearway.io.runner",
    "run": "clearway.io.runner",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(_LAZY[name])
        return getattr(module, name)
    raise AttributeError(f"module 'clearway.io' has no attribute {name!r}")


__all__ = sorted(_LAZY)
