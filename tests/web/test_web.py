"""Web app logic without a browser: settings -> config, the live worker, the aiortc fixes."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from clearway.config import Config
from clearway.errors import ConfigError
from clearway.pipeline import FunctionStage, Pipeline
from clearway.types import ObstacleGrid
from clearway.web.controls import WebSettings, settings_to_config
from clearway.web.live import LiveProcessor


def test_settings_roundtrip_and_mapping():
    s = WebSettings(model="m.onnx", rows=3, cols=4, smoothing_n=7, conf=0.4, classes=["person"], skip=2,
                    target_width=320, speech_backend="none", repeat_delay_s=2.0)
    cfg = settings_to_config(s)
    assert (cfg.grid.rows, cfg.grid.cols, cfg.grid.smoothing_n) == (3, 4, 7)
    assert cfg.detector.enabled and cfg.detector.model == "m.onnx" and cfg.detector.classes == ["person"]
    assert (cfg.source.skip, cfg.source.target_width) == (2, 320)
    assert not cfg.speech.enabled and cfg.speech.repeat_delay_s == 2.0  # the browser speaks, not the server
    assert WebSettings.from_config(cfg).rows == 3


def test_settings_preset_and_base_overrides():
    cfg = settings_to_config(WebSettings(preset="desktop", model="yolov8n", target_width=0),
                             {"grid": {"max_range_m": 4.0}})
    assert cfg.preset == "desktop" and cfg.grid.max_range_m == 4.0 and cfg.source.target_width is None
    assert not settings_to_config(WebSettings(model=None)).detector.enabled


def test_settings_errors_name_the_key():
    with pytest.raises(ConfigError, match="grid.rows"):
        settings_to_config(WebSettings(rows=0))


def grid_factory(config: Config) -> Pipeline:
    rows, cols = config.grid.rows, config.grid.cols

    def grid(result):
        time.sleep(0.02)
        result.grid = ObstacleGrid(np.zeros((rows, cols), bool))

    return Pipeline(mapping=[FunctionStage("grid", grid)])


def render(result, fps=None):
    out = result.frame.image.copy()
    out[0, 0] = 255
    return out


def wait(cond, timeout=5.0):
    t_end = time.time() + timeout
    while time.time() < t_end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def test_live_processor_drops_stale_frames_and_never_blocks():
    proc = LiveProcessor(Config(), render, pipeline_factory=grid_factory)
    try:
        frame = np.zeros((48, 64, 3), np.uint8)
        t0 = time.perf_counter()
        outs = [proc.submit(frame) for _ in range(50)]  # camera far faster than the 20 ms pipeline
        assert time.perf_counter() - t0 < 0.05, "submit must not wait for processing"
        assert outs[0] is frame  # nothing processed yet: the input comes back
        assert wait(lambda: proc.stats.processed >= 1 and proc._slot is None)
        assert proc.stats.dropped > 0 and proc.stats.processed + proc.stats.dropped == 50
        assert proc.submit(frame)[0, 0, 0] == 255  # the latest annotated frame comes back
    finally:
        proc.close()


def test_live_processor_config_change_applies_to_next_frames():
    proc = LiveProcessor(Config(), render, pipeline_factory=grid_factory)
    try:
        frame = np.zeros((48, 64, 3), np.uint8)
        proc.submit(frame)
        assert wait(lambda: proc.latest_result is not None)
        assert proc.latest_result.grid.rows == 6
        cfg = Config()
        cfg.grid.rows = 3
        proc.update_config(cfg)
        done = threading.Event()
        proc.on_result(lambda r: done.set() if r.grid.rows == 3 else None)
        proc.submit(frame)
        assert done.wait(5) and proc.latest_result.grid.rows == 3
    finally:
        proc.close()


def test_live_processor_keeps_old_pipeline_on_bad_config():
    calls = []

    def factory(config):
        calls.append(config)
        if len(calls) > 1:
            raise ConfigError("bad model")
        return grid_factory(config)

    proc = LiveProcessor(Config(), render, pipeline_factory=factory)
    try:
        proc.update_config(Config())
        assert wait(lambda: proc.stats.last_error is not None)
        assert "bad model" in proc.stats.last_error
        proc.submit(np.zeros((48, 64, 3), np.uint8))
        assert wait(lambda: proc.stats.processed == 1)
    finally:
        proc.close()


def test_webrtc_compat_patches_are_idempotent(monkeypatch):
    pytest.importorskip("aiortc")
    import aioice.ice as ice
    from aiortc import rtcdtlstransport as dt

    from clearway.web import webrtc_compat

    monkeypatch.setattr(ice, "get_host_addresses", ice.get_host_addresses)  # restored after the test
    monkeypatch.setattr(dt.RTCCertificate, "_create_ssl_context", dt.RTCCertificate._create_ssl_context)
    assert webrtc_compat.enable_loopback_ice(force=True)
    assert webrtc_compat.enable_loopback_ice(force=True)
    assert "127.0.0.1" in ice.get_host_addresses(True, False)
    assert ice.get_host_addresses(False, True).count("127.0.0.1") == 0
    before = _handshake_version(dt)
    webrtc_compat.cap_dtls_1_2()
    webrtc_compat.cap_dtls_1_2()
    after = _handshake_version(dt)
    assert after == "DTLSv1.2", (before, after)


@pytest.mark.parametrize(("version", "capped"), [
    ("1.9.0", True), ("1.16.0", True), ("1.16.9", True), ("1.17.0rc1", False), ("1.17.0", False),
    ("1.17.2", False), ("1.18.0", False), ("2.0", False),
])
def test_dtls_cap_only_for_aiortc_before_1_17(version, capped):
    from clearway.web.webrtc_compat import needs_dtls_cap

    assert needs_dtls_cap(version) is capped


def _ssl_dtls13_available() -> bool:
    import re

    from OpenSSL import SSL

    text = SSL.OpenSSL_version(SSL.OPENSSL_VERSION).decode()  # "OpenSSL 4.1.1 1 Dec 2026"
    m = re.search(r"OpenSSL (\d+)\.(\d+)", text)
    return bool(m) and (int(m.group(1)), int(m.group(2))) >= (3, 5)  # OpenSSL 3.5: first with DTLS 1.3


@pytest.mark.parametrize("version", ["1.16.0", "1.17.2"])
def test_webrtc_compat_apply_caps_dtls_by_aiortc_version(monkeypatch, version):
    """aiortc < 1.17 is held at DTLS 1.2; 1.17 and newer keep what OpenSSL offers (DTLS 1.3 with OpenSSL >= 3.5)."""
    pytest.importorskip("aiortc")
    import aioice.ice as ice
    from aiortc import rtcdtlstransport as dt

    from clearway.web import webrtc_compat

    monkeypatch.setattr(ice, "get_host_addresses", ice.get_host_addresses)
    monkeypatch.setattr(dt.RTCCertificate, "_create_ssl_context", dt.RTCCertificate._create_ssl_context)
    state = webrtc_compat.apply("off", version=version)
    assert state == {"dtls_1_2": version == "1.16.0", "loopback_ice": False}
    negotiated = _handshake_version(dt)
    if version == "1.16.0":
        assert negotiated == "DTLSv1.2"
    elif _ssl_dtls13_available():
        assert negotiated == "DTLSv1.3"
    else:
        assert negotiated == "DTLSv1.2"


def test_webrtc_compat_apply_reads_the_installed_version(monkeypatch):
    pytest.importorskip("aiortc")
    from aiortc import rtcdtlstransport as dt

    from clearway.web import webrtc_compat

    monkeypatch.setattr(dt.RTCCertificate, "_create_ssl_context", dt.RTCCertificate._create_ssl_context)
    installed = webrtc_compat.aiortc_version()
    assert webrtc_compat.apply("off")["dtls_1_2"] is webrtc_compat.needs_dtls_cap(installed)


def _handshake_version(dt) -> str:
    """Run an in-memory DTLS handshake between two aiortc contexts; the negotiated version."""
    from OpenSSL import SSL

    a, b = dt.RTCCertificate.generateCertificate(), dt.RTCCertificate.generateCertificate()
    profiles = [dt.SRTP_AES128_CM_SHA1_80]
    client = SSL.Connection(a._create_ssl_context(srtp_profiles=profiles))
    server = SSL.Connection(b._create_ssl_context(srtp_profiles=profiles))
    # aiortc >= 1.17 sets OP_NO_QUERY_MTU on its contexts and gives each connection its datagram size,
    # as RTCDtlsTransport does; without it OpenSSL fails on its first write to the memory BIO
    mtu = getattr(dt, "DTLS_MAX_DATAGRAM_LENGTH", None)
    for conn in (client, server):
        if mtu is not None:
            conn.set_ciphertext_mtu(mtu)
    client.set_connect_state()
    server.set_accept_state()
    for _ in range(20):
        for conn in (client, server):
            try:
                conn.do_handshake()
            except SSL.WantReadError:
                pass
        for src, dst in ((client, server), (server, client)):
            try:
                dst.bio_write(src.bio_read(65536))
            except SSL.WantReadError:
                pass
        try:
            client.do_handshake()
            server.do_handshake()
            break
        except SSL.WantReadError:
            continue
    return client.get_protocol_version_name()


def test_web_command_needs_valid_config():
    from click.testing import CliRunner

    from clearway.cli.main import cli

    res = CliRunner().invoke(cli, ["web", "--set", "grid.rows=0"])
    assert res.exit_code == 2 and "grid.rows" in res.output


# ------------------------------------------------------------------------------------------ the CLI owns its child


def test_web_command_leaves_no_child_after_sigterm(tmp_path):
    """SIGTERM to ``clearway web`` ends the Streamlit child too (it used to be left running, parent PID 1)."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    psutil = pytest.importorskip("psutil")
    pytest.importorskip("streamlit_webrtc")
    fake = tmp_path / "fake" / "streamlit"
    fake.mkdir(parents=True)
    real = Path(pytest.importorskip("streamlit").__file__).parent
    # the real package, with this folder first on its path: only `python -m streamlit` is the stand-in
    (fake / "__init__.py").write_text(f"__path__.append({str(real)!r})\n"
                                      f"exec(compile(open({str(real / '__init__.py')!r}).read(), __file__, 'exec'))\n")
    pidfile = tmp_path / "child.pid"
    # stands in for `python -m streamlit run ...`: records its PID and ignores nothing, like Streamlit's server
    (fake / "__main__.py").write_text(f"import os, time\nopen({str(pidfile)!r}, 'w').write(str(os.getpid()))\n"
                                      "time.sleep(120)\n")
    from support.paths import REPO

    env = {**os.environ, "PYTHONPATH": f"{fake.parent}{os.pathsep}{REPO / 'src'}"}
    cli = subprocess.Popen([sys.executable, "-m", "clearway.cli.main", "web", "--port", "8599"], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait(pidfile.exists, 60), "the child never started"
        assert wait(lambda: pidfile.read_text().strip() != "", 5)
        child = int(pidfile.read_text())
        assert psutil.Process(child).ppid() == cli.pid
        cli.send_signal(signal.SIGTERM)
        cli.wait(20)

        def child_gone() -> bool:
            try:
                return psutil.Process(child).status() == psutil.STATUS_ZOMBIE
            except psutil.NoSuchProcess:
                return True

        gone = wait(child_gone, 15)
        if not gone:
            os.kill(child, signal.SIGKILL)
        assert gone, f"the Streamlit child {child} outlived clearway web"
        assert cli.returncode in (0, 128 + signal.SIGTERM, -signal.SIGTERM)
    finally:
        if cli.poll() is None:
            cli.kill()


def test_run_child_returns_the_child_status():
    import sys

    from clearway.cli.web import run_child

    assert run_child([sys.executable, "-c", "raise SystemExit(3)"]) == 3


# ------------------------------------------------------------------------------------------ sessions


def _walk_frames(n: int, start: int) -> list[np.ndarray]:
    import cv2

    from support.paths import shared_path

    cap = cv2.VideoCapture(str(shared_path("data", "video", "shakib75bd_test_video2.mp4")))
    cap.set(cv2.CAP_PROP_POS_FRAMES, start)
    out = []
    for _ in range(n):
        ok, img = cap.read()
        assert ok
        out.append(cv2.resize(img, (320, 180), interpolation=cv2.INTER_AREA))
    cap.release()
    return out


def _grid_decisions(get_pipeline, streams: dict[str, list[np.ndarray]]) -> dict[str, list[tuple]]:
    """Interleave the streams frame by frame, as concurrent browser sessions do; each stream's smoothed grids."""
    from clearway.types import Frame

    out = {k: [] for k in streams}
    for i in range(max(len(v) for v in streams.values())):
        for k, frames in streams.items():
            r = get_pipeline(k).process(Frame(frames[i], index=i))
            out[k].append(tuple(map(tuple, r.grid.occupancy)))
    return out


def _smoothing_pipeline() -> Pipeline:
    """A stand-in perception (dark pixels are obstacles) and the grid's own majority-vote smoothing."""
    import cv2

    from clearway.grid.smoothing import TemporalSmoother

    smoother = TemporalSmoother(6, 8, n=5)

    def grid(result):
        g = cv2.cvtColor(result.frame.image, cv2.COLOR_BGR2GRAY)
        result.grid = ObstacleGrid(smoother.update(cv2.resize(g, (8, 6), interpolation=cv2.INTER_AREA) < 90))

    return Pipeline(mapping=[FunctionStage("grid", grid)])


def test_sessions_do_not_share_temporal_state():
    """Two sessions interleaved get what each gets alone; one shared pipeline (the old app's) mixes them."""
    from clearway.web.sessions import SessionRegistry

    streams = {"a": _walk_frames(24, 0), "b": _walk_frames(24, 400)}
    alone = {}
    for k, frames in streams.items():
        solo = _smoothing_pipeline()
        alone[k] = _grid_decisions(lambda _k, p=solo: p, {k: frames})[k]
    shared = _smoothing_pipeline()
    mixed = _grid_decisions(lambda _k: shared, streams)
    assert mixed != alone, "the stand-in must show the defect: one pipeline for two sessions mixes them"
    reg = SessionRegistry(max_sessions=4, idle_s=60)
    per_session = _grid_decisions(lambda k: reg.slot(k).get("pipeline", "cfg", _smoothing_pipeline), streams)
    assert per_session == alone
    assert reg.slot("a").peek("pipeline") is not reg.slot("b").peek("pipeline")


def test_session_cap_and_release_of_ended_sessions():
    from clearway.web.sessions import SessionLimitError, SessionRegistry

    closed = []

    class Res:
        def __init__(self, name):
            self.name = name

        def close(self):
            closed.append(self.name)

    alive = {"a", "b"}
    now = [0.0]
    reg = SessionRegistry(max_sessions=2, idle_s=10, is_active=lambda sid: sid in alive, clock=lambda: now[0])
    reg.slot("a").get("pipeline", "k1", lambda: Res("a1"))
    reg.slot("b").get("pipeline", "k1", lambda: Res("b1"))
    with pytest.raises(SessionLimitError, match="web.max_sessions"):
        reg.slot("c")
    reg.slot("a").get("pipeline", "k2", lambda: Res("a2"))  # a config change closes the old pipeline
    assert closed == ["a1"]
    alive.discard("b")  # the tab was closed
    reg.slot("c")
    assert "b1" in closed and len(reg) == 2
    now[0] = 100.0  # both idle: a new session sweeps them
    reg.slot("d")
    assert "a2" in closed and len(reg) == 1


# ------------------------------------------------------------------------------------------ models a visitor may pick


def test_model_choices_only_offer_the_servers_models(tmp_path):
    from clearway.errors import ModelError
    from clearway.web.model_choices import NONE, model_choices

    (tmp_path / "a.onnx").write_bytes(b"x")
    (tmp_path / "notes.txt").write_text("x")
    other = tmp_path / "other"
    other.mkdir()
    (other / "b.tflite").write_bytes(b"x")
    c = model_choices("detect", [str(tmp_path / "a.onnx"), "yolov8n", None], [str(other)])
    assert c.options()[0] == NONE
    assert {"a.onnx", "b.tflite", "yolov8n"} <= set(c.options()) and "notes.txt" not in c.options()
    assert "midas-small" not in c.options()  # a depth model is no detector
    assert c.resolve("a.onnx") == str((tmp_path / "a.onnx").resolve())
    assert c.resolve("yolov8n") == "yolov8n" and c.resolve(NONE) is None
    assert c.label_of(str(tmp_path / "a.onnx")) == "a.onnx"
    # a path, existing or not, gets the same answer: nothing tells a visitor which files exist
    answers = set()
    for probe in ("/etc/passwd", str(tmp_path / "missing.onnx"), str(tmp_path / "a.onnx"), "../a.onnx"):
        with pytest.raises(ModelError) as err:
            c.resolve(probe)
        answers.add(str(err.value))
    assert len(answers) == 1 and "not one of the models this server offers" in answers.pop()


# ------------------------------------------------------------------------------------------ upload limits


def _png_header(w: int, h: int) -> bytes:
    """A PNG with an IHDR of ``w x h`` and one empty IDAT: its header says w x h, decoding it would allocate it all."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b"")


def test_image_limit_is_checked_on_the_header():
    import tracemalloc

    from clearway.web.uploads import UploadError, check_image

    tracemalloc.start()
    with pytest.raises(UploadError, match=r"8000×8000 = 64.0 megapixels.*25.0 MP, web.max_image_pixels"):
        check_image(_png_header(8000, 8000), "big.png", 25_000_000)
    with pytest.raises(UploadError, match=r"huge.png: the image is larger than .*web.max_image_pixels"):
        check_image(_png_header(40000, 40000), "huge.png", 25_000_000)  # past Pillow's own bomb limit
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6, f"the check allocated {peak / 1e6:.0f} MB"
    assert check_image(_png_header(640, 480), "ok.png", 25_000_000) == (640, 480)
    with pytest.raises(UploadError, match="garbage.png: not a readable image"):
        check_image(b"not an image at all", "garbage.png", 25_000_000)


def test_video_plan_checks_size_and_frames_before_decoding(tmp_path):
    import cv2

    from clearway.web.uploads import UploadError, plan_video

    path = tmp_path / "v.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 48))
    for i in range(12):
        w.write(np.full((48, 64, 3), i * 20, np.uint8))
    w.release()
    cap = cv2.VideoCapture(str(path))
    try:
        plan = plan_video(cap, "v.mp4", max_pixels=64 * 48, max_frames=5)
        assert (plan.width, plan.height, plan.frames_in_file, plan.frames_to_process) == (64, 48, 12, 5)
        assert plan.fps == pytest.approx(10.0)
        assert cap.get(cv2.CAP_PROP_POS_FRAMES) == 0  # nothing decoded
        with pytest.raises(UploadError, match=r"v.mp4: 64×48 frames .*web.max_video_pixels"):
            plan_video(cap, "v.mp4", max_pixels=1000, max_frames=5)
    finally:
        cap.release()


# ------------------------------------------------------------------------------------------ downloads


def test_annotated_video_download_is_h264_mp4(tmp_path):
    pytest.importorskip("av")
    import cv2

    from clearway.web.export import H264Writer, video_codec

    w = H264Writer(tmp_path / "out.mp4", fps=12.5)
    for i in range(15):
        w.write(np.full((181, 321, 3), i * 15, np.uint8))  # odd sizes are cropped to even (yuv420p)
    w.close()
    assert video_codec(tmp_path / "out.mp4") == "h264"
    cap = cv2.VideoCapture(str(tmp_path / "out.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 15
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (320, 180)
    cap.release()
    with open(tmp_path / "out.mp4", "rb") as fh:
        assert fh.read(12)[4:8] == b"ftyp"  # an MP4 container


# ------------------------------------------------------------------------------------------ live: stale -> STOP


def test_live_view_turns_to_stop_when_frames_stop():
    from clearway.types import Action, Decision, Severity

    def factory(config):
        def decide(result):
            result.grid = ObstacleGrid(np.zeros((6, 8), bool))
            result.decision = Decision(Action.FORWARD, "Path clear.")

        return Pipeline(reasoning=[FunctionStage("decide", decide)])

    proc = LiveProcessor(Config(), render, pipeline_factory=factory)
    try:
        proc.restart_clock()
        t0 = time.monotonic()
        v = proc.view(stale_after_s=1.0, now=t0 + 0.5)
        assert not v.stale and v.decision is None  # just started: waiting, not yet stale
        v = proc.view(stale_after_s=1.0, now=t0 + 1.5)
        assert v.stale and v.decision.action is Action.STOP and "no camera frame" in v.reason
        proc.submit(np.zeros((48, 64, 3), np.uint8))
        assert wait(lambda: proc.stats.processed == 1)
        v = proc.view(stale_after_s=1.0)
        assert not v.stale and v.decision.action is Action.FORWARD and v.processed == 1
        later = time.monotonic() + 2.0
        v = proc.view(stale_after_s=1.0, now=later)
        assert v.stale and v.decision.action is Action.STOP and v.decision.severity is Severity.CRITICAL
        assert v.decision.rule == "perception_stale" and "stale" in v.reason
    finally:
        proc.close()


# ------------------------------------------------------------------------------------------ speech in the browser


def test_browser_speech_follows_the_voice_policy_off_the_frame_loop():
    from clearway.types import Action, Decision, Severity
    from clearway.web.speech import BrowserSpeech

    class Slow:
        format = "wav"
        reason = None

        def __init__(self):
            self.calls = []

        def synthesize(self, text):
            self.calls.append(text)
            time.sleep(0.2)
            return b"RIFF" + text.encode()

    sp = BrowserSpeech("none", repeat_delay_s=4.0)
    sp.backend, sp.unavailable = Slow(), None
    fwd = Decision(Action.FORWARD, "Path clear.")
    stop = Decision(Action.STOP, "Stop, no free path.", severity=Severity.CRITICAL)
    try:
        t0 = time.perf_counter()
        assert sp.offer(fwd, now=0.0)
        assert time.perf_counter() - t0 < 0.05, "offer must not wait for synthesis"
        assert not sp.offer(fwd, now=1.0)  # same message within the repeat delay: silent
        assert sp.offer(stop, now=1.5)  # a different message: spoken
        assert sp.wait_idle(5)
        assert sp.current.text == "Stop, no free path." and sp.current.seq == 2
        assert sp.offer(stop, now=5.6)  # repeated after the delay
        assert sp.wait_idle(5) and sp.current.seq == 3
    finally:
        sp.close()


def test_browser_speech_retracts_a_failed_message():
    from clearway.types import Action, Decision
    from clearway.web.speech import BrowserSpeech

    class Broken:
        format = "wav"

        def synthesize(self, text):
            raise RuntimeError("no voice")

    sp = BrowserSpeech("none", repeat_delay_s=4.0)
    sp.backend, sp.unavailable = Broken(), None
    try:
        assert sp.offer(Decision(Action.FORWARD, "Path clear."), now=0.0)
        assert sp.wait_idle(5) and sp.current is None and "no voice" in sp.last_error
        assert sp.offer(Decision(Action.FORWARD, "Path clear."), now=0.5)  # may be tried again at once
    finally:
        sp.close()


# ------------------------------------------------------------------------------------------ the app script itself


def _app_test():
    pytest.importorskip("streamlit")
    from streamlit.testing.v1 import AppTest

    from support.paths import REPO

    at = AppTest.from_file(str(REPO / "src" / "clearway" / "web" / "app.py"), default_timeout=120)
    at.session_state["mode"] = "Upload"  # live mode needs a browser (streamlit-webrtc); upload does not
    at.run()
    assert not at.exception, at.exception
    assert not at.error, [e.value for e in at.error]
    return at


def test_app_offers_models_only_as_a_choice():
    """The sidebar had a free text field for the model (any server path); now a choice of the server's models."""
    at = _app_test()
    assert not [t for t in at.sidebar.text_input if "model" in t.label.lower()], "no free-text model path"
    boxes = {s.label: s for s in at.sidebar.selectbox}
    assert "Detector model" in boxes and "Depth model" in boxes
    assert not any(str(o).startswith("/") for o in boxes["Detector model"].options)


def test_app_refuses_a_huge_image_with_a_message(tmp_path):
    """A 40000² PNG used to end in a traceback with source paths in the page."""
    at = _app_test()
    at.file_uploader(key="upload").set_value(("huge.png", _png_header(40000, 40000), "image/png")).run()
    assert not at.exception, at.exception[0].message if at.exception else ""
    errors = " ".join(e.value for e in at.error)
    assert "huge.png" in errors and "web.max_image_pixels" in errors
    assert "Traceback" not in errors and "/src/" not in errors
