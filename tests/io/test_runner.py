import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from click.testing import CliRunner

from clearway.config import load_config
from clearway.io.outputs import JsonlSink, OutputsStage, UdpSink, record_schema
from clearway.io.runner import Runner, run
from clearway.io.sources import Source
from clearway.pipeline import Pipeline
from clearway.types import Action

from support.fake_stages import Failing, FakeLive, FakeSource, Sleepy, build_decide, build_grid, standin_toml
from support.media import video_info, write_avi
from support.paths import TESTS, shared_path

VIDEO = ("data", "video", "shakib75bd_test_video2.mp4")


def records(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def check_log(path):
    v = jsonschema.Draft202012Validator(record_schema())
    recs = records(path)
    for r in recs:
        v.validate(r)
    return recs


def cli(*args):
    from clearway.cli.main import cli as group

    return CliRunner().invoke(group, ["run", *map(str, args)])


def test_e2e_cli_yolov8n_standin_on_shared_video(tmp_path):
    video = shared_path(*VIDEO)
    model = shared_path("models", "yolov8n_int8.onnx")
    conf = tmp_path / "standins.toml"
    conf.write_text(standin_toml(model))
    out_mp4, out_jsonl = tmp_path / "out.mp4", tmp_path / "out.jsonl"
    res = cli(video, "--config", conf, "--set", "source.skip=3", "--max-frames", 12, "--grid", "6x8",
              "--video", out_mp4, "--jsonl", out_jsonl, "--no-progress")
    assert res.exit_code == 0, res.output
    assert "frames processed 12" in res.output and "decisions:" in res.output and "detector" in res.output
    assert video_info(out_mp4) == (12, (640, 360))
    recs = check_log(out_jsonl)
    kinds = [r["kind"] for r in recs]
    assert kinds == ["start"] + ["frame"] * 12 + ["summary"]
    frames = recs[1:-1]
    assert [r["frame"] for r in frames] == list(range(0, 36, 3))
    # the first second is the corrugated-iron wall close by: YOLOv8n sees it as a bus / train
    assert sum(len(r["detections"]) for r in frames) >= 6
    coco = set(shared_path("models", "coco80.txt").read_text().split("\n"))
    assert {d["class_name"] for r in frames for d in r["detections"]} <= coco
    assert all(r["decision"]["action"] in ("stop", "forward") and r["grid"]["rows"] == 6 for r in frames)
    assert any(r["decision"]["action"] == "stop" and any(map(any, r["grid"]["cells"])) for r in frames)
    assert recs[-1]["summary"]["frames"] == 12 and recs[-1]["summary"]["stage_ms"]["detector"] > 0


def test_e2e_real_detector_model(tmp_path):
    video = shared_path(*VIDEO)
    model = shared_path("models", "yolov8n_int8.onnx")
    out_mp4, out_jsonl = tmp_path / "out.mp4", tmp_path / "out.jsonl"
    res = cli(video, "--model", model, "--max-frames", 10, "--set", "source.skip=3", "--video", out_mp4,
              "--jsonl", out_jsonl, "--no-progress")
    assert res.exit_code == 0, res.output
    assert video_info(out_mp4) == (10, (640, 360))
    recs = check_log(out_jsonl)
    frames = [r for r in recs if r["kind"] == "frame"]
    assert len(frames) == 10 and sum(len(r["detections"]) for r in frames) >= 3


def standin_pipeline(cfg, *extra_perception):
    from clearway.io.outputs import build as build_outputs

    return Pipeline(list(extra_perception), [build_grid(cfg)], [build_decide(cfg)], [build_outputs(cfg)],
                    config=cfg)


def out_cfg(tmp_path, **pipeline):
    return load_config(overrides={"source": {"target_width": None}, "pipeline": pipeline, "output": {
        "video": str(tmp_path / "o.mp4"), "jsonl": str(tmp_path / "o.jsonl")}})


def test_truncated_file_ends_cleanly_and_keeps_everything(tmp_path):
    path = write_avi(tmp_path / "v.avi", 40)
    data = path.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    cfg = out_cfg(tmp_path)
    summary = run(cut, cfg, pipeline=standin_pipeline(cfg, Failing(fail_on={4})))
    recs = check_log(tmp_path / "o.jsonl")
    frames = [r for r in recs if r["kind"] == "frame"]
    assert 0 < len(frames) == summary.frames < 40
    assert [r["frame"] for r in frames] == list(range(len(frames)))  # nothing lost, in order
    bad = frames[4]
    assert bad["errors"][0]["stage"] == "flaky" and bad["decision"]["rule"] == "fail_safe"
    assert frames[5]["errors"] == []  # the loop went on
    err = [r for r in recs if r["kind"] == "source_error"]
    assert len(err) == 1 and "truncated" in err[0]["message"]
    assert recs[-1]["kind"] == "summary" and recs[-1]["summary"]["stopped_by"] == "source_error"
    assert summary.failed == 1 and summary.source_errors == 1
    assert video_info(tmp_path / "o.mp4")[0] == summary.frames


def test_source_raising_after_n_frames(tmp_path):
    cfg = out_cfg(tmp_path)
    src = FakeSource(n_ok=5)
    with standin_pipeline(cfg) as pipe:
        summary = Runner(src, pipe, handle_signals=False).run()
    recs = check_log(tmp_path / "o.jsonl")
    assert [r["kind"] for r in recs] == ["frame"] * 5 + ["source_error", "summary"]
    assert "sensor died" in recs[5]["message"]
    assert summary.stopped_by == "source_error" and summary.frames == 5
    assert video_info(tmp_path / "o.mp4")[0] == 5


def test_stalling_live_source_triggers_fail_safe_and_recovers(tmp_path):
    import socket

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2)
    cfg = load_config()
    src = Source(lambda: FakeLive(period=0.01, stall_at=6, stall_s=0.7), live=True, name="fake", target_width=None)
    sent = []
    link = UdpSink(f"127.0.0.1:{rx.getsockname()[1]}",
                   encode=lambda g, c, a, f=0: sent.append((g.occupancy.all(), a)) or b"x")
    outputs = OutputsStage(jsonl=JsonlSink(tmp_path / "o.jsonl"), link=link)
    pipe = Pipeline([], [build_grid(cfg)], [build_decide(cfg)], [outputs])
    summary = Runner(src, pipe, stale_after_s=0.2, max_frames=12, handle_signals=False).run()
    src.close()
    pipe.close()
    recs = check_log(tmp_path / "o.jsonl")
    kinds = [r["kind"] for r in recs]
    # the 0.7 s stall gives one fail_safe ... recovered pair (a loaded machine may add short ones)
    j = next(k for k, r in enumerate(recs) if r["kind"] == "recovered" and r["lost_s"] > 0.4)
    i = max(k for k in range(j) if kinds[k] == "fail_safe")
    assert kinds[i - 1] == "frame" and kinds[j + 1] == "frame" and set(kinds[i:j + 1]) == {"fail_safe", "recovered"}
    fs = recs[i]
    assert fs["decision"]["action"] == "stop" and fs["decision"]["rule"] == "perception_lost"
    assert fs["decision"]["message"] == "Stop. Perception lost." and fs["stale_s"] > 0.2
    assert (True, Action.STOP) in sent  # the link got the all-blocked STOP during the stall
    assert summary.fail_safe_events == kinds.count("fail_safe") >= 1 and summary.frames == 12
    rx.close()


def test_model_hang_on_file_triggers_fail_safe(tmp_path):
    path = write_avi(tmp_path / "v.avi", 8)
    cfg = out_cfg(tmp_path, stale_after_s=0.15)
    summary = run(path, cfg, pipeline=standin_pipeline(cfg, Sleepy(0.5, on={3})))
    recs = check_log(tmp_path / "o.jsonl")
    kinds = [r["kind"] for r in recs]
    assert kinds.count("frame") == 8 and "fail_safe" in kinds
    assert any(r["kind"] == "fail_safe" and r["last_frame"] == 2 for r in recs)  # fired while frame 3 hung
    assert summary.fail_safe_events >= 1 and summary.stopped_by == "end"


def test_fail_safe_is_spoken_through_the_speech_stage(tmp_path):
    path = write_avi(tmp_path / "v.avi", 6)
    cfg = load_config(overrides={"source": {"target_width": None}, "pipeline": {"stale_after_s": 0.15}})
    heard = []

    class Speech:
        name = "speech"

        def __call__(self, result):
            heard.append((result.frame.index, round(result.frame.timestamp, 2), result.decision.rule))

    pipe = Pipeline([Sleepy(0.45, on={2})], [build_grid(cfg)], [build_decide(cfg)], [Speech()])
    run(path, cfg, pipeline=pipe)
    lost = [h for h in heard if h[2] == "perception_lost"]
    assert lost and lost[0][0] == 1 and lost[0][1] > 1 / 30  # last fresh frame, clock moved on
    assert [h[0] for h in heard if h[2] != "perception_lost"] == list(range(6))


def test_stale_live_frame_gets_safe_stop(tmp_path):
    cfg = load_config()
    src = Source(lambda: FakeLive(period=0.005), live=True, name="fake", target_width=None)
    results = []
    pipe = Pipeline([Sleepy(0.3, on=None)], [build_grid(cfg)], [build_decide(cfg)])
    Runner(src, pipe, stale_after_s=0.1, max_frames=2, on_result=results.append, handle_signals=False).run()
    src.close()
    assert all(r.decision.rule == "perception_lost" and r.extras["stale_s"] > 0.1 for r in results)
    assert [s.name for s in pipe.groups["outputs"]] == []  # the freshness check is removed after the run


@pytest.mark.parametrize("args, match", [
    (["{tmp}/missing.mp4"], "source not found"),
    (["{tmp}/notes.txt"], "cannot"),
    (["http://127.0.0.1:{port}/v.mjpg"], "unreachable"),
    (["{video}", "--jsonl", "{tmp}/notes.txt/log.jsonl"], "cannot write JSONL"),
    (["{video}", "--video", "{tmp}/notes.txt/o.mp4"], "cannot write video"),
    (["{video}", "--udp", "nohost"], "HOST:PORT"),
    (["{video}", "--grid", "6by8"], "ROWSxCOLS"),
])
def test_cli_bad_inputs_before_processing(tmp_path, args, match):
    import socket

    (tmp_path / "notes.txt").write_text("not a video")
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    video = write_avi(tmp_path / "v.avi", 3)
    res = cli(*[a.format(tmp=tmp_path, port=port, video=video) for a in args], "--quiet")
    assert res.exit_code == 2, res.output
    assert match in res.output
    assert "frames processed" not in res.output


def test_sigterm_finalises_video_and_log(tmp_path):
    video = shared_path(*VIDEO)
    conf = tmp_path / "slow.toml"
    conf.write_text(standin_toml(extra='\n[[pipeline.extra_stages]]\ngroup = "perception"\n'
                                       'factory = "support.fake_stages:build_sleepy"\noptions = { seconds = 0.05 }\n'))
    out_mp4, out_jsonl = tmp_path / "o.mp4", tmp_path / "o.jsonl"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS.parent / "src"), str(TESTS)]))
    proc = subprocess.Popen([sys.executable, "-m", "clearway.cli.main", "run", str(video), "--config", str(conf),
                             "--set", "source.target_width=320", "--video", str(out_mp4), "--jsonl", str(out_jsonl),
                             "--no-progress"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if out_jsonl.exists() and out_jsonl.read_text().count('"kind":"frame"') >= 5:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    recs = check_log(out_jsonl)
    n = sum(r["kind"] == "frame" for r in recs)
    assert 5 <= n < 682
    assert recs[-1]["kind"] == "summary" and recs[-1]["summary"]["stopped_by"] == "signal SIGTERM"
    assert video_info(out_mp4) == (n, (320, 180))
    assert f"frames processed {n}" in out


def test_python_api_parity(tmp_path):
    path = write_avi(tmp_path / "v.avi", 6)
    # no perception stage: only allowed without reasoning (a deciding pipeline that cannot see is refused)
    cfg = load_config(overrides={"source": {"target_width": 80}, "output": {"jsonl": str(tmp_path / "o.jsonl")},
                                 "reasoning": {"enabled": False}})
    summary = run(path, cfg)
    assert summary.frames == 6 and summary.stage_ms["outputs"] >= 0
    frames = [r for r in records(tmp_path / "o.jsonl") if r["kind"] == "frame"]
    assert [r["size"] for r in frames] == [[80, 60]] * 6
    assert np.isfinite(summary.fps)
