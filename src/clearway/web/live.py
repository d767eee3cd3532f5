"""Live-frame processing for the web app without lag build-up.

streamlit-webrtc calls the frame callback for every camera frame; when the
pipeline is slower than the camera, frames queue up and the video drifts
seconds behind. :class:`LiveProcessor` decouples the two: the callback hands
the newest frame to a worker thread (a one-slot mailbox: an unprocessed older
frame is dropped and counted) and immediately returns the most recent annotated
output. The worker runs the same :class:`~clearway.pipeline.Pipeline` as the
CLI. A config change (sidebar) swaps the pipeline before the next frame.

:meth:`LiveProcessor.view` is what the page shows: the newest result, or, when
no frame has been processed for ``stale_after_s`` seconds, a fail-safe STOP
("perception stale"): unknown is never safe.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, WebConfig, field_default
from ..pipeline import Pipeline
from ..types import Decision, Frame, FrameResult

Render = Callable[[FrameResult, float | None], np.ndarray]


@dataclass
class LiveStats:
    """Counters of a live session; FPS over the last few seconds of processed frames."""

    received: int = 0
    processed: int = 0
    dropped: int = 0
    failed: int = 0
    fps: float = 0.0
    last_error: str | None = None
    recent: deque = field(default_factory=lambda: deque(maxlen=30))
    t_started: float = 0.0  # monotonic seconds
    t_received: float | None = None  # last camera frame
    t_processed: float | None = None  # last processed frame


@dataclass(frozen=True)
class LiveView:
    """What the page shows at one moment.

    Attributes:
        result: the newest processed result (``None`` before the first).
        decision: that result's decision, or the fail-safe STOP while ``stale``.
        stale: no frame processed for ``stale_after_s`` (or none yet, that long after the start).
        reason: why it is stale (``""`` otherwise).
        age_s: seconds since the last processed frame (``None`` before the first).
        received, processed, dropped, failed: counters (dropped = stale camera frames never processed).
        fps: processed frames per second over the last 30.
        last_error: the newest stage or config error, if any.
    """

    result: FrameResult | None
    decision: Decision | None
    stale: bool
    reason: str
    age_s: float | None
    received: int
    processed: int
    dropped: int
    failed: int
    fps: float
    last_error: str | None


class LiveProcessor:
    """Latest-frame worker around a pipeline.

    Args:
        config: the pipeline config (rebuilt with :meth:`update_config`).
        render: ``(result, fps) -> BGR image`` drawing the overlay (annotated frame).
        pipeline_factory: builds a pipeline from a config (default ``Pipeline.from_config``).
        prepare: ``(image, config) -> image`` run before the pipeline (resize / grayscale).
    """

    def __init__(self, config: Config, render: Render,
                 pipeline_factory: Callable[[Config], Pipeline] = Pipeline.from_config,
                 prepare: Callable[[np.ndarray, Config], np.ndarray] | None = None):
        self._factory = pipeline_factory
        self._prepare = prepare
        self._render = render
        self._cond = threading.Condition()
        self._slot: tuple[int, float, np.ndarray] | None = None
        self._pending_config: Config | None = None
        self._pipeline = pipeline_factory(config)
        self.config = config
        self.stats = LiveStats(t_started=time.monotonic())
        self.latest_output: np.ndarray | None = None
        self.latest_result: FrameResult | None = None
        self._listeners: list[Callable[[FrameResult], None]] = []
        self.config_key: str | None = None  # the app's key of ``config`` (its JSON), to notice sidebar changes
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="clearway-live", daemon=True)
        self._thread.start()

    # ----------------------------------------------------------- camera side

    def submit(self, image_bgr: np.ndarray) -> np.ndarray:
        """Offer a camera frame; returns the newest annotated frame (or the input before the first)."""
        with self._cond:
            self.stats.received += 1
            self.stats.t_received = time.monotonic()
            if self._slot is not None:
                self.stats.dropped += 1
            self._slot = (self.stats.received - 1, time.monotonic(), image_bgr)
            self._cond.notify()
            out = self.latest_output
        return image_bgr if out is None else out

    def update_config(self, config: Config) -> None:
        """Use ``config`` from the next processed frame on."""
        with self._cond:
            self._pending_config = config
            self._cond.notify()

    def on_result(self, fn: Callable[[FrameResult], None]) -> None:
        """Call ``fn(result)`` on the worker thread after each processed frame."""
        self._listeners.append(fn)

    # ----------------------------------------------------------- worker side

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._running and self._slot is None and self._pending_config is None:
                    self._cond.wait(timeout=0.5)
                if not self._running:
                    return
                slot, self._slot = self._slot, None
                new_config, self._pending_config = self._pending_config, None
            if new_config is not None:
                self._swap(new_config)
            if slot is not None:
                self._process(*slot)

    def _swap(self, config: Config) -> None:
        try:
            pipeline = self._factory(config)
        except Exception as exc:
            self.stats.last_error = f"config not applied: {exc}"
            return
        old, self._pipeline, self.config = self._pipeline, pipeline, config
        old.close()
        self.stats.last_error = None

    def _process(self, index: int, t_received: float, image: np.ndarray) -> None:
        try:
            if self._prepare is not None:
                image = self._prepare(image, self.config)
            result = self._pipeline.process(Frame(image, index=index, timestamp=t_received, source="webrtc"))
            output = self._render(result, self.stats.fps or None)
        except Exception as exc:
            self.stats.failed += 1
            self.stats.last_error = f"{type(exc).__name__}: {exc}"
            return
        now = time.monotonic()
        with self._cond:
            self.latest_result, self.latest_output = result, output
            self.stats.processed += 1
            self.stats.t_processed = now
            if result.errors:
                self.stats.failed += 1
                self.stats.last_error = "; ".join(f"{e.stage}: {e.message}" for e in result.errors)
            self.stats.recent.append(now)
            if len(self.stats.recent) > 1:
                span = self.stats.recent[-1] - self.stats.recent[0]
                self.stats.fps = (len(self.stats.recent) - 1) / span if span > 0 else 0.0
        for fn in self._listeners:
            fn(result)

    def restart_clock(self) -> None:
        """The camera (re)starts now: staleness is judged from this moment until the next frame."""
        with self._cond:
            self.stats.t_started = time.monotonic()
            self.stats.t_received = self.stats.t_processed = None

    def view(self, stale_after_s: float = field_default(WebConfig, "stale_after_s"),
             now: float | None = None) -> LiveView:
        """The page's view: the newest result, or a fail-safe STOP when perception is stale."""
        now = time.monotonic() if now is None else now
        with self._cond:
            st, result = self.stats, self.latest_result
            age = None if st.t_processed is None else now - st.t_processed
            waited = now - st.t_started if age is None else age
            stale = waited > stale_after_s
            reason = ""
            if stale:
                if st.t_received is None or now - st.t_received > stale_after_s:
                    since = waited if st.t_received is None else now - st.t_received
                    reason = f"perception stale: no camera frame for {since:.1f} s"
                else:
                    reason = f"perception stale: no frame processed for {waited:.1f} s"
            decision = (Decision.safe_stop(reason, rule="perception_stale") if stale
                        else (result.decision if result is not None else None))
            return LiveView(result, decision, stale, reason, age, st.received, st.processed, st.dropped,
                            st.failed, st.fps, st.last_error)

    def close(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()
        self._thread.join(timeout=5)
        self._pipeline.close()
