"""MCAP recording with ROS 2 schemas: read back with the mcap reader (CRCs validated), decoded with two ROS 2
decoders (mcap-ros2-support and rosbags), from the Python API, ``clearway run`` and ``clearway demo``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from clearway.bridges.ros_schemas import TOPICS
from clearway.config import Config
from clearway.errors import OutputError

from support.bridges import make_result, read_mcap, rosbags_decoder
from support.paths import shared_path

pytest.importorskip("mcap_ros2")

TYPES = {t.name("/clearway"): t.datatype for t in TOPICS}


def record(tmp_path, results, **bridges):
    from clearway.bridges.stage import build

    cfg = Config.model_validate({"bridges": {"mcap": str(tmp_path / "out.mcap"), **bridges}})
    stage = build(cfg)
    for r in results:
        stage(r)
    stage.close()
    return tmp_path / "out.mcap", stage


def test_topics_types_counts_and_timestamps(tmp_path):
    results = [make_result(i, 10.0 + i / 30) for i in range(12)]
    path, stage = record(tmp_path, results)
    summary, msgs = read_mcap(path)
    assert summary.statistics.message_count == 12 * len(TOPICS)
    assert {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()} == TYPES
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    by_topic: dict[str, list] = {}
    for channel, _, rec, decoded in msgs:
        by_topic.setdefault(channel.topic, []).append((rec, decoded))
    assert {k: len(v) for k, v in by_topic.items()} == dict.fromkeys(TYPES, 12)
    # stamps keep the media-time spacing (1/30 s), header stamp == log time == publish time
    dets = by_topic["/clearway/detections"]
    times = [rec.log_time for rec, _ in dets]
    assert np.allclose(np.diff(times), 1e9 / 30, atol=2)
    for rec, d in dets:
        assert d.header.stamp.sec * 10**9 + d.header.stamp.nanosec == rec.log_time == rec.publish_time
    assert [rec.sequence for rec, _ in dets] == list(range(12))
    assert stage.stats()["mcap"]["frames"] == 12 and stage.stats()["encoder"]["dropped"] == 0
    img = by_topic["/clearway/image/compressed"][0][1]
    import cv2

    decoded = cv2.imdecode(np.frombuffer(bytes(img.data), np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (480, 640, 3) and abs(int(decoded[10, 10, 2]) - 160) < 8
    grid = by_topic["/clearway/grid"][0][1]
    assert (np.array(grid.data).reshape(6, 8)[::-1] == np.where(results[0].grid.occupancy, 100, 0)).all()
    assert json.loads(by_topic["/clearway/decision"][3][1].data)["frame"] == 3
    meta = next(iter(summary.metadata_indexes)) if summary.metadata_indexes else None
    assert meta is not None and meta.name == "clearway"


def test_every_message_decodes_with_rosbags(tmp_path):
    path, _ = record(tmp_path, [make_result(i, i * 0.1) for i in range(3)])
    summary, msgs = read_mcap(path)
    store = rosbags_decoder(summary.schemas.values())
    for _channel, schema, rec, ours in msgs:
        theirs = store.deserialize_cdr(rec.data, schema.name)
        if schema.name.endswith("Detection2DArray"):
            assert theirs.detections[0].bbox.size_x == ours.detections[0].bbox.size_x == 120.0
            assert theirs.detections[0].results[0].hypothesis.class_id == "person"
        if schema.name.endswith("OccupancyGrid"):
            assert list(theirs.data) == list(ours.data)
        if schema.name.endswith("String"):
            assert json.loads(theirs.data) == json.loads(ours.data)
    assert len(msgs) == 3 * len(TOPICS)


def test_no_image_option_and_unwritable_path(tmp_path):
    path, _ = record(tmp_path, [make_result()], image=False)
    summary, _ = read_mcap(path)
    counts = {summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()}
    assert "/clearway/image/compressed" not in counts and counts["/clearway/grid"] == 1
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="cannot write MCAP"):
        record(tmp_path / "f", [])


def test_clearway_run_records_a_real_video(tmp_path, monkeypatch):
    from clearway.cli.main import cli

    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))  # the desktop preset's detector
    video = shared_path("data", "video", "shakib75bd_test_video2.mp4")
    out = tmp_path / "run.mcap"
    res = CliRunner().invoke(cli, ["run", str(video), "--mcap", str(out), "--max-frames", "6", "--no-progress",
                                   "--set", "source.skip=5", "-q"])
    assert res.exit_code == 0, res.output
    summary, msgs = read_mcap(out)
    counts = {summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()}
    assert counts == dict.fromkeys(TYPES, 6)
    frames = [json.loads(d.data)["frame"] for c, _, _, d in msgs if c.topic == "/clearway/decision"]
    assert frames == [0, 5, 10, 15, 20, 25]  # every 5th frame of the file, stamped in media time


@pytest.mark.slow
def test_demo_written_to_mcap_validates_and_decodes(tmp_path):
    from clearway.cli.main import cli

    out = tmp_path / "demo.mcap"
    res = CliRunner().invoke(cli, ["demo", "--out", str(tmp_path / "demo"), "--seconds", "1", "--width", "320",
                                   "--set", f"bridges.mcap={out}"])
    assert res.exit_code == 0, res.output
    summary, msgs = read_mcap(out)
    n = summary.statistics.channel_message_counts
    assert len(n) == len(TOPICS) and len(set(n.values())) == 1 and min(n.values()) >= 10
    store = rosbags_decoder(summary.schemas.values())
    for _, schema, rec, _ in msgs:
        store.deserialize_cdr(rec.data, schema.name)
    # the stereo demo measures distances: the 3-D detections or the grid carry metres
    grids = [d for c, _, _, d in msgs if c.topic == "/clearway/grid"]
    assert any(100 in g.data for g in grids)


def test_no_fresh_frame_records_a_fail_safe_decision(tmp_path):
    """A pipeline that stops seeing must not leave its last "slight right" as the latest word."""
    import time

    from clearway.bridges.stage import build

    cfg = Config.model_validate({"bridges": {"mcap": str(tmp_path / "s.mcap")}, "pipeline": {"stale_after_s": 0.3}})
    stage = build(cfg)
    stage(make_result(0, 0.0))
    stage(make_result(1, 0.1))
    time.sleep(0.8)  # > stale_after_s: one or two fail-safe publications
    stage.close()
    _, msgs = read_mcap(tmp_path / "s.mcap")
    decisions = [(rec.log_time, json.loads(d.data)) for c, _, rec, d in msgs if c.topic == "/clearway/decision"]
    assert [d["decision"]["rule"] for _, d in decisions[:2]] == ["collision", "collision"]
    stale = decisions[2:]
    assert 1 <= len(stale) <= 3 and all(d["decision"]["rule"] == "perception_lost" for _, d in stale)
    assert 0 < stale[0][0] - decisions[1][0] < 1e6  # media clock: stamped just after the last frame
    grids = [d for c, _, _, d in msgs if c.topic == "/clearway/grid"]
    assert set(grids[-1].data) == {-1}
    n_images = sum(c.topic == "/clearway/image/compressed" for c, _, _, _ in msgs)
    assert n_images == 2  # the old image is not republished as if it were new
    # a live source (frame times on time.monotonic()) is stamped when the fail-safe happens
    stage = build(cfg.model_copy(update={"bridges": cfg.bridges.model_copy(update={"mcap": str(tmp_path / "l.mcap")})}))
    t = time.monotonic()
    stage(make_result(0, t))
    time.sleep(0.6)
    stage.close()
    _, msgs = read_mcap(tmp_path / "l.mcap")
    times = [rec.log_time for c, _, rec, _ in msgs if c.topic == "/clearway/decision"]
    assert len(times) >= 2 and times[1] - times[0] >= 0.3e9


def test_rosbags_rosbag2_reader_opens_the_file_as_a_bag(tmp_path):
    """rosbags' rosbag2 reader (bag tooling, like ``ros2 bag``) opens the bare .mcap: topics, types, counts, QoS."""
    pytest.importorskip("rosbags.rosbag2")
    from rosbags.rosbag2 import Reader

    path, _ = record(tmp_path, [make_result(i, i * 0.1) for i in range(4)])
    summary, _ = read_mcap(path)
    store = rosbags_decoder(summary.schemas.values())
    with Reader(path) as bag:
        conns = {c.topic: c for c in bag.connections}
        assert {t: c.msgtype for t, c in conns.items()} == TYPES
        assert {c.msgcount for c in conns.values()} == {4}
        qos = {t: c.ext.offered_qos_profiles[0].reliability.name for t, c in conns.items()}
        assert qos["/clearway/image/compressed"] == "BEST_EFFORT" and qos["/clearway/grid"] == "RELIABLE"
        n = 0
        for conn, timestamp, raw in bag.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/clearway/decision":
                assert json.loads(msg.data)["stamp_ns"] == timestamp
            n += 1
    assert n == 4 * len(TOPICS)
