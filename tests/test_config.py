import pytest

from clearway.config import PRESETS, Config, load_config, parse_override, with_overrides
from clearway.errors import ConfigError


def test_defaults_valid():
    c = Config()
    assert (c.grid.rows, c.grid.cols, c.grid.smoothing_n) == (6, 8, 5)
    assert c.stereo.block_size == 5 and c.stereo.uniqueness_ratio == 15 and c.stereo.method == "sgbm"


@pytest.mark.parametrize("name", PRESETS)
def test_presets_load(name):
    c = load_config(preset=name)
    assert c.preset == name


def test_preset_contents():
    assert load_config(preset="desktop").detector.model == "clearway-yolov8n-int8-tflite"
    mcu = load_config(preset="mcu")  # the smallest detector of obstacle classes (the face-only FOMO is refused)
    assert mcu.detector.model == "clearway-fastestdet" and mcu.source.target_width == 320
    g = load_config(preset="glasses")
    assert g.depth.enabled and g.speech.enabled and g.detector.enabled
    v = load_config(preset="vehicle")
    assert v.stereo.enabled and v.collision.enabled


def test_file_and_overrides(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('preset = "desktop"\n[grid]\nrows = 3\ncols = 4\n')
    c = load_config(p, overrides=["grid.smoothing_n=7", "detector.model=my.onnx", "detector.classes=['person']"])
    assert (c.grid.rows, c.grid.cols, c.grid.smoothing_n) == (3, 4, 7)
    assert c.detector.model == "my.onnx" and c.detector.classes == ["person"] and c.detector.enabled
    y = tmp_path / "c.yaml"
    y.write_text("grid:\n  rows: 9\n  cols: 12\n")
    assert load_config(y).grid.cols == 12


@pytest.mark.parametrize(
    "override, match",
    [
        ("grid.colz=3", "unknown key 'grid.colz'"),
        ("bogus.x=1", "unknown key 'bogus'"),
        ("grid.rows=banana", "'grid.rows'"),
        ("grid.rows=0", "'grid.rows'"),
        ("grid.rows=65", "'grid.rows'"),
        ("detector.conf=1.5", "'detector.conf'"),
        ("stereo.num_disparities=60", "'stereo.num_disparities'"),
    ],
)
def test_errors_name_the_key(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config(overrides=[override])


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid\nrows=")
    with pytest.raises(ConfigError, match="cannot parse"):
        load_config(bad)
    with pytest.raises(ConfigError, match="unknown preset"):
        load_config(preset="toaster")
    with pytest.raises(ConfigError, match="section.key=value"):
        parse_override("grid.rows")


def test_cross_field_validation():
    with pytest.raises(ConfigError, match="zone_left"):
        load_config(overrides=["reasoning.zone_left=0.8"])


def test_with_overrides():
    c = with_overrides(Config(), {"grid": {"rows": 3}})
    assert c.grid.rows == 3 and c.grid.cols == 8
