"""``--mavlink udpout:127.0.0.1:14550``: ``OBSTACLE_DISTANCE`` and ``HEARTBEAT`` for ArduPilot / PX4 (``pymavlink``).

**Sectors** (:func:`sector_distances`): the camera's horizontal field of view (the stereo calibration's
when the frame has a disparity, else ``bridges.camera_hfov_deg``) is spread over the 72
elements of ``distances``: ``increment_f = hfov / 72`` degrees, ``angle_offset = -hfov / 2`` (the left
edge of element 0, as ArduPilot's reference camera script does), clockwise positive, body frame
``MAV_FRAME_BODY_FRD``; the camera looks forward. Element ``j`` is sampled at its centre angle
``theta_j``, which a pinhole camera images at ``x = cx + fx tan(theta_j)``; the grid column under
``x`` gives the distance.

**Values** (centimetres), per grid column, from ``ObstacleGrid.nearest_m``:

* obstacle cells with a known distance: the nearest of them, clamped to ``[min_distance, max_distance]``;
* obstacle cells whose distance is unknown only: ``UINT16_MAX`` (unknown; never "far");
* no obstacle cell: ``max_distance + 1`` (nothing within range, MAVLink's "no obstacle");
* a grid without ``nearest_m`` (no metric depth at all): ``UINT16_MAX`` everywhere;
* a fail-safe frame (perception failed or stale, no grid) or no fresh frame for ``stale_after_s``:
  every element ``min_distance`` (``fail_safe = "blocked"``: an obstacle at the nose, so the
  autopilot's avoidance refuses to move toward the view) or ``UINT16_MAX`` (``"unknown"``).

Messages go out at most ``rate_hz`` (newer frames replace older ones; the skipped ones are counted),
heartbeats once a second, both on the bridge's own thread; a vanished receiver costs nothing.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..config import BridgesConfig, PipelineConfig, field_default
from ..errors import OutputError, require
from ..types import FrameResult, ObstacleGrid
from .ros_messages import Camera, perception_lost
from .worker import BridgeWorker

UINT16_MAX = 65535
SECTORS = 72
MAV_FRAME_BODY_FRD = 12
MAV_DISTANCE_SENSOR_UNKNOWN = 4
MAV_COMP_ID_OBSTACLE_AVOIDANCE = 196
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4


@dataclass(frozen=True)
class SectorLayout:
    """How the 72 elements cover the view: degrees, clockwise positive from straight ahead."""

    hfov_deg: float
    sectors: int = SECTORS

    @property
    def increment_deg(self) -> float:
        return self.hfov_deg / self.sectors

    @property
    def angle_offset_deg(self) -> float:
        return -self.hfov_deg / 2

    def centres_deg(self) -> np.ndarray:
        return self.angle_offset_deg + (np.arange(self.sectors) + 0.5) * self.increment_deg

    def columns(self, cols: int) -> np.ndarray:
        """Grid column imaged at each element's centre angle (pinhole, principal point at the centre)."""
        half = math.radians(self.hfov_deg) / 2
        u = 0.5 + 0.5 * np.tan(np.radians(self.centres_deg())) / math.tan(half)  # x / W in [0, 1]
        return np.clip(np.floor(u * cols).astype(int), 0, cols - 1)


def column_distances_cm(grid: ObstacleGrid, min_cm: int, max_cm: int) -> np.ndarray:
    """Per grid column: nearest known obstacle (cm), ``UINT16_MAX`` unknown, ``max_cm + 1`` free."""
    out = np.full(grid.cols, UINT16_MAX, dtype=np.int64)
    if grid.nearest_m is None:
        return out.astype(np.uint16)
    occ = grid.occupancy
    near = np.where(occ, grid.nearest_m, np.nan)
    for c in range(grid.cols):
        finite = near[:, c][np.isfinite(near[:, c])]
        if finite.size:
            out[c] = int(np.clip(round(float(finite.min()) * 100), min_cm, max_cm))
        elif not occ[:, c].any():
            out[c] = max_cm + 1
    return out.astype(np.uint16)


def sector_distances(grid: ObstacleGrid | None, layout: SectorLayout, min_cm: int, max_cm: int,
                     fail_safe: bool = False, fail_safe_mode: str = "blocked") -> np.ndarray:
    """The ``distances[72]`` array (uint16 cm) of ``OBSTACLE_DISTANCE`` for one frame's grid."""
    if fail_safe or grid is None:
        value = min_cm if fail_safe_mode == "blocked" else UINT16_MAX
        return np.full(layout.sectors, value, dtype=np.uint16)
    per_col = column_distances_cm(grid, min_cm, max_cm)
    return per_col[layout.columns(grid.cols)]


def _mavutil() -> Any:
    """pymavlink's ``mavutil`` speaking MAVLink 2 (``OBSTACLE_DISTANCE``'s angle fields are extensions)."""
    os.environ.setdefault("MAVLINK20", "1")
    mavutil = require("pymavlink.mavutil", "mavlink", "the MAVLink bridge (--mavlink)")
    if getattr(mavutil.mavlink, "WIRE_PROTOCOL_VERSION", "2.0") != "2.0":
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect(mavutil.current_dialect)
    return mavutil


_NET = ("udp:", "udpin:", "udpout:", "udpbcast:", "tcp:", "tcpin:")


def check_connection(text: str) -> None:
    """Reject a malformed or unresolvable network connection string before anything is opened.

    Network forms are ``udpout:HOST:PORT`` (send to an autopilot or MAVProxy), ``udpin:HOST:PORT``,
    ``udp:``, ``tcp:HOST:PORT``, ``tcpin:``; anything else is taken as a serial device (``/dev/ttyACM0``,
    ``COM3``) that pymavlink opens at ``bridges.mavlink_baud``.
    """
    import socket

    if not text.startswith(_NET):
        return
    _, _, rest = text.partition(":")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise OutputError(f"MAVLink connection '{text}' must look like udpout:HOST:PORT (port 1-65535)")
    try:
        socket.getaddrinfo(host, int(port))
    except socket.gaierror as exc:
        raise OutputError(f"MAVLink connection '{text}': cannot resolve host '{host}' ({exc})") from None


class MavlinkBridge:
    """Send ``OBSTACLE_DISTANCE`` from each frame's grid, plus a 1 Hz ``HEARTBEAT``."""

    name = "mavlink"

    def __init__(self, connection: str, *, hfov_deg: float,
                 rate_hz: float = field_default(BridgesConfig, "mavlink_rate_hz"),
                 min_distance_m: float = field_default(BridgesConfig, "mavlink_min_distance_m"),
                 max_distance_m: float = 20.0, system_id: int = field_default(BridgesConfig, "mavlink_system_id"),
                 component_id: int = field_default(BridgesConfig, "mavlink_component_id"),
                 sensor_type: int = MAV_DISTANCE_SENSOR_UNKNOWN,
                 fail_safe: Literal["blocked", "unknown"] = field_default(BridgesConfig, "mavlink_fail_safe"),
                 stale_after_s: float = field_default(PipelineConfig, "stale_after_s"),
                 baud: int = field_default(BridgesConfig, "mavlink_baud"),
                 heartbeat_s: float = 1.0):
        check_connection(connection)
        mavutil = _mavutil()
        try:
            self._conn = mavutil.mavlink_connection(connection, source_system=system_id,
                                                    source_component=component_id, baud=baud)
        except Exception as exc:
            raise OutputError(f"cannot open MAVLink connection '{connection}': {exc}") from None
        self.connection = connection
        self.default_hfov_deg = hfov_deg
        self.layout = SectorLayout(hfov_deg)
        self.min_cm, self.max_cm = round(min_distance_m * 100), round(max_distance_m * 100)
        if not 0 < self.min_cm < self.max_cm < UINT16_MAX - 1:
            raise OutputError(f"MAVLink distances need 0 < min ({min_distance_m} m) < max ({max_distance_m} m) "
                              "< 655 m")
        self.period_s = 1.0 / rate_hz
        self.sensor_type, self.fail_safe, self.stale_after_s = sensor_type, fail_safe, stale_after_s
        self.heartbeat_s = heartbeat_s
        self.sent = self.heartbeats = self.skipped = self.fail_safe_sent = 0
        self._last_send = -math.inf
        self._last_heartbeat = -math.inf
        self._last_frame = time.monotonic()
        self._epoch = time.time() - time.monotonic()
        self._worker = BridgeWorker("mavlink", self._handle, depth=2, tick=self._tick,
                                    tick_s=min(self.period_s, 0.1))

    # --------------------------------------------------------------- frame loop side

    def submit(self, result: FrameResult, stamp_ns: int) -> None:
        """Queue the frame; its sectors are computed on the bridge's thread, not on the frame loop."""
        self._worker.submit((stamp_ns, result))

    # --------------------------------------------------------------- bridge thread

    def _send(self, stamp_ns: int, distances: np.ndarray, layout: SectorLayout | None = None) -> None:
        layout = layout or self.layout
        self._conn.mav.obstacle_distance_send(
            int(stamp_ns // 1000), self.sensor_type, [int(v) for v in distances], 0, self.min_cm, self.max_cm,
            float(layout.increment_deg), float(layout.angle_offset_deg), MAV_FRAME_BODY_FRD)
        self._last_send = time.monotonic()
        self.sent += 1

    def _handle(self, item: tuple[int, FrameResult]) -> None:
        stamp_ns, result = item
        self._last_frame = time.monotonic()
        if time.monotonic() - self._last_send < self.period_s * 0.999:
            self.skipped += 1
            return
        # the field of view is the stereo calibration's when the frame has one
        hfov = Camera.for_result(result, self.default_hfov_deg).hfov_deg
        if abs(hfov - self.layout.hfov_deg) > 1e-6:
            self.layout = SectorLayout(hfov)
        lost = perception_lost(result) or result.grid is None
        distances = sector_distances(result.grid, self.layout, self.min_cm, self.max_cm, lost, self.fail_safe)
        self._send(stamp_ns, distances, self.layout)
        self.fail_safe_sent += lost

    def _tick(self) -> None:
        now = time.monotonic()
        if now - self._last_heartbeat >= self.heartbeat_s:
            self._conn.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)
            self._last_heartbeat = now
            self.heartbeats += 1
        if now - self._last_frame > self.stale_after_s and now - self._last_send >= self.period_s:
            value = self.min_cm if self.fail_safe == "blocked" else UINT16_MAX
            self._send(int((self._epoch + now) * 1e9), np.full(self.layout.sectors, value, np.uint16))
            self.fail_safe_sent += 1

    def stats(self) -> dict[str, Any]:
        return {"connection": self.connection, "sent": self.sent, "heartbeats": self.heartbeats,
                "skipped_by_rate": self.skipped, "fail_safe_sent": self.fail_safe_sent, **self._worker.stats.to_dict()}

    def close(self) -> None:
        self._worker.close(timeout=2.0)
        try:
            self._conn.close()
        except Exception:
            pass
