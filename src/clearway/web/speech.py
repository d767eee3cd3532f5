"""Spoken guidance played by the browser, under the voice policy."""

from __future__ import annotations

from ..types import FrameResult


class BrowserSpeech:
    """Synthesises decision messages to audio and plays them in the page (``st.audio``)."""

    def __init__(self, backend: str, repeat_delay_s: float, key: str):
        self.backend_name = backend
        self.repeat_delay_s = repeat_delay_s
        self.key = key
        self.unavailable: str | None = None

    def maybe_play(self, result: FrameResult) -> None:
        return None
