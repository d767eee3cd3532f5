"""Pure drawing of a :class:`~clearway.types.FrameResult` onto its frame (OpenCV, BGR).

Every public function takes an image and returns a new annotated image; the input is never
modified (``annotate`` draws every layer into one copy). Colours (BGR): green = safe / far,
amber = caution / mid, red = warning / near.

* boxes: coloured by the object's collision warning level if it has one, else by its
  distance tier (``detections.data["tier"]``: ``"near"``/``"mid"``/``"far"`` or 2/1/0),
  labelled ``"<class> <conf> <distance m>"``, or with geometry ``"<class> <conf> Z<z>+-<sigma>m X<x>"``
  (metres, ego frame) and ``PATH`` for objects in the ego corridor; the label sits above the box, or
  inside it under its top edge when the box touches the top of the frame, never under the FPS
  counter or the inset and never past the right edge;
* geometry (``extras["geometry"]``): the horizon as a cyan line, the metric ego corridor on the ground;
* the obstacle grid: cell lines over the frame, occupied cells tinted red;
* a depth (nearness, 1 = near) or disparity colour-map inset in the top-right corner;
* the decision text at the bottom, coloured by severity; the FPS at the top-left.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..config import OutputConfig, field_default
from ..types import DepthMap, Detections, Disparity, FrameResult, HazardWarning, ObstacleGrid, Severity, WarningLevel

GREEN = (60, 200, 60)
AMBER = (0, 190, 255)
RED = (40, 40, 230)
WHITE = (255, 255, 255)
BLACK = (0, 0, 0)

LEVEL_COLOURS = {WarningLevel.SAFE: GREEN, WarningLevel.CAUTION: AMBER, WarningLevel.WARNING: RED}
SEVERITY_COLOURS = {Severity.INFO: GREEN, Severity.ADVISORY: AMBER, Severity.WARNING: RED, Severity.CRITICAL: RED}
_TIER_COLOURS = {"near": RED, "high": RED, "2": RED, "mid": AMBER, "medium": AMBER, "1": AMBER,
                 "far": GREEN, "low": GREEN, "0": GREEN}


def _cv2() -> Any:
    import cv2

    return cv2


def as_bgr(image: np.ndarray) -> np.ndarray:
    """A BGR copy of a grayscale or BGR image."""
    cv2 = _cv2()
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()


Rect = tuple[int, int, int, int]
"""``(x0, y0, x1, y1)`` in pixels, inclusive: the area a text with its background covers."""

FPS_ORIGIN = (6, 18)
INSET_FRACTION = 0.3
"""Width of the depth / disparity inset as a fraction of the frame's."""


def _text_rect(text: str, org: tuple[int, int], scale: float) -> Rect:
    """Where :func:`_text` draws ``text`` at baseline origin ``org`` (its black background)."""
    cv2 = _cv2()
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = org
    return x - 2, y - h - 3, x + w + 2, y + base


def _text(img: np.ndarray, text: str, org: tuple[int, int], colour: tuple[int, int, int], scale: float = 0.5,
          background: bool = True) -> None:
    cv2 = _cv2()
    if background:
        x0, y0, x1, y1 = _text_rect(text, org, scale)
        cv2.rectangle(img, (x0, y0), (x1, y1), BLACK, -1)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def label_origin(xyxy: tuple[int, int, int, int], text: str, scale: float, frame_wh: tuple[int, int],
                 avoid: tuple[Rect, ...] = ()) -> tuple[int, int]:
    """Baseline origin (pixels) of a box's label: just above the box, or inside it under its top edge
    when there is no room above (a box at the top of the frame); moved below any ``avoid`` rectangle
    it would be hidden under (the FPS counter, the inset) and left of the frame's right edge."""
    x1, y1 = xyxy[0], xyxy[1]
    x0, top, right, bottom = _text_rect(text, (0, 0), scale)  # offsets from the origin
    x = max(2, min(x1 + 2, frame_wh[0] - 1 - right))
    y = y1 - 4 if y1 - 4 + top >= 0 else max(y1, 0) + 2 - top  # above the box, else inside it
    for ax0, ay0, ax1, ay1 in avoid:
        if x + x0 <= ax1 and ax0 <= x + right and y + top <= ay1 and ay0 <= y + bottom:
            y = ay1 + 2 - top
    return x, y


def box_colours(detections: Detections, warnings: list[HazardWarning] = ()) -> list[tuple[int, int, int]]:
    """Colour of each box: its worst warning level, else its tier, else green."""
    tiers = detections.data.get("tier")
    colours = []
    for i in range(len(detections)):
        colour = GREEN
        if tiers is not None:
            colour = _TIER_COLOURS.get(str(tiers[i]).lower(), GREEN)
        levels = [w.level for w in warnings if w.object_index == i]
        if levels:
            worst = max(levels, key=lambda lv: list(WarningLevel).index(lv))
            colour = LEVEL_COLOURS[worst]
        colours.append(colour)
    return colours


def box_label(detections: Detections, i: int) -> str:
    names = detections.class_name
    label = f"{names[i]} {float(detections.confidence[i]):.2f}"
    if detections.track_id is not None and detections.track_id[i] >= 0:
        label = f"#{int(detections.track_id[i])} " + label
    xyz = detections.xyz_m
    if xyz is not None and np.isfinite(xyz[i]).all():
        sig = detections.xyz_sigma_m
        pm = f"+-{float(sig[i, 2]):.1f}" if sig is not None and math.isfinite(float(sig[i, 2])) else ""
        label += f" Z{float(xyz[i, 2]):.1f}{pm}m X{float(xyz[i, 0]):+.1f}"
        in_path = detections.data.get("in_path")
        if in_path is not None and int(in_path[i]) == 1:
            label += " PATH"
    elif detections.distance_m is not None and math.isfinite(float(detections.distance_m[i])):
        label += f" {float(detections.distance_m[i]):.1f}m"
    return label


def draw_detections(image: np.ndarray, detections: Detections | None,
                    warnings: list[HazardWarning] = ()) -> np.ndarray:
    """Boxes with labels and distances, coloured by warning level or tier."""
    return _detections_into(as_bgr(image), detections, warnings)


def _detections_into(out: np.ndarray, detections: Detections | None, warnings: Any = (),
                     avoid: tuple[Rect, ...] = ()) -> np.ndarray:
    cv2 = _cv2()
    if detections is None or not len(detections):
        return out
    frame_wh = (out.shape[1], out.shape[0])
    for i, colour in enumerate(box_colours(detections, list(warnings))):
        x1, y1, x2, y2 = (round(float(v)) for v in detections.xyxy[i])
        cv2.rectangle(out, (x1, y1), (x2, y2), colour, 2)
        label = box_label(detections, i)
        _text(out, label, label_origin((x1, y1, x2, y2), label, 0.45, frame_wh, avoid), colour, 0.45)
    return out


def _geometry_into(out: np.ndarray, geometry: dict | None, alpha: float = 0.25) -> np.ndarray:
    """The horizon (cyan line) and the metric ego corridor on the ground (tinted) from ``extras["geometry"]``."""
    cv2 = _cv2()
    if not geometry or "camera" not in geometry:
        return out
    from ..geometry.camera import CameraModel
    from ..geometry.ground import ground_distance

    c = geometry["camera"]
    h, w = out.shape[:2]
    try:
        cam = CameraModel(c["fx"], c["fy"], c["cx"], c["cy"], int(c["size"][0]), int(c["size"][1]), c["height_m"],
                          math.radians(c["pitch_deg"])).scaled(w, h)
    except Exception:  # a malformed record is not worth a failed frame
        return out
    row = cam.horizon_row
    if 0 <= row < h:
        cv2.line(out, (0, round(row)), (w - 1, round(row)), (255, 255, 0), 1, cv2.LINE_AA)
    corr = geometry.get("corridor")
    if corr:
        z_near = float(ground_distance(cam, np.array([h - 1.0]))[0])
        if math.isfinite(z_near):
            z_far = max(z_near + 0.5, min(float(corr.get("range_m", 60.0)), 60.0))
            z = np.geomspace(z_near, z_far, 16)
            lo = corr["centre_m"] - corr["half_width_m"]
            hi = corr["centre_m"] + corr["half_width_m"]
            ul, vl = cam.project(np.full_like(z, lo), np.full_like(z, cam.height_m), z)
            ur, vr = cam.project(np.full_like(z, hi), np.full_like(z, cam.height_m), z)
            pts = np.concatenate([np.stack([ul, vl], 1), np.stack([ur, vr], 1)[::-1]])
            if np.isfinite(pts).all():
                pts = np.clip(pts, -4 * w, 4 * w).round().astype(np.int32)
                layer = out.copy()
                cv2.fillPoly(layer, [pts], (255, 200, 0))
                cv2.addWeighted(layer, alpha, out, 1 - alpha, 0, dst=out)
                cv2.polylines(out, [pts], True, (255, 200, 0), 1, cv2.LINE_AA)
    return out


def draw_grid(image: np.ndarray, grid: ObstacleGrid | None, alpha: float = 0.35) -> np.ndarray:
    """Grid lines over the frame; occupied cells tinted red (cell ``(r, c)`` covers rows ``r*H/rows...``)."""
    return _grid_into(as_bgr(image), grid, alpha)


def _grid_into(out: np.ndarray, grid: ObstacleGrid | None, alpha: float = 0.35) -> np.ndarray:
    cv2 = _cv2()
    if grid is None:
        return out
    h, w = out.shape[:2]
    ys = [round(r * h / grid.rows) for r in range(grid.rows + 1)]
    xs = [round(c * w / grid.cols) for c in range(grid.cols + 1)]
    for r, c in zip(*np.nonzero(grid.occupancy)):
        roi = out[ys[r]:ys[r + 1], xs[c]:xs[c + 1]]
        cv2.addWeighted(roi, 1 - alpha, np.full_like(roi, RED), alpha, 0, dst=roi)
    for y in ys[1:-1]:
        cv2.line(out, (0, y), (w - 1, y), WHITE, 1)
    for x in xs[1:-1]:
        cv2.line(out, (x, 0), (x, h - 1), WHITE, 1)
    return out


def colour_map(values: np.ndarray, valid: np.ndarray | None = None, lo: float | None = None,
               hi: float | None = None) -> np.ndarray:
    """``H x W`` float map -> BGR (INFERNO: bright = high); invalid / NaN pixels black."""
    cv2 = _cv2()
    v = np.asarray(values, np.float32)
    ok = np.isfinite(v) if valid is None else (np.asarray(valid, bool) & np.isfinite(v))
    if not ok.any():
        return np.zeros((*v.shape, 3), np.uint8)
    lo = float(v[ok].min()) if lo is None else lo
    hi = float(v[ok].max()) if hi is None else hi
    scaled = np.zeros(v.shape, np.uint8)
    scaled[ok] = np.clip((v[ok] - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(scaled, cv2.COLORMAP_INFERNO)
    out[~ok] = 0
    return out


def draw_inset(image: np.ndarray, depth: DepthMap | None = None, disparity: Disparity | None = None,
               mode: str = "auto", fraction: float = INSET_FRACTION) -> np.ndarray:
    """Put a depth (nearness) or disparity colour map, ``fraction`` of the width, in the top-right corner."""
    return _inset_into(as_bgr(image), depth, disparity, mode, fraction)


def _inset_values(depth: DepthMap | None, disparity: Disparity | None, mode: str) -> tuple | None:
    """``(values, valid, lo, hi)`` of the map the inset shows (``mode``: auto / depth / disparity / none)."""
    if mode in ("auto", "depth") and depth is not None:
        return depth.nearness, None, 0.0, 1.0
    if mode in ("auto", "disparity") and disparity is not None:
        return disparity.values, disparity.valid, None, None
    return None


def _inset_size(frame_hw: tuple[int, ...], map_hw: tuple[int, ...], fraction: float) -> tuple[int, int]:
    """``(width, height)`` in pixels of the inset in the frame's top-right corner."""
    h, w = frame_hw[:2]
    iw = max(8, int(w * fraction))
    return iw, min(h, max(8, round(map_hw[0] * iw / map_hw[1])))


def _inset_into(out: np.ndarray, depth: DepthMap | None, disparity: Disparity | None, mode: str = "auto",
                fraction: float = INSET_FRACTION) -> np.ndarray:
    cv2 = _cv2()
    shown = None if mode == "none" else _inset_values(depth, disparity, mode)
    if shown is None:
        return out
    values, valid, lo, hi = shown
    w = out.shape[1]
    iw, ih = _inset_size(out.shape, values.shape, fraction)
    # shrink first (nearest: no mixing of valid and invalid pixels), then colour only the inset's pixels
    small = cv2.resize(values, (iw, ih), interpolation=cv2.INTER_NEAREST)
    if valid is not None:
        valid = cv2.resize(valid.astype(np.uint8), (iw, ih), interpolation=cv2.INTER_NEAREST).astype(bool)
    out[:ih, w - iw:] = colour_map(small, valid, lo, hi)
    cv2.rectangle(out, (w - iw, 0), (w - 1, ih - 1), WHITE, 1)
    return out


def _decision_into(out: np.ndarray, decision: Any) -> np.ndarray:
    """The decision's action and message in a bar along the bottom, coloured by severity."""
    cv2 = _cv2()
    if decision is None:
        return out
    h, w = out.shape[:2]
    cv2.rectangle(out, (0, h - 24), (w - 1, h - 1), BLACK, -1)
    text = f"{decision.action.value.upper()}: {decision.message}"
    _text(out, text, (6, h - 7), SEVERITY_COLOURS.get(decision.severity, WHITE), 0.55, background=False)
    return out


def _fps_text(fps: float | None) -> str | None:
    return f"{fps:.1f} FPS" if fps is not None and math.isfinite(fps) else None


def _overlays(frame_hw: tuple[int, ...], result: FrameResult, fps: float | None, inset: str) -> tuple[Rect, ...]:
    """Where the overlays drawn after the boxes go (FPS counter, inset), for the labels to keep clear of."""
    out: list[Rect] = []
    fps_text = _fps_text(fps)
    if fps_text is not None:
        out.append(_text_rect(fps_text, FPS_ORIGIN, 0.5))
    shown = None if inset == "none" else _inset_values(result.depth, result.disparity, inset)
    if shown is not None:
        iw, ih = _inset_size(frame_hw, shown[0].shape, INSET_FRACTION)
        out.append((frame_hw[1] - iw, 0, frame_hw[1] - 1, ih - 1))
    return tuple(out)


def _fps_into(out: np.ndarray, fps: float | None) -> np.ndarray:
    text = _fps_text(fps)
    if text is not None:
        _text(out, text, FPS_ORIGIN, WHITE, 0.5)
    return out


def annotate(result: FrameResult, fps: float | None = None,
             inset: str = field_default(OutputConfig, "inset")) -> np.ndarray:
    """The full overlay of one result: grid, boxes, inset, decision and FPS (a new BGR image)."""
    out = as_bgr(result.frame.image)  # the only copy; everything below draws into it
    _grid_into(out, result.grid)
    _geometry_into(out, result.extras.get("geometry"))
    # labels clear of what is drawn over them afterwards
    _detections_into(out, result.detections, result.warnings, _overlays(out.shape, result, fps, inset))
    _inset_into(out, result.depth, result.disparity, inset)
    _decision_into(out, result.decision)
    return _fps_into(out, fps)
