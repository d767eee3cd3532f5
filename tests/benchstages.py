"""Stand-in pipeline stages for the bench and eval tests (real work, recorded sub-timings).

They stand in for the detector and grid stages of other helpers so that ``clearway bench`` and the
eval runners can be tested end to end on this branch; they are not clearway implementations.
"""

from __future__ import annotations

import cv2
import numpy as np

from clearway.pipeline import timer
from clearway.types import Action, Decision, Detections, ObstacleGrid


class StandInDetector:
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


class StandInGrid:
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


class StandInDecide:
    name = "decide"

    def __call__(self, result):
        centre = result.grid.occupancy[:, 2:6].any()
        result.decision = Decision(Action.STOP if centre else Action.FORWARD, "stop" if centre else "go")


def build_detector(config, size=160):
    return StandInDetector(size)


def build_grid(config):
    return StandInGrid(config.grid.rows, config.grid.cols, config.grid.smoothing_n)


def build_decide(config):
    return StandInDecide()


CONFIG_TOML = """
[reasoning]
enabled = false

[[pipeline.extra_stages]]
group = "perception"
factory = "benchstages:build_detector"
options = {{ size = {size} }}

[[pipeline.extra_stages]]
group = "mapping"
factory = "benchstages:build_grid"

[[pipeline.extra_stages]]
group = "reasoning"
factory = "benchstages:build_decide"
"""


def write_config(path, size=160):
    path.write_text(CONFIG_TOML.format(size=size))
    return path
