"""Zones, tiers, the seed's ground rule and every branch of the decision engine (seed 002 §3.4-3.5)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from clearway import Action, Decision, DepthMap, Detections, Frame, FrameResult, HazardWarning, Severity
from clearway.config import Config, ReasoningConfig, load_config
from clearway.reasoning import (
    Messages,
    classify,
    decide,
    hazard,
    object_risk,
    sample_map,
    tier_from_metres,
    tier_from_nearness,
    zone_of,
)
from clearway.reasoning.stage import build
from clearway.reasoning.zones import SceneObjects

W, H = 640, 480
R = ReasoningConfig()  # the one home of the zone, tier and ground-check thresholds


def seed_ground_check(nearness, threshold=R.hazard_threshold):
    return hazard.seed_ground_check(nearness, threshold, R.hazard_stride)


def ground_plane_check(nearness):
    return hazard.ground_plane_check(nearness, R.plane_threshold, R.hazard_stride)
NAMES = {0: "person", 1: "bicycle", 2: "car", 56: "chair"}


# --------------------------------------------------------------------------- zones and tiers

@pytest.mark.parametrize("cx,zone", [
    (0.0, "left"), (0.3299, "left"), (0.33, "center"), (0.5, "center"), (0.66, "center"),
    (0.6601, "right"), (1.0, "right"),
])
def test_zone_table(cx, zone):
    assert zone_of([cx], R.zone_left, R.zone_right)[0] == zone  # the config's defaults are the seed's


@pytest.mark.parametrize("n,tier", [
    (1.0, "near"), (0.67, "near"), (0.6699, "medium"), (0.5, "medium"), (0.33, "medium"),
    (0.3299, "far"), (0.0, "far"), (np.nan, "unknown"),
])
def test_nearness_tier_table_follows_section_3_5(n, tier):
    # Stage 4 of the seed says "Near (< 0.33)"; §3.5 (and 1 = near) says Near >= 0.67: §3.5 wins.
    assert tier_from_nearness([n], R.near, R.far)[0] == tier


@pytest.mark.parametrize("d,tier", [
    (0.5, "near"), (1.99, "near"), (2.0, "medium"), (4.99, "medium"), (5.0, "far"), (80.0, "far"),
    (np.nan, "unknown"), (np.inf, "unknown"), (0.0, "unknown"), (-1.0, "unknown"),
])
def test_metric_tier_table(d, tier):
    assert tier_from_metres([d], R.near_m, R.far_m)[0] == tier


@given(st.floats(0, 1), st.floats(0.05, 0.45), st.floats(0.55, 0.95))
def test_zone_partition_property(cx, left, right):
    z = zone_of([cx], left, right)[0]
    assert z == ("left" if cx < left else "right" if cx > right else "center")


def dets(boxes, classes, conf=None, distance=None):
    conf = [0.9] * len(boxes) if conf is None else conf
    return Detections(np.array(boxes, np.float32).reshape(-1, 4), conf, classes, NAMES, distance_m=distance)


def box_at(cx, w=40, y1=100, y2=400):
    x = cx * W
    return [x - w / 2, y1, x + w / 2, y2]


def test_sample_center_and_median():
    n = np.zeros((H, W), np.float32)
    n[200:300, 300:340] = 0.9          # object core
    n[250, 320] = 0.1                  # a bad centre pixel
    box = [[290, 150, 350, 350]]
    assert sample_map(n, box, "center")[0] == pytest.approx(0.1)
    assert sample_map(n, box, "median")[0] == pytest.approx(0.9)
    sparse = np.full((H, W), np.nan, np.float32)
    assert np.isnan(sample_map(sparse, box, "median")[0])


def test_classify_sources_metric_then_nearness_then_unknown():
    d = dets([box_at(0.5), box_at(0.1), box_at(0.9)], [0, 2, 0], distance=[1.5, np.nan, np.nan])
    depth = DepthMap(np.full((H, W), 0.5, np.float32))
    o = classify(d, depth, W)
    assert list(o.zone) == ["center", "left", "right"]
    assert list(o.tier) == ["near", "medium", "medium"]
    assert list(o.tier_source) == ["metric", "nearness", "nearness"]
    o = classify(d, None, W)
    assert list(o.tier) == ["near", "unknown", "unknown"]
    # metric map of the depth (stereo) fills missing per-object distances
    metric = np.full((H, W), 7.0, np.float32)
    o = classify(d, DepthMap(np.full((H, W), 0.9, np.float32), metric_m=metric), W)
    assert list(o.tier) == ["near", "far", "far"]


def test_classify_uses_median_when_configured():
    n = np.full((H, W), 0.1, np.float32)
    n[150:350, 300:340] = 0.8
    n[250, 320] = 0.1
    cfg = ReasoningConfig(tier_sample="median")
    assert classify(dets([box_at(0.5)], [0]), DepthMap(n), W, cfg).tier[0] == "near"
    assert classify(dets([box_at(0.5)], [0]), DepthMap(n), W).tier[0] == "far"


# --------------------------------------------------------------------------- the seed's ground rule

def strips(mid, bottom, other=0.5):
    n = np.full((100, 100), other, np.float32)
    n[35:55, 35:65] = mid
    n[75:95, 35:65] = bottom
    return n


@pytest.mark.parametrize("mid,bottom,hazard", [
    (0.2, 0.9, True),    # bottom much nearer than mid: the ground falls away (seed's drop)
    (0.5, 0.76, True),   # gap 0.26 > 0.25
    (0.5, 0.74, False),  # gap 0.24
    (0.5, 0.75, False),  # exactly the threshold: not exceeding
    (0.9, 0.2, False),   # other sign: something near in the mid strip (wall) is no drop
    (0.5, 0.5, False),
])
def test_seed_rule_both_signs(mid, bottom, hazard):
    g = seed_ground_check(strips(mid, bottom))
    assert g.hazard is hazard
    assert g.mid == pytest.approx(mid) and g.bottom == pytest.approx(bottom)
    assert g.score == pytest.approx(bottom - mid)


def test_seed_rule_uses_only_the_central_strips():
    n = strips(0.5, 0.5, other=0.0)
    n[:, :30] = 1.0    # a near wall on the left does not matter
    n[75:95, 66:] = 1.0
    assert not seed_ground_check(n).hazard
    assert seed_ground_check(strips(0.2, 0.9), threshold=0.8).hazard is False


def test_seed_rule_ignores_nan_and_reports_missing_strip():
    n = strips(0.2, 0.9)
    n[35:45, 35:65] = np.nan
    assert seed_ground_check(n).hazard
    n[35:55, :] = np.nan
    g = seed_ground_check(n)
    assert not g.hazard and "no depth" in g.reason


def test_ground_plane_flat_floor_is_consistent_and_step_is_not():
    rows = np.arange(100, dtype=np.float32)[:, None] / 100
    floor = np.clip((rows - 0.3) / 0.7, 0, 1) * np.ones((1, 100), np.float32)  # inverse depth affine in row
    assert seed_ground_check(floor).hazard  # the seed's rule fires on a flat floor ...
    assert not ground_plane_check(floor).hazard  # ... the plane check does not
    drop = floor.copy()
    drop[:60] *= 0.3  # beyond the edge the ground is much farther than the plane predicts
    g = ground_plane_check(drop)
    assert g.hazard and g.score == pytest.approx(0.7, abs=0.05)
    wall = floor.copy()
    wall[:60] = 0.9
    assert not ground_plane_check(wall).hazard
    clutter = drop.copy()
    clutter[75:95:2] = 0.2  # the bottom strip is no plane: no claim either way
    g = ground_plane_check(clutter)
    assert not g.hazard and "not planar" in g.reason


# --------------------------------------------------------------------------- decision engine branches

def objs(*items):
    """items: (zone, tier, class, confidence, nearness)"""
    if not items:
        return SceneObjects()
    z, t, c, p, n = zip(*items)
    return SceneObjects(np.array(z, object), np.array(t, object), np.array(n, np.float32),
                        np.full(len(items), np.nan, np.float32), np.array(c, object), np.array(p, np.float32),
                        np.array(["nearness"] * len(items), object))


HAZ = seed_ground_check(strips(0.1, 0.9))
NOHAZ = seed_ground_check(strips(0.5, 0.5))


@pytest.mark.parametrize("scene,ground,action,rule,message", [
    (objs(("center", "near", "person", 0.9, 0.8)), HAZ, Action.STOP, "ground_hazard", "Stop. Drop ahead."),
    (objs(("center", "near", "person", 0.9, 0.8)), NOHAZ, Action.TURN_LEFT, "center_blocked",
     "Person ahead. Center blocked. Turn left."),
    (objs(("center", "medium", "car", 0.9, 0.5), ("left", "near", "person", 0.9, 0.9)), None,
     Action.TURN_RIGHT, "center_blocked", "Car ahead. Center blocked. Turn right."),
    (objs(("center", "far", "person", 0.9, 0.2)), None, Action.FORWARD, "path_clear", "Path clear."),
    (objs(("left", "near", "person", 0.9, 0.9)), None, Action.SLIGHT_RIGHT, "side_obstacle",
     "Person close on your left. Step slightly right."),
    (objs(("right", "near", "bicycle", 0.9, 0.9)), None, Action.SLIGHT_LEFT, "side_obstacle",
     "Bicycle close on your right. Step slightly left."),
    (objs(("right", "near", "car", 0.9, 0.9), ("left", "near", "car", 0.9, 0.9)), None, Action.CAUTION,
     "side_obstacles", "Obstacles close on both sides. Go slowly."),
    (objs(("left", "medium", "person", 0.9, 0.5)), None, Action.FORWARD, "path_clear", "Path clear."),
    (objs(("center", "near", "person", 0.9, 0.9), ("left", "near", "car", 0.9, 0.9),
          ("right", "near", "car", 0.9, 0.9)), None, Action.STOP, "all_blocked",
     "Person ahead. Both sides blocked. Stop."),
    (objs(("center", "unknown", "person", 0.9, np.nan)), None, Action.CAUTION, "center_unknown",
     "Person ahead. Distance unknown. Go slowly."),
    (objs(), None, Action.FORWARD, "path_clear", "Path clear."),
    (None, None, Action.FORWARD, "path_clear", "Path clear."),
])
def test_decision_branches(scene, ground, action, rule, message):
    d = decide(scene, ground=ground)
    assert (d.action, d.rule, d.message) == (action, rule, message)
    assert d.reasons, "every decision carries its reasons"


def test_ground_hazard_overrides_everything_and_keeps_other_reasons():
    scene = objs(("center", "near", "person", 0.9, 0.9), ("left", "near", "car", 0.9, 0.9))
    w = [HazardWarning("collision", "warning", "car 3 m", distance_m=3.0)]
    d = decide(scene, ground=HAZ, warnings=w, proposals={"grid_direction": Decision(Action.TURN_LEFT, "x")})
    assert d.action is Action.STOP and d.severity is Severity.CRITICAL and d.rule == "ground_hazard"
    assert {"also: collision_warning", "also: center_blocked"} <= set(d.reasons)


def test_ground_drop_warning_counts_as_ground_hazard():
    d = decide(objs(), warnings=[HazardWarning("ground_drop", "warning", "stairs")])
    assert d.rule == "ground_hazard" and d.action is Action.STOP


@pytest.mark.parametrize("left,right,turn", [
    # (class, conf, nearness) on each side; the lower summed risk wins
    ([("person", 0.9, 0.9)], [], Action.TURN_RIGHT),
    ([], [("person", 0.9, 0.9)], Action.TURN_LEFT),
    ([("person", 0.9, 0.5)], [("person", 0.9, 0.2)], Action.TURN_RIGHT),  # distance
    ([("car", 0.9, 0.5)], [("chair", 0.9, 0.5)], Action.TURN_RIGHT),     # class weight 1.0 vs 0.7
    ([("car", 0.3, 0.5)], [("car", 0.9, 0.5)], Action.TURN_LEFT),        # confidence
    ([("chair", 0.9, 0.3), ("chair", 0.9, 0.3)], [("chair", 0.9, 0.5)], Action.TURN_RIGHT),  # sum
])
def test_risk_based_side_choice(left, right, turn):
    items = [("center", "near", "person", 0.9, 0.9)]
    items += [("left", "medium", c, p, n) for c, p, n in left]
    items += [("right", "medium", c, p, n) for c, p, n in right]
    d = decide(objs(*items))
    assert d.action is turn and d.rule == "center_blocked"
    assert any(r.startswith("risk left=") for r in d.reasons)


def test_risk_weights_are_configurable():
    scene = objs(("center", "near", "person", 0.9, 0.9), ("left", "medium", "car", 0.3, 0.6),
                 ("right", "medium", "car", 0.9, 0.4))
    # proximity only: left 0.6 > right 0.4 -> turn right; confidence only: left 0.3 < right 0.9 -> left
    assert decide(scene, config=ReasoningConfig(weight_confidence=0, weight_class=0)).action is Action.TURN_RIGHT
    assert decide(scene, config=ReasoningConfig(weight_distance=0, weight_class=0)).action is Action.TURN_LEFT
    r = object_risk(scene, ReasoningConfig(class_weights={"car": 2.0}))
    assert r[1] == pytest.approx(0.6 * 2.0 * 0.3)


def test_tie_follows_grid_direction_else_left():
    scene = objs(("center", "near", "person", 0.9, 0.9))
    assert decide(scene).action is Action.TURN_LEFT
    grid = {"grid_direction": Decision(Action.TURN_RIGHT, "", rule="grid")}
    d = decide(scene, proposals=grid)
    assert d.action is Action.TURN_RIGHT and "tie broken by grid_direction" in d.reasons


@pytest.mark.parametrize("scene,warnings,proposals,action,rule,severity", [
    # collision WARNING outranks a center blocker
    (objs(("center", "near", "person", 0.9, 0.9)), [HazardWarning("collision", "warning", distance_m=4.2)], {},
     Action.STOP, "collision_warning", Severity.CRITICAL),
    # a critical proposal (sub-system fail-safe) outranks objects
    (objs(("center", "near", "person", 0.9, 0.9)), [],
     {"forward_path": Decision(Action.STOP, "Stop.", severity=Severity.CRITICAL, rule="stop_turn")},
     Action.STOP, "proposal:forward_path", Severity.CRITICAL),
    # objects' center blocker outranks a plain proposal STOP and a grid turn
    (objs(("center", "near", "person", 0.9, 0.9)), [],
     {"grid_direction": Decision(Action.STOP, "x", severity=Severity.WARNING)},
     Action.TURN_LEFT, "center_blocked", Severity.WARNING),
    # proposal STOP outranks a proposal turn and side obstacles
    (objs(("left", "near", "car", 0.9, 0.9)), [],
     {"grid_direction": Decision(Action.TURN_RIGHT, "x"), "forward_path": Decision(Action.STOP, "x")},
     Action.STOP, "proposal:forward_path", Severity.WARNING),
    # grid turn outranks collision caution and side obstacles
    (objs(("left", "near", "car", 0.9, 0.9)), [HazardWarning("collision", "caution")],
     {"grid_direction": Decision(Action.TURN_RIGHT, "x")},
     Action.TURN_RIGHT, "proposal:grid_direction", Severity.WARNING),
    # a collision WARNING about a car beside the ego path (left zone) only cautions
    (objs(("left", "medium", "car", 0.9, 0.9)), [HazardWarning("collision", "warning", distance_m=8.0, object_index=0)],
     {}, Action.CAUTION, "collision_caution", Severity.ADVISORY),
    # collision caution outranks side obstacles
    (objs(("left", "near", "car", 0.9, 0.9)), [HazardWarning("collision", "caution", object_index=0)], {},
     Action.CAUTION, "collision_caution", Severity.ADVISORY),
    # side obstacle outranks a proposal caution
    (objs(("left", "near", "car", 0.9, 0.9)), [], {"forward_path": Decision(Action.CAUTION, "x")},
     Action.SLIGHT_RIGHT, "side_obstacle", Severity.ADVISORY),
    # proposal caution outranks path clear
    (objs(), [], {"forward_path": Decision(Action.CAUTION, "x")}, Action.CAUTION, "proposal:forward_path",
     Severity.ADVISORY),
    # forward proposals and SAFE warnings leave the path clear
    (objs(), [HazardWarning("collision", "safe")], {"forward_path": Decision(Action.FORWARD, "x")},
     Action.FORWARD, "path_clear", Severity.INFO),
])
def test_precedence_with_warnings_and_proposals(scene, warnings, proposals, action, rule, severity):
    d = decide(scene, warnings=warnings, proposals=proposals)
    assert (d.action, d.rule, d.severity) == (action, rule, severity)


def test_collision_message_names_object_and_distance():
    scene = objs(("center", "near", "car", 0.9, 0.9))
    d = decide(scene, warnings=[HazardWarning("collision", "warning", object_index=0, distance_m=4.2, ttc_s=1.1)])
    assert d.message == "Stop. Car ahead, 4 metres."
    assert any("ttc 1.1 s" in r for r in d.reasons)


def test_unknown_policy_medium_and_ignore():
    scene = objs(("center", "unknown", "person", 0.9, np.nan))
    assert decide(scene, config=ReasoningConfig(unknown_policy="medium")).rule == "center_blocked"
    assert decide(scene, config=ReasoningConfig(unknown_policy="ignore")).rule == "path_clear"


def test_messages_vocabulary_and_translation():
    en = Messages("en")
    assert en.noun("person") == "Person" and en.noun("class_7") == "Obstacle" and en.noun("fire_hydrant") \
        == "Fire hydrant" and en.noun("kangaroo") == "Kangaroo"
    d = decide(objs(("center", "near", "car", 0.9, 0.9)), config=ReasoningConfig(language="de"))
    assert d.message == "Auto voraus. Mitte blockiert. Links abbiegen."


# --------------------------------------------------------------------------- bad input, via the stage

def result_with(detections=None, depth=None, **kw):
    return FrameResult(Frame(np.zeros((H, W, 3), np.uint8)), detections=detections, depth=depth, **kw)


def test_stage_end_to_end_writes_zone_tier_and_decision():
    stage = build(Config())
    n = np.full((H, W), 0.2, np.float32)
    n[100:400, 300:340] = 0.9
    r = result_with(dets([box_at(0.5), box_at(0.1)], [0, 2]), DepthMap(n))
    stage(r)
    assert r.decision.message == "Person ahead. Center blocked. Turn right."
    assert list(r.detections.data["zone"]) == ["center", "left"]
    assert list(r.detections.data["tier"]) == ["near", "far"]
    assert r.extras["ground"]["method"] == "ground_plane"  # the default since the seed rule alarms on flat ground
    assert {"reasoning.zones", "reasoning.decide", "reasoning.ground"} <= set(r.timings)
    rec = r.to_dict()
    assert rec["detections"][0]["zone"] == "center" and rec["decision"]["rule"] == "center_blocked"


@pytest.mark.parametrize("case", ["no_depth", "empty", "unknown_class", "nan_nearness", "nan_conf", "nothing",
                                  "tiny_depth", "box_outside"])
def test_bad_inputs_never_raise(case):
    stage = build(load_config(overrides={"reasoning": {"hazard": "ground_plane"}}))
    depth = DepthMap(np.full((H, W), 0.5, np.float32))
    if case == "no_depth":
        r = result_with(dets([box_at(0.5)], [0]))
    elif case == "empty":
        r = result_with(Detections.empty(NAMES), depth)
    elif case == "unknown_class":
        r = result_with(dets([box_at(0.5)], [77]), depth)
    elif case == "nan_nearness":
        r = result_with(dets([box_at(0.5)], [0]))
        o = classify(r.detections, None, W)
        o.nearness[:] = np.nan
        d = decide(o, ground=seed_ground_check(np.full((H, W), np.nan)))
        assert d.rule == "center_unknown"
        return
    elif case == "nan_conf":
        r = result_with(dets([box_at(0.5)], [0], conf=[np.nan]), depth)
    elif case == "tiny_depth":
        r = result_with(dets([box_at(0.5)], [0]), DepthMap(np.full((2, 2), 0.9, np.float32)))
    elif case == "box_outside":
        r = result_with(dets([[700, 500, 900, 700]], [0]), depth)
    else:
        r = result_with()
    stage(r)
    assert isinstance(r.decision, Decision) and r.decision.message
    expected = {"no_depth": "center_unknown", "empty": "path_clear", "unknown_class": "center_blocked",
                "nan_conf": "center_blocked", "nothing": "no_input", "tiny_depth": "center_blocked",
                "box_outside": "path_clear"}[case]
    assert r.decision.rule == expected
    if case == "unknown_class":
        assert r.decision.message.startswith("Obstacle ahead.")
    if case == "nothing":
        assert r.decision.action is Action.STOP


def test_build_respects_enabled():
    assert build(load_config(overrides={"reasoning": {"enabled": False}})) is None


def test_benchmark_rows():
    from clearway.bench.micro import reasoning as benchmarks

    rows = benchmarks.run(quick=True)
    names = [r.name for r in rows]
    assert names[:2] == ["reasoning.step empty frame", "reasoning.step 20 objects"]
    step = rows[1]
    assert step.target_ms == 0.2 and step.baseline == names[0] and step.ratio > 0 and step.stats.n == 200
    d = decide(classify(*benchmarks.scene(20)[:2], 640))
    assert d.reasons


_ZONE = st.sampled_from(["left", "center", "right"])
_TIER = st.sampled_from(["near", "medium", "far", "unknown"])
_NUM = st.one_of(st.floats(0, 1), st.just(float("nan")))


@given(st.lists(st.tuples(_ZONE, _TIER, st.sampled_from(["person", "class_9", "", "car"]), _NUM, _NUM),
                max_size=8),
       st.lists(st.tuples(st.sampled_from(["collision", "ground_drop", "other"]),
                          st.sampled_from(["safe", "caution", "warning"]),
                          st.one_of(st.none(), st.integers(-3, 10)),
                          st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True))), max_size=3),
       st.dictionaries(st.sampled_from(["forward_path", "grid_direction", "other"]),
                       st.tuples(st.sampled_from(list(Action)), st.sampled_from(list(Severity))), max_size=3),
       st.booleans())
def test_decide_never_raises(items, warns, props, hazard):
    scene = objs(*items)
    warnings = [HazardWarning(k, lvl, object_index=i, distance_m=d) for k, lvl, i, d in warns]
    proposals = {k: Decision(a, "", severity=s) for k, (a, s) in props.items()}
    d = decide(scene, ground=HAZ if hazard else NOHAZ, warnings=warnings, proposals=proposals)
    assert isinstance(d, Decision) and d.message and d.reasons and d.rule
    if hazard:
        assert d.action is Action.STOP and d.rule == "ground_hazard"


def test_collision_zones_config_widens_the_ego_path():
    from clearway.config import ReasoningConfig

    warn = [HazardWarning("collision", "warning", distance_m=8.0, object_index=0)]
    left_car = objs(("left", "medium", "car", 0.9, 0.9))
    assert decide(left_car, warnings=warn).action is Action.CAUTION
    wide = ReasoningConfig(collision_zones=["left", "center", "right"])
    d = decide(left_car, warnings=warn, config=wide)
    assert d.action is Action.STOP and d.rule == "collision_warning"


def test_far_ground_drop_cautions_near_drop_stops():
    far = [HazardWarning("ground_drop", "caution", "drop 4.2 m ahead", distance_m=4.2)]
    d = decide(None, warnings=far)
    assert d.action is Action.CAUTION and d.rule == "drop_caution" and "Drop ahead, 4 metres" in d.message
    near = [HazardWarning("ground_drop", "warning", "drop 1.5 m ahead", distance_m=1.5)]
    d = decide(None, warnings=near)
    assert d.action is Action.STOP and d.rule == "ground_hazard" and d.severity is Severity.CRITICAL
