"""Spoken guidance played by the browser, under the voice policy (seed 002 §3.6).

The server-side speech stage is off in the web app: audio must play on the
user's device. :class:`BrowserSpeech` runs the same :class:`VoicePolicy` on the
decision messages and, for each message the policy accepts, synthesises it with
the chosen backend and embeds it as an autoplaying ``<audio>`` element.
Synthesis happens in the page's script thread, never in the frame loop.
"""

from __future__ import annotations

import time

from ..speech.backends import NullBackend, get_backend
from ..speech.policy import VoicePolicy
from ..types import FrameResult

_MIME = {"wav": "audio/wav", "mp3": "audio/mpeg"}


def browser_speech(backend: str, repeat_delay_s: float, key: str = "browser_speech") -> BrowserSpeech:
    """The session's :class:`BrowserSpeech` (kept in ``st.session_state[key]``), updated to these settings."""
    import streamlit as st

    speech = st.session_state.get(key)
    if not isinstance(speech, BrowserSpeech) or speech.backend_name != backend:
        speech = BrowserSpeech(backend, repeat_delay_s)
        st.session_state[key] = speech
    speech.policy.repeat_delay_s = float(repeat_delay_s)
    return speech


class BrowserSpeech:
    """Voice policy + backend for one browser session."""

    def __init__(self, backend: str, repeat_delay_s: float):
        self.backend_name = backend
        self.policy = VoicePolicy(repeat_delay_s=repeat_delay_s)
        self.backend = get_backend(backend)
        self.unavailable = self.backend.reason if isinstance(self.backend, NullBackend) else None
        self.last_spoken: str | None = None

    def maybe_play(self, result: FrameResult) -> bool:
        """Speak ``result.decision.message`` in the page if the policy allows; True when audio was added."""
        import streamlit as st

        d = result.decision
        if d is None or self.unavailable:
            return False
        utterance = self.policy.offer(d.message, d.severity, time.monotonic())
        if utterance is None:
            return False
        try:
            audio = self.backend.synthesize(utterance.text)
        except Exception as exc:
            st.caption(f"Speech failed: {exc}")
            self.policy.retract(utterance.text)
            return False
        if not audio:
            return False
        st.audio(audio, format=_MIME.get(self.backend.format, "audio/wav"), autoplay=True)
        st.caption(f"🔊 {utterance.text}")
        self.last_spoken = utterance.text
        return True
