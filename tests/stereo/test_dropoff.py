import dataclasses

import cv2
import numpy as np
import pytest

from clearway.config import load_config
from clearway.stereo.dropoff import FloorMemory, corridor_mask, detect_drop
from clearway.stereo.obstacles import GroundLine
from clearway.stereo.stage import build_disparity, build_distance
from clearway.types import Disparity, Frame, FrameResult, WarningLevel

from support.paths import shared_path

F, B, CY, H_CAM = 500.0, 0.1, 119.5, 1.0
SHAPE = (240, 320)
GROUND = GroundLine(B / H_CAM, CY, H_CAM)


def step_scene(edge_m: float | None, drop_m: float = 0.5, camera_m: float = H_CAM) -> np.ndarray:
    """Exact disparity of a level camera ``camera_m`` above a floor that steps down by ``drop_m`` at
    ``edge_m`` (``None`` = flat floor); a far wall (25 m) on and above the horizon."""
    h, w = SHAPE
    dv = np.arange(h, dtype=np.float64)[:, None] - CY
    with np.errstate(divide="ignore"):
        z_floor = np.where(dv > 4, F * camera_m / np.maximum(dv, 1e-9), np.inf)
    lowered = np.zeros_like(z_floor, bool) if edge_m is None else np.isfinite(z_floor) & (z_floor >= edge_m)
    z = np.where(lowered, F * (camera_m + drop_m) / np.maximum(dv, 1e-9), z_floor)
    d = np.where(np.isfinite(z), F * B / z, F * B / 25.0)
    return d.astype(np.float32).repeat(w, 1)


def disparity(d, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    d = d + rng.normal(0, noise, d.shape).astype(np.float32) if noise else d
    return Disparity(d, np.ones(d.shape, bool), F, B)


def test_flat_floor_is_no_drop_even_with_noise():
    for noise in (0.0, 0.25):
        r = detect_drop(disparity(step_scene(None), noise), GROUND)
        assert not r.hazard and r.share < 0.02, (noise, r)
    clean = detect_drop(disparity(step_scene(None)), GROUND)
    assert clean.share == 0 and clean.distance_m is None and clean.cue == ""


def test_step_down_at_a_known_distance():
    for edge in (4.5, 5.0, 6.0):  # the lowered floor is seen from 1.5 x edge: within the 10 m range
        r = detect_drop(disparity(step_scene(edge, 0.5)), GROUND)
        assert r.hazard and r.cue == "below_ground", r
        assert r.distance_m == pytest.approx(edge, rel=0.05)
        assert r.depth_m == pytest.approx(0.5, abs=0.02)
        # the lowered floor is seen from edge * (h + drop) / h on (the riser is hidden)
        assert r.nearest_m == pytest.approx(edge * 1.5, rel=0.05)
    noisy = detect_drop(disparity(step_scene(5.0, 0.3), noise=0.25, seed=3), GROUND)
    assert noisy.hazard and noisy.distance_m == pytest.approx(5.0, rel=0.15)


def test_thresholds_share_depth_and_range():
    d = disparity(step_scene(6.0, 0.1))  # a 10 cm step is below drop_min_m = 0.15 m
    assert not detect_drop(d, GROUND).hazard
    assert detect_drop(d, GROUND, min_drop_m=0.05, margin_px=0).hazard
    far = disparity(step_scene(9.0, 0.5))  # the lowered floor starts at 13.5 m: beyond the 10 m range
    assert not detect_drop(far, GROUND).hazard and detect_drop(far, GROUND, max_range_m=20.0).hazard
    deep = disparity(step_scene(None, camera_m=4.0))  # 3 m "below the floor": the fit is wrong, not the floor
    r = detect_drop(deep, GROUND, max_range_m=30.0)
    assert not r.hazard and "failed ground fit" in r.reason
    assert detect_drop(deep, GROUND, max_range_m=30.0, max_drop_m=5.0).hazard


def test_a_drop_outside_the_corridor_is_ignored():
    d = step_scene(None)
    d[:, :100] = step_scene(5.0)[:, :100]  # the left third of the image steps down
    assert not detect_drop(disparity(d), GROUND).hazard
    m = corridor_mask(SHAPE, GROUND, 0.4)
    assert m[:120].sum() == 0 and m[120:, 96:224].all() and m[:, :96].sum() == 0 and m[:, 224:].sum() == 0


def test_walls_boxes_and_mismatches_are_no_drop():
    d = step_scene(None)
    d[130:190, 120:200] = F * B / 5.0  # a box at 5 m
    d[:, :40] = F * B / 2.0  # a side wall at 2 m
    rng = np.random.default_rng(1)
    bad = rng.random(d.shape) < 0.05  # 5 % random mismatches
    d[bad] = rng.uniform(0.5, 30, bad.sum())
    r = detect_drop(disparity(d), GROUND)
    assert not r.hazard and r.share < 0.06, r


def test_ground_lower_than_the_remembered_floor():
    # the step is right below the camera: only the lowered floor (1.6 m below the camera) is in view
    d = disparity(step_scene(None, camera_m=1.6))
    seen = GroundLine(B / 1.6, CY, 1.6)
    assert not detect_drop(d, seen).hazard  # on its own the frame is a flat floor
    r = detect_drop(d, seen, floor_height_m=1.0)
    assert r.hazard and r.cue == "lower_ground" and r.depth_m == pytest.approx(0.6)
    # no lip in view: about the walker's floor range at the bottom rows; every corridor pixel is lower
    assert r.distance_m == pytest.approx(F * H_CAM / (SHAPE[0] - 1 - CY), rel=0.05) and r.share > 0.95
    # the lip in view (the walker's floor up to 4.5 m, then 0.6 m down): its distance is measured
    lip = step_scene(4.5, 0.6)
    lip_fit = GroundLine(B / 1.6, CY, 1.6)  # the fit took the lowered floor
    r = detect_drop(disparity(lip), lip_fit, floor_height_m=1.0, max_range_m=20.0)
    assert r.hazard and r.cue == "lower_ground" and r.distance_m == pytest.approx(4.5, rel=0.05)
    assert not detect_drop(d, seen, floor_height_m=1.5).hazard  # 0.1 m: within the fit noise
    assert not detect_drop(d, seen, floor_height_m=0.4).hazard  # 1.2 m > max_drop_m: a failed fit


def test_floor_memory():
    mem = FloorMemory(size=3, max_drop_m=1.0, recent=2)
    g = GroundLine(B / 1.4, CY, 1.4)
    assert mem.height_m is None and mem.plausible(dataclasses.replace(g, camera_height_m=4.0))
    for h in (1.4, 1.5, 1.3, 1.45):
        mem.update(dataclasses.replace(g, camera_height_m=h))
        mem.observe(dataclasses.replace(g, camera_height_m=h))
    assert mem.height_m == pytest.approx(1.45) and mem.recent_height_m == pytest.approx(1.375)
    assert mem.plausible(dataclasses.replace(g, camera_height_m=2.2))
    assert not mem.plausible(dataclasses.replace(g, camera_height_m=4.0))
    mem.reset()
    assert mem.height_m is None and mem.recent_height_m is None


def _stages(**stereo):
    cfg = load_config(overrides={"stereo": {"enabled": True, **stereo}})
    return build_disparity(cfg), build_distance(cfg)


def _drops(result):
    return [w for w in result.warnings if w.kind == "ground_drop"]


def test_stage_warns_on_a_rendered_dropoff_frame():
    from clearway.synthetic import generate_scene, scenario

    spec = scenario("dropoff", 0)
    cam = dataclasses.replace(spec.camera, fps=4.0)  # the demo's 640 x 360, fewer frames
    scene = generate_scene(spec, duration_s=3.0, camera=cam)  # 12 frames; the edge from ~4.5 m to ~2.4 m
    disp, dist = _stages(focal_px=scene.focal_px, baseline_m=scene.baseline_m)
    picks = (0, 5, 11)  # edge beyond the fit (cue 2) ... the fit on the lowered floor (cue 1)
    got = {}
    for i, fr in enumerate(scene.frames):
        r = FrameResult(Frame(fr.left, index=i, timestamp=fr.timestamp, right=fr.right))
        disp(r)
        dist(r)
        if i in picks:
            got[i] = (fr.facts["free_m"]["center"], _drops(r), r.extras.get("stereo_drop"))
    for i in picks:
        edge, warns, info = got[i]
        assert len(warns) == 1, (i, edge, info)
        w = warns[0]
        assert w.level in (WarningLevel.WARNING, WarningLevel.CAUTION) and "drop ahead" in w.message
        assert w.distance_m is not None and w.distance_m < edge + 1.5, (i, edge, info)
    # the edge approaches: the warning gets nearer and, under drop_caution_m (3 m), a WARNING
    assert got[11][1][0].level is WarningLevel.WARNING and got[11][1][0].distance_m < got[0][1][0].distance_m


def test_stage_no_drop_on_a_rendered_street_and_when_switched_off():
    from clearway.synthetic import generate_scene, scenario

    spec = scenario("street", 0)
    scene = generate_scene(spec, duration_s=1.0, camera=dataclasses.replace(spec.camera, fps=4.0))
    for off in (False, True):
        disp, dist = _stages(focal_px=scene.focal_px, baseline_m=scene.baseline_m, drop_detection=not off)
        for fr in scene.frames:
            r = FrameResult(Frame(fr.left, timestamp=fr.timestamp, right=fr.right))
            disp(r)
            dist(r)
            assert not _drops(r)
            assert ("stereo_drop" in r.extras) is not off


def test_stage_no_drop_on_kitti_000107():
    base = shared_path("data", "stereo", "kitti_object_000107")
    disp, dist = _stages(calibration=str(base / "calib" / "000107.txt"), num_disparities=128)
    left, right = cv2.imread(str(base / "image_2" / "000107.png")), cv2.imread(str(base / "image_3" / "000107.png"))
    for t in range(2):  # the second frame has a remembered floor
        r = FrameResult(Frame(left, timestamp=0.1 * t, right=right))
        disp(r)
        dist(r)
        assert not _drops(r)
        info = r.extras["stereo_drop"]
        assert not info["hazard"] and info["share"] < 0.02
        assert r.extras["stereo_ground"]["camera_height_m"] == pytest.approx(1.63, abs=0.1)


def test_stage_holds_a_drop_over_a_failed_frame_then_forgets():
    # the lowered floor fills most of the lower image, so the ground fit takes it (camera 1.5 m above
    # it); the configured camera height (1 m) says the walker's floor is higher: cue "lower_ground"
    over = {"enabled": True, "focal_px": F, "baseline_m": B, "camera_height_m": H_CAM}
    dist = build_distance(load_config(overrides={"stereo": over}))
    blank = np.zeros((*SHAPE, 3), np.uint8)
    step, empty = disparity(step_scene(5.0)), Disparity(np.zeros(SHAPE, np.float32), np.zeros(SHAPE, bool), F, B)
    seen = []
    for t, d in ((0.0, step), (0.3, empty), (0.9, empty), (1.0, step)):
        r = FrameResult(Frame(blank, timestamp=t))
        r.disparity = d
        dist(r)
        seen.append([(w.level, w.message.split(": ")[1].split()[0]) for w in _drops(r)])
    assert r.extras["stereo_drop"]["cue"] == "lower_ground"
    assert r.extras["stereo_drop"]["depth_m"] == pytest.approx(0.5, abs=0.02)
    # the edge is nearer than the bottom row's floor (4.2 m > drop_caution_m): CAUTION; a washed-out
    # frame 0.3 s later: held; 0.9 s later: gone
    assert seen[0] == [(WarningLevel.CAUTION, "the")] and seen[1] == [(WarningLevel.CAUTION, "held")]
    assert seen[2] == [] and seen[3] == seen[0]
    dist.reset()
    r = FrameResult(Frame(blank, timestamp=1.1))
    r.disparity = empty
    dist(r)
    assert not _drops(r)
