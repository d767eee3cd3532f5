"""The grid stage in a Pipeline: sources, smoothing over frames, distances, direction proposal."""

import numpy as np

from clearway.config import Config, load_config
from clearway.grid import stage as grid_stage
from clearway.pipeline import Pipeline
from clearway.types import Action, DepthMap, Detections, Frame, FrameResult

from support.fake_stages import BoxSource


def frames(n, w=640, h=480):
    return [Frame(np.zeros((h, w, 3), np.uint8), index=i) for i in range(n)]


def test_stage_in_pipeline_smooths_a_missed_frame():
    box = [240, 300, 400, 480]  # centre bottom: blocks the corridor
    boxes = [box, box, None, box, None, None, None]
    stage = grid_stage.build(Config())
    with Pipeline([BoxSource(boxes)], [stage]) as pipe:
        results = list(pipe.run(frames(len(boxes))))
    raw = [bool(r.grid_raw.occupancy[5, 3]) for r in results]
    smooth = [bool(r.grid.occupancy[5, 3]) for r in results]
    assert raw == [True, True, False, True, False, False, False]
    assert smooth == [True, True, True, True, True, False, False]  # Table I dynamics
    assert results[2].proposals["grid_direction"].action in (Action.TURN_LEFT, Action.TURN_RIGHT)
    assert results[-1].proposals["grid_direction"].action is Action.FORWARD
    r = results[0]
    assert {"grid", "grid.project", "grid.smooth", "grid.direction"} <= set(r.timings)
    assert r.extras["grid_source"] == "boxes" and r.grid.nearest_m is None
    assert r.to_dict()["grid"]["rows"] == 6
    stage.reset()
    assert stage.smoother.length == 0


def result_with(**kw):
    return FrameResult(frame=Frame(np.zeros((480, 640, 3), np.uint8)), **kw)


def test_source_priority_obstacle_map_then_score_map_then_boxes():
    st = grid_stage.GridStage()
    omap = np.zeros((480, 640), np.float32)
    omap[0:80, 0:80] = 1.0
    smap = np.zeros((12, 12), np.float32)
    smap[11, 11] = 0.9
    dets = Detections([[300, 200, 340, 260]], [0.9], [0])
    r = result_with(obstacle_map=omap, score_map=smap, detections=dets)
    st(r)
    assert r.extras["grid_source"] == "obstacle_map" and r.grid_raw.occupancy[0, 0] and r.grid_raw.occupancy.sum() == 1
    r = result_with(score_map=smap, detections=dets)
    st(r)
    assert r.extras["grid_source"] == "score_map" and r.grid_raw.occupancy[5, 7] and r.grid_raw.occupancy.sum() == 1
    assert st.smoother.length == 1  # the source changed: the smoother was reset
    r = result_with(detections=dets)
    st(r)
    assert r.extras["grid_source"] == "boxes" and r.grid_raw.occupancy.sum() == 4
    r = result_with()
    st(r)
    assert r.grid is None and "grid_direction" not in r.proposals


def test_forced_source_and_bad_obstacle_map_shape():
    cfg = load_config(overrides={"grid": {"source": "boxes"}})
    st = grid_stage.build(cfg)
    r = result_with(obstacle_map=np.ones((480, 640), np.float32), detections=Detections.empty())
    st(r)
    assert r.extras["grid_source"] == "boxes" and not r.grid_raw.occupancy.any()
    with Pipeline(mapping=[grid_stage.GridStage()]) as pipe:
        res = pipe.process(Frame(np.zeros((480, 640, 3), np.uint8)))
        assert res.grid is None  # nothing to project
    st = grid_stage.GridStage()
    r = result_with(obstacle_map=np.ones((48, 64), np.float32))
    try:
        st(r)
        raise AssertionError("expected InputError")
    except Exception as exc:
        assert type(exc).__name__ == "InputError" and "obstacle_map" in str(exc)


def test_distance_aware_cells_and_max_range():
    cfg = load_config(overrides={"grid": {"max_range_m": 5.0}})
    st = grid_stage.build(cfg)
    dets = Detections([[0, 0, 80, 80], [560, 0, 640, 80], [300, 400, 340, 480]], [0.9] * 3, [0] * 3,
                      distance_m=[2.0, 12.0, np.nan])
    r = result_with(detections=dets)
    st(r)
    occ, near = r.grid_raw.occupancy, r.grid_raw.nearest_m
    assert occ[0, 0] and not occ[0, 7] and occ[5, 3]  # the far box is not an obstacle; unknown kept
    assert near[0, 0] == 2.0 and np.isnan(near[5, 3]) and np.isnan(near[1, 1])
    # metric depth: obstacles of a dense map beyond the range are dropped pixel-wise
    depth = np.full((480, 640), 3.0, np.float32)
    depth[:, 320:] = 20.0
    omap = np.zeros((480, 640), np.float32)
    omap[200:280, :] = 1.0
    st = grid_stage.build(cfg)
    r = result_with(obstacle_map=omap, depth=DepthMap(np.zeros((480, 640)), metric_m=depth))
    st(r)
    assert r.grid_raw.occupancy[2:4, :4].all() and not r.grid_raw.occupancy[:, 4:].any()
    assert np.nanmax(r.grid_raw.nearest_m) == 3.0 and np.isnan(r.grid.nearest_m[0, 0])


def test_disabled_grid_and_assembly():
    assert grid_stage.build(load_config(overrides={"grid": {"enabled": False}})) is None
    with Pipeline.from_config(load_config(overrides={"reasoning": {"enabled": False}})) as pipe:
        assert "grid" in [s.name for s in pipe.stages]


def test_frame_size_change_resets_smoothing():
    """An unrelated image of another size (a folder of photos) must not inherit the previous grid."""
    from clearway import Detections, Frame, FrameResult
    from clearway.config import Config
    from clearway.grid.stage import build

    stage = build(Config())
    box = Detections([[0, 0, 64, 48]], [0.9], [0], {0: "person"})
    for i in range(3):
        r = FrameResult(Frame(np.zeros((48, 64, 3), np.uint8), index=i), detections=box)
        stage(r)
    assert r.grid.occupancy.all()
    other = FrameResult(Frame(np.zeros((60, 80, 3), np.uint8), index=3), detections=Detections.empty())
    stage(other)
    assert not other.grid.occupancy.any()  # with the old buffer the majority would still say "blocked"
