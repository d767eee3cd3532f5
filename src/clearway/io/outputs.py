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

Fail-safe rules (docs/reliability.md):

* **every frame sends a link message**, and it is an all-blocked ``STOP`` with the
  ``FAIL_SAFE`` flag whenever the frame has an error, no grid or a safe-stop decision (the
  first such frame logs a ``fail_safe`` record with its ``cause``, the next good one
  ``recovered``); the link is written first, before the video and the log;
* ``close`` sends a final all-blocked ``STOP`` with the ``FINAL`` flag (once), whatever
  ended the run;
* a failing output (a full disk, an unwritable file, an encoder error) is recorded (an
  error on that frame, which therefore sends ``STOP``, an ``output_error`` record, the
  ``disabled`` list) and disabled; the other outputs, the link and the watchdog go on. A
  link send error is recorded and retried on the next message (a receiver that hears
  nothing stops), except a closed socket, which disables the link;
* output files (video, JSONL) and the link target (UDP ``host:port``, serial device) are
  locked for the run (``fcntl.flock``): a second run on the same path is refused with
  :class:`~clearway.errors.OutputError` instead of interleaving.
"""

from __future__ import annotations

import errno
import json
import os
import queue
import re
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..config import GridConfig, OutputConfig, field_default
from ..errors import OutputError, require
from ..serialise import json_default, jsonable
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


def _flock(fd: int, what: str, path: object) -> None:
    """Take an exclusive, non-blocking advisory lock on ``fd`` (released when it is closed)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no advisory locks, nothing is refused
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.ENOLCK, errno.ENOSYS, errno.EOPNOTSUPP, errno.EINVAL):
            # a file system without locks (some FUSE mounts): write unlocked, say so
            print(f"clearway: cannot lock {what} output {path} ({exc.strerror}): another run could write it too",
                  file=sys.stderr)
            return
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise OutputError(f"{what} output {path} is in use by another clearway run (locked); "
                              "choose another path or target, or stop the other run") from None
        raise OutputError(f"cannot lock {what} output {path}: {exc.strerror or exc}") from None


def lock_path(path: str | os.PathLike[str], what: str) -> int:
    """Open ``path`` (created, not truncated) and lock it for this run; returns the descriptor."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    except OSError as exc:
        raise OutputError(f"cannot write {what} output {path}: {exc.strerror or exc}") from None
    _flock(fd, what, path)
    return fd


def lock_target(target: str, what: str) -> int:
    """Lock a link target that is not a file (``host:port``) through a lock file in the temp folder."""
    name = re.sub(r"[^A-Za-z0-9._-]", "_", target)
    path = Path(tempfile.gettempdir()) / f"clearway-{what.lower().replace(' ', '-')}-{name}.lock"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    except OSError as exc:
        raise OutputError(f"cannot create the lock file {path} for {what} {target}: {exc.strerror or exc}") from None
    _flock(fd, what, target)
    return fd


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


# --------------------------------------------------------------------------- sinks


class JsonlSink:
    """Append JSON records, one per line, flushed per line."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = check_writable(path, "JSONL")
        fd = lock_path(self.path, "JSONL")  # locked before it is truncated: a second run cannot clobber it
        os.ftruncate(fd, 0)
        self._fh = os.fdopen(fd, "w", encoding="utf-8")  # closed in close(); the lock goes with it

    def write(self, record: dict[str, Any]) -> None:
        """Write one record as one line and flush. NaN/inf become ``null``, unknown objects their ``str``."""
        if self._fh is None:
            raise OutputError(f"JSONL output {self.path} is closed")
        try:
            line = json.dumps(record, default=json_default, allow_nan=False, separators=(",", ":"))
        except (ValueError, TypeError):  # a stage put NaN or an odd object into extras: keep the record
            line = json.dumps(jsonable(record), allow_nan=False, separators=(",", ":"))
        self._fh.write(line + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            fh, self._fh = self._fh, None
            try:
                fh.close()
            except OSError:  # a full disk: the unflushed tail is lost, the descriptor is released anyway
                pass


class VideoSink:
    """MP4 (or any FourCC) writer; opened on the first frame, frames of another size are resized to it."""

    def __init__(self, path: str | os.PathLike[str], fps: float | None = None, codec: str = "mp4v"):
        self.path = check_writable(path, "video")
        self._lock_fd = lock_path(self.path, "video")  # held until close()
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
        if self._lock_fd >= 0:
            os.close(self._lock_fd)
            self._lock_fd = -1


class VideoWorker:
    """Annotates and encodes the video on its own thread, in frame order.

    The queue is bounded and :meth:`submit` blocks when it is full, so no frame is ever dropped
    from the video; the frame loop only pays for the hand-over. An error while drawing or
    encoding a frame is reported (naming that frame) on the next frame's record and at close.
    """

    def __init__(self, video: VideoSink, inset: str = field_default(OutputConfig, "inset"), depth: int = 8):
        self.video, self.inset = video, inset
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._errors: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name="clearway-video", daemon=True)
        self._thread.start()

    def submit(self, result: FrameResult, fps: float | None, timeout: float = 2.0) -> None:
        """Queue a frame; an encoder stuck for ``timeout`` s (a hung disk) raises :class:`OutputError`."""
        try:
            self._queue.put((result, fps), timeout=timeout)
        except queue.Full:
            raise OutputError(f"video encoder stalled for {timeout:.1f} s (disk hung or full?)") from None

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

    def close(self, timeout: float = 30.0) -> None:
        """Write what is queued, then finalise the file (gives up on a stuck encoder after ``timeout``)."""
        try:
            self._queue.put(None, timeout=timeout)
        except queue.Full:
            return
        self._thread.join(timeout)
        if not self._thread.is_alive():
            self.video.close()


class UdpSink:
    """Send each grid message (:class:`clearway.grid.wire.LinkEncoder`) as one datagram.

    Args:
        target: ``host:port``.
        encode: ``encode(grid, frame, action, flags) -> bytes``; default a :class:`LinkEncoder`
            (random stream id, counter on every message, ``key`` for the MAC).
        key: shared link key (hex text or bytes, >= 16 bytes), ``None`` = no MAC.
        stream_id: fixed stream id (default random per run).
    """

    what = "UDP link"

    def __init__(self, target: str, encode: Any = None, key: str | bytes | None = None,
                 stream_id: int | None = None):
        self.host, self.port = parse_host_port(target)
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise OutputError(f"UDP target '{target}': cannot resolve host ({exc})") from None
        self._addr = info[4]
        self._lock_fd = lock_target(f"{self._addr[0]}:{self._addr[1]}", self.what)
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self._init_encoder(encode, key, stream_id)

    def _init_encoder(self, encode: Any, key: str | bytes | None, stream_id: int | None) -> None:
        from ..errors import InputError
        from ..grid.wire import LinkEncoder

        self.encoder: LinkEncoder | None = None
        if encode is None:
            try:
                self.encoder = LinkEncoder(key, stream_id)
            except InputError as exc:
                self.close()
                raise OutputError(f"{self.what}: {exc}") from None
            encode = self.encoder.encode
        self._encode = encode
        self.sent = 0

    @property
    def stream_id(self) -> int | None:
        return None if self.encoder is None else self.encoder.stream_id

    def send(self, grid: ObstacleGrid, frame: int, action: Action | None, flags: int = 0) -> None:
        self.send_bytes(self._encode(grid, frame, action, flags))

    def send_bytes(self, payload: bytes) -> None:
        self._sock.sendto(payload, self._addr)
        self.sent += 1

    def close(self) -> None:
        sock = getattr(self, "_sock", None)
        if sock is not None:
            sock.close()
        if getattr(self, "_lock_fd", -1) >= 0:
            os.close(self._lock_fd)
            self._lock_fd = -1


class SerialSink(UdpSink):
    """Write each grid message to a serial port (pyserial; the port is opened exclusively)."""

    what = "serial link"

    def __init__(self, device: str, baudrate: int = field_default(OutputConfig, "baudrate"), encode: Any = None,
                 key: str | bytes | None = None, stream_id: int | None = None):
        serial = require("serial", "serial", "the serial grid output")
        self._lock_fd = lock_target(device, self.what)
        try:
            self._port = serial.Serial(device, baudrate=baudrate, timeout=0, write_timeout=0.5, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            os.close(self._lock_fd)
            self._lock_fd = -1
            raise OutputError(f"cannot open serial port {device}: {exc}") from None
        self._init_encoder(encode, key, stream_id)

    def send_bytes(self, payload: bytes) -> None:
        self._port.write(payload)
        self.sent += 1

    def close(self) -> None:
        port = getattr(self, "_port", None)
        if port is not None:
            port.close()
        if getattr(self, "_lock_fd", -1) >= 0:
            os.close(self._lock_fd)
            self._lock_fd = -1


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


#: decision rules that are safe stops (``Decision.safe_stop`` from the pipeline and the run loop's
#: watchdog); a new safe-stop rule must be added here (or set ``Decision.fail_safe``)
SAFE_STOP_RULES = frozenset({"fail_safe", "perception_lost", "no_decision", "camera_blocked"})


def is_safe_stop(result: FrameResult) -> bool:
    """Whether the link must send this frame as an all-blocked fail-safe STOP: the frame has an
    error, no grid, or a safe-stop decision. (A grid without a decision, from a pipeline without
    reasoning, goes out as it is with decision code 0: the receiver decides from the cells; a
    pipeline with reasoning that made no decision already has the safe stop.)"""
    d = result.decision
    return bool(result.errors) or result.grid is None or (
        d is not None and (d.rule in SAFE_STOP_RULES or bool(getattr(d, "fail_safe", False))))


def _oserror_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


class OutputsStage:
    """Writes every configured output for each frame (pipeline group ``outputs``); see the module doc."""

    name = "outputs"

    def __init__(self, *, video: VideoSink | None = None, jsonl: JsonlSink | None = None,
                 link: UdpSink | None = None, window: WindowSink | None = None,
                 inset: str = field_default(OutputConfig, "inset"), grid_shape: tuple[int, int] | None = None,
                 video_thread: bool = field_default(OutputConfig, "video_thread")):
        self.video, self.jsonl, self.link, self.window = video, jsonl, link, window
        # the video is drawn and encoded off the frame loop unless a live window needs the same image
        self._video_worker = (VideoWorker(video, inset) if video is not None and video_thread
                              and (window is None or not window.enabled) else None)
        self.inset = inset
        # the all-blocked fail-safe grid's shape before any grid was seen (None: the config's default size)
        self.grid_shape = grid_shape or (field_default(GridConfig, "rows"), field_default(GridConfig, "cols"))
        self.metadata: dict[str, Any] = {"run_id": f"{int(time.time() * 1e3):x}-{os.getpid()}", "source": ""}
        self.fps: float | None = None
        self.frames = 0
        self.disabled: list[str] = []  # "jsonl: OSError: ..." for each output switched off
        self.link_errors = 0
        self.link_error: str | None = None  # the first link error
        self._last_link_error = ""
        self.final_sent = False
        self._safe_since: tuple[int, float] | None = None  # frame and time the link went to fail-safe frames
        self._last_t: float | None = None
        self._last_grid: ObstacleGrid | None = None
        self._last_frame = 0
        self._lock = threading.RLock()  # frame records and events (the log)
        self._link_lock = threading.Lock()  # the link only: a stuck log never holds up a STOP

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

    # ------------------------------------------------------------------ the link

    def _send(self, grid: ObstacleGrid, frame: int, action: Action | None, flags: int) -> bool:
        """Send one link message; never raises. A closed socket disables the link."""
        with self._link_lock:
            link = self.link
            if link is None:
                return False
            try:
                link.send(grid, frame, action, flags)
                return True
            except Exception as exc:
                self.link_errors += 1
                self._last_link_error = _oserror_text(exc)
                if self.link_error is None:
                    self.link_error = self._last_link_error
                if isinstance(exc, OSError) and exc.errno in (errno.EBADF, errno.ENOTSOCK):
                    self.link = None
                    self.disabled.append(f"link: {_oserror_text(exc)}")
                    try:
                        link.close()
                    except Exception:
                        pass
                return False

    def send_frame(self, result: FrameResult) -> bool:
        """The link message of one frame (see :func:`is_safe_stop`); returns whether it went out."""
        from ..grid.wire import FLAG_FAIL_SAFE

        index = result.frame.index
        self._last_frame = index
        if is_safe_stop(result):
            grid = _all_blocked_like(result.grid, *self.grid_shape)
            return self._send(grid, index, Action.STOP, FLAG_FAIL_SAFE)
        self._last_grid = result.grid
        return self._send(result.grid, index, None if result.decision is None else result.decision.action, 0)

    def _link_state(self, result: FrameResult) -> None:
        """Log the link's switch to fail-safe frames (``fail_safe``, with its cause) and back (``recovered``)."""
        if self.link is None:
            return
        if is_safe_stop(result):
            if self._safe_since is None:
                self._safe_since = (result.frame.index, time.monotonic())
                d = result.decision
                cause = ("frame_error" if result.errors else "no_grid" if result.grid is None
                         else f"safe_stop:{d.rule if d is not None else ''}")
                decision = d if d is not None and d.action is Action.STOP else Decision.safe_stop(cause)
                self._write_log({**self._base("fail_safe"), "decision": decision.to_dict(), "stale_s": 0.0,
                                 "last_frame": result.frame.index, "cause": cause,
                                 "errors": [f"{e.stage}: {e.error_type}: {e.message}" for e in result.errors]})
        elif self._safe_since is not None:
            _, since = self._safe_since
            self._safe_since = None
            self._write_log({**self._base("recovered"), "frame": result.frame.index,
                             "lost_s": round(time.monotonic() - since, 3)})

    def send_safe_stop(self, decision: Decision | None = None, counter: int | None = None) -> bool:
        """An all-blocked fail-safe STOP (watchdog, a failed output); ``counter`` = frame index it refers to."""
        from ..grid.wire import FLAG_FAIL_SAFE

        frame = self._last_frame if counter is None else counter
        return self._send(_all_blocked_like(self._last_grid, *self.grid_shape), frame, Action.STOP, FLAG_FAIL_SAFE)

    def send_final_stop(self) -> bool:
        """The last message of the stream: all-blocked STOP with ``FINAL`` (sent once; never raises)."""
        from ..grid.wire import FLAG_FAIL_SAFE, FLAG_FINAL

        if self.final_sent:
            return False
        self.final_sent = True
        grid = _all_blocked_like(self._last_grid, *self.grid_shape)
        return self._send(grid, self._last_frame, Action.STOP, FLAG_FAIL_SAFE | FLAG_FINAL)

    # ------------------------------------------------------------------ failing outputs

    def _disable(self, what: str, exc: BaseException) -> str:
        """Switch an output off after an error; returns the error text recorded for the frame."""
        text = f"{what}: {_oserror_text(exc)}"
        self.disabled.append(text)
        if what == "jsonl" and self.jsonl is not None:
            sink, self.jsonl = self.jsonl, None
            try:
                sink.close()
            except Exception:
                pass
        elif what == "video":
            worker, self._video_worker = self._video_worker, None
            if worker is not None:
                threading.Thread(target=worker.close, args=(5.0,), daemon=True,
                                 name="clearway-video-close").start()
            self.video = None
        try:
            print(f"clearway: {text}; this output is disabled, guidance goes on", file=sys.stderr)
        except Exception:  # stderr itself may be broken (a full disk behind a redirect)
            pass
        return text

    def _write_log(self, record: dict[str, Any]) -> str | None:
        """Write one log record; on failure disable the log and return the error text."""
        if self.jsonl is None:
            return None
        try:
            self.jsonl.write(record)
        except Exception as exc:
            return self._disable("jsonl", exc)
        return None

    # ------------------------------------------------------------------ per frame

    def __call__(self, result: FrameResult) -> None:
        from ..pipeline import timer

        link_errors = self.link_errors
        with timer(result, "outputs.link"):  # first: the controller hears about this frame before anything
            self.send_frame(result)
        with self._lock:
            self._tick()
            self.frames += 1
            errors: list[str] = []
            if self.link_errors > link_errors:  # recorded on the frame; the link is retried on the next one
                result.errors.append(StageError(self.name, "OutputError", f"grid link: {self._last_link_error}"))
            if self._video_worker is not None:
                with timer(result, "outputs.video"):
                    try:
                        self._video_worker.submit(result, self.fps)
                        errors.extend(self._video_worker.take_errors())
                    except Exception as exc:
                        errors.append(self._disable("video", exc))
                if errors and self._video_worker is not None:
                    self._disable("video", OutputError(errors[0]))
            elif self.video is not None or (self.window is not None and self.window.enabled):
                from .annotate import annotate

                try:
                    with timer(result, "outputs.annotate"):
                        image = annotate(result, self.fps, self.inset)
                    with timer(result, "outputs.video"):
                        if self.video is not None:
                            try:
                                self.video.write(image)
                            except Exception as exc:
                                errors.append(self._disable("video", exc))
                        if self.window is not None:
                            self.window.show(image)
                except Exception as exc:  # the log must still get this frame's record
                    errors.append(f"video: {type(exc).__name__}: {exc}")
            if errors:
                result.errors.extend(StageError(self.name, "OutputError", e) for e in errors)
            self._link_state(result)
            if self.jsonl is not None:
                with timer(result, "outputs.jsonl"):
                    failed = self._write_log(self.frame_record(result))
                if failed:
                    result.errors.append(StageError(self.name, "OutputError", failed))
                    errors.append(failed)
        if errors:  # a failed output is a fault on this frame: the controller gets a STOP for it
            self.send_safe_stop()

    # ------------------------------------------------------------------ used by the run loop

    def write_event(self, kind: str, **fields: Any) -> dict[str, Any]:
        """Log a non-frame record (``fail_safe``, ``recovered``, ``source_gap``, ``summary``, ...); never raises."""
        record = self._base(kind)
        record.update(fields)
        with self._lock:
            self._write_log(record)
        return record

    def close(self) -> None:
        """Send the final STOP, finalise the video, close the log, link and window (idempotent)."""
        self.send_final_stop()
        with self._lock:
            if self._video_worker is not None:
                worker, self._video_worker, self.video = self._video_worker, None, None
                worker.close()
                leftover = worker.take_errors()
                if leftover:
                    self._write_log({**self._base("output_error"), "errors": leftover})
            if self.disabled:
                self._write_log({**self._base("output_error"), "errors": list(self.disabled)})
            for sink in (self.video, self.jsonl, self.window):
                if sink is not None:
                    try:
                        sink.close()
                    except Exception:
                        pass
            self.video = self.jsonl = self.window = None
        with self._link_lock:
            link, self.link = self.link, None
        if link is not None:
            try:
                link.close()
            except Exception:
                pass


def check_config(config: Any) -> None:
    """Check every configured output can be written, without opening sinks (raises :class:`OutputError`).

    The bridges (MCAP, Foxglove, MAVLink, ROS 2) are checked by :func:`clearway.bridges.stage.check_config`."""
    out = config.output
    if out.video:
        check_writable(out.video, "video")
    if out.jsonl:
        check_writable(out.jsonl, "JSONL")
    if out.udp:
        parse_host_port(out.udp)
    if out.udp and out.serial:
        raise OutputError("choose one grid link: output.udp or output.serial, not both")
    if out.udp or out.serial:
        link_key(out)


def link_key(out: Any) -> bytes | None:
    """The link MAC key: ``output.link_key_file`` (hex text in a file), else ``$CLEARWAY_LINK_KEY``; else none."""
    from ..errors import InputError
    from ..grid.wire import parse_key

    text, where = None, ""
    if out.link_key_file:
        path = Path(out.link_key_file).expanduser()
        try:
            text, where = path.read_text(encoding="ascii").strip(), f"output.link_key_file ({path})"
        except (OSError, UnicodeDecodeError) as exc:
            raise OutputError(f"cannot read output.link_key_file {path}: {getattr(exc, 'strerror', None) or exc}") \
                from None
    elif os.environ.get("CLEARWAY_LINK_KEY"):
        text, where = os.environ["CLEARWAY_LINK_KEY"], "$CLEARWAY_LINK_KEY"
    if text is None:
        return None
    try:
        return parse_key(text)
    except InputError as exc:
        raise OutputError(f"{where}: {exc}") from None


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
        key = link_key(out)
        if out.udp:
            link = UdpSink(out.udp, key=key, stream_id=out.link_stream_id)
        elif out.serial:
            link = SerialSink(out.serial, out.baudrate, key=key, stream_id=out.link_stream_id)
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
