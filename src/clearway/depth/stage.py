"""Pipeline stages of the depth concept: ``build`` (perception) and ``build_fusion`` (mapping)."""

from __future__ import annotations

from typing import Any

from ..config import FusionConfig
from ..errors import ConfigError, InputError
from ..pipeline import timer
from ..types import FrameResult, ProposalKey
from .estimator import DepthEstimator, load_depth_estimator
from .forward_path import decide_forward
from .fusion import fuse, rasterize_detections


class DepthStage:
    """Perception stage: ``result.depth = estimator.estimate(frame)``.

    Sub-timings (ms): ``depth.preprocess``, ``depth.inference``, ``depth.uncertainty``, ``depth.postprocess``.
    """

    name = "depth"

    def __init__(self, estimator: DepthEstimator):
        self.estimator = estimator

    def __call__(self, result: FrameResult) -> None:
        result.depth = self.estimator.estimate(result.frame.image, timings=result.timings)

    def close(self) -> None:
        self.estimator.close()


class FusionStage:
    """Mapping stage: seed 003 Alg. 3 into ``result.obstacle_map`` and eq. 3.6-3.8 into
    ``result.proposals["forward_path"]`` (with ``extras["forward_path"]`` = label, rho, sigma_avg).

    Needs ``result.depth`` and ``result.detections``; raises :class:`InputError` when either is missing
    (fusing without detections would make every uncertain pixel look free).
    """

    name = "fusion"

    def __init__(self, cfg: FusionConfig):
        self.cfg = cfg  # validated by FusionConfig (clip_low < clip_high, odd blur)

    def __call__(self, result: FrameResult) -> None:
        if result.depth is None:
            raise InputError("fusion needs monocular depth on the frame (enable [depth])")
        if result.detections is None:
            raise InputError("fusion needs detections on the frame (enable [detector])")
        cfg = self.cfg
        depth = result.depth
        with timer(result, "fusion.fuse"):
            det_map = rasterize_detections(result.detections.xyxy, depth.shape, dilate=cfg.dilate)
            fused = fuse(depth.nearness, depth.uncertainty, det_map, tau_u=cfg.tau_u,
                         clip=(cfg.clip_low, cfg.clip_high), clip_mode=cfg.clip_mode, blur=cfg.blur,
                         half_resolution=cfg.half_resolution)
        with timer(result, "fusion.decide"):
            fp = decide_forward(fused.obstacle_map, depth.uncertainty, tau_nav=cfg.tau_nav, tau_conf=cfg.tau_conf)
        result.obstacle_map = fused.obstacle_map
        result.proposals[ProposalKey.FORWARD_PATH] = fp.decision
        result.extras["forward_path"] = fp.to_dict() | {"confident": round(float(fused.confident.mean()), 4)}


def build(config: Any) -> DepthStage | None:
    """The depth stage when ``[depth] enabled``; ``depth.model`` is required then."""
    cfg = config.depth
    if not cfg.enabled:
        return None
    if not cfg.model:
        raise ConfigError("depth.enabled is true but depth.model is not set (a path or registry name)")
    est = load_depth_estimator(cfg.model, spec=None if cfg.spec == "auto" else cfg.spec, threads=cfg.threads,
                               normalise=cfg.normalise, percentile=tuple(cfg.percentile), passes=cfg.passes,
                               uncertainty=cfg.uncertainty, dropout_ratio=cfg.dropout_ratio)
    return DepthStage(est)


def build_fusion(config: Any) -> FusionStage | None:
    """The fusion + forward-path stage when ``[fusion] enabled``."""
    if not config.fusion.enabled:
        return None
    return FusionStage(config.fusion)
