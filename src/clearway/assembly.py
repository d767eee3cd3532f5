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
from .errors import ConfigError, NotBuiltError
from .pipeline import Pipeline, Stage

# (group, "module:function") in run order within each group.
BUILDERS: tuple[tuple[str, str], ...] = (
    ("perception", "clearway.detect.stage:build"),
    ("perception", "clearway.depth.stage:build"),
    ("perception", "clearway.stereo.stage:build_disparity"),
    ("mapping", "clearway.stereo.stage:build_distance"),
    ("mapping", "clearway.depth.stage:build_fusion"),
    ("mapping", "clearway.grid.stage:build"),
    ("reasoning", "clearway.stereo.stage:build_collision"),
    ("reasoning", "clearway.reasoning.stage:build"),
    ("outputs", "clearway.speech.stage:build"),
    ("outputs", "clearway.io.outputs:build"),
)


# the config section whose ``enabled`` flag asks for a builder
_SECTION_OF = {
    "clearway.detect.stage:build": "detector",
    "clearway.depth.stage:build": "depth",
    "clearway.stereo.stage:build_disparity": "stereo",
    "clearway.depth.stage:build_fusion": "fusion",
    "clearway.stereo.stage:build_collision": "collision",
    "clearway.speech.stage:build": "speech",
}


def resolve(spec: str) -> Callable[..., Any]:
    """Import ``"package.module:attribute"`` and return the attribute."""
    if ":" not in spec:
        raise ConfigError(f"stage factory '{spec}' must look like 'package.module:function'")
    mod_name, attr = spec.split(":", 1)
    try:
        module = importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        if exc.name and mod_name.startswith(exc.name) and mod_name.startswith("clearway."):
            raise NotBuiltError(f"{mod_name} is not built yet") from exc
        raise ConfigError(f"cannot import stage module '{mod_name}': {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        if mod_name.startswith("clearway."):
            raise NotBuiltError(f"{spec} is not built yet") from None
        raise ConfigError(f"'{mod_name}' has no attribute '{attr}'") from None


def build_pipeline(config: Config | None = None) -> Pipeline:
    """Build every stage the config enables, in the order of :data:`BUILDERS`."""
    config = config or Config()
    groups: dict[str, list[Stage]] = {"perception": [], "mapping": [], "reasoning": [], "outputs": []}
    for group, spec in BUILDERS:
        try:
            builder = resolve(spec)
        except NotBuiltError:
            section = _SECTION_OF.get(spec)
            if section is not None and getattr(config, section).enabled:
                raise NotBuiltError(f"[{section}] is enabled but {spec} is not built yet") from None
            continue
        stage = builder(config)
        if stage is not None:
            groups[group].append(stage)
    for extra in config.pipeline.extra_stages:
        stage = resolve(extra.factory)(config, **extra.options)
        if not isinstance(stage, Stage):
            raise ConfigError(f"{extra.factory} did not return a stage (needs .name and __call__)")
        groups[extra.group].append(stage)
    return Pipeline(**groups, concurrent=config.pipeline.concurrent, config=config)
