"""The reasoning stage: ground check, zones/tiers and the decision for each frame."""

from __future__ import annotations

from ..pipeline import timer
from ..types import Decision, FrameResult
from .engine import decide
from .hazard import ground_check
from .messages import Messages
from .zones import classify


class ReasoningStage:
    """Fills ``result.decision``; writes ``zone``, ``tier`` and ``nearness`` into ``detections.data``
    and the ground check into ``result.extras["ground"]``."""

    name = "reasoning"

    def __init__(self, config=None):
        from ..config import ReasoningConfig

        self.config = config or ReasoningConfig()
        self.messages = Messages(self.config.language)

    def __call__(self, result: FrameResult) -> None:
        cfg = self.config
        has_input = (result.detections is not None or result.depth is not None or result.grid is not None
                     or result.obstacle_map is not None or bool(result.proposals) or bool(result.warnings))
        if not has_input:
            result.decision = Decision.safe_stop("no perception input on this frame", rule="no_input")
            return
        ground = None
        if result.depth is not None and cfg.hazard != "off":
            with timer(result, "reasoning.ground"):
                ground = ground_check(result.depth.nearness, cfg.hazard, cfg.hazard_threshold, cfg.hazard_stride,
                                      cfg.plane_threshold)
            result.extras["ground"] = ground.to_dict()
        with timer(result, "reasoning.zones"):
            objects = classify(result.detections, result.depth, result.frame.width, cfg, result.frame.height)
        if result.detections is not None and len(result.detections):
            result.detections.data["zone"] = objects.zone.astype(str)
            result.detections.data["tier"] = objects.tier.astype(str)
            result.detections.data["nearness"] = objects.nearness
        with timer(result, "reasoning.decide"):
            result.decision = decide(objects, ground=ground, proposals=result.proposals, warnings=result.warnings,
                                     config=cfg, messages=self.messages)


def build(config) -> ReasoningStage | None:
    """The reasoning stage, or ``None`` when ``reasoning.enabled`` is false."""
    section = getattr(config, "reasoning", config)
    if section is None or not section.enabled:
        return None
    return ReasoningStage(section)
