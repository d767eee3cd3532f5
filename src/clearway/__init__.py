"""clearway: camera (mono or stereo) to obstacle awareness and navigation guidance.

``import clearway`` is light: it loads numpy and the data model only. Models,
OpenCV-heavy stages and optional stacks are imported when first used. Citations such as
``seed 003 Alg. 3`` refer to the specification documents listed in docs/references.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

from .errors import ClearwayError, ConfigError, InputError, MissingExtraError, ModelError
from .types import (
    Action,
    Decision,
    DepthMap,
    Detections,
    Disparity,
    Frame,
    FrameResult,
    HazardWarning,
    ObstacleGrid,
    ProposalKey,
    Severity,
    StageError,
    Tier,
    WarningKind,
    WarningLevel,
    Zone,
)

if TYPE_CHECKING:
    from .config import Config, load_config
    from .pipeline import Pipeline

_LAZY = {"Pipeline": "clearway.pipeline", "Config": "clearway.config", "load_config": "clearway.config"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'clearway' has no attribute {name!r}")


__all__ = [
    "Action",
    "ClearwayError",
    "Config",
    "ConfigError",
    "Decision",
    "DepthMap",
    "Detections",
    "Disparity",
    "Frame",
    "FrameResult",
    "HazardWarning",
    "InputError",
    "MissingExtraError",
    "ModelError",
    "ObstacleGrid",
    "Pipeline",
    "ProposalKey",
    "Severity",
    "StageError",
    "Tier",
    "WarningKind",
    "WarningLevel",
    "Zone",
    "__version__",
    "load_config",
]
