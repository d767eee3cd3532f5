"""Monocular depth models behind one interface: ``DepthEstimator.estimate(image_bgr) -> DepthMap``.

The model's facts (input size, colour order, normalisation, output convention) come from
its :class:`~clearway.depth.specs.DepthModelSpec`; the maths from
:mod:`clearway.depth.normalise` and :mod:`clearway.depth.uncertainty`; inference from
:func:`clearway.runtime.open_session` (ONNX Runtime or LiteRT, quantisation handled there).

The returned :class:`~clearway.types.DepthMap` is at the image's resolution:

* ``nearness``: normalised inverse depth in ``[0, 1]``, 1 = near (min-max or percentile);
* ``metric_m``: metres, only for metric models (FastDepth), ``NaN`` where unknown;
* ``uncertainty``: per-pixel sigma over the passes in nearness units (zeros for one pass,
  ``1.0`` at pixels whose depth is unknown).

Post-processing runs at the model's output resolution (224 x 224 for FastDepth): the range
``(lo, hi)`` (min-max or percentiles), nearness and sigma are computed there and the finished
maps are resized to the frame once (nearness and sigma bicubically, clipped to their ranges; metres
bilinearly; unknown pixels by nearest neighbour). The frame goes to the network size as its spec
says (``DepthModelSpec.downscale``: bilinear for FastDepth, box filter for the others). 8-bit
models whose input quantisation makes it exact are fed the stored pixel values directly
(:func:`clearway.runtime.pixel_quantizer`, e.g. FastDepth's uint8 ``/255`` input is the pixels
themselves).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import MutableMapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..config import DepthConfig, field_default
from ..errors import ConfigError, InputError, ModelError
from ..runtime import PixelQuantizer, pixel_quantizer, quantize
from ..types import DepthMap, validate_image
from . import normalise as nz
from .specs import DepthModelSpec, check_input_shape, recognise_spec, squeeze_output
from .uncertainty import (
    TTAParams,
    apply_tta,
    dropout_nodes,
    enable_mc_dropout,
    invert_tta,
    mc_statistics,
    tta_schedule,
)

UNKNOWN_SIGMA = 1.0
"""Sigma given to pixels whose depth is unknown (non-finite model output)."""


def _add(timings: MutableMapping[str, float] | None, key: str, t0: float) -> float:
    t1 = time.perf_counter()
    if timings is not None:
        timings[key] = timings.get(key, 0.0) + (t1 - t0) * 1e3
    return t1


class DepthEstimator:
    """One loaded depth model with its spec, normalisation and uncertainty settings.

    Args:
        session: an opened runtime session (one image input, one depth output).
        spec: the model family's spec.
        normalise: ``"minmax"`` (seeds) or ``"percentile"`` (robust to hot pixels).
        percentile: ``(lo, hi)`` percentiles for ``"percentile"``.
        passes: N stochastic passes for uncertainty (1 = one deterministic pass, sigma 0).
        uncertainty: ``"auto"`` (MC dropout if the ONNX graph has Dropout, else TTA),
            ``"mc_dropout"`` or ``"tta"``.
        mc_session: session of the dropout-active graph (required for ``"mc_dropout"``).
        seed: seed of the TTA schedule (the same augmentations every frame).
    """

    def __init__(self, session: Any, spec: DepthModelSpec, *,
                 normalise: Literal["minmax", "percentile"] = field_default(DepthConfig, "normalise"),
                 percentile: tuple[float, float] = field_default(DepthConfig, "percentile"),
                 passes: int = field_default(DepthConfig, "passes"),
                 uncertainty: Literal["auto", "mc_dropout", "tta"] = "tta", mc_session: Any = None, seed: int = 0):
        if len(session.inputs) != 1 or len(session.outputs) < 1:
            raise ModelError(f"{Path(session.path).name}: a depth model needs one input and one output, has "
                             f"{len(session.inputs)} and {len(session.outputs)}")
        if normalise not in ("minmax", "percentile"):
            raise ConfigError(f"depth.normalise must be 'minmax' or 'percentile', got {normalise!r}")
        if not 1 <= int(passes) <= 32:
            raise ConfigError(f"depth.passes must be 1..32, got {passes}")
        self.session = session
        self.spec = spec
        self.path = Path(session.path)
        self.layout, self.input_hw = check_input_shape(spec, session.inputs[0].shape, self.path)
        self.normalise = normalise
        self.percentile = (float(percentile[0]), float(percentile[1]))
        self.passes = int(passes)
        if uncertainty == "mc_dropout" and mc_session is None:
            raise ConfigError("uncertainty='mc_dropout' needs the dropout-active session (use load_depth_estimator)")
        if uncertainty not in ("tta", "mc_dropout"):
            raise ConfigError(f"uncertainty must be 'tta' or 'mc_dropout' here, got {uncertainty!r}")
        self.uncertainty = uncertainty
        self.mc_session = mc_session
        self.schedule: list[TTAParams] = tta_schedule(self.passes, seed)
        self._mean = np.asarray(spec.mean, np.float32)
        self._std = np.asarray(spec.std, np.float32)
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self.pixels: PixelQuantizer | None = self._exact_pixel_input()
        """Set when the input's stored values follow from the pixels exactly (then fed directly)."""

    def _exact_pixel_input(self) -> PixelQuantizer | None:
        """The pixel quantiser when ``quantize(to_tensor(pixels / 255))`` equals it for every pixel
        value in every channel (the chain is per pixel value and channel, so 256 x 3 values decide)."""
        spec = self.session.inputs[0]
        q = pixel_quantizer(spec, 1.0 / 255.0, 0.0)
        if q is None:
            return None
        codes = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)[None]  # 1 x 256 x 3
        x = quantize(self.to_tensor(self._unit(codes)), spec)
        x = x.transpose(0, 2, 3, 1) if self.layout == "nchw" else x
        return q if np.array_equal(x.reshape(256, 3), np.repeat(q.table[:, None], 3, axis=1)) else None

    # ------------------------------------------------------------------ steps

    def network_image(self, image_bgr: np.ndarray) -> np.ndarray:
        """Frame -> ``h x w x 3`` uint8 at the network size, in the spec's colour order."""
        import cv2

        img = validate_image(image_bgr)
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        h, w = self.input_hw
        area = self.spec.downscale == "area" and img.shape[0] > h
        small = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA if area else cv2.INTER_LINEAR)
        if self.spec.colour == "rgb":
            small = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
        return small

    @staticmethod
    def _unit(small: np.ndarray) -> np.ndarray:
        return small.astype(np.float32) * np.float32(1.0 / 255.0)

    def preprocess(self, image_bgr: np.ndarray) -> np.ndarray:
        """Frame -> ``h x w x 3`` float32 in ``[0, 1]`` at the network size, in the spec's colour order."""
        return self._unit(self.network_image(image_bgr))

    def to_tensor(self, image01: np.ndarray) -> np.ndarray:
        """``[0, 1]`` image -> the network tensor (mean/std normalised, batch of one, spec layout)."""
        x = (image01 - self._mean) / self._std
        x = x[None] if self.layout == "nhwc" else x.transpose(2, 0, 1)[None]
        return np.ascontiguousarray(x, np.float32)

    def infer(self, image01: np.ndarray, session: Any = None) -> np.ndarray:
        """Run the network on a ``[0, 1]`` image; the raw ``h x w`` output (model units)."""
        sess = session or self.session
        out = sess.run([self.to_tensor(image01)])[0]
        return squeeze_output(self.spec, out, self.input_hw, self.path)

    def infer_pixels(self, small: np.ndarray) -> np.ndarray:
        """Run the network on a uint8 network-size image (:meth:`network_image`); the raw ``h x w`` output.
        The stored pixel values go in directly when :attr:`pixels` is set, else as :meth:`infer`."""
        if self.pixels is None:
            return self.infer(self._unit(small))
        out = self.session.run([self.pixels.tensor(small, self.layout)], quantized_inputs=True)[0]
        return squeeze_output(self.spec, out, self.input_hw, self.path)

    def passes_raw(self, image: np.ndarray, timings: MutableMapping[str, float] | None = None) -> list[np.ndarray]:
        """The raw output of every pass, aligned to the plain input's pixels (pass 0 first).

        ``image``: the network-size image, uint8 (:meth:`network_image`) or float ``[0, 1]``
        (:meth:`preprocess`)."""
        t0 = time.perf_counter()
        small = image if image.dtype == np.uint8 else None
        image01 = self._unit(image) if small is not None and (self.passes > 1 or self.pixels is None) else image
        if self.passes == 1:
            raws = [self.infer_pixels(small) if small is not None else self.infer(image01)]
            _add(timings, "depth.inference", t0)
            return raws
        if self.uncertainty == "mc_dropout":
            raws = [self.infer(image01, self.mc_session)]
            t0 = _add(timings, "depth.inference", t0)
            raws += [self.infer(image01, self.mc_session) for _ in range(self.passes - 1)]
            _add(timings, "depth.uncertainty", t0)
            return raws
        raws = [self.infer_pixels(small) if small is not None else self.infer(image01)]
        t0 = _add(timings, "depth.inference", t0)
        for p in self.schedule[1:]:
            raws.append(invert_tta(self.infer(apply_tta(image01, p)), p))
        _add(timings, "depth.uncertainty", t0)
        return raws

    def estimate(self, image_bgr: np.ndarray, timings: MutableMapping[str, float] | None = None) -> DepthMap:
        """Depth of one BGR (or grayscale) frame, at the frame's resolution.

        ``timings`` (e.g. ``FrameResult.timings``) receives ``depth.preprocess``, ``depth.inference``,
        ``depth.uncertainty`` (extra passes and their statistics) and ``depth.postprocess`` in ms.
        """
        t0 = time.perf_counter()
        small = self.network_image(image_bgr)
        frame_hw = (int(image_bgr.shape[0]), int(image_bgr.shape[1]))
        _add(timings, "depth.preprocess", t0)

        raws = self.passes_raw(small, timings)
        t0 = time.perf_counter()
        mu, sd = mc_statistics(raws)  # Alg. 1 in the model's own units
        inv_mu = nz.to_inverse(mu, self.spec.output)
        # sigma in inverse-depth units: the same for inverse models, delta method |d(1/d)| = sd / d^2 for depth
        if self.passes > 1:
            inv_sd = sd if self.spec.output == "inverse_depth" else sd * inv_mu**2
        t0 = _add(timings, "depth.uncertainty", t0)

        # range, nearness and sigma at the model's resolution; the finished maps are resized once
        unknown = ~np.isfinite(inv_mu)
        if unknown.all():
            raise InputError(f"{self.path.name}: the model returned no finite depth for this frame")
        lo, hi = nz.value_range(inv_mu, self.normalise, self.percentile)
        nearness = nz.scale_range(inv_mu, lo, hi)
        sigma = None
        if self.passes > 1:
            s = np.maximum(inv_sd, 0.0)
            if nz.has_spread(lo, hi):
                sigma = (s / (hi - lo)).astype(np.float32)
            else:  # constant mean map: any spread at all means "no idea"
                sigma = np.where(s > 1e-6 * max(abs(lo), 1e-12), UNKNOWN_SIGMA, 0.0).astype(np.float32)
            sigma[unknown | ~np.isfinite(sigma)] = UNKNOWN_SIGMA
        bad = nz.resize_mask(unknown, frame_hw) if unknown.any() else None
        nearness = nz.resize_map(nearness, frame_hw)
        nz.clip_inplace(nearness, 0.0, 1.0, finite=bad is None)  # bicubic overshoot stays within the range
        if bad is not None:
            nearness[bad] = nz.UNKNOWN_NEARNESS
        if sigma is not None:
            sigma = np.maximum(nz.resize_map(sigma, frame_hw), 0.0)
        else:
            sigma = np.zeros(frame_hw, np.float32)
        if bad is not None:
            sigma[bad] = UNKNOWN_SIGMA
        metric = None
        if self.spec.metric:
            # metres bilinearly: a blend of neighbouring depths, never one that no neighbour has
            # (bicubic overshoot at an object's edge would invent a nearer or farther surface)
            metric = nz.resize_map(mu, frame_hw, "bilinear")
            if bad is not None or not mu.min() > 0:  # else every pixel blends depths > 0
                metric[~(metric > 0)] = np.nan
        _add(timings, "depth.postprocess", t0)
        return DepthMap(nearness=nearness, metric_m=metric, uncertainty=sigma, source=self.spec.name)

    __call__ = estimate

    def describe(self) -> str:
        h, w = self.input_hw
        mode = "single pass" if self.passes == 1 else f"{self.passes} passes, {self.uncertainty}"
        return f"{self.spec.name} {w}x{h} {self.layout} from {self.path.name} ({mode}, {self.normalise})"

    def close(self) -> None:
        """Drop the sessions and the temporary dropout-active model file."""
        self.mc_session = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


def resolve_depth_model(model: str | Path) -> Path:
    """A depth model path from a path or a registry name (``clearway.models.resolve_model``)."""
    from ..models import resolve_model

    path = Path(model).expanduser()
    if path.is_file():
        return path
    return Path(resolve_model(model))


def load_depth_estimator(model: str | Path, *, spec: str | None = None, threads: int | None = None,
                         normalise: Literal["minmax", "percentile"] = field_default(DepthConfig, "normalise"),
                         percentile: tuple[float, float] = field_default(DepthConfig, "percentile"),
                         passes: int = field_default(DepthConfig, "passes"),
                         uncertainty: Literal["auto", "mc_dropout", "tta"] = field_default(DepthConfig, "uncertainty"),
                         dropout_ratio: float | None = None, providers: list[str] | None = None,
                         delegate: str | None = None, seed: int = 0) -> DepthEstimator:
    """Open a depth model (``.onnx`` / ``.tflite`` path or registry name) as a :class:`DepthEstimator`.

    The spec comes from ``spec`` (a name in :data:`~clearway.depth.specs.SPECS`), else the file name,
    else the input size. ``uncertainty="auto"`` uses MC dropout when ``passes > 1`` and the ONNX graph
    has Dropout nodes, test-time augmentation otherwise.
    """
    from ..runtime import open_session

    path = resolve_depth_model(model)
    session = open_session(path, threads=threads, providers=providers, delegate=delegate)
    if not session.inputs:
        raise ModelError(f"{path.name} has no input tensor")
    model_spec = recognise_spec(session.inputs[0].shape, path, spec)
    mode = uncertainty
    if mode == "auto":
        mode = "mc_dropout" if passes > 1 and dropout_nodes(path) > 0 else "tta"
    mc_session, tmp = None, None
    if mode == "mc_dropout":
        if path.suffix.lower() != ".onnx":
            raise ModelError(f"{path.name}: MC dropout needs an ONNX graph with Dropout nodes (use 'tta')")
        tmp = tempfile.TemporaryDirectory(prefix="clearway-mc-")
        try:
            mc_path = Path(tmp.name) / path.name
            enable_mc_dropout(path, mc_path, dropout_ratio)
            mc_session = open_session(mc_path, threads=threads, providers=providers)
        except BaseException:
            tmp.cleanup()
            raise
    est = DepthEstimator(session, model_spec, normalise=normalise, percentile=percentile, passes=passes,
                         uncertainty=mode, mc_session=mc_session, seed=seed)
    est._tmp = tmp
    return est
