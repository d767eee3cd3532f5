"""Registry, cache, fetch (file:// and loopback HTTP), verify, facts and the `clearway models` CLI."""

from __future__ import annotations

import hashlib
import http.server
import threading
from dataclasses import replace

import pytest
from click.testing import CliRunner

from clearway.cli.models import command as models_cli
from clearway.errors import ModelError
from clearway.models import REGISTRY, fetch, model_facts, resolve_model, verify
from clearway.models.labels import embedded_names, shipped_labels
from clearway.models.registry import ENTRIES

from support.paths import shared_path


@pytest.fixture
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("CLEARWAY_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("CLEARWAY_MODEL_PATH", raising=False)
    return tmp_path / "cache" / "models"


def _entry(tmp_path, data: bytes, sha: str | None = None):
    src = tmp_path / "src" / "tiny.onnx"
    src.parent.mkdir(parents=True, exist_ok=True)
    src.write_bytes(data)
    e = replace(REGISTRY["clearway-fastestdet"], name="tiny", filename="tiny.onnx", urls=(src.as_uri(),),
                sha256=sha or hashlib.sha256(data).hexdigest(), size=len(data))
    return e, src


def test_fetch_file_url_is_verified_and_atomic(cache, tmp_path):
    data = shared_path("models", "FastestDet.onnx").read_bytes()
    entry, _ = _entry(tmp_path, data)
    path = fetch(entry, progress=False)
    assert path == cache / "tiny.onnx" and path.read_bytes() == data
    assert sorted(p.name for p in cache.iterdir()) == ["tiny.onnx"]  # no .part left
    assert fetch(entry, progress=False) == path  # already there and verified


def test_fetch_checksum_mismatch_leaves_nothing(cache, tmp_path):
    entry, _ = _entry(tmp_path, b"not the model" * 100, sha="0" * 64)
    with pytest.raises(ModelError, match="checksum mismatch.*discarded"):
        fetch(entry, progress=False)
    assert list(cache.iterdir()) == []


class _Truncating(http.server.BaseHTTPRequestHandler):
    def do_GET(self):
        self.send_response(200)
        self.send_header("Content-Length", "100000")
        self.end_headers()
        self.wfile.write(b"x" * 3000)  # then the connection closes: an interrupted download
        self.wfile.flush()

    def log_message(self, *args):
        pass


def test_interrupted_download_leaves_no_half_file(cache, tmp_path):
    server = http.server.HTTPServer(("127.0.0.1", 0), _Truncating)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        entry, _ = _entry(tmp_path, b"y" * 100000)
        url = f"http://127.0.0.1:{server.server_address[1]}/tiny.onnx"
        with pytest.raises(ModelError, match="interrupted"):
            fetch(entry, url=url, progress=False)
        assert list(cache.iterdir()) == []
    finally:
        server.shutdown()


def test_keyboard_interrupt_mid_download_leaves_no_half_file(cache, tmp_path, monkeypatch):
    entry, _ = _entry(tmp_path, b"z" * 300000)
    import clearway.models.cache as mc

    calls = {"n": 0}
    real = mc.hashlib.sha256

    class Boom:
        def __init__(self):
            self.h = real()

        def update(self, b):
            calls["n"] += 1
            if calls["n"] == 2:
                raise KeyboardInterrupt
            self.h.update(b)

        def hexdigest(self):
            return self.h.hexdigest()

    monkeypatch.setattr(mc.hashlib, "sha256", Boom)
    with pytest.raises(KeyboardInterrupt):
        fetch(entry, progress=False)
    assert list(cache.iterdir()) == []


def test_offline_error_says_what_and_where(cache, tmp_path):
    entry = replace(REGISTRY["clearway-yolox-nano"], urls=("http://127.0.0.1:9/yolox_nano.onnx",))
    with pytest.raises(ModelError) as exc:
        fetch(entry, progress=False, timeout=2)
    msg = str(exc.value)
    assert "yolox_nano.onnx" in msg and str(cache / "yolox_nano.onnx") in msg and entry.sha256 in msg
    with pytest.raises(ModelError, match=r"not downloaded: run `clearway models fetch clearway-yolox-nano`"):
        resolve_model("clearway-yolox-nano")


def test_resolve_model_by_name_path_and_model_path(cache, tmp_path, monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    p = resolve_model("clearway-fomo-face")
    assert p == shared_path("models", "fomo_face_detection.tflite")
    assert resolve_model(str(p)) == p
    bad = tmp_path / "m" / "yolox_nano.onnx"
    bad.parent.mkdir()
    bad.write_bytes(b"corrupt")
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(bad.parent))
    with pytest.raises(ModelError, match="checksum mismatch"):
        resolve_model("clearway-yolox-nano")


def test_fixture_entries_match_fixture_files():
    fixtures = [e for e in ENTRIES if e.name.startswith("clearway-")]
    assert len(fixtures) == 8
    for e in fixtures:
        path = shared_path("models", e.filename)
        assert verify(path, e.sha256) == e.sha256 and path.stat().st_size == e.size
    for e in ENTRIES:
        assert e.urls and e.licence and e.family and e.task in ("detect", "depth")


def test_shipped_label_maps_equal_the_fixture_label_files():
    assert shipped_labels("coco80") == shared_path("models", "coco80.txt").read_text().splitlines()
    ssd = shared_path("models", "ssd_mobilenet_v1_coco_labelmap.txt").read_text().splitlines()
    assert shipped_labels("coco91_ssd") == ssd and len(ssd) == 91 and ssd[0] == "???"
    names = embedded_names(shared_path("models", "yolov8n_full_integer_quant.tflite"))
    assert [names[i] for i in range(80)] == shipped_labels("coco80")
    assert embedded_names(shared_path("models", "yolov8n_int8.onnx"))[5] == "bus"


def test_model_facts():
    f = model_facts(shared_path("models", "yolov8n_full_integer_quant.tflite"))
    # published YOLOv8n: 3.2 M parameters, 8.7 GFLOPs at 640 (= ~4.35 G multiply-accumulates)
    assert 3.1e6 < f.parameters < 3.3e6 and 4.2e9 < f.macs < 4.5e9
    assert "int8 quant(scale=0.003921568" in f.inputs[0] and "zero_point=-128" in f.inputs[0]
    o = model_facts(shared_path("models", "yolov8n_int8.onnx"))
    assert abs(o.macs - f.macs) / f.macs < 0.01 and 3.1e6 < o.parameters < 3.3e6
    assert o.metadata["version"] == "8.4.115" and f.size_bytes == 3291442


def test_cli_list_info_verify_fetch(cache, tmp_path, monkeypatch):
    r = CliRunner()
    out = r.invoke(models_cli, ["list"])
    assert out.exit_code == 0 and "yolov8n" in out.output and "depth-anything-v2-small" in out.output
    out = r.invoke(models_cli, ["info", str(shared_path("models", "ssd_mobilenet_v1_coco_quant.tflite"))])
    assert out.exit_code == 0 and "uint8 quant(scale=0.0078125, zero_point=128)" in out.output
    assert "parameters:" in out.output and "MACs:" in out.output
    out = r.invoke(models_cli, ["verify", str(shared_path("models", "FastestDet.onnx"))])
    assert out.exit_code == 0 and out.output.startswith("OK 31cb14c0")
    junk = tmp_path / "FastestDet.onnx"
    junk.write_bytes(b"junk")
    out = r.invoke(models_cli, ["verify", str(junk)])
    assert out.exit_code == 2 and "checksum mismatch" in out.output
    unknown = tmp_path / "truncated.onnx"  # no registry checksum: the load check still catches it
    unknown.write_bytes(shared_path("models", "FastestDet.onnx").read_bytes()[:1024])
    out = r.invoke(models_cli, ["verify", str(unknown)])
    assert out.exit_code == 2 and "cannot load ONNX model" in out.output
    src = shared_path("models", "FastestDet.onnx").as_uri()
    out = r.invoke(models_cli, ["fetch", "clearway-fastestdet", "--url", src])
    assert out.exit_code == 0 and (cache / "FastestDet.onnx").is_file()
    out = r.invoke(models_cli, ["info", "clearway-fastestdet"])
    assert out.exit_code == 0 and "BSD-3-Clause" in out.output
    out = r.invoke(models_cli, ["info", "nope"])
    assert out.exit_code == 2 and "unknown model 'nope'" in out.output


# --------------------------------------------------------------------------- download limits


class _NoLength(http.server.BaseHTTPRequestHandler):
    """Sends part of a file without Content-Length, then closes: a silent truncation."""

    body = b""

    def do_GET(self):
        self.send_response(200)
        self.end_headers()
        self.wfile.write(self.body)
        self.wfile.flush()

    def log_message(self, *args):
        pass


class _Endless(http.server.BaseHTTPRequestHandler):
    """An endless body (no Content-Length): the fetch must stop at its size cap."""

    sent = 0

    def do_GET(self):
        self.send_response(200)
        self.end_headers()
        chunk = b"\0" * 65536
        try:
            for _ in range(100000):  # bounded: 6.5 GB at most, the client gives up long before
                self.wfile.write(chunk)
                type(self).sent += len(chunk)
        except OSError:
            pass

    def log_message(self, *args):
        pass


def _serve(handler):
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/m.onnx"


def test_unpinned_download_is_refused_without_opt_in(cache, tmp_path):
    """An entry without a pinned sha256 refuses to keep a download truncated without Content-Length."""
    model = shared_path("models", "FastestDet.onnx").read_bytes()
    _NoLength.body = model[: len(model) // 3]
    server, url = _serve(_NoLength)
    try:
        entry = replace(REGISTRY["yolov8n"], filename="m.onnx", urls=(url,), sha256=None, size=None)
        with pytest.raises(ModelError, match="no pinned sha256.*--allow-unpinned"):
            fetch(entry, progress=False)
        assert not cache.exists() or list(cache.iterdir()) == []
        # opted in: the truncated file is still refused, because it does not load as a model
        with pytest.raises(ModelError, match="does not load"):
            fetch(entry, progress=False, allow_unpinned=True)
        assert list(cache.iterdir()) == []
        _NoLength.body = model
        path = fetch(entry, progress=False, allow_unpinned=True)
        assert path.read_bytes() == model
    finally:
        server.shutdown()


def test_endless_download_stops_at_the_size_cap(cache, tmp_path):
    """An endless body stops at the size cap (without one, a probe wrote 67 GB)."""
    _Endless.sent = 0
    server, url = _serve(_Endless)
    try:
        entry = replace(REGISTRY["yolov8n"], filename="m.onnx", urls=(url,), sha256=None, size=None)
        with pytest.raises(ModelError, match="more than 2.0 MB"):
            fetch(entry, progress=False, allow_unpinned=True, max_bytes=2_000_000)
        assert list(cache.iterdir()) == []
        assert _Endless.sent < 50_000_000
        pinned = replace(entry, sha256="0" * 64, size=1_000_000)  # a known size caps it just above that size
        with pytest.raises(ModelError, match="more than 1.1 MB"):
            fetch(pinned, progress=False)
    finally:
        server.shutdown()


def test_cli_fetch_unpinned_needs_the_flag(cache, tmp_path, monkeypatch):
    import clearway.models.registry as reg

    src = shared_path("models", "FastestDet.onnx")
    entry = replace(REGISTRY["yolov8n"], name="unpinned-test", filename="u.onnx", urls=(src.as_uri(),), sha256=None)
    monkeypatch.setitem(reg.REGISTRY, "unpinned-test", entry)
    r = CliRunner()
    out = r.invoke(models_cli, ["fetch", "unpinned-test"])
    assert out.exit_code == 2 and "--allow-unpinned" in out.output
    out = r.invoke(models_cli, ["fetch", "unpinned-test", "--allow-unpinned"])
    assert out.exit_code == 0 and "sha256 " + hashlib.sha256(src.read_bytes()).hexdigest() in out.output


def test_unpinned_pt_checkpoint_must_be_a_whole_zip(cache, tmp_path):
    import zipfile

    whole = tmp_path / "w.pt"
    with zipfile.ZipFile(whole, "w") as zf:
        zf.writestr("archive/data/0", bytes(range(256)) * 400)
    data = whole.read_bytes()
    _NoLength.body = data[: len(data) // 2]
    server, url = _serve(_NoLength)
    try:
        entry = replace(REGISTRY["yolov8n"], filename="m.pt", urls=(url,), sha256=None, size=None)
        with pytest.raises(ModelError, match="does not load"):
            fetch(entry, progress=False, allow_unpinned=True)
        _NoLength.body = data
        assert fetch(entry, progress=False, allow_unpinned=True).read_bytes() == data
    finally:
        server.shutdown()
