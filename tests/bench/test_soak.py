"""The soak tool: a short bounded run of the pi preset on the shared walking video, with faults."""

import csv
import json

from clearway.bench.soak import main, run_soak, summarise

from support.paths import shared_path


def test_short_fault_soak_sends_stop_within_1s_of_every_fault(tmp_path, monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    video = shared_path("data", "video", "shakib75bd_test_video2.mp4")
    res = run_soak(str(video), preset="pi", minutes=0.4, out_dir=tmp_path, faults=True, fault_every_s=4.0,
                   stall_s=1.5, error_s=0.6, sample_s=2.0, overrides=["pipeline.stale_after_s=0.4"], progress=False)
    assert res["error"] is None and res["frames"] > 20
    kinds = [f["kind"] for f in res["faults"]]
    assert kinds[:4] == ["stall", "model_error", "disk_full", "disk_full_stall"]
    assert all(f["stop_latency_s"] is not None and f["stop_latency_s"] <= 1.0 for f in res["faults"]), res["faults"]
    link = res["link"]
    assert link["streams"] == 1 and link["counter_not_increasing"] == 0 and link["bad"] == 0 and link["final"] == 1
    assert any("No space left on device" in d for d in res["outputs_disabled"])
    assert res["run"]["fail_safe_events"] >= 2 and res["run"]["stopped_by"] == "soak time"
    saved = json.loads((tmp_path / "soak.json").read_text())
    assert saved["faults"] == res["faults"]
    rows = list(csv.DictReader(open(tmp_path / "samples.csv")))
    assert len(rows) >= 5 and float(rows[-1]["rss_mib"]) > 0


def test_summarise_slope_and_cli_bound(tmp_path):
    samples = [{"t_s": t, "rss_mib": 100 + t / 3600, "threads_py": 8, "threads_os": 16, "fds": 14}
               for t in range(0, 1800, 10)]
    s = summarise(samples, warmup_s=180)
    assert abs(s["rss_slope_mib_per_h"] - 1.0) < 1e-6 and s["threads_py"] == {"min": 8, "max": 8, "first": 8,
                                                                               "last": 8}
    try:
        main(["video.mp4"])  # --minutes is mandatory: every soak is bounded
    except SystemExit as exc:
        assert exc.code == 2
    else:
        raise AssertionError("--minutes must be required")
