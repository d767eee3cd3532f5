"""The per-frame data model: what flows between pipeline stages.

Conventions used everywhere in clearway:

* Images are ``numpy.uint8`` arrays in OpenCV order: ``H x W x 3`` **BGR**, or
  ``H x W`` grayscale.
* Pixel coordinates: ``x`` grows to the right, ``y`` grows downwards, origin at
  the top-left corner of the top-left pixel. Boxes are ``x1, y1, x2, y2`` in
  pixels of the frame they belong to (not of a model's letterboxed input).
* Grids are row-major: ``grid[r, c]`` with row 0 at the **top** of the image
  and column 0 at the **left**.
* Depth is carried two ways. *Nearness* is relative, in ``[0, 1]`` with
  ``1 = nearest``: it is the inverse-depth-like quantity the seeds threshold
  (Near from ``reasoning.near`` up, :class:`~clearway.config.ReasoningConfig`). *Metric depth* is
  distance along the optical axis in metres; unknown pixels are ``NaN``.
* Distances are metres, times are seconds, timings are milliseconds.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InputError

SCHEMA_VERSION = 1
"""Version of the JSON record written by :meth:`FrameResult.to_dict`."""


# --------------------------------------------------------------------------- vocabularies


class Vocabulary(str, enum.Enum):
    """A closed set of names exchanged between stages. Members are ``str``: they compare and hash as
    their value, and ``str()``, f-strings and JSON give the value, so records stay plain strings."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


class OrderedVocabulary(Vocabulary):
    """A :class:`Vocabulary` whose members are ordered as declared (first = lowest); members compare
    with members or their values, never alphabetically."""

    @property
    def rank(self) -> int:
        return _rank(type(self), self)

    def _other(self, other: Any) -> int:
        return _rank(type(self), type(self)(other))

    def __lt__(self, other: Any) -> bool:
        return self.rank < self._other(other)

    def __le__(self, other: Any) -> bool:
        return self.rank <= self._other(other)

    def __gt__(self, other: Any) -> bool:
        return self.rank > self._other(other)

    def __ge__(self, other: Any) -> bool:
        return self.rank >= self._other(other)


def _rank(cls: type, member: Any) -> int:
    order = cls.__dict__.get("_order_of")
    if order is None:
        order = {m: i for i, m in enumerate(cls)}
        type.__setattr__(cls, "_order_of", order)
    return order[member]


class Zone(Vocabulary):
    """Horizontal zone of an object (seed 002 §3.5; thresholds ``reasoning.zone_left/right``)."""

    LEFT = "left"
    CENTER = "center"
    RIGHT = "right"


class Tier(Vocabulary):
    """Distance tier of an object (thresholds ``reasoning.near/far``, ``near_m/far_m``). Known tiers are
    ordered by proximity with :meth:`proximity` (far 0 < medium 1 < near 2); ``UNKNOWN`` has no place on
    that scale (``None``): unknown is never far, what it counts as is the decision engine's policy."""

    NEAR = "near"
    MEDIUM = "medium"
    FAR = "far"
    UNKNOWN = "unknown"

    @property
    def proximity(self) -> int | None:
        return {"far": 0, "medium": 1, "near": 2}.get(self.value)

    def _cmp(self, other: Any) -> tuple[int, int]:
        a, b = self.proximity, Tier(other).proximity
        if a is None or b is None:
            raise TypeError("the unknown tier is not ordered: decide what unknown means (never far)")
        return a, b

    def __lt__(self, other: Any) -> bool:
        a, b = self._cmp(other)
        return a < b

    def __le__(self, other: Any) -> bool:
        a, b = self._cmp(other)
        return a <= b

    def __gt__(self, other: Any) -> bool:
        a, b = self._cmp(other)
        return a > b

    def __ge__(self, other: Any) -> bool:
        a, b = self._cmp(other)
        return a >= b


class ProposalKey(Vocabulary):
    """Keys of ``FrameResult.proposals``, in the order the decision engine looks at them."""

    NEARFIELD = "nearfield"  # reasoning: dense metric depth blocks a zone
    FLOOR = "floor"  # reasoning: the floor ahead does not look like floor (appearance check)
    FORWARD_PATH = "forward_path"  # fusion: seed 003 eq. 3.6-3.8
    GRID_DIRECTION = "grid_direction"  # grid: free-corridor direction


class WarningKind(Vocabulary):
    """What a :class:`HazardWarning` is about."""

    COLLISION = "collision"  # collision stage: an object closing in (distance / time to collision)
    GROUND_DROP = "ground_drop"  # stereo_distance: a descending step below the fitted ground


_WARNING_KINDS = frozenset(k.value for k in WarningKind)


# --------------------------------------------------------------------------- helpers


def _float_or_none(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def validate_image(image: Any, name: str = "image") -> np.ndarray:
    """Check that ``image`` is a non-empty 8-bit grayscale or BGR image.

    Raises :class:`InputError` for ``None``, empty, 1-pixel, 4-channel,
    16-bit or float images, naming what was found.
    """
    if image is None:
        raise InputError(f"{name} is None (the frame could not be read)")
    if not isinstance(image, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"{name} must be uint8, got {image.dtype} (convert 16-bit/float images first)")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise InputError(f"{name} must be HxW or HxWx3, got shape {image.shape}")
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise InputError(f"{name} is too small: {image.shape[1]}x{image.shape[0]} pixels")
    return image


# --------------------------------------------------------------------------- Frame


@dataclass
class Frame:
    """One captured frame (or stereo pair).

    Attributes:
        image: ``H x W x 3`` BGR uint8 (or ``H x W`` grayscale); for stereo the left image.
        index: frame number in the source, 0-based (counts skipped frames too).
        timestamp: seconds; media time for files, ``time.monotonic()`` for live sources.
        right: optional right image of a rectified stereo pair, same shape as ``image``.
        source: free-form name of the source (path, URL, camera index).
        raw_size: ``(width, height)`` in pixels as decoded / captured, before any resizing by the source
            (``source.target_width``); ``None`` = unknown, taken as the image's own size. Stereo uses it to
            rescale a calibration that carries no image size of its own.
        decode_error: what the decoder reported for a damaged input (e.g. a truncated JPEG), else ``None``.
        live: the frame comes from a live source (camera, stream); enables the frozen-frame check.
    """

    image: np.ndarray
    index: int = 0
    timestamp: float = 0.0
    right: np.ndarray | None = None
    source: str = ""
    raw_size: tuple[int, int] | None = None
    decode_error: str | None = None
    live: bool = False

    def __post_init__(self) -> None:
        self.image = validate_image(self.image, "image")
        if self.right is not None:
            self.right = validate_image(self.right, "right image")
            if self.right.shape != self.image.shape:
                raise InputError(
                    f"left and right images differ in size: {self.image.shape} vs {self.right.shape}"
                )

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def is_stereo(self) -> bool:
        return self.right is not None


# --------------------------------------------------------------------------- Detections


@dataclass
class Detections:
    """N detected objects, as parallel arrays (the supervision ``Detections`` idea).

    Attributes:
        xyxy: ``(N, 4)`` float32 boxes ``x1, y1, x2, y2`` in frame pixels.
        confidence: ``(N,)`` float32 scores in ``[0, 1]``.
        class_id: ``(N,)`` int64 class indices into ``names``.
        names: label map ``class_id -> name`` of the model that produced them.
        track_id: optional ``(N,)`` int64 tracker ids (``-1`` = untracked).
        distance_m: optional ``(N,)`` float32 metric distance in metres (``NaN`` = unknown).
        xyz_m: optional ``(N, 3)`` float32 position ``X`` (right), ``Y`` (down), ``Z`` (forward along the
            ground) in metres, in the level ego frame of :mod:`clearway.geometry.camera` (``NaN`` = unknown).
        xyz_sigma_m: optional ``(N, 3)`` float32 1-sigma uncertainties of ``xyz_m``, metres.
        data: extra per-detection arrays of length N (e.g. ``"nearness"``, ``"tier"``).

    Index with a boolean mask, an integer array or a slice to get a subset::

        people = dets[dets.class_name == "person"]
    """

    xyxy: np.ndarray
    confidence: np.ndarray
    class_id: np.ndarray
    names: Mapping[int, str] = field(default_factory=dict)
    track_id: np.ndarray | None = None
    distance_m: np.ndarray | None = None
    data: dict[str, np.ndarray] = field(default_factory=dict)
    xyz_m: np.ndarray | None = None
    xyz_sigma_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xyxy = np.asarray(self.xyxy, dtype=np.float32).reshape(-1, 4)
        n = len(self.xyxy)
        self.confidence = np.asarray(self.confidence, dtype=np.float32).reshape(-1)
        self.class_id = np.asarray(self.class_id, dtype=np.int64).reshape(-1)
        if len(self.confidence) != n or len(self.class_id) != n:
            raise InputError(
                f"Detections arrays disagree in length: xyxy {n}, confidence "
                f"{len(self.confidence)}, class_id {len(self.class_id)}"
            )
        if n and not np.isfinite(self.xyxy).all():
            raise InputError("Detections.xyxy contains NaN or infinite coordinates")
        if n and ((self.xyxy[:, 2] < self.xyxy[:, 0]) | (self.xyxy[:, 3] < self.xyxy[:, 1])).any():
            raise InputError("Detections.xyxy has inverted boxes (x2 < x1 or y2 < y1)")
        if self.track_id is not None:
            self.track_id = np.asarray(self.track_id, dtype=np.int64).reshape(-1)
            if len(self.track_id) != n:
                raise InputError(f"track_id has length {len(self.track_id)}, expected {n}")
        if self.distance_m is not None:
            self.distance_m = np.asarray(self.distance_m, dtype=np.float32).reshape(-1)
            if len(self.distance_m) != n:
                raise InputError(f"distance_m has length {len(self.distance_m)}, expected {n}")
        for name in ("xyz_m", "xyz_sigma_m"):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=np.float32).reshape(-1, 3)
                if len(value) != n:
                    raise InputError(f"{name} has length {len(value)}, expected {n}")
                setattr(self, name, value)
        for key, value in list(self.data.items()):
            value = np.asarray(value)
            if len(value) != n:
                raise InputError(f"data[{key!r}] has length {len(value)}, expected {n}")
            self.data[key] = value
        self.names = dict(self.names)

    @classmethod
    def empty(cls, names: Mapping[int, str] | None = None) -> Detections:
        return cls(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64), names or {})

    def __len__(self) -> int:
        return len(self.xyxy)

    def __getitem__(self, index: Any) -> Detections:
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        index = np.asarray(index) if not isinstance(index, slice) else index
        if isinstance(index, np.ndarray) and index.dtype == bool and len(index) != len(self):
            raise InputError(f"boolean mask of length {len(index)} for {len(self)} detections")
        return Detections(
            xyxy=self.xyxy[index],
            confidence=self.confidence[index],
            class_id=self.class_id[index],
            names=self.names,
            track_id=None if self.track_id is None else self.track_id[index],
            distance_m=None if self.distance_m is None else self.distance_m[index],
            data={k: v[index] for k, v in self.data.items()},
            xyz_m=None if self.xyz_m is None else self.xyz_m[index],
            xyz_sigma_m=None if self.xyz_sigma_m is None else self.xyz_sigma_m[index],
        )

    def __iter__(self) -> Iterator[Detections]:
        for i in range(len(self)):
            yield self[i]

    @property
    def class_name(self) -> np.ndarray:
        """``(N,)`` array of class names (``"class_<id>"`` for ids missing from ``names``)."""
        return np.array([self.names.get(int(c), f"class_{int(c)}") for c in self.class_id], dtype=object)

    @property
    def center(self) -> np.ndarray:
        """``(N, 2)`` box centres ``cx, cy`` in pixels."""
        return np.stack([(self.xyxy[:, 0] + self.xyxy[:, 2]) / 2, (self.xyxy[:, 1] + self.xyxy[:, 3]) / 2], axis=1)

    @property
    def area(self) -> np.ndarray:
        return (self.xyxy[:, 2] - self.xyxy[:, 0]) * (self.xyxy[:, 3] - self.xyxy[:, 1])

    @classmethod
    def merge(cls, parts: Sequence[Detections]) -> Detections:
        """Concatenate several ``Detections`` (their label maps are merged)."""
        parts = [p for p in parts if p is not None]
        if not parts:
            return cls.empty()
        names: dict[int, str] = {}
        for p in parts:
            names.update(p.names)

        def cat(attr: str) -> np.ndarray | None:
            values = [getattr(p, attr) for p in parts]
            if all(v is None for v in values):
                return None
            fill = -1 if attr == "track_id" else np.nan
            if attr in ("xyz_m", "xyz_sigma_m"):
                return np.concatenate([np.full((len(p), 3), np.nan) if v is None else v
                                       for p, v in zip(parts, values)])
            return np.concatenate([np.full(len(p), fill) if v is None else v for p, v in zip(parts, values)])

        keys = set().union(*(p.data.keys() for p in parts))
        data = {k: np.concatenate([p.data[k] for p in parts]) for k in keys if all(k in p.data for p in parts)}
        return cls(
            xyxy=np.concatenate([p.xyxy for p in parts]),
            confidence=np.concatenate([p.confidence for p in parts]),
            class_id=np.concatenate([p.class_id for p in parts]),
            names=names,
            track_id=cat("track_id"),
            distance_m=cat("distance_m"),
            data=data,
            xyz_m=cat("xyz_m"),
            xyz_sigma_m=cat("xyz_sigma_m"),
        )

    def to_list(self) -> list[dict[str, Any]]:
        """JSON-ready list of per-object records."""
        out = []
        names = self.class_name
        for i in range(len(self)):
            rec: dict[str, Any] = {
                "xyxy": [round(float(v), 2) for v in self.xyxy[i]],
                "confidence": round(float(self.confidence[i]), 4),
                "class_id": int(self.class_id[i]),
                "class_name": str(names[i]),
            }
            if self.track_id is not None:
                rec["track_id"] = int(self.track_id[i])
            if self.distance_m is not None:
                rec["distance_m"] = _float_or_none(self.distance_m[i])
            for name in ("xyz_m", "xyz_sigma_m"):
                value = getattr(self, name)
                if value is not None:
                    rec[name] = None if not np.isfinite(value[i]).all() else \
                        [round(float(v), 3) for v in value[i]]
            for k, v in self.data.items():
                item = v[i]
                rec[k] = item.item() if isinstance(item, np.generic) else item
                if isinstance(rec[k], float) and math.isnan(rec[k]):
                    rec[k] = None
            out.append(rec)
        return out

    @classmethod
    def from_list(cls, records: Sequence[Mapping[str, Any]]) -> Detections:
        names = {int(r["class_id"]): str(r.get("class_name", r["class_id"])) for r in records}
        has_track = any("track_id" in r for r in records)
        has_dist = any("distance_m" in r for r in records)

        def xyz(name: str) -> np.ndarray | None:
            if not any(name in r for r in records):
                return None
            return np.array([[np.nan] * 3 if r.get(name) is None else r[name] for r in records],
                            np.float32).reshape(-1, 3)

        return cls(
            xyxy=np.array([r["xyxy"] for r in records], np.float32).reshape(-1, 4),
            confidence=[r["confidence"] for r in records],
            class_id=[r["class_id"] for r in records],
            names=names,
            track_id=[r.get("track_id", -1) for r in records] if has_track else None,
            distance_m=[np.nan if r.get("distance_m") is None else r["distance_m"] for r in records]
            if has_dist
            else None,
            xyz_m=xyz("xyz_m"),
            xyz_sigma_m=xyz("xyz_sigma_m"),
        )


# --------------------------------------------------------------------------- depth & disparity


@dataclass
class DepthMap:
    """Dense depth for one frame, at frame resolution.

    Attributes:
        nearness: ``H x W`` float32 in ``[0, 1]``, **1 = near**, 0 = far (relative).
        metric_m: optional ``H x W`` float32 metric depth in metres, ``NaN`` = unknown.
        uncertainty: optional ``H x W`` float32 per-pixel sigma, in nearness units.
        source: name of the model or method that produced it.
    """

    nearness: np.ndarray
    metric_m: np.ndarray | None = None
    uncertainty: np.ndarray | None = None
    source: str = ""

    def __post_init__(self) -> None:
        self.nearness = np.asarray(self.nearness, dtype=np.float32)
        if self.nearness.ndim != 2 or self.nearness.size == 0:
            raise InputError(f"DepthMap.nearness must be a non-empty HxW array, got shape {self.nearness.shape}")
        if not np.isfinite(self.nearness).all():
            raise InputError("DepthMap.nearness contains NaN or infinite values")
        if self.nearness.min() < 0 or self.nearness.max() > 1:
            raise InputError(
                f"DepthMap.nearness must lie in [0, 1], got [{self.nearness.min():.3g}, {self.nearness.max():.3g}]"
            )
        for name in ("metric_m", "uncertainty"):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=np.float32)
                if value.shape != self.nearness.shape:
                    raise InputError(f"DepthMap.{name} has shape {value.shape}, expected {self.nearness.shape}")
                setattr(self, name, value)

    @property
    def shape(self) -> tuple[int, int]:
        return self.nearness.shape  # type: ignore[return-value]


@dataclass
class Disparity:
    """A dense disparity map of a rectified stereo pair, in left-image pixels.

    Attributes:
        values: ``H x W`` float32 disparity in pixels (``x_left - x_right``).
        valid: ``H x W`` bool mask of trustworthy pixels; invalid pixels have no depth.
        focal_px: focal length of the rectified left camera, pixels.
        baseline_m: stereo baseline, metres (> 0).
        doffs: disparity offset in pixels (Middlebury's ``doffs``; 0 for KITTI and most rigs).
        num_disparities: the searched range in px (``None`` = not known); a disparity at its top may be
            a nearer scene clipped to the range.
    """

    values: np.ndarray
    valid: np.ndarray
    focal_px: float
    baseline_m: float
    doffs: float = 0.0
    num_disparities: int | None = None

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float32)
        self.valid = np.asarray(self.valid, dtype=bool)
        if self.values.ndim != 2 or self.values.shape != self.valid.shape:
            raise InputError(f"Disparity values {self.values.shape} and valid {self.valid.shape} must be equal HxW")
        if not (self.focal_px > 0 and self.baseline_m > 0):
            raise InputError(f"focal_px and baseline_m must be positive, got {self.focal_px}, {self.baseline_m}")
        self.valid = self.valid & np.isfinite(self.values) & (self.values + self.doffs > 0)

    def depth_m(self) -> np.ndarray:
        """Metric depth ``Z = f * B / (d + doffs)`` in metres; ``NaN`` where invalid."""
        z = np.full(self.values.shape, np.nan, dtype=np.float32)
        d = self.values[self.valid] + self.doffs
        z[self.valid] = (self.focal_px * self.baseline_m) / d
        return z

    @property
    def coverage(self) -> float:
        """Fraction of valid pixels."""
        return float(self.valid.mean()) if self.valid.size else 0.0


# --------------------------------------------------------------------------- grid


@dataclass
class ObstacleGrid:
    """A ``rows x cols`` binary obstacle matrix over the frame (row-major, row 0 at top).

    Cell ``(r, c)`` covers image rows ``[r*H/rows, (r+1)*H/rows)`` and columns
    ``[c*W/cols, (c+1)*W/cols)``.

    Attributes:
        occupancy: ``rows x cols`` bool, True = obstacle in that cell.
        nearest_m: optional ``rows x cols`` float32 nearest obstacle distance in the
            cell, metres (``NaN`` = unknown or empty).
    """

    occupancy: np.ndarray
    nearest_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.occupancy = np.asarray(self.occupancy, dtype=bool)
        if self.occupancy.ndim != 2:
            raise InputError(f"ObstacleGrid.occupancy must be 2-D, got shape {self.occupancy.shape}")
        rows, cols = self.occupancy.shape
        if not (1 <= rows <= 64 and 1 <= cols <= 64):
            raise InputError(f"grid size must be 1..64 x 1..64, got {rows}x{cols}")
        if self.nearest_m is not None:
            self.nearest_m = np.asarray(self.nearest_m, dtype=np.float32)
            if self.nearest_m.shape != self.occupancy.shape:
                raise InputError(f"nearest_m has shape {self.nearest_m.shape}, expected {self.occupancy.shape}")

    @property
    def rows(self) -> int:
        return int(self.occupancy.shape[0])

    @property
    def cols(self) -> int:
        return int(self.occupancy.shape[1])

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"rows": self.rows, "cols": self.cols, "cells": self.occupancy.astype(int).tolist()}
        if self.nearest_m is not None:
            d["nearest_m"] = [[_float_or_none(v) for v in row] for row in self.nearest_m]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ObstacleGrid:
        near = d.get("nearest_m")
        return cls(
            np.array(d["cells"], dtype=bool).reshape(d["rows"], d["cols"]),
            None if near is None else np.array([[np.nan if v is None else v for v in r] for r in near], np.float32),
        )


# --------------------------------------------------------------------------- decisions & warnings


class Action(Vocabulary):
    """Navigation commands, from every seed's vocabulary in one set (not ordered: urgency is
    :class:`Severity`)."""

    FORWARD = "forward"  # path clear / SAFE_FORWARD
    CAUTION = "caution"  # CAUTION_FORWARD: go on slowly
    SLIGHT_LEFT = "slight_left"  # advisory step to the left
    SLIGHT_RIGHT = "slight_right"
    TURN_LEFT = "turn_left"
    TURN_RIGHT = "turn_right"
    STOP = "stop"  # hazard, STOP_TURN, perception lost


class Severity(enum.IntEnum):
    """How urgent a decision or warning is; higher is more urgent."""

    INFO = 0
    ADVISORY = 1
    WARNING = 2
    CRITICAL = 3


@dataclass
class Decision:
    """The navigation decision for one frame.

    Attributes:
        action: what to do.
        message: the short human sentence (what speech says).
        reasons: why, one entry per rule or object that contributed.
        severity: urgency; CRITICAL may interrupt speech.
        rule: name of the rule that decided (e.g. ``"ground_hazard"``, ``"perception_lost"``).
    """

    action: Action
    message: str
    reasons: tuple[str, ...] = ()
    severity: Severity = Severity.INFO
    rule: str = ""

    def __post_init__(self) -> None:
        self.action = Action(self.action)
        self.severity = Severity(self.severity)
        self.reasons = tuple(self.reasons)

    @classmethod
    def safe_stop(cls, reason: str, rule: str = "fail_safe") -> Decision:
        """The fail-safe decision used when perception is stale or failing."""
        return cls(Action.STOP, "Stop. Perception lost.", (reason,), Severity.CRITICAL, rule)

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action.value,
            "message": self.message,
            "reasons": list(self.reasons),
            "severity": self.severity.name.lower(),
            "rule": self.rule,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Decision:
        return cls(Action(d["action"]), d["message"], tuple(d.get("reasons", ())),
                   Severity[d.get("severity", "info").upper()], d.get("rule", ""))


class WarningLevel(OrderedVocabulary):
    """Hazard-warning levels drawn green / amber / red, ordered ``SAFE < CAUTION < WARNING``."""

    SAFE = "safe"
    CAUTION = "caution"
    WARNING = "warning"


@dataclass
class HazardWarning:
    """A warning about one hazard (a collision, a ground drop, lost perception), with its level.

    Attributes:
        kind: a :class:`WarningKind` (``"collision"``, ``"ground_drop"``); a user stage's own kind stays a
            plain string (the decision engine weighs it like a collision warning).
        level: a :class:`WarningLevel`, SAFE < CAUTION < WARNING.
        message: short human text.
        object_index: index into the frame's ``Detections`` (``None`` if not about one object).
        track_id: tracker id of the object, if tracked.
        distance_m: distance to the hazard, metres.
        ttc_s: time to collision, seconds.
    """

    kind: WarningKind | str
    level: WarningLevel
    message: str = ""
    object_index: int | None = None
    track_id: int | None = None
    distance_m: float | None = None
    ttc_s: float | None = None

    def __post_init__(self) -> None:
        if self.kind in _WARNING_KINDS:
            self.kind = WarningKind(self.kind)
        elif not isinstance(self.kind, str) or not self.kind:
            raise InputError(f"HazardWarning.kind must be a WarningKind or a non-empty name, got {self.kind!r}")
        self.level = WarningLevel(self.level)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "level": self.level.value,
            "message": self.message,
            "object_index": self.object_index,
            "track_id": self.track_id,
            "distance_m": _float_or_none(self.distance_m),
            "ttc_s": _float_or_none(self.ttc_s),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> HazardWarning:
        return cls(**{k: d.get(k) for k in ("kind", "level", "message", "object_index", "track_id",
                                             "distance_m", "ttc_s")})


@dataclass
class StageError:
    """An exception raised by one stage on one frame (the loop goes on)."""

    stage: str
    error_type: str
    message: str

    def to_dict(self) -> dict[str, str]:
        return {"stage": self.stage, "type": self.error_type, "message": self.message}


# --------------------------------------------------------------------------- FrameResult


@dataclass(frozen=True)
class Writers:
    """Who writes one :class:`FrameResult` field: the owner first, then any hand-over, in run order."""

    writers: tuple[str, ...]
    note: str = ""

    @property
    def owner(self) -> str:
        return self.writers[0]


FIELD_WRITERS: dict[str, Writers] = {
    "detections": Writers(("detector",)),
    "detections.track_id": Writers(("detector",), "the tracker inside the detector stage"),
    "detections.distance_m": Writers(("stereo_distance", "geometry"),
                                     "geometry combines stereo with its own, stereo's kept in data.stereo_distance_m"),
    "detections.xyz_m": Writers(("geometry",)),
    "detections.xyz_sigma_m": Writers(("geometry",)),
    "detections.data.disparity_px": Writers(("stereo_distance",)),
    "detections.data.valid_px": Writers(("stereo_distance",)),
    "detections.data.distance_sigma_m": Writers(("stereo_distance", "geometry"), "follows distance_m"),
    "detections.data.stereo_distance_m": Writers(("geometry",)),
    "detections.data.distance_method": Writers(("geometry",)),
    "detections.data.x_left_m": Writers(("geometry",)),
    "detections.data.x_right_m": Writers(("geometry",)),
    "detections.data.in_path": Writers(("geometry",)),
    "detections.data.above_horizon": Writers(("geometry",)),
    "detections.data.ttc_s": Writers(("geometry",)),
    "detections.data.zone": Writers(("reasoning",)),
    "detections.data.tier": Writers(("reasoning",)),
    "detections.data.nearness": Writers(("reasoning",)),
    "score_map": Writers(("detector",)),
    "depth": Writers(("depth", "stereo_distance"), "stereo_distance only when no depth stage filled it"),
    "disparity": Writers(("stereo",)),
    "obstacle_map": Writers(("stereo_distance", "fusion"), "fusion replaces the stereo map"),
    "grid_raw": Writers(("grid",)),
    "grid": Writers(("grid", "pipeline"), "the pipeline: all-blocked on a blind or failed frame"),
    f"proposals.{ProposalKey.NEARFIELD.value}": Writers(("reasoning",)),
    f"proposals.{ProposalKey.FLOOR.value}": Writers(("reasoning",)),
    f"proposals.{ProposalKey.FORWARD_PATH.value}": Writers(("fusion",)),
    f"proposals.{ProposalKey.GRID_DIRECTION.value}": Writers(("grid",)),
    "decision": Writers(("reasoning", "pipeline"), "the pipeline: fail-safe STOP"),
    f"warnings.{WarningKind.GROUND_DROP.value}": Writers(("stereo_distance",)),
    f"warnings.{WarningKind.COLLISION.value}": Writers(("collision",)),
}
"""The writer of every field stages exchange (``proposals.<key>``, ``warnings.<kind>`` and
``detections.<array>`` / ``detections.data.<key>`` name parts of a field); see :class:`FrameResult`."""


@dataclass
class FrameResult:
    """Everything the pipeline produced for one frame; stages fill it in turn.

    Each field has one writer, the stage named below (:data:`FIELD_WRITERS` is the same table as
    data, checked against a real run of every preset by ``tests/test_contract.py``). Where a second
    stage writes a field it is a documented hand-over, always in run order:

    ================  ===================  ==========================================================
    field             written by           contents
    ================  ===================  ==========================================================
    frame             (the source)         the input frame (not serialised)
    detections        detector             objects (``None`` if no detector ran); per-object arrays are
                                           added by later stages: ``distance_m`` by stereo_distance,
                                           then geometry (which keeps stereo's in
                                           ``data["stereo_distance_m"]``), ``xyz_m`` by geometry,
                                           ``data["zone"/"tier"/"nearness"]`` by reasoning
    score_map         detector             ``h x w`` float32 class-probability map of a dense/grid
                                           detector (FOMO-style), covering the whole frame; 1 = object
    depth             depth                dense depth; hand-over: stereo_distance fills it (source
                                           ``"stereo"``) only when no depth stage did
    disparity         stereo               stereo disparity (``None`` if not stereo)
    obstacle_map      stereo_distance      ``H x W`` float32 obstacle likelihood in [0, 1] at frame
                                           resolution (stereo: pixels above the ground); hand-over:
                                           fusion replaces it with the seed 003 fused map
    grid_raw          grid                 the obstacle grid of this frame alone
    grid              grid                 the temporally smoothed grid (what decisions use);
                                           hand-over: the pipeline makes it all-blocked on a blind or
                                           failed frame
    proposals         one stage per key    sub-system decisions before the engine merges them, keyed
                                           by :class:`ProposalKey`: ``nearfield`` and ``floor``
                                           reasoning, ``forward_path`` fusion, ``grid_direction`` grid
    decision          reasoning            the navigation decision; hand-over: the pipeline's
                                           fail-safe STOP (camera blocked, stage failed, stereo down)
    warnings          one stage per kind   hazard warnings, appended: ``ground_drop`` by
                                           stereo_distance, ``collision`` by collision
    timings           (each stage)         per-stage wall time in **milliseconds** (``"total"``)
    errors            (the pipeline)       stage errors on this frame
    extras            (each stage)         small JSON-serialisable facts, each stage its own keys
    ================  ===================  ==========================================================
    """

    frame: Frame
    detections: Detections | None = None
    depth: DepthMap | None = None
    disparity: Disparity | None = None
    obstacle_map: np.ndarray | None = None
    score_map: np.ndarray | None = None
    grid_raw: ObstacleGrid | None = None
    grid: ObstacleGrid | None = None
    proposals: dict[str, Decision] = field(default_factory=dict)
    decision: Decision | None = None
    warnings: list[HazardWarning] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    errors: list[StageError] = field(default_factory=list)
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.errors

    def to_dict(self) -> dict[str, Any]:
        """The versioned JSON record of this frame (images and dense maps are left out)."""
        return {
            "schema": SCHEMA_VERSION,
            "frame": self.frame.index,
            "timestamp": round(float(self.frame.timestamp), 6),
            "size": [self.frame.width, self.frame.height],
            "detections": None if self.detections is None else self.detections.to_list(),
            "grid_raw": None if self.grid_raw is None else self.grid_raw.to_dict(),
            "grid": None if self.grid is None else self.grid.to_dict(),
            "proposals": {k: v.to_dict() for k, v in self.proposals.items()},
            "decision": None if self.decision is None else self.decision.to_dict(),
            "warnings": [w.to_dict() for w in self.warnings],
            "timings_ms": {k: round(float(v), 4) for k, v in self.timings.items()},
            "errors": [e.to_dict() for e in self.errors],
            "extras": self.extras,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], image: np.ndarray | None = None) -> FrameResult:
        """Rebuild a result from its JSON record (with a blank image of the recorded size)."""
        if d.get("schema") != SCHEMA_VERSION:
            raise InputError(f"unsupported record schema {d.get('schema')!r}, expected {SCHEMA_VERSION}")
        w, h = d["size"]
        img = image if image is not None else np.zeros((h, w, 3), np.uint8)
        return cls(
            frame=Frame(img, index=d["frame"], timestamp=d["timestamp"]),
            detections=None if d.get("detections") is None else Detections.from_list(d["detections"]),
            grid_raw=None if d.get("grid_raw") is None else ObstacleGrid.from_dict(d["grid_raw"]),
            grid=None if d.get("grid") is None else ObstacleGrid.from_dict(d["grid"]),
            proposals={k: Decision.from_dict(v) for k, v in d.get("proposals", {}).items()},
            decision=None if d.get("decision") is None else Decision.from_dict(d["decision"]),
            warnings=[HazardWarning.from_dict(w) for w in d.get("warnings", [])],
            timings=dict(d.get("timings_ms", {})),
            errors=[StageError(e["stage"], e["type"], e["message"]) for e in d.get("errors", [])],
            extras=dict(d.get("extras", {})),
        )
