"""``clearway bench``: placeholder until issue #9 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("bench", 9, "Measure per-stage speed of presets/configs.")
