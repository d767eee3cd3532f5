"""The grid pipeline stage: project, smooth, propose a direction.

Source priority (``grid.source = "auto"``): ``result.obstacle_map`` if present, else
``result.score_map``, else ``result.detections`` boxes. Per-cell ``nearest_m`` comes from
``result.depth.metric_m`` (over the obstacle evidence of each cell) or, for boxes without
a depth map, from ``detections.distance_m``. With ``grid.max_range_m`` only obstacles
nearer than that range are marked (unknown distances are kept). A change of source kind
or of frame size (another camera, an unrelated image in a folder) resets the smoother.
Fills ``grid_raw``, ``grid`` (smoothed, ``nearest_m`` where occupied) and
``proposals["grid_direction"]``; sub-timings ``grid.project``, ``grid.smooth`` and
``grid.direction``; ``extras["grid_source"]`` names the source used.
"""

from __future__ import annotations

import numpy as np

from ..config import Config, GridConfig
from ..errors import InputError
from ..pipeline import timer
from ..types import FrameResult, ObstacleGrid, ProposalKey
from .direction import decide_direction
from .projection import (
    _as_boxes,
    boxes_mask,
    boxes_nearest,
    cell_nearest,
    project_boxes,
    project_dense,
    project_score_map,
    upsample_cells,
)
from .smoothing import TemporalSmoother


class GridStage:
    """Obstacle matrix of each frame plus its temporally smoothed version."""

    name = "grid"

    def __init__(self, cfg: GridConfig | None = None):
        self.cfg = cfg or GridConfig()
        self.smoother = TemporalSmoother(self.cfg.rows, self.cfg.cols, self.cfg.smoothing_n)
        self._source: tuple[str, tuple[int, ...]] | None = None

    def reset(self) -> None:
        self.smoother.reset()
        self._source = None

    # ------------------------------------------------------------------ projection

    def _pick(self, result: FrameResult) -> str | None:
        want = self.cfg.source
        have = {"obstacle_map": result.obstacle_map is not None, "score_map": result.score_map is not None,
                "boxes": result.detections is not None}
        if want != "auto":
            return want if have[want] else None
        return next((k for k in ("obstacle_map", "score_map", "boxes") if have[k]), None)

    def project(self, result: FrameResult, source: str) -> ObstacleGrid:
        """The raw grid of this frame from ``source`` (``"obstacle_map"``, ``"score_map"``, ``"boxes"``)."""
        cfg, rows, cols = self.cfg, self.cfg.rows, self.cfg.cols
        shape = (result.frame.height, result.frame.width)
        metric = None if result.depth is None else result.depth.metric_m
        if metric is not None and metric.shape != shape:
            raise InputError(f"depth.metric_m has shape {metric.shape}, frame is {shape}")
        in_range = None
        if metric is not None and cfg.max_range_m is not None:
            in_range = ~(metric > cfg.max_range_m)  # NaN (unknown) stays an obstacle
        if source == "obstacle_map":
            omap = np.asarray(result.obstacle_map)
            if omap.shape != shape:
                raise InputError(f"obstacle_map has shape {omap.shape}, expected the frame's {shape}")
            occ = project_dense(omap, rows, cols, cfg.dense_threshold, cfg.dense_mode, cfg.dense_share, in_range)
            near = None if metric is None else cell_nearest(metric, (omap >= cfg.dense_threshold), rows, cols)
        elif source == "score_map":
            smap = np.asarray(result.score_map)
            occ = project_score_map(smap, rows, cols, cfg.score_threshold, cfg.score_reduce)
            near = None
            if metric is not None:
                near = cell_nearest(metric, upsample_cells(smap >= cfg.score_threshold, shape), rows, cols)
        else:
            dets = result.detections
            xyxy = _as_boxes(dets.xyxy)
            dist = dets.distance_m
            if metric is None and dist is not None and cfg.max_range_m is not None:
                keep = ~(dist > cfg.max_range_m)  # unknown distance (NaN) is kept
                xyxy, dist = xyxy[keep], dist[keep]
            occ = project_boxes(xyxy, (result.frame.width, result.frame.height), rows, cols, cfg.min_overlap)
            if metric is not None:
                near = cell_nearest(metric, boxes_mask(xyxy, shape), rows, cols)
            elif dist is not None:
                near = boxes_nearest(xyxy, dist, (result.frame.width, result.frame.height), rows, cols)
            else:
                near = None
        if near is not None:
            if cfg.max_range_m is not None and source != "obstacle_map":
                occ = occ & ~(near > cfg.max_range_m)  # the cell's nearest evidence is out of range
            near = np.where(occ, near, np.nan).astype(np.float32)
        return ObstacleGrid(occ, near)

    # ------------------------------------------------------------------ stage

    def __call__(self, result: FrameResult) -> None:
        source = self._pick(result)
        if source is None:
            return
        key = (source, result.frame.image.shape[:2])
        if key != self._source:  # another kind of evidence, or another camera / unrelated image
            self.smoother.reset()
            self._source = key
        with timer(result, "grid.project"):
            raw = self.project(result, source)
        result.grid_raw = raw
        result.extras["grid_source"] = source
        with timer(result, "grid.smooth"):
            occ = self.smoother.update(raw.occupancy)
        near = None if raw.nearest_m is None else np.where(occ, raw.nearest_m, np.nan).astype(np.float32)
        result.grid = ObstacleGrid(occ, near)
        if self.cfg.direction:
            with timer(result, "grid.direction"):
                result.proposals[ProposalKey.GRID_DIRECTION] = decide_direction(
                    result.grid, self.cfg.direction_rows and min(self.cfg.direction_rows, self.cfg.rows),
                    self.cfg.direction_corridor and min(self.cfg.direction_corridor, self.cfg.cols),
                    self.cfg.direction_forward_cost, self.cfg.direction_stop_cost)


def build(config: Config | None = None) -> GridStage | None:
    """The grid stage for ``config.grid`` (``None`` when ``grid.enabled`` is false)."""
    config = config or Config()
    if not config.grid.enabled:
        return None
    return GridStage(config.grid)
