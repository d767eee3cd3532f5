"""The seed's ground-drop rule vs the ground-plane variant, on real depth ground truth and rendered drops.

Metric GT is turned into nearness with the seed's own normalisation (min-max of inverse depth,
``metric_to_nearness``). None of the real frames contains a drop, so every hazard on them is a false
alarm; drops are rendered with an exact pinhole ground-plane model. Figures are in docs/reasoning.md.
"""

import glob

import cv2
import numpy as np
import pytest

from clearway.config import ReasoningConfig
from clearway.reasoning import hazard, metric_to_nearness

from support.paths import shared_path

R = ReasoningConfig()  # the checks' thresholds live in the config; the defaults are measured here


def seed_ground_check(nearness, threshold=R.hazard_threshold):
    return hazard.seed_ground_check(nearness, threshold, R.hazard_stride)


def ground_plane_check(nearness):
    return hazard.ground_plane_check(nearness, R.plane_threshold, R.hazard_stride)


def _pfm(path):
    with open(path, "rb") as f:
        f.readline()
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        a = np.fromfile(f, "<f4" if scale < 0 else ">f4").reshape(h, w)
    return np.flipud(a)


def real_frames():
    depth = shared_path("data", "depth")
    out = {}
    for p in sorted(glob.glob(str(depth / "kitti_object" / "depth_lidar" / "*_filtered.png"))):
        z = cv2.imread(p, cv2.IMREAD_UNCHANGED).astype(np.float32) / 256
        z[z == 0] = np.nan
        out["kitti " + p.split("/")[-1][:6]] = z
    z = cv2.imread(str(depth / "tum_rgbd" / "TUM_depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 5000
    z[z == 0] = np.nan
    out["tum"] = z
    hdr, body = (depth / "nyu_raw" / "NYU_depth.pgm").read_bytes().split(b"\n", 1)
    _, w, h, _ = hdr.split()
    raw = np.frombuffer(body[: int(w) * int(h) * 2], "<u2").reshape(int(h), int(w)).astype(np.float32)
    z = 351.3 / (1092.5 - raw)
    z[raw >= 2047] = np.nan
    out["nyu"] = z
    for scene in sorted(glob.glob(str(shared_path("data", "stereo", "middlebury2014_Q") / "*"))):
        cal = {}
        for line in open(scene + "/calib.txt"):
            if "=" in line:
                k, v = line.split("=", 1)
                cal[k.strip()] = v.strip()
        f = float(cal["cam0"].strip("[").split()[0])
        d = _pfm(scene + "/disp0GT.pfm")
        z = float(cal["baseline"]) * f / (d + float(cal["doffs"])) / 1000
        z[~np.isfinite(d)] = np.nan
        out["middlebury " + scene.split("/")[-1]] = z
    return out


def render_ground(pitch_deg=15.0, height_m=1.6, drop_m=0.0, drop_at_m=3.0, wall_at_m=None, h=240, w=320,
                  f=250.0, far_m=100.0):
    """Metric depth (along the optical axis) of a flat floor seen by a pinhole camera pitched down,
    optionally with a drop of ``drop_m`` starting ``drop_at_m`` ahead or a wall ``wall_at_m`` ahead."""
    th = np.radians(pitch_deg)
    y = (np.arange(h)[:, None] - (h - 1) / 2) / f
    down, fwd = y * np.cos(th) + np.sin(th), np.cos(th) - y * np.sin(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(down > 0, height_m / down, np.inf)
        if drop_m > 0:
            t = np.where(t * fwd > drop_at_m, np.where(down > 0, (height_m + drop_m) / down, np.inf), t)
        if wall_at_m is not None:
            tw = np.where(fwd > 0, wall_at_m / fwd, np.inf)
            t = np.minimum(t, tw)
    return np.minimum(t, far_m) * np.ones((1, w))


def test_real_frames_seed_rule_false_alarms_plane_rule_does_not():
    frames = real_frames()
    seed = {k: seed_ground_check(metric_to_nearness(z)) for k, z in frames.items()}
    plane = {k: ground_plane_check(metric_to_nearness(z)) for k, z in frames.items()}
    kitti = [k for k in frames if k.startswith("kitti")]
    assert len(frames) == 14
    # flat roads: the seed's rule calls most of them a drop; the plane check calls none
    assert sum(seed[k].hazard for k in kitti) >= 4
    assert not any(plane[k].hazard for k in kitti)
    assert sum(g.hazard for g in seed.values()) == 7
    assert sum(g.hazard for g in plane.values()) == 0
    # the armchair seat filling Adirondack's bottom strip is not taken for a floor
    assert "not planar" in plane["middlebury Adirondack"].reason


@pytest.mark.parametrize("pitch,noise", [(15.0, 0.0), (30.0, 0.0), (15.0, 0.03), (30.0, 0.03)])
def test_rendered_scenes(pitch, noise):
    rng = np.random.default_rng(0)

    def both(**kw):
        n = metric_to_nearness(render_ground(pitch, **kw))
        n = np.clip(n + rng.normal(0, noise, n.shape), 0, 1).astype(np.float32)
        return seed_ground_check(n).hazard, ground_plane_check(n).hazard

    assert both() == (True, False)                    # flat floor: the seed's rule false-alarms
    assert both(drop_m=1.0, drop_at_m=3.0) == (True, True)   # stairs down 3 m ahead
    assert both(drop_m=0.5, drop_at_m=3.0) == (True, True)
    assert both(drop_m=0.15, drop_at_m=3.0)[1] is False      # a kerb is below the plane rule's threshold
    assert both(wall_at_m=3.0)[1] is False


def test_nan_aware_on_sparse_lidar():
    z = real_frames()["kitti 000001"]
    n = metric_to_nearness(z)
    assert np.isnan(n).mean() > 0.9  # sparse GT
    g = seed_ground_check(n)
    assert np.isfinite(g.mid) and np.isfinite(g.bottom)
