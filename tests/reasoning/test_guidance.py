"""Guidance you can trust: stable decisions and speech, walker vocabulary, near-field
blocking from dense depth, no drop alarms on flat ground, and ``clearway eval guidance``."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from clearway import Detections
from clearway.config import Config, load_config
from clearway.errors import InputError
from clearway.reasoning.stage import build
from clearway.speech import stage as speech_stage
from clearway.types import Action, Decision, DepthMap, Frame, FrameResult, Severity

W, H = 640, 360
NAMES = {0: "person", 1: "bicycle", 2: "car", 6: "train", 23: "giraffe"}
TURN = Decision(Action.TURN_LEFT, "Obstacle ahead. Turn left.", ("test",), Severity.WARNING, "proposal:test")


def changes(actions) -> int:
    return sum(a != b for a, b in itertools.pairwise(actions))


def frame(i: int, t: float) -> Frame:
    return Frame(np.zeros((H, W, 3), np.uint8), index=i, timestamp=t)


def empty_dets() -> Detections:
    return Detections(np.zeros((0, 4), np.float32), [], [], NAMES)


def dets(boxes, classes, conf=None) -> Detections:
    conf = [0.9] * len(boxes) if conf is None else conf
    return Detections(np.array(boxes, np.float32).reshape(-1, 4), conf, classes, NAMES)


# --------------------------------------------------------------------------- stable decisions


def flicker_results(seconds: float = 3.0, dt: float = 1 / 15):
    """A warning proposed on every other frame, nothing on the others (the 67 ms alternation)."""
    out = []
    for i in range(int(seconds / dt)):
        r = FrameResult(frame(i, i * dt), detections=empty_dets())
        if i % 2 == 0:
            r.proposals["test"] = TURN
        out.append(r)
    return out


def test_flicker_does_not_alternate_the_decision():
    stage = build(Config())
    actions = []
    for r in flicker_results():
        stage(r)
        actions.append(r.decision.action)
    # before: turn_left / forward alternated every frame (44 changes in 3 s)
    assert changes(actions) == 0
    assert set(actions) == {Action.TURN_LEFT}


def test_path_clear_only_after_it_has_held():
    stage = build(Config())
    dt, out = 1 / 15, []
    for i in range(60):  # 2 s warning, then 2 s clear
        r = FrameResult(frame(i, i * dt), detections=empty_dets())
        if i < 30:
            r.proposals["test"] = TURN
        stage(r)
        out.append(r.decision.action)
    first_clear = out.index(Action.FORWARD)
    assert (first_clear - 30) * dt == pytest.approx(Config().reasoning.clear_dwell_s, abs=dt)
    assert changes(out) == 1


def test_a_more_severe_decision_takes_over_at_once():
    from clearway.reasoning.engine import DecisionStabiliser

    st = DecisionStabiliser(1.0, 0.5)
    clear = Decision(Action.FORWARD, "Path clear.", (), Severity.INFO, "path_clear")
    stop = Decision(Action.STOP, "Stop. Drop ahead.", (), Severity.CRITICAL, "ground_hazard")
    assert st.update(clear, 0.0).action is Action.FORWARD
    assert st.update(TURN, 0.1) is TURN  # more severe: at once
    assert st.update(stop, 0.2) is stop
    assert st.update(TURN, 0.3).action is Action.STOP  # sideways/milder: held ...
    assert st.update(TURN, 1.2).action is Action.STOP
    assert st.update(TURN, 1.31).action is Action.TURN_LEFT  # ... for dwell_s
    # two alternating other decisions cannot keep a stale warning forever
    st2 = DecisionStabiliser(1.0, 0.5)
    st2.update(stop, 0.0)
    acts = [st2.update(TURN if i % 2 else clear, 0.1 * i).action for i in range(1, 20)]
    assert acts[-1] is not Action.STOP
    # the clock going backwards is a new source
    assert st.update(clear, 0.0).action is Action.FORWARD


def spoken_for(results, cfg: Config):
    stage = speech_stage.build(cfg)
    said = []
    try:
        for r in results:
            stage(r)
            if "speech" in r.extras:
                said.append((round(r.frame.timestamp, 2), r.extras["speech"]["say"]))
    finally:
        stage.close()
    return said


def test_speech_never_says_path_clear_between_two_warnings():
    cfg = load_config(overrides={"speech": {"enabled": True, "backend": "none"}})
    results = []
    dt = 1 / 15
    for i in range(int(4 / dt)):  # raw decisions 67 ms apart: warning, clear, warning, ...
        d = TURN if i % 2 == 0 else Decision(Action.FORWARD, "Path clear.", (), Severity.INFO, "path_clear")
        results.append(FrameResult(frame(i, i * dt), decision=d))
    said = spoken_for(results, cfg)
    # before: 'Obstacle ahead. Turn left.' and 'Path clear.' spoken alternately (every 67 ms)
    assert "Path clear." not in [s for _, s in said]
    assert len(said) <= 1


def test_speech_announces_held_decisions_and_the_all_clear():
    cfg = load_config(overrides={"speech": {"enabled": True, "backend": "none"}})
    dt, results = 1 / 15, []
    clear = Decision(Action.FORWARD, "Path clear.", (), Severity.INFO, "path_clear")
    for i in range(int(8 / dt)):  # 1 s clear, 3 s blocked, 4 s clear
        t = i * dt
        results.append(FrameResult(frame(i, t), decision=TURN if 1.0 <= t < 4.0 else clear))
    said = spoken_for(results, cfg)
    sp = cfg.speech
    assert [s for _, s in said] == ["Obstacle ahead. Turn left.", "Path clear."]  # no greeting at the start
    assert said[0][0] == pytest.approx(1.0 + sp.hold_s, abs=dt)
    assert said[1][0] == pytest.approx(4.0 + sp.clear_hold_s, abs=dt)


def test_spoken_messages_matches_the_speech_stage():
    from clearway.speech.policy import AnnouncementGate, VoicePolicy, spoken_messages

    cfg = load_config(overrides={"speech": {"enabled": True, "backend": "none"}})
    results = flicker_results(6.0)
    stage = build(Config())
    for r in results:
        stage(r)
    decisions = [r.decision for r in results]
    sp = cfg.speech
    sim = spoken_messages(decisions, [r.frame.timestamp for r in results],
                          AnnouncementGate(sp.hold_s, sp.clear_hold_s, sp.reminder_s),
                          VoicePolicy(sp.repeat_delay_s, sp.similarity, sp.interrupt_critical))
    real = spoken_for([FrameResult(r.frame, decision=r.decision) for r in results], cfg)
    assert [(round(t, 2), s) for t, s in sim] == real and len(real) == 1


# --------------------------------------------------------------------------- words


def test_walker_vocabulary_never_says_giraffe_or_train():
    cfg = load_config(preset="glasses")
    near = np.full((H, W), 1.2, np.float32)  # every box is 1.2 m away (metric depth)
    depth = DepthMap(np.full((H, W), 0.8, np.float32), metric_m=near)
    said = {}
    for cls, conf in (("giraffe", 0.9), ("train", 0.9), ("person", 0.9), ("person", 0.4), ("car", 0.8)):
        stage = build(cfg)
        cid = {v: k for k, v in NAMES.items()}[cls]
        r = FrameResult(frame(0, 0.0), detections=dets([[280, 60, 360, 300]], [cid], [conf]), depth=depth)
        stage(r)
        said[(cls, conf)] = r.decision.message
    # before: "Giraffe ahead. ..." and "Train ahead. ..."
    assert said[("giraffe", 0.9)].startswith("Obstacle ahead")
    assert said[("train", 0.9)].startswith("Obstacle ahead")
    assert said[("person", 0.9)].startswith("Person ahead")
    assert said[("person", 0.4)].startswith("Obstacle ahead")  # below spoken_min_conf: a guess
    assert said[("car", 0.8)].startswith("Car ahead")


def test_messages_names_allow_list_and_confidence():
    from clearway.reasoning.messages import Messages

    m = Messages("en", names={"motorcycle": "scooter"}, allowed=["person", "motorcycle"], min_conf=0.5)
    assert m.noun("motorcycle", 0.9) == "Scooter" and m.noun("person") == "Person"
    assert m.noun("giraffe", 0.99) == "Obstacle" and m.noun("person", 0.3) == "Obstacle"
    assert Messages("en").noun("giraffe") == "Giraffe"  # the default vocabulary keeps every name


# --------------------------------------------------------------------------- dense evidence


def wall_depth(distance_m: float, cols: tuple[float, float] = (0.0, 1.0)) -> DepthMap:
    """Floor 4-10 m away, a wall ``distance_m`` away over the columns ``cols`` (fractions)."""
    z = np.linspace(10.0, 4.0, H, dtype=np.float32)[:, None] * np.ones((1, W), np.float32)
    c1, c2 = int(cols[0] * W), int(cols[1] * W)
    z[: int(0.8 * H), c1:c2] = distance_m
    return DepthMap(np.clip(1.0 / z, 0, 1).astype(np.float32), metric_m=z)


def run_frames(stage, depth: DepthMap, n: int = 4, dt: float = 1 / 15):
    out = []
    for i in range(n):
        r = FrameResult(frame(i, i * dt), detections=empty_dets(), depth=depth)
        stage(r)
        out.append(r)
    return out


def test_a_wall_the_detector_does_not_name_blocks_the_path():
    stage = build(load_config(preset="glasses"))
    last = run_frames(stage, wall_depth(1.0))[-1]
    # before: "Path clear." (30 of 35 blocked walk frames were called FORWARD)
    assert last.decision.action is Action.STOP and last.decision.rule == "proposal:nearfield"
    assert last.extras["nearfield"]["center"] == pytest.approx(1.0)
    stage.reset()
    side = run_frames(stage, wall_depth(1.0, (0.0, 0.6)))[-1]  # wall on the left and centre: turn right
    assert side.decision.action is Action.TURN_RIGHT
    stage.reset()
    far = run_frames(stage, wall_depth(3.5))[-1]  # beyond the rubric's 2-2.5 m: not in the way
    assert far.decision.action is Action.FORWARD


def test_nearfield_shares_hand_computed():
    from clearway.reasoning.nearfield import near_shares, nearfield_check

    z = np.full((10, 9), 5.0, np.float32)
    z[3:7, 3:6] = 1.0  # the whole centre band of the centre third
    z[4, 0:3] = 1.0  # a quarter of the left zone's band rows (4 rows: 3.5-6.5 -> rows 3..6)
    z[:, 6:] = np.nan  # right: unknown
    left, center, right = near_shares(z, 2.0, (0.35, 0.65), 1 / 3, 2 / 3)
    assert (left, center) == (pytest.approx(0.25), pytest.approx(1.0)) and math.isnan(right)
    nf = nearfield_check(z, 2.0, 0.25, (0.35, 0.65), 1 / 3, 2 / 3)
    assert nf.blocked and nf.proposal().action is Action.STOP  # left is at the share, right unknown
    with pytest.raises(InputError):
        near_shares(np.zeros(5), 2.0, (0.35, 0.65), 1 / 3, 2 / 3)


def test_single_frame_depth_spike_is_not_a_wall():
    stage = build(load_config(preset="glasses"))
    clear, wall = wall_depth(6.0), wall_depth(1.0)
    out = []
    for i, d in enumerate([clear, wall, clear, clear, wall, clear]):
        r = FrameResult(frame(i, i / 15), detections=empty_dets(), depth=d)
        stage(r)
        out.append(r.decision.action)
    assert set(out) == {Action.FORWARD}


# --------------------------------------------------------------------------- drops


def flat_floor(h: int = H, w: int = W) -> DepthMap:
    """Inverse depth of a flat floor is affine in the row below the horizon (row 0.3 h)."""
    rows = np.arange(h, dtype=np.float32)[:, None]
    n = np.clip((rows - 0.3 * h) / (0.7 * h), 0, 1) * np.ones((1, w), np.float32)
    return DepthMap(n.astype(np.float32))


def test_flat_floor_raises_no_drop_by_default():
    stage = build(Config())
    out = run_frames(stage, flat_floor(), 6)
    # before: the seed strip rule said "Stop. Drop ahead." on every frame of a flat floor
    assert all(r.decision.rule != "ground_hazard" for r in out)
    assert out[-1].extras["ground"]["method"] == "ground_plane"


def test_a_drop_needs_to_persist():
    stage = build(Config())
    n = flat_floor().nearness.copy()
    n[: int(0.6 * H)] *= 0.2  # the floor falls away beyond the bottom strip: a step down
    drop = DepthMap(n)
    assert build(Config()).config.hazard_persist_s == pytest.approx(0.2)
    rules = []
    for i, d in enumerate([drop, flat_floor(), drop, drop, drop, drop]):
        r = FrameResult(frame(i, i / 15), detections=empty_dets(), depth=d)
        stage(r)
        rules.append(r.decision.rule)
    assert rules[:4] == ["path_clear"] * 4  # one frame alone, then under 0.2 s
    assert rules[-1] == "ground_hazard"  # flagged for 0.2 s: reported


# --------------------------------------------------------------------------- metrics, hand-computed


def test_guidance_scores_hand_computed():
    from clearway.metrics import guidance as gm

    F, T, S, L, R = Action.FORWARD, Action.TURN_LEFT, Action.STOP, Action.SLIGHT_LEFT, Action.TURN_RIGHT
    unsafe = [False, False, True, True, None, True, False]
    sides = ["ahead", "ahead", "left", "none", "right", "right", "ahead"]
    acts = [F, T, T, F, R, S, L]
    times = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    s = gm.guidance_scores(unsafe, sides, acts, times, times, acts, spoken=3)
    # safe frames 0, 1, 6: frame 1 called unsafe -> FUR 1/3; unsafe frames 2, 3, 5: frame 3 called safe -> FSR 1/3
    assert s.frames == 6 and s.excluded_unsure == 1
    assert s.false_safe_rate == pytest.approx(1 / 3) and s.false_unsafe_rate == pytest.approx(1 / 3)
    # ahead<->safe: 0 yes, 1 no, 6 yes (slight); left: 2 yes; none<->stop: 3 no; right: 5 no -> 3/6
    assert s.direction_agreement == pytest.approx(0.5) and s.direction_frames == 6
    # F-T, T-F, F-R, R-S, S-L: 5 changes over 7 s (6 s span + 1 s frame interval)
    assert s.duration_s == pytest.approx(7.0) and s.changes_per_10s == pytest.approx(50 / 7)
    assert s.spoken_per_min == pytest.approx(3 * 60 / 7)
    # episodes: frames 2-3 (the unsure frame 4 does not break it) ... 2-5 as one run; warned at 2.0 at once
    assert s.episodes == 1 and s.missed_episodes == 0 and s.mean_delay_s == pytest.approx(0.0)


def test_warning_delays_and_episodes():
    from clearway.metrics import guidance as gm

    eps = gm.unsafe_episodes([0, 1, 2, 3, 4, 5, 6], [False, True, True, False, None, True, None])
    assert eps == [(1.0, 2.0), (5.0, 5.0)]
    dt = [0.0, 0.5, 1.0, 1.4, 2.0, 5.0, 5.5]
    du = [False, False, False, True, False, False, False]
    out = gm.warning_delays([0, 1, 2, 3, 4, 5, 6], [False, True, True, False, None, True, None], dt, du)
    assert out[0].delay_s == pytest.approx(0.4) and out[1].delay_s is None
    assert gm.clip_duration([0.0]) != gm.clip_duration([0.0])  # NaN
    assert gm.side_agrees("left", Action.SLIGHT_LEFT) and not gm.side_agrees("ahead", Action.STOP)
    with pytest.raises(InputError):
        gm.side_agrees("up", Action.STOP)
    with pytest.raises(InputError):
        gm.changes_per_10s([0.0, 1.0], [Action.STOP])


# --------------------------------------------------------------------------- readers and bad input

HEADER = "frame,time_s,centre_blocked,free_side,nearest,approx_distance_m,drop_ahead,notes\n"


def write_csv(tmp_path, body: str, header: str = HEADER):
    p = tmp_path / "walk.csv"
    p.write_text(header + body, encoding="utf-8")
    return p


def test_walk_reader(tmp_path):
    from clearway.eval.guidance import read_walk_labels

    p = write_csv(tmp_path, "0,0.00,no,ahead,wall,6,no,clear\n10,0.33,yes,none,door,0.5,no,\n"
                            "20,0.67,unsure,right,door,far,unsure,blur\n")
    labs = read_walk_labels(p)
    assert [(lab.frame, lab.unsafe, lab.free_side, lab.drop) for lab in labs] == [
        (0, False, "ahead", False), (10, True, "none", False), (20, None, "right", None)]
    assert labs[2].distance_m == math.inf and labs[1].distance_m == 0.5


@pytest.mark.parametrize("body,header,message", [
    ("0,0.00,maybe,ahead,wall,6,no,\n", HEADER, "walk.csv:2: centre_blocked 'maybe'"),
    ("0,0.00,no,up,wall,6,no,\n", HEADER, "walk.csv:2: free_side 'up'"),
    ("0,0.00,no,ahead,wall,6,perhaps,\n", HEADER, "walk.csv:2: drop_ahead 'perhaps'"),
    ("0,0.00,no,ahead,wall,six,no,\n", HEADER, "walk.csv:2: approx_distance_m 'six'"),
    ("x,0.00,no,ahead,wall,6,no,\n", HEADER, "walk.csv:2: frame 'x'"),
    ("0,0.00,no,ahead,wall,6,no,\n0,0.00,no,ahead,wall,6,no,\n", HEADER, "walk.csv:3: frame 0 is labelled twice"),
    ("30,5.00,no,ahead,wall,6,no,\n", HEADER, "walk.csv:2: time_s 5.0 does not match frame 30"),
    ("0,0.00,no\n", HEADER, "walk.csv:2: 3 fields"),
    ("0,0.00,no,ahead\n", "frame,time_s,centre_blocked,free_side\n", "walk.csv:1: missing column(s) nearest"),
    ("", HEADER, "no label rows"),
])
def test_walk_reader_bad_input_names_file_and_line(tmp_path, body, header, message):
    from clearway.eval.guidance import read_walk_labels

    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_walk_labels(write_csv(tmp_path, body, header))


def test_highway_and_kitti_readers_bad_input(tmp_path):
    from clearway.eval.guidance import read_highway_stills, read_kitti_guidance

    with pytest.raises(InputError, match="not found"):
        read_highway_stills(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no images"):
        read_highway_stills(tmp_path / "empty")
    k = tmp_path / "kitti"
    (k / "image_2").mkdir(parents=True)
    with pytest.raises(InputError, match="no label_2"):
        read_kitti_guidance(k)
    (k / "label_2").mkdir()
    (k / "image_2" / "000001.png").write_bytes(b"x")
    with pytest.raises(InputError, match="no label file"):
        read_kitti_guidance(k)
    (k / "label_2" / "000001.txt").write_text("Car 0 0 0 1 2 3\n")
    with pytest.raises(InputError, match=r"000001.txt:1: expected 15 fields"):
        read_kitti_guidance(k)
    with pytest.raises(InputError, match="unknown ego"):
        read_kitti_guidance(k, ego="bird")


def kitti_line(cls: str, x: float, z: float, w: float = 1.6, length: float = 4.0, ry: float = -math.pi / 2) -> str:
    """A KITTI label line; ``ry = -pi/2``: driving away along the camera's z axis (KITTI convention)."""
    return f"{cls} 0.00 0 0.0 100 100 200 200 1.5 {w} {length} {x} 1.65 {z} {ry}\n"


def test_kitti_corridor_label_hand_computed(tmp_path):
    from clearway.eval.guidance import read_kitti_guidance, stopping_distance_m

    assert stopping_distance_m(13.9) == pytest.approx(13.9 + 13.9 ** 2 / 12)  # 30.0 m
    k = tmp_path / "kitti"
    (k / "image_2").mkdir(parents=True)
    (k / "label_2").mkdir()
    cases = {
        "a": kitti_line("Car", 0.0, 15.0),          # in the lane at 13 m (rear corner): unsafe
        "b": kitti_line("Car", 3.5, 10.0),          # adjacent lane: x from 2.7 to 4.3 > 1.8: safe
        "c": kitti_line("Car", 0.0, 45.0),          # in the lane, beyond 30 m: safe
        "d": kitti_line("Car", 2.8, 12.0, ry=0.0),  # across the road (ry = 0): x 0.8..4.8 overlaps: unsafe
        "e": kitti_line("DontCare", 0.0, 5.0),      # ignored
        "f": kitti_line("Pedestrian", -1.5, 8.0, w=0.6, length=0.8),  # x -1.8..-1.2: overlaps the edge
    }
    for name, line in cases.items():
        (k / "image_2" / f"{name}.png").write_bytes(b"x")
        (k / "label_2" / f"{name}.txt").write_text(line)
    labs = {lab.image.stem: lab for lab in read_kitti_guidance(k)}
    assert {n: lab.unsafe for n, lab in labs.items()} == {"a": True, "b": False, "c": False, "d": True, "e": False,
                                                           "f": True}
    assert labs["a"].distance_m == pytest.approx(13.0)
    walker = {lab.image.stem: lab.unsafe for lab in read_kitti_guidance(k, ego="walker")}
    assert not any(walker.values())  # nothing within 2 m


# --------------------------------------------------------------------------- the eval command


def test_eval_guidance_cli_on_predictions(tmp_path):
    from clearway.cli.main import cli

    csv = write_csv(tmp_path, "0,0.00,no,ahead,path,6,no,\n10,0.33,yes,left,wall,1,no,\n"
                              "20,0.67,yes,left,wall,1,no,\n30,1.00,unsure,left,wall,2,no,\n")
    acts = {0: Action.FORWARD, 10: Action.FORWARD, 14: Action.TURN_LEFT, 20: Action.TURN_LEFT, 30: Action.TURN_LEFT}
    pred = tmp_path / "run.jsonl"
    with pred.open("w") as fh:
        fh.write(json.dumps({"schema": 1, "kind": "start"}) + "\n")
        for i in range(0, 32, 2):
            a = acts.get(i, acts[max(k for k in acts if k <= i)])
            d = Decision(a, "Path clear." if a is Action.FORWARD else "Obstacle ahead. Turn left.",
                         severity=Severity.INFO if a is Action.FORWARD else Severity.WARNING)
            fh.write(json.dumps(FrameResult(Frame(np.zeros((4, 4, 3), np.uint8), index=i, timestamp=i / 30),
                                            decision=d).to_dict()) + "\n")
    out = tmp_path / "m.json"
    res = CliRunner().invoke(cli, ["eval", "guidance", str(csv), "--predictions", str(pred), "--json", str(out),
                                   "--report", str(tmp_path / "rep"), "--no-progress"])
    assert res.exit_code == 0, res.output
    m = json.loads(out.read_text())[0]["metrics"]
    # frame 10 is unsafe but called forward (FSR 1/2); the warning comes at frame 14: 0.133 s late
    assert m["false_safe_rate"] == pytest.approx(0.5) and m["false_unsafe_rate"] == 0.0
    assert m["excluded_unsure"] == 1 and m["episodes"] == 1
    assert m["mean_delay_s"] == pytest.approx(14 / 30 - 0.33, abs=1e-5)  # from the label time_s
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "00_guidance_timeline.png").is_file()
    bad = CliRunner().invoke(cli, ["eval", "guidance", str(csv), "--no-progress"])
    assert bad.exit_code != 0 and "--source VIDEO" in bad.output


# --------------------------------------------------------------------------- real footage


@pytest.fixture
def shared_models(monkeypatch):
    from support.paths import shared_path

    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))


def test_no_drop_alarm_on_flat_roads_with_monocular_depth(shared_models):
    """Highway stills and KITTI frames with the desktop preset and FastDepth (the ``--depth`` run)."""
    from clearway.eval.guidance import read_highway_stills, read_kitti_guidance, run_images

    from support.paths import shared_path

    cfg = load_config(preset="desktop", overrides={"depth": {"enabled": True, "model": "clearway-fastdepth-224",
                                                             "normalise": "percentile"}})
    labels = (read_highway_stills(shared_path("data", "guidance", "udacity_highway_stills"))
              + read_kitti_guidance(shared_path("data", "depth", "kitti_object")))
    labels = [type(lab)(i, lab.unsafe, lab.free_side, lab.drop, image=lab.image) for i, lab in enumerate(labels)]
    results = run_images(cfg, labels, progress=False)
    rules = {lab.image.name: results[lab.frame].decision.rule for lab in labels}
    # before: 3 of the 11 flat-road frames said "Stop. Drop ahead." (the seed strip rule)
    assert [k for k, v in rules.items() if v == "ground_hazard"] == []
    assert not any(w.kind == "ground_drop" for r in results.values() for w in r.warnings)


@pytest.mark.slow
def test_walk_glasses_guidance_meets_the_issue_targets(shared_models):
    """The labelled walk, glasses preset, end to end: FSR <= 5 %, FUR <= 25 %, <= 12 spoken messages
    per minute, <= 1 decision change per 2 s, no drop alarm on flat frames."""
    from clearway.eval.guidance import run_guidance

    from support.paths import shared_path

    cfg = load_config(preset="glasses", overrides={"speech": {"backend": "none"}})
    r = run_guidance(shared_path("data", "guidance", "walk_labels.csv"), cfg,
                     source=shared_path("data", "video", "shakib75bd_test_video2.mp4"), progress=False)
    m = r.metrics
    # before: FSR 91 %, FUR 21 %, 47 messages (124 / min), 18.5 changes per 10 s
    assert m["frames"] == 64 and m["excluded_unsure"] == 5
    assert m["false_safe_rate"] <= 0.05
    assert m["false_unsafe_rate"] <= 0.25
    assert m["spoken_per_min"] <= 12
    assert m["changes_per_10s"] <= 5
    assert m["drop_alarms_on_flat"] == 0 and m["missed_episodes"] == 0


def test_eval_guidance_on_the_synthetic_dropoff_scene(tmp_path):
    """The scene reader and runner end to end: the stereo drop check still warns, within 0.5 s."""
    from clearway.eval.guidance import detect_set, run_guidance
    from clearway.synthetic import generate_scene, scenario, write_scene
    from clearway.synthetic.scene import StereoCameraSpec

    spec = scenario("dropoff", 0, duration_s=4.0, camera=StereoCameraSpec(width=320, height=180))
    folder = write_scene(generate_scene(spec), tmp_path / "scene")
    assert detect_set(folder) == "scene"
    r = run_guidance(folder, Config(), progress=False)
    m = r.metrics
    assert m["flat_frames"] == 0  # the dropoff scene is not flat ground
    assert m["episodes"] >= 1 and m["missed_episodes"] == 0 and m["max_delay_s"] <= 0.5
    assert any(i["rule"] == "ground_hazard" for i in r.items)


def test_guidance_config_errors_name_the_key():
    from clearway.errors import ConfigError

    with pytest.raises(ConfigError, match="reasoning.nearfield_rows"):
        load_config(overrides={"reasoning": {"nearfield_rows": [0.7, 0.3]}})
    with pytest.raises(ConfigError, match="speech.clear_hold_s"):
        load_config(overrides={"speech": {"clear_hold_s": -1}})
    with pytest.raises(ConfigError, match="reasoning.spoken_min_conf"):
        load_config(overrides={"reasoning": {"spoken_min_conf": 2}})
