import json

import numpy as np
import pytest

from clearway import (
    Action,
    Decision,
    DepthMap,
    Detections,
    Disparity,
    Frame,
    FrameResult,
    HazardWarning,
    InputError,
    ObstacleGrid,
    Severity,
    StageError,
)


def img(h=48, w=64, c=3):
    return np.zeros((h, w, c) if c else (h, w), np.uint8)


def dets():
    return Detections(
        xyxy=[[0, 0, 10, 10], [5, 5, 20, 30], [30, 10, 60, 40]],
        confidence=[0.9, 0.5, 0.7],
        class_id=[0, 2, 0],
        names={0: "person", 2: "car"},
        distance_m=[1.5, np.nan, 4.0],
    )


class TestFrame:
    def test_construct(self):
        f = Frame(img(), index=3, timestamp=0.1, right=img())
        assert (f.width, f.height, f.is_stereo) == (64, 48, True)

    def test_grayscale_single_channel_squeezed(self):
        assert Frame(img(c=1)).image.ndim == 2

    @pytest.mark.parametrize(
        "bad, match",
        [
            (None, "None"),
            (np.zeros((0, 0, 3), np.uint8), "too small"),
            (np.zeros((1, 1, 3), np.uint8), "too small"),
            (np.zeros((8, 8, 4), np.uint8), "HxWx3"),
            (np.zeros((8, 8, 3), np.uint16), "uint8"),
            ([[1, 2]], "numpy"),
        ],
    )
    def test_bad_images(self, bad, match):
        with pytest.raises(InputError, match=match):
            Frame(bad)

    def test_stereo_size_mismatch(self):
        with pytest.raises(InputError, match="differ in size"):
            Frame(img(), right=img(40, 64))


class TestDetections:
    def test_mask_indexing(self):
        d = dets()
        people = d[d.class_name == "person"]
        assert len(people) == 2
        assert people.class_id.tolist() == [0, 0]
        np.testing.assert_allclose(people.distance_m, [1.5, 4.0])
        assert len(d[np.zeros(3, bool)]) == 0

    def test_int_slice_and_iter(self):
        d = dets()
        assert len(d[1]) == 1 and len(d[1:]) == 2 and len(d[[0, 2]]) == 2
        assert [len(x) for x in d] == [1, 1, 1]

    def test_bad_mask_length(self):
        with pytest.raises(InputError, match="mask"):
            dets()[np.array([True, False])]

    def test_validation(self):
        with pytest.raises(InputError, match="length"):
            Detections([[0, 0, 1, 1]], [0.5, 0.2], [0])
        with pytest.raises(InputError, match="NaN"):
            Detections([[0, np.nan, 1, 1]], [0.5], [0])
        with pytest.raises(InputError, match="inverted"):
            Detections([[5, 0, 1, 1]], [0.5], [0])
        with pytest.raises(InputError, match="data"):
            Detections([[0, 0, 1, 1]], [0.5], [0], data={"tier": np.array([1, 2])})

    def test_geometry_and_merge(self):
        d = dets()
        np.testing.assert_allclose(d.center[0], [5, 5])
        np.testing.assert_allclose(d.area, [100, 375, 900])
        m = Detections.merge([d, Detections([[1, 1, 2, 2]], [0.3], [5], {5: "bus"})])
        assert len(m) == 4 and m.names[5] == "bus" and np.isnan(m.distance_m[3])
        assert len(Detections.merge([])) == 0

    def test_roundtrip(self):
        d = dets()
        back = Detections.from_list(d.to_list())
        np.testing.assert_allclose(back.xyxy, d.xyxy)
        assert back.class_name.tolist() == d.class_name.tolist()
        assert np.isnan(back.distance_m[1])


class TestDenseMaps:
    def test_depthmap(self):
        n = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
        assert DepthMap(n, metric_m=n * 10).shape == (3, 4)
        with pytest.raises(InputError, match="NaN"):
            DepthMap(np.full((2, 2), np.nan))
        with pytest.raises(InputError, match=r"\[0, 1\]"):
            DepthMap(np.full((2, 2), 2.0))
        with pytest.raises(InputError, match="shape"):
            DepthMap(n, uncertainty=np.zeros((2, 2)))

    def test_disparity_depth(self):
        vals = np.array([[10.0, 0.0], [np.nan, -3.0]], np.float32)
        disp = Disparity(vals, np.ones((2, 2), bool), focal_px=700.0, baseline_m=0.5)
        z = disp.depth_m()
        assert z[0, 0] == pytest.approx(35.0)
        assert np.isnan(z[0, 1]) and np.isnan(z[1, 0]) and np.isnan(z[1, 1])
        assert disp.coverage == 0.25
        with pytest.raises(InputError, match="positive"):
            Disparity(vals, np.ones((2, 2), bool), focal_px=700.0, baseline_m=0.0)

    def test_disparity_doffs(self):
        disp = Disparity(np.array([[100.0]]), np.ones((1, 1), bool), focal_px=1000.0, baseline_m=0.2, doffs=100.0)
        assert disp.depth_m()[0, 0] == pytest.approx(1.0)

    def test_grid(self):
        g = ObstacleGrid(np.eye(6, 8, dtype=bool), nearest_m=np.full((6, 8), np.nan))
        assert (g.rows, g.cols) == (6, 8)
        back = ObstacleGrid.from_dict(json.loads(json.dumps(g.to_dict())))
        assert (back.occupancy == g.occupancy).all() and np.isnan(back.nearest_m).all()
        for shape in ((0, 8), (65, 2)):
            with pytest.raises(InputError, match="grid size"):
                ObstacleGrid(np.zeros(shape, bool))


def test_frame_result_json_roundtrip():
    r = FrameResult(
        frame=Frame(img(), index=7, timestamp=1.25),
        detections=dets(),
        grid_raw=ObstacleGrid(np.ones((6, 8), bool)),
        grid=ObstacleGrid(np.zeros((6, 8), bool)),
        decision=Decision(Action.TURN_LEFT, "Person ahead. Turn left.", ("person in center",), Severity.WARNING,
                          "center_blocked"),
        proposals={"grid_direction": Decision(Action.FORWARD, "Path clear.", rule="grid")},
        warnings=[HazardWarning("collision", "warning", "Car ahead", 2, None, 4.0, 1.2)],
        timings={"detector": 12.5, "total": 20.0},
        errors=[StageError("depth", "ValueError", "boom")],
        extras={"note": 1},
    )
    text = json.dumps(r.to_dict())
    back = FrameResult.from_dict(json.loads(text))
    assert back.frame.index == 7 and back.frame.width == 64
    assert back.decision == r.decision and back.proposals == r.proposals
    assert back.warnings[0].ttc_s == pytest.approx(1.2)
    assert back.errors[0].stage == "depth" and not back.ok
    assert len(back.detections) == 3 and back.timings["detector"] == 12.5
    assert (back.grid_raw.occupancy == 1).all()
    with pytest.raises(InputError, match="schema"):
        FrameResult.from_dict({**r.to_dict(), "schema": 99})


def test_safe_stop():
    d = Decision.safe_stop("stale")
    assert d.action is Action.STOP and d.severity is Severity.CRITICAL and d.reasons == ("stale",)
