"""Geometry in reasoning and collision: in-path replaces the image-third centre zone; TTC warning."""

from __future__ import annotations

import numpy as np

from clearway.config import load_config
from clearway.reasoning.zones import CENTER, LEFT, RIGHT, classify
from clearway.types import Detections, Frame, FrameResult


def _vehicle_stage():
    from clearway.geometry.stage import GeometryStage

    cfg = load_config(overrides=["camera.enabled=true", "camera.hfov_deg=60", "camera.height_m=1.4",
                                 "geometry.corridor='vehicle'", "source.target_width=640"])
    return cfg, GeometryStage(cfg)


def _car_box(cam, x_left: float, x_right: float, z: float, height_m: float = 1.5):
    (u1, u2), (v, _) = cam.project(np.array([x_left, x_right]), np.array([1.4, 1.4]), np.array([z, z]))
    return [u1, v - cam.fy * height_m / z, u2, v]


def test_adjacent_lane_car_near_the_vanishing_point_is_not_ahead():
    cfg, stage = _vehicle_stage()
    cam = stage.camera(640, 360)
    # next lane: a 1.8 m wide car 2.8-4.6 m to the right, 25 m ahead: its box centre is at 0.63 of the width,
    # inside the image-third "center" zone; a car in our lane 30 m ahead
    boxes = [_car_box(cam, 2.8, 4.6, 25.0), _car_box(cam, -0.9, 0.9, 30.0), _car_box(cam, -4.6, -2.8, 20.0)]
    assert 0.33 < (boxes[0][0] + boxes[0][2]) / 2 / 640 < 0.66
    r = FrameResult(Frame(np.zeros((360, 640, 3), np.uint8)))
    r.detections = Detections(boxes, [0.9] * 3, [2] * 3, {2: "car"})
    stage(r)
    assert r.detections.data["in_path"].tolist() == [0, 1, 0]
    objects = classify(r.detections, None, 640, cfg.reasoning, 360)
    assert objects.zone.tolist() == [RIGHT, CENTER, LEFT]


def test_without_geometry_the_image_thirds_stay_the_rule():
    dets = Detections([[10, 100, 60, 150], [300, 100, 340, 150], [600, 100, 630, 150]], [0.9] * 3, [0] * 3,
                      {0: "person"})
    assert classify(dets, None, 640).zone.tolist() == [LEFT, CENTER, RIGHT]
    # geometry stage ran but this object's geometry is unknown (-1): thirds for it
    dets.data["in_path"] = np.array([-1, 0, -1], np.int8)
    dets.data["x_left_m"] = np.array([np.nan, 2.0, np.nan], np.float32)
    dets.data["x_right_m"] = np.array([np.nan, 2.5, np.nan], np.float32)
    assert classify(dets, None, 640).zone.tolist() == [LEFT, RIGHT, RIGHT]


# --------------------------------------------------------------------------- collision: TTC and in-path


def _monitor():
    from clearway.config import CollisionConfig
    from clearway.stereo.collision import CollisionMonitor

    return CollisionMonitor(CollisionConfig(enabled=True, speed_mps=13.9))


def _dets(distance, ttc, in_path, track=1):
    d = Detections([[300, 150, 340, 190]], [0.9], [2], {2: "car"}, track_id=[track], distance_m=[distance])
    d.data["ttc_s"] = np.array([ttc], np.float32)
    d.data["in_path"] = np.array([in_path], np.int8)
    return d


def test_scale_ttc_warns_for_an_in_path_object_without_a_distance():
    mon = _monitor()
    levels = [mon.update(_dets(np.nan, 2.0, 1), t * 0.1)[0].level.value for t in range(5)]
    assert levels[-1] == "warning"
    assert mon.update(_dets(np.nan, 2.0, 1), 0.5)[0].ttc_s == 2.0


def test_out_of_path_objects_never_warn():
    mon = _monitor()
    # 8 m away at 13.9 m/s (d_safe 30 m) and TTC 1 s, but in the next lane
    levels = [mon.update(_dets(8.0, 1.0, 0), t * 0.1)[0].level.value for t in range(8)]
    assert set(levels) == {"safe"}
