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

from ..config import SpeechConfig, field_default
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

    def __init__(self, repeat_delay_s: float = field_default(SpeechConfig, "repeat_delay_s"),
                 similarity_threshold: float = field_default(SpeechConfig, "similarity"),
                 interrupt_critical: bool = field_default(SpeechConfig, "interrupt_critical")):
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


class AnnouncementGate:
    """Which decisions are worth announcing at all: changes of the walker's situation that have *held*.

    Pure and clock-free like :class:`VoicePolicy`, which still filters what passes here. The
    situation is *go* (the action lets the walker go on: forward, caution, a slight step) or
    *blocked* (turn, stop). A new situation is announced once it has lasted ``hold_s`` seconds
    (blocked) or ``clear_hold_s`` (go: "Path clear."); a CRITICAL decision is announced at once,
    also when it escalates a blocked situation. "Path clear." is only the all-clear after a spoken
    warning - not a greeting, and never said when the way clears for less than ``clear_hold_s``
    between two warnings of the same obstacle. While blocked, the current message is repeated every
    ``reminder_s`` (0 = never), which also carries a changed instruction (turn -> stop) within the
    same blocked situation. Advice while the way is open (a slight step, go slowly) is not spoken.
    """

    def __init__(self, hold_s: float = field_default(SpeechConfig, "hold_s"),
                 clear_hold_s: float = field_default(SpeechConfig, "clear_hold_s"),
                 reminder_s: float = field_default(SpeechConfig, "reminder_s")):
        self.hold_s = float(hold_s)
        self.clear_hold_s = float(clear_hold_s)
        self.reminder_s = float(reminder_s)
        self.reset()

    def reset(self) -> None:
        """Forget the decision history (a new source)."""
        self.situation: str | None = None
        self.since = float("-inf")
        self.announced = False
        self.spoken_situation: str | None = None
        self.spoken_severity = Severity.INFO
        self.last_spoken_time = float("-inf")
        self.last_now = float("-inf")
        self.last_message: str | None = None

    @staticmethod
    def situation_of(action) -> str:
        from ..metrics.navigation import SAFE_ACTIONS
        from ..types import Action

        return "go" if Action(action) in SAFE_ACTIONS else "blocked"

    def _speak(self, situation: str, severity: Severity, now: float, message: str) -> str:
        self.announced, self.last_message = True, message
        self.spoken_situation, self.spoken_severity, self.last_spoken_time = situation, severity, float(now)
        return message

    def offer(self, action, message: str | None, severity: Severity = Severity.INFO, now: float = 0.0) -> str | None:
        """The message to hand to the voice policy on this frame, or ``None``."""
        if now < self.last_now:  # the clock went backwards: a new source
            self.reset()
        self.last_now = now
        situation = self.situation_of(action)
        severity = Severity(severity)
        if situation != self.situation:
            self.situation, self.since, self.announced = situation, float(now), False
        if not message or not message.strip():
            return None
        if situation == "blocked":
            if severity >= Severity.CRITICAL and (not self.announced or self.spoken_severity < Severity.CRITICAL):
                return self._speak(situation, severity, now, message)
            if not self.announced:
                return self._speak(situation, severity, now, message) if now - self.since + 1e-9 >= self.hold_s \
                    else None
            if self.reminder_s > 0 and now - self.last_spoken_time + 1e-9 >= self.reminder_s:
                return self._speak(situation, severity, now, message)
            return None
        if self.announced or now - self.since + 1e-9 < self.clear_hold_s:
            return None
        if self.spoken_situation != "blocked":  # the all-clear follows a warning; it is not a greeting
            self.announced = True
            return None
        return self._speak(situation, severity, now, message)

    def retract(self, text: str | None = None) -> None:
        """The message ``text`` (default: the last one passed) was dropped unspoken: when it is the
        last one this gate passed, announce the current situation again."""
        if text is None or text == self.last_message:
            self.announced = False


def spoken_messages(decisions, timestamps, gate: AnnouncementGate | None = None,
                    policy: VoicePolicy | None = None) -> list[tuple[float, str]]:
    """``(time, text)`` of the messages that the gate and the voice policy let through for a sequence
    of decisions (``None`` entries are skipped) at ``timestamps`` seconds - what the speech stage says."""
    gate = gate or AnnouncementGate()
    policy = policy or VoicePolicy()
    out = []
    for d, t in zip(decisions, timestamps):
        if d is None:
            continue
        text = gate.offer(d.action, d.message, d.severity, now=float(t))
        if text is None:
            continue
        utt = policy.offer(text, d.severity, now=float(t))
        if utt is not None:
            out.append((float(t), utt.text))
    return out
