"""Frame health: is this camera image usable at all? Run on every frame before perception.

A blind system must say so: a black, covered, blinded, featureless, frozen, damaged or
implausibly small frame is "camera blocked / unusable" and the pipeline's decision for it is
STOP with the reason (rule ``camera_blocked``). Each camera of a stereo pair is checked on its
own; an unusable *right* camera only takes stereo down (``stereo_down``), the left one still sees.

Statistics are computed on a grey thumbnail ``thumb_width`` pixels wide (INTER_AREA), luma in
0-255, so the cost is independent of the frame size (about 0.1 ms):

========== ====================================================== ==================
check      unusable when                                           default
========== ====================================================== ==================
size       decoded width or height < ``min_size_px``               32 px
decode     the decoder reported damage (``Frame.decode_error``)    truncated JPEG/PNG
black      99th-percentile luma < ``black_p99``                    40
white      1st-percentile luma > ``white_p1``                      220
contrast   luma standard deviation < ``min_contrast``              8
detail     variance of the Laplacian < ``min_sharpness``           20
frozen     live source, bit-identical thumbnails for ``frozen_s``  1.0 s
========== ====================================================== ==================

On the real footage of ``../shared/data`` (682 walk-video frames, 71 stills: KITTI, highway,
COCO, Middlebury, NYU, TUM, DrivingStereo) the extremes are p99 >= 172, p1 <= 115, std >= 25.5,
Laplacian variance >= 303: every threshold has a margin of 4x or more.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

OK = "ok"
KINDS = ("size", "decode", "black", "white", "contrast", "detail", "frozen")


@dataclass
class CameraHealth:
    """Health of one camera image.

    Attributes:
        ok: the image is usable.
        kind: ``"ok"`` or the first failed check (one of :data:`KINDS`).
        reason: a short human sentence naming the fault and the measured value.
        metrics: the measured statistics (luma units, Laplacian variance, pixels).
    """

    ok: bool = True
    kind: str = OK
    reason: str = ""
    metrics: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "kind": self.kind, "reason": self.reason,
                "metrics": {k: round(float(v), 2) for k, v in self.metrics.items()}}


def thumbnail(image: np.ndarray, width: int = 160) -> np.ndarray:
    """Grey ``uint8`` thumbnail ``width`` pixels wide (aspect kept, INTER_AREA); no upscaling."""
    import cv2

    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h, w = grey.shape
    if w <= width:
        return grey
    return cv2.resize(grey, (width, max(2, round(h * width / w))), interpolation=cv2.INTER_AREA)


def image_stats(thumb: np.ndarray) -> dict[str, float]:
    """``mean``, ``std``, ``p1``, ``p99`` luma and ``sharpness`` (Laplacian variance) of a grey thumbnail."""
    import cv2

    cdf = np.cumsum(np.bincount(thumb.ravel(), minlength=256))
    p1, p99 = (float(np.searchsorted(cdf, q * cdf[-1])) for q in (0.01, 0.99))  # nearest-rank percentiles
    mean, std = cv2.meanStdDev(thumb)
    sharp = float(cv2.Laplacian(thumb, cv2.CV_32F).var())
    return {"mean": float(mean[0, 0]), "std": float(std[0, 0]), "p1": float(p1), "p99": float(p99),
            "sharpness": sharp}


def assess(image: np.ndarray, config: Any = None, *, raw_size: tuple[int, int] | None = None,
           decode_error: str | None = None) -> CameraHealth:
    """Check one image (no temporal checks); ``config`` is a :class:`~clearway.config.HealthConfig`."""
    if config is None:
        from .config import HealthConfig

        config = HealthConfig()
    w, h = raw_size if raw_size is not None else (image.shape[1], image.shape[0])
    if min(w, h) < config.min_size_px:
        return CameraHealth(False, "size", f"frame is {w}x{h} pixels as decoded (minimum {config.min_size_px})",
                            {"width": float(w), "height": float(h)})
    if decode_error:
        return CameraHealth(False, "decode", f"damaged image: {decode_error}")
    m = image_stats(thumbnail(image, config.thumb_width))
    if m["p99"] < config.black_p99:
        return CameraHealth(False, "black", f"image is black (99th-percentile luma {m['p99']:.0f} < "
                            f"{config.black_p99:.0f}): lens covered or camera dark", m)
    if m["p1"] > config.white_p1:
        return CameraHealth(False, "white", f"image is white (1st-percentile luma {m['p1']:.0f} > "
                            f"{config.white_p1:.0f}): camera blinded or overexposed", m)
    if m["std"] < config.min_contrast:
        return CameraHealth(False, "contrast", f"image has no contrast (luma std {m['std']:.1f} < "
                            f"{config.min_contrast:g}): lens covered or fogged", m)
    if m["sharpness"] < config.min_sharpness:
        return CameraHealth(False, "detail", f"image has no detail (Laplacian variance {m['sharpness']:.1f} < "
                            f"{config.min_sharpness:g}): lens covered, smeared or out of focus", m)
    return CameraHealth(True, OK, "", m)


class _Frozen:
    """Tracks bit-identical thumbnails over time for one camera."""

    def __init__(self) -> None:
        self.last: np.ndarray | None = None
        self.since: float | None = None

    def update(self, thumb: np.ndarray, timestamp: float) -> float:
        """Seconds the image has been identical (0 when it changed)."""
        if self.last is not None and self.last.shape == thumb.shape and np.array_equal(self.last, thumb):
            if self.since is None:
                self.since = timestamp
            return max(0.0, timestamp - self.since)
        self.last = thumb.copy()
        self.since = timestamp
        return 0.0


class FrameHealthMonitor:
    """Checks every frame (both cameras of a pair) and counts what it found.

    ``check(frame)`` returns ``{"ok", "left": CameraHealth, "right": CameraHealth | None}``
    as a JSON-ready dict (``extras["health"]`` of the frame's result); ``counts`` holds
    ``{"frames", "unusable", "<kind>": n, "right_<kind>": n}`` for the run summary.
    """

    def __init__(self, config: Any = None):
        if config is None:
            from .config import HealthConfig

            config = HealthConfig()
        self.config = config
        self._frozen = {"left": _Frozen(), "right": _Frozen()}
        self.counts: dict[str, int] = {"frames": 0, "unusable": 0, "stereo_down": 0}

    def reset(self) -> None:
        self._frozen = {"left": _Frozen(), "right": _Frozen()}

    def _camera(self, which: str, image: np.ndarray, frame: Any) -> CameraHealth:
        cfg = self.config
        raw = frame.raw_size if which == "left" else None
        err = frame.decode_error if which == "left" else None
        health = assess(image, cfg, raw_size=raw, decode_error=err)
        if health.ok and frame.live:
            frozen_s = self._frozen[which].update(thumbnail(image, cfg.thumb_width), float(frame.timestamp))
            if frozen_s >= cfg.frozen_s:
                health = CameraHealth(False, "frozen", f"camera frozen: identical image for {frozen_s:.1f} s",
                                      {**health.metrics, "frozen_s": frozen_s})
        return health

    def check(self, frame: Any) -> dict[str, Any]:
        """Health record of ``frame`` (see the class docstring); updates :attr:`counts`."""
        left = self._camera("left", frame.image, frame)
        right = None if frame.right is None else self._camera("right", frame.right, frame)
        c = self.counts
        c["frames"] += 1
        if not left.ok:
            c["unusable"] += 1
            c[left.kind] = c.get(left.kind, 0) + 1
        if right is not None and not right.ok:
            c["stereo_down"] += 1
            c[f"right_{right.kind}"] = c.get(f"right_{right.kind}", 0) + 1
        return {"ok": left.ok, "left": left.to_dict(), "right": None if right is None else right.to_dict()}


def build(config: Any) -> FrameHealthMonitor | None:
    """The monitor for ``config.health``, or ``None`` when it is disabled."""
    section = getattr(config, "health", None)
    if section is None or not section.enabled:
        return None
    return FrameHealthMonitor(section)
