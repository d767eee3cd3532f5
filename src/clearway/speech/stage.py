"""The speech stage (outputs group): speak ``result.decision.message`` under the voice policy."""

from __future__ import annotations

import threading

from ..types import FrameResult
from .backends import get_backend
from .policy import AnnouncementGate, Utterance, VoicePolicy
from .worker import SpeechWorker, WavSink


class SpeechStage:
    """Offers each frame's decision to the :class:`AnnouncementGate` (only held decisions pass), then to
    the :class:`VoicePolicy` (clock = frame timestamp), and hands accepted utterances to the
    :class:`SpeechWorker`; records ``result.extras["speech"]``."""

    name = "speech"

    def __init__(self, policy: VoicePolicy, worker: SpeechWorker, gate: AnnouncementGate | None = None):
        self.policy = policy
        self.gate = gate  # None: every decision goes straight to the voice policy
        self.worker = worker
        self._lock = threading.Lock()
        worker.on_drop = self._on_drop

    def _on_drop(self, utt: Utterance, why: str) -> None:
        with self._lock:
            self.policy.retract(utt.text)
            if self.gate is not None:
                self.gate.retract(utt.text)

    def __call__(self, result: FrameResult) -> None:
        decision = result.decision
        if decision is None:
            return
        self.worker.current(decision.action)  # a message of an older decision is no longer spoken
        now = result.frame.timestamp
        with self._lock:
            text = (decision.message if self.gate is None
                    else self.gate.offer(decision.action, decision.message, decision.severity, now=now))
            utt = None if text is None else self.policy.offer(text, decision.severity, now=now)
        if utt is not None:
            self.worker.submit(utt, key=decision.action)
            result.extras["speech"] = {"say": utt.text, "interrupt": utt.interrupt,
                                       "backend": self.worker.backend.name}

    def reset(self) -> None:
        with self._lock:
            self.policy.reset()
            if self.gate is not None:
                self.gate.reset()

    def close(self) -> None:
        self.worker.close()


def build(config) -> SpeechStage | None:
    """The speech stage, or ``None`` when ``speech.enabled`` is false."""
    cfg = getattr(config, "speech", config)
    if cfg is None or not cfg.enabled:
        return None
    backend = get_backend(cfg.backend, language=cfg.language, rate_wpm=cfg.rate_wpm, voice=cfg.voice)
    policy = VoicePolicy(cfg.repeat_delay_s, cfg.similarity, cfg.interrupt_critical)
    gate = AnnouncementGate(cfg.hold_s, cfg.clear_hold_s, cfg.reminder_s)
    sink = WavSink(cfg.wav) if cfg.wav else None
    worker = SpeechWorker(backend, play=cfg.play, player=cfg.player, sink=sink, stale_after_s=cfg.stale_after_s)
    return SpeechStage(policy, worker, gate)
