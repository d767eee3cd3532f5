"""Whole-pipeline benchmark: per-stage timings, inference vs end-to-end FPS, memory, model facts.

Definitions (seed 001 §3.3, kept distinct on purpose):

* **inference time**: median of a model's ``<stage>.inference`` sub-timing (ms), the model run alone;
  **inference FPS** = ``1000 / inference time``, per model.
* **latency**: the pipeline's ``total`` per frame (every stage: pre-process, inference,
  post-process, grid, smoothing, fusion, reasoning, outputs), median ms.
* **end-to-end FPS** = measured frames / wall time of the measured loop (frames are decoded and
  resized before the loop, so capture is not part of it).
* **stage / inference**: per frame, a model stage's time over its ``<stage>.inference`` (the model
  run alone: for 8-bit models the stored values in and out), summarised over the frames; what the
  stage adds around its model (pre-/post-processing, checks) is ``ratio - 1``.

Procedure (seed 001 §3.2): warm-up by frame count and/or time (the seed warms up for one minute:
``warmup_s=60``), then ``frames`` measured frames (default 400, as the seed). Timings are the
milliseconds stages record in :attr:`FrameResult.timings`, summarised with
:class:`clearway.timing.Stats` (median, mean, std, p95, min, max).
"""

from __future__ import annotations

import math
import platform
import resource
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..errors import InputError, SourceError
from ..serialise import markdown_table
from ..timing import Stats
from ..types import Frame

DEFAULT_FRAMES = 400
DEFAULT_WARMUP = 20
QUICK_FRAMES = 20
QUICK_WARMUP = 3


# --------------------------------------------------------------------------- frames


def _prepare(image: np.ndarray, config: Config) -> np.ndarray:
    from ..io.sources import prepare_image

    return prepare_image(image, config.source.target_width, config.source.grayscale)


def _needs_stereo(config: Config) -> bool:
    return config.stereo.enabled or config.source.stereo_layout != "none"


def generated_frames(config: Config, count: int = 30, size: tuple[int, int] = (640, 480), seed: int = 0
                     ) -> list[Frame]:
    """Deterministic synthetic frames: textured background with moving boxes (a stereo pair when
    the config is stereo: the right image is the left shifted by a per-box disparity)."""
    rng = np.random.default_rng(seed)
    w, h = size
    base = rng.integers(40, 200, size=(h // 8 + 1, w // 8 + 1, 3), dtype=np.uint8)
    base = np.kron(base, np.ones((8, 8, 1), np.uint8))[:h, :w]
    stereo = _needs_stereo(config)
    frames = []
    for i in range(count):
        left = base.copy()
        right = np.roll(base, -4, axis=1) if stereo else None
        for k in range(3):
            bw, bh = w // 6, h // 3
            x = int((i * (5 + 3 * k) + k * w // 3) % (w - bw))
            y = h // 2 - bh // 4 + 20 * k
            y = min(max(y, 0), h - bh)
            color = (60 * k + 40, 255 - 60 * k, 120)
            left[y:y + bh, x:x + bw] = color
            if right is not None:
                xr = max(0, x - 16 - 8 * k)
                right[y:y + bh, xr:xr + bw] = color
        left = _prepare(left, config)
        if right is not None:
            right = _prepare(right, config)
        frames.append(Frame(left, index=i, timestamp=i / 30.0, right=right, source="generated"))
    return frames


def source_frames(path: str | Path, config: Config, limit: int = 120) -> list[Frame]:
    """Decode up to ``limit`` frames of a video, an image, or a folder of images through
    ``clearway.io.open_source`` (``config.source``: resize, skip, grey, size limit, damage reported).
    Stereo configs need a folder with ``image_2/`` + ``image_3/`` or ``left/`` + ``right/``
    sub-folders, or ``source.stereo_layout = "side_by_side"``."""
    from itertools import islice

    from ..io.sources import open_source

    path = Path(path)
    if not path.exists():
        raise SourceError(f"bench source not found: {path}")
    spec, right = path, None
    if path.is_dir():
        sub = next(((path / a, path / b) for a, b in (("image_2", "image_3"), ("left", "right"))
                    if (path / a).is_dir() and (path / b).is_dir()), None)
        if sub is not None:
            spec, right = sub
        elif _needs_stereo(config) and config.source.stereo_layout != "side_by_side":
            raise SourceError(f"{path}: a stereo config needs image_2/+image_3/ or left/+right/ sub-folders")
    source_cfg = config.source
    if right is None and source_cfg.stereo_layout == "pair":
        source_cfg = source_cfg.model_copy(update={"stereo_layout": "none"})  # refused below as "no right image"
    try:
        with open_source(spec, source_cfg, right=None if right is None else str(right)) as source:
            frames = list(islice(source.frames(), limit))
    except SourceError as exc:
        raise SourceError(f"{path}: no frames could be read ({exc})") from None
    if not frames:
        raise SourceError(f"{path}: no frames could be read")
    if _needs_stereo(config) and any(f.right is None for f in frames):
        raise SourceError(f"{path}: the config is stereo but some frames have no right image")
    return frames


# --------------------------------------------------------------------------- model facts


@dataclass
class ModelFacts:
    """Size, parameter count and MACs of one model file (from ``clearway.models.model_facts``; None = unknown)."""

    section: str
    name: str
    path: str | None
    size_bytes: int | None
    params: int | None
    how: str
    macs: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def model_facts(section: str, name: str) -> ModelFacts:
    """Facts for the model ``name`` (registry name or path) of config section ``section``:
    ``clearway.models.model_facts`` (ONNX initializers / TFLite constant tensors, MACs)."""
    from ..errors import ClearwayError
    from ..models import model_facts as registry_facts
    from ..models import resolve_model

    try:
        path = Path(resolve_model(name))
    except ClearwayError:
        return ModelFacts(section, name, None, None, None, "not resolved")
    try:
        f = registry_facts(path)
    except ClearwayError as exc:
        return ModelFacts(section, name, str(path), path.stat().st_size, None, f"file size only ({exc})")
    how = {".onnx": "onnx initializers", ".tflite": "tflite constant tensors"}.get(path.suffix.lower(), "file size")
    return ModelFacts(section, name, str(path), f.size_bytes, f.parameters, how, f.macs)


def config_models(config: Config) -> list[ModelFacts]:
    out = []
    for section in ("detector", "depth"):
        sec = getattr(config, section)
        if sec.enabled and sec.model:
            out.append(model_facts(section, sec.model))
    return out


# --------------------------------------------------------------------------- running


def _rss_mb() -> float:
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:  # pragma: no cover
        return float("nan")


def _maxrss_mb() -> float:
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 if sys.platform != "darwin" else kb / 2**20


@dataclass
class BenchResult:
    """One config's benchmark (times ms, memory MiB)."""

    label: str
    frames: int
    warmup_frames: int
    warmup_s: float
    wall_s: float
    stages: dict[str, Stats]
    peak_rss_mb: float
    process_maxrss_mb: float
    models: list[ModelFacts] = field(default_factory=list)
    error_frames: int = 0
    first_error: str | None = None
    source: str = "generated"
    frame_size: tuple[int, int] = (0, 0)
    over_inference: dict[str, Stats] = field(default_factory=dict)
    """Per model stage, the per-frame ratio ``<stage> / <stage>.inference`` (see the module notes)."""

    @property
    def latency(self) -> Stats:
        return self.stages.get("total", Stats.of([]))

    @property
    def e2e_fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def inference_ms(self) -> dict[str, float]:
        """Median inference time per model stage (keys ``<stage>.inference``)."""
        return {k: s.median for k, s in self.stages.items() if k.endswith(".inference")}

    @property
    def inference_fps(self) -> dict[str, float]:
        return {k: (1000.0 / v if v > 0 else math.nan) for k, v in self.inference_ms.items()}

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label, "frames": self.frames, "warmup_frames": self.warmup_frames,
            "warmup_s": round(self.warmup_s, 3), "wall_s": round(self.wall_s, 4), "source": self.source,
            "frame_size": list(self.frame_size),
            "latency_ms": self.latency.to_dict(), "e2e_fps": self.e2e_fps,
            "inference_ms": self.inference_ms, "inference_fps": self.inference_fps,
            "stages_ms": {k: s.to_dict() for k, s in self.stages.items()},
            "peak_rss_mb": self.peak_rss_mb, "process_maxrss_mb": self.process_maxrss_mb,
            "models": [m.to_dict() for m in self.models],
            "error_frames": self.error_frames, "first_error": self.first_error,
            "stage_over_inference": {k: s.to_dict() for k, s in self.over_inference.items()},
        }


def bench_pipeline(pipeline: Any, frames: Sequence[Frame], n: int = DEFAULT_FRAMES, warmup: int = DEFAULT_WARMUP,
                   warmup_s: float = 0.0, label: str = "pipeline", models: Iterable[ModelFacts] = ()) -> BenchResult:
    """Warm up (``warmup`` frames and at least ``warmup_s`` seconds), then time ``n`` frames.

    ``frames`` are cycled when fewer than needed; the pipeline is reset after the warm-up so
    temporal state starts fresh for the measured frames.
    """
    if not frames:
        raise InputError("no frames to benchmark")
    if n < 1:
        raise InputError(f"frames must be >= 1, got {n}")
    t_warm = time.perf_counter()
    t_end = t_warm + warmup_s
    i = 0
    while i < warmup or time.perf_counter() < t_end:
        pipeline.process(frames[i % len(frames)])
        i += 1
    warm_elapsed = time.perf_counter() - t_warm
    pipeline.reset()
    samples: dict[str, list[float]] = {}
    ratios: dict[str, list[float]] = {}
    errors, first_error = 0, None
    peak = _rss_mb()
    t0 = time.perf_counter()
    for k in range(n):
        src = frames[k % len(frames)]
        frame = Frame(src.image, index=k, timestamp=k / 30.0, right=src.right, source=src.source)
        result = pipeline.process(frame)
        for key, ms in result.timings.items():
            samples.setdefault(key, []).append(ms)
        for stage, ratio in stage_over_inference(result.timings).items():
            ratios.setdefault(stage, []).append(ratio)
        if result.errors:
            errors += 1
            if first_error is None:
                e = result.errors[0]
                first_error = f"{e.stage}: {e.error_type}: {e.message}"
        if k % 10 == 0:
            peak = max(peak, _rss_mb())
    wall = time.perf_counter() - t0
    peak = max(peak, _rss_mb())
    stages = {key: Stats.of(v) for key, v in samples.items()}
    h, w = frames[0].image.shape[:2]
    return BenchResult(label, n, i, warm_elapsed, wall, stages, peak, _maxrss_mb(), list(models),
                       errors, first_error, frames[0].source, (w, h),
                       {k: Stats.of(v) for k, v in ratios.items()})


def stage_over_inference(timings: dict[str, float]) -> dict[str, float]:
    """``{stage: timings[stage] / timings[stage + ".inference"]}`` of one frame's timings (ms)."""
    out = {}
    for key, ms in timings.items():
        stage = key[: -len(".inference")]
        if key.endswith(".inference") and "." not in stage and ms > 0 and stage in timings:
            out[stage] = timings[stage] / ms
    return out


def bench_config(config: Config, label: str, source: str | Path | None = None, n: int = DEFAULT_FRAMES,
                 warmup: int = DEFAULT_WARMUP, warmup_s: float = 0.0) -> BenchResult:
    """Build the config's pipeline and benchmark it on ``source`` (or on generated frames)."""
    from ..pipeline import Pipeline

    frames = source_frames(source, config) if source is not None else generated_frames(config)
    with Pipeline.from_config(config) as pipe:
        return bench_pipeline(pipe, frames, n, warmup, warmup_s, label, config_models(config))


# --------------------------------------------------------------------------- reporting


def machine_description() -> dict[str, Any]:
    """CPU model, core count, OS, Python and runtime versions (for benchmark tables)."""
    import os

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    d: dict[str, Any] = {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(),
                         "python": sys.version.split()[0]}
    try:
        import onnxruntime

        d["onnxruntime"] = onnxruntime.__version__
    except ImportError:
        pass
    return d


def _stage_order(results: Sequence[BenchResult]) -> list[str]:
    keys: list[str] = []
    for r in results:
        for k in r.stages:
            if k not in keys and k != "total":
                keys.append(k)
    # a stage's sub-timings right after the stage
    tops = [k for k in keys if "." not in k]
    ordered = []
    for t in tops:
        ordered.append(t)
        ordered.extend(k for k in keys if k.startswith(t + "."))
    ordered.extend(k for k in keys if k not in ordered)
    return [*ordered, "total"]


def _f(x: float | None, nd: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{nd}f}"


def _ratio(first: BenchResult, other: BenchResult) -> float:
    a, b = first.latency.median, other.latency.median
    return a / b if b and not math.isnan(b) else math.nan


def _size(b: int | None) -> str:
    if b is None:
        return "-"
    return f"{b / 2**20:.2f} MiB" if b >= 2**20 else f"{b / 1024:.1f} KiB"


def _median(r: BenchResult, key: str) -> float:
    s = r.stages.get(key)
    return s.median if s is not None else math.nan


def summary_rows(results: Sequence[BenchResult]) -> list[list[str]]:
    rows = []
    for r in results:
        inf = ", ".join(f"{k.split('.')[0]} {_f(v, 1)}" for k, v in r.inference_fps.items()) or "-"
        rows.append([r.label, f"{r.frame_size[0]}x{r.frame_size[1]}", _f(r.latency.median), _f(r.latency.p95),
                     _f(r.e2e_fps, 1), inf, _f(_median(r, "detector.postprocess")), _f(_median(r, "grid")),
                     _f(_median(r, "grid.smooth")), _f(r.peak_rss_mb, 0), _f(_ratio(results[0], r), 2)])
    return rows


SUMMARY_HEADER = ["config", "frame", "latency median ms", "latency p95 ms", "end-to-end FPS",
                  "inference FPS", "detector post ms", "grid stage ms", "grid.smooth ms", "peak RSS MiB",
                  "speed vs first"]
MODEL_HEADER = ["config", "section", "model", "size", "params", "MACs", "from"]
OVER_HEADER = ["config", "stage", "stage median ms", "inference median ms", "stage / inference median",
               "p95", "min", "max"]
STAGE_HEADER = ["stage", "median", "mean", "std", "p95", "min", "max"]


def stage_rows(r: BenchResult, order: Sequence[str]) -> list[list[str]]:
    rows = []
    for k in order:
        s = r.stages.get(k)
        if s is None:
            continue
        name = ("  " + k) if "." in k else k
        rows.append([name, _f(s.median), _f(s.mean), _f(s.std), _f(s.p95), _f(s.min), _f(s.max)])
    return rows


def stage_comparison_rows(results: Sequence[BenchResult], order: Sequence[str]) -> list[list[str]]:
    """Per stage, the median of each config, with the ratio ``first / this`` after the first."""
    rows = []
    for k in order:
        row = [k]
        base = results[0].stages.get(k)
        for j, r in enumerate(results):
            s = r.stages.get(k)
            if s is None:
                row.append("-")
            elif j == 0 or base is None or s.median == 0:
                row.append(_f(s.median))
            else:
                row.append(f"{_f(s.median)} ({base.median / s.median:.2f}x)")
        rows.append(row)
    return rows


def over_inference_rows(results: Sequence[BenchResult]) -> list[list[str]]:
    """Per config and model stage: the stage and inference medians and the per-frame ratio's stats."""
    rows = []
    for r in results:
        for stage, s in r.over_inference.items():
            rows.append([r.label, stage, _f(_median(r, stage)), _f(_median(r, stage + ".inference")),
                         f"{s.median:.3f}x", f"{s.p95:.3f}x", f"{s.min:.3f}x", f"{s.max:.3f}x"])
    return rows


def model_rows(results: Sequence[BenchResult]) -> list[list[str]]:
    return [[r.label, m.section, m.name, _size(m.size_bytes), "-" if m.params is None else f"{m.params:,}",
             "-" if m.macs is None else f"{m.macs / 1e9:.2f} G", m.how] for r in results for m in r.models]


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(row, widths)))
            for row in rows]
    return "\n".join(out)


def _notes(results: Sequence[BenchResult]) -> list[str]:
    out = []
    for r in results:
        out.append(f"{r.label}: {r.frames} frames after {r.warmup_frames} warm-up frames ({r.warmup_s:.1f} s), "
                   f"source {r.source}, wall {r.wall_s:.2f} s")
        if r.error_frames:
            out.append(f"{r.label}: {r.error_frames} frames had stage errors (first: {r.first_error})")
    return out


def format_table(results: Sequence[BenchResult]) -> str:
    """The terminal report: summary, per-stage tables (ms) and model facts."""
    order = _stage_order(results)
    parts = [_table(SUMMARY_HEADER, summary_rows(results))]
    for r in results:
        parts.append(f"\n[{r.label}] per-stage timings (ms)\n" + _table(STAGE_HEADER, stage_rows(r, order)))
    if len(results) > 1:
        parts.append("\nstage medians side by side (ms; ratio = first / this)\n"
                     + _table(["stage", *[r.label for r in results]], stage_comparison_rows(results, order)))
    orows = over_inference_rows(results)
    if orows:
        parts.append("\nstage / its inference (per frame)\n" + _table(OVER_HEADER, orows))
    mrows = model_rows(results)
    if mrows:
        parts.append("\nmodels\n" + _table(MODEL_HEADER, mrows))
    parts.append("\n" + "\n".join(_notes(results)))
    return "\n".join(parts)


def to_markdown(results: Sequence[BenchResult], machine: dict[str, Any] | None = None) -> str:
    order = _stage_order(results)
    machine = machine or machine_description()
    parts = ["# clearway bench", "",
             "Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items()), "",
             markdown_table(SUMMARY_HEADER, summary_rows(results)), ""]
    for r in results:
        parts += [f"## {r.label}: per-stage timings (ms)", "", markdown_table(STAGE_HEADER, stage_rows(r, order)), ""]
    if len(results) > 1:
        parts += ["## Stage medians side by side (ms; ratio = first / this)", "",
                  markdown_table(["stage", *[r.label for r in results]], stage_comparison_rows(results, order)), ""]
    orows = over_inference_rows(results)
    if orows:
        parts += ["## Stage / its inference (per frame)", "", markdown_table(OVER_HEADER, orows), ""]
    mrows = model_rows(results)
    if mrows:
        parts += ["## Models", "", markdown_table(MODEL_HEADER, mrows), ""]
    parts += [f"- {n}" for n in _notes(results)]
    return "\n".join(parts) + "\n"


def to_json(results: Sequence[BenchResult], machine: dict[str, Any] | None = None,
            micro: Sequence[Any] = ()) -> dict[str, Any]:
    base = results[0] if results else None
    return {
        "machine": machine or machine_description(),
        "definitions": {
            "latency_ms": "median of the pipeline's per-frame total",
            "e2e_fps": "measured frames / wall time of the measured loop",
            "inference_fps": "1000 / median of <stage>.inference, per model",
            "speed_vs_first": "first config's latency median / this config's",
            "stage_over_inference": "per frame, <stage> ms / <stage>.inference ms, summarised over the frames",
        },
        "configs": [{**r.to_dict(), "speed_vs_first": _ratio(base, r) if base else None} for r in results],
        "micro": [row.to_dict() for row in micro],
    }
