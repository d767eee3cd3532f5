"""Generate a synthetic stereo clip with ground truth: render, derive GT, then apply image nuisances."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import cv2
import numpy as np

from ..errors import InputError
from . import groundtruth as gt
from .render import World, render_stereo
from .scene import GroundTruthRules, Scene, SceneFrame, SceneSpec, StereoCameraSpec, scenario


def disparity_from_depth(depth_m: np.ndarray, focal_px: float, baseline_m: float) -> np.ndarray:
    """Exact disparity ``f * B / Z`` in pixels (``0`` where the depth is unknown, e.g. sky)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d = (focal_px * baseline_m) / depth_m
    return np.where(np.isfinite(d) & (d > 0), d, 0.0).astype(np.float32)


def visible_in_both(depth_left: np.ndarray, depth_right: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """Non-occluded mask: the left pixel's point is what the right view sees at ``x - d`` (within 2 %)."""
    h, w = depth_left.shape
    xr = np.round(np.arange(w)[None, :] - disparity).astype(int)
    inside = (xr >= 0) & (xr < w) & (disparity > 0)
    zr = depth_right[np.arange(h)[:, None], np.clip(xr, 0, w - 1)]
    with np.errstate(invalid="ignore"):
        return inside & (np.abs(zr - depth_left) <= 0.02 * depth_left + 0.01)


def _motion_blur(img: np.ndarray, length: int, angle: float) -> np.ndarray:
    k = np.zeros((length, length), np.float32)
    k[length // 2, :] = 1.0
    rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), angle, 1.0)
    k = cv2.warpAffine(k, rot, (length, length))
    return cv2.filter2D(img, -1, k / max(k.sum(), 1e-6))


def apply_nuisances(spec: SceneSpec, frame: int, left: np.ndarray, right: np.ndarray):
    """Photometric nuisances of one frame (deterministic from the seed); returns images and the names applied."""
    nz = spec.nuisances
    n = spec.n_frames
    rng = np.random.default_rng([spec.seed, frame, 0x4015E])
    applied = []
    imgs = [left.astype(np.float32), right.astype(np.float32)]
    blur_len = 0
    if nz.shake is not None and nz.shake.contains(frame, n):
        applied.append("shake")
        blur_len = nz.blur_px
    if nz.blur is not None and nz.blur.contains(frame, n):
        applied.append("blur")
        blur_len = nz.blur_px
    if blur_len > 1:
        angle = float(rng.uniform(0, 180))
        imgs = [_motion_blur(im, blur_len, angle) for im in imgs]
    if "shake" in applied and nz.shake_dy_px > 0:
        dy = float(rng.uniform(-nz.shake_dy_px, nz.shake_dy_px))
        h, w = imgs[1].shape[:2]
        imgs[1] = cv2.warpAffine(imgs[1], np.float32([[1, 0, 0], [0, 1, dy]]), (w, h), borderMode=cv2.BORDER_REPLICATE)
    if nz.brightness is not None and nz.brightness.contains(frame, n):
        applied.append("brightness")
        imgs = [im * nz.brightness_gain for im in imgs]
    if nz.dropout_p > 0 and rng.random() < nz.dropout_p:
        applied.append("dropout")
        imgs = [215.0 + (im - im.mean()) * nz.dropout_contrast for im in imgs]
    if nz.noise_sigma > 0:
        applied.append("noise")
        imgs = [im + nz.noise_sigma * rng.standard_normal(im.shape, dtype=np.float32) for im in imgs]
    if nz.distant_object is not None and nz.distant_object.contains(frame, n):
        applied.append("distant_object")
    out = [np.clip(im + 0.5, 0, 255).astype(np.uint8) for im in imgs]
    return out[0], out[1], tuple(applied)


def spec_to_dict(spec: SceneSpec) -> dict:
    """The spec as JSON-ready plain data (obstacles tagged with their type)."""
    d = dataclasses.asdict(spec)
    d["obstacles"] = [{"type": type(o).__name__, **dataclasses.asdict(o)} for o in spec.obstacles]
    return d


def generate_scene(
    spec: SceneSpec | str = "street",
    seed: int = 0,
    *,
    nuisances: bool = False,
    duration_s: float | None = None,
    camera: StereoCameraSpec | None = None,
    rules: GroundTruthRules | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Scene:
    """Render a clip and its ground truth.

    Args:
        spec: a :class:`SceneSpec`, or a scenario name (``"corridor"``, ``"street"``, ``"dropoff"``).
        seed: seed of a named scenario (a given ``SceneSpec`` keeps its own seed).
        nuisances: switch on the seed 000 nuisances for a named scenario.
        duration_s, camera, rules: replace these fields of the spec.
        progress: called as ``progress(done, total)`` after each frame.
    """
    if isinstance(spec, str):
        spec = scenario(spec, seed, nuisances=nuisances)
    elif not isinstance(spec, SceneSpec):
        raise InputError(f"spec must be a SceneSpec or a scenario name, got {type(spec).__name__}")
    changes = {k: v for k, v in (("duration_s", duration_s), ("camera", camera), ("rules", rules)) if v is not None}
    if changes:
        spec = dataclasses.replace(spec, **changes)
    world = World(spec)
    cam = spec.camera
    rules = spec.rules
    frames = []
    n = spec.n_frames
    for i in range(n):
        left, right = render_stereo(world, i)
        disp = disparity_from_depth(left.depth_m, cam.f, cam.baseline_m)
        nocc = visible_in_both(left.depth_m, right.depth_m, disp)
        mask = gt.obstacle_mask(left.depth_m, left.object_id, left.height_m, world.objects, rules)
        grid = gt.grid_from_mask(mask, left.depth_m, rules.rows, rules.cols, rules.min_share)
        boxes = gt.boxes_from_ids(left.object_id, left.depth_m, mask, world.objects, rules)
        visible = gt.obstacle_visible(mask, left.object_id, world.objects, rules.min_visible_px)
        label, facts = gt.navigation_label(world, i, visible)
        img_l, img_r, applied = apply_nuisances(spec, i, left.image, right.image)
        origin, _ = world.camera_pose(i)
        yaw, pitch, roll = world.shake[i]
        facts["camera"] = {"position_m": [round(float(v), 6) for v in origin],
                           "shake_deg": [round(float(v), 6) for v in (yaw, pitch, roll)]}
        arrays = {"left": img_l, "right": img_r, "depth_m": left.depth_m, "disparity_px": disp,
                  "object_id": left.object_id, "nocc": nocc}
        frames.append(SceneFrame(i, spec.time_of(i), grid, boxes, label, applied, facts, arrays))
        if progress is not None:
            progress(i + 1, n)
    return Scene(spec.name, spec.seed, cam, rules, list(world.objects), frames, spec_to_dict(spec))
