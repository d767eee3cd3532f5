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


def test_webrtc_compat_patches_are_idempotent():
    pytest.importorskip("aiortc")
    import aioice.ice as ice
    from aiortc import rtcdtlstransport as dt

    from clearway.web import webrtc_compat

    original = ice.get_host_addresses
    try:
        assert webrtc_compat.enable_loopback_ice(force=True)
        assert webrtc_compat.enable_loopback_ice(force=True)
        assert "127.0.0.1" in ice.get_host_addresses(True, False)
        assert ice.get_host_addresses(False, True).count("127.0.0.1") == 0
    finally:
        ice.get_host_addresses = original
    before = _handshake_version(dt)
    webrtc_compat.cap_dtls_1_2()
    webrtc_compat.cap_dtls_1_2()
    after = _handshake_version(dt)
    assert after == "DTLSv1.2", (before, after)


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
