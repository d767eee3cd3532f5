"""The Foxglove layout in docs/ is what the foxglove-sdk layout model generates, and names only our topics."""

from __future__ import annotations

import importlib.util
import json
import re

import pytest

from clearway.bridges.ros_schemas import TOPICS

from support.paths import REPO

DOCS = REPO / "docs" / "robotics"


def test_layout_file_is_current_and_names_real_topics():
    pytest.importorskip("foxglove.layouts")
    spec = importlib.util.spec_from_file_location("make_layout", DOCS / "make_layout.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    committed = json.loads((DOCS / "clearway_foxglove_layout.json").read_text())
    assert committed == mod.layout(), "run: .venv/bin/python docs/robotics/make_layout.py"
    text = json.dumps(committed)
    used = set(re.findall(r'"(/clearway/[a-z_/]+?)(?:\.[a-z_.]+)?"', text))
    names = {t.name("/clearway") for t in TOPICS}
    assert used <= names and {"/clearway/image/compressed", "/clearway/image/annotations", "/clearway/grid",
                              "/clearway/decision"} <= used
