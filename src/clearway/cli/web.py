"""``clearway web``: start the Streamlit app (extra ``web``), bound to localhost by default."""

from __future__ import annotations

import subprocess
import sys
from importlib import resources

import click

from ..errors import require
from .common import handle_errors


@click.command(help="Start the Streamlit web app (live camera + upload). Needs the 'web' extra.")
@click.option("--host", default="127.0.0.1", show_default=True, help="address to bind (0.0.0.0 = all interfaces)")
@click.option("--port", default=8501, show_default=True, type=int)
@click.option("--preset", default=None, help="start-up preset")
@click.option("--config", "config_path", default=None, type=click.Path(dir_okay=False), help="start-up config file")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="config override (repeatable)")
@click.option("--loopback-ice", type=click.Choice(["auto", "on", "off"]), default="auto", show_default=True,
              help="offer 127.0.0.1 as a WebRTC candidate (auto: only on a host without other addresses)")
@handle_errors
def command(host: str, port: int, preset: str | None, config_path: str | None, overrides: tuple[str, ...],
            loopback_ice: str) -> None:
    require("streamlit", "web", "the web app")
    require("streamlit_webrtc", "web", "live camera mode")
    from ..config import load_config

    load_config(config_path, preset, list(overrides))  # fail here, with a clear message, on a bad config
    app = str(resources.files("clearway.web").joinpath("app.py"))
    cmd = [sys.executable, "-m", "streamlit", "run", app, "--server.address", host, "--server.port", str(port),
           "--server.headless", "true", "--browser.gatherUsageStats", "false", "--"]
    if preset:
        cmd += ["--preset", preset]
    if config_path:
        cmd += ["--config", config_path]
    for item in overrides:
        cmd += ["--set", item]
    cmd += ["--loopback-ice", loopback_ice]
    click.echo(f"clearway web: http://{host}:{port}")
    raise SystemExit(subprocess.call(cmd))
