"""Golden CDR bytes, one message per type: what a ROS 2 subscriber receives must not change silently.

Regenerate (after a deliberate change) with ``CLEARWAY_REGEN_GOLDEN=1 pytest tests/bridges/test_golden.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from clearway.bridges import ros_messages as rm
from clearway.bridges.ros_schemas import TOPIC_BY_KEY

from support.bridges import make_result

pytest.importorskip("mcap_ros2")

GOLDEN = Path(__file__).parent / "golden"
NS = 1_700_000_000_123_456_789


def messages():
    r = make_result(index=42)
    cam = rm.Camera.from_hfov(640, 480, 60.0)
    msgs = rm.frame_messages(r, NS, frame_id="clearway_camera_optical", grid_frame_id="clearway_grid", camera=cam,
                             jpeg=b"\xff\xd8\xff\xe0fake-jpeg\xff\xd9")  # fixed bytes: libjpeg versions differ
    return msgs


@pytest.mark.parametrize("key", list(TOPIC_BY_KEY))
def test_golden_cdr(key):
    from clearway.bridges import cdr

    topic = TOPIC_BY_KEY[key]
    data = cdr.encode(topic.datatype, messages()[key])
    path = GOLDEN / f"{topic.datatype.replace('/', '.')}.cdr.hex"
    if os.environ.get("CLEARWAY_REGEN_GOLDEN"):
        path.write_text(data.hex() + "\n")
    assert data.hex() == path.read_text().strip(), f"{topic.datatype} encoding changed"
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR little-endian encapsulation header


def test_golden_bytes_decode_with_rosbags():
    """The golden bytes read back with an independent decoder (rosbags) built from our ros2msg text."""
    from types import SimpleNamespace

    from clearway.bridges.ros_schemas import msgdef

    from support.bridges import rosbags_decoder

    pytest.importorskip("rosbags")
    schemas = [SimpleNamespace(name=t.datatype, data=msgdef(t.datatype).encode()) for t in TOPIC_BY_KEY.values()]
    store = rosbags_decoder(schemas)
    decoded = {k: store.deserialize_cdr(bytes.fromhex((GOLDEN / f"{t.datatype.replace('/', '.')}.cdr.hex")
                                                      .read_text().strip()), t.datatype)
               for k, t in TOPIC_BY_KEY.items()}
    assert decoded["image"].format == "jpeg" and bytes(decoded["image"].data).startswith(b"\xff\xd8")
    assert decoded["image"].header.stamp.sec == 1_700_000_000 and decoded["image"].header.stamp.nanosec == 123_456_789
    d0 = decoded["detections"].detections[0]
    assert d0.results[0].hypothesis.class_id == "person" and d0.bbox.size_y == 300.0 and d0.id == "7"
    assert decoded["detections_3d"].detections[0].results[0].pose.pose.position.z == 4.0
    assert decoded["grid"].info.width == 8 and list(decoded["grid"].data[:3]) == [0, 100, 100]
    assert '"frame":42' in decoded["decision"].data
    assert decoded["annotations"].points[0].type == 2 and len(decoded["annotations"].texts) == 3
