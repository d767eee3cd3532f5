"""ROS 2 messages of a frame: schemas, golden messages per type, positions, time stamps (pure, no extras)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.bridges import ros_messages as rm
from clearway.bridges.ros_schemas import TOPICS, msgdef
from clearway.types import Detections

from support.bridges import make_result

NS = 1_700_000_000_123_456_789
CAM = rm.Camera.from_hfov(640, 480, 60.0)


@pytest.mark.parametrize("datatype", ["sensor_msgs/msg/CompressedImage", "nav_msgs/msg/OccupancyGrid",
                                      "std_msgs/msg/String", "geometry_msgs/msg/PoseWithCovariance"])
def test_standard_definitions_match_ros2_humble(datatype):
    """Our ros2msg text of the standard types equals the one rosbags generates from ROS 2 Humble."""
    rosbags = pytest.importorskip("rosbags.typesys")
    store = rosbags.get_typestore(rosbags.Stores.ROS2_HUMBLE)
    ours = msgdef(datatype).replace(" 0\n", "\n").replace(" 1\n", "\n")  # Quaternion defaults are not in rosbags
    assert ours == store.generate_msgdef(datatype, ros_version=2)[0]


def test_msgdef_lists_every_dependency_once():
    text = msgdef("vision_msgs/msg/Detection2DArray")
    heads = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert heads == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: vision_msgs/Detection2D",
                     "MSG: vision_msgs/ObjectHypothesisWithPose", "MSG: vision_msgs/ObjectHypothesis",
                     "MSG: geometry_msgs/PoseWithCovariance", "MSG: geometry_msgs/Pose", "MSG: geometry_msgs/Point",
                     "MSG: geometry_msgs/Quaternion", "MSG: vision_msgs/BoundingBox2D", "MSG: vision_msgs/Pose2D",
                     "MSG: vision_msgs/Point2D"]
    assert len(TOPICS) == len({t.suffix for t in TOPICS})


def test_stamp_clock_keeps_media_offsets_and_never_goes_back():
    clock = rm.StampClock(wall=lambda: 1000.0)
    assert clock(5.0) == 1000 * 10**9
    assert clock(5.5) == 1000 * 10**9 + 500_000_000
    assert clock(5.5) == 1000 * 10**9 + 500_000_001  # equal frame times still increase
    assert clock(0.0) > 1000 * 10**9 + 500_000_001  # a clock that restarts is re-anchored, not reversed
    assert rm.stamp(NS) == {"sec": 1_700_000_000, "nanosec": 123_456_789}


def test_golden_detection_2d_array():
    r = make_result()
    msg = rm.detection_2d_array(r.detections, CAM, NS, "cam")
    assert msg["header"] == {"stamp": {"sec": 1_700_000_000, "nanosec": 123_456_789}, "frame_id": "cam"}
    person, car = msg["detections"]
    f = 320 / math.tan(math.radians(30))
    assert person["bbox"] == {"center": {"position": {"x": 160.0, "y": 270.0}, "theta": 0.0},
                              "size_x": 120.0, "size_y": 300.0}
    assert person["id"] == "7" and car["id"] == ""
    hyp = person["results"][0]
    assert hyp["hypothesis"] == {"class_id": "person", "score": pytest.approx(0.9)}
    pos = hyp["pose"]["pose"]["position"]
    assert pos == pytest.approx({"x": (160 - 320) * 4 / f, "y": (270 - 240) * 4 / f, "z": 4.0})
    assert hyp["pose"]["covariance"][0] == -1.0 and hyp["pose"]["covariance"][35] == -1.0
    # unknown distance: NaN, never 0 or far
    assert all(math.isnan(v) for v in car["results"][0]["pose"]["pose"]["position"].values())


def test_detection_3d_array_only_known_positions_and_geometry_fields_win():
    r = make_result()
    msg = rm.detection_3d_array(r.detections, CAM, NS, "cam")
    assert [d["id"] for d in msg["detections"]] == ["7"]
    f = 320 / math.tan(math.radians(30))
    assert msg["detections"][0]["bbox"]["size"] == pytest.approx({"x": 120 * 4 / f, "y": 300 * 4 / f, "z": 0.0})
    # a stage that provides per-object X/Y/Z + sigma (geometry) is used as it is
    d = Detections([[0, 0, 10, 10]], [0.5], [0], {0: "person"},
                   data={"position_m": np.array([[0.5, 0.2, 3.0]]), "position_sigma_m": np.array([[0.1, 0.1, 0.3]])})
    (det,) = rm.detection_3d_array(d, CAM, NS, "cam")["detections"]
    assert det["bbox"]["center"]["position"] == {"x": 0.5, "y": 0.2, "z": 3.0}
    cov = det["results"][0]["pose"]["covariance"]
    assert cov[0] == pytest.approx(0.01) and cov[7] == pytest.approx(0.01) and cov[14] == pytest.approx(0.09)


def test_golden_occupancy_grid_bottom_row_first():
    r = make_result()
    msg = rm.occupancy_grid(r, NS, "grid")
    assert msg["info"]["width"] == 8 and msg["info"]["height"] == 6 and msg["info"]["resolution"] == 1.0
    assert msg["info"]["origin"]["orientation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    data = np.array(msg["data"]).reshape(6, 8)
    assert (data[0] == [0, 100, 100, 0, 0, 0, 0, 0]).all()  # map row 0 = bottom image row 5
    assert (data[::-1] == np.where(r.grid.occupancy, 100, 0)).all()
    r.decision = r.decision.safe_stop("camera gone")
    assert set(rm.occupancy_grid(r, NS, "grid")["data"]) == {-1}  # fail-safe: unknown, not free


def test_golden_decision_json_and_annotations():
    r = make_result(index=12)
    body = json.loads(rm.decision_json(r, NS)["data"])
    assert body == {"schema": 1, "frame": 12, "stamp_ns": NS,
                    "decision": {"action": "slight_right", "message": "Person ahead left. Move right.",
                                 "reasons": ["person 4.0 m"], "severity": "warning", "rule": "collision"},
                    "warnings": [{"kind": "collision", "level": "warning", "message": "person at 4.0 m",
                                  "object_index": 0, "track_id": 7, "distance_m": 4.0, "ttc_s": 2.0}],
                    "errors": []}
    ann = rm.image_annotations(r, NS)
    assert [p["type"] for p in ann["points"]] == [2, 2]
    assert ann["points"][0]["outline_color"] == {"r": 0.9, "g": 0.1, "b": 0.1, "a": 1.0}  # the warned person: red
    assert [t["text"] for t in ann["texts"]] == ["person 0.90 4.0 m", "car 0.55",
                                                 "SLIGHT_RIGHT: Person ahead left. Move right."]


def test_every_message_round_trips_through_cdr():
    pytest.importorskip("mcap_ros2")
    from clearway.bridges import cdr
    from clearway.bridges.encoded import encode_frame

    frame = encode_frame(make_result(), NS, frame_id="cam", grid_frame_id="grid", hfov_deg=60.0)
    assert [t.key for t, _ in frame.messages] == [t.key for t in TOPICS]
    decoded = {t.key: cdr.decoder(t.datatype)(data) for t, data in frame.messages}
    assert bytes(decoded["image"].data)[:2] == b"\xff\xd8" and decoded["image"].format == "jpeg"
    assert decoded["detections"].detections[0].results[0].hypothesis.class_id == "person"
    assert decoded["detections_3d"].detections[0].bbox.center.position.z == 4.0
    assert list(decoded["grid"].data[:8]) == [0, 100, 100, 0, 0, 0, 0, 0]
    assert json.loads(decoded["decision"].data)["frame"] == 0
    assert decoded["annotations"].texts[0].text == "person 0.90 4.0 m"


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 40), st.integers(0, 2**32 - 1), st.booleans())
def test_rosbags_encoding_is_byte_identical_to_mcap_ros2s(n, seed, tracked):
    """The encoder (rosbags' generated serialisers) writes the very bytes of mcap-ros2-support's dynamic
    serialiser, for any number of boxes, unknown distances, tracked or not, empty arrays included."""
    pytest.importorskip("mcap_ros2")
    pytest.importorskip("rosbags")
    from mcap_ros2._dynamic import serialize_dynamic

    from clearway.bridges import cdr

    rng = np.random.default_rng(seed)
    r = make_result()
    xy, wh = rng.uniform(0, 500, (n, 2)), rng.uniform(1, 120, (n, 2))
    dist = np.where(rng.random(n) < 0.3, np.nan, rng.uniform(0.5, 30, n))
    r.detections = Detections(np.hstack([xy, xy + wh]), rng.uniform(0.2, 1.0, n), rng.integers(0, 3, n),
                              {0: "person", 2: "car"}, distance_m=dist,
                              track_id=rng.integers(-1, 50, n) if tracked else None)
    jpeg = bytes(rng.integers(0, 256, 999, np.uint8))
    msgs = rm.frame_messages(r, NS + seed, frame_id="cam", grid_frame_id="grid",
                             camera=rm.Camera.from_hfov(640, 480, 60.0), jpeg=jpeg)
    for topic in TOPICS:
        if topic.key in msgs:
            reference = serialize_dynamic(topic.datatype, msgdef(topic.datatype))[topic.datatype]
            assert cdr.encode(topic.datatype, msgs[topic.key]) == bytes(reference(msgs[topic.key])), topic.key


@settings(max_examples=80, deadline=None)  # the machine is shared: no per-example deadline
@given(st.floats(10, 170), st.integers(64, 4000), st.floats(0.05, 0.95))
def test_back_projection_inverts_projection(hfov, width, u_share):
    cam = rm.Camera.from_hfov(width, width * 3 // 4, hfov)
    assert cam.hfov_deg == pytest.approx(hfov)
    u = u_share * width
    d = Detections([[u - 1, 10, u + 1, 20]], [0.5], [0], distance_m=[3.0])
    xyz = rm.positions(d, cam)[0][0]
    assert cam.cx + cam.fx * xyz[0] / xyz[2] == pytest.approx(u, abs=1e-3)  # boxes are float32


def test_frame_without_grid_publishes_an_unknown_grid():
    r = make_result()
    r.grid = None
    assert rm.occupancy_grid(r, NS, "grid") is None
    msg = rm.occupancy_grid(r, NS, "grid", shape=(6, 8))
    assert msg["info"]["width"] == 8 and set(msg["data"]) == {-1} and len(msg["data"]) == 48


def test_reads_the_geometry_stage_fields_xyz_m_and_xyz_sigma_m():
    """Geometry's ``Detections.xyz_m`` / ``xyz_sigma_m`` (X right, Y down, Z forward) are used when present."""
    d = Detections([[0, 0, 10, 10], [5, 5, 9, 9]], [0.5, 0.4], [0, 0], {0: "person"}, distance_m=[9.0, 9.0])
    d.xyz_m = np.array([[1.0, 0.5, 6.0], [np.nan, np.nan, np.nan]], np.float32)
    d.xyz_sigma_m = np.array([[0.2, 0.1, 0.6], [np.nan, np.nan, np.nan]], np.float32)
    xyz, sigma = rm.positions(d, CAM)
    assert xyz[0] == pytest.approx([1.0, 0.5, 6.0]) and sigma[0] == pytest.approx([0.2, 0.1, 0.6])
    assert np.isnan(xyz[1]).all()  # the stage said unknown: not replaced by a guess
    assert len(rm.detection_3d_array(d, CAM, NS, "cam")["detections"]) == 1
