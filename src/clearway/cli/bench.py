"""``clearway bench``: per-stage speed of presets/configs, inference vs end-to-end FPS, memory."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from ..errors import ClearwayError
from ..serialise import markdown_table
from .common import handle_errors


@click.command(name="bench")
@click.option("--preset", "presets", multiple=True, metavar="NAME",
              help="preset to benchmark (repeatable; several run side by side, ratios against the first)")
@click.option("--config", "configs", multiple=True, type=click.Path(dir_okay=False), metavar="FILE",
              help="TOML/YAML config to benchmark (repeatable)")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="override applied to every config")
@click.option("--source", type=click.Path(), default=None,
              help="video, image or image folder (default: generated frames)")
@click.option("--frames", type=click.IntRange(min=1), default=None, help="measured frames (default 400; quick 20)")
@click.option("--warmup", type=click.IntRange(min=0), default=None, help="warm-up frames (default 20; quick 3)")
@click.option("--warmup-s", type=click.FloatRange(min=0), default=0.0,
              help="warm up for at least this many seconds (seed 001 uses 60)")
@click.option("--quick", is_flag=True, help="few frames, quick micro-benchmarks (for CI)")
@click.option("--micro", is_flag=True, help="also run the concept micro-benchmarks")
@click.option("--micro-module", "micro_modules", multiple=True, metavar="CONCEPT",
              help="only these micro-benchmark concepts (repeatable: detect, grid, depth, stereo, reasoning, geometry, "
                   "io); implies --micro")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None, help="write the results as JSON")
@click.option("--markdown", "md_out", type=click.Path(dir_okay=False), default=None,
              help="write the results as Markdown")
@click.option("--report", "report_dir", type=click.Path(file_okay=False), default=None,
              help="write a Markdown report with a timing-breakdown plot into this folder")
@handle_errors
def command(presets, configs, overrides, source, frames, warmup, warmup_s, quick, micro, micro_modules, json_out,
            md_out, report_dir) -> None:
    """Benchmark presets/configs stage by stage (latency, FPS, memory, model facts)."""
    from ..bench import micro as micro_mod
    from ..bench import pipeline_bench as pb
    from ..config import load_config

    n = frames or (pb.QUICK_FRAMES if quick else pb.DEFAULT_FRAMES)
    w = warmup if warmup is not None else (pb.QUICK_WARMUP if quick else pb.DEFAULT_WARMUP)
    jobs = [(p, lambda p=p: load_config(None, p, list(overrides))) for p in presets]
    jobs += [(Path(c).stem, lambda c=c: load_config(c, None, list(overrides))) for c in configs]
    if not jobs:
        jobs = [("default", lambda: load_config(None, None, list(overrides)))]
    results, failures = [], []
    for label, make in jobs:
        try:
            cfg = make()
            results.append(pb.bench_config(cfg, label, source, n, w, warmup_s))
        except ClearwayError as exc:
            failures.append((label, str(exc), 2))
    modules = micro_mod.MODULES
    if micro_modules:
        known = {m.rsplit(".", 1)[-1]: m for m in micro_mod.MODULES}
        unknown = [m for m in micro_modules if m not in known]
        if unknown:
            raise click.BadParameter(f"unknown concept(s) {unknown}; choose from {', '.join(known)}",
                                     param_hint="--micro-module")
        modules, micro = tuple(known[m] for m in micro_modules), True
    micro_result = micro_mod.collect(quick=quick, modules=modules) if micro else None
    machine = pb.machine_description()
    if results:
        click.echo(pb.format_table(results))
    if micro_result is not None:
        click.echo("\nmicro-benchmarks")
        if micro_result.rows:
            click.echo(pb._table(micro_mod.HEADER, micro_mod.rows(micro_result)))
        if micro_result.skipped:
            click.echo("skipped (not built): " + ", ".join(micro_result.skipped))
    if json_out:
        data = pb.to_json(results, machine, [r for _, r in micro_result.rows] if micro_result else ())
        if micro_result is not None:
            data["micro_skipped"] = micro_result.skipped
        data["failed"] = [{"config": lab, "error": msg} for lab, msg, _ in failures]
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps(data, indent=2, default=str), encoding="utf-8")
    if md_out:
        text = pb.to_markdown(results, machine) if results else "# clearway bench\n\nno config ran\n"
        if micro_result is not None and micro_result.rows:
            text += "\n## Micro-benchmarks\n\n" + markdown_table(micro_mod.HEADER, micro_mod.rows(micro_result)) + "\n"
        Path(md_out).parent.mkdir(parents=True, exist_ok=True)
        Path(md_out).write_text(text, encoding="utf-8")
    if report_dir and results:
        from ..eval.report import write_report

        click.echo(f"report: {write_report(report_dir, bench=results, title='clearway bench', machine=machine)}")
    for label, msg, _ in failures:
        click.echo(f"clearway: bench {label}: {msg}", err=True)
    if failures:
        sys.exit(max(code for _, _, code in failures))
