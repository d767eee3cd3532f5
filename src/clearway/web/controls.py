"""Sidebar settings of the web app, as plain data, and their mapping onto the pipeline config.

Kept free of Streamlit so the mapping is unit-tested: the app reads widget
values into :class:`WebSettings`, and :func:`settings_to_config` turns them into
a validated :class:`~clearway.config.Config` (errors are ``ConfigError`` naming
the key, shown in the page).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from ..config import (
    Config,
    DepthConfig,
    DetectorConfig,
    GridConfig,
    SourceConfig,
    SpeechConfig,
    config_from_dict,
    field_default,
    load_config,
)

SPEECH_BACKENDS = ("auto", "espeak", "pyttsx3", "gtts", "none")
TARGET_WIDTHS = (0, 320, 480, 640, 960, 1280)  # 0 = keep the camera's resolution


@dataclass
class WebSettings:
    """Everything the sidebar can change at run time (defaults: the config's, read from its models)."""

    preset: str | None = None
    detector_enabled: bool = True
    model: str | None = None
    target_width: int = field_default(SourceConfig, "target_width") or 0
    skip: int = field_default(SourceConfig, "skip")
    conf: float = field_default(DetectorConfig, "conf")
    classes: list[str] = field(default_factory=list)
    depth_enabled: bool = field_default(DepthConfig, "enabled")
    depth_model: str | None = None
    rows: int = field_default(GridConfig, "rows")
    cols: int = field_default(GridConfig, "cols")
    smoothing_n: int = field_default(GridConfig, "smoothing_n")
    speech_backend: str = field_default(SpeechConfig, "backend")
    repeat_delay_s: float = field_default(SpeechConfig, "repeat_delay_s")

    @classmethod
    def from_config(cls, config: Config) -> WebSettings:
        return cls(
            preset=config.preset,
            detector_enabled=config.detector.enabled or bool(config.detector.model),  # a given model means 'use it'
            model=config.detector.model,
            target_width=config.source.target_width or 0,
            skip=config.source.skip,
            conf=config.detector.conf,
            classes=list(config.detector.classes or []),
            depth_enabled=config.depth.enabled,
            depth_model=config.depth.model,
            rows=config.grid.rows,
            cols=config.grid.cols,
            smoothing_n=config.grid.smoothing_n,
            speech_backend=config.speech.backend,
            repeat_delay_s=config.speech.repeat_delay_s,
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def settings_to_config(settings: WebSettings, base_overrides: dict[str, Any] | None = None) -> Config:
    """The pipeline config for these settings.

    The preset (if any) is the base, then ``base_overrides`` (from the command
    line), then the sidebar values. Speech is synthesised for the browser by the
    app itself, so the pipeline's server-side speech stage and file outputs are off.
    """
    base = load_config(preset=settings.preset, overrides=base_overrides or {}).to_dict()
    base["source"].update(target_width=settings.target_width or None, skip=settings.skip)
    base["detector"].update(
        enabled=settings.detector_enabled and bool(settings.model),
        model=settings.model or None,
        conf=settings.conf,
        classes=list(settings.classes) or None,
    )
    base["depth"].update(enabled=settings.depth_enabled and bool(settings.depth_model),
                         model=settings.depth_model or None)
    base["grid"].update(rows=settings.rows, cols=settings.cols, smoothing_n=settings.smoothing_n)
    base["speech"].update(enabled=False, backend=settings.speech_backend, repeat_delay_s=settings.repeat_delay_s)
    base["output"].update(video=None, jsonl=None, udp=None, serial=None, show=False)
    return config_from_dict(base)
