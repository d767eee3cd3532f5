"""The batch driver: a pool of Ray actors (or one in-process worker) over the work items.

* Each actor builds its worker once (models loaded once per worker) and processes one item at a time;
  items are handed to whichever actor is free. A live source gets an actor of its own for as long as it
  runs, on top of the ``workers`` that share the files.
* An item whose attempt raises, or whose actor dies (the process is killed, runs out of memory, ...), is
  tried again, up to ``retries`` more times, on a free (or freshly started) actor; then it is reported as
  ``failed`` with its last error while the others go on. What a failed attempt wrote is discarded.
* Ctrl-C asks every running item to stop after its current frame (its outputs are finalised and kept) and
  cancels the queued ones; a second Ctrl-C cancels the running tasks at once.
* ``address=None`` starts a local Ray for this batch and stops it afterwards; ``"auto"`` or
  ``"ray://HOST:PORT"`` joins an existing cluster (clearway must be installed on its nodes and the inputs
  readable there under the same paths).
"""

from __future__ import annotations

import collections
import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ClearwayError, ConfigError, require
from .inputs import BatchInput
from .report import ItemOutcome
from .work import PARTIAL, EvalWorker, RunWorker, discard_partials

log = logging.getLogger(__name__)


@dataclass
class WorkerSpec:
    """How to build a worker inside an actor: ``kind`` is ``"run"`` or ``"eval"``; picklable."""

    kind: str
    config: Any
    options: dict[str, Any] = field(default_factory=dict)

    def build(self) -> RunWorker | EvalWorker:
        if self.kind == "run":
            return RunWorker(self.config, **self.options)
        opts = dict(self.options)
        return EvalWorker(self.config, opts.pop("eval_kind"), opts)


@dataclass
class BatchOptions:
    """Where and how a batch runs (see the module docstring)."""

    workers: int = 2
    cpus_per_worker: float = 1.0
    address: str | None = None
    retries: int = 1
    serial: bool = False
    progress: bool = True
    object_store_mb: int = 256

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError(f"workers must be at least 1, got {self.workers}")
        if not self.cpus_per_worker > 0:
            raise ConfigError(f"cpus_per_worker must be positive, got {self.cpus_per_worker}")
        if self.retries < 0:
            raise ConfigError(f"retries must be 0 or more, got {self.retries}")
        if self.address is not None and not (self.address == "auto" or self.address.startswith("ray://")):
            raise ConfigError(f"address must be 'auto' or 'ray://HOST:PORT', got {self.address!r}")


class _Bar:
    """One tqdm bar over items, with the frames done so far in its postfix."""

    def __init__(self, total: int, enabled: bool):
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="input", disable=not enabled, dynamic_ncols=True, leave=False)
        self.frames: dict[str, int] = {}

    def frames_done(self, name: str, n: int) -> None:
        self.frames[name] = n
        self.bar.set_postfix(frames=sum(self.frames.values()), refresh=False)
        self.bar.refresh()

    def item_done(self) -> None:
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _error_text(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None)
    if cause is not None and not isinstance(cause, type(exc)):
        exc = cause
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1] if text else ''}".strip()


def run_batch(items: list[BatchInput], out_dir: str | Path, spec: WorkerSpec, options: BatchOptions | None = None,
              *, on_progress: Callable[[str, int, int | None], None] | None = None) -> list[ItemOutcome]:
    """Process every item; outcomes come back in the order of ``items``.

    ``on_progress(name, frames, pid)`` is called from the driver whenever a worker reports frames (the
    worker's process id is given for Ray workers, ``None`` in serial mode).
    """
    options = options or BatchOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    try:
        if options.serial:
            return _run_serial(items, out, spec, options, on_progress)
        return _run_ray(items, out, spec, options, on_progress)
    finally:
        try:
            (out / PARTIAL).rmdir()  # empty once every attempt was published or discarded
        except OSError:
            pass


# --------------------------------------------------------------------------- serial


def _run_serial(items: list[BatchInput], out: Path, spec: WorkerSpec, options: BatchOptions,
                on_progress: Callable[[str, int, int | None], None] | None) -> list[ItemOutcome]:
    if any(i.live for i in items) and spec.options.get("max_frames") is None:
        raise ConfigError("live sources in a serial batch need --max-frames (each would run until stopped)")
    bar = _Bar(len(items), options.progress)

    def progress(name: str, n: int) -> None:
        bar.frames_done(name, n)
        if on_progress is not None:
            on_progress(name, n, None)

    outcomes: list[ItemOutcome] = []
    worker = spec.build()
    try:
        for k, item in enumerate(items):
            error = ""
            for attempt in range(1, options.retries + 2):
                try:
                    outcomes.append(worker.process(item, out, attempt, progress))
                    break
                except KeyboardInterrupt:
                    discard_partials(out, item.name)
                    outcomes += [ItemOutcome(i.name, i.spec, "cancelled", 0) for i in items[k:]]
                    return outcomes
                except Exception as exc:
                    error = _error_text(exc)
                    log.warning("batch: %s attempt %d failed: %s", item.name, attempt, error)
                    discard_partials(out, item.name, attempt)
            else:
                outcomes.append(ItemOutcome(item.name, item.spec, "failed", options.retries + 1, error=error))
            bar.item_done()
    finally:
        worker.close()
        bar.close()
    return outcomes


# --------------------------------------------------------------------------- Ray


def _actor_classes(ray: Any) -> tuple[Any, Any]:
    @ray.remote(num_cpus=0)
    class ProgressBoard:
        """Frames done per item and the reporting worker's pid (the driver polls it)."""

        def __init__(self) -> None:
            self.frames: dict[str, tuple[int, int]] = {}

        def update(self, name: str, frames: int, pid: int) -> None:
            self.frames[name] = (frames, pid)

        def snapshot(self) -> dict[str, tuple[int, int]]:
            return dict(self.frames)

    @ray.remote(max_restarts=0, max_task_retries=0, max_concurrency=2)
    class BatchActor:
        """One worker: built once, then one item at a time (``stop`` may arrive on the second thread)."""

        def __init__(self, spec: WorkerSpec) -> None:
            self.worker = spec.build()

        def ready(self) -> int:
            return os.getpid()

        def process(self, item: BatchInput, out_dir: str, attempt: int, board: Any) -> ItemOutcome:
            pid = os.getpid()
            return self.worker.process(item, out_dir, attempt,
                                       lambda name, n: board.update.remote(name, n, pid))

        def stop(self) -> None:
            self.worker.stop()

    return ProgressBoard, BatchActor


def clearway_environment() -> dict[str, str]:
    """The driver's ``CLEARWAY_*`` variables (model path, cache, fixtures, link key) for the Ray workers."""
    return {k: v for k, v in os.environ.items() if k.startswith("CLEARWAY_")}


def _init_ray(ray: Any, options: BatchOptions, n_actors: int) -> bool:
    """Start or join Ray; True when this call started it (and so must stop it)."""
    if ray.is_initialized():
        return False
    common = dict(log_to_driver=False, logging_level=logging.ERROR, include_dashboard=False)
    if options.address is None:
        cpus = max(os.cpu_count() or 1, math.ceil(n_actors * options.cpus_per_worker))
        ray.init(num_cpus=cpus, object_store_memory=options.object_store_mb * 2**20, **common)
    elif options.address.startswith("ray://"):
        ray.init(options.address, log_to_driver=False, logging_level=logging.ERROR)
    else:
        ray.init(address=options.address, **common)
    return True


def _run_ray(items: list[BatchInput], out: Path, spec: WorkerSpec, options: BatchOptions,
             on_progress: Callable[[str, int, int | None], None] | None) -> list[ItemOutcome]:
    ray = require("ray", "ray", "batch runs on Ray")
    from ray import exceptions as rex

    n_live = sum(i.live for i in items)
    n_files = len(items) - n_live
    n_actors = n_live + min(options.workers, max(n_files, 0)) or 1
    started = _init_ray(ray, options, n_actors)
    ProgressBoard, BatchActor = _actor_classes(ray)
    bar = _Bar(len(items), options.progress)
    actors: list[Any] = []
    try:
        board = ProgressBoard.remote()

        # the workers see the driver's clearway settings (model path, cache, fixtures), also when Ray was
        # started before they were set and on a cluster (whose nodes see the same paths, docs/batch.md)
        env = clearway_environment()
        actor_options: dict[str, Any] = {"num_cpus": options.cpus_per_worker}
        if env:
            actor_options["runtime_env"] = {"env_vars": env}

        def new_actor() -> Any:
            actor = BatchActor.options(**actor_options).remote(spec)
            actors.append(actor)
            return actor

        idle = [new_actor() for _ in range(n_actors)]
        try:
            ray.get([a.ready.remote() for a in idle])
        except rex.RayActorError as exc:
            raise ClearwayError(f"the batch workers could not start: {_error_text(exc)}") from None

        queue = collections.deque((item, 1) for item in sorted(items, key=lambda i: not i.live))
        running: dict[Any, tuple[Any, BatchInput, int]] = {}
        outcomes: dict[str, ItemOutcome] = {}
        seen: dict[str, tuple[int, int]] = {}
        stopping = False
        while queue or running:
            try:
                while queue and idle and not stopping:
                    actor = idle.pop()
                    item, attempt = queue.popleft()
                    running[actor.process.remote(item, str(out), attempt, board)] = (actor, item, attempt)
                ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
                for name, value in ray.get(board.snapshot.remote()).items():
                    if seen.get(name) != value:
                        seen[name] = value
                        bar.frames_done(name, value[0])
                        if on_progress is not None:
                            on_progress(name, value[0], value[1])
                for ref in ready:
                    actor, item, attempt = running.pop(ref)
                    try:
                        outcomes[item.name] = ray.get(ref)
                        idle.append(actor)
                        bar.item_done()
                        continue
                    except rex.RayActorError as exc:  # the worker process died: replace it
                        error = f"worker died: {_error_text(exc)}"
                        ray.kill(actor)
                        idle.append(new_actor())
                    except rex.RayTaskError as exc:
                        error = _error_text(exc)
                        idle.append(actor)
                    log.warning("batch: %s attempt %d failed: %s", item.name, attempt, error)
                    discard_partials(out, item.name, attempt)
                    if attempt <= options.retries and not stopping:
                        queue.appendleft((item, attempt + 1))
                    else:
                        outcomes[item.name] = ItemOutcome(item.name, item.spec, "failed", attempt, error=error)
                        bar.item_done()
            except KeyboardInterrupt:
                if stopping:  # second Ctrl-C: cancel the running tasks now
                    for ref, (_actor, item, _attempt) in running.items():
                        ray.cancel(ref, force=True)
                        discard_partials(out, item.name)
                        outcomes[item.name] = ItemOutcome(item.name, item.spec, "cancelled", 0)
                    running.clear()
                    break
                stopping = True
                for actor, _item, _attempt in running.values():
                    actor.stop.remote()
                for item, _attempt in queue:
                    outcomes[item.name] = ItemOutcome(item.name, item.spec, "cancelled", 0)
                queue.clear()
        return [outcomes.get(i.name) or ItemOutcome(i.name, i.spec, "cancelled", 0) for i in items]
    finally:
        bar.close()
        for actor in actors:
            try:
                ray.kill(actor)
            except Exception:
                pass
        if started:
            ray.shutdown()

