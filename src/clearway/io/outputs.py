"""The outputs stage: annotated video, JSON-lines log, packed grid over UDP or serial, live window.

``build(config)`` checks every configured output *before* processing (an unwritable
path, a bad ``host:port`` raise :class:`~clearway.errors.OutputError`) and returns an
:class:`OutputsStage` (``None`` when no output is configured).

JSON lines (schema ``clearway/io/schema/frame_record.schema.json``): one object per
line, flushed per line so a crash loses at most the line being written. Every record
has ``schema`` (version), ``kind``, ``run_id`` and ``wall_time`` (Unix seconds):

* ``kind = "start"``: clearway version, source, config;
* ``kind = "frame"``: :meth:`FrameResult.to_dict` plus ``source``;
* ``kind = "fail_safe"`` / ``"recovered"``: the watchdog's safe stop and its end;
* ``kind = "source_gap"``, ``"source_error"``: live-source outages, unreadable frames, early ends;
* ``kind = "summary"``: the end-of-run summary.

The stage is thread-safe: the run loop's watchdog writes events from its own thread.
"""

from __future__ import annotations

import json
import os
import queue
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError, require
from ..types import SCHEMA_VERSION, Action, Decision, FrameResult, ObstacleGrid, StageError


def check_writable(path: str | os.PathLike[str], what: str) -> Path:
    """Create the parent folder if needed and check ``path`` can be written; :class:`OutputError` if not."""
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputError(f"{what} output {p} is a folder, expected a file path")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write {what} output {p}: {exc.strerror or exc}") from None
    return p


def parse_host_port(text: str) -> tuple[str, int]:
    """``"127.0.0.1:5005"`` -> ``("127.0.0.1", 5005)``; ``[::1]:5005`` for IPv6."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise OutputError(f"UDP target '{text}' must look like HOST:PORT (port 1-65535)")
    return host, int(port)


def has_display() -> bool:
    """Whether a live window can be shown (an X/Wayland display on Linux, always elsewhere)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _clean(obj: Any) -> Any:
    """A strictly JSON-valid copy: non-finite floats -> None, unknown objects -> str."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.ndarray, np.generic, Path)):
        return _clean(_json_default(obj))
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return str(obj)


# --------------------------------------------------------------------------- sinks


class JsonlSink:
    """Append JSON records, one per line, flushed per line."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = check_writable(path, "JSONL")
        self._fh = open(self.path, "w", encoding="utf-8")  # closed in close()

    def write(self, record: dict[str, Any]) -> None:
        """Write one record as one line and flush. NaN/inf become ``null``, unknown objects their ``str``."""
        if self._fh is None:
            raise OutputError(f"JSONL output {self.path} is closed")
        try:
            line = json.dumps(record, default=_json_default, allow_nan=False, separators=(",", ":"))
        except (ValueError, TypeError):  # a stage put NaN or an odd object into extras: keep the record
            line = json.dumps(_clean(record), allow_nan=False, separators=(",", ":"))
        self._fh.write(line + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class VideoSink:
    """MP4 (or any FourCC) writer; opened on the first frame, frames of another size are resized to it."""

    def __init__(self, path: str | os.PathLike[str], fps: float | None = None, codec: str = "mp4v"):
        self.path = check_writable(path, "video")
        self.fps = fps
        self.codec = codec
        self.frames = 0
        self._writer: Any = None
        self._size: tuple[int, int] | None = None

    def write(self, image: np.ndarray) -> None:
        import cv2

        if self._writer is None:
            self._size = (image.shape[1], image.shape[0])
            self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*self.codec),
                                           float(self.fps or 30.0), self._size)
            if not self._writer.isOpened():
                self._writer = None
                raise OutputError(f"cannot open a {self.codec} video writer for {self.path}")
        if (image.shape[1], image.shape[0]) != self._size:
            image = cv2.resize(image, self._size, interpolation=cv2.INTER_AREA)
        self._writer.write(image)
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()  # writes the MP4 index: the file plays only after this
            self._writer = None


class VideoWorker:
    """Annotates and encodes the video on its own thread, in frame order.

    The queue is bounded and :meth:`submit` blocks when it is full, so no frame is ever dropped
    from the video; the frame loop only pays for the hand-over. An error while drawing or
    encoding a frame is reported (naming that frame) on the next frame's record and at close.
    """

    def __init__(self, video: VideoSink, inset: str = "auto", depth: int = 8):
        self.video, self.inset = video, inset
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._errors: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name="clearway-video", daemon=True)
        self._thread.start()

    def submit(self, result: FrameResult, fps: float | None) -> None:
        self._queue.put((result, fps))

    def take_errors(self) -> list[str]:
        with self._lock:
            errors, self._errors = self._errors, []
        return errors

    def _loop(self) -> None:
        from .annotate import annotate

        while (item := self._queue.get()) is not None:
            result, fps = item
            try:
                self.video.write(annotate(result, fps, self.inset))
            except Exception as exc:  # reported on the next frame; the loop goes on
                with self._lock:
                    self._errors.append(f"video (frame {result.frame.index}): {type(exc).__name__}: {exc}")

    def close(self) -> None:
        """Write what is queued, then finalise the file."""
        self._queue.put(None)
        self._thread.join()
        self.video.close()


class UdpSink:
    """Send each frame's packed grid message (``clearway.grid.wire.encode_message``) as one datagram."""

    def __init__(self, target: str, encode: Any = None):
        self.host, self.port = parse_host_port(target)
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise OutputError(f"UDP target '{target}': cannot resolve host ({exc})") from None
        self._addr = info[4]
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self._encode = encode
        self.sent = 0

    def _encoder(self) -> Any:
        if self._encode is None:
            from ..grid.wire import encode_message  # written by the grid concept; imported on first use

            self._encode = encode_message
        return self._encode

    def send(self, grid: ObstacleGrid, counter: int, action: Action | None) -> None:
        self.send_bytes(self._encoder()(grid, counter, action))

    def send_bytes(self, payload: bytes) -> None:
        self._sock.sendto(payload, self._addr)
        self.sent += 1

    def close(self) -> None:
        self._sock.close()


class SerialSink(UdpSink):
    """Write each frame's packed grid message to a serial port (pyserial)."""

    def __init__(self, device: str, baudrate: int = 115200, encode: Any = None):
        serial = require("serial", "serial", "the serial grid output")
        try:
            self._port = serial.Serial(device, baudrate=baudrate, timeout=0, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise OutputError(f"cannot open serial port {device}: {exc}") from None
        self._encode = encode
        self.sent = 0

    def send_bytes(self, payload: bytes) -> None:
        self._port.write(payload)
        self.sent += 1

    def close(self) -> None:
        self._port.close()


class WindowSink:
    """A live ``cv2.imshow`` window; disables itself when OpenCV has no GUI (headless build)."""

    def __init__(self, title: str = "clearway"):
        self.title = title
        self.enabled = True
        self.closed_by_user = False

    def show(self, image: np.ndarray) -> None:
        import cv2

        if not self.enabled:
            return
        try:
            cv2.imshow(self.title, image)
            if cv2.waitKey(1) & 0xFF in (ord("q"), 27):
                self.closed_by_user = True
        except cv2.error:
            self.enabled = False
            print("clearway: the live window is unavailable (OpenCV built without GUI)", file=sys.stderr)

    def close(self) -> None:
        if self.enabled:
            import cv2

            try:
                cv2.destroyWindow(self.title)
            except cv2.error:
                pass


# --------------------------------------------------------------------------- the stage


def _all_blocked_like(grid: ObstacleGrid | None, rows: int, cols: int) -> ObstacleGrid:
    shape = grid.occupancy.shape if grid is not None else (rows, cols)
    return ObstacleGrid(np.ones(shape, bool))


class OutputsStage:
    """Writes every configured output for each frame (pipeline group ``outputs``)."""

    name = "outputs"

    def __init__(self, *, video: VideoSink | None = None, jsonl: JsonlSink | None = None,
                 link: UdpSink | None = None, window: WindowSink | None = None, inset: str = "auto",
                 grid_shape: tuple[int, int] = (6, 8), video_thread: bool = True):
        self.video, self.jsonl, self.link, self.window = video, jsonl, link, window
        # the video is drawn and encoded off the frame loop unless a live window needs the same image
        self._video_worker = (VideoWorker(video, inset) if video is not None and video_thread
                              and (window is None or not window.enabled) else None)
        self.inset = inset
        self.grid_shape = grid_shape
        self.metadata: dict[str, Any] = {"run_id": f"{int(time.time() * 1e3):x}-{os.getpid()}", "source": ""}
        self.fps: float | None = None
        self.frames = 0
        self._last_t: float | None = None
        self._last_grid: ObstacleGrid | None = None
        self._lock = threading.RLock()

    @property
    def run_id(self) -> str:
        return self.metadata["run_id"]

    def _base(self, kind: str) -> dict[str, Any]:
        return {"schema": SCHEMA_VERSION, "kind": kind, "run_id": self.run_id, "wall_time": round(time.time(), 6)}

    def frame_record(self, result: FrameResult) -> dict[str, Any]:
        """The JSONL record of one frame: ``result.to_dict()`` plus run metadata."""
        record = self._base("frame")
        record["source"] = result.frame.source or self.metadata.get("source", "")
        record.update(result.to_dict())
        return record

    def _tick(self) -> None:
        now = time.perf_counter()
        if self._last_t is not None and now > self._last_t:
            inst = 1.0 / (now - self._last_t)
            self.fps = inst if self.fps is None else 0.9 * self.fps + 0.1 * inst
        self._last_t = now

    def __call__(self, result: FrameResult) -> None:
        from ..pipeline import timer

        with self._lock:
            self._tick()
            self.frames += 1
            errors: list[str] = []
            if self._video_worker is not None:
                with timer(result, "outputs.video"):
                    self._video_worker.submit(result, self.fps)
                errors.extend(self._video_worker.take_errors())
            elif self.video is not None or (self.window is not None and self.window.enabled):
                from .annotate import annotate

                try:
                    with timer(result, "outputs.annotate"):
                        image = annotate(result, self.fps, self.inset)
                    with timer(result, "outputs.video"):
                        if self.video is not None:
                            self.video.write(image)
                        if self.window is not None:
                            self.window.show(image)
                except Exception as exc:  # the log must still get this frame's record
                    errors.append(f"video: {type(exc).__name__}: {exc}")
            if self.link is not None and result.grid is not None:
                self._last_grid = result.grid
                with timer(result, "outputs.link"):
                    try:
                        action = None if result.decision is None else result.decision.action
                        self.link.send(result.grid, result.frame.index, action)
                    except Exception as exc:  # the log must still get this frame's record
                        errors.append(f"grid link: {type(exc).__name__}: {exc}")
            if errors:
                result.errors.extend(StageError(self.name, "OutputError", e) for e in errors)
            if self.jsonl is not None:
                with timer(result, "outputs.jsonl"):
                    self.jsonl.write(self.frame_record(result))

    # ------------------------------------------------------------------ used by the run loop

    def write_event(self, kind: str, **fields: Any) -> dict[str, Any]:
        """Log a non-frame record (``fail_safe``, ``recovered``, ``source_gap``, ``summary``, ...)."""
        record = self._base(kind)
        record.update(fields)
        with self._lock:
            if self.jsonl is not None:
                self.jsonl.write(record)
        return record

    def send_safe_stop(self, decision: Decision, counter: int) -> None:
        """Tell the grid link to stop: every cell blocked, action STOP (used when perception is lost)."""
        with self._lock:
            if self.link is not None:
                try:
                    self.link.send(_all_blocked_like(self._last_grid, *self.grid_shape), counter, decision.action)
                except Exception:
                    pass

    def close(self) -> None:
        """Finalise the video and close the log, link and window (idempotent)."""
        with self._lock:
            if self._video_worker is not None:
                worker, self._video_worker, self.video = self._video_worker, None, None
                worker.close()
                leftover = worker.take_errors()
                if leftover and self.jsonl is not None:
                    self.jsonl.write({**self._base("output_error"), "errors": leftover})
            for sink in (self.video, self.jsonl, self.link, self.window):
                if sink is not None:
                    try:
                        sink.close()
                    except Exception:
                        pass
            self.video = self.jsonl = self.link = self.window = None


def check_config(config: Any) -> None:
    """Check every configured output can be written, without opening sinks (raises :class:`OutputError`)."""
    out = config.output
    if out.video:
        check_writable(out.video, "video")
    if out.jsonl:
        check_writable(out.jsonl, "JSONL")
    if out.udp:
        parse_host_port(out.udp)
    if out.udp and out.serial:
        raise OutputError("choose one grid link: output.udp or output.serial, not both")
    bridges = getattr(config, "bridges", None)
    if bridges is not None and bridges.requested:  # MCAP / Foxglove / MAVLink / ROS 2 node targets and extras
        from ..bridges.stage import check_config as check_bridges

        check_bridges(config)


def build(config: Any) -> OutputsStage | None:
    """The outputs stage for ``config.output`` (``None`` when nothing is to be written or shown)."""
    out = config.output
    if not (out.video or out.jsonl or out.udp or out.serial or out.show):
        return None
    if out.udp and out.serial:
        raise OutputError("choose one grid link: output.udp or output.serial, not both")
    sinks: list[Any] = []
    try:
        video = VideoSink(out.video, out.video_fps, out.video_codec) if out.video else None
        sinks.append(video)
        jsonl = JsonlSink(out.jsonl) if out.jsonl else None
        sinks.append(jsonl)
        link: UdpSink | None = None
        if out.udp:
            link = UdpSink(out.udp)
        elif out.serial:
            link = SerialSink(out.serial, out.baudrate)
        window = None
        if out.show:
            if has_display():
                window = WindowSink()
            else:
                print("clearway: --show ignored: no display", file=sys.stderr)
    except Exception:
        for s in sinks:
            if s is not None:
                s.close()
        raise
    return OutputsStage(video=video, jsonl=jsonl, link=link, window=window, inset=out.inset,
                        video_thread=out.video_thread,
                        grid_shape=(config.grid.rows, config.grid.cols))


def record_schema() -> dict[str, Any]:
    """The JSON Schema of the JSONL records (``clearway/io/schema/frame_record.schema.json``)."""
    from importlib import resources

    text = resources.files("clearway.io").joinpath("schema/frame_record.schema.json").read_text(encoding="utf-8")
    return json.loads(text)
