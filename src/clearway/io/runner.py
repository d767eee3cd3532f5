"""The run loop behind ``clearway run``: source -> :class:`~clearway.pipeline.Pipeline` -> outputs.

Fail-safe behaviour:

* a stage that raises on one frame gives that frame an error record (the pipeline
  catches it) and the loop goes on;
* a **watchdog** thread switches guidance to :meth:`Decision.safe_stop` (rule
  ``"perception_lost"``) when the newest frame in the pipeline is older than
  ``pipeline.stale_after_s`` seconds (source stall, model hang): its capture time for live
  sources, the time it entered the pipeline for files. So a stall is caught
  ``stale_after_s`` after the last frame was captured, not one frame later when the frame
  in flight comes out. It first sends an all-blocked STOP grid message
  (``FAIL_SAFE`` flag) on the UDP/serial link and repeats it every
  ``min(stale_after_s, REPEAT_S)`` seconds while stale (each repeat with a new message
  counter), then logs a ``fail_safe`` record, hands the safe stop to the pipeline's
  ``speech`` stage, and logs ``recovered`` when results are fresh again. Nothing it
  calls can end it: an error while logging or speaking (a full disk) is swallowed and the
  STOP repeats go on;
  For live sources a frame older than ``stale_after_s`` when its result is ready
  also gets the safe stop as its decision;
* a source that raises, or a file that ends before its frame count (truncated),
  gives a ``source_error`` record and the run ends cleanly;
* SIGINT / SIGTERM stop the loop after the current frame; the video is finalised,
  the log gets its ``summary`` record and is closed. A second Ctrl-C aborts;
* on **every** exit of :meth:`Runner.run` (the end, ``max_frames``, a signal, a source
  error, an exception) the link gets a final all-blocked STOP with the ``FINAL`` flag
  before anything else is written, so a controller never keeps the last FORWARD.
"""

from __future__ import annotations

import collections
import dataclasses
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..config import PipelineConfig, field_default
from ..types import Decision, FrameResult
from .outputs import OutputsStage
from .sources import Source

#: the watchdog repeats its STOP at least this often (seconds) so that a receiver with a
#: 0.5 s link timeout always holds a fresh STOP during an outage
REPEAT_S = 0.2


@dataclass
class RunSummary:
    """What a run did. Times in seconds, stage timings are medians in milliseconds."""

    frames: int = 0
    failed: int = 0
    dropped: int = 0
    skipped: int = 0
    source_errors: int = 0
    fail_safe_events: int = 0
    wall_s: float = 0.0
    fps: float = 0.0
    stage_ms: dict[str, float] = field(default_factory=dict)
    decisions: dict[str, int] = field(default_factory=dict)
    stopped_by: str = "end"
    source: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def format(self) -> str:
        """A short human-readable summary."""
        lines = [
            f"frames processed {self.frames}, dropped {self.dropped}, skipped {self.skipped}, failed {self.failed}, "
            f"source errors {self.source_errors}, fail-safe events {self.fail_safe_events}",
            f"{self.fps:.1f} FPS over {self.wall_s:.1f} s (stopped: {self.stopped_by})",
        ]
        if self.stage_ms:
            lines.append("median ms: " + ", ".join(f"{k} {v:.1f}" for k, v in self.stage_ms.items()))
        if self.decisions:
            lines.append("decisions: " + ", ".join(f"{k} {v}" for k, v in sorted(self.decisions.items())))
        return "\n".join(lines)


class _Freshness:
    """First outputs-group stage: marks the result fresh for the watchdog (before it is written);
    a live frame that is already older than ``stale_after_s`` gets the safe stop instead."""

    name = "freshness"

    def __init__(self, runner: Runner, live: bool):
        self.runner, self.live = runner, live

    def __call__(self, result: FrameResult) -> None:
        age = time.monotonic() - result.frame.timestamp
        if self.live and age > self.runner.stale_after_s:
            result.decision = Decision.safe_stop(f"perception lost: frame is {age:.2f} s old", rule="perception_lost")
            result.extras["stale_s"] = round(age, 3)
        else:
            self.runner._fresh(result)


class Runner:
    """Run ``pipeline`` over ``source`` with the watchdog; see the module docstring.

    Args:
        source: an opened :class:`Source`.
        pipeline: the pipeline; its :class:`OutputsStage` (if any) receives the event records.
        stale_after_s: the watchdog's limit (``config.pipeline.stale_after_s``).
        max_frames: stop after this many processed frames.
        progress: show a tqdm bar (frames, FPS, ETA for files).
        on_result: called with every :class:`FrameResult`.
        on_fail_safe: called with the safe-stop :class:`Decision` when the watchdog fires.
    """

    def __init__(self, source: Source, pipeline: Any, *,
                 stale_after_s: float = field_default(PipelineConfig, "stale_after_s"), max_frames: int | None = None,
                 progress: bool = False, on_result: Callable[[FrameResult], None] | None = None,
                 on_fail_safe: Callable[[Decision], None] | None = None, handle_signals: bool = True):
        self.source = source
        self.pipeline = pipeline
        self.stale_after_s = stale_after_s
        self.max_frames = max_frames
        self.progress = progress
        self.on_result = on_result
        self.on_fail_safe = on_fail_safe
        self.handle_signals = handle_signals
        self.outputs: OutputsStage | None = next(
            (s for s in pipeline.groups["outputs"] if isinstance(s, OutputsStage)), None)
        self._stop = threading.Event()
        self._stopped_by = "end"
        self._lock = threading.Lock()
        self._last_fresh = time.monotonic()
        self._newest = self._last_fresh  # capture (live) / start (file) time of the newest frame in the pipeline
        self._last_frame = -1
        self._stale_since: float | None = None
        self._fail_safe_events = 0
        self._signals = 0
        self._last_frame_obj: Any = None

    # ------------------------------------------------------------------ events

    def _event(self, kind: str, **fields: Any) -> None:
        if self.outputs is not None:
            try:
                self.outputs.write_event(kind, **fields)
            except Exception:  # write_event does not raise; belt and braces for the watchdog
                pass

    def _on_source_event(self, event: dict[str, Any]) -> None:
        event = dict(event)
        kind = event.pop("kind", "source_event")
        self._event(kind, **event)

    def stop(self, reason: str = "user") -> None:
        """Ask the loop to stop after the current frame (thread- and signal-safe)."""
        self._stopped_by = reason
        self._stop.set()
        interrupt = getattr(self.source, "interrupt", None)
        if callable(interrupt):
            interrupt()  # a live source's wait ends; its reader thread stops

    def _signal(self, signum: int, _frame: Any) -> None:
        self._signals += 1
        if self._signals > 1 and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.stop(f"signal {signal.Signals(signum).name}")

    # ------------------------------------------------------------------ watchdog

    def _watchdog(self) -> None:
        period = min(0.05, self.stale_after_s / 4)
        repeat = min(self.stale_after_s, REPEAT_S)
        next_repeat = 0.0
        while not self._stop.wait(period):
            try:
                next_repeat = self._watch(next_repeat, repeat)
            except Exception:  # the watchdog never dies; the next tick tries again
                next_repeat = 0.0

    def _watch(self, next_repeat: float, repeat: float) -> float:
        now = time.monotonic()
        with self._lock:
            age = now - self._newest
            if age <= self.stale_after_s:
                return next_repeat
            first = self._stale_since is None
            if first:
                self._stale_since = self._last_fresh
                self._fail_safe_events += 1
            elif now < next_repeat:
                return next_repeat
            last_frame = self._last_frame
        decision = Decision.safe_stop(f"perception lost: no fresh frame for {age:.2f} s", rule="perception_lost")
        if self.outputs is not None:  # the link first: nothing below may delay the STOP
            self.outputs.send_safe_stop(decision, max(last_frame, 0))
        if first:
            self._event("fail_safe", decision=decision.to_dict(), stale_s=round(age, 3), last_frame=last_frame)
            self._speak(decision, age)
            if self.on_fail_safe is not None:
                try:
                    self.on_fail_safe(decision)
                except Exception:
                    pass
        return now + repeat

    def _speak(self, decision: Decision, age: float) -> None:
        """Hand the safe stop to the pipeline's speech stage(s), on the clock of the frames they saw."""
        frame = self._last_frame_obj
        speakers = [s for s in self.pipeline.groups["outputs"] if getattr(s, "name", "") == "speech"]
        if frame is None or not speakers:
            return
        ts = time.monotonic() if self.source.live else frame.timestamp + age
        result = FrameResult(frame=dataclasses.replace(frame, timestamp=ts), decision=decision)
        for stage in speakers:
            try:
                stage(result)
            except Exception:
                pass

    def _fresh(self, result: FrameResult) -> None:
        now = time.monotonic()
        self._last_frame_obj = result.frame
        with self._lock:
            stale_since = self._stale_since
            self._stale_since = None
            self._last_fresh = now
            self._last_frame = result.frame.index
        if stale_since is not None:
            self._event("recovered", frame=result.frame.index, lost_s=round(now - stale_since, 3))

    # ------------------------------------------------------------------ loop

    def run(self) -> RunSummary:
        """Process until the source ends, ``max_frames``, a signal or :meth:`stop`; return the summary."""
        from tqdm import tqdm

        src = self.source
        src.on_event = self._on_source_event
        if self.outputs is not None:
            self.outputs.metadata["source"] = src.name
            if self.outputs.video is not None and self.outputs.video.fps is None:
                self.outputs.video.fps = src.fps / src.skip if not src.live else src.fps
        freshness = _Freshness(self, src.live)
        self.pipeline.groups["outputs"].insert(0, freshness)
        old_handlers = {}
        if self.handle_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old_handlers[sig] = signal.signal(sig, self._signal)

        total = src.expected_frames
        if self.max_frames is not None:
            total = self.max_frames if total is None else min(total, self.max_frames)
        bar = tqdm(total=total, unit="frame", disable=not self.progress, dynamic_ncols=True, leave=False)
        timings: dict[str, collections.deque[float]] = {}
        decisions: collections.Counter[str] = collections.Counter()
        frames = failed = source_errors = 0
        t0 = time.monotonic()
        self._last_fresh = self._newest = t0
        watchdog = threading.Thread(target=self._watchdog, name="clearway-watchdog", daemon=True)
        watchdog.start()
        iterator = src.frames()
        try:
            while not self._stop.is_set():
                try:
                    frame = next(iterator)
                except StopIteration:
                    break
                except Exception as exc:
                    source_errors += 1
                    self._event("source_error", frame=src.stats.read, message=f"{type(exc).__name__}: {exc}")
                    self._stopped_by = "source_error"
                    break
                now = time.monotonic()
                with self._lock:  # the watchdog ages the newest frame: a live one from its capture
                    self._newest = min(frame.timestamp, now) if src.live else now
                result = self.pipeline.process(frame)  # the freshness stage marks the result fresh
                frames += 1
                failed += bool(result.errors)
                if result.decision is not None:
                    decisions[result.decision.action.value] += 1
                for key, ms in result.timings.items():
                    timings.setdefault(key, collections.deque(maxlen=10000)).append(ms)
                if self.on_result is not None:
                    self.on_result(result)
                if not bar.disable:
                    try:  # the progress bar writes to stderr: a full disk behind it must not end guidance
                        bar.update(1)
                        if frames % 10 == 0:
                            bar.set_postfix(fps=f"{frames / max(time.monotonic() - t0, 1e-9):.1f}")
                    except OSError:
                        bar.disable = True
                if self.max_frames is not None and frames >= self.max_frames:
                    self._stopped_by = "max_frames"
                    break
                window = self.outputs.window if self.outputs is not None else None
                if window is not None and window.closed_by_user:
                    self._stopped_by = "window"
                    break
        finally:
            self._stop.set()
            if self.outputs is not None:
                self.outputs.send_final_stop()  # every exit path: the controller is told to stop first
            watchdog.join(timeout=1.0)
            try:
                bar.close()
            except OSError:
                pass
            for sig, handler in old_handlers.items():
                signal.signal(sig, handler)
            self.pipeline.groups["outputs"].remove(freshness)
        if src.stats.ended_early or (src.stats.error and self._stopped_by == "end"):
            source_errors += 1
            self._event("source_error", frame=src.stats.read, message=src.stats.error or "source ended early")
            self._stopped_by = "source_error"
        wall = time.monotonic() - t0
        summary = RunSummary(
            frames=frames, failed=failed, dropped=src.stats.dropped, skipped=src.stats.skipped,
            source_errors=source_errors + src.stats.failed, fail_safe_events=self._fail_safe_events,
            wall_s=round(wall, 3), fps=round(frames / wall, 2) if wall > 0 else 0.0,
            stage_ms={k: round(float(np.median(v)), 3) for k, v in timings.items()},
            decisions=dict(decisions), stopped_by=self._stopped_by, source=src.stats.to_dict(),
        )
        self._event("summary", summary=summary.to_dict())
        return summary


def run(source: Any, config: Any = None, *, right: Any = None, pipeline: Any = None, max_frames: int | None = None,
        progress: bool = False, on_result: Callable[[FrameResult], None] | None = None,
        on_start: Callable[[Runner], None] | None = None) -> RunSummary:
    """Open ``source``, build the pipeline from ``config`` (outputs included), run, close everything.

    ``on_start`` receives the :class:`Runner` before the first frame (e.g. to call ``runner.stop`` from
    another thread).

    Everything is checked before the first frame is processed: outputs (``OutputError``),
    the source (``SourceError``) and the stages (``ConfigError``, ``ModelError``, ...).
    """
    from ..config import Config
    from ..pipeline import Pipeline
    from .outputs import check_config
    from .sources import open_source

    cfg = config if config is not None else Config()
    check_config(cfg)
    if cfg.bridges.requested:  # MCAP / Foxglove / MAVLink / ROS 2 node targets and extras
        from ..bridges.stage import check_config as check_bridges

        check_bridges(cfg)
    src = open_source(source, cfg.source, right=right)
    try:
        pipe = pipeline if pipeline is not None else Pipeline.from_config(cfg)
    except BaseException:
        src.close()
        raise
    try:
        outputs = next((s for s in pipe.groups["outputs"] if isinstance(s, OutputsStage)), None)
        if outputs is not None:
            outputs.write_event("start", version=_version(), source=src.name, live=src.live, config=cfg.to_dict())
        runner = Runner(src, pipe, stale_after_s=cfg.pipeline.stale_after_s,
                        max_frames=max_frames or cfg.pipeline.max_frames, progress=progress, on_result=on_result)
        if on_start is not None:
            on_start(runner)
        return runner.run()
    finally:
        src.close()
        pipe.close()


def _version() -> str:
    from .. import __version__

    return __version__
