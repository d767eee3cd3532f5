"""Exception types shared by every clearway module.

Every error a user can cause (bad config, unreadable model, wrong tensor shape,
missing calibration, ...) is a :class:`ClearwayError` subclass with a message
that names the offending thing, so the CLI can print it without a traceback.
"""

from __future__ import annotations

import importlib
from types import ModuleType


class ClearwayError(Exception):
    """Base class of all errors raised on purpose by clearway."""


class ConfigError(ClearwayError, ValueError):
    """Invalid configuration: unknown key, wrong type or out-of-range value."""


class InputError(ClearwayError, ValueError):
    """Invalid input data: empty image, wrong dtype or shape, NaN coordinates."""


class ModelError(ClearwayError):
    """A model file that cannot be read, or whose tensors do not match a known spec."""


class CalibrationError(ClearwayError):
    """Missing, unreadable or physically impossible camera calibration."""


class SourceError(ClearwayError):
    """A frame source that cannot be opened or that failed while reading."""


class OutputError(ClearwayError):
    """An output sink that cannot be written (unwritable path, closed socket)."""


class MissingExtraError(ClearwayError, ImportError):
    """An optional dependency is not installed; the message names the extra."""


def require(module: str, extra: str, purpose: str | None = None) -> ModuleType:
    """Import ``module`` lazily or raise :class:`MissingExtraError` naming ``extra``.

    Heavy stacks (torch, streamlit, matplotlib, ...) are only imported through
    this helper, inside the function that needs them, so ``import clearway``
    stays light.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        what = f" for {purpose}" if purpose else ""
        raise MissingExtraError(
            f"'{module}' is needed{what} but is not installed: "
            f"pip install 'clearway[{extra}]'"
        ) from exc
