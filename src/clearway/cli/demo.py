"""``clearway demo``: the whole system offline, on a generated stereo clip (no camera, no downloads, no weights).

Generates a short synthetic street clip with seed 000 nuisances (camera shake, a distant
object, noise, dropout), writes it as a scene folder, runs the weights-free stereo path
(SGBM -> obstacle map -> distance-aware grid -> smoothing -> decision -> collision warning ->
speech) through :meth:`Pipeline.from_config`, and evaluates the run against the scene's own GT.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

import click

from ..serialise import jsonable
from .common import config_options, handle_errors, load_cli_config

DEFAULT_RANGE_M = 4.0
"""Obstacle range of the demo (grid.max_range_m) unless the config sets one."""


def demo_overrides(scene_folder: Path, out: Path, scene: Any, model: str | None, speech: bool,
                   config: Any = None) -> dict[str, Any]:
    """Config overrides that switch on the stereo path (and the detector with ``model``) for a scene."""
    over: dict[str, Any] = {
        "stereo": {"enabled": True, "calibration": str(scene_folder / "camera.yaml"), "rectified": True},
        "grid": {"rows": scene.rules.rows, "cols": scene.rules.cols, "max_range_m": scene.rules.range_m},
        "collision": {"enabled": True, "speed_mps": scene.camera.speed_mps},
        "output": {"video": str(out / "demo.mp4"), "jsonl": str(out / "demo.jsonl"), "show": False},
        "speech": {"enabled": speech, "play": False, "wav": str(out / "guidance.wav") if speech else None},
    }
    if speech:
        over["speech"]["backend"] = "espeak"
    if config is not None and "video_fps" in type(config.output).model_fields:
        over["output"]["video_fps"] = scene.camera.fps  # play the clip in real time
    if model:
        over["detector"] = {"enabled": True, "model": model}
    return over


def run_demo(out: Path, seconds: float, seed: int, model: str | None, config: Any, *, scenario: str = "street",
             width: int = 640, max_frames: int | None = None, echo=print) -> dict[str, Any]:
    """Generate, run and evaluate; returns the summary dict (also written to ``out/summary.json``).

    ``max_frames`` shortens the clip to at most that many frames (a quick smoke run).
    """
    from ..config import with_overrides
    from ..errors import OutputError
    from ..pipeline import Pipeline
    from ..synthetic import GroundTruthRules, generate_scene, write_scene
    from ..synthetic import scenario as make_scenario
    from ..synthetic.summary import format_summary, summarize

    t_start = time.perf_counter()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the demo output folder {out}: {exc}") from exc
    grid = config.grid
    range_m = grid.max_range_m or DEFAULT_RANGE_M
    # the grid direction rule reacts to anything in the grid's near band, i.e. nearer than the range,
    # so the demo's GT asks the path to be clear over the whole range too
    rules = GroundTruthRules(rows=grid.rows, cols=grid.cols, range_m=range_m, min_share=grid.dense_share,
                             safe_distance_m=range_m)
    base = make_scenario(scenario, seed, nuisances=True)
    height = round(width * base.camera.height / base.camera.width / 2) * 2
    camera = dataclasses.replace(base.camera, width=width, height=height)
    if max_frames is not None:
        seconds = min(seconds, max_frames / camera.fps)
    echo(f"clearway demo: generating a {seconds:g} s '{scenario}' stereo clip ({width}x{height}, "
         f"{camera.fps:g} fps, seed {seed}) ...")
    scene = generate_scene(base, duration_s=seconds, camera=camera, rules=rules)
    scene_folder = write_scene(scene, out / "scene")
    t_gen = time.perf_counter()

    speech = shutil.which("espeak-ng") is not None or shutil.which("espeak") is not None
    cfg = with_overrides(config, demo_overrides(scene_folder, out, scene, model, speech, config))
    echo(f"clearway demo: running the stereo pipeline on {len(scene)} frames"
         f"{' with detector ' + model if model else ''} ...")
    records = []
    with Pipeline.from_config(cfg) as pipe:
        stages = [s.name for s in pipe.stages]
        for frame in scene.stereo_frames():
            records.append(pipe(frame).to_dict())
    t_run = time.perf_counter()

    summary = summarize(scene, records)
    summary["stages"] = stages
    summary["scene"] = {"name": scene.name, "seed": seed, "frames": len(scene), "size": [width, height],
                        "fps": camera.fps, "range_m": rules.range_m, "grid": [rules.rows, rules.cols]}
    summary["seconds"] = {"generate": round(t_gen - t_start, 2), "pipeline": round(t_run - t_gen, 2)}
    files = {"scene": scene_folder, "video": out / "demo.mp4", "log": out / "demo.jsonl",
             "speech": out / "guidance.wav", "summary": out / "summary.json", "report": out / "summary.md"}
    summary["files"] = {k: str(v) for k, v in files.items() if k in ("scene", "summary", "report") or v.exists()}
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=1, allow_nan=False), encoding="utf-8")
    table = format_summary(summary)
    (out / "summary.md").write_text(f"# clearway demo: {scene.name}, seed {seed}\n\n{table}\n", encoding="utf-8")
    summary["seconds"]["total"] = round(time.perf_counter() - t_start, 2)

    echo("")
    echo(table)
    echo("")
    echo(f"stages: {' -> '.join(stages)}")
    echo(f"done in {summary['seconds']['total']:.1f} s (generate {summary['seconds']['generate']:.1f} s, "
         f"pipeline {summary['seconds']['pipeline']:.1f} s). Outputs:")
    for key, path in files.items():
        if Path(path).exists():
            echo(f"  {key:8s} {path}")
        elif key == "speech":
            echo(f"  {key:8s} (none: {'no speech backend' if not speech else 'nothing was spoken'})")
    return summary


@click.command(name="demo")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="demo_out", show_default=True,
              help="output folder")
@click.option("--seconds", type=click.FloatRange(0.2, 60), default=4.0, show_default=True, help="clip length")
@click.option("--seed", type=int, default=0, show_default=True, help="scene seed (layout jitter, textures, nuisances)")
@click.option("--model", default=None, help="also run the detector path with this model (path or cached registry name)")
@click.option("--scenario", type=click.Choice(["street", "corridor", "dropoff"]), default="street", show_default=True)
@click.option("--width", type=click.IntRange(96, 1280), default=640, show_default=True,
              help="image width (height keeps 16:9)")
@click.option("--max-frames", type=click.IntRange(1, None), default=None,
              help="stop after this many frames (a quick smoke run)")
@config_options
@handle_errors
def command(out_dir: str, seconds: float, seed: int, model: str | None, scenario: str, width: int,
            max_frames: int | None, config_path: str | None, preset: str | None, overrides: tuple[str, ...]) -> None:
    """Offline demo on a generated stereo scene (no camera, no weights): video, log, speech, evaluation."""
    config = load_cli_config(config_path, preset, overrides)
    run_demo(Path(out_dir), seconds, seed, model, config, scenario=scenario, width=width, max_frames=max_frames,
             echo=click.echo)
