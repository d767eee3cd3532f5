"""One pipeline (and its temporal state) per browser session, with a cap on sessions.

Streamlit runs every browser tab as its own session in one server process. A
pipeline carries state from frame to frame (grid smoothing, tracks, speech
policy), so sharing one between tabs lets two users change each other's
decisions. :class:`SessionRegistry` gives each session its own
:class:`SessionSlot`; at most ``max_sessions`` exist at once, and a slot whose
session has ended (or was unseen for ``idle_s`` seconds) is closed, with its
pipelines and live worker, the next time a session asks for one.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ..errors import ClearwayError


class SessionLimitError(ClearwayError):
    """Every session slot is taken."""


class SessionSlot:
    """The resources of one browser session: pipelines by key and the live worker (anything with ``close()``)."""

    def __init__(self, session_id: str, now: float):
        self.session_id = session_id
        self.last_seen = now
        self._items: dict[str, tuple[str, Any]] = {}
        self._lock = threading.Lock()

    def get(self, name: str, key: str, factory: Callable[[], Any]) -> Any:
        """The object ``name`` built for ``key``; a new ``key`` closes the old object and builds a new one."""
        with self._lock:
            held = self._items.get(name)
            if held is not None and held[0] == key:
                return held[1]
        obj = factory()  # outside the lock: building a pipeline loads models
        with self._lock:
            old = self._items.get(name)
            self._items[name] = (key, obj)
        if old is not None:
            _close(old[1])
        return obj

    def peek(self, name: str) -> Any | None:
        with self._lock:
            held = self._items.get(name)
        return None if held is None else held[1]

    def drop(self, name: str) -> None:
        with self._lock:
            held = self._items.pop(name, None)
        if held is not None:
            _close(held[1])

    def close(self) -> None:
        with self._lock:
            items, self._items = list(self._items.values()), {}
        for _, obj in items:
            _close(obj)


def _close(obj: Any) -> None:
    close = getattr(obj, "close", None)
    if close is not None:
        try:
            close()
        except Exception:  # a failing close must not keep the slot (or another session) from going
            pass


class SessionRegistry:
    """At most ``max_sessions`` :class:`SessionSlot` s, one per live session.

    Args:
        max_sessions: slots at once; a further session gets :class:`SessionLimitError`.
        idle_s: a slot unseen for this many seconds is closed when room is needed.
        is_active: ``session_id -> bool``, whether the session still exists (Streamlit's runtime);
            ``None`` = only the idle rule.
        clock: seconds, monotonic.
    """

    SWEEP_EVERY_S = 30.0

    def __init__(self, max_sessions: int, idle_s: float, is_active: Callable[[str], bool] | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.max_sessions, self.idle_s = int(max_sessions), float(idle_s)
        self._is_active, self._clock = is_active, clock
        self._slots: dict[str, SessionSlot] = {}
        self._lock = threading.Lock()
        self._last_sweep = float("-inf")

    def __len__(self) -> int:
        with self._lock:
            return len(self._slots)

    def slot(self, session_id: str) -> SessionSlot:
        """This session's slot (made on first use); :class:`SessionLimitError` when all are taken."""
        now = self._clock()
        with self._lock:
            slot = self._slots.get(session_id)
            due = now - self._last_sweep > self.SWEEP_EVERY_S
            if slot is not None:
                slot.last_seen = now
        if slot is not None:
            if due:
                self.sweep()  # a closed tab's live worker and pipelines go within half a minute
            return slot
        self.sweep()
        with self._lock:
            if len(self._slots) >= self.max_sessions:
                raise SessionLimitError(f"this server already serves {self.max_sessions} sessions "
                                        "(web.max_sessions); close another tab or try again later")
            slot = self._slots[session_id] = SessionSlot(session_id, now)
            return slot

    def sweep(self) -> list[str]:
        """Close the slots whose session ended or was idle too long; their ids."""
        now = self._clock()
        with self._lock:
            self._last_sweep = now
            gone = [sid for sid, s in self._slots.items()
                    if now - s.last_seen > self.idle_s or (self._is_active is not None and not self._is_active(sid))]
            slots = [self._slots.pop(sid) for sid in gone]
        for s in slots:
            s.close()
        return gone

    def release(self, session_id: str) -> None:
        with self._lock:
            slot = self._slots.pop(session_id, None)
        if slot is not None:
            slot.close()

    def close(self) -> None:
        with self._lock:
            slots, self._slots = list(self._slots.values()), {}
        for s in slots:
            s.close()
