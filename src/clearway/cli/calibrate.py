"""``clearway calibrate``: placeholder until issue #6 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("calibrate", 6, "Compute a stereo calibration from chessboard image pairs.")
