"""Spoken guidance played by the browser, under the voice policy (seed 002 §3.6).

The server-side speech stage is off in the web app: audio must play on the
user's device. :class:`BrowserSpeech` runs the same :class:`VoicePolicy` on
every decision it is offered (in live mode: every processed frame, from the
worker thread), synthesises each accepted message on its own thread (never in
the frame loop nor the page script) and keeps the newest one as
:attr:`BrowserSpeech.current`. The page shows that one utterance as a single
autoplaying ``<audio>`` element whose ``alt`` text carries the utterance's
sequence number. Streamlit derives an element's ID from its parameters, so the
same message spoken again (after the repeat delay) is still a new element
and never a ``StreamlitDuplicateElementId``; re-rendering the same utterance
is skipped (no replay).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from ..config import SpeechConfig, field_default
from ..speech.backends import NullBackend, get_backend
from ..speech.policy import VoicePolicy
from ..types import Decision

_MIME = {"wav": "audio/wav", "mp3": "audio/mpeg"}


@dataclass(frozen=True)
class Spoken:
    """One synthesised message: ``seq`` counts accepted utterances of the session from 1."""

    seq: int
    text: str
    audio: bytes
    mime: str
    t: float  # monotonic seconds when the policy accepted it


def browser_speech(backend: str, repeat_delay_s: float, key: str = "browser_speech") -> BrowserSpeech:
    """The session's :class:`BrowserSpeech` (kept in ``st.session_state[key]``), updated to these settings."""
    import streamlit as st

    speech = st.session_state.get(key)
    if not isinstance(speech, BrowserSpeech) or speech.backend_name != backend:
        if isinstance(speech, BrowserSpeech):
            speech.close()
        speech = BrowserSpeech(backend, repeat_delay_s)
        st.session_state[key] = speech
    speech.policy.repeat_delay_s = float(repeat_delay_s)
    return speech


class BrowserSpeech:
    """Voice policy + backend + synthesis thread for one browser session (thread-safe)."""

    def __init__(self, backend: str, repeat_delay_s: float,
                 similarity: float = field_default(SpeechConfig, "similarity"),
                 interrupt_critical: bool = field_default(SpeechConfig, "interrupt_critical")):
        self.backend_name = backend
        self.policy = VoicePolicy(repeat_delay_s=repeat_delay_s, similarity_threshold=similarity,
                                  interrupt_critical=interrupt_critical)
        self.backend = get_backend(backend)
        self.unavailable = self.backend.reason if isinstance(self.backend, NullBackend) else None
        self.current: Spoken | None = None
        self.last_error: str | None = None
        self.accepted = 0
        self._pending: tuple[int, str, float] | None = None
        self._cond = threading.Condition()
        self._running = True
        self._thread: threading.Thread | None = None
        self._rendered: int | None = None  # seq of the utterance the page shows

    @property
    def last_spoken(self) -> str | None:
        cur = self.current
        return None if cur is None else cur.text

    def offer(self, decision: Decision | None, now: float | None = None) -> bool:
        """Offer a decision's message to the policy; True when it was accepted (synthesis follows)."""
        if decision is None or self.unavailable:
            return False
        now = time.monotonic() if now is None else now
        with self._cond:
            utterance = self.policy.offer(decision.message, decision.severity, now)
            if utterance is None:
                return False
            self.accepted += 1
            self._pending = (self.accepted, utterance.text, now)  # a newer message replaces one not yet made
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="clearway-web-speech", daemon=True)
                self._thread.start()
            self._cond.notify()
        return True

    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        """Wait until nothing is left to synthesise (upload mode shows the audio at once)."""
        t_end = time.monotonic() + timeout_s
        with self._cond:
            while self._pending is not None or self._busy:
                left = t_end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    _busy = False

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._running and self._pending is None:
                    self._cond.wait(0.5)
                if not self._running:
                    return
                (seq, text, t), self._pending = self._pending, None
                self._busy = True
            try:
                audio = self.backend.synthesize(text)
                error = None if audio else "the speech backend returned no audio"
            except Exception as exc:
                audio, error = b"", f"speech failed: {exc}"
            with self._cond:
                self._busy = False
                if audio:
                    self.current = Spoken(seq, text, audio, _MIME.get(self.backend.format, "audio/wav"), t)
                    self.last_error = None
                else:
                    self.last_error = error
                    self.policy.retract(text)  # let it be said again on the next frame
                self._cond.notify_all()

    def render(self) -> bool:
        """Show the current utterance: an autoplaying audio element the first time, its caption always.

        True when the audio element was drawn (a new utterance). An utterance already drawn is not
        drawn again by a later call or script run, so it never replays.
        """
        import streamlit as st

        cur = self.current
        if cur is None:
            if self.last_error:
                st.caption(self.last_error)
            return False
        new = cur.seq != self._rendered
        self._rendered = cur.seq
        if new:
            st.audio(cur.audio, format=cur.mime, autoplay=True, alt=f"spoken guidance {cur.seq}: {cur.text}")
        st.caption(f"🔊 #{cur.seq} {cur.text}")
        if self.last_error:
            st.caption(self.last_error)
        return new

    def close(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5)
