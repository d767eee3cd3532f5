"""Grid-based direction rule (seed 000 §VI)."""

import numpy as np
import pytest

from clearway.config import GridConfig
from clearway.errors import InputError
from clearway.grid import direction
from clearway.types import Action, ObstacleGrid, Severity

G = GridConfig()  # the rule's thresholds live in the config; these tests use its defaults


def decide_direction(g, **kw):
    return direction.decide_direction(g, **{"near_rows": G.direction_rows, "corridor": G.direction_corridor,
                                            "forward_cost": G.direction_forward_cost,
                                            "stop_cost": G.direction_stop_cost, **kw})


def grid(*cells, rows=6, cols=8):
    g = np.zeros((rows, cols), bool)
    for r, c in cells:
        g[r, c] = True
    return g


def test_clear_path_is_forward():
    d = decide_direction(grid())
    assert d.action is Action.FORWARD and d.severity is Severity.INFO and d.rule == "grid_direction"


def test_far_obstacles_do_not_block():
    assert decide_direction(grid((0, 3), (1, 4), (2, 3))).action is Action.FORWARD  # above the near band
    # top row of the band weighs 1/6: cost 0.17 <= 0.2; the middle row weighs 2/6 = 0.33 > 0.2
    assert decide_direction(grid((3, 3), (3, 4))).action is Action.FORWARD
    assert decide_direction(grid((4, 3), (4, 4))).action is not Action.FORWARD


def test_turn_towards_the_free_side():
    block = [(r, c) for r in range(3, 6) for c in range(3, 5)]
    assert decide_direction(grid(*block, (5, 0), (5, 1), (5, 2))).action is Action.TURN_RIGHT
    assert decide_direction(grid(*block, (5, 5), (5, 6), (5, 7))).action is Action.TURN_LEFT
    d = decide_direction(grid(*block))
    assert d.action is Action.TURN_LEFT and "cols 1-2" in " ".join(d.reasons)  # symmetric tie: left


def test_near_row_wall_is_stop():
    d = decide_direction(grid(*[(5, c) for c in range(8)], *[(4, c) for c in range(8)]))
    assert d.action is Action.STOP and d.severity is Severity.CRITICAL


def test_configurable_rule_and_distance_reason():
    g = grid((2, 3), (2, 4))
    assert decide_direction(g).action is Action.FORWARD
    assert decide_direction(g, near_rows=4, forward_cost=0.05).action is not Action.FORWARD  # weight 1/10
    assert decide_direction(grid((4, 3), (4, 4)), forward_cost=0.4).action is Action.FORWARD
    near = np.full((6, 8), np.nan, np.float32)
    near[4, 3] = 1.25
    d = decide_direction(ObstacleGrid(grid((4, 3), (4, 4)), near))
    assert any("1.25 m" in r for r in d.reasons)


@pytest.mark.parametrize("rows, cols", [(3, 4), (6, 6), (9, 12), (1, 1), (2, 3)])
def test_any_grid_size(rows, cols):
    assert decide_direction(np.zeros((rows, cols), bool)).action is Action.FORWARD
    assert decide_direction(np.ones((rows, cols), bool)).action is Action.STOP


def test_bad_parameters():
    with pytest.raises(InputError, match="near_rows"):
        decide_direction(grid(), near_rows=7)
    with pytest.raises(InputError, match="corridor"):
        decide_direction(grid(), corridor=0)
    with pytest.raises(InputError, match="2-D"):
        decide_direction(np.zeros(8, bool))
