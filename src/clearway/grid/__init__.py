"""The obstacle matrix: projection, temporal smoothing, wire format and grid direction (seed 000)."""

from .projection import (
    block_reduce,
    boxes_mask,
    boxes_nearest,
    cell_nearest,
    coverage,
    project_boxes,
    project_dense,
    project_score_map,
)
from .smoothing import TemporalSmoother

__all__ = [
    "TemporalSmoother",
    "block_reduce",
    "boxes_mask",
    "boxes_nearest",
    "cell_nearest",
    "coverage",
    "project_boxes",
    "project_dense",
    "project_score_map",
]
