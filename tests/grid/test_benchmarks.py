"""The grid micro-benchmark runs and reports against its per-cell reference (no timing assertion)."""

from clearway.bench.micro import grid as benchmarks


def test_benchmark_rows_quick():
    rows = benchmarks.run(quick=True)
    main = rows[0]
    assert main.name.startswith("grid.project+smooth") and main.target_ms == 0.010
    assert main.baseline and main.ratio and main.stats.n > 0
    call = next(r for r in rows if r.name.startswith("grid.calibration"))
    assert 0 < call.stats.median < main.stats.median and "numpy call" in main.note
    print("\n" + "\n".join(f"{r.name}: median {r.stats.median * 1e3:.2f} us" + (f", {r.ratio:.1f}x reference"
                                                                               if r.ratio else "") for r in rows))
