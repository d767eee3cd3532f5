"""The bridges' worker process: ROS 2 messages, CDR, the MCAP file and the Foxglove server, off the frame process.

The pure-Python CDR encoding (``mcap-ros2-support``), the MCAP writer and the message building hold
the GIL; in the frame process they took it from the pipeline on every recorded frame. Here they run in
a child process (``python -m clearway.bridges.process``; not ``multiprocessing``, so a user's script is
never re-imported in the child), fed through a pipe:

* **Frame process** (``clearway-bridges`` thread, :class:`BridgeProcess`): JPEG-encodes the image
  (OpenCV releases the GIL), strips the frame to what the messages need (:func:`slim_payload`: no image,
  no dense maps) and sends it. The pipe (64 KiB) holds about one frame: a slow child blocks the thread,
  whose own bounded queue then waits (MCAP) or drops the oldest frame, counted (live only).
* **Child** (:func:`serve`): opens the MCAP recorder and the Foxglove server itself, builds and
  CDR-encodes the messages, publishes them, and reports ``wanted`` (a Foxglove client is subscribed)
  and its counters back every 0.1 s.

Exits: the frame process closes its end of the pipe (:meth:`BridgeProcess.close`: normal end,
exception, Ctrl-C); the child handles what is in the pipe, closes the file (index written) and exits.
If the frame process dies (even ``SIGKILL``) the child reads end-of-file and does the same: it never
outlives the run. The child runs in its own session and ignores ``SIGINT``, so a Ctrl-C reaches only
the frame process, which then closes the child in order; a child that does not finish within the
close timeout is killed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MissingExtraError, OutputError
from ..types import Frame, FrameResult

STATUS_EVERY_S = 0.1
"""How often the child reports ``wanted`` and its counters."""
MEDIANS_EVERY_S = 1.0
"""How often those counters' per-frame medians are recomputed."""


@dataclass(frozen=True)
class ProcessSpec:
    """What the child opens. ``mcap``/``foxglove`` are the constructor keywords of the recorder/server
    (``None``: that bridge is off); the rest are the message options of :func:`~.encoded.encode_frame`."""

    mcap: dict[str, Any] | None
    foxglove: dict[str, Any] | None
    frame_id: str
    grid_frame_id: str
    grid_shape: tuple[int, int]
    nice: int = 0
    """Niceness the child adds to its own (``bridges.nice``), so that it yields the cores to the frame loop."""


@dataclass
class Payload:
    """One frame for the child: the stripped result, its stamp (Unix ns), the camera and the JPEG (or ``None``)."""

    result: FrameResult
    stamp_ns: int
    camera: Any
    jpeg: bytes | None


_TINY = np.zeros((2, 2), np.uint8)


def slim_result(result: FrameResult) -> FrameResult:
    """The fields the messages read (index, detections, grid, decision, warnings, errors); no image or dense map."""
    f = result.frame
    return FrameResult(frame=Frame(_TINY, f.index, f.timestamp), detections=result.detections, grid=result.grid,
                       decision=result.decision, warnings=list(result.warnings), errors=list(result.errors))


# --------------------------------------------------------------------------- child


@dataclass
class _ChildStats:
    frames: int = 0
    errors: int = 0
    last_error: str = ""
    sinks: dict[str, dict[str, Any]] = field(default_factory=dict)
    encode_ms: list[float] = field(default_factory=list)
    encode_cpu_ms: list[float] = field(default_factory=list)

    def snapshot(self, sinks: list[Any], sink_errors: dict[str, int], last: dict[str, str],
                 medians: dict[str, float | None]) -> dict[str, Any]:
        return {"frames": self.frames, "errors": self.errors, "last_error": self.last_error, **medians,
                "sinks": {s.name: {**s.stats(), "errors": sink_errors[s.name], "last_error": last.get(s.name, "")}
                          for s in sinks},
                "pid": os.getpid()}

    def medians(self) -> dict[str, float | None]:
        import statistics

        def med(v: list[float]) -> float | None:
            return round(float(statistics.median(v[-2000:])), 3) if v else None

        return {"encode_ms_median": med(self.encode_ms), "encode_cpu_ms_median": med(self.encode_cpu_ms)}


def _open_sinks(spec: ProcessSpec) -> list[Any]:
    sinks: list[Any] = []
    try:
        if spec.mcap is not None:
            from .mcap_recorder import McapRecorder

            sinks.append(McapRecorder(**spec.mcap))
        if spec.foxglove is not None:
            from .foxglove_live import FoxgloveBridge

            sinks.append(FoxgloveBridge(**spec.foxglove))
    except BaseException:
        for s in sinks:
            s.close()
        raise
    return sinks


def serve(rx: Connection, tx: Connection) -> None:
    """The child's loop: read :class:`Payload` items until end-of-file, publish each, report, close."""
    from . import cdr
    from .encoded import EncodedFrame
    from .ros_messages import frame_messages
    from .ros_schemas import TOPIC_BY_KEY, TOPICS
    from .worker import lower_priority

    spec: ProcessSpec = rx.recv()
    lower_priority(spec.nice)  # before the sinks start their threads, which inherit it: the child observes
    try:
        sinks = _open_sinks(spec)
        for topic in TOPICS:
            cdr.encoder(topic.datatype)
    except Exception as exc:
        tx.send(("error", type(exc).__name__, str(exc)))
        return
    fox = next((s for s in sinks if s.name == "foxglove"), None)
    tx.send(("ready", {"pid": os.getpid(), "foxglove": None if fox is None else {"host": fox.host, "port": fox.port}}))
    stats, sink_errors, last = _ChildStats(), {s.name: 0 for s in sinks}, {}
    next_status = next_medians = 0.0
    medians = stats.medians()
    try:
        while True:
            now = time.monotonic()
            if now >= next_status:
                if now >= next_medians:  # sorting 2000 timings: once a second, not with every status
                    medians, next_medians = stats.medians(), now + MEDIANS_EVERY_S
                try:
                    tx.send(("status", fox is not None and fox.wanted(),
                             stats.snapshot(sinks, sink_errors, last, medians)))
                except OSError:  # the frame process died: close what we have
                    break
                next_status = now + STATUS_EVERY_S
            if not rx.poll(STATUS_EVERY_S):
                continue
            try:
                item: Payload = rx.recv()
            except EOFError:  # the frame process closed the pipe, or died
                break
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                msgs = frame_messages(item.result, item.stamp_ns, frame_id=spec.frame_id,
                                      grid_frame_id=spec.grid_frame_id, camera=item.camera, jpeg=item.jpeg,
                                      grid_shape=spec.grid_shape)
                topics = [(TOPIC_BY_KEY[k], m) for k, m in msgs.items()]
                frame = EncodedFrame(item.result.frame.index, item.stamp_ns,
                                     [(t, cdr.encode(t.datatype, m)) for t, m in topics])
            except Exception as exc:  # counted; the child goes on
                stats.errors += 1
                stats.last_error = f"{type(exc).__name__}: {exc}"
                continue
            for sink in sinks:
                try:
                    sink.publish(frame)
                except Exception as exc:  # one bridge failing must not stop the others
                    sink_errors[sink.name] += 1
                    last[sink.name] = f"{type(exc).__name__}: {exc}"
            stats.frames += 1
            stats.encode_ms.append((time.perf_counter() - t0) * 1e3)
            stats.encode_cpu_ms.append((time.thread_time() - c0) * 1e3)
            if len(stats.encode_ms) > 4000:
                del stats.encode_ms[:2000], stats.encode_cpu_ms[:2000]
    finally:
        for sink in sinks:
            try:
                sink.close()
            except Exception as exc:
                sink_errors[sink.name] += 1
                last[sink.name] = f"closing: {type(exc).__name__}: {exc}"
        try:
            tx.send(("done", stats.snapshot(sinks, sink_errors, last, stats.medians())))
        except OSError:
            pass  # the frame process is gone: nobody to tell


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the frame process's to handle: it closes us in order
    rx, tx = Connection(int(argv[0]), writable=False), Connection(int(argv[1]), readable=False)
    try:
        serve(rx, tx)
    finally:
        rx.close()
        tx.close()
    return 0


# --------------------------------------------------------------------------- frame process side

_ERRORS: dict[str, type[Exception]] = {"MissingExtraError": MissingExtraError}


class BridgeProcess:
    """Start the child for ``spec``, wait until its bridges are open, then :meth:`send` frames to it.

    Raises :class:`~clearway.errors.OutputError` (or ``MissingExtraError``) when the child cannot open a
    bridge (a port in use, an unwritable file) or does not start within ``start_timeout_s``.
    """

    def __init__(self, spec: ProcessSpec, *, start_timeout_s: float = 60.0):
        child_rx, tx = os.pipe()
        rx, child_tx = os.pipe()
        # the child imports the very clearway this process runs (a source checkout, a test's sys.path)
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "clearway.bridges.process", str(child_rx), str(child_tx)],
                pass_fds=(child_rx, child_tx), stdin=subprocess.DEVNULL, start_new_session=True, env=env)
        except OSError as exc:
            for fd in (child_rx, tx, rx, child_tx):
                os.close(fd)
            raise OutputError(f"cannot start the bridges process: {exc}") from None
        os.close(child_rx)
        os.close(child_tx)
        self._tx, self._rx = Connection(tx, readable=False), Connection(rx, writable=False)
        self._lock = threading.Lock()
        self.wanted_now = False
        self.status: dict[str, Any] = {}
        self.final: dict[str, Any] | None = None
        self._closed = False
        try:
            self._tx.send(spec)
            if not self._rx.poll(start_timeout_s):
                raise OutputError(f"the bridges process did not start within {start_timeout_s:.0f} s")
            reply = self._rx.recv()
        except (EOFError, OSError) as exc:
            self._abort()
            raise OutputError(f"the bridges process exited at start (exit code {self._proc.returncode}, "
                              f"{type(exc).__name__}; its error is above)") from None
        except BaseException:
            self._abort()
            raise
        if reply[0] == "error":
            self._abort()
            raise _ERRORS.get(reply[1], OutputError)(reply[2])
        self.pid: int = reply[1]["pid"]
        self.foxglove: dict[str, Any] | None = reply[1]["foxglove"]
        self._reader = threading.Thread(target=self._read, name="clearway-bridges-status", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                msg = self._rx.recv()
            except (EOFError, OSError):  # the child has exited: no Foxglove client can be subscribed any more
                self.wanted_now = False
                return
            if msg[0] == "status":
                self.wanted_now, self.status = bool(msg[1]), msg[2]
            elif msg[0] == "done":
                self.status = self.final = msg[1]
                self.wanted_now = False

    def alive(self) -> bool:
        return self._proc.poll() is None

    def send(self, payload: Payload) -> None:
        """Hand one frame over; blocks while the child is busy (about one frame in the pipe).

        Raises :class:`~clearway.errors.OutputError` when the child has exited."""
        if self._closed:
            raise OutputError("the bridges process is closed")
        try:
            with self._lock:
                self._tx.send(payload)
        except OSError as exc:  # BrokenPipeError: the child died
            raise OutputError(f"the bridges process has exited (code {self._proc.poll()}): {exc}") from None

    def close(self, timeout: float = 30.0) -> dict[str, Any]:
        """End of input for the child; wait up to ``timeout`` s for it to close its bridges, else kill it.

        Returns the child's final counters (its last status if it had to be killed). Idempotent."""
        if not self._closed:
            self._closed = True
            try:
                self._tx.close()  # never blocks: the child reads what is in the pipe, then end-of-file
            except OSError:
                pass
            try:
                self._proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self._kill()
            self._reader.join(2.0)
            self._rx.close()
        return self.final if self.final is not None else {**self.status, "killed": True}

    def _kill(self) -> None:
        self._closed = True
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()

    def _abort(self) -> None:
        self._kill()
        for conn in (self._tx, self._rx):
            try:
                conn.close()
            except OSError:
                pass


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
