import json
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from clearway.bench import micro
from clearway.bench import pipeline_bench as pb
from clearway.cli.main import cli
from clearway.config import load_config
from clearway.errors import InputError, SourceError
from clearway.pipeline import Pipeline

from support.fake_stages import write_config
from support.paths import REPO, TESTS, shared_path


def test_bench_pipeline_stats_and_fps(tmp_path):
    cfg = load_config(write_config(tmp_path / "a.toml"))
    frames = pb.generated_frames(cfg, count=8)
    with Pipeline.from_config(cfg) as pipe:
        r = pb.bench_pipeline(pipe, frames, n=15, warmup=2, label="a")
    assert r.frames == 15 and r.warmup_frames == 2 and r.error_frames == 0
    for key in ("detector", "detector.preprocess", "detector.inference", "detector.postprocess",
                "grid", "grid.project", "grid.smooth", "decide", "total"):
        assert r.stages[key].n == 15, key
    # sub-timings never exceed their stage; the total covers every stage
    assert r.stages["detector.inference"].median <= r.stages["detector"].median
    assert r.latency.median >= r.stages["detector"].median
    assert r.inference_fps["detector.inference"] == pytest.approx(1000 / r.stages["detector.inference"].median)
    assert r.e2e_fps == pytest.approx(15 / r.wall_s)
    # end-to-end FPS can never beat the per-frame latency
    assert r.e2e_fps <= 1000 / r.latency.min * 1.01
    assert r.peak_rss_mb > 10
    d = r.to_dict()
    assert json.dumps(d) and d["stages_ms"]["grid.smooth"]["n"] == 15
    # the stage's overhead over its model, per frame: never below 1 (the inference is inside the stage)
    over = r.over_inference["detector"]
    assert over.n == 15 and over.min >= 1.0 and d["stage_over_inference"]["detector"]["n"] == 15
    assert "stage / its inference" in pb.format_table([r]) and "| a | detector |" in pb.to_markdown([r], {"cpu": "t"})


def test_stage_over_inference_per_frame():
    t = {"detector": 12.0, "detector.inference": 10.0, "detector.preprocess": 1.0, "depth": 3.0,
         "depth.inference": 2.0, "grid": 1.0, "x.y.inference": 1.0, "total": 15.0}
    assert pb.stage_over_inference(t) == {"detector": pytest.approx(1.2), "depth": pytest.approx(1.5)}
    assert pb.stage_over_inference({"depth.inference": 0.0, "depth": 1.0}) == {}


def test_warmup_by_time(tmp_path):
    cfg = load_config(write_config(tmp_path / "a.toml"))
    with Pipeline.from_config(cfg) as pipe:
        r = pb.bench_pipeline(pipe, pb.generated_frames(cfg, count=3), n=2, warmup=0, warmup_s=0.2)
    assert r.warmup_s >= 0.2 and r.warmup_frames >= 1


def test_bench_bad_input(tmp_path):
    cfg = load_config()
    with pytest.raises(InputError, match="no frames"):
        pb.bench_pipeline(Pipeline(), [], n=3)
    with pytest.raises(SourceError, match="not found"):
        pb.source_frames(tmp_path / "nope.mp4", cfg)
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="no frames"):
        pb.source_frames(tmp_path / "empty", cfg)
    stereo = load_config(overrides={"source": {"stereo_layout": "pair"}})
    with pytest.raises(SourceError, match="stereo config needs"):
        pb.source_frames(tmp_path / "empty", stereo)


def test_source_frames_video_and_stereo_folder():
    cfg = load_config(overrides={"source": {"target_width": 320}})
    frames = pb.source_frames(shared_path("data", "video", "shakib75bd_test_video2.mp4"), cfg, limit=5)
    assert len(frames) == 5 and frames[0].image.shape == (180, 320, 3)
    st = load_config(overrides={"source": {"stereo_layout": "pair", "target_width": None}})
    pair = pb.source_frames(shared_path("data", "stereo", "kitti_object_000107"), st)
    assert len(pair) == 1 and pair[0].right.shape == pair[0].image.shape == (375, 1242, 3)
    gen = pb.generated_frames(st, count=2)
    assert gen[0].is_stereo


def test_model_facts_real_models():
    onnx_facts = pb.model_facts("detector", str(shared_path("models", "FastestDet.onnx")))
    assert onnx_facts.size_bytes == 998169 and onnx_facts.how == "onnx initializers"
    assert 200_000 < onnx_facts.params < 300_000  # FastestDet: ~0.24 M parameters (float32, ~1 MB)
    tfl = pb.model_facts("detector", str(shared_path("models", "ssd_mobilenet_v1_coco_quant.tflite")))
    assert tfl.how == "tflite constant tensors"
    # uint8 weights: the parameter count is close to the file size (4.18 MB), MobileNet-v1 SSD ~4 M
    assert 3_000_000 < tfl.params < 4_500_000
    # Ultralytics reports 3,151,904 parameters for YOLOv8n; the graph adds its decode constants (~1 %)
    v8 = pb.model_facts("detector", str(shared_path("models", "yolov8n_int8.onnx")))
    assert v8.params == pytest.approx(3_151_904, rel=0.02)
    missing = pb.model_facts("detector", "no_such_model_xyz")
    assert missing.path is None and missing.how == "not resolved"


def test_tables_markdown_json_and_ratios(tmp_path):
    cfgs = [load_config(write_config(tmp_path / "small.toml", 96)),
            load_config(write_config(tmp_path / "big.toml", 640))]
    results = []
    for label, cfg in zip(("small", "big"), cfgs):
        with Pipeline.from_config(cfg) as pipe:
            results.append(pb.bench_pipeline(pipe, pb.generated_frames(cfg, count=4), n=10, warmup=2, label=label))
    text = pb.format_table(results)
    assert "speed vs first" in text and "detector.postprocess" in text and "grid.smooth" in text
    assert "stage medians side by side" in text
    md = pb.to_markdown(results, {"cpu": "test"})
    assert md.count("## ") >= 3 and "| total |" in md
    data = pb.to_json(results, {"cpu": "test"})
    assert data["configs"][0]["speed_vs_first"] == pytest.approx(1.0)
    ratio = data["configs"][1]["speed_vs_first"]
    assert ratio == pytest.approx(results[0].latency.median / results[1].latency.median)


def test_micro_skips_missing_modules():
    res = micro.collect(quick=True, modules=("clearway.nothing_here.benchmarks",))
    assert res.skipped == ["clearway.nothing_here.benchmarks"] and not res.rows


def test_micro_runs_rows(tmp_path, monkeypatch):
    from clearway.timing import BenchRow, measure

    mod = tmp_path / "fake_micro_bench.py"
    mod.write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    import fake_micro_bench

    fake_micro_bench.run = lambda quick=False: [BenchRow("sum", measure(lambda: sum(range(100)), runs=5, warmup=1),
                                                         target_ms=10.0)]
    res = micro.collect(quick=True, modules=("fake_micro_bench",))
    assert res.rows[0][1].name == "sum" and micro.rows(res)[0][8] == "yes"


def test_cli_bench_quick_with_stand_in_stages(tmp_path):
    cfg = write_config(tmp_path / "standin.toml")
    out_json, out_md = tmp_path / "b.json", tmp_path / "b.md"
    res = CliRunner().invoke(cli, ["bench", "--config", str(cfg), "--config", str(cfg), "--quick", "--frames", "12",
                                   "--micro", "--json", str(out_json), "--markdown", str(out_md)])
    assert res.exit_code == 0, res.output
    assert "[standin] per-stage timings (ms)" in res.output
    for key in ("detector.preprocess", "detector.inference", "detector.postprocess", "grid.project", "grid.smooth"):
        assert key in res.output
    data = json.loads(out_json.read_text())
    assert len(data["configs"]) == 2 and data["configs"][0]["frames"] == 12
    # every concept's micro-benchmark module is collected, in the agreed order
    assert data["micro_skipped"] == []
    modules = list(dict.fromkeys(r.split(".")[0] for r in (row["name"] for row in data["micro"])))
    assert modules[:2] == ["detect", "grid"] and set(modules) >= {"detect", "grid", "depth", "stereo", "reasoning",
                                                                  "io"}
    assert "| detector.inference |" in out_md.read_text().replace("|   detector", "| detector")


def test_cli_bench_quick_on_fixture_models(tmp_path, monkeypatch):
    """``clearway bench --quick`` on real fixture models (registry names resolved from the shared folder),
    two presets side by side: per-stage table incl. detector post-processing and grid smoothing, FPS, ratios."""
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    out_json = tmp_path / "b.json"
    res = CliRunner().invoke(cli, ["bench", "--preset", "mcu", "--preset", "pi", "--quick", "--frames", "8",
                                   "--warmup", "1", "--json", str(out_json)])
    assert res.exit_code == 0, res.output
    assert "[mcu] per-stage timings (ms)" in res.output and "[pi] per-stage timings (ms)" in res.output
    assert "stage medians side by side" in res.output
    data = json.loads(out_json.read_text())
    mcu, pi = data["configs"]
    for c in (mcu, pi):
        assert c["error_frames"] == 0 and c["frames"] == 8
        for key in ("detector.preprocess", "detector.inference", "detector.postprocess", "grid.project", "grid.smooth"):
            assert c["stages_ms"][key]["n"] == 8 and c["stages_ms"][key]["median"] > 0
        assert c["e2e_fps"] > 0 and c["inference_fps"]["detector.inference"] > c["e2e_fps"] * 0.5
        assert c["models"][0]["size_bytes"] > 0 and c["models"][0]["params"] > 0
    assert mcu["frame_size"] == [320, 240] and pi["frame_size"] == [320, 240]  # mcu: FastestDet on QVGA
    assert pi["speed_vs_first"] == pytest.approx(mcu["latency_ms"]["median"] / pi["latency_ms"]["median"])


def test_cli_bench_reports_failures(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid]\nrows = 0\n")
    res = CliRunner().invoke(cli, ["bench", "--config", str(bad), "--quick"])
    assert res.exit_code == 2 and "grid.rows" in res.output


def test_cli_bench_subprocess_end_to_end(tmp_path):
    cfg = write_config(tmp_path / "standin.toml")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO / "src"), str(TESTS)])}
    out = subprocess.run([sys.executable, "-m", "clearway.cli.main", "bench", "--quick", "--config", str(cfg)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "per-stage timings" in out.stdout and "grid.smooth" in out.stdout
    assert np.isfinite(float(out.stdout.split("\n")[2].split()[2]))


def test_cli_bench_micro_module_selects_concepts(tmp_path):
    cfg = write_config(tmp_path / "standin.toml")
    out_json = tmp_path / "b.json"
    res = CliRunner().invoke(cli, ["bench", "--config", str(cfg), "--quick", "--frames", "3",
                                   "--micro-module", "reasoning", "--json", str(out_json)])
    assert res.exit_code == 0, res.output
    assert {row["name"].split(".")[0] for row in json.loads(out_json.read_text())["micro"]} == {"reasoning"}
    bad = CliRunner().invoke(cli, ["bench", "--config", str(cfg), "--quick", "--micro-module", "nope"])
    assert bad.exit_code != 0 and "unknown concept" in bad.output
