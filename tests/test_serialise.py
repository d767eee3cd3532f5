"""One JSON sanitiser and one Markdown table helper (``clearway.serialise``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from clearway.eval.runners import EvalResult
from clearway.serialise import jsonable, markdown_table


def test_eval_result_json_is_strict_json():
    r = EvalResult("depth", "d", {"ttc_s": float("inf"), "abs_rel": float("nan"), "n": np.int64(3)},
                   [{"err": np.float32(-np.inf)}])
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["metrics"] == {"ttc_s": None, "abs_rel": None, "n": 3}
    assert d["items"] == [{"err": None}]


def test_jsonable_numpy_paths_and_unknown_objects():
    out = jsonable({1: np.array([1.5, np.nan]), "p": Path("a/b"), "t": (np.bool_(True), object)})
    assert json.dumps(out, allow_nan=False)
    assert out["1"] == [1.5, None] and out["p"] == "a/b" and out["t"][0] is True and out["t"][1].startswith("<class")


def test_markdown_table_escapes_cell_pipes():
    text = markdown_table(["name", "value"], [["a|b", 1.5], [" c ", None]])
    assert text.splitlines() == ["| name | value |", "|---|---|", r"| a\|b | 1.5 |", "| c | None |"]
