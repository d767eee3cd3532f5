"""``clearway models``: placeholder until issue #3 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("models", 3, "List, inspect, fetch and verify models.")
