"""``clearway web``: placeholder until issue #11 lands."""

from __future__ import annotations

from .common import not_built

command = not_built("web", 11, "Start the Streamlit web app.")
