"""Batch runs and evaluation: serial and on a local Ray (2 workers) give what the serial commands give.

The Ray tests share one local Ray (module fixture, 2 CPUs). Real inputs: the shared walking video
(first frames) and the shared stereo/depth datasets.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from http.server import ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from clearway.batch import plan_inputs
from clearway.batch.report import comparable, write_run_report
from clearway.batch.scheduler import BatchOptions, WorkerSpec, run_batch
from clearway.cli.main import cli
from clearway.config import load_config
from clearway.errors import ClearwayError, ConfigError, InputError

from support.media import mjpeg_handler
from support.paths import shared_path

FRAMES = 16
VOLATILE = {"timings_ms", "wall_time", "run_id", "timings"}


def _frame_records(path: Path) -> list[dict]:
    """The per-frame records of a JSONL log, without wall-clock fields."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        if rec.get("kind") == "frame":
            out.append({k: v for k, v in rec.items() if k not in VOLATILE})
    return out


def _config():
    return load_config(preset="desktop")


@pytest.fixture(scope="module")
def video():
    return str(shared_path("data", "video", "shakib75bd_test_video2.mp4"))


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory, video):
    """A short image folder cut from the walking video (a second, different input)."""
    folder = tmp_path_factory.mktemp("walk_frames")
    cap = cv2.VideoCapture(video)
    for i in range(FRAMES):
        ok, img = cap.read()
        assert ok
        if i % 2 == 0:
            cv2.imwrite(str(folder / f"{i:04d}.jpg"), img)
    cap.release()
    return str(folder)


@pytest.fixture(scope="module")
def model_path(monkeypatch_module):
    models = shared_path("models")
    monkeypatch_module.setenv("CLEARWAY_MODEL_PATH", str(models))
    return models


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


@pytest.fixture(scope="module")
def serial_cli(tmp_path_factory, video, frames_dir, model_path):
    """``clearway run`` on each input: the reference the batch must reproduce."""
    out = tmp_path_factory.mktemp("serial_cli")
    logs = {}
    for name, src in (("video", video), ("frames", frames_dir)):
        log = out / f"{name}.jsonl"
        res = CliRunner().invoke(cli, ["run", src, "--preset", "desktop", "--jsonl", str(log), "--max-frames",
                                       str(FRAMES), "--no-progress", "-q"])
        assert res.exit_code == 0, res.output
        logs[name] = _frame_records(log)
    return logs


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    import logging

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR,
             object_store_memory=128 * 2**20)
    yield ray
    ray.shutdown()


def _spec(**kw):
    return WorkerSpec("run", _config(), {"video": False, "jsonl": True, "max_frames": FRAMES, **kw})


# --------------------------------------------------------------------------- no Ray


def test_plan_inputs_names_are_unique_and_missing_files_are_errors(tmp_path, video):
    items = plan_inputs([video, video, "rtsp://127.0.0.1:8554/cam"])
    assert [i.name for i in items] == ["shakib75bd_test_video2", "shakib75bd_test_video2-2", "127.0.0.1_8554_cam"]
    assert [i.live for i in items] == [False, False, True]
    assert Path(items[0].spec).is_absolute()
    with pytest.raises(InputError, match="not found"):
        plan_inputs([str(tmp_path / "nope.mp4")])
    with pytest.raises(InputError, match="dataset not found"):
        plan_inputs([str(tmp_path / "nope")], datasets=True)
    with pytest.raises(InputError, match="at least one"):
        plan_inputs([])


def test_options_are_checked():
    with pytest.raises(ConfigError, match="address"):
        BatchOptions(address="10.0.0.1:6379")
    with pytest.raises(ConfigError, match="workers"):
        BatchOptions(workers=0)


def test_serial_batch_equals_clearway_run(tmp_path, video, frames_dir, serial_cli):
    items = plan_inputs([video, frames_dir])
    outcomes = run_batch(items, tmp_path, _spec(), BatchOptions(serial=True, progress=False))
    assert [o.status for o in outcomes] == ["ok", "ok"]
    assert _frame_records(tmp_path / items[0].name / "frames.jsonl") == serial_cli["video"]
    assert _frame_records(tmp_path / items[1].name / "frames.jsonl") == serial_cli["frames"]
    assert not (tmp_path / ".partial").exists()
    summary = json.loads((tmp_path / items[0].name / "summary.json").read_text())
    assert summary["frames"] == FRAMES


def test_a_failing_input_is_reported_and_the_others_complete_serial(tmp_path, video, model_path):
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"not a video" * 100)
    items = plan_inputs([str(broken), video])
    outcomes = run_batch(items, tmp_path / "out", _spec(), BatchOptions(serial=True, retries=2, progress=False))
    assert [o.status for o in outcomes] == ["failed", "ok"]
    assert outcomes[0].attempts == 3 and outcomes[0].error
    assert not (tmp_path / "out" / "broken").exists() and not (tmp_path / "out" / ".partial").exists()


def test_run_report_lists_every_input_in_order(tmp_path):
    from clearway.batch.report import ItemOutcome

    outcomes = [ItemOutcome("b", "/b", "ok", 1, summary={"frames": 3, "decisions": {"stop": 3}, "fps": 9.0}),
                ItemOutcome("a", "/a", "failed", 2, error="SourceError: cannot open /a")]
    md = write_run_report(tmp_path, outcomes).read_text()
    assert md.index("| b |") < md.index("| a |")
    assert "2 inputs: 1 ok, 1 failed, 0 cancelled; 3 frames" in md
    assert json.loads((tmp_path / "report.json").read_text())[1]["error"] == "SourceError: cannot open /a"
    assert comparable(outcomes[0].to_dict())["summary"] == {"frames": 3, "decisions": {"stop": 3}}


# --------------------------------------------------------------------------- Ray


def test_ray_batch_equals_serial_and_clearway_run(tmp_path, ray_local, video, frames_dir, serial_cli):
    items = plan_inputs([video, frames_dir])
    ray_out = run_batch(items, tmp_path / "ray", _spec(), BatchOptions(workers=2, progress=False))
    ser_out = run_batch(items, tmp_path / "serial", _spec(), BatchOptions(serial=True, progress=False))
    assert [o.status for o in ray_out] == ["ok", "ok"]
    assert comparable([o.to_dict() for o in ray_out]) == comparable([o.to_dict() for o in ser_out])
    for item, key in zip(items, ("video", "frames")):
        assert _frame_records(tmp_path / "ray" / item.name / "frames.jsonl") == serial_cli[key]
    assert ray_local.is_initialized()  # a Ray the caller started is left running


def test_a_worker_killed_mid_input_is_retried_and_the_batch_completes(tmp_path, ray_local, video, model_path):
    items = plan_inputs([video, video])
    n = 80
    killed: list[int] = []

    def kill_once(name: str, frames: int, pid: int | None) -> None:
        if not killed and name == items[0].name and 0 < frames < n // 2 and pid:
            killed.append(pid)
            os.kill(pid, signal.SIGKILL)

    spec = _spec(progress_every=1, max_frames=n)
    outcomes = run_batch(items, tmp_path, spec, BatchOptions(workers=2, retries=1, progress=False),
                         on_progress=kill_once)
    assert killed, "the test never saw the worker mid-input"
    assert [o.status for o in outcomes] == ["ok", "ok"]
    assert outcomes[0].attempts == 2 and outcomes[1].attempts == 1
    first, second = (_frame_records(tmp_path / i.name / "frames.jsonl") for i in items)
    assert [r["frame"] for r in first] == list(range(n))  # the retry's complete log, nothing of the killed one
    assert first == second
    assert not (tmp_path / ".partial").exists()


def test_a_permanently_failing_input_does_not_stop_the_others_on_ray(tmp_path, ray_local, video):
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(os.urandom(4096))
    items = plan_inputs([video, str(broken)])
    outcomes = run_batch(items, tmp_path / "out", _spec(), BatchOptions(workers=2, retries=1, progress=False))
    assert [o.status for o in outcomes] == ["ok", "failed"]
    assert outcomes[1].attempts == 2 and "SourceError" in outcomes[1].error
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [items[0].name]


def test_ray_batch_eval_equals_clearway_eval(tmp_path, ray_local):
    from clearway.eval.dispatch import evaluate

    datasets = [str(shared_path("data", "stereo", "middlebury2003")),
                str(shared_path("data", "stereo", "kitti_object_000107"))]
    items = plan_inputs(datasets, datasets=True)
    config = load_config()
    spec = WorkerSpec("eval", config, {"eval_kind": "stereo", "limit": 1})
    outcomes = run_batch(items, tmp_path, spec, BatchOptions(workers=2, progress=False))
    assert [o.status for o in outcomes] == ["ok", "ok"]
    serial = [r.to_dict() for d in datasets for r in evaluate("stereo", d, config, limit=1, progress=False)]
    assert comparable([r.to_dict() for o in outcomes for r in o.evals]) == comparable(serial)


# 12 flat grey frames per connection, then it ends: the source must reconnect
_MJPEG = mjpeg_handler(lambda i: np.full((120, 160, 3), (i * 20) % 256, np.uint8), frames_per_connection=12,
                       interval_s=0.03)


def test_ray_workers_see_the_drivers_clearway_settings_set_after_ray_started(tmp_path, ray_local, video,
                                                                              monkeypatch):
    """Settings made after Ray started (a notebook, a test fixture) reach the batch workers: here an
    empty model folder and cache, so the workers must fail naming that cache, not find the model
    through the environment Ray started with (or name the default cache)."""
    empty = tmp_path / "empty"
    (empty / "models").mkdir(parents=True)
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(empty / "models"))
    monkeypatch.setenv("CLEARWAY_CACHE", str(empty / "cache"))
    with pytest.raises(ClearwayError, match="could not start") as err:
        run_batch(plan_inputs([video]), tmp_path / "out", _spec(), BatchOptions(workers=1, progress=False))
    assert str(empty / "cache") in str(err.value)


def test_live_streams_each_get_a_worker_and_reconnect(tmp_path, ray_local, model_path):
    servers = [ThreadingHTTPServer(("127.0.0.1", 0), _MJPEG) for _ in range(2)]
    for s in servers:
        threading.Thread(target=s.serve_forever, daemon=True).start()
    urls = [f"http://127.0.0.1:{s.server_address[1]}/cam{i}.mjpg" for i, s in enumerate(servers)]
    try:
        items = plan_inputs(urls)
        spec = WorkerSpec("run", _config(), {"video": False, "jsonl": True, "max_frames": 20})
        outcomes = run_batch(items, tmp_path, spec, BatchOptions(workers=1, progress=False))
    finally:
        for s in servers:
            s.shutdown()
    assert [o.status for o in outcomes] == ["ok", "ok"]
    for o in outcomes:
        assert o.summary["frames"] == 20  # more than one connection's 12 frames: it reconnected
        assert o.summary["source"]["reopens"] >= 1


def test_cli_batch_run_and_eval_serial(tmp_path, video, model_path):
    res = CliRunner().invoke(cli, ["batch", "run", video, "--out", str(tmp_path / "r"), "--serial", "--no-video",
                                   "--max-frames", "4", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "| shakib75bd_test_video2 | ok | 1 | 4 |" in res.output
    assert (tmp_path / "r" / "report.md").exists()
    cones = str(shared_path("data", "stereo", "middlebury2003"))
    res = CliRunner().invoke(cli, ["batch", "eval", "stereo", cones, str(tmp_path / "missing"), "--out",
                                   str(tmp_path / "e"), "--serial", "--no-progress"])
    assert res.exit_code == 2 and "not found" in res.output
    res = CliRunner().invoke(cli, ["batch", "eval", "stereo", cones, "--out", str(tmp_path / "e"), "--serial",
                                   "--no-progress", "--limit", "1"])
    assert res.exit_code == 0, res.output
    assert "bad" in (tmp_path / "e" / "report.md").read_text().lower()


def test_ctrl_c_stops_the_batch_cleanly(tmp_path, video, model_path):
    """SIGINT to ``clearway batch run``: running inputs finish their frame and are kept, queued ones are
    cancelled, the local Ray it started is stopped (no process left), exit code 130."""
    pytest.importorskip("ray")
    psutil = pytest.importorskip("psutil")
    import subprocess
    import sys

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "clearway.cli.main", "batch", "run", video, video, video, "--out", str(out),
           "--workers", "1", "--no-video", "--max-frames", "600", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "CLEARWAY_MODEL_PATH": str(model_path)})
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((out / ".partial").glob("*/frames.jsonl")):
            time.sleep(0.2)
        assert list((out / ".partial").glob("*/frames.jsonl")), "the batch never started an input"
        time.sleep(1.0)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children, "a local Ray has processes of its own"
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, output
    report = json.loads((out / "report.json").read_text())
    assert [r["status"] for r in report] == ["ok", "cancelled", "cancelled"], output
    assert report[0]["summary"]["stopped_by"] == "batch stop"
    assert 0 < report[0]["summary"]["frames"] < 600
    assert not (out / ".partial").exists()
    _, alive = psutil.wait_procs(children, timeout=15)
    assert not alive, [p.info for p in alive] if hasattr(alive[0], "info") else alive


def test_bench_table_reports_ratio_to_serial():
    from clearway.batch.bench import BatchBenchRow, to_markdown
    from clearway.timing import Stats

    rows = [BatchBenchRow("serial loop", 1, Stats.of([4000, 4200, 3900]), 100, 25.0, 1.0),
            BatchBenchRow("ray, 2 workers", 2, Stats.of([2500, 2600]), 100, 39.2, 0.625)]
    md = to_markdown(rows, 12.3, 4)
    assert "local Ray start-up 12.3 s" in md
    assert "| ray, 2 workers | 2.5 s (2.5-2.6, n=2) | 100 | 39.2 frames/s | 0.62x |" in md
