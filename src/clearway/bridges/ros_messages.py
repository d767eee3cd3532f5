"""One :class:`~clearway.types.FrameResult` -> the ROS 2 messages of :data:`~.ros_schemas.TOPICS` (pure).

Messages are plain dicts shaped like the ``ros2msg`` definitions in :mod:`.ros_schemas`; :mod:`.cdr`
serialises them. Conventions (documented in ``docs/robotics.md``):

* **Time**: ``stamp_ns`` is Unix nanoseconds. :class:`StampClock` maps the frame clock (media time for
  files, ``time.monotonic()`` for live sources) onto the wall clock of the first frame, so a recorded
  file keeps the source's timing and live data carry true wall time.
* **Frames**: camera data use ``frame_id`` (default ``clearway_camera_optical``, REP 103 optical frame:
  x right, y down, z forward, metres). The grid uses ``grid_frame_id`` (see :func:`occupancy_grid`).
* **Unknown is never zero or far**: an unknown metric position is ``NaN`` (with ``-1`` variances);
  detections without a position are left out of the 3-D array.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..types import Detections, FrameResult, HazardWarning, WarningLevel

POSITION_FIELDS = ("xyz_m", "position_m")
"""Per-detection ``(N, 3)`` positions (metres; X right, Y down, Z forward) read when a stage provides them,
as an attribute of :class:`~clearway.types.Detections` or a key of its ``data``: the geometry stage's
``xyz_m`` is in the levelled camera frame (pitch removed, Z along the ground)."""
SIGMA_FIELDS = ("xyz_sigma_m", "position_sigma_m", "sigma_m")
"""Per-detection 1-sigma of those positions: ``(N, 3)`` per axis or ``(N,)`` for all axes, metres."""


# --------------------------------------------------------------------------- time & camera


def stamp(ns: int) -> dict[str, int]:
    """``builtin_interfaces/Time`` of Unix nanoseconds."""
    return {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)}


class StampClock:
    """Frame timestamps (seconds, any origin) -> Unix nanoseconds, anchored at the first frame.

    Later frames keep their offsets from the first one; a clock that jumps backwards (a new file in a
    folder, a restarted source) is re-anchored so stamps never decrease.
    """

    def __init__(self, wall: Any = time.time):
        self._wall = wall
        self._anchor: tuple[float, int] | None = None
        self._last = -1

    def __call__(self, frame_time: float) -> int:
        if self._anchor is None or frame_time < self._anchor[0] - 1e-9:
            self._anchor = (frame_time, max(int(self._wall() * 1e9), self._last + 1))
        t0, ns0 = self._anchor
        ns = ns0 + round((frame_time - t0) * 1e9)
        if ns <= self._last:  # equal frame times (a still image repeated): keep stamps strictly increasing
            ns = self._last + 1
        self._last = ns
        return ns


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of the (rectified) camera, pixels of the processed frame."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Camera:
        """Square pixels, principal point at the centre, ``fx = (W/2) / tan(hfov/2)``."""
        f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
        return cls(width, height, f, f, width / 2, height / 2)

    @classmethod
    def for_result(cls, result: FrameResult, hfov_deg: float) -> Camera:
        """The stereo calibration's focal length when the frame has one, else ``hfov_deg``."""
        w, h = result.frame.width, result.frame.height
        if result.disparity is not None and result.disparity.values.shape == (h, w):
            f = float(result.disparity.focal_px)
            return cls(w, h, f, f, w / 2, h / 2)
        return cls.from_hfov(w, h, hfov_deg)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2 * math.atan((self.width / 2) / self.fx))


def _field(dets: Detections, names: tuple[str, ...]) -> np.ndarray | None:
    for name in names:
        value = getattr(dets, name, None)
        if value is None:
            value = dets.data.get(name)
        if value is not None:
            return np.asarray(value, dtype=np.float64)
    return None


def positions(dets: Detections, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 3)`` optical-frame positions and ``(N, 3)`` 1-sigma, metres; ``NaN`` where unknown.

    Per-detection position fields (:data:`POSITION_FIELDS`) win; otherwise ``distance_m`` is taken as
    the depth ``Z`` along the optical axis and the box centre ``(u, v)`` is back-projected:
    ``X = (u - cx) Z / fx``, ``Y = (v - cy) Z / fy``.
    """
    n = len(dets)
    xyz = _field(dets, POSITION_FIELDS)
    if xyz is None or xyz.shape != (n, 3):
        xyz = np.full((n, 3), np.nan)
        if dets.distance_m is not None and n:
            z = dets.distance_m.astype(np.float64)
            c = dets.center.astype(np.float64)
            xyz = np.stack([(c[:, 0] - camera.cx) * z / camera.fx, (c[:, 1] - camera.cy) * z / camera.fy, z], 1)
    sigma = _field(dets, SIGMA_FIELDS)
    if sigma is not None and sigma.shape == (n,):
        sigma = np.repeat(sigma[:, None], 3, axis=1)
    if sigma is None or sigma.shape != (n, 3):
        sigma = np.full((n, 3), np.nan)
    return xyz, sigma


# --------------------------------------------------------------------------- messages


def header(ns: int, frame_id: str) -> dict[str, Any]:
    return {"stamp": stamp(ns), "frame_id": frame_id}


def compressed_image(jpeg: bytes, ns: int, frame_id: str) -> dict[str, Any]:
    """``sensor_msgs/CompressedImage`` of an already encoded JPEG."""
    return {"header": header(ns, frame_id), "format": "jpeg", "data": jpeg}


def encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def _pose(xyz: np.ndarray, sigma: np.ndarray) -> dict[str, Any]:
    cov = [0.0] * 36
    for i in range(3):
        cov[i * 7] = float(sigma[i]) ** 2 if np.isfinite(sigma[i]) else -1.0  # -1: variance unknown
    for i in range(3, 6):
        cov[i * 7] = -1.0  # orientation is not estimated
    return {"pose": {"position": {"x": float(xyz[0]), "y": float(xyz[1]), "z": float(xyz[2])},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "covariance": cov}


def _det_id(dets: Detections, i: int) -> str:
    if dets.track_id is not None and dets.track_id[i] >= 0:
        return str(int(dets.track_id[i]))
    return ""


def _hypotheses(dets: Detections, names: np.ndarray, i: int, pose: dict[str, Any]) -> list[dict[str, Any]]:
    """``vision_msgs/ObjectHypothesisWithPose[]`` of detection ``i``: its class name (``names`` =
    ``dets.class_name``, computed once per message), score and pose."""
    return [{"hypothesis": {"class_id": str(names[i]), "score": float(dets.confidence[i])}, "pose": pose}]


def detection_2d_array(dets: Detections | None, camera: Camera, ns: int, frame_id: str) -> dict[str, Any]:
    """``vision_msgs/Detection2DArray``: box centre/size in pixels, class name + score, metric pose.

    ``results[0].pose`` holds the optical-frame position (metres, NaN when unknown) with the per-axis
    variances on the covariance diagonal (``-1`` = unknown); ``id`` is the track id when tracked.
    """
    h, out = header(ns, frame_id), []
    if dets is None or not len(dets):
        return {"header": h, "detections": out}
    xyz, sigma = positions(dets, camera)
    names = dets.class_name
    for i in range(len(dets)):
        x1, y1, x2, y2 = (float(v) for v in dets.xyxy[i])
        out.append({
            "header": h,
            "results": _hypotheses(dets, names, i, _pose(xyz[i], sigma[i])),
            "bbox": {"center": {"position": {"x": (x1 + x2) / 2, "y": (y1 + y2) / 2}, "theta": 0.0},
                     "size_x": x2 - x1, "size_y": y2 - y1},
            "id": _det_id(dets, i),
        })
    return {"header": h, "detections": out}


def detection_3d_array(dets: Detections | None, camera: Camera, ns: int, frame_id: str) -> dict[str, Any]:
    """``vision_msgs/Detection3DArray`` of the detections with a finite position (optical frame, metres).

    The box centre is the position; its size is the image box back-projected at that depth
    (``size.x = w Z / fx``, ``size.y = h Z / fy``); ``size.z`` (thickness) is not observed and is 0.
    """
    h, out = header(ns, frame_id), []
    if dets is None or not len(dets):
        return {"header": h, "detections": out}
    xyz, sigma = positions(dets, camera)
    names = dets.class_name
    for i in np.flatnonzero(np.isfinite(xyz).all(axis=1)):
        x1, y1, x2, y2 = (float(v) for v in dets.xyxy[i])
        z = float(xyz[i, 2])
        pose = _pose(xyz[i], sigma[i])
        out.append({
            "header": h,
            "results": _hypotheses(dets, names, int(i), pose),
            "bbox": {"center": pose["pose"],
                     "size": {"x": (x2 - x1) * abs(z) / camera.fx, "y": (y2 - y1) * abs(z) / camera.fy, "z": 0.0}},
            "id": _det_id(dets, int(i)),
        })
    return {"header": h, "detections": out}


_LEVEL_RGBA = {
    WarningLevel.SAFE: (0.16, 0.8, 0.27, 1.0),
    WarningLevel.CAUTION: (1.0, 0.7, 0.0, 1.0),
    WarningLevel.WARNING: (0.9, 0.1, 0.1, 1.0),
}
_SEVERITY_RGBA = {0: (0.16, 0.8, 0.27, 0.85), 1: (1.0, 0.7, 0.0, 0.85), 2: (0.9, 0.3, 0.0, 0.85),
                  3: (0.9, 0.1, 0.1, 0.85)}


def _color(rgba: tuple[float, float, float, float]) -> dict[str, float]:
    return dict(zip("rgba", (float(v) for v in rgba)))


def _object_levels(n: int, warnings: list[HazardWarning]) -> list[WarningLevel]:
    order = [WarningLevel.SAFE, WarningLevel.CAUTION, WarningLevel.WARNING]
    levels = [WarningLevel.SAFE] * n
    for w in warnings:
        if w.object_index is not None and 0 <= w.object_index < n and order.index(w.level) > order.index(
                levels[w.object_index]):
            levels[w.object_index] = w.level
    return levels


def image_annotations(result: FrameResult, ns: int) -> dict[str, Any]:
    """``foxglove_msgs/ImageAnnotations``: one closed outline + label per box, the decision at top-left.

    Box colour is the object's collision-warning level (green / amber / red); labels read
    ``class score distance``; coordinates are frame pixels.
    """
    t = stamp(ns)
    points: list[dict[str, Any]] = []
    texts: list[dict[str, Any]] = []
    dets = result.detections
    if dets is not None and len(dets):
        names = dets.class_name
        levels = _object_levels(len(dets), result.warnings)
        for i in range(len(dets)):
            x1, y1, x2, y2 = (float(v) for v in dets.xyxy[i])
            color = _color(_LEVEL_RGBA[levels[i]])
            points.append({"timestamp": t, "type": 2,
                           "points": [{"x": x1, "y": y1}, {"x": x2, "y": y1}, {"x": x2, "y": y2}, {"x": x1, "y": y2}],
                           "outline_color": color, "outline_colors": [], "fill_color": _color((0, 0, 0, 0)),
                           "thickness": 2.0})
            label = f"{names[i]} {float(dets.confidence[i]):.2f}"
            if dets.distance_m is not None and np.isfinite(dets.distance_m[i]):
                label += f" {float(dets.distance_m[i]):.1f} m"
            texts.append({"timestamp": t, "position": {"x": x1, "y": max(y1 - 4.0, 12.0)}, "text": label,
                          "font_size": 14.0, "text_color": _color((1, 1, 1, 1)),
                          "background_color": {**color, "a": 0.7}})
    if result.decision is not None:
        d = result.decision
        texts.append({"timestamp": t, "position": {"x": 8.0, "y": 24.0},
                      "text": f"{d.action.value.upper()}: {d.message}", "font_size": 20.0,
                      "text_color": _color((1, 1, 1, 1)), "background_color": _color(_SEVERITY_RGBA[int(d.severity)])})
    return {"circles": [], "points": points, "texts": texts}


OCCUPIED, FREE, UNKNOWN = 100, 0, -1
FAIL_SAFE_RULES = ("fail_safe", "perception_lost", "no_decision", "no_input")
"""Decision rules of :meth:`~clearway.types.Decision.safe_stop` decisions: the frame cannot be trusted."""


def perception_lost(result: FrameResult) -> bool:
    """Whether this frame's decision is a fail-safe stop (perception failed, stale or undecided)."""
    d = result.decision
    return d is not None and d.rule in FAIL_SAFE_RULES


def occupancy_grid(result: FrameResult, ns: int, frame_id: str, resolution: float = 1.0,
                   shape: tuple[int, int] | None = None) -> dict[str, Any] | None:
    """``nav_msgs/OccupancyGrid`` of the smoothed grid.

    The grid is image-space (sectors of the view), not a metric floor map: ``width = cols``,
    ``height = rows``, one cell = ``resolution`` (default 1, i.e. cell units), origin ``(0, 0, 0)``
    with identity orientation. Map row ``y = 0`` is the **bottom** image row (the nearest ground), so
    with +x right and +y up the map looks like the camera view. Values: 100 obstacle, 0 free, and -1
    everywhere when the frame's decision is a fail-safe stop (the grid cannot be trusted) or when the
    frame has no grid (nothing could be projected: a ``shape`` grid of -1; ``None`` without ``shape``).
    """
    grid = result.grid
    if grid is None:
        if shape is None:
            return None
        rows, cols = shape
        data = np.full((rows, cols), UNKNOWN, np.int8)
    else:
        rows, cols = grid.rows, grid.cols
        data = np.where(grid.occupancy[::-1], OCCUPIED, FREE).astype(np.int8)  # from the bottom image row up
        if perception_lost(result):
            data[:] = UNKNOWN
    return {
        "header": header(ns, frame_id),
        "info": {"map_load_time": stamp(ns), "resolution": float(resolution), "width": cols, "height": rows,
                 "origin": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
        "data": data.ravel().tolist(),
    }


def decision_json(result: FrameResult, ns: int) -> dict[str, Any]:
    """``std_msgs/String`` whose ``data`` is one JSON object (``schema`` 1):

    ``{"schema", "frame", "stamp_ns", "decision": {action, message, reasons, severity, rule} | null,
    "warnings": [{kind, level, message, object_index, track_id, distance_m, ttc_s}], "errors": [...]}``.
    """
    body = {
        "schema": 1,
        "frame": result.frame.index,
        "stamp_ns": ns,
        "decision": None if result.decision is None else result.decision.to_dict(),
        "warnings": [w.to_dict() for w in result.warnings],
        "errors": [e.to_dict() for e in result.errors],
    }
    return {"data": json.dumps(body, separators=(",", ":"), allow_nan=False)}


def frame_messages(result: FrameResult, ns: int, *, frame_id: str, grid_frame_id: str, camera: Camera,
                   jpeg: bytes | None, grid_resolution: float = 1.0,
                   grid_shape: tuple[int, int] | None = None) -> dict[str, dict[str, Any]]:
    """Every topic's message for one frame, keyed by :attr:`~.ros_schemas.Topic.key` (image only with ``jpeg``)."""
    out: dict[str, dict[str, Any]] = {}
    if jpeg is not None:
        out["image"] = compressed_image(jpeg, ns, frame_id)
    out["detections"] = detection_2d_array(result.detections, camera, ns, frame_id)
    out["detections_3d"] = detection_3d_array(result.detections, camera, ns, frame_id)
    out["annotations"] = image_annotations(result, ns)
    grid = occupancy_grid(result, ns, grid_frame_id, grid_resolution, grid_shape)
    if grid is not None:
        out["grid"] = grid
    out["decision"] = decision_json(result, ns)
    return out
