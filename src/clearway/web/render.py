"""What the web page shows of a :class:`~clearway.types.FrameResult`.

Drawing is ``clearway.io.annotate`` (the same overlay as ``clearway run``'s video);
this module adds the page's text forms and the frame preparation of the sources.
"""

from __future__ import annotations

import numpy as np

from ..config import SourceConfig
from ..io.annotate import annotate, colour_map
from ..io.sources import resize_to_width, to_gray
from ..types import FrameResult, ObstacleGrid


def prepare(image: np.ndarray, source: SourceConfig) -> np.ndarray:
    """Resize to the target width (bicubic, aspect kept) and convert to gray, as ``clearway run``'s sources do."""
    image = resize_to_width(image, source.target_width)
    return to_gray(image) if source.grayscale else image


def annotated(result: FrameResult, fps: float | None = None) -> np.ndarray:
    """The frame with boxes (by tier / warning), the grid, the depth/disparity inset and the decision (BGR)."""
    return annotate(result, fps=fps)


def decision_text(result: FrameResult) -> str:
    d = result.decision
    return "no decision" if d is None else f"{d.action.value.upper()}: {d.message}"


def grid_text(grid: ObstacleGrid) -> str:
    """Rows of ``#`` (obstacle) and ``.`` (free), top row first."""
    return "\n".join("".join("#" if v else "." for v in row) for row in grid.occupancy)


def dense_map(result: FrameResult) -> np.ndarray | None:
    """A colour map of the disparity or the depth nearness (bright = near), if the frame has one."""
    if result.disparity is not None:
        return colour_map(result.disparity.values, result.disparity.valid)
    if result.depth is not None:
        return colour_map(result.depth.nearness, None, 0.0, 1.0)
    return None
