"""``clearway run``: placeholder until issue #8 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("run", 8, "Run the pipeline on a camera, video, image folder or stream.")
