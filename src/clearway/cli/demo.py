"""``clearway demo``: placeholder until issue #10 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("demo", 10, "Offline demo on a generated stereo scene (no camera, no weights).")
