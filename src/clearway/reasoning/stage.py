"""The reasoning stage: ground check, zones/tiers and the decision for each frame."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from ..pipeline import timer
from ..types import Decision, FrameResult, ProposalKey
from .engine import DecisionStabiliser, decide
from .floor import FloorCheck, floor_check
from .hazard import GroundCheck, ground_check
from .messages import Messages
from .nearfield import nearfield_check
from .zones import classify

if TYPE_CHECKING:
    from ..config import ReasoningConfig


class ReasoningStage:
    """Fills ``result.decision`` (stabilised: :class:`~.engine.DecisionStabiliser`; the frame's own
    decision goes to ``result.extras["raw_decision"]`` when it differs); writes ``zone``, ``tier`` and
    ``nearness`` into ``detections.data``, the ground check into ``result.extras["ground"]`` and,
    with ``reasoning.nearfield``, the near-field check into ``result.extras["nearfield"]`` and its
    proposal into ``result.proposals["nearfield"]``; with ``reasoning.floor``, the appearance-based floor
    check of the frame's image into ``result.extras["floor"]`` and its proposal into
    ``result.proposals["floor"]``."""

    name = "reasoning"

    def __init__(self, config=None):
        from ..config import ReasoningConfig

        self.config = config or ReasoningConfig()
        cfg = self.config
        self.messages = Messages(cfg.language, cfg.spoken_names, cfg.spoken_classes, cfg.spoken_min_conf)
        self.stabiliser = DecisionStabiliser(cfg.dwell_s, cfg.clear_dwell_s)
        self._drop_since: float | None = None
        self._near_since: float | None = None

    def reset(self) -> None:
        self.stabiliser.reset()
        self._drop_since = None
        self._near_since = None

    def _near_confirmed(self, blocked: bool, now: float) -> bool:
        """A blocked centre counts once it has been flagged on every frame for ``nearfield_persist_s``:
        a single-frame spike of the depth network is not a wall."""
        if not blocked:
            self._near_since = None
            return False
        if self._near_since is None or now < self._near_since:
            self._near_since = now
        return now - self._near_since + 1e-9 >= self.config.nearfield_persist_s

    def _confirm(self, ground: GroundCheck, now: float) -> GroundCheck:
        """A drop is a feature of the ground that stays in view as the carrier approaches: report it once
        the check has flagged it on every frame for ``hazard_persist_s`` (a single-frame outlier while
        the camera pans is not one)."""
        if not ground.hazard:
            self._drop_since = None
            return ground
        if self._drop_since is None or now < self._drop_since:
            self._drop_since = now
        held = now - self._drop_since
        if held + 1e-9 >= self.config.hazard_persist_s:
            return ground
        need = self.config.hazard_persist_s
        return replace(ground, hazard=False, reason=f"unconfirmed ({held:.2f} of {need:.2f} s): {ground.reason}")

    def _settle(self, result: FrameResult, raw: Decision) -> None:
        decision = self.stabiliser.update(raw, result.frame.timestamp)
        if decision is not raw:
            result.extras["raw_decision"] = raw.to_dict()
        result.decision = decision

    def __call__(self, result: FrameResult) -> None:
        cfg = self.config
        has_input = (result.detections is not None or result.depth is not None or result.grid is not None
                     or result.obstacle_map is not None or bool(result.proposals) or bool(result.warnings)
                     or cfg.floor)
        if not has_input:
            self._settle(result, Decision.safe_stop("no perception input on this frame", rule="no_input"))
            return
        ground = None
        if result.depth is not None and cfg.hazard != "off":
            with timer(result, "reasoning.ground"):
                ground = ground_check(result.depth.nearness, cfg.hazard, cfg.hazard_threshold, cfg.hazard_stride,
                                      cfg.plane_threshold)
            ground = self._confirm(ground, result.frame.timestamp)
            result.extras["ground"] = ground.to_dict()
        if cfg.nearfield and result.depth is not None and result.depth.metric_m is not None:
            with timer(result, "reasoning.nearfield"):
                near = nearfield_check(result.depth.metric_m, cfg.nearfield_range_m, cfg.nearfield_share,
                                       cfg.nearfield_rows, cfg.zone_left, cfg.zone_right)
            result.extras["nearfield"] = near.to_dict()
            if self._near_confirmed(near.blocked, result.frame.timestamp):
                result.proposals[ProposalKey.NEARFIELD] = near.proposal()
        if cfg.floor:
            with timer(result, "reasoning.floor"):
                floor = floor_of(result.frame.image, cfg)
            result.extras["floor"] = floor.to_dict()
            proposal = floor.proposal()
            if proposal is not None:
                result.proposals[ProposalKey.FLOOR] = proposal
        with timer(result, "reasoning.zones"):
            objects = classify(result.detections, result.depth, result.frame.width, cfg, result.frame.height)
        if result.detections is not None and len(result.detections):
            result.detections.data["zone"] = objects.zone.astype(str)
            result.detections.data["tier"] = objects.tier.astype(str)
            result.detections.data["nearness"] = objects.nearness
        with timer(result, "reasoning.decide"):
            raw = decide(objects, ground=ground, proposals=result.proposals, warnings=result.warnings,
                         config=cfg, messages=self.messages)
        self._settle(result, raw)


def build(config) -> ReasoningStage | None:
    """The reasoning stage, or ``None`` when ``reasoning.enabled`` is false."""
    section = getattr(config, "reasoning", config)
    if section is None or not section.enabled:
        return None
    return ReasoningStage(section)


def floor_of(image, cfg: ReasoningConfig) -> FloorCheck:
    """:func:`floor_check` of ``image`` with the ``reasoning.floor*`` and zone settings of ``cfg``."""
    return floor_check(image, cfg.floor_rows, cfg.floor_horizon_y, cfg.floor_max_vertical, cfg.floor_min_gradient,
                       cfg.floor_bins, cfg.floor_rare, cfg.floor_min_saturation,
                       zone_left=cfg.zone_left, zone_right=cfg.zone_right)
