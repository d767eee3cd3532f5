"""End-to-end web test: the real app and a real headless Chromium, alone in a loopback-only network namespace."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import cv2
import pytest

from conftest import IN_CI, REPO, asset_path, shared_path

pytestmark = pytest.mark.browser


def _need(ok: bool, what: str) -> None:
    if not ok:
        if IN_CI:
            pytest.fail(f"{what} (installed by .ci/run; required under CI=true)")
        pytest.skip(what)


def _fake_camera(video: Path, out: Path, n: int = 90) -> Path:
    """A Y4M clip for Chromium's fake camera from the first frames of a real video."""
    cap = cv2.VideoCapture(str(video))
    with out.open("wb") as fh:
        fh.write(b"YUV4MPEG2 W640 H360 F15:1 Ip A1:1 C420jpeg\n")
        for _ in range(n):
            ok, img = cap.read()
            if not ok:
                break
            fh.write(b"FRAME\n" + cv2.cvtColor(cv2.resize(img, (640, 360)), cv2.COLOR_BGR2YUV_I420).tobytes())
    cap.release()
    return out


@pytest.fixture
def netns():
    _need(os.geteuid() == 0 and shutil.which("ip") is not None, "needs root and iproute2 for a network namespace")
    name = f"clearway-{uuid.uuid4().hex[:8]}"
    res = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    _need(res.returncode == 0, f"cannot create a network namespace: {res.stderr.strip()}")
    subprocess.run(["ip", "netns", "exec", name, "ip", "link", "set", "lo", "up"], check=True)
    links = subprocess.run(["ip", "netns", "exec", name, "ip", "-o", "link"], capture_output=True, text=True).stdout
    assert [ln.split(":")[1].strip() for ln in links.splitlines()] == ["lo"], "namespace must hold only lo"
    yield name
    subprocess.run(["ip", "netns", "del", name], capture_output=True)


def test_upload_and_live_modes_in_chromium(netns, tmp_path):
    pytest.importorskip("streamlit")
    pytest.importorskip("streamlit_webrtc")
    pytest.importorskip("playwright")
    _need(Path("/usr/bin/chromium").exists(), "Debian's chromium is not installed")
    model = shared_path("models", "yolov8n_int8.onnx")
    image = asset_path("bus.jpg")
    y4m = _fake_camera(shared_path("data", "video", "shakib75bd_test_video2.mp4"), tmp_path / "cam.y4m")
    shots = Path(os.environ.get("CLEARWAY_SCREENSHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)

    extra_sets = [a for item in os.environ.get("CLEARWAY_WEB_TEST_SET", "").split() for a in ("--set", item)]
    port = 8700 + os.getpid() % 200
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "PYTHONUNBUFFERED": "1"}
    log = (tmp_path / "server.log").open("w")
    server = subprocess.Popen(
        ["ip", "netns", "exec", netns, sys.executable, "-m", "clearway.cli.main", "web", "--port", str(port),
         "--set", f"detector.model={model}", *extra_sets, "--loopback-ice", "on"],
        stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO,
    )
    try:
        probe = f"import socket; socket.create_connection(('127.0.0.1', {port}), 1)"
        def up() -> bool:
            return subprocess.run(["ip", "netns", "exec", netns, sys.executable, "-c", probe],
                                  capture_output=True).returncode == 0

        for _ in range(60):
            if up() or server.poll() is not None:
                break
            time.sleep(1)
        if server.poll() is not None or not up():
            pytest.fail("web server did not start:\n" + (tmp_path / "server.log").read_text()[-3000:])
        # the test process itself is outside the namespace: the app is unreachable from here
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", port), 0.5).close()
        drive = subprocess.run(
            ["ip", "netns", "exec", netns, sys.executable, str(REPO / "tests" / "web_driver.py"),
             f"http://127.0.0.1:{port}", str(image), str(y4m), str(shots)],
            capture_output=True, text=True, timeout=420, env=env,
        )
        assert drive.returncode == 0, drive.stderr[-3000:]
        seen = json.loads(drive.stdout.strip().splitlines()[-1])
    finally:
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()
    server_log = (tmp_path / "server.log").read_text()
    assert "Traceback" not in server_log, server_log[-3000:]
    print(json.dumps(seen, indent=1))
    assert seen["upload_decision"] and seen["upload_timings"] and seen["upload_grid_6x8"], seen
    assert seen["upload_image"], "the annotated image did not appear"
    assert seen["upload_grid_3x8"], "changing the sidebar grid rows did not change the next processed frame"
    assert seen["live_video"], "no processed video frames came back from the app"
    assert seen["live_decision"] and seen["live_processed"], seen
    assert (shots / "web_upload.png").exists() and (shots / "web_live.png").exists()
