"""Training -> export -> pipeline chain (the training venv), and the refusals that need no torch.

The chain runs ``.venv-train/bin/clearway`` (``make train-env``): convert 8 stairs images, train YOLOv8n
for 1 epoch at 64 px and the FOMO-style model for 1 epoch, export both to ONNX float and int8, and run
each exported file in every preset's pipeline. Skipped without the training venv, except under CI=true.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clearway.config import PRESETS, load_config
from clearway.detect.factory import load_detector
from clearway.errors import InputError
from clearway.export.quantize import tail_nodes
from clearway.train.ultralytics_train import check_data, resolve_model

from support.paths import IN_CI, REPO, shared_path

TRAIN_BIN = REPO / ".venv-train" / "bin"


def test_refuses_a_pt_that_would_be_downloaded(tmp_path):
    with pytest.raises(InputError, match="Ultralytics would download it"):
        resolve_model("yolov8n.pt")
    with pytest.raises(InputError, match="must be a local .pt file or a model .yaml"):
        resolve_model("yolov8n")


def test_refuses_a_dataset_that_would_be_downloaded(tmp_path):
    (tmp_path / "data.yaml").write_text("names: [a]\ntrain: images/train\nval: images/val\n"
                                        "download: https://example.com/x.zip\n")
    with pytest.raises(InputError, match="nothing is downloaded"):
        check_data(tmp_path / "data.yaml")


def test_tail_nodes_are_the_post_processing_after_the_last_conv():
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    w = helper.make_tensor("w", TensorProto.FLOAT, [2, 3, 1, 1], np.ones(6, np.float32))
    nodes = [helper.make_node("Relu", ["x"], ["r"], name="pre"),
             helper.make_node("Conv", ["r", "w"], ["c"], name="conv"),
             helper.make_node("Sigmoid", ["c"], ["s"], name="sig"),
             helper.make_node("Transpose", ["s"], ["y"], perm=[0, 2, 3, 1], name="tr")]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 4, 4])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4, 4, 2])], [w])
    assert tail_nodes(helper.make_model(g)) == ["sig", "tr"]
    assert onnx is not None


def _train_env() -> Path:
    exe = TRAIN_BIN / "clearway"
    if not exe.exists():
        msg = f"training venv missing ({exe}): make train-env"
        if IN_CI:
            pytest.fail(msg + " (CI must run the chain)")
        pytest.skip(msg)
    return exe


def _run(exe: Path, *args: str, timeout: float = 300) -> str:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=timeout, env=env)
    tail = f"{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    assert p.returncode == 0, f"clearway {' '.join(args)} failed ({p.returncode}):\n{tail}"
    return p.stdout


def _in_every_preset(model: Path, names: list[str], frames: list[np.ndarray], calibration: Path,
                     pair: tuple[np.ndarray, np.ndarray]) -> None:
    """The exported file runs in each preset's pipeline with its own labels (the stereo vehicle preset on
    a real rectified pair with its calibration)."""
    from clearway.pipeline import Pipeline
    from clearway.types import Frame

    det = load_detector(model)
    assert [n for _, n in sorted(det.names.items())] == names
    for preset in [p for p in PRESETS if p != "vehicle-quality"]:  # vehicle's detector, + seconds of HITNet
        cfg = load_config(None, preset, {"detector": {"enabled": True, "model": str(model), "family": "auto",
                                                      "input_size": None, "classes": None, "grayscale": False,
                                                      "track": False},
                                         "speech": {"enabled": False},
                                         **({"stereo": {"calibration": str(calibration)}} if preset == "vehicle"
                                            else {}),
                                         "output": {"video": None, "jsonl": None, "udp": None, "serial": None,
                                                    "show": False}})
        with Pipeline.from_config(cfg) as pipe:
            views = [pair] if preset == "vehicle" else [(f, None) for f in frames]
            for i, (left, right) in enumerate(views):
                res = pipe.process(Frame(image=left, index=i, timestamp=i / 10, right=right))
                assert not res.errors, (preset, res.errors)
                assert res.detections is not None and set(res.detections.names.values()) <= set(names) | {""}
                assert res.grid is not None


@pytest.mark.slow
def test_chain_convert_train_export_pipeline(tmp_path, monkeypatch):
    exe = _train_env()
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))  # the presets' depth / stereo models
    import cv2

    src = shared_path("data", "training", "stairs_voc", "train")
    small = tmp_path / "voc"
    small.mkdir()
    for xml in sorted(src.glob("*.xml"))[:24:3]:  # 8 images, 8 different source frames
        for f in (xml, xml.with_suffix(".jpg")):
            (small / f.name).symlink_to(f)
    data = tmp_path / "data"
    out = _run(exe, "data", "convert", str(small), str(data), "--split", "50/50/0")
    assert "8 images" in out
    yml = data / "data.yaml"
    out = _run(exe, "train", "yolo", "--data", str(yml), "--epochs", "1", "--imgsz", "64", "--batch", "4",
               "--project", str(tmp_path / "runs"), "--name", "yolo", "--no-cache", "--threads", "1")
    best = tmp_path / "runs" / "yolo" / "weights" / "best.pt"
    assert best.is_file(), out
    _run(exe, "export", str(best), "--data", str(yml), "--calib", "4", "--bench-frames", "2",
         "--out", str(tmp_path / "yexp"))
    out = _run(exe, "train", "fomo", "--data", str(yml), "--epochs", "1", "--imgsz", "64", "--batch", "4",
               "--project", str(tmp_path / "runs"), "--name", "fomo", "--threads", "1")
    _run(exe, "export", str(tmp_path / "runs" / "fomo" / "best.pt"), "--data", str(yml), "--calib", "4",
         "--bench-frames", "0", "--out", str(tmp_path / "fexp"))
    report = (tmp_path / "yexp" / "export_report.md").read_text()
    assert "best_float.onnx" in report and "best_int8.onnx" in report and "clearway bench" in report
    frames = [cv2.imread(str(p)) for p in sorted((data / "images").glob("*.jpg"))[:2]]
    kitti = shared_path("data", "stereo", "kitti_object_000107")  # the vehicle preset's stereo rig
    calib, pair = kitti / "calib" / "000107.txt", (cv2.imread(str(kitti / "image_2" / "000107.png")),
                                                    cv2.imread(str(kitti / "image_3" / "000107.png")))
    for model in (tmp_path / "yexp" / "best_float.onnx", tmp_path / "yexp" / "best_int8.onnx",
                  tmp_path / "fexp" / "best_int8.onnx"):
        _in_every_preset(model, ["Stairs"], frames, calib, pair)
    fomo = load_detector(tmp_path / "fexp" / "best_int8.onnx")
    assert fomo.family == "fomo" and tuple(fomo.session.outputs[0].shape) == (1, 8, 8, 2)
    assert sys.executable  # the chain ran in the training venv; this process only loaded the results
