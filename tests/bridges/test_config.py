"""Bridges are off unless asked for; their config keys and ``clearway run`` flags; clear errors."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from clearway.cli.run import cli_overrides
from clearway.config import Config, load_config
from clearway.errors import ConfigError
from clearway.pipeline import Pipeline


def test_off_unless_asked_for():
    blind_ok = Config.model_validate({"reasoning": {"enabled": False}})  # no perception needed without reasoning
    assert "bridges" not in [s.name for s in Pipeline.from_config(blind_ok).stages]
    for preset in ("desktop", "pi", "mcu", "glasses", "vehicle"):
        assert not load_config(preset=preset).bridges.requested


@pytest.mark.parametrize("key, value", [("bridges.jpeg_quality", "0"), ("bridges.topic_prefix", "clearway"),
                                        ("bridges.mavlink_rate_hz", "0"), ("bridges.camera_hfov_deg", "180"),
                                        ("bridges.mavlink_fail_safe", "far"), ("bridges.mcap_compression", "gzip")])
def test_bad_values_name_the_key(key, value):
    with pytest.raises(ConfigError, match=key.split(".")[1]):
        load_config(overrides=[f"{key}={value}"])


def test_run_flags_map_to_the_bridges_section():
    base = dict(right=None, model=None, grid=None, smoothing=None, depth=None, calibration=None, speech=None,
                speed=None, video=None, jsonl=None, udp=None, serial=None, show=False)
    assert "bridges" not in cli_overrides(**base)
    got = cli_overrides(**base, mcap="a.mcap", foxglove="127.0.0.1:8765", mavlink="udpout:127.0.0.1:14550",
                        ros_node=True)
    assert got["bridges"] == {"mcap": "a.mcap", "foxglove": "127.0.0.1:8765",
                              "mavlink": "udpout:127.0.0.1:14550", "ros_node": True}


def test_foxglove_flag_value_is_optional(monkeypatch):
    from clearway.cli import run as run_cli

    seen = {}

    def fake_run(source, cfg, **kw):
        seen["cfg"] = cfg
        raise SystemExit(0)

    monkeypatch.setattr("clearway.io.runner.run", fake_run)
    from clearway.cli.main import cli

    for args, expected in ((["--foxglove"], "127.0.0.1:8765"), (["--foxglove", "0.0.0.0:9001"], "0.0.0.0:9001")):
        res = CliRunner().invoke(cli, ["run", "x.mp4", *args, "-q"])
        assert res.exit_code == 0, res.output
        assert seen["cfg"].bridges.foxglove == expected
    assert run_cli is not None


def test_bad_bridge_targets_fail_before_the_first_frame(tmp_path):
    from clearway.cli.main import cli

    (tmp_path / "f").write_text("x")
    res = CliRunner().invoke(cli, ["run", "0", "--mcap", str(tmp_path / "f" / "o.mcap"), "-q"])
    assert res.exit_code == 2 and "cannot write MCAP" in res.output and "Traceback" not in res.output
    res = CliRunner().invoke(cli, ["run", "0", "--mavlink", "udpout:nohost.invalid:1", "-q"])
    assert res.exit_code == 2 and "cannot resolve" in res.output


@pytest.mark.parametrize("module, key, value, extra", [("foxglove", "foxglove", "127.0.0.1:0", "foxglove"),
                                                       ("pymavlink", "mavlink", "udpout:127.0.0.1:1", "mavlink"),
                                                       ("mcap_ros2", "mcap", "x.mcap", "ros")])
def test_a_missing_extra_names_it(monkeypatch, tmp_path, module, key, value, extra):
    import sys

    from clearway.bridges.stage import check_config
    from clearway.errors import MissingExtraError

    monkeypatch.setitem(sys.modules, module, None)  # import fails as if not installed
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MissingExtraError, match=rf"clearway\[{extra}\]"):
        check_config(Config.model_validate({"bridges": {key: value}}))
