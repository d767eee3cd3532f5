"""The voice policy of seed 002 §3.6: when is a message worth saying?

Pure and clock-free: every call gets ``now`` (seconds, any monotonic clock - the
speech stage passes the frame timestamp, so files behave like live runs).

* A message is spoken when it differs *substantially* from the last spoken one
  (word-sequence similarity below ``similarity``, default 0.85) or when the
  repeat delay (``repeat_delay_s``, default 4 s) has passed since it was spoken.
* A CRITICAL message that passes may *interrupt* what is playing.
* Nothing is queued: the policy answers yes/no for the newest message only; the
  worker keeps a single latest-only slot, so stale messages are dropped.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from difflib import SequenceMatcher

from ..types import Severity

_WORD = re.compile(r"[\w']+", re.UNICODE)


def normalise(text: str) -> tuple[str, ...]:
    """Lower-case word tuple of ``text`` (punctuation and spacing ignored)."""
    return tuple(_WORD.findall(text.lower()))


def similarity(a: str, b: str) -> float:
    """Word-sequence similarity in ``[0, 1]`` (difflib ratio over words; 1 = same words in order)."""
    wa, wb = normalise(a), normalise(b)
    if wa == wb:
        return 1.0
    return SequenceMatcher(None, wa, wb, autojunk=False).ratio()


@dataclass(frozen=True)
class Utterance:
    """A message the policy decided to speak.

    Attributes:
        text: what to say.
        severity: urgency of the decision it came from.
        interrupt: True when it may cut off the message that is playing.
        created: the policy clock value when it was accepted, seconds.
    """

    text: str
    severity: Severity = Severity.INFO
    interrupt: bool = False
    created: float = 0.0


class VoicePolicy:
    """Decide which messages to speak (see module doc)."""

    def __init__(self, repeat_delay_s: float = 4.0, similarity_threshold: float = 0.85,
                 interrupt_critical: bool = True):
        self.repeat_delay_s = float(repeat_delay_s)
        self.similarity_threshold = float(similarity_threshold)
        self.interrupt_critical = interrupt_critical
        self.reset()

    def reset(self) -> None:
        """Forget the last spoken message."""
        self.last_text: str | None = None
        self.last_time = float("-inf")

    def is_same(self, text: str) -> bool:
        return self.last_text is not None and similarity(text, self.last_text) >= self.similarity_threshold

    def offer(self, text: str | None, severity: Severity = Severity.INFO, now: float = 0.0) -> Utterance | None:
        """The utterance to speak now, or ``None`` when the message should stay silent."""
        if not text or not text.strip():
            return None
        severity = Severity(severity)
        same = self.is_same(text)
        if same and now - self.last_time < self.repeat_delay_s:
            return None
        interrupt = self.interrupt_critical and severity >= Severity.CRITICAL and not same
        self.last_text, self.last_time = text, float(now)
        return Utterance(text, severity, interrupt, float(now))

    def retract(self, text: str) -> None:
        """The worker dropped ``text`` unspoken: let it be said again on the next frame."""
        if self.last_text == text:
            self.reset()
