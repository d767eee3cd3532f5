import json
import subprocess
import sys

from click.testing import CliRunner

from clearway.cli.main import cli


def test_help_lists_subcommands():
    out = CliRunner().invoke(cli, ["--help"]).output
    for name in ("run", "demo", "bench", "eval", "models", "calibrate", "web", "info"):
        assert name in out


def test_info_json():
    res = CliRunner().invoke(cli, ["info", "--json"])
    assert res.exit_code == 0, res.output
    env = json.loads(res.output)
    assert "CPUExecutionProvider" in env["onnxruntime"]["providers"]
    assert env["opencv"]["version"]


def test_info_text():
    res = CliRunner().invoke(cli, ["info"])
    assert res.exit_code == 0 and "onnxruntime" in res.output


def test_import_is_light():
    code = (
        "import sys, clearway, clearway.config, clearway.pipeline, clearway.cli.main;"
        "heavy = [m for m in ('torch', 'streamlit', 'matplotlib', 'ultralytics', 'tensorflow', 'supervision')"
        " if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
