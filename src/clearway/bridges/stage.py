"""The bridges stage (outputs group, after ``outputs``): feeds MCAP, Foxglove, the ROS 2 node and MAVLink.

On the frame loop it only stamps the frame and hands it over to the ``clearway-bridges`` thread. With
an MCAP recording or a Foxglove server (and no ROS node) that thread JPEG-encodes the image (OpenCV
releases the GIL) and sends the stripped frame to the bridges' worker process (:mod:`.process`), which
builds and CDR-encodes the messages and owns the file and the server, so the pure-Python encoding never
holds the frame process's GIL. With the rclpy node (which lives in this process) the messages are built
on the thread as before (:func:`~.encoded.encode_frame`) and given to every ROS-speaking bridge. The
MAVLink bridge has its own thread. A live-only set of bridges drops the oldest queued frame when
encoding falls behind (counted); with an MCAP recording nothing is dropped (the loop waits). A bridge
that fails on a frame is counted and reported, the others go on. ``build`` returns ``None`` when no
bridge is configured (``bridges.mcap``, ``bridges.foxglove``, ``bridges.mavlink``, ``bridges.ros_node``).
"""

from __future__ import annotations

import collections
import os
import statistics
import sys
import time
from typing import Any

from ..config import Config
from ..types import Decision, FrameResult
from . import cdr
from .encoded import encode_frame
from .process import BridgeProcess, Payload, ProcessSpec, slim_result
from .ros_messages import Camera, StampClock, encode_jpeg
from .ros_schemas import TOPICS
from .worker import BridgeWorker


def _yield_gil() -> None:
    time.sleep(0)  # releases the GIL: a waiting frame loop runs now, not after the 5 ms switch interval


def _median(values: Any) -> float | None:
    return round(float(statistics.median(values)), 3) if values else None


class _ProcessSink:
    """The frame process's view of a bridge that lives in the worker process (``name``, ``stats()``)."""

    def __init__(self, name: str, process: BridgeProcess):
        self.name, self._process = name, process

    def stats(self) -> dict[str, Any]:
        return dict(self._process.status.get("sinks", {}).get(self.name, {}))

    def publish(self, frame: Any) -> None:  # pragma: no cover - frames go to the process, not here
        raise RuntimeError(f"the {self.name} bridge runs in the bridges process")

    def close(self) -> None:
        pass  # the process closes it


class _ProcessFoxglove(_ProcessSink):
    """``url`` and ``wanted()`` of the Foxglove server in the worker process (as last reported, <= 0.1 s old)."""

    def __init__(self, process: BridgeProcess):
        super().__init__("foxglove", process)
        info = process.foxglove or {}
        self.host, self.port = info.get("host", ""), int(info.get("port", 0))

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def wanted(self, max_age_s: float = 0.0) -> bool:
        return self._process.wanted_now


class BridgesStage:
    """Hands each frame to the configured bridges; ``stats()`` counts what each one did and dropped.

    ``process``: the worker process that owns the MCAP recorder and the Foxglove server (then ``mcap``
    and ``foxglove`` are left ``None`` here); without it every sink given runs on the bridges thread.
    """

    name = "bridges"

    def __init__(self, config: Config, *, mcap: Any = None, foxglove: Any = None, ros_node: Any = None,
                 mavlink: Any = None, clock: StampClock | None = None, process: BridgeProcess | None = None):
        self.cfg = config.bridges
        self.grid_shape = (config.grid.rows, config.grid.cols)
        self.process = process
        if process is not None:
            if mcap is not None or foxglove is not None or ros_node is not None:
                raise ValueError("with a bridges process, MCAP and Foxglove live in it and no ROS node is given")
            mcap = _ProcessSink("mcap", process) if config.bridges.mcap else None
            foxglove = _ProcessFoxglove(process) if config.bridges.foxglove else None
        self.mcap, self.foxglove, self.ros_node, self.mavlink = mcap, foxglove, ros_node, mavlink
        self.sinks = [s for s in (mcap, foxglove, ros_node) if s is not None]
        self.clock = clock or StampClock()
        self.sink_errors: dict[str, int] = {s.name: 0 for s in self.sinks}
        self.last_errors: dict[str, str] = {}
        self.no_client = 0
        self.stale_after_s = config.pipeline.stale_after_s
        self.stale_published = 0
        self._last_submit: tuple[float, int, FrameResult, bool] | None = None
        self._last_stale_publish = -float("inf")
        self._final: dict[str, Any] | None = None
        self._encode_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self._encode_cpu_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self._jpeg_cpu_ms: collections.deque[float] = collections.deque(maxlen=2000)
        self._worker = None
        if self.sinks and process is None:
            for topic in TOPICS:  # generate the CDR encoders now, not on the first frame
                cdr.encoder(topic.datatype)
        if self.sinks:
            self._worker = BridgeWorker("bridges", self._encode_and_publish, depth=self.cfg.queue,
                                        policy="block" if mcap is not None else "drop_oldest",
                                        tick=self._check_stale, tick_s=min(0.25, self.stale_after_s / 4),
                                        nice=0 if ros_node is not None else self.cfg.nice)

    def _check_stale(self) -> None:
        """No frame for ``pipeline.stale_after_s``: publish a fail-safe decision and an all-unknown grid.

        Runs on the bridges thread, repeated every ``stale_after_s`` while it lasts, so a ROS or Foxglove
        consumer never keeps acting on the last "forward" of a pipeline that stopped seeing. Stamped on
        the frame clock: the last stamp plus the time since for live sources, just after the last frame
        for files (whose media-time stamps may run behind the wall clock).
        """
        last = self._last_submit
        if last is None:
            return
        now = time.monotonic()
        age = now - last[0]
        if age <= self.stale_after_s or now - self._last_stale_publish < self.stale_after_s:
            return
        self._last_stale_publish = now
        frame = last[2].frame
        result = FrameResult(frame=frame, decision=Decision.safe_stop(
            f"perception lost: no fresh frame for {age:.2f} s", rule="perception_lost"))
        self.stale_published += 1
        # a live frame clock (time.monotonic()) is wall time: stamp the fail-safe when it happens; on a media
        # clock (files) the next frame may be stamped earlier than that, so stamp it just after the last frame
        ns = last[1] + (int(age * 1e9) if last[3] else 1000 * self.stale_published)
        self._encode_and_publish_timed((result, ns, True))  # the old image is not republished

    def _encode_and_publish(self, item: tuple[FrameResult, int]) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            self._encode_and_publish_timed(item)
        finally:
            self._encode_ms.append((time.perf_counter() - t0) * 1e3)
            self._encode_cpu_ms.append((time.thread_time() - c0) * 1e3)

    def _encode_and_publish_timed(self, item: tuple[FrameResult, int] | tuple[FrameResult, int, bool]) -> None:
        result, ns, *stale = item
        cfg = self.cfg
        if self.process is not None:  # JPEG here (no GIL held), the rest in the bridges process
            c0 = time.thread_time()
            jpeg = encode_jpeg(result.frame.image, cfg.jpeg_quality) if cfg.image and not stale else None
            if jpeg is not None:
                self._jpeg_cpu_ms.append((time.thread_time() - c0) * 1e3)
            self.process.send(Payload(slim_result(result), ns, Camera.for_result(result, cfg.camera_hfov_deg), jpeg))
            return
        frame = encode_frame(result, ns, frame_id=cfg.frame_id, grid_frame_id=cfg.grid_frame_id,
                             hfov_deg=cfg.camera_hfov_deg, image=cfg.image and not stale,
                             jpeg_quality=cfg.jpeg_quality,
                             grid_shape=self.grid_shape, pause=_yield_gil)
        for sink in self.sinks:
            try:
                sink.publish(frame)
            except Exception as exc:  # one bridge failing must not stop the others
                self.sink_errors[sink.name] += 1
                self.last_errors[sink.name] = f"{type(exc).__name__}: {exc}"

    def _wanted(self) -> bool:
        if self.mcap is not None or self.ros_node is not None:
            return True
        return self.foxglove is not None and self.foxglove.wanted(max_age_s=0.25)

    def __call__(self, result: FrameResult) -> None:
        ns = self.clock(result.frame.timestamp)
        now = time.monotonic()
        self._last_submit = (now, ns, result, abs(result.frame.timestamp - now) < 5.0)
        if self.mavlink is not None:
            self.mavlink.submit(result, ns)
        # the hand-over last: the woken bridges thread then competes with nothing left in this stage
        if self._worker is not None:
            if self._wanted():
                self._worker.submit((result, ns))
            else:
                self.no_client += 1

    def stats(self) -> dict[str, Any]:
        """Per bridge: frames and messages sent, errors; ``encoder``: queued, handled, dropped frames."""
        if self._final is not None:
            return self._final
        out: dict[str, Any] = {}
        if self._worker is not None:
            out["encoder"] = {**self._worker.stats.to_dict(), "no_client": self.no_client,
                              # off the frame loop, on the bridges thread: wall and CPU ms per frame
                              "encode_ms_median": _median(self._encode_ms),
                              "encode_cpu_ms_median": _median(self._encode_cpu_ms),
                              "fail_safe_published": self.stale_published}
        child = self.process.status if self.process is not None else None
        if child is not None:  # the worker process: messages + CDR + publishing, per frame
            # of encode_cpu_ms_median on the bridges thread, the JPEG (OpenCV, GIL released); the rest holds the GIL
            out["encoder"]["jpeg_cpu_ms_median"] = _median(self._jpeg_cpu_ms)
            out["encoder"]["process"] = {k: child.get(k) for k in
                                         ("pid", "frames", "errors", "last_error", "encode_ms_median",
                                          "encode_cpu_ms_median", "killed")}
            if child.get("errors"):
                out["encoder"]["errors"] += child["errors"]
                out["encoder"]["last_error"] = out["encoder"]["last_error"] or child.get("last_error", "")
        for sink in self.sinks:
            if child is not None and sink is not self.ros_node:
                out[sink.name] = {"frames": 0, "messages": 0, "errors": 0, "last_error": "", **sink.stats()}
                out[sink.name]["errors"] += self.sink_errors[sink.name]
                continue
            out[sink.name] = {**sink.stats(), "errors": self.sink_errors[sink.name],
                              "last_error": self.last_errors.get(sink.name, "")}
        if self.mavlink is not None:
            out["mavlink"] = self.mavlink.stats()
        return out

    def close(self) -> None:
        """Publish what is queued, close every bridge (the MCAP file gets its index), print a summary line."""
        if self._final is not None:
            return
        if self._worker is not None:
            self._worker.close(timeout=30.0 if self.mcap is not None else 2.0)
        if self.process is not None:  # the process writes the MCAP index and stops the server
            self.process.close(timeout=30.0 if self.mcap is not None else 5.0)
        for bridge in (*self.sinks, self.mavlink):
            if bridge is not None:
                try:
                    bridge.close()
                except Exception as exc:
                    print(f"clearway: closing the {bridge.name} bridge failed: {exc}", file=sys.stderr)
        stats = self.stats()
        enc = stats.get("encoder", {})
        parts = [f"{k}: {v.get('frames', v.get('sent', 0))} sent" for k, v in stats.items() if k != "encoder"]
        if enc.get("encode_ms_median") is not None:
            parts.append(f"encoding {enc['encode_ms_median']} ms/frame median ({enc['encode_cpu_ms_median']} ms CPU) "
                         "on the bridges thread")
        proc = enc.get("process") or {}
        if proc.get("encode_cpu_ms_median") is not None:
            parts.append(f"of which JPEG {enc.get('jpeg_cpu_ms_median')} ms; "
                         f"{proc['encode_cpu_ms_median']} ms CPU/frame in the bridges process")
        if enc.get("dropped") or enc.get("errors") or any(self.sink_errors.values()):
            parts.append(f"dropped {enc.get('dropped', 0)} frames, errors {enc.get('errors', 0)} "
                         f"{self.sink_errors} {enc.get('last_error', '')}")
        if parts and self.cfg.requested:
            print("clearway: bridges: " + "; ".join(parts), file=sys.stderr)
        self._final = stats
        self.sinks, self.mcap, self.foxglove, self.ros_node, self.mavlink = [], None, None, None, None
        self._worker = self.process = None


def check_config(config: Config) -> None:
    """Check every configured bridge target and extra without opening anything (before the source opens)."""
    from ..errors import require

    cfg = config.bridges
    if cfg.mcap:
        from ..io.outputs import check_writable

        require("mcap_ros2", "ros", "the MCAP recording (--mcap)")
        check_writable(cfg.mcap, "MCAP")
    if cfg.foxglove:
        from .foxglove_live import parse_endpoint

        require("foxglove", "foxglove", "the live Foxglove bridge (--foxglove)")
        require("mcap_ros2", "foxglove", "the live Foxglove bridge (--foxglove)")
        parse_endpoint(cfg.foxglove)
    if cfg.mavlink:
        from .mavlink import check_connection

        require("pymavlink", "mavlink", "the MAVLink bridge (--mavlink)")
        check_connection(cfg.mavlink)
    if cfg.ros_node:
        from ..errors import MissingExtraError
        from .ros_node import rclpy_available

        reason = rclpy_available()
        if reason is not None:
            raise MissingExtraError(f"the ROS 2 node bridge (--ros-node) needs {reason}")


def build(config: Config | None = None, *, worker_process: bool | None = None) -> BridgesStage | None:
    """The bridges stage for ``config.bridges`` (``None`` when no bridge is asked for).

    ``worker_process`` (default: on POSIX, whenever there is an MCAP recording or a Foxglove server and
    no ROS node) runs those two in the bridges process (:mod:`.process`); ``False`` keeps them on the bridges
    thread of this process."""
    config = config or Config()
    cfg = config.bridges
    if not cfg.requested:
        return None
    if worker_process is None:
        worker_process = bool(cfg.mcap or cfg.foxglove) and not cfg.ros_node and os.name == "posix"
    if worker_process and cfg.ros_node:
        raise ValueError("the ROS 2 node bridge runs in the frame process: worker_process=False")
    opened: list[Any] = []
    try:
        mcap = foxglove = ros_node = mavlink = process = None
        if worker_process and (cfg.mcap or cfg.foxglove):
            from .. import __version__
            from ..io.outputs import check_writable

            spec = ProcessSpec(
                mcap=None if not cfg.mcap else {
                    "path": str(check_writable(cfg.mcap, "MCAP")), "prefix": cfg.topic_prefix,
                    "compression": cfg.mcap_compression,
                    "metadata": {"clearway_version": __version__, "preset": config.preset or "",
                                 "frame_id": cfg.frame_id, "grid_frame_id": cfg.grid_frame_id}},
                foxglove=None if not cfg.foxglove else {"endpoint": cfg.foxglove, "prefix": cfg.topic_prefix,
                                                        "backlog": cfg.foxglove_backlog},
                frame_id=cfg.frame_id, grid_frame_id=cfg.grid_frame_id,
                grid_shape=(config.grid.rows, config.grid.cols), nice=cfg.nice)
            process = BridgeProcess(spec)
            opened.append(process)
            if process.foxglove is not None:
                print(f"clearway: Foxglove WebSocket server on ws://{process.foxglove['host']}:"
                      f"{process.foxglove['port']}", file=sys.stderr)
        if cfg.mcap and process is None:
            from .. import __version__
            from .mcap_recorder import McapRecorder

            mcap = McapRecorder(cfg.mcap, prefix=cfg.topic_prefix, compression=cfg.mcap_compression,
                                metadata={"clearway_version": __version__, "preset": config.preset or "",
                                          "frame_id": cfg.frame_id, "grid_frame_id": cfg.grid_frame_id})
            opened.append(mcap)
        if cfg.foxglove and process is None:
            from .foxglove_live import FoxgloveBridge

            foxglove = FoxgloveBridge(cfg.foxglove, prefix=cfg.topic_prefix, backlog=cfg.foxglove_backlog)
            opened.append(foxglove)
            print(f"clearway: Foxglove WebSocket server on {foxglove.url}", file=sys.stderr)
        if cfg.ros_node:
            from .ros_node import RosNodeBridge

            ros_node = RosNodeBridge(prefix=cfg.topic_prefix)
            opened.append(ros_node)
        if cfg.mavlink:
            from .mavlink import MavlinkBridge

            max_m = cfg.mavlink_max_distance_m or config.grid.max_range_m or 20.0
            mavlink = MavlinkBridge(cfg.mavlink, hfov_deg=cfg.camera_hfov_deg, rate_hz=cfg.mavlink_rate_hz,
                                    min_distance_m=cfg.mavlink_min_distance_m, max_distance_m=max_m,
                                    system_id=cfg.mavlink_system_id, component_id=cfg.mavlink_component_id,
                                    fail_safe=cfg.mavlink_fail_safe, stale_after_s=config.pipeline.stale_after_s,
                                    baud=cfg.mavlink_baud)
            opened.append(mavlink)
    except BaseException:
        for bridge in opened:
            try:
                bridge.close()
            except Exception:
                pass
        raise
    return BridgesStage(config, mcap=mcap, foxglove=foxglove, ros_node=ros_node, mavlink=mavlink, process=process)
