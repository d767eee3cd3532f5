"""Stereo vision (seed 004): calibration, rectification, SGBM disparity, metric distance, collision warning.

Public API::

    calib = load_calibration("calib.txt")          # KITTI / Middlebury / OpenCV YAML or JSON
    disp = compute_disparity(left, right, calib)   # -> clearway.types.Disparity (invalid masked)
    dist = object_distances(detections, disp, cfg.box_shrink, cfg.min_valid_px)  # (N,) m, NaN = unknown
"""

from __future__ import annotations

from .calibration import StereoCalibration, load_calibration
from .disparity import StereoMatcher, compute_disparity
from .distance import object_distances

__all__ = ["StereoCalibration", "StereoMatcher", "compute_disparity", "load_calibration", "object_distances"]
