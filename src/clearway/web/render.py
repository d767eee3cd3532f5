"""What the web page shows of a :class:`~clearway.types.FrameResult` (pure functions)."""

from __future__ import annotations

import cv2
import numpy as np

from ..types import FrameResult, ObstacleGrid


def annotated(result: FrameResult) -> np.ndarray:
    """The frame with boxes, zones, the grid and the decision drawn on it (BGR)."""
    img = result.frame.image
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
    h, w = img.shape[:2]
    if result.grid is not None:
        g = result.grid
        for r in range(g.rows):
            for c in range(g.cols):
                if g.occupancy[r, c]:
                    x0, y0 = int(c * w / g.cols), int(r * h / g.rows)
                    x1, y1 = int((c + 1) * w / g.cols), int((r + 1) * h / g.rows)
                    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 255), 1)
    if result.detections is not None:
        for (x1, y1, x2, y2), name in zip(result.detections.xyxy.astype(int), result.detections.class_name):
            cv2.rectangle(img, (x1, y1), (x2, y2), (0, 200, 0), 2)
            cv2.putText(img, str(name), (x1, max(12, y1 - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 200, 0), 1)
    cv2.putText(img, decision_text(result), (8, h - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
    return img


def decision_text(result: FrameResult) -> str:
    d = result.decision
    return "no decision" if d is None else f"{d.action.value.upper()}: {d.message}"


def grid_text(grid: ObstacleGrid) -> str:
    """Rows of ``#`` (obstacle) and ``.`` (free), top row first."""
    return "\n".join("".join("#" if v else "." for v in row) for row in grid.occupancy)


def dense_map(result: FrameResult) -> np.ndarray | None:
    """A colour map of the disparity or depth nearness, if the frame has one."""
    if result.disparity is not None:
        d = result.disparity
        v = np.where(d.valid, d.values, 0)
        top = float(v.max()) or 1.0
        img = cv2.applyColorMap((v / top * 255).astype(np.uint8), cv2.COLORMAP_JET)
        img[~d.valid] = 0
        return img
    if result.depth is not None:
        return cv2.applyColorMap((result.depth.nearness * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    return None
