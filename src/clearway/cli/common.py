"""Shared CLI plumbing: config options and error reporting."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

import click

from ..errors import ClearwayError


def config_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--config FILE``, ``--preset NAME`` and repeated ``--set key=value``."""
    from ..config import PRESETS

    fn = click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                      help="override a config key, e.g. --set grid.rows=9 (repeatable)")(fn)
    fn = click.option("--preset", type=click.Choice(PRESETS), default=None, help="hardware-tier preset")(fn)
    fn = click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
                      help="TOML or YAML config file")(fn)
    return fn


def load_cli_config(config_path: str | None, preset: str | None, overrides: tuple[str, ...],
                    extra: dict[str, Any] | None = None):
    """Load the config from CLI options; ``extra`` holds nested overrides from dedicated flags."""
    from ..config import load_config, with_overrides

    cfg = load_config(config_path, preset, list(overrides))
    if extra:
        cfg = with_overrides(cfg, extra)
    return cfg


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Print a :class:`ClearwayError` as one line on stderr and exit 2 (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ClearwayError as exc:
            click.echo(f"clearway: error: {exc}", err=True)
            sys.exit(2)

    return wrapper
