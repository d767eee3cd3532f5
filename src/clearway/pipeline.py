"""The frame pipeline: source -> perception -> mapping -> reasoning -> outputs.

A *stage* is any object with a ``name`` and a ``__call__(result)`` that reads
and fills fields of the :class:`~clearway.types.FrameResult` it is given.
Stages hold their models and state; the maths they call are pure functions in
the concept modules (``clearway.grid``, ``clearway.reasoning``, ...).

Perception stages (detector, monocular depth, stereo disparity) are
independent of each other and run concurrently on a thread pool (ONNX Runtime
and LiteRT release the GIL while they infer). The other groups run in order.

Fail-safe: an exception in a stage is recorded as a
:class:`~clearway.types.StageError` on that frame and the frame goes on. When a
perception stage failed, or no decision could be made, the decision becomes
:meth:`Decision.safe_stop`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any, Protocol, runtime_checkable

from .types import Decision, Frame, FrameResult, StageError

GROUPS = ("perception", "mapping", "reasoning", "outputs")


@runtime_checkable
class Stage(Protocol):
    """One step of the pipeline. ``reset()`` and ``close()`` are optional."""

    name: str

    def __call__(self, result: FrameResult) -> None: ...


class FunctionStage:
    """Wrap a plain function ``fn(result) -> None`` as a named stage."""

    def __init__(self, name: str, fn: Callable[[FrameResult], None]):
        self.name = name
        self._fn = fn

    def __call__(self, result: FrameResult) -> None:
        self._fn(result)


@contextmanager
def timer(result: FrameResult, key: str) -> Iterator[None]:
    """Record the wall time of the ``with`` block in ``result.timings[key]`` (milliseconds).

    Stages use it for sub-steps, e.g. ``"detector.inference"``.
    """
    t0 = time.perf_counter()
    try:
        yield
    finally:
        result.timings[key] = result.timings.get(key, 0.0) + (time.perf_counter() - t0) * 1e3


class Pipeline:
    """Runs the stage groups over frames and times every stage.

    Example::

        pipe = Pipeline.from_config(load_config(preset="vehicle"))
        for result in pipe.run(frames):
            print(result.decision.message)
    """

    def __init__(
        self,
        perception: Sequence[Stage] = (),
        mapping: Sequence[Stage] = (),
        reasoning: Sequence[Stage] = (),
        outputs: Sequence[Stage] = (),
        *,
        concurrent: bool = True,
        config: Any = None,
    ):
        self.groups: dict[str, list[Stage]] = {
            "perception": list(perception),
            "mapping": list(mapping),
            "reasoning": list(reasoning),
            "outputs": list(outputs),
        }
        self.config = config
        self.concurrent = concurrent and len(self.groups["perception"]) > 1
        self._pool = (
            ThreadPoolExecutor(max_workers=len(self.groups["perception"]), thread_name_prefix="clearway-perception")
            if self.concurrent
            else None
        )

    @classmethod
    def from_config(cls, config: Any = None) -> Pipeline:
        """Build the stages a :class:`~clearway.config.Config` asks for."""
        from .assembly import build_pipeline

        return build_pipeline(config)

    @property
    def stages(self) -> list[Stage]:
        return [s for g in GROUPS for s in self.groups[g]]

    def stage(self, name: str) -> Stage:
        """The stage called ``name`` (KeyError if absent)."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(name)

    # ------------------------------------------------------------------ running

    @staticmethod
    def _run_stage(stage: Stage, result: FrameResult) -> StageError | None:
        t0 = time.perf_counter()
        try:
            stage(result)
            return None
        except Exception as exc:
            return StageError(stage.name, type(exc).__name__, str(exc) or repr(exc))
        finally:
            result.timings[stage.name] = result.timings.get(stage.name, 0.0) + (time.perf_counter() - t0) * 1e3

    def process(self, frame: Frame) -> FrameResult:
        """Run every stage on one frame and return its :class:`FrameResult`."""
        result = FrameResult(frame=frame)
        t0 = time.perf_counter()
        perception = self.groups["perception"]
        if self._pool is not None:
            errors = list(self._pool.map(lambda s: self._run_stage(s, result), perception))
        else:
            errors = [self._run_stage(s, result) for s in perception]
        result.errors.extend(e for e in errors if e is not None)
        perception_failed = bool(result.errors)

        for group in ("mapping", "reasoning"):
            for stage in self.groups[group]:
                err = self._run_stage(stage, result)
                if err is not None:
                    result.errors.append(err)

        if perception_failed:
            failed = ", ".join(f"{e.stage}: {e.message}" for e in result.errors)
            result.decision = Decision.safe_stop(f"perception failed ({failed})")
        elif result.decision is None and (self.groups["reasoning"] or result.errors):
            result.decision = Decision.safe_stop("no decision was made on this frame", rule="no_decision")

        for stage in self.groups["outputs"]:
            err = self._run_stage(stage, result)
            if err is not None:
                result.errors.append(err)
        result.timings["total"] = (time.perf_counter() - t0) * 1e3
        return result

    __call__ = process

    def run(self, frames: Iterable[Frame]) -> Iterator[FrameResult]:
        """Process frames lazily, in order."""
        for frame in frames:
            yield self.process(frame)

    # ------------------------------------------------------------------ lifecycle

    def reset(self) -> None:
        """Forget temporal state (smoothing buffers, tracks, speech history), e.g. on a source change."""
        for s in self.stages:
            reset = getattr(s, "reset", None)
            if callable(reset):
                reset()

    def close(self) -> None:
        """Close every stage that holds resources (files, sockets, workers)."""
        for s in self.stages:
            close = getattr(s, "close", None)
            if callable(close):
                close()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
