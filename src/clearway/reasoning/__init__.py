"""Spatial reasoning: zones, distance tiers, ground hazard and the decision engine (seed 002)."""

from .engine import decide, object_risk
from .hazard import GroundCheck, ground_check, ground_plane_check, metric_to_nearness, seed_ground_check
from .messages import VOCABULARY, Messages
from .zones import SceneObjects, classify, sample_map, tier_from_metres, tier_from_nearness, zone_of

__all__ = [
    "VOCABULARY", "GroundCheck", "Messages", "SceneObjects", "classify", "decide", "ground_check",
    "ground_plane_check", "metric_to_nearness", "object_risk", "sample_map", "seed_ground_check",
    "tier_from_metres", "tier_from_nearness", "zone_of",
]
