"""TEST-ONLY stand-in stages for the io tests, used until the real stages are merged on main.

* ``YoloStandin`` runs the shared YOLOv8n int8 ONNX model with onnxruntime (letterbox,
  decode, OpenCV NMS): a minimal stand-in for ``clearway.detect`` (detect helper).
* ``grid_standin`` marks cells a box overlaps: stand-in for ``clearway.grid`` (grid helper).
* ``decide_standin``: STOP when a centre cell of the lower half is occupied, else FORWARD:
  stand-in for ``clearway.reasoning`` (reasoning helper).

The lead replaces them with the real builders after merging; nothing in ``src/`` uses them.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from clearway.pipeline import FunctionStage, timer
from clearway.types import Action, Decision, Detections, ObstacleGrid


class YoloStandin:
    name = "detector"

    def __init__(self, model: str, conf: float = 0.25, iou: float = 0.45, size: int = 640):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 2
        self.session = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
        self.input = self.session.get_inputs()[0].name
        self.conf, self.iou, self.size = conf, iou, size
        labels = Path(model).with_name("coco80.txt")  # shared label file next to the model
        self.names = dict(enumerate(labels.read_text().split("\n"))) if labels.exists() else {}

    def __call__(self, result) -> None:
        img = result.frame.image
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        h, w = img.shape[:2]
        s = self.size / max(h, w)
        nh, nw = round(h * s), round(w * s)
        top, left = (self.size - nh) // 2, (self.size - nw) // 2
        canvas = np.full((self.size, self.size, 3), 114, np.uint8)
        canvas[top:top + nh, left:left + nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)
        blob = canvas[:, :, ::-1].transpose(2, 0, 1)[None].astype(np.float32) / 255.0
        with timer(result, "detector.inference"):
            out = self.session.run(None, {self.input: blob})[0][0].T  # (8400, 84)
        scores = out[:, 4:]
        cls = scores.argmax(1)
        conf = scores[np.arange(len(cls)), cls]
        keep = conf >= self.conf
        boxes, conf, cls = out[keep, :4], conf[keep], cls[keep]
        xyxy = np.stack([boxes[:, 0] - boxes[:, 2] / 2, boxes[:, 1] - boxes[:, 3] / 2,
                         boxes[:, 0] + boxes[:, 2] / 2, boxes[:, 1] + boxes[:, 3] / 2], 1)
        xyxy = (xyxy - [left, top, left, top]) / s
        xyxy = np.clip(xyxy, 0, [w - 1, h - 1, w - 1, h - 1])
        idx = cv2.dnn.NMSBoxes(xyxy.tolist(), conf.tolist(), self.conf, self.iou) if len(conf) else []
        idx = np.asarray(idx, int).reshape(-1)
        names = {int(c): self.names.get(int(c), f"class_{int(c)}") for c in cls[idx]}
        result.detections = Detections(xyxy[idx], conf[idx], cls[idx], names)


def grid_standin(result, rows: int = 6, cols: int = 8) -> None:
    h, w = result.frame.height, result.frame.width
    occ = np.zeros((rows, cols), bool)
    dets = result.detections if result.detections is not None else Detections.empty()
    for x1, y1, x2, y2 in dets.xyxy:
        r0, r1 = int(y1 * rows / h), min(rows - 1, int(y2 * rows / h))
        c0, c1 = int(x1 * cols / w), min(cols - 1, int(x2 * cols / w))
        occ[r0:r1 + 1, c0:c1 + 1] = True
    result.grid_raw = result.grid = ObstacleGrid(occ)


def decide_standin(result) -> None:
    occ = result.grid.occupancy
    rows, cols = occ.shape
    centre = occ[rows // 2:, cols // 3: cols - cols // 3]
    if centre.any():
        result.decision = Decision(Action.STOP, "Stop. Obstacle ahead.", ("centre blocked",), 2, "standin")
    else:
        result.decision = Decision(Action.FORWARD, "Path clear.", (), 0, "standin")


def build_yolo(config, model: str):
    return YoloStandin(model)


def build_grid(config):
    return FunctionStage("grid", lambda r: grid_standin(r, config.grid.rows, config.grid.cols))


def build_decide(config):
    return FunctionStage("decide", decide_standin)


class Failing:
    """Raises on the given frame indices (a stage failure on one frame)."""

    name = "flaky"

    def __init__(self, fail_on=()):
        self.fail_on = set(fail_on)

    def __call__(self, result) -> None:
        if result.frame.index in self.fail_on:
            raise RuntimeError(f"boom on frame {result.frame.index}")


class Sleepy:
    """Sleeps ``seconds`` on the given frames (``None`` = every frame): a slow or hanging model."""

    name = "sleepy"

    def __init__(self, seconds: float, on=None):
        self.seconds, self.on = seconds, None if on is None else set(on)

    def __call__(self, result) -> None:
        if self.on is None or result.frame.index in self.on:
            time.sleep(self.seconds)


def build_failing(config, fail_on=()):
    return Failing(fail_on)


def build_sleepy(config, seconds=0.05, on=None):
    return Sleepy(seconds, on)


def standin_toml(model: str | None = None, extra: str = "") -> str:
    """A config file body plugging the stand-ins in through ``[[pipeline.extra_stages]]``."""
    parts = ["[reasoning]\nenabled = false\n"]
    if model:
        parts.append(f'[[pipeline.extra_stages]]\ngroup = "perception"\nfactory = "io_standins:build_yolo"\n'
                     f'options = {{ model = "{model}" }}\n')
    parts.append('[[pipeline.extra_stages]]\ngroup = "mapping"\nfactory = "io_standins:build_grid"\n')
    parts.append('[[pipeline.extra_stages]]\ngroup = "reasoning"\nfactory = "io_standins:build_decide"\n')
    return "\n".join(parts) + extra


class FakeSource:
    """A file-like source that yields ``n_ok`` frames, then its reader raises (not a SourceError)."""

    live = False
    name = "fake-file"
    fps = 30.0
    skip = 1
    expected_frames = None

    def __init__(self, n_ok: int):
        from clearway.io.sources import SourceStats

        self.n_ok = n_ok
        self.stats = SourceStats()
        self.on_event = None

    def frames(self):
        from clearway.types import Frame

        for i in range(self.n_ok):
            self.stats.read += 1
            yield Frame(np.full((48, 64, 3), i, np.uint8), index=i, timestamp=i / 30, source=self.name)
        raise OSError("sensor died")

    def interrupt(self):
        pass

    def close(self):
        pass
