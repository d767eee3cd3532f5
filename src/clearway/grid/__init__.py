"""The obstacle matrix (seed 000): projection, temporal smoothing, wire format and grid direction.

The pipeline stage is ``clearway.grid.stage:build``; see ``docs/grid.md``.
"""

from .direction import decide_direction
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
from .wire import WireMessage, decode_message, encode_message, pack_grid, unpack_grid

__all__ = [
    "TemporalSmoother",
    "WireMessage",
    "block_reduce",
    "boxes_mask",
    "boxes_nearest",
    "cell_nearest",
    "coverage",
    "decide_direction",
    "decode_message",
    "encode_message",
    "pack_grid",
    "project_boxes",
    "project_dense",
    "project_score_map",
    "unpack_grid",
]
