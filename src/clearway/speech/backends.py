"""Text-to-speech backends behind one interface: ``synthesize(text) -> bytes``.

* ``espeak`` - espeak-ng (or espeak) run as a subprocess, offline; WAV bytes.
* ``pyttsx3`` - pyttsx3 (espeak driver on Linux, SAPI5 / NSSpeech elsewhere), offline;
  WAV bytes via a temporary file. The engine is created lazily in the thread that
  first calls ``synthesize`` and used only from that thread (pyttsx3 misbehaves
  across threads), which is the speech worker's thread.
* ``gtts`` - Google Translate TTS through gTTS, **online**; MP3 bytes. Never chosen
  by ``"auto"``.
* ``none`` - :class:`NullBackend`, silent (empty bytes).

:func:`get_backend` never fails for a missing backend: it logs a clear message and
returns a :class:`NullBackend` (``strict=True`` raises instead), so the pipeline goes on.
"""

from __future__ import annotations

import io
import logging
import os
import shutil
import subprocess
import tempfile
import wave

from ..config import SpeechConfig, field_default
from ..errors import MissingExtraError, OutputError

log = logging.getLogger("clearway.speech")


class SpeechBackend:
    """Base class: ``synthesize(text) -> bytes`` in the backend's ``format`` (``"wav"``, ``"mp3"``)."""

    name = "base"
    format = "wav"
    online = False

    def synthesize(self, text: str) -> bytes:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:
        """Release engine resources (optional)."""


class NullBackend(SpeechBackend):
    """Silent backend: used when no real backend is available. ``reason`` says why."""

    name = "none"
    format = "none"

    def __init__(self, reason: str = "speech disabled"):
        self.reason = reason

    def synthesize(self, text: str) -> bytes:
        return b""


def fix_wav(data: bytes) -> bytes:
    """Rewrite a streamed WAV (espeak-ng ``--stdout`` writes placeholder sizes) with correct chunk sizes."""
    if data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise OutputError("speech backend did not return a WAV stream")
    pos, fmt, pcm = 12, None, None
    while pos + 8 <= len(data):
        cid, size = data[pos:pos + 4], int.from_bytes(data[pos + 4:pos + 8], "little")
        if cid == b"fmt ":
            fmt = data[pos + 8:pos + 8 + size]
        elif cid == b"data":
            pcm = data[pos + 8:]  # streamed: the data chunk runs to the end
            break
        pos += 8 + size + (size & 1)
    if fmt is None or pcm is None:
        raise OutputError("WAV stream has no fmt or data chunk")
    channels = int.from_bytes(fmt[2:4], "little")
    rate = int.from_bytes(fmt[4:8], "little")
    width = int.from_bytes(fmt[14:16], "little") // 8
    pcm = pcm[: len(pcm) - len(pcm) % (channels * width)]
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(pcm)
    return buf.getvalue()


class EspeakBackend(SpeechBackend):
    """espeak-ng through a subprocess (offline). WAV, mono 16-bit, 22050 Hz."""

    name = "espeak"

    def __init__(self, voice: str = "en", rate_wpm: int = field_default(SpeechConfig, "rate_wpm"),
                 executable: str | None = None, timeout_s: float = 10):
        exe = executable or shutil.which("espeak-ng") or shutil.which("espeak")
        if exe is None:
            raise MissingExtraError("espeak-ng is not installed (apt-get install espeak-ng)")
        self.executable, self.voice, self.rate_wpm, self.timeout_s = exe, voice, int(rate_wpm), timeout_s

    def synthesize(self, text: str) -> bytes:
        try:
            proc = subprocess.run([self.executable, "--stdout", "-v", self.voice, "-s", str(self.rate_wpm), "--", text],
                                  capture_output=True, timeout=self.timeout_s, check=False)
        except subprocess.TimeoutExpired as exc:
            raise OutputError(f"espeak-ng took longer than {self.timeout_s} s") from exc
        if proc.returncode != 0:
            raise OutputError(f"espeak-ng failed ({proc.returncode}): {proc.stderr.decode(errors='replace').strip()}")
        return fix_wav(proc.stdout)


class Pyttsx3Backend(SpeechBackend):
    """pyttsx3 (offline). The engine lives in the thread that first synthesises."""

    name = "pyttsx3"

    def __init__(self, rate_wpm: int = field_default(SpeechConfig, "rate_wpm"), voice: str | None = None):
        from ..errors import require

        self._pyttsx3 = require("pyttsx3", "tts", "offline speech")
        self.rate_wpm, self.voice = int(rate_wpm), voice
        self._engine = None

    def _get_engine(self):
        if self._engine is None:
            engine = self._pyttsx3.init()
            engine.setProperty("rate", self.rate_wpm)
            if self.voice:
                engine.setProperty("voice", self.voice)
            self._engine = engine
        return self._engine

    def synthesize(self, text: str) -> bytes:
        engine = self._get_engine()
        fd, path = tempfile.mkstemp(suffix=".wav", prefix="clearway-tts-")
        os.close(fd)
        try:
            engine.save_to_file(text, path)
            engine.runAndWait()
            with open(path, "rb") as f:
                data = f.read()
        finally:
            os.unlink(path)
        if not data:
            raise OutputError("pyttsx3 produced no audio")
        return fix_wav(data) if data[:4] == b"RIFF" else data

    def close(self) -> None:
        if self._engine is not None:
            try:
                self._engine.stop()
            except Exception:  # pragma: no cover - driver specific
                pass
            self._engine = None


class GTTSBackend(SpeechBackend):
    """gTTS (Google Translate TTS, online). MP3 bytes."""

    name = "gtts"
    format = "mp3"
    online = True

    def __init__(self, language: str = field_default(SpeechConfig, "language"), slow: bool = False, tld: str = "com"):
        from ..errors import require

        self._gtts = require("gtts", "tts", "online speech")
        self.language, self.slow, self.tld = language, slow, tld

    def synthesize(self, text: str) -> bytes:
        buf = io.BytesIO()
        try:
            self._gtts.gTTS(text, lang=self.language, slow=self.slow, tld=self.tld).write_to_fp(buf)
        except self._gtts.gTTSError as exc:
            raise OutputError(f"gTTS failed: {exc}") from exc
        return buf.getvalue()


BACKENDS = ("auto", "espeak", "pyttsx3", "gtts", "none")


def get_backend(name: str = "auto", *, language: str = field_default(SpeechConfig, "language"),
                rate_wpm: int = field_default(SpeechConfig, "rate_wpm"),
                voice: str | None = None,
                strict: bool = False) -> SpeechBackend:
    """The backend called ``name``; ``"auto"`` = espeak-ng, else pyttsx3, else silent.

    A backend that is not installed logs a warning naming what to install and gives a
    :class:`NullBackend` (or raises :class:`MissingExtraError` when ``strict``).
    """
    if name not in BACKENDS:
        from ..errors import ConfigError

        raise ConfigError(f"unknown speech backend {name!r}; choose one of {', '.join(BACKENDS)}")
    if name == "none":
        return NullBackend("speech.backend = none")
    tries = ("espeak", "pyttsx3") if name == "auto" else (name,)
    problems = []
    for kind in tries:
        try:
            if kind == "espeak":
                return EspeakBackend(voice or language, rate_wpm)
            if kind == "pyttsx3":
                return Pyttsx3Backend(rate_wpm, voice)  # engine made later, in the worker thread
            return GTTSBackend(language)
        except Exception as exc:  # missing program/module or a broken driver
            problems.append(f"{kind}: {exc}")
    msg = "no speech backend available (" + "; ".join(problems) + "); guidance will not be spoken"
    if strict:
        raise MissingExtraError(msg)
    log.warning(msg)
    return NullBackend(msg)
