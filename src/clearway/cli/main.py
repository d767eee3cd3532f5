"""Entry point of the ``clearway`` command: one subcommand per module in this package."""

from __future__ import annotations

import importlib

import click

from .. import __version__

SUBCOMMANDS = ("run", "demo", "bench", "eval", "batch", "models", "calibrate", "web", "info",
               "data", "train", "export")  # training: datasets -> models -> edge formats


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="clearway")
def cli() -> None:
    """clearway: camera to obstacle awareness and navigation guidance on edge hardware."""


for _name in SUBCOMMANDS:
    cli.add_command(importlib.import_module(f"clearway.cli.{_name}").command, _name)


def main() -> None:
    cli()


if __name__ == "__main__":  # pragma: no cover
    main()
