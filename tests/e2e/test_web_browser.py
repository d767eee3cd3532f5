"""End-to-end web tests: the real app and a real headless Chromium, alone in a loopback-only network namespace.

* ``test_live_mode_stays_up_for_a_minute``: 60 s of live mode on Chromium's fake camera. The camera
  video shows still scenes with known decisions and carries a frame counter, so the test knows which
  camera frame the page shows, checks the page's decision against that scene, and measures FPS and
  camera-to-page latency of the processed video. No exception element may ever appear, the
  processed-frame counter must keep rising, speech must follow the voice policy, and no process of
  the app may be left after SIGTERM.
* ``test_upload_mode_in_chromium``: an image, a sidebar change, a refused model path, a video with
  progress and the downloads (the MP4 must be H.264).

``CLEARWAY_SCREENSHOTS=docs/images`` keeps the screenshots; ``CLEARWAY_WEB_DOCS=1`` writes the measured
live figures into docs/web.md (between its ``live-metrics`` markers).
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time
import uuid
from pathlib import Path

import cv2
import numpy as np
import pytest

from support.paths import IN_CI, REPO, TESTS, asset_path, shared_path

pytestmark = pytest.mark.browser

LIVE_SECONDS = 60.0
CAMERA_FPS = 10
SCENE_S = 10.0
STRIP = {"x0": 100, "bw": 20, "y0": 24, "y1": 56, "bits": 10}  # pixels of a 640x360 frame (web_driver.STRIP)


def _need(ok: bool, what: str) -> None:
    if not ok:
        if IN_CI:
            pytest.fail(f"{what} (installed by .ci/run; required under CI=true)")
        pytest.skip(what)


def draw_counter(image: np.ndarray, n: int) -> np.ndarray:
    """Blocks along the top of a 640x360 frame: white, black (sync), 10 bits of ``n`` (MSB first), their complements."""
    out = image.copy()
    value = [(n >> (STRIP["bits"] - 1 - i)) & 1 for i in range(STRIP["bits"])]
    bits = [1, 0, *value, *(1 - b for b in value)]
    x0, bw, y0, y1 = STRIP["x0"], STRIP["bw"], STRIP["y0"], STRIP["y1"]
    out[y0 - 2:y1 + 2, x0 - 4:x0 + bw * len(bits) + 4] = 128
    for i, b in enumerate(bits):
        out[y0:y1, x0 + i * bw + 2:x0 + (i + 1) * bw - 2] = 255 if b else 0
    return out


def scene_images() -> list[np.ndarray]:
    """Still scenes with distinct decisions, robust to video compression (checked at JPEG quality 30).

    An open road (FORWARD), the bus with people across the frame (STOP), and the road with the
    bus and a person filling its right half (TURN_LEFT).
    """
    def fit(img: np.ndarray) -> np.ndarray:
        return cv2.resize(img, (640, 360), interpolation=cv2.INTER_AREA)

    road = fit(cv2.imread(str(shared_path("data", "guidance", "udacity_highway_stills", "solidYellowLeft.jpg"))))
    bus = fit(cv2.imread(str(asset_path("bus.jpg"))))
    right = road.copy()
    right[:, 320:] = bus[:, 160:480]
    return [road, bus, right]


def write_camera(scenes: list[np.ndarray], out: Path) -> int:
    """A Y4M for Chromium's fake camera: each scene for SCENE_S seconds, every frame numbered; its frame count."""
    per = int(SCENE_S * CAMERA_FPS)
    with out.open("wb") as fh:
        fh.write(f"YUV4MPEG2 W640 H360 F{CAMERA_FPS}:1 Ip A1:1 C420jpeg\n".encode())
        for n in range(per * len(scenes)):
            img = draw_counter(scenes[n // per], n)
            fh.write(b"FRAME\n" + cv2.cvtColor(img, cv2.COLOR_BGR2YUV_I420).tobytes())
    return per * len(scenes)


def expected_decisions(scenes: list[np.ndarray], model: Path) -> list[tuple[str, str]]:
    """(action, message) of each scene after the smoothing window, from the same pipeline config offline."""
    from clearway.pipeline import Pipeline
    from clearway.types import Frame
    from clearway.web import render
    from clearway.web.controls import WebSettings, settings_to_config

    cfg = settings_to_config(WebSettings(model=str(model)))
    out = []
    with Pipeline.from_config(cfg) as pipe:
        for img in scenes:
            pipe.reset()
            for i in range(cfg.grid.smoothing_n + 1):
                r = pipe.process(Frame(render.prepare(draw_counter(img, i), cfg.source), index=i))
            out.append((r.decision.action.value.upper(), r.decision.message))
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


class App:
    """``clearway web`` inside the namespace; ``stop()`` sends SIGTERM and returns the PIDs still alive."""

    def __init__(self, netns: str, tmp: Path, sets: list[str]):
        pytest.importorskip("streamlit")
        pytest.importorskip("streamlit_webrtc")
        pytest.importorskip("playwright")
        _need(Path("/usr/bin/chromium").exists(), "Debian's chromium is not installed")
        import psutil

        self.netns, self.port = netns, 8700 + os.getpid() % 200
        self.log_path = tmp / "server.log"
        self.env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "PYTHONUNBUFFERED": "1"}
        args = [a for item in sets for a in ("--set", item)]
        self.log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            ["ip", "netns", "exec", netns, sys.executable, "-m", "clearway.cli.main", "web", "--port", str(self.port),
             *args, "--loopback-ice", "on", *os.environ.get("CLEARWAY_WEB_TEST_ARGS", "").split()],
            stdout=self.log, stderr=subprocess.STDOUT, env=self.env, cwd=REPO,
        )
        self.pids: set[int] = {self.proc.pid}
        probe = f"import socket; socket.create_connection(('127.0.0.1', {self.port}), 1)"
        for _ in range(90):
            if self.proc.poll() is not None:
                break
            if subprocess.run(["ip", "netns", "exec", netns, sys.executable, "-c", probe],
                              capture_output=True).returncode == 0:
                break
            time.sleep(1)
        else:
            self.stop()
            pytest.fail("web server did not come up in 90 s:\n" + self.log_path.read_text()[-3000:])
        if self.proc.poll() is not None:
            pytest.fail("web server exited:\n" + self.log_path.read_text()[-3000:])
        self.pids |= {p.pid for p in psutil.Process(self.proc.pid).children(recursive=True)}
        self.url = f"http://127.0.0.1:{self.port}"

    def drive(self, *args: str, timeout: float) -> dict:
        res = subprocess.run(
            ["ip", "netns", "exec", self.netns, sys.executable, str(TESTS / "support" / "web_driver.py"), *args],
            capture_output=True, text=True, timeout=timeout, env=self.env,
        )
        assert res.returncode == 0, res.stderr[-3000:]
        return json.loads(res.stdout.strip().splitlines()[-1])

    def stop(self) -> list[int]:
        """SIGTERM to ``clearway web`` only (as a service manager does); the PIDs of the app still alive 15 s later."""
        import psutil

        if self.proc.poll() is None:
            self.pids |= {p.pid for p in psutil.Process(self.proc.pid).children(recursive=True)}
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                pass
        left = []
        t_end = time.time() + 5
        for pid in sorted(self.pids):
            while time.time() < t_end:
                try:
                    if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                        break
                except psutil.NoSuchProcess:
                    break
                time.sleep(0.2)
            else:
                left.append(pid)
        for pid in left:  # never leave them running, even when the test fails because of them
            try:
                psutil.Process(pid).kill()
            except psutil.NoSuchProcess:
                pass
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        self.log.close()
        return left

    def log_text(self) -> str:
        return self.log_path.read_text()


def _shots(tmp_path: Path) -> Path:
    shots = Path(os.environ.get("CLEARWAY_SCREENSHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    return shots


def colour_class(rgb: list | None) -> str | None:
    """``green`` / ``amber`` / ``red`` of a mean text colour ``[r, g, b, n]`` (RGB) read from the decision bar."""
    if not rgb or rgb[3] < 20:
        return None
    r, g, _b = rgb[:3]
    if g > 1.3 * r:
        return "green"
    if r > 1.6 * g:
        return "red"
    return "amber" if r > g * 0.9 else None


def colour_class_of_severity(severity: str | None) -> str | None:
    """The colour ``clearway.io.annotate`` draws a decision of this severity in."""
    from clearway.io.annotate import AMBER, GREEN, RED, SEVERITY_COLOURS
    from clearway.types import Severity

    if not severity:
        return None
    bgr = SEVERITY_COLOURS.get(Severity[severity.upper()])
    return {GREEN: "green", AMBER: "amber", RED: "red"}.get(bgr)


def _speech_events(samples: list[dict]) -> list[tuple[float, str]]:
    """(first time seen, sequence number or None, text) of each spoken message, from the page's speech captions."""
    events, seen = [], set()
    for s in samples:
        for cap in s.get("spoken", []):
            m = re.match(r"🔊\s*(?:#(\d+)\s*)?(.*)", cap)
            key = m.group(1) or cap
            if key not in seen:
                seen.add(key)
                events.append((s["t"], int(m.group(1)) if m.group(1) else None, m.group(2).strip()))
    return events


def analyse_live(seen: dict, expected: list[tuple[str, str]], n_frames: int, repeat_delay_s: float) -> dict:
    """Checks on the timed observations of the live driver; a dict of figures and a list of failures."""
    per = n_frames // len(expected)
    samples = seen["samples"]
    failures: list[str] = []
    if seen["exceptions"]:
        failures.append(f"exception element(s) on the page: {seen['exceptions'][:2]}")
    processed = [(s["t"], s["processed"]) for s in samples if "processed" in s]
    if not processed:
        failures.append("no processed-frame counter on the page")
    else:
        for t_start in np.arange(0.0, LIVE_SECONDS - 9.9, 10.0):
            window = [p for t, p in processed if t_start <= t < t_start + 10.0]
            if len(window) < 2 or window[-1] <= window[0]:
                failures.append(f"processed-frame counter did not rise in {t_start:.0f}-{t_start + 10:.0f} s: "
                                f"{window[:1]}…{window[-1:]}")
    # the page's decision against the overlay of the processed frame the video shows: the bar's text colour is
    # the decision's severity (clearway.io.annotate.SEVERITY_COLOURS); stale samples show the fail-safe instead
    checked, agree, stale, mismatches = 0, 0, 0, []
    for s in samples:
        if s.get("shown") is None or s["shown"] >= n_frames or not s.get("decision"):
            continue
        if s.get("stale") or s["decision"].startswith("STOP: Stop. Perception lost"):
            stale += 1
            continue
        page, shown = colour_class_of_severity(s.get("severity")), colour_class(s.get("overlay"))
        if page is None or shown is None:
            continue
        checked += 1
        if page == shown:
            agree += 1
        elif len(mismatches) < 5:
            mismatches.append((s["t"], s["shown"], s["decision"], s.get("severity"), s.get("overlay")))
    if checked < 10:
        failures.append(f"only {checked} samples with the page decision and a readable overlay ({stale} stale)")
    elif agree / checked < 0.8:
        failures.append(f"page decision agreed with the video overlay in {agree}/{checked} samples; e.g. {mismatches}")
    # the decision changes with the scene: per visit of a scene in the shown video, the page's usual action
    visits: list[tuple[int, list[str]]] = []
    for s in samples:
        if s.get("shown") is None or s["shown"] >= n_frames or not s.get("decision") or s.get("stale"):
            continue
        scene = s["shown"] // per
        if not visits or visits[-1][0] != scene:
            visits.append((scene, []))
        visits[-1][1].append(s["decision"].split(":")[0])
    usual = [(sc, max(set(a), key=a.count)) for sc, a in visits if len(a) >= 3]
    changes = [(a, b) for a, b in itertools.pairwise(usual) if a[0] != b[0]]
    if len(changes) < 3:
        failures.append(f"the shown video changed scene only {len(changes)} times: {usual}")
    elif sum(a[1] != b[1] for a, b in changes) < len(changes) / 2:
        failures.append(f"the page's decision did not follow the scene changes: {usual}")
    actions_seen = {a for _, a in usual}
    if len(actions_seen) < 2:
        failures.append(f"the page showed one decision only: {actions_seen}")
    # speech: every spoken message is a decision message; the same message not again before the repeat delay;
    # every decision that stayed on the page was spoken
    events = _speech_events(samples)
    messages = {s["decision"].split(":", 1)[1].strip() for s in samples if s.get("decision") and ":" in s["decision"]}
    messages.add("Stop. Perception lost.")
    for t, _, text in events:
        if text not in messages:
            failures.append(f"spoken {text!r} at {t} s is no decision message")
    for (t1, n1, a), (t2, n2, b) in itertools.pairwise(events):
        consecutive = n1 is None or n2 is None or n2 == n1 + 1  # nothing else was accepted in between
        # times are when the page first showed each caption: acceptance + synthesis + the next page
        # refresh, whose jitter reached 1.2 s in CI; a policy ignoring the delay repeats every frame (~0.25 s)
        if consecutive and a == b and t2 - t1 < repeat_delay_s / 2:
            failures.append(f"{a!r} spoken again after {t2 - t1:.1f} s (repeat delay {repeat_delay_s} s)")
    spoken_msgs = {m for _, _, m in events}
    lasting = {m for m in messages if sum(1 for s in samples if (s.get("decision") or "").endswith(m)) >= 4}
    if not lasting <= spoken_msgs:
        failures.append(f"decisions on the page for 2 s or more never spoken: {sorted(lasting - spoken_msgs)}")
    cam = seen.get("camera") or {}
    remote = [r for r in cam.get("remote", []) if r[0] < n_frames]
    lat = [r[2] for r in remote if r[2] is not None]
    span = (remote[-1][1] - remote[0][1]) / 1000 if len(remote) > 1 else 0.0
    figures = {
        "processed_fps": round((len(remote) - 1) / span, 2) if span > 0 else 0.0,
        "latency_ms_median": round(statistics.median(lat), 1) if lat else None,
        "latency_ms_p90": round(float(np.percentile(lat, 90)), 1) if lat else None,
        "latency_samples": len(lat),
        "camera_frames_seen": cam.get("localFrames"),
        "returned_frames_seen": cam.get("remoteFrames"),
        "distinct_processed_frames": len(remote),
        "page_processed": processed[-1][1] if processed else 0,
        "page_dropped": next((s["dropped"] for s in reversed(samples) if "dropped" in s), None),
        "decision_agreement": f"{agree}/{checked}",
        "scene_visits": usual,
        "stale_samples": f"{stale}/{len(samples)}",
        "spoken": len(events),
        "duration_s": LIVE_SECONDS,
        "dtls": seen.get("dtls"),  # Chromium's transport stats: [dtlsState, tlsVersion] (FEFC = DTLS 1.3)
    }
    if len(lat) < 10:
        failures.append(f"only {len(lat)} latency samples from the processed video (counter unreadable?)")
    return {"figures": figures, "failures": failures, "speech": events[:20]}


def _write_docs(figures: dict, expected: list[tuple[str, str]]) -> None:
    doc = REPO / "docs" / "web.md"
    text = doc.read_text()
    import platform

    import aiortc
    import streamlit

    chromium = subprocess.run(["/usr/bin/chromium", "--version"], capture_output=True, text=True).stdout.strip()
    block = "\n".join([
        "<!-- live-metrics:start (written by tests/test_web_browser.py with CLEARWAY_WEB_DOCS=1) -->",
        f"Measured {time.strftime('%Y-%m-%d')} on this project's 2-core machine ({platform.machine()}, shared with "
        f"other work), {chromium}, streamlit {streamlit.__version__}, aiortc {aiortc.__version__}, "
        f"yolov8n_int8.onnx at 640×360, {LIVE_SECONDS:.0f} s of live mode (1-minute load average at the end "
        f"{os.getloadavg()[0]:.1f} on 2 cores):",
        "",
        "| figure | value |",
        "|---|---|",
        f"| processed frames shown per second (distinct counters in the returned video) | "
        f"{figures['processed_fps']} FPS |",
        f"| camera → processed frame on the page, median | {figures['latency_ms_median']} ms |",
        f"| camera → processed frame on the page, 90th percentile | {figures['latency_ms_p90']} ms |",
        f"| latency samples | {figures['latency_samples']} |",
        f"| page counters at the end: processed / dropped (stale camera frames skipped) | "
        f"{figures['page_processed']} / {figures['page_dropped']} |",
        f"| page decision = decision drawn on the shown processed frame (by its colour; stale samples apart) | "
        f"{figures['decision_agreement']} |",
        f"| samples in the perception-stale STOP state | {figures['stale_samples']} |",
        f"| spoken messages | {figures['spoken']} |",
        f"| Chromium's DTLS transport at the end (`dtlsState`, `tlsVersion`; FEFC = DTLS 1.3, FEFD = 1.2) | "
        f"{figures['dtls']} |",
        "",
        "Scenes and their decisions: " + "; ".join(f"{a} ({m})" for a, m in expected) + ".",
        "<!-- live-metrics:end -->",
    ])
    new, n = re.subn(r"<!-- live-metrics:start.*?<!-- live-metrics:end -->", block, text, flags=re.S)
    if n:
        doc.write_text(new)


def test_live_mode_stays_up_for_a_minute(netns, tmp_path):
    model = shared_path("models", "yolov8n_int8.onnx")
    scenes = scene_images()
    expected = expected_decisions(scenes, model)
    assert len({a for a, _ in expected}) == len(expected), f"scenes must differ in decision: {expected}"
    n_frames = write_camera(scenes, tmp_path / "cam.y4m")
    shots = _shots(tmp_path)
    repeat_delay = 4.0
    extra = os.environ.get("CLEARWAY_WEB_TEST_SET", "").split()  # more --set items, for experiments
    app = App(netns, tmp_path, [f"detector.model={model}", f"speech.repeat_delay_s={repeat_delay}", *extra])
    try:
        # the test process itself is outside the namespace: the app is unreachable from here
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", app.port), 0.5).close()
        seen = app.drive("live", app.url, str(tmp_path / "cam.y4m"), str(shots), str(LIVE_SECONDS),
                         timeout=LIVE_SECONDS + 200)
    finally:
        left = app.stop()
    report = analyse_live(seen, expected, n_frames, repeat_delay)
    print(json.dumps({"expected": expected, **report}, indent=1, ensure_ascii=False))
    (tmp_path / "live.json").write_text(json.dumps(seen))
    log = app.log_text()
    failures = list(report["failures"])
    if left:
        failures.append(f"processes of the app still running after SIGTERM: {left}")
    for bad in ("Traceback", "use_container_width", "StreamlitDuplicateElement"):
        if bad in log:
            failures.append(f"server log has {bad!r}: …{log[log.index(bad) - 200:log.index(bad) + 400]}")
    assert not failures, "\n".join(failures)
    if os.environ.get("CLEARWAY_WEB_DOCS"):
        _write_docs(report["figures"], expected)


def test_upload_mode_in_chromium(netns, tmp_path):
    model = shared_path("models", "yolov8n_int8.onnx")
    image = asset_path("bus.jpg")
    video = tmp_path / "walk.mp4"  # 3 s of the shared walking video, 640x360
    cap = cv2.VideoCapture(str(shared_path("data", "video", "shakib75bd_test_video2.mp4")))
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (640, 360))
    for i in range(90):
        ok, img = cap.read()
        if not ok:
            break
        if i % 3 == 0:
            writer.write(cv2.resize(img, (640, 360)))
    writer.release()
    cap.release()
    shots = _shots(tmp_path)
    app = App(netns, tmp_path, [f"detector.model={model}"])
    try:
        seen = app.drive("upload", app.url, str(image), str(video), str(shots), str(tmp_path), timeout=420)
    finally:
        left = app.stop()
    print(json.dumps(seen, indent=1))
    assert not left, f"processes of the app still running after SIGTERM: {left}"
    assert not seen["exceptions"], seen["exceptions"]
    assert "Traceback" not in app.log_text(), app.log_text()[-3000:]
    assert seen["upload_decision"] and seen["upload_timings"] and seen["upload_grid_6x8"], seen
    assert seen["upload_image"], "the annotated image did not appear"
    assert seen["upload_grid_3x8"], "changing the sidebar grid rows did not change the next processed frame"
    assert seen["video_progress"], "no progress bar while the video was processed"
    assert seen["download_mp4"] and seen["download_jsonl"], seen
    from clearway.web.export import video_codec

    assert video_codec(Path(seen["download_mp4"])) == "h264"
    records = [json.loads(line) for line in Path(seen["download_jsonl"]).read_text().splitlines()]
    assert len(records) == 30 and all("decision" in r for r in records)
    assert (shots / "web_upload.png").exists()
