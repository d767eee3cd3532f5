"""The frame pipeline: source -> perception -> mapping -> reasoning -> outputs.

A *stage* is any object with a ``name`` and a ``__call__(result)`` that reads
and fills fields of the :class:`~clearway.types.FrameResult` it is given.
Stages hold their models and state; the maths they call are pure functions in
the concept modules (``clearway.grid``, ``clearway.reasoning``, ...).

Perception stages (detector, monocular depth, stereo disparity) are
independent of each other and run concurrently on a thread pool (ONNX Runtime
and LiteRT release the GIL while they infer). The other groups run in order.

Fail-safe (``docs/reliability.md``): every frame is checked by the frame-health monitor
(``clearway.health``) before perception; an unusable camera image makes the decision STOP
(rule ``camera_blocked``). An exception in a stage, or NaN/infinite numbers in what it produced
(``clearway.numeric``), is recorded as a :class:`~clearway.types.StageError` on that frame and
the frame goes on; when any perception, mapping or reasoning stage failed, or no decision could
be made, the decision becomes :meth:`Decision.safe_stop` naming the failed stage(s). The smoothed
grid of a blocked or failed frame is replaced by an all-occupied one (``grid_raw`` keeps what was
computed), so no output reads a blind frame as free cells. An unusable
right camera takes stereo down: distances fall back to monocular depth when it runs, else an
object in the path is a STOP (rule ``stereo_down``) and nothing is FORWARD.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .config import PipelineConfig, field_default
from .numeric import NumericError, check_changed, check_field, snapshot
from .types import FIELD_WRITERS, Action, Decision, Frame, FrameResult, ObstacleGrid, Severity, StageError

GROUPS = ("perception", "mapping", "reasoning", "outputs")
GUIDANCE_GROUPS = ("perception", "mapping", "reasoning")
"""Groups whose failure on a frame makes that frame's decision the safe STOP."""
_FIELD_OWNER = {f: FIELD_WRITERS[f].owner for f in ("detections", "score_map", "depth", "disparity")}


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
        concurrent: bool = field_default(PipelineConfig, "concurrent"),
        config: Any = None,
        health: Any = None,
    ):
        self.groups: dict[str, list[Stage]] = {
            "perception": list(perception),
            "mapping": list(mapping),
            "reasoning": list(reasoning),
            "outputs": list(outputs),
        }
        self.config = config
        self.health = health  # a clearway.health.FrameHealthMonitor, or None (no frame checks)
        self.concurrent = concurrent and len(self.groups["perception"]) > 1
        self._pool = (
            ThreadPoolExecutor(max_workers=len(self.groups["perception"]), thread_name_prefix="clearway-perception")
            if self.concurrent
            else None
        )

    @classmethod
    def from_config(cls, config: Any = None) -> Pipeline:
        """Build the stages a :class:`~clearway.config.Config` asks for (``None``: the defaults), in the
        order of :data:`clearway.assembly.BUILDERS`, with the frame-health check of :mod:`clearway.health`."""
        from .assembly import build_stages
        from .config import Config
        from .health import build as build_health

        config = config if config is not None else Config()
        return cls(**build_stages(config), concurrent=config.pipeline.concurrent, config=config,
                   health=build_health(config))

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
    def _run_stage(stage: Stage, result: FrameResult, check: bool = False) -> StageError | None:
        t0 = time.perf_counter()
        before = snapshot(result) if check else None
        try:
            stage(result)
            if before is not None:
                check_changed(result, before)  # NaN / inf in what the stage produced is its error
            return None
        except Exception as exc:
            return StageError(stage.name, type(exc).__name__, str(exc) or repr(exc))
        finally:
            result.timings[stage.name] = result.timings.get(stage.name, 0.0) + (time.perf_counter() - t0) * 1e3

    def _check_perception(self, result: FrameResult, before: dict[str, Any], failed: set[str]) -> list[StageError]:
        """Numeric checks of what the (concurrent) perception stages filled, each blamed on its owner."""
        names = {s.name for s in self.groups["perception"]}
        errors = []
        for field, ident in before.items():
            if snapshot(result)[field] == ident:
                continue
            try:
                check_field(result, field)
            except NumericError as exc:
                setattr(result, field, None)
                owner = _FIELD_OWNER.get(field)
                owner = owner if owner in names else "perception"
                if owner not in failed:
                    errors.append(StageError(owner, type(exc).__name__, str(exc)))
        return errors

    def process(self, frame: Frame) -> FrameResult:
        """Run every stage on one frame and return its :class:`FrameResult`."""
        result = FrameResult(frame=frame)
        t0 = time.perf_counter()
        blocked = None
        if self.health is not None:
            with timer(result, "health"):
                health = self.health.check(frame)
            result.extras["health"] = health
            if not health["ok"]:
                blocked = health["left"]["reason"]
            elif health["right"] is not None and not health["right"]["ok"]:
                result.extras["stereo_down"] = f"right camera: {health['right']['reason']}"
        perception = self.groups["perception"]
        before = snapshot(result)
        if self._pool is not None:
            errors = list(self._pool.map(lambda s: self._run_stage(s, result), perception))
        else:
            errors = [self._run_stage(s, result) for s in perception]
        result.errors.extend(e for e in errors if e is not None)
        result.errors.extend(self._check_perception(result, before, {e.stage for e in result.errors}))
        failed_groups = {"perception": list(result.errors)}

        for group in ("mapping", "reasoning"):
            failed_groups[group] = []
            for stage in self.groups[group]:
                err = self._run_stage(stage, result, check=True)
                if err is not None:
                    result.errors.append(err)
                    failed_groups[group].append(err)

        failed = [(g, e) for g in GUIDANCE_GROUPS for e in failed_groups[g]]
        if blocked is not None:
            result.decision = camera_blocked(blocked)
        elif failed:
            why = "; ".join(f"{g} failed ({e.stage}: {e.message})" for g, e in failed)
            result.decision = Decision.safe_stop(why)
            result.extras["failed_stages"] = [e.stage for _, e in failed]
        elif result.decision is None and (self.groups["reasoning"] or result.errors):
            result.decision = Decision.safe_stop("no decision was made on this frame", rule="no_decision")
        elif "stereo_down" in result.extras and result.decision is not None:
            result.decision = stereo_down(result, self.config)
        if (blocked is not None or failed) and result.grid is not None:
            result.grid = blocked_grid(result.grid)  # what a blind or failed frame's grid says: unknown = occupied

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

    def with_outputs(self, outputs: Sequence[Stage]) -> Pipeline:
        """The same stages (models, state, thread pool shared) plus ``outputs`` appended to the outputs
        group; closing the returned pipeline closes only those extra stages (e.g. one input's files)."""
        view = copy.copy(self)
        view.groups = {**self.groups, "outputs": [*self.groups["outputs"], *outputs]}
        extra = list(outputs)

        def close() -> None:
            for stage in extra:
                fn = getattr(stage, "close", None)
                if callable(fn):
                    fn()

        view.close = close  # type: ignore[method-assign]
        return view

    # ------------------------------------------------------------------ lifecycle

    def reset(self) -> None:
        """Forget temporal state (smoothing buffers, tracks, speech history), e.g. on a source change."""
        if self.health is not None:
            self.health.reset()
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


# --------------------------------------------------------------------------- safe decisions


def blocked_grid(grid: ObstacleGrid) -> ObstacleGrid:
    """An all-occupied grid of the same shape (distances unknown): the grid of a frame that cannot be trusted."""
    near = None if grid.nearest_m is None else np.full(grid.nearest_m.shape, np.nan, np.float32)
    return ObstacleGrid(np.ones(grid.occupancy.shape, bool), near)


def camera_blocked(reason: str) -> Decision:
    """The decision for a frame whose (left) camera image is unusable (``clearway.health``)."""
    return Decision(Action.STOP, "Stop. Camera blocked.", (f"camera blocked / unusable: {reason}",),
                    Severity.CRITICAL, "camera_blocked")


def stereo_down(result: FrameResult, config: Any = None) -> Decision:
    """The decision when the right camera is unusable (stereo down) and the left one still sees.

    With monocular depth on the frame (``result.depth`` not from stereo) the decision stands: distances
    come from it. Without, an object in the path (reasoning's Center zone) whose distance is unknown is a
    STOP with the reason (an in-path object with a monocular-geometry distance keeps the decision), and
    FORWARD becomes CAUTION: the stereo obstacle map is gone, so free space cannot be judged.
    """
    decision = result.decision
    why = result.extras.get("stereo_down", "right camera unusable")
    if result.depth is not None and result.depth.source != "stereo":
        return Decision(decision.action, decision.message, (*decision.reasons, f"stereo down ({why}): "
                        "distances from monocular depth"), decision.severity, decision.rule)
    dets = result.detections
    in_path: list[int] = []
    if dets is not None and len(dets):
        zones = dets.data.get("zone")
        if zones is None:
            left, right = 0.33, 0.66
            cfg = getattr(config, "reasoning", None)
            if cfg is not None:
                left, right = cfg.zone_left, cfg.zone_right
            cx = dets.center[:, 0] / max(result.frame.width, 1)
            in_path = [i for i, x in enumerate(cx) if left <= x <= right]
        else:
            in_path = [i for i, z in enumerate(zones) if str(z) == "center"]
        # the stereo stages do not run while stereo is down: a finite distance is a monocular geometry one
        dist = dets.distance_m
        known = [] if dist is None else [i for i in in_path if np.isfinite(dist[i])]
        if known and len(known) == len(in_path):
            decision = Decision(decision.action, decision.message, (*decision.reasons, f"stereo down ({why}): "
                                "distances from monocular geometry"), decision.severity, decision.rule)
        in_path = [i for i in in_path if i not in known]
    if in_path:
        names = dets.class_name
        objs = ", ".join(f"{names[i]} #{i}" for i in in_path)
        return Decision(Action.STOP, "Stop. Distance unknown.", (f"stereo down ({why}); distance unknown for "
                        f"{objs} in the path", *decision.reasons), Severity.CRITICAL, "stereo_down")
    if decision.action is Action.FORWARD:
        return Decision(Action.CAUTION, "Caution. Distance unknown.", (f"stereo down ({why})", *decision.reasons),
                        Severity.ADVISORY, "stereo_down")
    return decision
