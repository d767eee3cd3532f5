"""What one worker does with one work item, with no Ray in sight (the Ray actors wrap these classes).

A :class:`RunWorker` builds the pipeline (models loaded) **once** and runs input after input through it,
resetting its temporal state (smoothing windows, tracks, hysteresis) before each, so every input gets the
results a fresh ``clearway run`` would give. Each input's outputs are written into
``OUT/.partial/<name>.<attempt>.<id>/`` and moved to ``OUT/<name>/`` in one rename once complete, so a
failed or retried attempt never leaves half-written files under ``OUT/<name>/``.
An :class:`EvalWorker` scores one dataset with :func:`clearway.eval.dispatch.evaluate`, as ``clearway eval``.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .inputs import BatchInput
from .report import ItemOutcome

PARTIAL = ".partial"
ProgressFn = Callable[[str, int], None]


def partial_dir(out_dir: Path, name: str, attempt: int) -> Path:
    """A fresh private folder for one attempt at one input."""
    return Path(out_dir) / PARTIAL / f"{name}.{attempt}.{uuid.uuid4().hex[:8]}"


def discard_partials(out_dir: Path, name: str, attempt: int | None = None) -> None:
    """Remove what an attempt (``attempt=None``: every attempt) at ``name`` left in ``OUT/.partial``."""
    root = Path(out_dir) / PARTIAL
    pattern = f"{name}.{attempt}.*" if attempt is not None else f"{name}.*"
    for path in root.glob(pattern):
        shutil.rmtree(path, ignore_errors=True)
    try:
        root.rmdir()  # only when empty
    except OSError:
        pass


def publish(tmp: Path, final: Path) -> None:
    """Move the finished folder ``tmp`` to ``final`` (replacing an older result) with renames only."""
    final = Path(final)
    if final.exists():
        old = final.with_name(f".{final.name}.old-{uuid.uuid4().hex[:8]}")
        os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, final)


class RunWorker:
    """Runs inputs through one pipeline, like ``clearway run INPUT --video ... --jsonl ...``.

    Args:
        config: the run's :class:`~clearway.config.Config`; its ``output`` section is replaced per input and
            speech is off (a batch has nobody to talk to).
        video, jsonl: write ``OUT/<name>/video.mp4`` and ``OUT/<name>/frames.jsonl``.
        max_frames: stop each input after this many frames (live sources: required or Ctrl-C).
        progress_every: frames between two progress reports.
    """

    def __init__(self, config: Any, *, video: bool = True, jsonl: bool = True, max_frames: int | None = None,
                 progress_every: int = 10):
        from ..config import with_overrides
        from ..pipeline import Pipeline

        self.config = with_overrides(config, {"speech": {"enabled": False}})
        self.video, self.jsonl, self.max_frames, self.progress_every = video, jsonl, max_frames, progress_every
        core = with_overrides(self.config, {"output": {"video": None, "jsonl": None, "udp": None, "serial": None,
                                                        "show": False}})
        self.pipeline = Pipeline.from_config(core)
        self._runner: Any = None
        self._stop = threading.Event()

    def stop(self) -> None:
        """Stop the input being run after its current frame (thread-safe); it is published as it stands."""
        self._stop.set()
        if self._runner is not None:
            self._runner.stop("batch stop")

    def process(self, item: BatchInput, out_dir: str | Path, attempt: int = 1,
                progress: ProgressFn | None = None) -> ItemOutcome:
        """Run ``item``; its outputs end up in ``out_dir/<name>/`` (atomically). Raises on failure."""
        from ..config import with_overrides
        from ..io import outputs as io_outputs
        from ..io.runner import run

        out_dir = Path(out_dir)
        tmp = partial_dir(out_dir, item.name, attempt)
        tmp.mkdir(parents=True)
        t0 = time.monotonic()
        try:
            cfg = with_overrides(self.config, {"output": {
                "video": str(tmp / "video.mp4") if self.video else None,
                "jsonl": str(tmp / "frames.jsonl") if self.jsonl else None}})
            outputs = io_outputs.build(cfg)
            self.pipeline.reset()
            frames = 0

            def on_result(_result: Any) -> None:
                nonlocal frames
                frames += 1
                if progress is not None and frames % self.progress_every == 0:
                    progress(item.name, frames)

            def on_start(runner: Any) -> None:
                self._runner = runner
                if self._stop.is_set():
                    runner.stop("batch stop")

            view = self.pipeline.with_outputs([outputs] if outputs is not None else [])
            summary = run(item.spec, cfg, pipeline=view, max_frames=self.max_frames,
                          on_result=on_result, on_start=on_start).to_dict()
            self._runner = None
            if progress is not None:
                progress(item.name, frames)
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1, default=str), encoding="utf-8")
            publish(tmp, out_dir / item.name)
        except BaseException:
            self._runner = None
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        files = sorted(p.name for p in (out_dir / item.name).iterdir())
        return ItemOutcome(item.name, item.spec, "ok", attempt, summary=summary, files=files,
                           seconds=round(time.monotonic() - t0, 3))

    def close(self) -> None:
        self.pipeline.close()


class EvalWorker:
    """Scores datasets of one kind with one config, like ``clearway eval KIND DATA``."""

    def __init__(self, config: Any, kind: str, options: dict[str, Any] | None = None):
        from ..eval.dispatch import KINDS

        if kind not in KINDS:
            from ..errors import InputError

            raise InputError(f"unknown evaluation kind {kind!r}; choose one of {', '.join(KINDS)}")
        self.config, self.kind, self.options = config, kind, dict(options or {})

    def stop(self) -> None:
        """Evaluations are short and have no partial state: nothing to stop gracefully."""

    def process(self, item: BatchInput, out_dir: str | Path, attempt: int = 1,
                progress: ProgressFn | None = None) -> ItemOutcome:
        from ..eval.dispatch import evaluate

        t0 = time.monotonic()
        evals = evaluate(self.kind, item.spec, self.config, progress=False, **self.options)
        if progress is not None:
            progress(item.name, len(evals))
        return ItemOutcome(item.name, item.spec, "ok", attempt, evals=evals, seconds=round(time.monotonic() - t0, 3))

    def close(self) -> None:
        """Nothing held between datasets."""
