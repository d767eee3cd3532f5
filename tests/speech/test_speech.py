"""Voice policy timeline (seed 002 §3.6), real offline synthesis, gTTS without network, the non-blocking worker."""

import base64
import io
import json
import os
import shutil
import threading
import time
import wave

import numpy as np
import pytest

from clearway import Action, Decision, Frame, FrameResult, Severity
from clearway.config import load_config
from clearway.speech import (
    EspeakBackend,
    GTTSBackend,
    NullBackend,
    SpeechBackend,
    SpeechWorker,
    Utterance,
    VoicePolicy,
    WavSink,
    get_backend,
    similarity,
    wav_to_array,
)
from clearway.speech.backends import fix_wav
from clearway.speech.stage import SpeechStage, build

A = "Person ahead. Center blocked. Turn left."
B = "Car ahead. Center blocked. Turn right."
STOP = "Stop. Drop ahead."


# --------------------------------------------------------------------------- policy timeline

@pytest.mark.parametrize("timeline", [
    # (time s, text, severity, spoken?, interrupt?)
    [(0.0, A, 0, True, False), (1.0, A, 0, False, False), (3.9, A, 0, False, False), (4.0, A, 0, True, False)],
    [(0.0, A, 0, True, False), (0.5, B, 0, True, False), (1.0, A, 0, True, False)],
    [(0.0, A, 2, True, False), (0.2, STOP, 3, True, True), (0.4, STOP, 3, False, False),
     (4.2, STOP, 3, True, False)],
    # punctuation / case differences are not "substantially different"
    [(0.0, A, 0, True, False), (1.0, "person ahead, center blocked - turn left", 0, False, False)],
    # the delay counts from the last time it was *spoken*, not offered
    [(0.0, A, 0, True, False), (3.0, A, 0, False, False), (5.0, A, 0, True, False), (8.0, A, 0, False, False)],
    [(0.0, "", 0, False, False), (0.1, None, 0, False, False), (0.2, A, 0, True, False)],
])
def test_voice_policy_timeline(timeline):
    p = VoicePolicy(repeat_delay_s=4.0)
    for t, text, sev, spoken, interrupt in timeline:
        u = p.offer(text, Severity(sev), now=t)
        assert (u is not None) is spoken, (t, text)
        if u is not None:
            assert u.interrupt is interrupt and u.text == text and u.created == t


def test_similarity_scale_and_retract():
    assert similarity(A, A) == 1.0
    assert similarity(A, B) < 0.85 < similarity(A, "Person ahead. Center blocked. Turn left now.")
    p = VoicePolicy()
    assert p.offer(A, now=0) and not p.offer(A, now=1)
    p.retract(A)  # the worker dropped it unspoken
    assert p.offer(A, now=1.1)
    p.reset()
    assert p.offer(A, now=1.2)


def test_interrupt_can_be_disabled():
    p = VoicePolicy(interrupt_critical=False)
    p.offer(A, now=0)
    assert p.offer(STOP, Severity.CRITICAL, now=0.1).interrupt is False


# --------------------------------------------------------------------------- backends

def test_espeak_real_wav_is_plausible_speech():
    if shutil.which("espeak-ng") is None and shutil.which("espeak") is None:
        pytest.skip("espeak-ng not installed (.ci/run installs it)")
    wav = EspeakBackend().synthesize(A)
    with wave.open(io.BytesIO(wav)) as w:  # a valid WAV with correct sizes
        assert w.getnchannels() == 1 and w.getsampwidth() == 2 and w.getnframes() > 0
    samples, rate = wav_to_array(wav)
    duration = len(samples) / rate
    words = len(A.split())
    assert 0.15 * words < duration < 1.0 * words  # 175 wpm ~ 0.34 s/word plus pauses
    rms = float(np.sqrt(np.mean(samples ** 2)))
    assert rms > 0.02
    # speech has pauses and voiced parts: 20 ms frame energies vary widely
    frames = samples[: len(samples) // 441 * 441].reshape(-1, 441)
    energy = np.sqrt((frames ** 2).mean(axis=1))
    assert (energy < 0.1 * energy.max()).mean() > 0.05 and (energy > 0.3 * energy.max()).mean() > 0.2
    # longer text -> longer audio
    assert len(wav_to_array(EspeakBackend().synthesize("Stop."))[0]) < len(samples) / 3


def test_fix_wav_repairs_streamed_header():
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(8000)
        w.writeframes(np.arange(100, dtype="<i2").tobytes())
    data = bytearray(buf.getvalue())
    data[4:8] = data[40:44] = (0x7FFFFFFF).to_bytes(4, "little")  # what espeak-ng --stdout writes
    a, rate = wav_to_array(fix_wav(bytes(data)))
    assert rate == 8000 and len(a) == 100


class FakeResponse:
    status_code = 200

    def __init__(self, payload: bytes):
        self.payload = payload
        self.request = type("R", (), {"headers": {}, "url": "file://fake"})()

    def raise_for_status(self):
        pass

    def iter_lines(self, chunk_size=1024):
        b64 = base64.b64encode(self.payload).decode()
        yield ('[["wrb.fr","jQ1olc","[\\"' + b64 + '\\"]",null,null,null,"generic"]]').encode()


def test_gtts_backend_with_network_call_replaced(monkeypatch):
    import requests

    sent = []
    fake_mp3 = b"\xff\xfb\x90\x64" + bytes(200)

    def fake_send(self, request, **kw):
        sent.append(request)
        return FakeResponse(fake_mp3)

    monkeypatch.setattr(requests.Session, "send", fake_send)
    backend = get_backend("gtts")
    assert isinstance(backend, GTTSBackend) and backend.format == "mp3" and backend.online
    audio = backend.synthesize(A)
    assert audio == fake_mp3
    assert len(sent) == 1 and "translate" in sent[0].url
    body = requests.utils.unquote(sent[0].body)
    assert "Person ahead" in body and json.dumps("en") in body.replace("\\", "")


def test_missing_backend_gives_clear_message_and_silence(monkeypatch, caplog):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    b = get_backend("espeak")
    assert isinstance(b, NullBackend) and "espeak-ng is not installed" in b.reason
    assert "no speech backend available" in caplog.text
    assert b.synthesize(A) == b""
    from clearway.errors import MissingExtraError

    with pytest.raises(MissingExtraError):
        get_backend("espeak", strict=True)
    assert isinstance(get_backend("none"), NullBackend)


# --------------------------------------------------------------------------- worker

class SlowBackend(SpeechBackend):
    name = "slow"

    def __init__(self, delay=0.3):
        self.delay = delay
        self.calls = []
        self.threads = set()
        self.started = threading.Event()

    def synthesize(self, text):
        self.threads.add(threading.get_ident())
        self.started.set()
        time.sleep(self.delay)
        self.calls.append(text)
        return _tone(0.05)


def _tone(seconds, rate=16000):
    t = np.arange(int(seconds * rate)) / rate
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((0.5 * np.sin(2 * np.pi * 440 * t) * 32767).astype("<i2").tobytes())
    return buf.getvalue()


def test_slow_backend_does_not_slow_the_frame_loop():
    backend = SlowBackend(delay=1.0)
    stage = SpeechStage(VoicePolicy(repeat_delay_s=0.0, similarity_threshold=1.01), SpeechWorker(backend))
    per_frame = []
    for i in range(20):  # every frame a new message, 30 fps media time
        r = FrameResult(Frame(np.zeros((8, 8, 3), np.uint8), index=i, timestamp=i / 30),
                        decision=Decision(Action.FORWARD, f"message {i}"))
        t0 = time.perf_counter()
        stage(r)
        per_frame.append(time.perf_counter() - t0)
    # 20 frames of a 1 s backend would take 20 s if it blocked; all 20 calls together take
    # less than one synthesis
    assert sum(per_frame) < 1.0 and max(per_frame) < 0.5
    assert threading.get_ident() not in backend.threads
    stage.worker.wait_idle(5)
    stage.close()
    # latest-only: the first message was in synthesis, the rest superseded except the newest
    assert backend.calls[-1] == "message 19" and len(backend.calls) <= 3
    assert any(why == "superseded" for _, why in stage.worker.dropped)


def test_stale_message_is_dropped_not_spoken_late():
    clock = [0.0]
    backend = SlowBackend(delay=0.0)
    dropped = []
    w = SpeechWorker(backend, stale_after_s=1.0, clock=lambda: clock[0], on_drop=lambda u, why: dropped.append(why))
    with w._cond:  # hold the worker so that the message ages in the slot
        w._slot = (Utterance("old"), 0.0, None)
        clock[0] = 2.0
        w._cond.notify()
    w.wait_idle(2)
    w.close()
    assert backend.calls == [] and dropped == ["stale"]


def test_critical_interrupt_drops_the_one_in_synthesis():
    backend = SlowBackend(delay=0.2)
    w = SpeechWorker(backend)
    w.submit(Utterance(A))
    assert backend.started.wait(5)  # A is being synthesised
    w.submit(Utterance(STOP, Severity.CRITICAL, interrupt=True))
    w.wait_idle(3)
    w.close()
    assert w.spoken == [STOP]
    assert (A, "interrupted") in w.dropped


def test_failing_backend_never_stops_the_worker():
    class Broken(SpeechBackend):
        def synthesize(self, text):
            raise RuntimeError("driver crashed")

    w = SpeechWorker(Broken())
    w.submit(Utterance(A))
    w.wait_idle(2)
    w.close()
    assert "driver crashed" in w.errors[0]


def test_wav_sink_collects_all_utterances(tmp_path):
    sink = WavSink(tmp_path / "guidance.wav", gap_s=0.5)
    sink.add(_tone(0.25, 16000))
    sink.add(_tone(0.5, 8000))  # resampled to 16 kHz
    sink.add(b"")
    path = sink.write()
    a, rate = wav_to_array(path.read_bytes())
    assert rate == 16000 and sink.count == 2
    assert len(a) / rate == pytest.approx(0.25 + 0.5 + 0.5, abs=0.01)


def test_speech_stage_end_to_end_with_espeak_wav(tmp_path):
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (.ci/run installs it)")
    out = tmp_path / "speech.wav"
    cfg = load_config(overrides={"speech": {"enabled": True, "backend": "espeak", "wav": str(out), "hold_s": 0}})
    stage = build(cfg)
    said = []
    for i, text in enumerate([A, A, A, B]):  # 0, 1, 2, 3 s
        # B escalates the blocked situation to CRITICAL: announced at once
        sev = Severity.WARNING if text == A else Severity.CRITICAL
        r = FrameResult(Frame(np.zeros((8, 8, 3), np.uint8), index=i, timestamp=float(i)),
                        decision=Decision(Action.TURN_LEFT, text, severity=sev))
        stage(r)
        said.append(r.extras.get("speech", {}).get("say"))
        stage.worker.wait_idle(5)
    stage.close()
    assert said == [A, None, None, B]
    a, rate = wav_to_array(out.read_bytes())
    assert len(a) / rate > 2.0 and np.sqrt(np.mean(a ** 2)) > 0.02


def test_build_none_when_disabled():
    assert build(load_config()) is None


def test_pyttsx3_backend_in_worker_thread():
    try:
        backend = get_backend("pyttsx3", strict=True)
    except Exception as exc:
        pytest.skip(f"pyttsx3 unavailable: {exc}")
    sink_audio = []

    class Capture(WavSink):
        def add(self, audio, fmt="wav"):
            sink_audio.append(audio)

    w = SpeechWorker(backend, sink=Capture(os.devnull))
    w.submit(Utterance("Path clear."))
    w.wait_idle(10)
    w.close()
    if w.errors:
        pytest.skip(f"pyttsx3 driver failed here: {w.errors[0]}")
    a, rate = wav_to_array(sink_audio[0])
    assert 0.3 < len(a) / rate < 3 and np.sqrt(np.mean(a ** 2)) > 0.01


def test_pipeline_with_reasoning_and_speech_stages():
    from clearway import Detections
    from clearway.pipeline import Pipeline

    cfg = load_config(overrides={
        "speech": {"enabled": True, "backend": "none"},
        "grid": {"enabled": False},  # no grid proposal: the engine's own center_unknown rule decides
        "health": {"enabled": False},  # blank synthetic frames: the frame-health check would say "camera blocked"
        "pipeline": {"extra_stages": [{"group": "perception", "factory": "support.fake_stages:build_centre_person"}]},
    })
    with Pipeline.from_config(cfg) as pipe:
        assert [s.name for s in pipe.groups["reasoning"]] == ["reasoning"]
        assert [s.name for s in pipe.groups["outputs"]][:1] == ["speech"]
        results = [pipe.process(Frame(np.zeros((48, 64, 3), np.uint8), index=i, timestamp=i / 10))
                   for i in range(5)]
    assert all(isinstance(r.detections, Detections) for r in results)
    d = results[0].decision
    assert d.rule == "center_unknown" and d.message == "Person ahead. Distance unknown. Go slowly."
    # "go slowly" is advice while the way is open: the announcement gate does not speak it
    assert not any("speech" in r.extras for r in results)


# --------------------------------------------------------------------------- a slow backend


def test_drop_history_is_bounded_under_a_slow_backend():
    """With a slow backend the list of dropped utterances stays bounded (unbounded, it grew ~1,700 a minute)."""
    backend = SlowBackend(delay=0.5)
    w = SpeechWorker(backend)
    for i in range(3000):  # ~100 s of 30 fps frames, every one a new message
        w.submit(Utterance(f"message {i}"))
    w.close(timeout=2)
    assert len(w.dropped) <= 100 and len(w.spoken) <= 100
    assert w.dropped[-1] == ("message 2998", "superseded")  # the newest kept
    assert w.drop_counts["superseded"] >= 2990  # every drop still counted


def _frame(i, action, message):
    return FrameResult(Frame(np.zeros((8, 8, 3), np.uint8), index=i, timestamp=i / 30),
                       decision=Decision(action, message))


def test_message_of_a_decision_that_moved_on_is_not_spoken():
    """A queued "Path clear." is not spoken once the decision has changed to "Turn left"."""
    backend = SlowBackend(delay=0.3)
    stage = SpeechStage(VoicePolicy(repeat_delay_s=0.0, similarity_threshold=1.01), SpeechWorker(backend))
    stage(_frame(0, Action.FORWARD, "Path clear."))  # being synthesised for 0.3 s
    assert backend.started.wait(5)
    stage(_frame(1, Action.TURN_LEFT, "Turn left."))  # the decision moves on meanwhile
    stage.worker.wait_idle(5)
    stage.close()
    assert stage.worker.spoken == ["Turn left."]
    assert ("Path clear.", "outdated") in stage.worker.dropped


def test_held_back_decision_still_outdates_the_waiting_message():
    """The decision can move without a new utterance (a policy that announces only once it held):
    the worker is told the current decision and drops what belongs to an older one."""
    backend = SlowBackend(delay=0.3)
    stage = SpeechStage(VoicePolicy(repeat_delay_s=0.0, similarity_threshold=1.01), SpeechWorker(backend))
    stage(_frame(0, Action.FORWARD, "Person ahead."))  # in synthesis
    assert backend.started.wait(5)
    stage(_frame(1, Action.FORWARD, "Path clear."))  # waits in the slot
    stage.worker.current(Action.TURN_LEFT)  # the decision moved on, nothing new to say yet
    stage.worker.wait_idle(5)
    stage.close()
    assert "Path clear." not in backend.calls and stage.worker.spoken == []
    assert ("Path clear.", "outdated") in stage.worker.dropped and ("Person ahead.", "outdated") in stage.worker.dropped


def test_stage_marks_the_current_decision_every_frame():
    backend = SlowBackend(delay=0.0)
    stage = SpeechStage(VoicePolicy(repeat_delay_s=0.0, similarity_threshold=1.01), SpeechWorker(backend))
    for i, (action, text) in enumerate([(Action.FORWARD, "Path clear."), (Action.TURN_LEFT, "Turn left.")]):
        stage(FrameResult(Frame(np.zeros((8, 8, 3), np.uint8), index=i, timestamp=i),
                          decision=Decision(action, text)))
        stage.worker.wait_idle(5)
    stage.close()
    assert stage.worker.spoken == ["Path clear.", "Turn left."]
