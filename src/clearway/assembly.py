"""Turn a :class:`~clearway.config.Config` into the stages of a :class:`~clearway.pipeline.Pipeline`.

Each concept module exposes stage *builders*: ``build(config) -> Stage | None``
(``None`` when the config leaves that stage off). The table below fixes which
builders exist and the order stages run in; modules are imported lazily, only
when their section is used. Users add their own stages with
``[[pipeline.extra_stages]]`` (``group``, ``factory = "pkg.mod:build"``, ``options``).
:meth:`Pipeline.from_config <clearway.pipeline.Pipeline.from_config>` calls :func:`build_stages`;
this module does not import :mod:`clearway.pipeline` (no import cycle).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from .config import Config
from .errors import ConfigError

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
    ("outputs", "clearway.bridges.stage:build", None),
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


def build_stages(config: Config) -> dict[str, list[Any]]:
    """Build every stage the config enables, in the order of :data:`BUILDERS`, plus the user's
    ``extra_stages``; returns ``{group: [stage, ...]}`` for ``perception``, ``mapping``, ``reasoning``,
    ``outputs``. Refuses (``ConfigError``, every built stage closed) a pipeline that cannot see
    obstacles (:func:`clearway.startup.check_perception`)."""
    groups: dict[str, list[Any]] = {"perception": [], "mapping": [], "reasoning": [], "outputs": []}
    for group, spec, section in BUILDERS:
        if section is not None and not getattr(config, section).enabled:
            continue
        stage = resolve(spec)(config)
        if stage is not None:
            groups[group].append(stage)
    for extra in config.pipeline.extra_stages:
        stage = resolve(extra.factory)(config, **extra.options)
        if not (callable(stage) and isinstance(getattr(stage, "name", None), str)):
            raise ConfigError(f"{extra.factory} did not return a stage (needs .name and __call__)")
        groups[extra.group].append(stage)
    from .startup import check_perception

    try:
        check_perception(groups["perception"], config)  # refuse a pipeline that cannot see obstacles
    except BaseException:
        for stage in (s for g in groups.values() for s in g):
            close = getattr(stage, "close", None)
            if callable(close):
                close()
        raise
    return groups
