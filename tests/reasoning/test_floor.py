"""The appearance-based floor check (reasoning/floor.py) and the mcu preset that uses it (docs/guidance.md)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clearway.config import load_config
from clearway.errors import ConfigError, InputError
from clearway.pipeline import Pipeline
from clearway.reasoning.floor import free_height, obstacle_mask
from clearway.reasoning.stage import floor_of
from clearway.types import Action, Frame

from support.paths import shared_path

WALK = ("data", "video", "shakib75bd_test_video2.mp4")


@pytest.fixture(autouse=True)
def _models(monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))


def floor_check(image: np.ndarray, **settings):
    """The floor check with the config's settings; ``settings`` (``reasoning.floor_*`` keys without the
    prefix, e.g. ``horizon_y``) override some."""
    cfg = load_config().reasoning.model_copy(update={f"floor_{k}": v for k, v in settings.items()})
    return floor_of(image, cfg)


def walk_frames(indices, width: int = 320) -> dict[int, np.ndarray]:
    cap = cv2.VideoCapture(str(shared_path(*WALK)))
    out, i, want = {}, 0, set(indices)
    while want - out.keys():
        ok, img = cap.read()
        if not ok:
            break
        if i in want:
            h = round(img.shape[0] * width / img.shape[1])
            out[i] = cv2.resize(img, (width, h), interpolation=cv2.INTER_AREA)
        i += 1
    cap.release()
    return out


# --------------------------------------------------------------------------- pure functions


def test_obstacle_mask_and_free_height_hand_computed():
    # intensity only: the bottom two rows (the patch) are grey 100, a 200 block stands in columns 1-2
    img = np.full((6, 4), 100, np.uint8)
    img[1:4, 1:3] = 200
    patch = np.zeros((6, 4), bool)
    patch[4:] = True
    obst = obstacle_mask(img, patch, bins=32, rare=0.01, min_saturation=30)
    assert obst.tolist() == (img == 200).tolist()
    # columns 1-2: 2 floor rows below the block's lowest row (row 3); columns 0 and 3 free to the top
    assert free_height(obst, run_px=3).tolist() == pytest.approx([1.0, 2 / 6, 2 / 6, 1.0])
    assert free_height(obst, run_px=4).tolist() == pytest.approx([1.0, 1.0, 1.0, 1.0])  # a 3-row block is no run of 4


def striped(vertical: bool, h: int = 180, w: int = 320, period: int = 6) -> np.ndarray:
    """Grey stripes: vertical (a corrugated wall) or horizontal (a floor's foreshortened texture)."""
    x = np.arange(w if vertical else h)
    line = (128 + 60 * np.sign(np.sin(2 * np.pi * x / period))).astype(np.uint8)
    img = np.tile(line, (h, 1)) if vertical else np.tile(line[:, None], (1, w))
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def floor_and_sky(h: int = 180, w: int = 320) -> np.ndarray:
    """A brown, horizontally streaked floor below a blue sky: the textbook case."""
    rng = np.random.default_rng(0)
    img = np.empty((h, w, 3), np.uint8)
    img[: h // 2] = (200, 150, 90)  # sky (BGR)
    floor = np.array([60, 90, 130], np.float32) + rng.normal(0, 6, (h - h // 2, 1, 1)).astype(np.float32)
    img[h // 2:] = np.clip(floor + rng.normal(0, 2, (h - h // 2, w, 3)), 0, 255).astype(np.uint8)
    return img


def test_a_floor_below_the_horizon_is_floor():
    fc = floor_check(floor_and_sky())
    assert not fc.blocked and fc.proposal() is None
    assert all(getattr(fc, z).floor for z in ("left", "center", "right"))
    assert fc.center.free == pytest.approx(0.5, abs=0.03)  # the floor reaches the horizon, the sky is not floor


def test_vertical_texture_is_not_floor():
    fc = floor_check(striped(vertical=True))
    assert fc.blocked and fc.center.vertical > 0.9 and "vertical texture" in fc.center.reason
    p = fc.proposal()
    assert p.action is Action.STOP and p.rule == "floor"
    assert floor_check(striped(vertical=False)).center.vertical < 0.05


def test_an_appearance_that_reaches_above_the_horizon_is_not_floor():
    # a featureless wall filling the view: no texture to judge, but the "floor" reaches the top
    fc = floor_check(np.full((180, 320, 3), 120, np.uint8))
    assert fc.blocked and "above the horizon" in fc.center.reason and fc.center.free == 1.0
    # the same rule with a camera pitched down (horizon at 20 % of the height) still blocks it
    assert floor_check(np.full((180, 320, 3), 120, np.uint8), horizon_y=0.2).blocked


def test_a_blocked_centre_turns_to_the_floor_side():
    img = floor_and_sky()
    img[:, :200] = striped(vertical=True)[:, :200]  # a corrugated wall over the left and centre thirds
    fc = floor_check(img)
    assert fc.blocked and not fc.left.floor and fc.right.floor
    assert fc.proposal().action is Action.TURN_RIGHT
    assert fc.to_dict()["center"]["floor"] is False and fc.to_dict()["right"]["reason"] is None


def test_grey_images_and_bad_input():
    grey = cv2.cvtColor(floor_and_sky(), cv2.COLOR_BGR2GRAY)
    assert not floor_check(grey).blocked
    for bad in (np.zeros((4, 4, 3), np.uint8), np.zeros((50, 50, 3), np.float32), np.zeros((50, 50, 4), np.uint8)):
        with pytest.raises(InputError, match="floor check needs"):
            floor_check(bad)


def test_floor_settings_live_in_the_config():
    cfg = load_config(preset="mcu")
    assert cfg.reasoning.floor and cfg.reasoning.floor_max_vertical == 0.5 and cfg.reasoning.floor_horizon_y == 0.5
    assert not load_config(preset="pi").reasoning.floor and not load_config().reasoning.floor
    with pytest.raises(ConfigError, match="reasoning.floor_rows"):
        load_config(overrides={"reasoning": {"floor_rows": [0.9, 0.5]}})
    with pytest.raises(ConfigError, match="reasoning.floor_horizon_y"):
        load_config(overrides={"reasoning": {"floor_horizon_y": 1.5}})


# --------------------------------------------------------------------------- real footage


def test_walls_and_doors_of_the_walk_are_not_floor_and_its_paths_are():
    # labels from guidance/walk_labels.csv: door at 0.3-1 m (100, 150), corrugated wall filling the
    # view at 1 m (300, 540), shed wall on the left 2/3 (510); clear concrete path (20), dirt yard
    # (230), yard towards the building (420), alley to the street (650)
    frames = walk_frames([20, 100, 150, 230, 300, 420, 510, 540, 650])
    for i in (100, 150, 300, 510, 540):
        fc = floor_check(frames[i])
        assert fc.blocked, (i, fc.to_dict())
    assert floor_check(frames[510]).proposal().action is Action.TURN_RIGHT  # the yard is open on the right
    for i in (20, 230, 420, 650):
        fc = floor_check(frames[i])
        assert not fc.blocked, (i, fc.to_dict())


def test_mcu_preset_no_longer_says_forward_facing_the_shed_wall():
    """Defect (the fault table's mcu row, docs/reliability.md): the mcu preset said FORWARD at frames
    340, 350 and 530-560 of the walk, facing a corrugated wall 0.5-1 m away (no COCO class)."""
    frames = walk_frames(range(525, 561))
    cfg = load_config(preset="mcu")
    with Pipeline.from_config(cfg) as pipe:
        decisions = {i: pipe(Frame(img, index=i, timestamp=i / 30)).decision for i, img in sorted(frames.items())}
    from clearway.metrics.navigation import SAFE_ACTIONS

    for i in (530, 540, 550, 560):  # before: FORWARD / CAUTION (go-on actions) facing the wall
        assert decisions[i].action not in SAFE_ACTIONS, (i, decisions[i])
    assert decisions[540].action is Action.STOP and "floor" in decisions[540].rule
