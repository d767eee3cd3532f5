"""``clearway info``: versions, runtimes, execution providers and installed extras."""

from __future__ import annotations

import json

import click


@click.command(help="Show versions, inference runtimes, execution providers and installed extras.")
@click.option("--json", "as_json", is_flag=True, help="print JSON")
def command(as_json: bool) -> None:
    from ..info import environment

    env = environment()
    if as_json:
        click.echo(json.dumps(env, indent=2))
        return
    click.echo(f"clearway {env['clearway']}  (python {env['python']}, {env['platform']})")
    click.echo(f"numpy        {env['numpy']}")
    cv = env["opencv"]
    click.echo(f"opencv       {cv['version']}  gstreamer={cv['gstreamer']} contrib={cv['contrib_ximgproc']}"
               if cv else "opencv       not installed")
    ort = env["onnxruntime"]
    click.echo(f"onnxruntime  {ort['version']}  providers: {', '.join(ort['providers'])}"
               if ort else "onnxruntime  not installed")
    lt = env["litert"]
    click.echo(f"litert       {lt['module']} {lt['version']}" if lt else
               "litert       not installed (pip install 'clearway[tflite]')")
    click.echo("extras       " + ", ".join(f"{k}={'yes' if v else 'no'}" for k, v in env["extras"].items()))
    click.echo(f"espeak-ng    {env['espeak_ng'] or 'not found'}")
