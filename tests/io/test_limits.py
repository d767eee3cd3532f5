"""Input limits (header-checked decoding, config bounds), damaged files in folders."""

from __future__ import annotations

import json
import resource

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from clearway.cli.main import cli
from clearway.config import load_config
from clearway.errors import ConfigError, InputError, SourceError
from clearway.eval.faults import write_png_of_size
from clearway.io.sources import open_source

from support.paths import shared_path


def invoke(*args, env=None):
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True, env=env)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    return res


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".webp", ".tiff", ".ppm", ".pgm"])
def test_header_size_of_every_format(ext):
    from clearway.io.decode import header_size

    img = np.random.default_rng(0).integers(0, 255, (37, 53, 3), np.uint8)
    if ext == ".pgm":
        img = img[:, :, 0]
    ok, buf = cv2.imencode(ext, img)
    assert ok
    assert header_size(buf.tobytes()) == (53, 37)


def test_header_size_of_real_files():
    from clearway.io.decode import header_size

    for p in sorted(shared_path("data", "detection", "coco128_train2017_subset", "images").glob("*.jpg"))[:5]:
        h, w = cv2.imread(str(p)).shape[:2]
        assert header_size(p.read_bytes()) == (w, h), p.name
    kitti = shared_path("data", "stereo", "kitti_object_000107", "image_2", "000107.png")
    assert header_size(kitti.read_bytes()) == (1242, 375)


def test_huge_png_is_refused_from_its_header_without_decoding(tmp_path):
    from clearway.io.decode import decode_image

    path = write_png_of_size(tmp_path / "bomb.png", 20000, 20000)
    assert path.stat().st_size < 2_000_000  # 400 Mpx of zeros compress to about 0.4 MB
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(SourceError, match=r"20000x20000 = 400.0 Mpx.*source.max_pixels"):
        decode_image(path)
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mib < 100  # the 1.2 GB decode never happened


def test_huge_png_run_is_a_clear_error(tmp_path):
    path = write_png_of_size(tmp_path / "bomb.png", 40000, 40000)
    res = invoke("run", path, "--no-progress")
    assert res.exit_code == 2 and "source.max_pixels" in res.output and "Traceback" not in res.output


def test_max_pixels_setting_and_check():
    from clearway.io.decode import check_pixels

    check_pixels((100, 100), 10_000, "x")
    with pytest.raises(SourceError, match="above the limit"):
        check_pixels((101, 100), 10_000, "x")
    assert load_config(overrides=["source.max_pixels=1000"]).source.max_pixels == 1000
    with pytest.raises(ConfigError, match="source.max_pixels"):
        load_config(overrides=["source.max_pixels=0"])


@pytest.mark.parametrize("key,value", [
    ("grid.smoothing_n", "1e9"), ("grid.smoothing_n", "301"), ("grid.smoothing_n", "0"),
    ("source.target_width", "200000"), ("grid.rows", "65"), ("grid.cols", "1000"),
    ("detector.threads", "100000"), ("depth.threads", "0"), ("detector.max_det", "1000000"),
    ("stereo.num_disparities", "4096"), ("detector.input_size", "100000"),
])
def test_config_bounds_name_the_key(key, value):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(overrides=[f"{key}={value}"])


def test_config_bounds_keep_the_presets_valid():
    for preset in ("desktop", "pi", "mcu", "glasses", "vehicle"):
        load_config(preset=preset)
    assert load_config(overrides=["grid.smoothing_n=300", "source.target_width=8192"]).grid.smoothing_n == 300


def test_bounds_through_the_cli():
    walk = shared_path("data", "video", "shakib75bd_test_video2.mp4")
    res = invoke("run", walk, "--set", "grid.smoothing_n=1e9", "--no-progress")
    assert res.exit_code == 2 and "'grid.smoothing_n'" in res.output
    res = invoke("run", walk, "--set", "source.target_width=200000", "--no-progress")
    assert res.exit_code == 2 and "'source.target_width'" in res.output


def test_damage_markers():
    from clearway.io.decode import damage

    img = np.random.default_rng(0).integers(0, 255, (64, 64, 3), np.uint8)
    jpg = cv2.imencode(".jpg", img)[1].tobytes()
    png = cv2.imencode(".png", img)[1].tobytes()
    assert damage(jpg) is None and damage(png) is None and damage(jpg + b"\x00\x00") is None
    assert "truncated JPEG" in damage(jpg[: len(jpg) // 3])
    assert "truncated PNG" in damage(png[:-20])


def test_binary_label_files_are_clear_errors(tmp_path):
    from clearway.eval.labels import read_class_names, read_yolo_labels
    from clearway.models.labels import read_labels

    bad = tmp_path / "bin.txt"
    bad.write_bytes(bytes(range(128, 256)) * 4)
    with pytest.raises(InputError, match="bin.txt: not a UTF-8 text label file"):
        read_yolo_labels(bad, 640, 480)
    with pytest.raises(InputError, match="bin.txt"):
        read_class_names(bad)
    from clearway.errors import ModelError

    with pytest.raises(ModelError, match="bin.txt is not UTF-8 text"):
        read_labels(bad)


# --------------------------------------------------------------------------- damaged files in folders


def _folder(tmp_path, bad_first: bool, truncate_last: bool):
    imgs = sorted(shared_path("data", "detection", "coco128_train2017_subset", "images").glob("*.jpg"))[:3]
    folder = tmp_path / "f"
    folder.mkdir()
    if bad_first:
        (folder / "000.jpg").write_bytes(b"not an image at all")
    for k, p in enumerate(imgs, 1):
        data = p.read_bytes()
        if truncate_last and k == 3:
            data = data[: len(data) // 3]
        (folder / f"{k:03d}.jpg").write_bytes(data)
    return folder


def test_folder_whose_first_file_is_bad_is_not_refused_whole(tmp_path, monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    folder = _folder(tmp_path, bad_first=True, truncate_last=False)
    src = open_source(folder)
    frames = list(src.frames())
    src.close()
    assert len(frames) == 3 and src.stats.failed == 1
    res = invoke("run", folder, "--preset", "desktop", "--jsonl", tmp_path / "o.jsonl", "--no-progress")
    assert res.exit_code == 0, res.output
    recs = [json.loads(x) for x in (tmp_path / "o.jsonl").read_text().splitlines()]
    assert sum(r.get("kind") == "source_error" for r in recs) == 1
    assert sum(r.get("kind", "frame") == "frame" and "decision" in r for r in recs) == 3


def test_folder_with_only_bad_files_is_refused(tmp_path):
    folder = tmp_path / "bad"
    folder.mkdir()
    for i in range(3):
        (folder / f"{i}.png").write_bytes(b"garbage")
    with pytest.raises(SourceError, match=r"cannot read a frame.*\(and 2 more\)"):
        open_source(folder)


def test_truncated_jpeg_later_in_a_folder_is_flagged_on_its_frame(tmp_path):
    folder = _folder(tmp_path, bad_first=False, truncate_last=True)
    src = open_source(folder)
    frames = list(src.frames())
    src.close()
    assert [f.decode_error is not None for f in frames] == [False, False, True]
    assert all(f.raw_size is not None and not f.live for f in frames)
