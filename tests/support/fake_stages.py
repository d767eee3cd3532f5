"""Fake pipeline stages, sources and models for the tests: small, deterministic, with known behaviour.

None of them is a clearway implementation; they exercise the pipeline, the run loop, ``clearway bench``
and the eval runners around them. The ``build_*`` functions are ``[[pipeline.extra_stages]]`` factories
(``factory = "support.fake_stages:build_grid"``); :func:`standin_toml` and :func:`write_config` write
config files that plug them in.

* Run-loop set (io tests): :class:`OnnxYolo` (the shared YOLOv8n ONNX model through onnxruntime),
  :func:`overlap_grid`, :func:`centre_decide`, :class:`Failing`, :class:`Sleepy`.
* Bench set (bench and eval tests): :class:`BlobDetector`, :class:`VotingGrid`, :class:`BandDecide`,
  each recording sub-timings.
* Pipeline set: :class:`FakeDetector`, :class:`FakeDepth`, :func:`fake_grid`, :func:`fake_decide`,
  :class:`BoxSource`, :class:`CentrePersonDetector`.
* Sources and readers: :class:`FakeSource` (a file that dies), :class:`FakeLive` (a camera reader).
* Models for the eval runners: :class:`Oracle` (detector), :class:`ScaledDepth` (depth).
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from clearway.pipeline import FunctionStage, timer
from clearway.types import Action, Decision, DepthMap, Detections, ObstacleGrid

from support.media import synthetic

# --------------------------------------------------------------------------- run-loop set (io tests)


class OnnxYolo:
    """Detector stage: the YOLOv8n ONNX model with onnxruntime, letterbox to ``size``, OpenCV NMS.

    Boxes are in frame pixels; class names come from ``coco80.txt`` next to the model.
    """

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


def overlap_grid(result, rows: int = 6, cols: int = 8) -> None:
    """Grid stage: every cell a detection box overlaps is occupied (no smoothing: ``grid_raw == grid``)."""
    h, w = result.frame.height, result.frame.width
    occ = np.zeros((rows, cols), bool)
    dets = result.detections if result.detections is not None else Detections.empty()
    for x1, y1, x2, y2 in dets.xyxy:
        r0, r1 = int(y1 * rows / h), min(rows - 1, int(y2 * rows / h))
        c0, c1 = int(x1 * cols / w), min(cols - 1, int(x2 * cols / w))
        occ[r0:r1 + 1, c0:c1 + 1] = True
    result.grid_raw = result.grid = ObstacleGrid(occ)


def centre_decide(result) -> None:
    """Reasoning stage: STOP when a cell of the lower half's centre third is occupied, else FORWARD."""
    occ = result.grid.occupancy
    rows, cols = occ.shape
    centre = occ[rows // 2:, cols // 3: cols - cols // 3]
    if centre.any():
        result.decision = Decision(Action.STOP, "Stop. Obstacle ahead.", ("centre blocked",), 2, "standin")
    else:
        result.decision = Decision(Action.FORWARD, "Path clear.", (), 0, "standin")


def build_yolo(config, model: str):
    return OnnxYolo(model)


def build_grid(config):
    return FunctionStage("grid", lambda r: overlap_grid(r, config.grid.rows, config.grid.cols))


def build_decide(config):
    return FunctionStage("decide", centre_decide)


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
    """A config file body: reasoning off, the run-loop set plugged in (the detector only with ``model``)."""
    parts = ["[reasoning]\nenabled = false\n"]
    if model:
        parts.append(f'[[pipeline.extra_stages]]\ngroup = "perception"\nfactory = "support.fake_stages:build_yolo"\n'
                     f'options = {{ model = "{model}" }}\n')
    parts.append('[[pipeline.extra_stages]]\ngroup = "mapping"\nfactory = "support.fake_stages:build_grid"\n')
    parts.append('[[pipeline.extra_stages]]\ngroup = "reasoning"\nfactory = "support.fake_stages:build_decide"\n')
    return "\n".join(parts) + extra


# --------------------------------------------------------------------------- bench set (bench and eval tests)


class BlobDetector:
    """Finds bright blobs: resize (preprocess), blur+threshold (inference), contours (postprocess)."""

    name = "detector"

    def __init__(self, size: int = 160):
        self.size = size

    def __call__(self, result):
        img = result.frame.image
        with timer(result, "detector.preprocess"):
            gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
            small = cv2.resize(gray, (self.size, self.size), interpolation=cv2.INTER_AREA)
        with timer(result, "detector.inference"):
            mask = (cv2.GaussianBlur(small, (5, 5), 0) > 200).astype(np.uint8)
        with timer(result, "detector.postprocess"):
            n, _, stats, _ = cv2.connectedComponentsWithStats(mask)
            sx, sy = img.shape[1] / self.size, img.shape[0] / self.size
            boxes = [[x * sx, y * sy, (x + w) * sx, (y + h) * sy] for x, y, w, h, a in stats[1:n] if a >= 4]
        result.detections = Detections(np.array(boxes, np.float32).reshape(-1, 4), [0.9] * len(boxes),
                                       [0] * len(boxes), {0: "blob"})


class VotingGrid:
    """Projects boxes onto a rows x cols grid and majority-votes over the last n grids."""

    name = "grid"

    def __init__(self, rows=6, cols=8, n=5):
        self.rows, self.cols, self.n = rows, cols, n
        self.history = []

    def reset(self):
        self.history = []

    def __call__(self, result):
        h, w = result.frame.image.shape[:2]
        with timer(result, "grid.project"):
            occ = np.zeros((self.rows, self.cols), bool)
            for x1, y1, x2, y2 in result.detections.xyxy:
                r1, r2 = int(y1 * self.rows / h), int(np.ceil(y2 * self.rows / h))
                c1, c2 = int(x1 * self.cols / w), int(np.ceil(x2 * self.cols / w))
                occ[r1:r2, c1:c2] = True
        with timer(result, "grid.smooth"):
            self.history = [*self.history[-(self.n - 1):], occ]
            smooth = np.sum(self.history, axis=0) >= self.n // 2 + 1
        result.grid_raw = ObstacleGrid(occ)
        result.grid = ObstacleGrid(smooth)


class BandDecide:
    """STOP when any cell of columns 2-5 (the centre band of an 8-column grid) is occupied, else FORWARD."""

    name = "decide"

    def __call__(self, result):
        centre = result.grid.occupancy[:, 2:6].any()
        result.decision = Decision(Action.STOP if centre else Action.FORWARD, "stop" if centre else "go")


def build_blob_detector(config, size=160):
    return BlobDetector(size)


def build_voting_grid(config):
    return VotingGrid(config.grid.rows, config.grid.cols, config.grid.smoothing_n)


def build_band_decide(config):
    return BandDecide()


CONFIG_TOML = """
[reasoning]
enabled = false

[[pipeline.extra_stages]]
group = "perception"
factory = "support.fake_stages:build_blob_detector"
options = {{ size = {size} }}

[[pipeline.extra_stages]]
group = "mapping"
factory = "support.fake_stages:build_voting_grid"

[[pipeline.extra_stages]]
group = "reasoning"
factory = "support.fake_stages:build_band_decide"
"""


def write_config(path, size=160):
    """Write a config file plugging the bench set in (reasoning off) to ``path``; returns ``path``."""
    path.write_text(CONFIG_TOML.format(size=size))
    return path


# --------------------------------------------------------------------------- pipeline set


class FakeDetector:
    """One person box at (0, 0, 10, 10); raises on ``fail_on`` frames; sleeps ``delay`` s (timed as inference)."""

    name = "fake_detector"

    def __init__(self, fail_on=(), delay=0.0):
        self.fail_on = set(fail_on)
        self.delay = delay

    def __call__(self, result):
        if result.frame.index in self.fail_on:
            raise RuntimeError("model hang")
        with timer(result, "fake_detector.inference"):
            time.sleep(self.delay)
        result.detections = Detections([[0, 0, 10, 10]], [0.9], [0], {0: "person"})


class FakeDepth:
    """A depth stage that only sleeps ``delay`` s (writes nothing)."""

    name = "fake_depth"

    def __init__(self, delay=0.0):
        self.delay = delay

    def __call__(self, result):
        time.sleep(self.delay)


def fake_grid(result):
    """A 6 x 8 grid with cell (0, 0) occupied when there is any detection."""
    occ = np.zeros((6, 8), bool)
    occ[0, 0] = len(result.detections) > 0
    result.grid = ObstacleGrid(occ)


def fake_decide(result):
    """STOP when any grid cell is occupied, else FORWARD."""
    blocked = result.grid.occupancy.any()
    result.decision = Decision(Action.STOP if blocked else Action.FORWARD, "x")


def build_fake_detector(config, delay=0.0):
    return FakeDetector(delay=delay)


def build_fake_grid(config):
    return FunctionStage("grid", fake_grid)


def build_fake_decide(config):
    return FunctionStage("decide", fake_decide)


class BoxSource:
    """A fake detector: one box per frame from a list (None = missed detection)."""

    name = "fake_detector"

    def __init__(self, boxes, distance=None):
        self.boxes, self.distance = boxes, distance

    def __call__(self, result):
        b = self.boxes[result.frame.index]
        if b is None:
            result.detections = Detections.empty()
        else:
            d = None if self.distance is None else [self.distance]
            result.detections = Detections([b], [0.9], [0], {0: "person"}, distance_m=d)


class CentrePersonDetector:
    """One person box (28, 10, 36, 40) on every frame: the centre of a 64 x 48 frame, no distance."""

    name = "fake_detector"

    def __call__(self, result):
        result.detections = Detections([[28, 10, 36, 40]], [0.9], [0], {0: "person"})


def build_centre_person(config):
    return CentrePersonDetector()


# --------------------------------------------------------------------------- sources and readers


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


class FakeLive:
    """A camera-like reader: ``period`` s per frame; raises after ``fail_after`` frames; stalls once."""

    def __init__(self, period=0.005, fail_after=None, stall_at=None, stall_s=0.0, counter=None):
        self.period, self.fail_after, self.stall_at, self.stall_s = period, fail_after, stall_at, stall_s
        self.n = 0
        self.counter = counter if counter is not None else {"opens": 0}
        self.counter["opens"] += 1

    def read(self):
        if self.fail_after is not None and self.n >= self.fail_after:
            raise OSError("camera unplugged")
        if self.stall_at is not None and self.n == self.stall_at:
            time.sleep(self.stall_s)
        time.sleep(self.period)
        self.n += 1
        return True, synthetic(self.n)

    def release(self):
        pass


# --------------------------------------------------------------------------- models for the eval runners


class Oracle:
    """A detector model that returns the GT of the dataset, image by image, in reading order."""

    name = "oracle"

    def __init__(self, samples, names_to_coco=None):
        self.samples = iter(samples)

    def detect(self, image):
        s = next(self.samples)
        assert image.shape[:2] == (s.height, s.width)
        keep = ~s.ignore
        names = sorted(set(s.names))
        ids = [names.index(n) for n in np.array(s.names)[keep]]
        return Detections(s.xyxy[keep], np.full(int(keep.sum()), 0.9), ids, dict(enumerate(names)))


class ScaledDepth:
    """A depth model: GT x 1.1 where GT exists (10 m elsewhere), image by image in reading order."""

    name = "scaled-gt"

    def __init__(self, samples):
        self.samples = iter(samples)

    def estimate(self, image):
        gt = next(self.samples).gt()
        metric = np.where(np.isfinite(gt), gt * 1.1, 10.0).astype(np.float32)
        near = 1.0 / metric
        return DepthMap((near - near.min()) / (near.max() - near.min()), metric_m=metric)
