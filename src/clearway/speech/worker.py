"""Speech synthesis and playback off the frame loop.

:class:`SpeechWorker` owns one daemon thread. ``submit`` never blocks: it puts the
utterance into a single *latest-only* slot (replacing, i.e. dropping, one that was
still waiting) and returns. The thread synthesises, optionally appends the audio to
a :class:`WavSink`, and optionally plays it with the first of ``aplay``, ``paplay``,
``ffplay`` found (``ffplay`` for MP3). An utterance older than ``stale_after_s`` when
the thread gets to it is dropped, never spoken late. An interrupting utterance
(CRITICAL) stops the playback in progress at once.

No stale message after the decision moved: ``submit(utt, key=decision.action)`` tags an
utterance with the decision it announces and ``current(key)`` (the speech stage calls it on
every frame) says which decision holds now. An utterance whose key is no longer current is
dropped (``"outdated"``) when the thread takes it and again after synthesis, just before
it is played.

Bounded history: ``spoken``, ``dropped`` and ``errors`` keep the last ``history`` entries
(100); ``spoken_count``, ``drop_counts`` (per reason) and ``error_count`` count them all.
"""

from __future__ import annotations

import io
import logging
import shutil
import subprocess
import threading
import time
import wave
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..config import SpeechConfig, field_default
from ..errors import OutputError
from .backends import SpeechBackend
from .policy import Utterance

log = logging.getLogger("clearway.speech")

HISTORY = 100
_UNSET = object()

PLAYERS = {"wav": ("aplay", "paplay", "ffplay"), "mp3": ("ffplay", "mpg123")}


def find_player(fmt: str = "wav", preferred: str | None = None) -> list[str] | None:
    """Command line (without the file) of an installed player for ``fmt``, or ``None``."""
    names = ([preferred] if preferred else []) + list(PLAYERS.get(fmt, ()))
    for name in names:
        exe = shutil.which(name)
        if exe:
            base = Path(name).name
            if base == "ffplay":
                return [exe, "-nodisp", "-autoexit", "-loglevel", "quiet", "-"]
            if base == "aplay":
                return [exe, "-q", "-"]
            if base == "mpg123":
                return [exe, "-q", "-"]
            return [exe]
    return None


def wav_to_array(data: bytes) -> tuple[np.ndarray, int]:
    """Decode 16-bit PCM WAV bytes to ``(mono float32 samples in [-1, 1], sample rate Hz)``."""
    with wave.open(io.BytesIO(data), "rb") as w:
        rate, ch, width = w.getframerate(), w.getnchannels(), w.getsampwidth()
        raw = w.readframes(w.getnframes())
    if width != 2:
        raise OutputError(f"only 16-bit WAV is supported, got {8 * width}-bit")
    a = np.frombuffer(raw, "<i2").astype(np.float32) / 32768.0
    if ch > 1:
        a = a.reshape(-1, ch).mean(axis=1)
    return a, rate


class WavSink:
    """Collects every spoken utterance into one mono 16-bit WAV, ``gap_s`` of silence between them.

    Utterances at another sample rate are resampled (linear) to the first one's rate.
    MP3 utterances (gTTS) cannot be decoded without ffmpeg; they are appended to a
    sibling ``.mp3`` file instead.
    """

    def __init__(self, path: str | Path, gap_s: float = 0.3):
        self.path = Path(path)
        self.gap_s = gap_s
        self.rate: int | None = None
        self._chunks: list[np.ndarray] = []
        self._lock = threading.Lock()
        self.count = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.touch()
        except OSError as exc:
            raise OutputError(f"cannot write speech WAV {self.path}: {exc}") from exc

    def add(self, audio: bytes, fmt: str = "wav") -> None:
        if not audio:
            return
        if fmt == "mp3":
            with self._lock, open(self.path.with_suffix(".mp3"), "ab") as f:
                f.write(audio)
                self.count += 1
            return
        samples, rate = wav_to_array(audio)
        with self._lock:
            if self.rate is None:
                self.rate = rate
            elif rate != self.rate and len(samples) > 1:
                n = round(len(samples) * self.rate / rate)
                samples = np.interp(np.linspace(0, len(samples) - 1, n), np.arange(len(samples)), samples)
            if self._chunks:
                self._chunks.append(np.zeros(int(self.gap_s * self.rate), np.float32))
            self._chunks.append(samples.astype(np.float32))
            self.count += 1

    def write(self) -> Path:
        """Write the WAV (all utterances so far) and return its path."""
        with self._lock:
            pcm = np.concatenate(self._chunks) if self._chunks else np.zeros(0, np.float32)
            rate = self.rate or 22050
        with wave.open(str(self.path), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(rate)
            w.writeframes((np.clip(pcm, -1, 1) * 32767).astype("<i2").tobytes())
        return self.path


class SpeechWorker:
    """Runs a :class:`SpeechBackend` on its own thread with a latest-only slot (see module doc)."""

    def __init__(self, backend: SpeechBackend, *, play: bool = field_default(SpeechConfig, "play"),
                 player: str | None = None,
                 sink: WavSink | None = None, stale_after_s: float = field_default(SpeechConfig, "stale_after_s"),
                 on_drop: Callable[[Utterance, str], None] | None = None, clock: Callable[[], float] = time.monotonic,
                 history: int = HISTORY):
        self.backend = backend
        self.sink = sink
        self.stale_after_s = stale_after_s
        self.on_drop = on_drop
        self.clock = clock
        self.player = find_player(backend.format, player) if play else None
        if play and self.player is None and backend.format != "none":
            log.warning("speech.play is on but no audio player (aplay, paplay, ffplay) is installed")
        self.history = max(1, int(history))
        self.spoken: list[str] = []
        self.dropped: list[tuple[str, str]] = []
        self.errors: list[str] = []
        self.spoken_count = 0
        self.drop_counts: Counter[str] = Counter()
        self.error_count = 0
        self._current: Any = _UNSET
        self._slot: tuple[Utterance, float, Any] | None = None
        self._cond = threading.Condition()
        self._closed = False
        self._busy = False
        self._playing: subprocess.Popen | None = None
        self._thread = threading.Thread(target=self._loop, name="clearway-speech", daemon=True)
        self._thread.start()

    def submit(self, utterance: Utterance, key: Any = None) -> None:
        """Hand over an utterance; returns at once. A waiting older one is dropped.

        ``key`` names the decision it announces (e.g. the action); ``None`` = never outdated.
        """
        with self._cond:
            if self._closed:
                return
            if self._slot is not None:
                self._drop(self._slot[0], "superseded")
            if key is not None:
                self._current = key
            self._slot = (utterance, self.clock(), key)
            if utterance.interrupt:
                self._stop_playback()
            self._cond.notify()

    def current(self, key: Any) -> None:
        """The decision that holds now; a waiting or synthesised utterance of another one is not spoken."""
        with self._cond:
            self._current = key

    def _outdated(self, key: Any) -> bool:
        with self._cond:
            return key is not None and self._current is not _UNSET and key != self._current

    def _keep(self, items: list, item: Any) -> None:
        items.append(item)
        if len(items) > self.history:
            del items[: len(items) - self.history]

    def _drop(self, utt: Utterance, why: str) -> None:
        self._keep(self.dropped, (utt.text, why))
        self.drop_counts[why] += 1
        if self.on_drop is not None:
            try:
                self.on_drop(utt, why)
            except Exception:  # pragma: no cover - callback bug must not kill the worker
                log.exception("speech on_drop callback failed")

    def _stop_playback(self) -> None:
        proc = self._playing
        if proc is not None and proc.poll() is None:
            proc.terminate()

    @property
    def idle(self) -> bool:
        with self._cond:
            return self._slot is None and not self._busy

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until nothing is waiting or being synthesised (tests, shutdown)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.idle:
                return True
            time.sleep(0.005)
        return self.idle

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._slot is None and not self._closed:
                    self._cond.wait()
                if self._slot is None:
                    return
                utt, submitted, key = self._slot
                self._slot = None
                self._busy = True
            try:
                if self.clock() - submitted > self.stale_after_s:
                    self._drop(utt, "stale")
                    continue
                if self._outdated(key):
                    self._drop(utt, "outdated")
                    continue
                audio = self.backend.synthesize(utt.text)
                with self._cond:
                    newer = self._slot is not None and self._slot[0].interrupt
                if newer:  # a critical message arrived while we synthesised: do not say the old one
                    self._drop(utt, "interrupted")
                    continue
                if self._outdated(key):  # the decision moved on while we synthesised
                    self._drop(utt, "outdated")
                    continue
                self._keep(self.spoken, utt.text)
                self.spoken_count += 1
                if self.sink is not None:
                    self.sink.add(audio, self.backend.format)
                if self.player is not None and audio:
                    self._play(audio)
            except Exception as exc:  # a failing backend must never stop the worker
                self._keep(self.errors, f"{type(exc).__name__}: {exc}")
                self.error_count += 1
                log.warning("speech synthesis failed: %s", exc)
            finally:
                with self._cond:
                    self._busy = False

    def _play(self, audio: bytes) -> None:
        try:
            proc = subprocess.Popen(self.player, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
        except OSError as exc:
            self._keep(self.errors, f"player: {exc}")
            self.error_count += 1
            return
        self._playing = proc
        try:
            proc.communicate(audio, timeout=60)
        except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
            proc.kill()
        finally:
            self._playing = None

    def close(self, timeout: float = 5.0) -> None:
        """Finish the utterance in progress, stop the thread, write the WAV sink."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout)
        self._stop_playback()
        self.backend.close()
        if self.sink is not None:
            self.sink.write()
