"""Ground truth of a synthetic frame, from the clean render and the scene geometry (pure functions).

Rules (also in ``docs/synthetic.md``):

* **Obstacle pixel**: a pixel that shows a wall or an obstacle object (not ground, not sky),
  at least ``min_height_m`` above the local ground, with camera depth ``Z < range_m``.
  Walls count: a wall nearer than the range is as much in the way as a box, and it is what a
  stereo "above the ground plane" map marks too. The lowered ground beyond a drop-off is ground.
* **GT grid**: cell ``(r, c)`` covers pixel rows ``[r*H/rows, (r+1)*H/rows)`` and columns
  ``[c*W/cols, (c+1)*W/cols)`` (as :class:`~clearway.types.ObstacleGrid`); it is occupied when at
  least ``min_share`` of its pixels are obstacle pixels; ``nearest_m`` is the smallest obstacle depth in it.
* **Obstacle visible**: some obstacle *object* (walls excluded) has at least ``min_visible_px``
  obstacle pixels (so it is visible and nearer than the range).
* **Safe / direction** (from the 3-D layout, not the image): the carrier sweeps a corridor of half
  width ``path_half_width_m`` centred on the stereo rig. The free distance of a corridor is the
  distance from the camera to the nearest footprint (box, pole, person, wall, or the edge of a
  drop-off) that overlaps it laterally and is not behind the camera. ``safe`` = centre corridor free
  for at least ``safe_distance_m``. Direction: ``forward`` when safe; ``stop`` when a drop-off edge
  is within the safe distance; otherwise ``turn_left`` / ``turn_right`` towards the side corridor
  (offset ``side_offset_m``) with the larger free distance if that is at least the safe distance
  (left wins a tie), else ``stop``.
* **GT boxes**: one per obstacle object with at least ``min_visible_px`` visible pixels (any
  distance): the tight pixel box of its visible pixels (``x2 = last column + 1``), the median and the
  minimum depth of those pixels, and whether it is nearer than the range.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..types import ObstacleGrid
from .render import World
from .scene import Box, GroundTruthRules, GTBox, NavigationLabel, ObjectInfo, Person, Pole


def obstacle_mask(
    depth_m: np.ndarray, object_id: np.ndarray, height_m: np.ndarray, objects: Sequence[ObjectInfo],
    rules: GroundTruthRules,
) -> np.ndarray:
    """``H x W`` bool: pixels of walls/obstacles above the ground and nearer than ``rules.range_m``."""
    solid = np.array([o.kind in ("wall", "obstacle") for o in objects], bool)
    with np.errstate(invalid="ignore"):
        return solid[object_id] & (depth_m < rules.range_m) & (height_m >= rules.min_height_m)


def cell_edges(size: int, n: int) -> np.ndarray:
    """Pixel index where each of ``n`` cells starts along an axis of ``size`` pixels (plus the end)."""
    return np.ceil(np.arange(n + 1) * size / n - 1e-9).astype(int)


def grid_from_mask(mask: np.ndarray, depth_m: np.ndarray, rows: int, cols: int, min_share: float) -> ObstacleGrid:
    """The GT grid: occupied where the share of obstacle pixels is ``>= min_share`` (and > 0)."""
    h, w = mask.shape
    re, ce = cell_edges(h, rows), cell_edges(w, cols)
    occ = np.zeros((rows, cols), bool)
    near = np.full((rows, cols), np.nan, np.float32)
    for r in range(rows):
        for c in range(cols):
            m = mask[re[r] : re[r + 1], ce[c] : ce[c + 1]]
            if m.size == 0:
                continue
            count = int(m.sum())
            if count and count / m.size >= min_share:
                occ[r, c] = True
            if count:
                near[r, c] = float(depth_m[re[r] : re[r + 1], ce[c] : ce[c + 1]][m].min())
    near[~occ] = np.nan
    return ObstacleGrid(occ, near)


def boxes_from_ids(
    object_id: np.ndarray, depth_m: np.ndarray, mask: np.ndarray, objects: Sequence[ObjectInfo],
    rules: GroundTruthRules,
) -> list[GTBox]:
    """GT boxes of every visible obstacle object (see the module rules)."""
    h, w = object_id.shape
    out = []
    present = np.unique(object_id)
    for oid in present:
        info = objects[int(oid)]
        if info.kind != "obstacle":
            continue
        ys, xs = np.nonzero(object_id == oid)
        if len(xs) < rules.min_visible_px:
            continue
        z = depth_m[ys, xs]
        x1, x2, y1, y2 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
        in_range = int(mask[ys, xs].sum()) >= rules.min_visible_px
        out.append(GTBox(
            object_id=int(oid), class_name=info.class_name, xyxy=(float(x1), float(y1), float(x2), float(y2)),
            distance_m=float(np.median(z)), nearest_m=float(z.min()), visible_px=len(xs), in_range=in_range,
            truncated=x1 == 0 or y1 == 0 or x2 == w or y2 == h,
        ))
    return out


def obstacle_visible(mask: np.ndarray, object_id: np.ndarray, objects: Sequence[ObjectInfo], min_px: int) -> bool:
    """True when an obstacle object (not a wall) has at least ``min_px`` obstacle pixels."""
    is_obj = np.array([o.kind == "obstacle" for o in objects], bool)
    ids = object_id[mask & is_obj[object_id]]
    if ids.size == 0:
        return False
    return bool(np.bincount(ids).max() >= min_px)


def _footprints(world: World, frame: int) -> list[tuple[float, float, float, float, str]]:
    """``(x0, x1, z0, z1, kind)`` of everything that blocks the way at this frame."""
    out = []
    for _oid, ob, (x, z) in world.obstacle_positions(frame):
        if isinstance(ob, Box):
            sx, sz, _ = ob.size
            out.append((x - sx / 2, x + sx / 2, z - sz / 2, z + sz / 2, "obstacle"))
        elif isinstance(ob, (Pole, Person)):
            out.append((x - ob.radius, x + ob.radius, z - ob.radius, z + ob.radius, "obstacle"))
    for _oid, wall in world.walls():
        out.append((wall.x_m, wall.x_m, wall.z_range[0], wall.z_range[1], "wall"))
    return out


def free_distance(footprints: Sequence[tuple], x_center: float, half_width: float, z_cam: float) -> float:
    """Forward distance (m) from ``z_cam`` to the first footprint overlapping ``[x_center +- half_width]``."""
    best = np.inf
    for x0, x1, z0, z1, _kind in footprints:
        if x1 < x_center - half_width or x0 > x_center + half_width or z1 <= z_cam:
            continue
        best = min(best, max(z0 - z_cam, 0.0))
    return float(best)


def navigation_label(world: World, frame: int, visible: bool) -> tuple[NavigationLabel, dict]:
    """GT safe / direction of a frame (rules in the module docstring) and the free distances behind it."""
    spec = world.spec
    rules = spec.rules
    origin, rot = world.camera_pose(frame)
    rig_x = float(origin[0] + 0.5 * (rot @ np.array([spec.camera.baseline_m, 0, 0]))[0])
    z_cam = float(origin[2])
    fps = _footprints(world, frame)
    hw = rules.path_half_width_m
    free = {
        "center": free_distance(fps, rig_x, hw, z_cam),
        "left": free_distance(fps, rig_x - rules.side_offset_m, hw, z_cam),
        "right": free_distance(fps, rig_x + rules.side_offset_m, hw, z_cam),
    }
    drop = np.inf
    if spec.dropoff is not None and spec.dropoff.z_m > z_cam:
        drop = spec.dropoff.z_m - z_cam
    free = {k: min(v, drop) for k, v in free.items()}
    safe = free["center"] >= rules.safe_distance_m
    if safe:
        direction, reason = "forward", "path_clear"
    elif drop < rules.safe_distance_m:
        direction, reason = "stop", "drop_off"
    else:
        side = "left" if free["left"] >= free["right"] else "right"
        if free[side] >= rules.safe_distance_m:
            direction, reason = f"turn_{side}", "center_blocked"
        else:
            direction, reason = "stop", "all_blocked"
    label = NavigationLabel(frame=frame, obstacle_visible=visible, safe=bool(safe), direction=direction)
    facts = {"reason": reason, "free_m": {k: (None if np.isinf(v) else round(v, 4)) for k, v in free.items()}}
    return label, facts
