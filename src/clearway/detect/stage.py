"""The detector pipeline stage: ``build(config)`` -> a stage filling ``result.detections``.

Dense families (FOMO) also set ``result.score_map``. Sub-timings (ms):
``detector.preprocess``, ``detector.inference``, ``detector.postprocess`` and, with
``detector.track``, ``detector.tracking``.
"""

from __future__ import annotations

from typing import Any

from ..config import Config, DetectorConfig
from ..errors import ConfigError
from ..numeric import check_outputs
from ..pipeline import timer
from ..types import FrameResult
from .base import Detector, DetectorOptions


class DetectorStage:
    """Runs a :class:`Detector` (and optionally a tracker) on each frame."""

    name = "detector"

    def __init__(self, detector: Detector, tracker: Any = None):
        self.detector = detector
        self.tracker = tracker

    def __call__(self, result: FrameResult) -> None:
        det = self.detector
        with timer(result, "detector.preprocess"):
            prepared = det.preprocess(result.frame.image)
        with timer(result, "detector.inference"):
            outputs = det.infer(prepared.inputs)
        check_outputs(outputs, "detector")  # a NaN output must not read as "no objects"
        with timer(result, "detector.postprocess"):
            dets = det.postprocess(outputs, prepared)
        if self.tracker is not None:
            with timer(result, "detector.tracking"):
                dets = self.tracker.update(dets)
        result.detections = dets
        if det.dense and det.score_map is not None:
            result.score_map = det.score_map.astype("float32", copy=True)

    def reset(self) -> None:
        if self.tracker is not None:
            self.tracker.reset()

    def close(self) -> None:
        self.detector.close()


def detector_from_config(cfg: DetectorConfig) -> Detector:
    """Load the detector a :class:`DetectorConfig` describes."""
    from .factory import load_detector

    if not cfg.model:
        raise ConfigError("detector.enabled is true but detector.model is not set (registry name or path)")
    return load_detector(cfg.model, family=cfg.family, labels=cfg.labels, threads=cfg.threads,
                         providers=list(cfg.providers), delegate=cfg.delegate,
                         delegate_options=dict(cfg.delegate_options), **vars(DetectorOptions.from_config(cfg)))


def build(config: Config) -> DetectorStage | None:
    """The detector stage, or ``None`` when ``detector.enabled`` is false."""
    cfg = config.detector
    if not cfg.enabled:
        return None
    tracker = None
    if cfg.track:
        from ..tracking import Tracker

        tracker = Tracker(activation=cfg.track_activation, lost_buffer=cfg.track_buffer, match_iou=cfg.track_match,
                          frame_rate=cfg.frame_rate)
    return DetectorStage(detector_from_config(cfg), tracker)
