"""Turn a :class:`~clearway.config.Config` into a :class:`~clearway.pipeline.Pipeline`.

Each concept module exposes stage *builders*: ``build(config) -> Stage | None``
(``None`` when the config leaves that stage off). The table below fixes which
builders exist and the order stages run in; modules are imported lazily, only
when their section is used. Users add their own stages with
``[[pipeline.extra_stages]]`` (``group``, ``factory = "pkg.mod:build"``, ``options``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from .config import Config
from .errors import ConfigError
from .pipeline import Pipeline, Stage

# (group, "module:function", config section whose ``enabled`` gates the import) in run order.
# A section of None means the builder itself decides (it returns None when nothing is asked for).
BUILDERS: tuple[tuple[str, str, str | None], ...] = (
    ("perception", "clearway.detect.stage:build", "detector"),
    ("perception", "clearway.depth.stage:build", "depth"),
    ("perception", "clearway.stereo.stage:build_disparity", "stereo"),
    ("mapping", "clearway.stereo.stage:build_distance", "stereo"),
    ("mapping", "clearway.geometry.stage:build", "camera"),
    ("mapping", "clearway.depth.stage:build_fusion", "fusion"),
    ("mapping", "clearway.grid.stage:build", "grid"),
    ("reasoning", "clearway.stereo.stage:build_collision", "collision"),
    ("reasoning", "clearway.reasoning.stage:build", "reasoning"),
    ("outputs", "clearway.speech.stage:build", "speech"),
    ("outputs", "clearway.io.outputs:build", None),
)


def resolve(spec: str) -> Callable[..., Any]:
    """Import ``"package.module:attribute"`` and return the attribute."""
    if ":" not in spec:
        raise ConfigError(f"stage factory '{spec}' must look like 'package.module:function'")
    mod_name, attr = spec.split(":", 1)
    try:
        module = importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"cannot import stage module '{mod_name}': {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ConfigError(f"'{mod_name}' has no attribute '{attr}'") from None


def build_pipeline(config: Config | None = None) -> Pipeline:
    """Build every stage the config enables, in the order of :data:`BUILDERS`."""
    config = config or Config()
    groups: dict[str, list[Stage]] = {"perception": [], "mapping": [], "reasoning": [], "outputs": []}
    for group, spec, section in BUILDERS:
        if section is not None and not getattr(config, section).enabled:
            continue
        stage = resolve(spec)(config)
        if stage is not None:
            groups[group].append(stage)
    for extra in config.pipeline.extra_stages:
        stage = resolve(extra.factory)(config, **extra.options)
        if not isinstance(stage, Stage):
            raise ConfigError(f"{extra.factory} did not return a stage (needs .name and __call__)")
        groups[extra.group].append(stage)
    return Pipeline(**groups, concurrent=config.pipeline.concurrent, config=config)
