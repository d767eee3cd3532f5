"""Geometry, ground truth, determinism, nuisances, stereo matchability and the scene folder format."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clearway.errors import InputError
from clearway.synthetic import (
    Box,
    DropOff,
    GroundTruthRules,
    Interval,
    Nuisances,
    SceneSpec,
    StereoCameraSpec,
    Wall,
    generate_scene,
    read_scene,
    scenario,
    write_scene,
)
from clearway.synthetic.groundtruth import cell_edges

SMALL = StereoCameraSpec(width=160, height=96, hfov_deg=80.0, baseline_m=0.12, height_m=1.3, fps=10.0, speed_mps=1.0)


def one_frame(**changes) -> SceneSpec:
    base = SceneSpec(name="test", seed=3, duration_s=0.1, camera=SMALL)
    return dataclasses.replace(base, **changes)


# --------------------------------------------------------------------------- geometry


def test_ground_depth_and_disparity_follow_the_pinhole_model():
    """Level camera over a flat floor: row v sees the ground at Z = h*f/(v - cy), disparity d = f*B/Z = B*(v - cy)/h."""
    scene = generate_scene(one_frame())
    fr = scene[0]
    cam = scene.camera
    rows = np.arange(cam.height)
    below = rows > cam.cy + 1
    z_expected = cam.height_m * cam.f / (rows[below] - cam.cy)
    for col in (0, cam.width // 3, cam.width - 1):
        np.testing.assert_allclose(fr.depth_m[below, col], z_expected, rtol=1e-5)
        np.testing.assert_allclose(fr.disparity_px[below, col], cam.baseline_m * (rows[below] - cam.cy) / cam.height_m,
                                   rtol=1e-5)
    assert np.isnan(fr.depth_m[: int(cam.cy) - 1]).all()  # sky above the horizon: no depth
    assert (fr.disparity_px[: int(cam.cy) - 1] == 0).all()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=st.floats(-0.8, 0.8), z=st.floats(1.5, 9.0), w=st.floats(0.3, 1.0), baseline=st.floats(0.05, 0.5))
def test_box_front_face_depth_disparity_and_right_view(x, z, w, baseline):
    """A box face at Z0: depth Z0, disparity f*B/Z0, and the point is also visible in the right view."""
    cam = dataclasses.replace(SMALL, baseline_m=baseline)
    box = Box((x, z + 0.25), (w, 0.5, 2.5))
    fr = generate_scene(one_frame(camera=cam, obstacles=(box,)))[0]
    z0 = z
    oid = 3  # sky, ground, ground_low, then obstacles
    u = round(cam.f * x / z0 + cam.cx)
    v = round(cam.cy)  # optical-axis height: on the front face (box 2.5 m tall, camera 1.3 m)
    assert fr.object_id[v, u] == oid
    assert fr.depth_m[v, u] == pytest.approx(z0, rel=1e-5)
    d = fr.disparity_px[v, u]
    assert d == pytest.approx(cam.f * baseline / z0, rel=1e-5)
    assert fr.nocc[v, u]  # the right camera sees the same depth at u - d


def test_right_image_is_the_left_shifted_by_the_disparity():
    """Photo-consistency: on non-occluded textured pixels, left(u, v) ~ right(u - d, v) (bilinear), mean error small."""
    scene = generate_scene(scenario("corridor", 0, duration_s=0.1))
    fr = scene[0]
    h, w = fr.disparity_px.shape
    xs = np.arange(w, dtype=np.float32)[None, :] - fr.disparity_px
    ys = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
    warped = cv2.remap(fr.right, xs.astype(np.float32), ys, cv2.INTER_LINEAR)
    m = fr.nocc & (fr.disparity_px > 0)
    err = np.abs(warped.astype(np.float32) - fr.left.astype(np.float32)).mean(axis=2)[m]
    shifted = np.abs(np.roll(fr.left, 3, axis=1).astype(np.float32) - fr.left.astype(np.float32)).mean(axis=2)[m]
    assert np.median(err) < 4.0 < np.median(shifted)


# --------------------------------------------------------------------------- ground truth


def _rect_cells(u0, u1, v0, v1, w, h, rows, cols, min_share):
    """Reference: cells whose share of pixel centres inside [u0, u1] x [v0, v1] is >= min_share."""
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    inside = (uu >= u0) & (uu <= u1) & (vv >= v0) & (vv <= v1)
    re, ce = cell_edges(h, rows), cell_edges(w, cols)
    occ = np.zeros((rows, cols), bool)
    for r in range(rows):
        for c in range(cols):
            cell = inside[re[r] : re[r + 1], ce[c] : ce[c + 1]]
            occ[r, c] = cell.any() and cell.mean() >= min_share
    return occ


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(w=st.floats(0.3, 1.5), frac=st.floats(-0.45, 0.45), zf=st.floats(1.5, 4.5), top=st.floats(1.6, 3.0),
       min_share=st.sampled_from([1e-9, 0.1, 0.5]), rows=st.integers(2, 9), cols=st.integers(2, 12))
def test_gt_grid_cells_match_the_rendered_box(w, frac, zf, top, min_share, rows, cols):
    """GT cells = cells whose share of pixel centres inside the box's analytic projection reaches min_share."""
    cam = SMALL
    x = frac * w  # the camera is within the box's x span and below its top: only the front face is visible
    rules = GroundTruthRules(rows=rows, cols=cols, range_m=5.0, min_share=min_share, min_height_m=0.0)
    fr = generate_scene(one_frame(obstacles=(Box((x, zf + 0.3), (w, 0.6, top)),), rules=rules))[0]
    u0, u1 = cam.f * (x - w / 2) / zf + cam.cx, cam.f * (x + w / 2) / zf + cam.cx
    v0, v1 = cam.cy + cam.f * (cam.height_m - top) / zf, cam.cy + cam.f * cam.height_m / zf
    expected = _rect_cells(u0, u1, v0, v1, cam.width, cam.height, rows, cols, min_share)
    np.testing.assert_array_equal(fr.grid.occupancy, expected)
    if expected.any():
        assert np.nanmin(fr.grid.nearest_m) == pytest.approx(zf, rel=1e-4)
    assert np.isnan(fr.grid.nearest_m[~expected]).all()
    assert fr.navigation.obstacle_visible
    (box,) = fr.boxes
    assert box.xyxy[0] == max(np.ceil(u0), 0) and box.xyxy[2] == min(np.floor(u1) + 1, cam.width)
    assert box.distance_m == pytest.approx(zf, rel=1e-3) and box.in_range


def test_objects_beyond_the_range_are_not_obstacles_but_walls_are():
    rules = GroundTruthRules(range_m=4.0)
    far = generate_scene(one_frame(obstacles=(Box((0.0, 6.0), (1.0, 0.5, 2.0)),), rules=rules))[0]
    assert not far.grid.occupancy.any() and not far.navigation.obstacle_visible
    assert far.boxes and not far.boxes[0].in_range and far.boxes[0].distance_m > 4.0
    walled = generate_scene(one_frame(walls=(Wall(-1.0, 2.5),), rules=rules))[0]
    assert walled.grid.occupancy[:, 0].any() and not walled.grid.occupancy[:, -1].any()
    assert not walled.navigation.obstacle_visible  # a wall is in the grid, but it is not an "obstacle object"


def test_dropoff_lowers_the_ground_in_the_bottom_strip():
    """Seed 002 §3.4 strips: the bottom-centre strip (rows 75-95 %, central 30 %) sees farther (lower nearness)."""
    flat = generate_scene(one_frame())[0]
    drop = generate_scene(one_frame(dropoff=DropOff(z_m=2.0, depth_m=0.6)))[0]
    h, w = flat.depth_m.shape
    strip = (slice(int(0.75 * h), int(0.95 * h)), slice(int(0.35 * w), int(0.65 * w)))
    z_flat, z_drop = np.median(flat.depth_m[strip]), np.median(drop.depth_m[strip])
    assert z_drop > 1.2 * z_flat
    assert np.median(1 / drop.depth_m[strip]) < np.median(1 / flat.depth_m[strip])
    assert not drop.navigation.safe and drop.navigation.direction == "stop"
    assert flat.navigation.safe and flat.navigation.direction == "forward"
    assert not drop.grid.occupancy.any()  # the lowered ground is ground, not an obstacle


def test_navigation_turns_towards_the_free_side():
    box = Box((0.3, 2.0), (0.6, 0.4, 1.0))
    fr = generate_scene(one_frame(obstacles=(box,), walls=(Wall(1.5, 2.5),)))[0]
    assert not fr.navigation.safe and fr.navigation.direction == "turn_left"
    both = generate_scene(one_frame(obstacles=(box,), walls=(Wall(-1.2, 2.5), Wall(1.2, 2.5))))[0]
    assert both.navigation.direction == "stop"


# --------------------------------------------------------------------------- determinism and nuisances


def test_generation_is_deterministic_per_seed():
    a = generate_scene("street", seed=5, nuisances=True, duration_s=0.3, camera=SMALL)
    b = generate_scene("street", seed=5, nuisances=True, duration_s=0.3, camera=SMALL)
    c = generate_scene("street", seed=6, nuisances=True, duration_s=0.3, camera=SMALL)
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa.left, fb.left)
        np.testing.assert_array_equal(fa.right, fb.right)
        np.testing.assert_array_equal(fa.depth_m, fb.depth_m)
        assert fa.navigation == fb.navigation and fa.boxes == fb.boxes and fa.nuisances == fb.nuisances
    assert not np.array_equal(a[0].left, c[0].left)


def test_photometric_nuisances_change_images_not_ground_truth():
    spec = scenario("corridor", 2, duration_s=0.4, camera=SMALL)
    noisy = dataclasses.replace(spec, nuisances=Nuisances(noise_sigma=4.0, blur=Interval(0, 1), dropout_p=0.5,
                                                         brightness=Interval(0.0, 0.5)))
    clean, dirty = generate_scene(spec), generate_scene(noisy)
    assert any("dropout" in f.nuisances for f in dirty) and all("blur" in f.nuisances for f in dirty)
    for fc, fd in zip(clean, dirty):
        assert not np.array_equal(fc.left, fd.left) and not np.array_equal(fc.right, fd.right)
        np.testing.assert_array_equal(fc.depth_m, fd.depth_m)
        np.testing.assert_array_equal(fc.grid.occupancy, fd.grid.occupancy)
        assert fc.navigation == fd.navigation and fc.boxes == fd.boxes


def test_shake_and_distant_object_change_the_scene_consistently():
    spec = one_frame(duration_s=1.0, rules=GroundTruthRules(range_m=4.0),
                     nuisances=Nuisances(shake=Interval(0.0, 0.5), shake_deg=2.0, distant_object=Interval(0.5, 1.0)))
    scene = generate_scene(spec)
    shaken = [f for f in scene if "shake" in f.nuisances]
    assert shaken and all(any(abs(a) > 0 for a in f.facts["camera"]["shake_deg"]) for f in shaken)
    distant = [f for f in scene if "distant_object" in f.nuisances]
    assert distant
    for f in distant:
        (box,) = f.boxes
        assert box.class_name == "distant_box" and not box.in_range
        assert box.distance_m == pytest.approx(spec.nuisances.distant_factor * 4.0, abs=0.05)  # its near face
        assert not f.navigation.obstacle_visible and not f.grid.occupancy.any()


def test_bad_specs_are_rejected():
    with pytest.raises(InputError, match="baseline"):
        StereoCameraSpec(baseline_m=0)
    with pytest.raises(InputError, match="scenario"):
        scenario("moon")
    with pytest.raises(InputError, match="grid size"):
        GroundTruthRules(rows=0)


# --------------------------------------------------------------------------- stereo matchability (seed 004 SGBM)


def bad_n(sgbm_disp: np.ndarray, gt: np.ndarray, mask: np.ndarray, n: float = 2.0) -> tuple[float, float]:
    """(bad-n over pixels with a valid estimate, coverage) on ``mask``."""
    valid = sgbm_disp > 0
    err = np.abs(sgbm_disp - gt)
    return float((err[mask & valid] > n).mean()), float(valid[mask].mean())


@pytest.mark.parametrize("name", ["corridor", "street", "dropoff"])
def test_sgbm_bad2_below_10_percent_on_textured_surfaces(name):
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=64, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25,
                                 disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=32)
    scene = generate_scene(name, seed=1, duration_s=4.0 / 12)  # 4 frames at 640x360
    for fr in scene.frames[::3]:
        disp = sgbm.compute(fr.left, fr.right).astype(np.float32) / 16.0
        gt = fr.disparity_px
        w = gt.shape[1]
        # textured = every rendered surface (not sky), seen by both cameras, inside SGBM's search range
        mask = fr.nocc & (gt > 0) & (gt < 64) & (np.arange(w)[None, :] >= 64)
        bad2, coverage = bad_n(disp, gt, mask)
        print(f"{name} frame {fr.index}: bad-2 {100 * bad2:.2f} % (valid estimates), coverage {100 * coverage:.1f} %")
        assert bad2 < 0.10
        assert coverage > 0.8


# --------------------------------------------------------------------------- scene folder


def test_write_read_round_trip(tmp_path):
    scene = generate_scene("dropoff", seed=4, nuisances=True, duration_s=0.3, camera=SMALL)
    folder = write_scene(scene, tmp_path / "scene")
    back = read_scene(folder)
    assert len(back) == len(scene) and back.rules == scene.rules
    for attr in ("f", "cx", "cy", "baseline_m", "width", "height", "fps", "height_m", "speed_mps"):
        assert getattr(back.camera, attr) == pytest.approx(getattr(scene.camera, attr))
    assert back.objects == scene.objects and back.name == "dropoff" and back.seed == 4
    for a, b in zip(scene, back):
        np.testing.assert_array_equal(a.left, b.left)
        np.testing.assert_array_equal(a.right, b.right)
        np.testing.assert_array_equal(a.object_id, b.object_id)
        np.testing.assert_array_equal(a.nocc, b.nocc)
        near = a.depth_m < 65.5  # millimetre PNG: 0 = none, which also covers depths beyond 65.535 m
        np.testing.assert_allclose(b.depth_m[near], a.depth_m[near], atol=5e-4)
        assert np.isnan(b.depth_m[~near]).all()
        np.testing.assert_allclose(b.disparity_px, a.disparity_px, atol=1 / 512 + 1e-6)  # KITTI d*256
        np.testing.assert_array_equal(a.grid.occupancy, b.grid.occupancy)
        np.testing.assert_allclose(a.grid.nearest_m, b.grid.nearest_m, equal_nan=True)
        assert a.navigation == b.navigation and a.nuisances == b.nuisances
        assert [x.to_dict() for x in a.boxes] == [x.to_dict() for x in b.boxes]
        assert a.timestamp == pytest.approx(b.timestamp)
    nav = [json.loads(line) for line in (folder / "navigation.jsonl").read_text().splitlines()]
    assert all(set(r) == {"frame", "obstacle_visible", "safe", "direction", "grid", "scenario", "image"} for r in nav)
    assert all((folder / r["image"]).is_file() and r["scenario"] == "dropoff" for r in nav)
    assert [r["grid"] for r in nav] == [f.grid.occupancy.astype(int).tolist() for f in scene]
    fs = cv2.FileStorage(str(folder / "camera.yaml"), cv2.FILE_STORAGE_READ)
    k1, t = fs.getNode("K1").mat(), fs.getNode("T").mat()
    assert k1[0, 0] == pytest.approx(scene.camera.f) and t[0, 0] == pytest.approx(-scene.camera.baseline_m)
    assert int(fs.getNode("image_width").real()) == SMALL.width
    frame = back[0].to_frame()
    assert frame.is_stereo and frame.width == SMALL.width
    assert back[0].image is back[0].left and back[0].height == SMALL.height  # reads like a Frame too


def test_write_scene_with_only_a_folder_writes_the_default_scene(tmp_path):
    back = read_scene(write_scene(tmp_path / "default"))
    assert back.name == "street" and len(back) == 12 and back.labels[0]["frame"] == 0


def test_read_scene_reports_bad_folders(tmp_path):
    with pytest.raises(InputError, match="scene.json"):
        read_scene(tmp_path)
    folder = write_scene(generate_scene(one_frame()), tmp_path / "s")
    (folder / "grids.jsonl").write_text('{"frame": 0, "rows": 6\n')
    with pytest.raises(InputError, match=r"grids.jsonl:1"):
        read_scene(folder)
    (folder / "grids.jsonl").write_text("")
    with pytest.raises(InputError, match="no record for frame"):
        read_scene(folder)


def test_dropout_frames_defeat_stereo_matching():
    """A washed-out frame must really be a missed frame for SGBM (what smoothing is there to bridge)."""
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=32, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25,
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=32)
    cam = StereoCameraSpec(width=320, height=180)
    spec = scenario("corridor", 0, duration_s=0.1, camera=cam)
    clean = generate_scene(spec)[0]
    washed = generate_scene(dataclasses.replace(spec, nuisances=Nuisances(dropout_p=1.0, noise_sigma=2.0)))[0]
    assert "dropout" in washed.nuisances

    def coverage(fr):
        d = sgbm.compute(fr.left, fr.right)
        m = fr.nocc & (fr.disparity_px > 0) & (np.arange(cam.width)[None, :] >= 32)
        return float((d > 0)[m].mean())

    assert coverage(clean) > 0.95 and coverage(washed) < 0.6
