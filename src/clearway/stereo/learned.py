"""Learned stereo through ONNX Runtime: HITNet (any size, grey) and AnyNet (fixed size, RGB).

Same contract as :class:`~clearway.stereo.disparity.StereoMatcher`: :meth:`LearnedMatcher.compute`
returns a :class:`~clearway.types.Disparity` in **left-image pixels at the input resolution**, with a
validity mask, so distances, obstacles and drops work unchanged. Tensors (``shared/models/MODELS.md``,
"Learned stereo"):

* HITNet ``input:0`` float32 ``[1, 2, H, W]`` = left, right grey / 255, any size: padded here to a
  multiple of 64 by edge replication (optionally downscaled first, ``stereo.learned_max_side``; the
  disparity is then divided by the scale). Output ``[1, H, W, 1]`` disparity px.
* AnyNet ``left``, ``right`` float32 ``[1, 3, H, W]`` RGB, /255 then ImageNet mean/std, fixed
  400x896 or 512x768: the frame is downscaled when larger (aspect kept), zero-padded bottom/right,
  and the output ``disp`` is cropped, resized back and divided by the scale.

Validity (``stereo.learned_validity``): a network always answers, so occlusions and out-of-frame
matches must be removed: ``"photometric"`` (default, cheap) keeps a pixel when the right image warped
by the disparity agrees with the left image (5x5 mean absolute grey difference at most
``learned_max_photo_error``, as a share of the full grey range); ``"lr"`` runs the network again on
the mirrored pair and keeps pixels whose left and right disparities agree within ``lr_max_diff``;
``"none"`` only drops matches that fall outside the right image. No hole is filled.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..config import StereoConfig
from ..errors import CalibrationError, InputError, ModelError
from ..types import Disparity
from .rectify import check_pair

# the shared model files (DERIVED ONNX exports, no public URL of the exact files) and their sha256
# from shared/models/MODELS.md, "Learned stereo"
MODEL_FILES = {
    "hitnet": {"hitnet_eth3d_nchw_dynamic.onnx": "63152842873ac1dfaa6edec050e92e69417b17ade18f5474ef0a752d2c80413d"},
    "anynet": {"anynet_kitti2015_spn_400x896.onnx": "e869ee31d3636b74d2cb8fca24d1a9e2bdfff90cdbc4699e4334f632799d3609",
               "anynet_kitti2015_spn_512x768.onnx": "c48669fce8974f583655a23df899cf1fd7c04008bd3e25a593e8d124d06771b1"},
}
IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)
HITNET_STRIDE = 64


def _fixture_dirs() -> list[Path]:
    root = Path(os.environ.get("CLEARWAY_FIXTURES", "../shared")) / "models"
    return [root] if root.is_dir() else []


def resolve_models(method: str, model: str | None) -> list[Path]:
    """Model files for ``method``: ``model`` (a path; for AnyNet a comma-separated list of fixed-size
    files), else the known files (:data:`MODEL_FILES`, checksum verified) found in the model cache,
    ``CLEARWAY_MODEL_PATH`` or the shared fixtures folder (``$CLEARWAY_FIXTURES/models``, default
    ``../shared/models``)."""
    from ..models.cache import search_dirs, verify

    if model:
        paths = [Path(m.strip()).expanduser() for m in str(model).split(",") if m.strip()]
        for p in paths:
            if not p.is_file():
                raise ModelError(f"stereo model file not found: {p} (stereo.model)")
        return paths
    found: list[Path] = []
    for filename, sha in MODEL_FILES[method].items():
        for d in [*search_dirs(), *_fixture_dirs()]:
            p = d / filename
            if p.is_file():
                verify(p, sha)
                found.append(p)
                break
    if not found:
        raise ModelError(f"stereo.method = {method!r} needs its ONNX model ({', '.join(MODEL_FILES[method])}, "
                         f"shared/models): put it in a folder listed in CLEARWAY_MODEL_PATH or set stereo.model to "
                         f"the file")
    return found


class _Net:
    """One ONNX session with its input layout."""

    def __init__(self, path: Path, threads: int | None = None):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(f"cannot load stereo model {path}: {exc}") from None
        self.path = path
        self.inputs = self.session.get_inputs()
        outs = [o.name for o in self.session.get_outputs()]
        self.output = "disp" if "disp" in outs else outs[0]  # AnyNet: the SPN-refined stage
        shape = self.inputs[0].shape
        if len(self.inputs) == 1 and len(shape) == 4 and shape[1] == 2:
            self.kind = "hitnet"
        elif len(self.inputs) == 2 and len(shape) == 4 and shape[1] == 3:
            self.kind = "anynet"
        else:
            raise ModelError(f"{path}: unexpected stereo model inputs {[(i.name, i.shape) for i in self.inputs]} "
                             f"(HITNet: one [1,2,H,W]; AnyNet: two [1,3,H,W])")
        dims = shape[2:]
        self.fixed = tuple(int(v) for v in dims) if all(isinstance(v, int) for v in dims) else None

    def run(self, feeds: dict[str, np.ndarray]) -> np.ndarray:
        out = np.squeeze(np.asarray(self.session.run([self.output], feeds)[0], np.float32))
        if out.ndim != 2:
            raise ModelError(f"{self.path}: expected one disparity map, got output shape {out.shape}")
        return out


class LearnedMatcher:
    """HITNet / AnyNet disparity with the :class:`StereoMatcher` interface.

    Args:
        focal_px, baseline_m, doffs: rectified geometry stored on the result.
        config: ``stereo`` section (``method``, ``model``, ``learned_validity``, ...).
        threads: ONNX Runtime intra-op threads (None = its default).
    """

    def __init__(self, focal_px: float, baseline_m: float, doffs: float = 0.0, config: StereoConfig | None = None,
                 threads: int | None = None):
        if not focal_px > 0:
            raise CalibrationError(f"focal length must be positive, got {focal_px} px")
        if not baseline_m > 0:
            raise CalibrationError(f"stereo baseline must be positive, got {baseline_m} m")
        self.config = config or StereoConfig(method="hitnet")
        if self.config.method not in MODEL_FILES:
            raise ModelError(f"stereo.method {self.config.method!r} is not a learned backend (hitnet, anynet)")
        self.focal_px, self.baseline_m, self.doffs = float(focal_px), float(baseline_m), float(doffs)
        self.nets = [_Net(p, threads) for p in resolve_models(self.config.method, self.config.model)]
        kinds = {n.kind for n in self.nets}
        if kinds != {self.config.method}:
            raise ModelError(f"stereo.method = {self.config.method!r} but the model(s) "
                             f"{', '.join(str(n.path) for n in self.nets)} look like {', '.join(sorted(kinds))}")
        self.num_disparities: int | None = None

    # ------------------------------------------------------------------ inference

    def _pick(self, h: int, w: int) -> tuple[_Net, float]:
        """The net and the scale (<= 1) to run a ``h x w`` pair at: fixed-size nets fit the frame inside."""
        net = self.nets[0]
        if net.fixed is None:
            side = self.config.learned_max_side
            return net, min(1.0, side / max(h, w)) if side else 1.0
        best = max(self.nets, key=lambda n: min(1.0, n.fixed[0] / h, n.fixed[1] / w))
        return best, min(1.0, best.fixed[0] / h, best.fixed[1] / w)

    def _infer(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Left disparity (px at the input resolution) of a BGR or grey pair, before validity."""
        import cv2

        h, w = left.shape[:2]
        net, s = self._pick(h, w)
        if s < 1.0:
            size = (max(1, round(w * s)), max(1, round(h * s)))
            left = cv2.resize(left, size, interpolation=cv2.INTER_AREA)
            right = cv2.resize(right, size, interpolation=cv2.INTER_AREA)
        hs, ws = left.shape[:2]
        sx = ws / w
        if net.kind == "hitnet":
            grey = [cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) if im.ndim == 3 else im for im in (left, right)]
            ph, pw = (math.ceil(v / HITNET_STRIDE) * HITNET_STRIDE for v in (hs, ws))
            x = np.stack([cv2.copyMakeBorder(g, 0, ph - hs, 0, pw - ws, cv2.BORDER_REPLICATE) for g in grey])
            x = (x.astype(np.float32) / 255.0)[None]
            disp = net.run({net.inputs[0].name: x})
        else:
            ph, pw = net.fixed
            feeds = {}
            for inp, im in zip(net.inputs, (left, right), strict=True):
                rgb = cv2.cvtColor(im, cv2.COLOR_BGR2RGB if im.ndim == 3 else cv2.COLOR_GRAY2RGB)
                x = (rgb.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
                x = np.pad(x, ((0, ph - hs), (0, pw - ws), (0, 0)))  # zeros = the mean colour after normalising
                feeds[inp.name] = np.ascontiguousarray(x.transpose(2, 0, 1)[None])
            disp = net.run(feeds)
        disp = np.asarray(disp, np.float32)[:hs, :ws]
        if (hs, ws) != (h, w):
            disp = cv2.resize(disp, (w, h), interpolation=cv2.INTER_LINEAR) / sx
        return disp

    def raw(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(disparity_px float32, valid bool)`` at the input resolution."""
        import cv2

        left, right = check_pair(left, right)
        disp = self._infer(left, right)
        w = disp.shape[1]
        xs = np.arange(w, dtype=np.float32)[None, :] - disp
        valid = np.isfinite(disp) & (disp > 0) & (xs >= 0)
        mode = self.config.learned_validity
        if mode == "photometric":
            valid &= photometric_consistent(left, right, disp, self.config.learned_max_photo_error)
        elif mode == "lr":
            disp_r = cv2.flip(self._infer(cv2.flip(right, 1), cv2.flip(left, 1)), 1)
            xr = np.clip(np.round(xs).astype(np.int64), 0, w - 1)
            valid &= np.abs(disp - np.take_along_axis(disp_r, xr, axis=1)) <= self.config.lr_max_diff
        disp = np.where(valid, disp, 0.0).astype(np.float32)
        return disp, valid

    def compute(self, left: np.ndarray, right: np.ndarray, allow_empty: bool = False) -> Disparity:
        """Disparity of a rectified pair; raises :class:`InputError` when no pixel is valid."""
        disp, valid = self.raw(left, right)
        out = Disparity(disp, valid, self.focal_px, self.baseline_m, self.doffs, self.num_disparities)
        if not allow_empty and not out.valid.any():
            raise InputError("learned stereo gave no valid pixel: blank or swapped images?")
        return out


def photometric_consistent(left: np.ndarray, right: np.ndarray, disp: np.ndarray, max_error: float,
                           window: int = 5) -> np.ndarray:
    """Pixels where the right image sampled at ``x - d`` matches the left one: the ``window`` x ``window``
    mean of ``|I_l - I_r(x - d)|`` (grey, 0-1) is at most ``max_error``. Occluded pixels, whose match is
    another surface, fail."""
    import cv2

    grey = [cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) if im.ndim == 3 else im for im in (left, right)]
    gl, gr = (g.astype(np.float32) / 255.0 for g in grey)
    h, w = gl.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    warped = cv2.remap(gr, xs - disp.astype(np.float32), ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    err = cv2.blur(np.abs(gl - warped), (window, window))
    return err <= max_error


def make_matcher(focal_px: float, baseline_m: float, doffs: float = 0.0, config: StereoConfig | None = None,
                 ndisp: int | None = None) -> Any:
    """The matcher for ``config.method``: :class:`StereoMatcher` (``sgbm``) or :class:`LearnedMatcher`."""
    config = config or StereoConfig()
    if config.method == "sgbm":
        from .disparity import StereoMatcher

        return StereoMatcher(focal_px, baseline_m, doffs, config, ndisp)
    return LearnedMatcher(focal_px, baseline_m, doffs, config)
