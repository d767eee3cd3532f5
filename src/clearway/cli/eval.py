"""``clearway eval``: placeholder until issue #9 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("eval", 9, "Evaluate grids, navigation, depth, detection and stereo against ground truth.")
