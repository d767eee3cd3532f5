"""The :class:`Detector` interface shared by every detector family, and its options.

A detector turns a BGR ``uint8`` frame into :class:`~clearway.types.Detections` in pixels of
that frame. The work is split in three public steps (timed separately by the stage):
``preprocess(image) -> Prepared``, ``infer(inputs) -> outputs``,
``postprocess(outputs, prepared) -> Detections``; ``detect(image)`` runs all three.
Options common to all families (confidence, class allow-list and renaming, box dilation,
grayscale input, ``max_det``) are applied in :meth:`Detector.finish`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ..config import DetectorConfig, check_fields, field_default
from ..errors import ConfigError, InputError
from ..runtime import PixelQuantizer, Session, TensorSpec, pixel_quantizer, pixels_to_real
from ..types import Detections, validate_image

RELEVANT_CLASSES = ("person", "bicycle", "car", "motorcycle", "bus", "truck")
"""Seed 003 eq. 3.4, ``C_relevant``: the obstacle classes kept for navigation."""


_CONFIG_OWNED = ("conf", "iou", "max_det", "dilate")
"""Options that are :class:`~clearway.config.DetectorConfig` fields: defaults and checks live there."""


@dataclass
class DetectorOptions:
    """Options common to every family (the config-owned ones take their defaults and checks from
    :class:`~clearway.config.DetectorConfig`; :meth:`from_config` builds them from that section).

    Attributes:
        conf: keep detections with confidence >= ``conf``.
        iou: NMS IoU threshold (families that run NMS themselves).
        max_det: keep at most this many detections (highest confidence first).
        classes: allow-list of class names (``None`` = all), e.g. :data:`RELEVANT_CLASSES`.
        class_map: rename classes, ``{"truck": "car"}``; renamed classes share the target's id.
        dilate: grow every box by this fraction of its width/height (seed 003 Alg. 2, alpha = 0.1):
            each side moves out by ``dilate * size / 2``; the box is clipped to the frame.
        grayscale: convert the frame to gray (and back to 3 channels) before inference, as seed 000.
        input_size: model input side (or ``(h, w)``) for models with a dynamic input size.
        multi_label: YOLO heads: keep every class above ``conf`` per candidate (``ultralytics val``).
    """

    conf: float = field_default(DetectorConfig, "conf")
    iou: float = field_default(DetectorConfig, "iou")
    max_det: int = field_default(DetectorConfig, "max_det")
    classes: Sequence[str] | None = None
    class_map: Mapping[str, str] = field(default_factory=dict)
    dilate: float = field_default(DetectorConfig, "dilate")
    grayscale: bool = False
    input_size: int | tuple[int, int] | None = None
    multi_label: bool = False

    def __post_init__(self) -> None:
        check_fields(DetectorConfig, "detector", **{k: getattr(self, k) for k in _CONFIG_OWNED})

    @classmethod
    def from_config(cls, cfg: DetectorConfig) -> DetectorOptions:
        """The options a (validated) ``[detector]`` section asks for."""
        return cls(conf=cfg.conf, iou=cfg.iou, max_det=cfg.max_det, classes=cfg.classes,
                   class_map=dict(cfg.class_map), dilate=cfg.dilate, grayscale=cfg.grayscale,
                   input_size=cfg.input_size)


@dataclass
class Prepared:
    """A pre-processed frame: model inputs plus what post-processing needs to map back."""

    inputs: list[np.ndarray]
    src_hw: tuple[int, int]
    geometry: Any = None


def dilate_boxes(xyxy: np.ndarray, alpha: float, hw: tuple[int, int] | None = None) -> np.ndarray:
    """Grow ``(N, 4)`` boxes by ``alpha`` of their size (``alpha/2`` per side), clipped to ``hw``."""
    b = np.asarray(xyxy, np.float32).reshape(-1, 4).copy()
    if alpha:
        grow = (b[:, 2:] - b[:, :2]) * (alpha / 2)
        b[:, :2] -= grow
        b[:, 2:] += grow
    if hw is not None:
        b[:, [0, 2]] = b[:, [0, 2]].clip(0, hw[1])
        b[:, [1, 3]] = b[:, [1, 3]].clip(0, hw[0])
    return b


def check_image(image: Any) -> np.ndarray:
    """Validate a frame (see :func:`clearway.types.validate_image`) and return it as 3-channel BGR."""
    image = validate_image(image, "detector input image")
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return image


def input_layout(spec: TensorSpec) -> tuple[str, int | None, int | None]:
    """``("nchw"|"nhwc", H, W)`` of a 4-D image input (``None`` for dynamic sizes)."""
    shape = spec.shape
    if len(shape) != 4:
        raise InputError(f"input '{spec.name}' is not a 4-D image tensor: {list(shape)}")
    if shape[1] in (1, 3) and shape[3] not in (1, 3):
        layout, h, w = "nchw", shape[2], shape[3]
    else:
        layout, h, w = "nhwc", shape[1], shape[2]
    return layout, (h if h > 0 else None), (w if w > 0 else None)


class Detector(ABC):
    """Base class: one model session, a label map and :class:`DetectorOptions`.

    Attributes:
        family: family name (``"yolo"``, ``"ssd"``, ...).
        names: label map ``class_id -> name`` of the detections returned (after ``class_map``).
        score_map: dense families: ``h x w`` float32 probability map of the last frame, else ``None``.
        session: the runtime session (``None`` for the ultralytics backend).
    """

    family = ""
    dense = False
    fast_io = True
    """Exact fast paths of 8-bit models: feed the input's stored values straight from the pixels
    (:func:`~clearway.runtime.pixel_quantizer`) and, for families with ``stored_outputs``, decode the
    stored output codes; ``False`` takes the general float path (the same detections)."""
    stored_outputs = False

    def __init__(self, session: Session | None, names: Mapping[int, str], options: DetectorOptions | None = None):
        self.session = session
        self.options = options or DetectorOptions()
        self.model_names = {int(k): str(v) for k, v in names.items()}
        self.score_map: np.ndarray | None = None
        self._build_class_tables()

    # ------------------------------------------------------------------ class options
    def _build_class_tables(self) -> None:
        names = dict(self.model_names)
        known = set(names.values())
        opts = self.options
        if opts.classes is not None:
            missing = [c for c in opts.classes if c not in known]
            if missing:
                raise ConfigError(f"detector classes {missing} are not in the model's label map "
                                  f"({len(known)} names, e.g. {sorted(known)[:8]})")
        self._allowed = None if opts.classes is None else {k for k, v in names.items() if v in set(opts.classes)}
        # remap: ids renamed to an existing name take that name's (first) id; new names get new ids
        remap: dict[int, int] = {}
        out_names = dict(names)
        by_name: dict[str, int] = {}
        for k in sorted(names):
            by_name.setdefault(names[k], k)
        for src, dst in (opts.class_map or {}).items():
            if src not in known:
                raise ConfigError(f"class_map key '{src}' is not in the model's label map")
            if dst not in by_name:
                new_id = max(out_names, default=-1) + 1
                by_name[dst] = new_id
                out_names[new_id] = dst
            for k, v in names.items():
                if v == src:
                    remap[k] = by_name[dst]
                    out_names.pop(k, None)
        self._remap = remap
        self.names = out_names

    # ------------------------------------------------------------------ the three steps
    def prepare_image(self, image: Any) -> np.ndarray:
        """Validated 3-channel BGR frame (gray when ``options.grayscale``)."""
        image = check_image(image)
        if self.options.grayscale:
            image = cv2.cvtColor(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
        return image

    @abstractmethod
    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        """Validate the frame and build the model inputs (real values)."""

    def image_tensor(self, rgb: np.ndarray, scale: float = 1 / 255, offset: float = 0.0) -> np.ndarray:
        """``H x W x 3`` uint8 model-size image -> the input tensor for ``pixel * scale + offset``:
        its stored values where that is exact and ``fast_io`` is on, else float32 (``self.layout``)."""
        spec = self.session.inputs[0]
        quantizers: dict[tuple[float, float], PixelQuantizer | None] = self.__dict__.setdefault("_quantizers", {})
        if (scale, offset) not in quantizers:
            quantizers[(scale, offset)] = pixel_quantizer(spec, scale, offset)
        q = quantizers[(scale, offset)] if self.fast_io else None
        if q is None:
            return to_float_image(rgb, spec, self.layout, scale, offset)
        return q.tensor(rgb, self.layout)

    def infer(self, inputs: list[np.ndarray]) -> list[np.ndarray]:
        """Run the model on the inputs ``preprocess`` built (stored values when their dtype is the
        tensor's storage dtype, else real values); outputs dequantised unless ``stored_outputs``."""
        assert self.session is not None
        stored = all(s.quantized and np.asarray(x).dtype == s.dtype for x, s in zip(inputs, self.session.inputs))
        return self.session.run(inputs, quantized_inputs=stored,
                                quantized_outputs=self.fast_io and self.stored_outputs)

    @abstractmethod
    def decode(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        """Model outputs -> detections in source pixels, using the model's class ids."""

    def postprocess(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        return self.finish(self.decode(outputs, prepared), prepared.src_hw)

    def detect(self, image_bgr: np.ndarray) -> Detections:
        """Detect objects in a BGR (or gray) ``uint8`` frame; boxes in its pixels."""
        prepared = self.preprocess(image_bgr)
        return self.postprocess(self.infer(prepared.inputs), prepared)

    __call__ = detect

    def finish(self, dets: Detections, hw: tuple[int, int]) -> Detections:
        """Apply conf, allow-list, class remap, dilation and ``max_det`` (in that order)."""
        opts = self.options
        keep = dets.confidence >= opts.conf
        if self._allowed is not None:
            keep &= np.isin(dets.class_id, list(self._allowed))
        dets = dets[np.nonzero(keep)[0]]
        order = np.argsort(-dets.confidence, kind="stable")[: opts.max_det]
        dets = dets[order]
        class_id = dets.class_id.copy()
        for src, dst in self._remap.items():
            class_id[dets.class_id == src] = dst
        xyxy = dilate_boxes(dets.xyxy, opts.dilate, hw) if opts.dilate else dets.xyxy
        return Detections(xyxy, dets.confidence, class_id, self.names, data=dets.data)

    def describe(self) -> str:
        s = f"{self.family} detector, {len(self.model_names)} classes"
        return s + ("" if self.session is None else "\n" + self.session.describe())

    def close(self) -> None:
        self.session = None


def to_float_image(image: np.ndarray, spec: TensorSpec, layout: str, scale: float = 1 / 255,
                   offset: float = 0.0) -> np.ndarray:
    """HxWx3 uint8 -> a ``[1, ...]`` float32 tensor in ``layout`` holding ``pixel * scale + offset``."""
    x = pixels_to_real(image, scale, offset)[None]
    if layout == "nchw":
        x = x.transpose(0, 3, 1, 2)
    return np.ascontiguousarray(x)
