"""The hand-over thread behind every bridge: a bounded queue, counters, never a crash.

``policy = "drop_oldest"`` (live consumers): :meth:`BridgeWorker.submit` never blocks; when the
queue is full the oldest item is dropped and counted, so a slow or vanished consumer costs memory
for ``depth`` items at most. ``policy = "block"`` (files): nothing is dropped, the frame loop waits
when the queue is full. A handler that raises is counted (``errors``, ``last_error``) and the worker
goes on with the next item; ``tick`` (if given) runs every ``tick_s`` seconds on the same thread
(heartbeats, staleness checks).
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

_STOP = object()


def lower_priority(nice: int) -> bool:
    """Add ``nice`` to the calling thread's niceness (Linux schedules threads one by one; threads it
    starts afterwards inherit it). ``False`` where the OS refuses or has no niceness."""
    if nice <= 0 or not hasattr(os, "setpriority"):
        return False
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + nice))
        return True
    except OSError:
        return False


@dataclass
class WorkerStats:
    submitted: int = 0
    handled: int = 0
    dropped: int = 0
    errors: int = 0
    last_error: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class BridgeWorker:
    """Run ``handler(item)`` on a daemon thread for every submitted item, in order."""

    def __init__(self, name: str, handler: Callable[[Any], None], *, depth: int = 8,
                 policy: Literal["drop_oldest", "block"] = "drop_oldest",
                 tick: Callable[[], None] | None = None, tick_s: float = 1.0, nice: int = 0):
        if depth < 1:
            raise ValueError("depth must be >= 1")
        self.name, self.policy, self.nice = name, policy, nice
        self.native_id: int | None = None
        self.stats = WorkerStats()
        self._handler, self._tick, self._tick_s = handler, tick, tick_s
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=f"clearway-{name}", daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> bool:
        """Queue ``item``; ``False`` if an older item had to be dropped to make room (or the worker is closed)."""
        if self._closed:
            return False
        with self._lock:
            self.stats.submitted += 1
        if self.policy == "block":
            self._queue.put(item)
            return True
        ok = True
        while True:
            try:
                self._queue.put_nowait(item)
                return ok
            except queue.Full:
                try:
                    self._queue.get_nowait()
                    with self._lock:
                        self.stats.dropped += 1
                    ok = False
                except queue.Empty:
                    pass

    def _error(self, exc: BaseException) -> None:
        with self._lock:
            self.stats.errors += 1
            self.stats.last_error = f"{type(exc).__name__}: {exc}"

    def _loop(self) -> None:
        self.native_id = threading.get_native_id()
        lower_priority(self.nice)
        next_tick = time.monotonic()
        while True:
            if self._tick is not None and time.monotonic() >= next_tick:
                try:
                    self._tick()
                except Exception as exc:  # counted; the worker goes on
                    self._error(exc)
                next_tick = time.monotonic() + self._tick_s
            timeout = max(0.0, next_tick - time.monotonic()) if self._tick is not None else None
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                continue
            if item is _STOP:
                return
            try:
                self._handler(item)
                with self._lock:
                    self.stats.handled += 1
            except Exception as exc:  # counted; the worker goes on
                self._error(exc)

    def close(self, timeout: float = 5.0) -> None:
        """Handle what is queued (up to ``timeout`` seconds), then stop the thread (idempotent)."""
        if self._closed:
            return
        self._closed = True
        deadline = time.monotonic() + timeout
        while self._thread.is_alive():
            try:
                self._queue.put(_STOP, timeout=0.1)
                break
            except queue.Full:
                if time.monotonic() > deadline:
                    break
        self._thread.join(max(0.0, deadline - time.monotonic()))
