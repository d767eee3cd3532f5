"""The typed contract between stages: vocabularies (clearway.types) and the writer of every field.

The writer table (:data:`clearway.types.FIELD_WRITERS`) is checked against real pipelines: each
preset runs on one real KITTI frame (left image, plus the right one for the stereo presets) with a
probe around every stage that records which fields the stage wrote.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import clearway.types as T
from clearway.config import PRESETS, load_config
from clearway.pipeline import FunctionStage, Pipeline
from clearway.types import (
    Action,
    Decision,
    Frame,
    FrameResult,
    HazardWarning,
    ProposalKey,
    Tier,
    WarningKind,
    WarningLevel,
    Zone,
)

from support.paths import shared_path

KITTI = ("data", "stereo", "kitti_object_000107")
_OBJECTS = ("detections", "score_map", "depth", "disparity", "obstacle_map", "grid_raw", "grid", "decision")


# --------------------------------------------------------------------------- vocabularies


def test_vocabularies_travel_as_their_values():
    values = [Zone.CENTER, Tier.NEAR, WarningKind.GROUND_DROP, WarningLevel.CAUTION, Action.TURN_LEFT,
              ProposalKey.GRID_DIRECTION]
    assert [str(v) for v in values] == ["center", "near", "ground_drop", "caution", "turn_left", "grid_direction"]
    assert [f"{v}" for v in values] == [str(v) for v in values]
    assert json.dumps({ProposalKey.NEARFIELD: [Zone.LEFT, Tier.FAR]}) == '{"nearfield": ["left", "far"]}'
    assert Zone.LEFT == "left" and {"left": 1}[Zone.LEFT] == 1 and Zone("right") is Zone.RIGHT
    assert np.array([Tier.NEAR, Tier.UNKNOWN], dtype=object).astype(str).tolist() == ["near", "unknown"]


def test_orders():
    assert WarningLevel.SAFE < WarningLevel.CAUTION < WarningLevel.WARNING
    assert max(WarningLevel) is WarningLevel.WARNING and WarningLevel.CAUTION >= "caution"
    assert sorted(["warning", "safe", "caution"], key=WarningLevel) == ["safe", "caution", "warning"]
    assert Tier.FAR < Tier.MEDIUM < Tier.NEAR and Tier.NEAR > "far"  # by proximity, not alphabetically
    with pytest.raises(TypeError, match="unknown"):
        _ = Tier.UNKNOWN < Tier.NEAR  # unknown is not on the scale (never far)
    assert [k.value for k in ProposalKey] == ["nearfield", "floor", "forward_path", "grid_direction"]


def test_warning_kinds_are_typed():
    w = HazardWarning("ground_drop", "warning")
    assert w.kind is WarningKind.GROUND_DROP and w.level is WarningLevel.WARNING
    assert HazardWarning.from_dict(w.to_dict()).kind is WarningKind.GROUND_DROP
    assert HazardWarning("my_stage_kind", "caution").kind == "my_stage_kind"  # a user stage's own kind
    with pytest.raises(Exception, match="kind"):
        HazardWarning("", "caution")


def test_records_keep_plain_strings():
    r = FrameResult(Frame(np.zeros((4, 4, 3), np.uint8)))
    r.proposals[ProposalKey.FORWARD_PATH] = Decision(Action.STOP, "x", rule=ProposalKey.FORWARD_PATH.value)
    r.warnings.append(HazardWarning(WarningKind.COLLISION, WarningLevel.CAUTION))
    line = json.dumps(r.to_dict())
    assert '"proposals": {"forward_path": {"action": "stop"' in line
    assert '"kind": "collision", "level": "caution"' in line


# --------------------------------------------------------------------------- the writer table


def _state(result: FrameResult) -> dict[str, object]:
    """What a stage can write, by field name (objects held, so identities cannot be reused)."""
    s: dict[str, object] = {name: getattr(result, name) for name in _OBJECTS}
    for key, value in result.proposals.items():
        s[f"proposals.{key}"] = value
    for w in result.warnings:
        s[f"warnings.{w.kind}"] = s.get(f"warnings.{w.kind}", 0) + 1
    d = result.detections
    if d is not None:
        for name in ("distance_m", "xyz_m", "xyz_sigma_m", "track_id"):
            s[f"detections.{name}"] = getattr(d, name)
        for key, value in d.data.items():
            s[f"detections.data.{key}"] = value
    return s


def _changed(before: dict[str, object], after: dict[str, object]) -> set[str]:
    out = set()
    for key in set(before) | set(after):
        a, b = before.get(key), after.get(key)
        if isinstance(a, int) and isinstance(b, int) and not isinstance(a, bool):
            if a != b:
                out.add(key)
        elif a is not b and b is not None:
            out.add(key)
    return out


class _Probe:
    """Wraps a stage; records the fields it wrote into ``log[field] -> [stage, ...]``."""

    def __init__(self, stage, log):
        self.stage, self.log, self.name = stage, log, stage.name

    def __call__(self, result: FrameResult) -> None:
        before = _state(result)
        try:
            self.stage(result)
        finally:
            for key in _changed(before, _state(result)):
                self.log.setdefault(key, []).append(self.name)

    def __getattr__(self, name):
        return getattr(self.stage, name)


def _writers(config, frame: Frame) -> tuple[dict[str, list[str]], FrameResult]:
    log: dict[str, list[str]] = {}
    with Pipeline.from_config(config) as pipe:
        for group in ("perception", "mapping", "reasoning", "outputs"):
            pipe.groups[group] = [_Probe(s, log) for s in pipe.groups[group]]
        last: dict[str, dict] = {}
        pipe.groups["reasoning"].append(FunctionStage("_mark", lambda r: last.update(s=_state(r))))

        def after(result):  # what the pipeline itself changed between the last reasoning stage and outputs
            for key in _changed(last.get("s", {}), _state(result)):
                log.setdefault(key, []).append("pipeline")

        pipe.groups["outputs"].insert(0, FunctionStage("_after", after))  # before any output stage
        result = pipe(frame)
    assert not result.errors, result.errors
    return log, result


def _frame(stereo: bool, width: int) -> Frame:
    from clearway.io.sources import resize_to_width

    raw = cv2.imread(str(shared_path(*KITTI, "image_2", "000107.png")))
    right = resize_to_width(cv2.imread(str(shared_path(*KITTI, "image_3", "000107.png"))), width) if stereo else None
    return Frame(resize_to_width(raw, width), right=right, raw_size=(raw.shape[1], raw.shape[0]))


def test_every_proposal_key_and_warning_kind_has_a_writer_row():
    # the run-time check below only sees keys its cases happen to write (no case fires the floor check)
    keys = [f"proposals.{k.value}" for k in ProposalKey] + [f"warnings.{k.value}" for k in WarningKind]
    missing = [k for k in keys if k not in T.FIELD_WRITERS]
    assert not missing, f"no writer row for {missing}"


def test_the_floor_check_writes_the_floor_proposal_as_the_table_says(monkeypatch):
    # the mcu preset's floor check on a frame whose reference patch is not floor (strong vertical edges)
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    config = load_config(preset="mcu", overrides={"pipeline": {"concurrent": False}})
    image = np.zeros((360, 640, 3), np.uint8)
    image[:, ::8] = 255  # vertical stripes everywhere: no third of the patch reads as floor
    log, _ = _writers(config, Frame(image, index=1))
    key = f"proposals.{ProposalKey.FLOOR.value}"
    assert log.get(key) == ["reasoning"], log
    assert T.FIELD_WRITERS[key].writers == ("reasoning",)


CASES = [*PRESETS, "vehicle+depth+fusion", "desktop+covered"]


@pytest.mark.parametrize("case", CASES)
def test_each_field_has_the_writers_the_table_names(case, monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))
    preset = case.split("+")[0]
    overrides: dict = {"pipeline": {"concurrent": False}}  # one stage at a time, so writes are attributable
    if preset.startswith("vehicle"):
        overrides["stereo"] = {"calibration": str(shared_path(*KITTI, "calib", "000107.txt"))}
    if case.endswith("fusion"):
        overrides |= {"depth": {"enabled": True, "model": "clearway-fastdepth-224"}, "fusion": {"enabled": True}}
    config = load_config(preset=preset, overrides=overrides)
    frame = _frame(config.stereo.enabled, config.source.target_width or 640)
    if case.endswith("covered"):  # a covered lens: the pipeline's fail-safe takes decision and grid over
        frame = Frame(np.zeros_like(frame.image), index=1)
    log, result = _writers(config, frame)
    assert log, "nothing was written"
    for key, stages in sorted(log.items()):
        table = T.FIELD_WRITERS.get(key) or T.FIELD_WRITERS.get(key.rsplit(".", 1)[0] + ".*")
        assert table is not None, f"{case}: {key} written by {stages} is not in FIELD_WRITERS"
        assert set(stages) <= set(table.writers), f"{case}: {key} written by {stages}, table says {table.writers}"
        assert len(stages) == len(set(stages)), f"{case}: {key} written twice by {stages}"
        if len(stages) > 1:  # a hand-over: in the table's order, each later writer named as one
            assert stages == [w for w in table.writers if w in stages], f"{case}: {key} order {stages}"
    if "depth" in log and "stereo_distance" in log["depth"]:
        assert log["depth"] == ["stereo_distance"], "stereo_distance fills depth only when no depth stage did"
    if case.endswith("fusion"):
        assert log["obstacle_map"] == ["stereo_distance", "fusion"]  # the documented hand-over, seen
    if case.endswith("covered"):
        assert log["decision"] == ["reasoning", "pipeline"] and log["grid"] == ["grid", "pipeline"]
        assert result.decision.rule == "camera_blocked" and result.grid.occupancy.all()
