import math

import numpy as np
import pytest

from clearway.config import CollisionConfig
from clearway.errors import InputError
from clearway.stereo.collision import CollisionMonitor, safe_distance, theil_sen_slope, time_to_collision
from clearway.types import Detections, WarningLevel

S, C, W = WarningLevel.SAFE, WarningLevel.CAUTION, WarningLevel.WARNING


def test_safe_distance_formula():
    # 50 km/h = 13.89 m/s, 1 s reaction, 6 m/s^2: 13.89 + 13.89^2/12 = 29.96 m
    assert safe_distance(13.89, 1.0, 6.0) == pytest.approx(13.89 + 13.89**2 / 12.0)
    assert safe_distance(13.89, 1.0, 6.0) == pytest.approx(29.97, abs=0.01)
    assert safe_distance(0.0, 1.0, 6.0) == 0.0
    assert safe_distance(20.0, 0.0, 5.0) == pytest.approx(40.0)
    with pytest.raises(InputError):
        safe_distance(10.0, 1.0, 0.0)
    with pytest.raises(InputError):
        safe_distance(-1.0, 1.0, 6.0)


def test_ttc_from_distance_series():
    t = np.arange(10) / 10.0
    d = 20.0 - 5.0 * t  # closing at 5 m/s, last distance 15.5 m
    assert time_to_collision(t, d) == pytest.approx(15.5 / 5.0)
    d_noisy = d.copy()
    d_noisy[4] = 60.0  # one outlier does not move the robust slope
    assert theil_sen_slope(t, d_noisy) == pytest.approx(-5.0)
    assert time_to_collision(t, d_noisy) == pytest.approx(3.1, rel=0.02)
    assert time_to_collision(t, 20.0 + 3 * t) == math.inf  # receding
    assert time_to_collision(t, np.full(10, 20.0)) == math.inf  # steady
    assert math.isnan(time_to_collision([0.0, 0.1], [10.0, 9.0], min_samples=3))
    assert math.isnan(time_to_collision(t, np.full(10, np.nan)))


def _det(dist, tid=1):
    return Detections([[10, 10, 50, 50]], [0.9], [2], {2: "car"}, track_id=[tid], distance_m=[dist])


def _run(mon, dists, dt=0.1, t0=0.0, speed=None):
    return [mon.update(_det(d), t0 + i * dt, speed)[0] for i, d in enumerate(dists)]


def test_approaching_object_warns_after_hold_frames():
    mon = CollisionMonitor(CollisionConfig(hold_frames=3))
    ws = _run(mon, [20.0 - 1.0 * i for i in range(12)])  # 10 m/s closing: TTC 2.0 s at 20 m
    levels = [w.level for w in ws]
    first_ttc = next(i for i, w in enumerate(ws) if w.ttc_s is not None)
    assert first_ttc == 2  # ttc_min_samples = 3
    assert levels[:4] == [S, S, S, S]  # TTC known from frame 2, raw WARNING needs 3 frames
    assert levels[4] == W and all(lv is W for lv in levels[4:])
    assert ws[-1].ttc_s == pytest.approx(0.9, abs=0.01) and ws[-1].distance_m == pytest.approx(9.0)
    assert ws[-1].kind == "collision" and ws[-1].track_id == 1 and "Collision warning" in ws[-1].message


def test_receding_object_stays_safe():
    mon = CollisionMonitor(CollisionConfig())
    ws = _run(mon, [11.0 + 0.5 * i for i in range(10)], speed=5.0)  # d_safe 7.08 m, caution < 10.6 m
    assert all(w.level is S for w in ws) and all(w.ttc_s is None for w in ws)


def test_distance_below_safe_distance_warns_without_tracking():
    mon = CollisionMonitor(CollisionConfig(speed_mps=13.89))  # d_safe 29.97 m, caution below 44.96 m
    dets = Detections([[0, 0, 5, 5]] * 4, [0.9] * 4, [2] * 4, {2: "car"}, distance_m=[20.0, 40.0, 60.0, np.nan])
    ws = mon.update(dets, 0.0)
    assert [w.level for w in ws] == [W, C, S, C]  # untracked: raw level at once; unknown distance is never safe
    assert ws[3].distance_m is None and "distance unknown" in ws[3].message
    # a per-frame speed input overrides the configured one
    assert mon.update(dets, 0.1, speed_mps=0.0)[0].level is S


def test_unknown_distance_keeps_track_state():
    mon = CollisionMonitor(CollisionConfig(hold_frames=2, cooldown_s=0.0))
    ws = _run(mon, [10.0, 9.0, 8.0, 7.0, 6.0])
    assert ws[-1].level is W
    w = mon.update(_det(float("nan")), 0.5)[0]
    assert w.level is W and w.distance_m is None  # no new evidence: the warning is not dropped
    assert mon.update(_det(4.0), 0.6)[0].ttc_s == pytest.approx(0.4, rel=0.01)  # history continues


def test_hysteresis_no_flicker_around_threshold():
    cfg = CollisionConfig(hold_frames=1, cooldown_s=0.0, speed_mps=10.0)  # d_safe = 10 + 100/12 = 18.33 m
    mon = CollisionMonitor(cfg)
    d_safe = safe_distance(10.0, 1.0, 6.0)
    # a stationary track jittering +-5 % around d_safe: WARNING once entered, kept (exit needs > 1.2 d_safe)
    series = [d_safe * (0.95 if i % 2 == 0 else 1.05) for i in range(10)]
    levels = [w.level for w in _run(mon, series)]
    assert levels == [W] * 10
    # clearly beyond the exit threshold it steps down
    assert mon.update(_det(d_safe * 1.3), 1.0)[0].level is C
    assert mon.update(_det(d_safe * 1.9), 1.1)[0].level is S


def test_hold_frames_debounce_single_spike():
    mon = CollisionMonitor(CollisionConfig(hold_frames=3, speed_mps=10.0))
    levels = [w.level for w in _run(mon, [40, 40, 5, 40, 40, 5, 40])]
    assert levels == [S] * 7  # single-frame spikes never raise a warning


def test_cooldown_latches_warning():
    cfg = CollisionConfig(hold_frames=1, cooldown_s=1.0, speed_mps=10.0)
    mon = CollisionMonitor(cfg)
    ws = _run(mon, [10.0] + [40.0] * 14, dt=0.1)
    levels = [w.level for w in ws]
    # WARNING at t=0 stays latched until t >= 1.0 s, then steps down
    assert all(lv is W for lv in levels[:10])
    assert levels[10] is not W
    mon2 = CollisionMonitor(cfg.model_copy(update={"cooldown_s": 0.0}))
    assert _run(mon2, [10.0, 40.0])[1].level is not W


def test_tracks_expire_and_reset():
    mon = CollisionMonitor(CollisionConfig(track_timeout_s=1.0))
    _run(mon, [20, 19, 18])
    assert 1 in mon._tracks
    assert mon.update(None, 5.0) == [] and 1 not in mon._tracks
    _run(mon, [20, 19])
    mon.reset()
    assert not mon._tracks
