"""MAVLink OBSTACLE_DISTANCE: sector layout, values against the grid, decoded on loopback with pymavlink."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.bridges.mavlink import UINT16_MAX, SectorLayout, column_distances_cm, sector_distances
from clearway.types import ObstacleGrid

from support.bridges import make_result


def test_columns_follow_the_pinhole_not_a_linear_split():
    layout = SectorLayout(60.0)
    assert layout.increment_deg == pytest.approx(60 / 72) and layout.angle_offset_deg == -30.0
    cols = layout.columns(8)
    assert cols[0] == 0 and cols[-1] == 7 and (np.diff(cols) >= 0).all()
    # the centre column boundary (x = W/2) is at 0 degrees: 36 sectors on each side
    assert (cols[:36] <= 3).all() and (cols[36:] >= 4).all()
    # a pinhole images equal angles at unequal widths: the outer columns cover fewer sectors
    per_col = np.bincount(cols, minlength=8)
    assert per_col.sum() == 72 and per_col[0] < per_col[3]
    # exact: column 1 spans x/W in [1/8, 2/8) -> angles atan((x/W - 0.5) * 2 tan 30deg)
    lo, hi = (math.degrees(math.atan((u - 0.5) * 2 * math.tan(math.radians(30)))) for u in (1 / 8, 2 / 8))
    centres = layout.centres_deg()
    assert set(np.flatnonzero(cols == 1)) == set(np.flatnonzero((centres >= lo) & (centres < hi)))


@settings(max_examples=80, deadline=None)  # the machine is shared: no per-example deadline
@given(st.floats(5, 170), st.integers(1, 64))
def test_columns_are_monotonic_and_cover_the_grid(hfov, cols):
    c = SectorLayout(hfov).columns(cols)
    assert len(c) == 72 and (np.diff(c) >= 0).all() and c.min() >= 0 and c.max() <= cols - 1
    assert (c[:36] < (cols + 1) // 2 + (cols % 2)).all() and (c[36:] >= cols // 2).all()  # left half, right half


def test_column_values_known_unknown_free():
    r = make_result()  # person cols 1-2 at 4.0 m (3.5 m in one cell), car cols 5-6 unknown distance
    cm = column_distances_cm(r.grid, 30, 2000)
    assert list(cm) == [2001, 400, 350, 2001, 2001, UINT16_MAX, UINT16_MAX, 2001]
    # clamped into [min, max]
    near = np.full((6, 8), 0.05, np.float32)
    assert set(column_distances_cm(ObstacleGrid(np.ones((6, 8), bool), near), 30, 2000)) == {30}
    # no metric information at all: unknown everywhere, never "far"
    assert set(column_distances_cm(ObstacleGrid(np.zeros((6, 8), bool)), 30, 2000)) == {UINT16_MAX}


def test_fail_safe_sectors():
    layout = SectorLayout(60.0)
    assert set(sector_distances(None, layout, 30, 2000)) == {30}
    assert set(sector_distances(make_result().grid, layout, 30, 2000, fail_safe=True)) == {30}
    assert set(sector_distances(None, layout, 30, 2000, fail_safe_mode="unknown")) == {UINT16_MAX}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def receiver():
    mavutil = pytest.importorskip("pymavlink.mavutil")
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    yield port, conn
    conn.close()


def recv(conn, kind, timeout=3.0):
    msg = conn.recv_match(type=kind, blocking=True, timeout=timeout)
    assert msg is not None, f"no {kind} within {timeout} s"
    return msg


def test_loopback_obstacle_distance_and_heartbeat(receiver):
    from clearway.bridges.mavlink import MavlinkBridge

    port, conn = receiver
    bridge = MavlinkBridge(f"udpout:127.0.0.1:{port}", hfov_deg=60.0, rate_hz=50, max_distance_m=20.0)
    try:
        r = make_result()
        hb = recv(conn, "HEARTBEAT")
        assert hb.get_srcComponent() == 196 and hb.get_srcSystem() == 1 and hb.type == 18
        bridge.submit(r, 1_700_000_000_000_000_000)
        msg = recv(conn, "OBSTACLE_DISTANCE")
        for _ in range(20):  # skip fail-safe messages sent before the first frame
            if msg.time_usec == 1_700_000_000_000_000:
                break
            msg = recv(conn, "OBSTACLE_DISTANCE")
        assert msg.get_header().mlen > 0 and conn.mavlink20()
        assert msg.min_distance == 30 and msg.max_distance == 2000 and msg.frame == 12
        assert msg.increment_f == pytest.approx(60 / 72) and msg.angle_offset == pytest.approx(-30.0)
        expected = column_distances_cm(r.grid, 30, 2000)[SectorLayout(60.0).columns(8)]
        assert list(msg.distances) == list(expected)
        assert 400 in msg.distances and 350 in msg.distances and UINT16_MAX in msg.distances
    finally:
        bridge.close()


def test_rate_limit_and_staleness_fail_safe(receiver):
    from clearway.bridges.mavlink import MavlinkBridge

    port, conn = receiver
    bridge = MavlinkBridge(f"udpout:127.0.0.1:{port}", hfov_deg=60.0, rate_hz=5, stale_after_s=0.3)
    try:
        t0 = time.monotonic()
        for i in range(20):  # 20 frames in ~0.2 s at 5 Hz: most are skipped, never queued without bound
            bridge.submit(make_result(i, i / 100), 1_700_000_000_000_000_000 + i * 10_000_000)
            time.sleep(0.01)
        time.sleep(0.05)
        stats = bridge.stats()
        elapsed = time.monotonic() - t0
        assert stats["sent"] <= elapsed * 5 + 2  # the rate holds however slowly this machine runs
        # every frame is sent, skipped by the rate or dropped (at most the queue depth of 2 still waiting)
        assert 18 <= stats["sent"] + stats["skipped_by_rate"] + stats["dropped"] <= 20
        time.sleep(0.9)  # no frame for > stale_after_s: the bridge reports blocked sectors on its own
        assert bridge.stats()["fail_safe_sent"] >= 1
        before = bridge.stats()["fail_safe_sent"]
        time.sleep(1.0)
        assert 3 <= bridge.stats()["fail_safe_sent"] - before <= 7  # ~5 Hz while stale, not a flood
        msgs = []
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:  # fail-safe messages keep coming while stale: read for 0.5 s
            m = conn.recv_match(type="OBSTACLE_DISTANCE", blocking=True, timeout=0.3)
            if m is not None:
                msgs.append(m)
        assert msgs and set(msgs[-1].distances) == {30}
    finally:
        bridge.close()


def test_survives_no_receiver():
    pytest.importorskip("pymavlink")
    from clearway.bridges.mavlink import MavlinkBridge

    port = free_udp_port()  # nobody listens: ICMP port unreachable on every datagram
    bridge = MavlinkBridge(f"udpout:127.0.0.1:{port}", hfov_deg=60.0, rate_hz=100)
    for i in range(30):
        bridge.submit(make_result(i, i / 30), 10**18 + i)
        time.sleep(0.005)
    bridge.close()
    assert bridge.stats()["sent"] >= 5


def test_bad_connection_is_a_clear_error():
    pytest.importorskip("pymavlink")
    from clearway.bridges.mavlink import MavlinkBridge
    from clearway.errors import OutputError

    with pytest.raises(OutputError, match="MAVLink"):
        MavlinkBridge("udpout:no-such-host.invalid:14550", hfov_deg=60.0)
    with pytest.raises(OutputError, match="HOST:PORT"):
        MavlinkBridge("udpout:14550", hfov_deg=60.0)
    with pytest.raises(OutputError, match="min"):
        MavlinkBridge("udpout:127.0.0.1:14550", hfov_deg=60.0, min_distance_m=5, max_distance_m=2)


@pytest.mark.slow
def test_demo_over_mavlink_sectors_match_the_logged_grids(tmp_path, receiver):
    """End to end: the stereo demo's per-column nearest distances arrive over MAVLink as its JSONL grids say."""
    import json
    import threading

    from click.testing import CliRunner

    from clearway.cli.main import cli
    from clearway.types import ObstacleGrid

    port, conn = receiver
    got, stop = [], threading.Event()

    def listen():
        while not stop.is_set():
            m = conn.recv_match(type="OBSTACLE_DISTANCE", blocking=True, timeout=0.2)
            if m is not None:
                got.append((m.increment_f, tuple(m.distances)))

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    out = tmp_path / "demo"
    res = CliRunner().invoke(cli, ["demo", "--out", str(out), "--seconds", "1", "--width", "320",
                                   "--set", f"bridges.mavlink=udpout:127.0.0.1:{port}",
                                   "--set", "bridges.mavlink_rate_hz=100"])
    time.sleep(0.3)
    stop.set()
    thread.join(2)
    assert res.exit_code == 0, res.output
    frames = [json.loads(line) for line in (out / "demo.jsonl").read_text().splitlines()]
    # the sectors span the stereo calibration's field of view, not the 60 degree default
    hfovs = {round(inc * 72, 3) for inc, _ in got}
    assert len(hfovs) == 1 and abs(next(iter(hfovs)) - 60.0) > 1
    layout = SectorLayout(next(iter(hfovs)))
    max_cm = round(json.loads((out / "summary.json").read_text())["scene"]["range_m"] * 100)  # grid.max_range_m
    expected = {tuple(sector_distances(ObstacleGrid.from_dict(r["grid"]), layout, 30, max_cm)) for r in frames}
    measured = [g for _, g in got if set(g) != {30}]  # leave out fail-safe (blocked) messages
    assert len(measured) >= len(frames) // 2
    assert set(measured) <= expected
    assert any(30 < v < max_cm for g in measured for v in g)  # real stereo distances, not only free/unknown
