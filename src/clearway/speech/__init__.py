"""Spoken guidance: voice policy, TTS backends and the non-blocking speech worker (seed 002 §3.6)."""

from .backends import (
    EspeakBackend,
    GTTSBackend,
    NullBackend,
    Pyttsx3Backend,
    SpeechBackend,
    get_backend,
)
from .policy import Utterance, VoicePolicy, similarity
from .worker import SpeechWorker, WavSink, wav_to_array

__all__ = [
    "EspeakBackend", "GTTSBackend", "NullBackend", "Pyttsx3Backend", "SpeechBackend", "SpeechWorker",
    "Utterance", "VoicePolicy", "WavSink", "get_backend", "similarity", "wav_to_array",
]
