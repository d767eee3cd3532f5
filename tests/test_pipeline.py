import numpy as np
import pytest

from clearway import Action, Frame
from clearway.config import load_config
from clearway.pipeline import FunctionStage, Pipeline

from support.fake_stages import FakeDepth, FakeDetector, fake_decide, fake_grid


def frames(n):
    return [Frame(np.zeros((32, 32, 3), np.uint8), index=i, timestamp=i / 30) for i in range(n)]


def test_stages_run_in_order_with_timings():
    pipe = Pipeline([FakeDetector()], [FunctionStage("grid", fake_grid)], [FunctionStage("decide", fake_decide)])
    results = list(pipe.run(frames(3)))
    assert len(results) == 3
    for r in results:
        assert r.decision.action is Action.STOP
        assert {"fake_detector", "fake_detector.inference", "grid", "decide", "total"} <= set(r.timings)
        assert all(v >= 0 for v in r.timings.values())


def test_stage_error_recorded_and_fail_safe():
    pipe = Pipeline([FakeDetector(fail_on={1})], [FunctionStage("grid", fake_grid)],
                    [FunctionStage("decide", fake_decide)])
    results = list(pipe.run(frames(3)))
    assert results[0].ok and results[2].ok
    bad = results[1]
    assert bad.errors[0].stage == "fake_detector" and "model hang" in bad.errors[0].message
    assert bad.decision.action is Action.STOP and bad.decision.rule == "fail_safe"
    # the later stages failed too (no detections); all recorded, the loop went on
    assert {e.stage for e in bad.errors} == {"fake_detector", "grid", "decide"}


def test_perception_runs_concurrently():
    slow = [FakeDetector(delay=0.05), FakeDepth(delay=0.05)]
    seq = Pipeline(slow, concurrent=False)
    par = Pipeline(slow, concurrent=True)
    t_seq = min(seq.process(f).timings["total"] for f in frames(3))
    t_par = min(par.process(f).timings["total"] for f in frames(3))
    par.close()
    assert t_par < 0.8 * t_seq


def test_pipeline_from_config_with_extra_stages():
    cfg = load_config(overrides={
        "reasoning": {"enabled": False},
        "pipeline": {"extra_stages": [
            {"group": "perception", "factory": "support.fake_stages:build_fake_detector", "options": {"delay": 0.0}},
            {"group": "mapping", "factory": "support.fake_stages:build_fake_grid"},
            {"group": "reasoning", "factory": "support.fake_stages:build_fake_decide"},
        ]},
    })
    with Pipeline.from_config(cfg) as pipe:
        names = [s.name for s in pipe.stages]
        assert {"fake_detector", "grid", "decide"} <= set(names)
        r = pipe.process(frames(1)[0])
    assert r.decision.action is Action.STOP and "fake_detector" in r.timings


def test_bad_factory():
    from clearway.errors import ConfigError

    cfg = load_config(overrides={"pipeline": {"extra_stages": [{"group": "mapping", "factory": "nope"}]}})
    with pytest.raises(ConfigError, match="package.module:function"):
        Pipeline.from_config(cfg)
