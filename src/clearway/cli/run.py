"""``clearway run``: the pipeline on a camera, video, image folder or stream, with outputs."""

from __future__ import annotations

import re
from typing import Any

import click

from .common import config_options, handle_errors, load_cli_config

DEFAULT_PRESET = "desktop"
"""The preset ``clearway run SOURCE`` uses when neither ``--preset`` nor ``--config`` is given."""


def _grid(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not m:
        raise click.BadParameter(f"'{value}' must look like ROWSxCOLS, e.g. 6x8", param_hint="--grid")
    return int(m.group(1)), int(m.group(2))


def cli_overrides(*, right: str | None, model: str | None, grid: str | None, smoothing: int | None,
                  depth: bool | None, calibration: str | None, speech: bool | None, speed: float | None,
                  video: str | None, jsonl: str | None, udp: str | None, serial: str | None, show: bool,
                  mcap: str | None = None, foxglove: str | None = None, mavlink: str | None = None,
                  ros_node: bool = False) -> dict:
    """The nested config overrides that ``run``'s dedicated flags stand for."""
    extra: dict[str, Any] = {}

    def put(section: str, key: str, value: Any) -> None:
        extra.setdefault(section, {})[key] = value

    if right is not None:
        put("source", "stereo_layout", "pair")
    if model is not None:
        put("detector", "enabled", True)
        put("detector", "model", model)
    rc = _grid(grid)
    if rc is not None:
        put("grid", "rows", rc[0])
        put("grid", "cols", rc[1])
    if smoothing is not None:
        put("grid", "smoothing_n", smoothing)
    if depth is not None:
        put("depth", "enabled", depth)
    if calibration is not None:
        put("stereo", "enabled", True)
        put("stereo", "calibration", calibration)
    if speech is not None:
        put("speech", "enabled", speech)
    if speed is not None:
        put("collision", "speed_mps", speed)
    for key, value in (("video", video), ("jsonl", jsonl), ("udp", udp), ("serial", serial)):
        if value is not None:
            put("output", key, value)
    if show:
        put("output", "show", True)
    for key, value in (("mcap", mcap), ("foxglove", foxglove), ("mavlink", mavlink)):
        if value is not None:
            put("bridges", key, value)
    if ros_node:
        put("bridges", "ros_node", True)
    return extra


@click.command(name="run")
@click.argument("source")
@click.option("--right", default=None, help="right camera index or video of a stereo pair")
@config_options
@click.option("--model", default=None, help="detector: registry name or model file (.onnx/.tflite)")
@click.option("--grid", "grid", default=None, metavar="ROWSxCOLS", help="obstacle grid size, e.g. 6x8")
@click.option("--smoothing", type=click.IntRange(min=1), default=None, help="majority-vote window N")
@click.option("--depth/--no-depth", default=None, help="monocular depth on/off")
@click.option("--calibration", type=click.Path(dir_okay=False), default=None, help="stereo calibration file")
@click.option("--speech/--no-speech", default=None, help="spoken guidance on/off")
@click.option("--speed", type=click.FloatRange(min=0), default=None, metavar="MPS", help="own speed, m/s")
@click.option("--video", default=None, metavar="OUT.mp4", help="write the annotated video")
@click.option("--jsonl", default=None, metavar="OUT.jsonl", help="write one JSON record per frame")
@click.option("--udp", default=None, metavar="HOST:PORT", help="send the packed grid message over UDP")
@click.option("--serial", default=None, metavar="DEVICE", help="send the packed grid message to a serial port")
@click.option("--show", is_flag=True, help="live window (when a display exists)")
@click.option("--mcap", default=None, metavar="OUT.mcap", help="record ROS 2 messages to an MCAP file (extra ros)")
@click.option("--foxglove", is_flag=False, flag_value="127.0.0.1:8765", default=None, metavar="[HOST:PORT]",
              help="live Foxglove WebSocket server (default 127.0.0.1:8765; extra foxglove)")
@click.option("--mavlink", default=None, metavar="CONNECTION",
              help="MAVLink OBSTACLE_DISTANCE, e.g. udpout:127.0.0.1:14550 (extra mavlink)")
@click.option("--ros-node", is_flag=True, help="publish the same topics on an rclpy node (sourced ROS 2)")
@click.option("--max-frames", type=click.IntRange(min=1), default=None, help="stop after N processed frames")
@click.option("--progress/--no-progress", default=True, help="progress bar for files")
@click.option("--quiet", "-q", is_flag=True, help="no summary")
@handle_errors
def command(source: str, right: str | None, config_path: str | None, preset: str | None,
            overrides: tuple[str, ...], model: str | None, grid: str | None, smoothing: int | None,
            depth: bool | None, calibration: str | None, speech: bool | None, speed: float | None,
            video: str | None, jsonl: str | None, udp: str | None, serial: str | None, show: bool,
            max_frames: int | None, progress: bool, quiet: bool, mcap: str | None = None,
            foxglove: str | None = None, mavlink: str | None = None, ros_node: bool = False) -> None:
    """Run the pipeline on SOURCE: a camera index, video file, image folder or glob, stream URL
    or GStreamer pipeline. Everything (outputs, source, model) is checked before the first frame.
    Without --preset and --config the desktop preset runs."""
    from ..io.runner import run

    if preset is None and config_path is None:
        preset = DEFAULT_PRESET

    extra = cli_overrides(right=right, model=model, grid=grid, smoothing=smoothing, depth=depth,
                          calibration=calibration, speech=speech, speed=speed, video=video, jsonl=jsonl,
                          udp=udp, serial=serial, show=show, mcap=mcap, foxglove=foxglove, mavlink=mavlink,
                          ros_node=ros_node)
    cfg = load_cli_config(config_path, preset, overrides, extra)
    health = HealthCounter()
    summary = run(source, cfg, right=right, max_frames=max_frames, progress=progress, on_result=health)
    if not quiet:
        click.echo(summary.format())
        line = health.format()
        if line:
            click.echo(line)


class HealthCounter:
    """Counts the frames the frame-health check found unusable (``extras["health"]``), by kind."""

    def __init__(self) -> None:
        self.frames = 0
        self.counts: dict[str, int] = {}

    def __call__(self, result: Any) -> None:
        health = result.extras.get("health")
        if health is None:
            return
        self.frames += 1
        if not health["ok"]:
            kind = health["left"]["kind"]
            self.counts[kind] = self.counts.get(kind, 0) + 1
        right = health.get("right")
        if right is not None and not right["ok"]:
            key = f"right camera {right['kind']}"
            self.counts[key] = self.counts.get(key, 0) + 1

    def format(self) -> str:
        """``"frame health: 12 of 90 frames unusable (black 12)"``, or "" when nothing was checked."""
        if not self.frames:
            return ""
        left = sum(v for k, v in self.counts.items() if not k.startswith("right"))
        detail = ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items()))
        return f"frame health: {left} of {self.frames} frames unusable" + (f" ({detail})" if detail else "")
