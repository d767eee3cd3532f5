"""``clearway web``: start the Streamlit app (extra ``web``), bound to localhost by default."""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Sequence
from importlib import resources

import click

from ..errors import require
from .common import handle_errors

FORWARDED = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the child gets SIGTERM when the CLI dies, even by SIGKILL (``prctl(PR_SET_PDEATHSIG)``)."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except OSError:
            pass


def run_child(cmd: Sequence[str], grace_s: float = 10.0) -> int:
    """Run ``cmd`` as this process's child and never leave it behind.

    SIGTERM, SIGINT and SIGHUP are forwarded to the child, which is waited for; whatever ends
    this function (the child's exit, a signal, an exception), a child still running gets
    SIGTERM, then SIGKILL after ``grace_s`` seconds. Returns the child's exit status
    (``128 + n`` when a forwarded signal ``n`` ended the wait).
    """
    child = subprocess.Popen(list(cmd), preexec_fn=_die_with_parent)
    received: list[int] = []

    def forward(signum: int, _frame: object) -> None:
        received.append(signum)
        if child.poll() is None:
            child.send_signal(signal.SIGTERM if signum == signal.SIGHUP else signum)

    previous = {sig: signal.signal(sig, forward) for sig in FORWARDED}
    try:
        while True:
            try:
                code = child.wait()
                break
            except InterruptedError:  # pragma: no cover - PEP 475 retries, kept for safety
                continue
    finally:
        if child.poll() is None:
            child.terminate()
            try:
                child.wait(grace_s)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if received and code < 0:
        return 128 + received[0]
    return code if code >= 0 else 128 - code


@click.command(help="Start the Streamlit web app (live camera + upload). Needs the 'web' extra.")
@click.option("--host", default="127.0.0.1", show_default=True, help="address to bind (0.0.0.0 = all interfaces)")
@click.option("--port", default=8501, show_default=True, type=int)
@click.option("--preset", default=None, help="start-up preset")
@click.option("--config", "config_path", default=None, type=click.Path(dir_okay=False), help="start-up config file")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="config override (repeatable)")
@click.option("--loopback-ice", type=click.Choice(["auto", "on", "off"]), default="auto", show_default=True,
              help="offer 127.0.0.1 as a WebRTC candidate (auto: only on a host without other addresses)")
@click.option("--dtls-cap", type=click.Choice(["auto", "on", "off"]), default="auto", show_default=True,
              help="hold aiortc at DTLS 1.2 (auto: only aiortc < 1.17, which needs it)")
@handle_errors
def command(host: str, port: int, preset: str | None, config_path: str | None, overrides: tuple[str, ...],
            loopback_ice: str, dtls_cap: str) -> None:
    require("streamlit", "web", "the web app")
    require("streamlit_webrtc", "web", "live camera mode")
    from ..config import load_config

    config = load_config(config_path, preset, list(overrides))  # fail here, with a clear message, on a bad config
    app = str(resources.files("clearway.web").joinpath("app.py"))
    cmd = [sys.executable, "-m", "streamlit", "run", app, "--server.address", host, "--server.port", str(port),
           "--server.headless", "true", "--browser.gatherUsageStats", "false",
           "--server.maxUploadSize", str(config.web.max_upload_mb), "--"]
    if preset:
        cmd += ["--preset", preset]
    if config_path:
        cmd += ["--config", config_path]
    for item in overrides:
        cmd += ["--set", item]
    cmd += ["--loopback-ice", loopback_ice, "--dtls-cap", dtls_cap]
    click.echo(f"clearway web: http://{host}:{port}")
    raise SystemExit(run_child(cmd))
