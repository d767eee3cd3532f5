import pytest

from clearway.bench.micro import io as benchmarks

from support.paths import shared_path


def test_benchmark_rows_structure(monkeypatch):
    shared_path(*benchmarks.VIDEO)
    shared_path(*benchmarks.MODEL)
    monkeypatch.setattr(benchmarks, "_reference", lambda model: lambda image: image.sum())  # cheap stand-in
    monkeypatch.setattr(benchmarks, "measure", lambda fn, runs, warmup: benchmarks.Stats.of(
        [_timed(fn) for _ in range(3)]))
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    rows = {r.name: r for r in benchmarks.run(quick=True)}
    assert list(rows) == ["io.run.pipeline", "io.run.with_io", "io.read", "io.write", "io.process_ref",
                          "io.read+write"]
    loop, plain = rows["io.run.with_io"], rows["io.run.pipeline"]
    assert loop.baseline == "io.run.pipeline" and loop.target_ms == pytest.approx(1.1 * plain.stats.median)
    assert loop.stats.n >= 15 and plain.stats.n == 20
    both, ref = rows["io.read+write"], rows["io.process_ref"]
    assert both.baseline == "io.process_ref" and both.ratio == pytest.approx(ref.stats.median / both.stats.median)
    assert both.target_ms == pytest.approx(0.1 * ref.stats.median)


def _timed(fn):
    import time

    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) * 1e3
