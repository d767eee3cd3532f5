import json
import socket

import cv2
import jsonschema
import numpy as np
import pytest

from clearway.config import load_config
from clearway.errors import OutputError
from clearway.io import annotate as ann
from clearway.io.outputs import JsonlSink, OutputsStage, UdpSink, VideoSink, build, check_config, record_schema
from clearway.types import (
    Action,
    Decision,
    DepthMap,
    Detections,
    Frame,
    FrameResult,
    HazardWarning,
    ObstacleGrid,
    Severity,
    StageError,
    WarningLevel,
)


def rich_result(index=3):
    img = np.full((120, 160, 3), 90, np.uint8)
    dets = Detections([[10, 20, 50, 80], [90, 30, 150, 100]], [0.9, 0.6], [0, 2], {0: "person", 2: "car"},
                      track_id=[4, -1], distance_m=[3.2, np.nan], data={"tier": np.array(["far", "near"])})
    occ = np.zeros((6, 8), bool)
    occ[2, 1] = True
    grid = ObstacleGrid(occ, np.where(occ, 3.2, np.nan).astype(np.float32))
    return FrameResult(
        frame=Frame(img, index=index, timestamp=index / 30, source="test"),
        detections=dets, depth=DepthMap(np.tile(np.linspace(0, 1, 160, dtype=np.float32), (120, 1))),
        grid_raw=grid, grid=grid,
        proposals={"grid_direction": Decision(Action.SLIGHT_RIGHT, "Go right.")},
        decision=Decision(Action.STOP, "Stop. Car ahead.", ("car",), Severity.WARNING, "zones"),
        warnings=[HazardWarning("collision", WarningLevel.WARNING, "car", object_index=0, distance_m=3.2, ttc_s=1.5)],
        timings={"detector": 12.5, "total": 20.0},
        errors=[StageError("depth", "RuntimeError", "boom")],
        extras={"note": "x"},
    )


def validator():
    schema = record_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_frame_and_event_records_validate():
    v = validator()
    stage = OutputsStage()
    rec = stage.frame_record(rich_result())
    assert rec["kind"] == "frame" and rec["schema"] == 1 and rec["frame"] == 3
    v.validate(json.loads(json.dumps(rec, allow_nan=False)))
    v.validate(stage.frame_record(FrameResult(frame=Frame(np.zeros((4, 4), np.uint8)))))
    v.validate(stage._base("fail_safe") | {"decision": Decision.safe_stop("x").to_dict(), "stale_s": 1.2,
                                             "last_frame": 7})
    v.validate(stage._base("source_gap") | {"start_s": 1.0, "duration_s": 0.2, "reason": "r", "attempts": 2})


@pytest.mark.parametrize("mutate", [
    lambda r: r.pop("kind"),
    lambda r: r["decision"].update(action="jump"),
    lambda r: r["grid"].update(cells=[[2]]),
    lambda r: r.update(schema=2),
    lambda r: r["errors"].append({"stage": "x"}),
    lambda r: r.pop("timings_ms"),
])
def test_schema_rejects_bad_records(mutate):
    rec = json.loads(json.dumps(OutputsStage().frame_record(rich_result())))
    mutate(rec)
    with pytest.raises(jsonschema.ValidationError):
        validator().validate(rec)


def test_jsonl_flushed_per_line(tmp_path):
    sink = JsonlSink(tmp_path / "log.jsonl")
    sink.write({"a": 1})
    sink.write({"b": np.float32(2.5)})
    # readable by another reader before close: a crash loses nothing written so far
    lines = (tmp_path / "log.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == [{"a": 1}, {"b": 2.5}]
    sink.close()


def test_jsonl_keeps_records_with_nan_or_odd_extras(tmp_path):
    sink = JsonlSink(tmp_path / "log.jsonl")
    sink.write({"extras": {"x": float("nan"), "arr": np.array([1.0, np.inf]), "obj": ValueError("x")}})
    sink.close()
    (rec,) = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert rec["extras"]["x"] is None and rec["extras"]["arr"] == [1.0, None] and isinstance(rec["extras"]["obj"], str)


def test_video_sink_plays(tmp_path):
    sink = VideoSink(tmp_path / "out.mp4", fps=15)
    for i in range(7):
        sink.write(np.full((90, 120, 3), i * 30, np.uint8))
    sink.write(np.zeros((45, 60, 3), np.uint8))  # another size is resized to the first
    sink.close()
    cap = cv2.VideoCapture(str(tmp_path / "out.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 8
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (120, 90)
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(15)


@pytest.mark.parametrize("key, value, match", [
    ("jsonl", "{file}/log.jsonl", "cannot write JSONL"),
    ("video", "{file}/out.mp4", "cannot write video"),
    ("video", "{dir}", "is a folder"),
    ("udp", "localhost", "HOST:PORT"),
    ("udp", "127.0.0.1:99999", "HOST:PORT"),
])
def test_unwritable_outputs_fail_early(tmp_path, key, value, match):
    (tmp_path / "plain").write_text("x")
    value = value.format(file=tmp_path / "plain", dir=tmp_path)
    cfg = load_config(overrides={"output": {key: value}})
    with pytest.raises(OutputError, match=match):
        check_config(cfg)
    with pytest.raises(OutputError, match=match):
        build(cfg)


def test_build_none_without_outputs():
    assert build(load_config()) is None


def recv_socket():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2)
    return rx


def test_udp_transport_on_loopback():
    rx = recv_socket()
    seen = []

    def encode(grid, counter, action, flags=0):
        seen.append((grid.rows, counter, action, flags))
        return np.packbits(grid.occupancy).tobytes() + bytes([counter % 256])

    sink = UdpSink(f"127.0.0.1:{rx.getsockname()[1]}", encode=encode)
    stage = OutputsStage(link=sink)
    clean = rich_result(index=9)
    clean.errors.clear()
    stage(clean)
    data = rx.recv(2048)
    assert np.array_equal(np.unpackbits(np.frombuffer(data[:-1], np.uint8))[:48].reshape(6, 8),
                          rich_result().grid.occupancy)
    assert data[-1] == 9 and seen == [(6, 9, Action.STOP, 0)]
    stage.send_safe_stop(Decision.safe_stop("lost"), 10)  # fail-safe: every cell blocked, STOP
    assert np.unpackbits(np.frombuffer(rx.recv(2048)[:-1], np.uint8))[:48].all()
    stage(rich_result(index=11))  # a frame with a stage error: all-blocked STOP, fail-safe flag
    assert np.unpackbits(np.frombuffer(rx.recv(2048)[:-1], np.uint8))[:48].all()
    assert seen[-1] == (6, 11, Action.STOP, 2)
    stage.close()
    rx.close()


def test_udp_packed_grid_decodes_on_loopback():
    from clearway.grid import wire
    rx = recv_socket()
    cfg = load_config(overrides={"output": {"udp": f"127.0.0.1:{rx.getsockname()[1]}"}})
    stage = build(cfg)
    result = rich_result(index=42)
    result.errors.clear()
    stage(result)
    msg = wire.decode_message(rx.recv(4096))
    assert (msg.rows, msg.cols, msg.frame) == (6, 8, 42)
    assert np.array_equal(np.asarray(msg.occupancy, bool), result.grid.occupancy)
    assert msg.decision is Action.STOP
    stage.close()
    rx.close()


def test_outputs_stage_writes_all(tmp_path):
    cfg = load_config(overrides={"output": {"video": str(tmp_path / "o.mp4"), "jsonl": str(tmp_path / "o.jsonl")}})
    stage = build(cfg)
    for i in range(3):
        stage(rich_result(i))
    stage.write_event("summary", summary={})
    stage.close()
    stage.close()  # idempotent
    lines = [json.loads(x) for x in (tmp_path / "o.jsonl").read_text().splitlines()]
    assert [r["kind"] for r in lines] == ["frame", "frame", "frame", "summary"]
    assert "outputs.video" in lines[0]["timings_ms"]  # the hand-over to the video thread; JSONL is timed after
    assert int(cv2.VideoCapture(str(tmp_path / "o.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == 3


def test_video_thread_keeps_order_and_reports_errors(tmp_path):
    from clearway.io.outputs import JsonlSink, OutputsStage, VideoSink

    class Broken(VideoSink):
        def write(self, image):
            if self.frames == 1:
                self.frames += 1
                raise RuntimeError("disk full")
            super().write(image)

    stage = OutputsStage(video=Broken(tmp_path / "b.mp4", fps=10), jsonl=JsonlSink(tmp_path / "b.jsonl"))
    results = []
    for i in range(6):
        r = rich_result(i)
        stage(r)
        results.append(r)
    stage.close()
    lines = [json.loads(x) for x in (tmp_path / "b.jsonl").read_text().splitlines()]
    reported = [e for r in results for e in r.errors] + [e for ln in lines if ln["kind"] == "output_error"
                                                          for e in ln["errors"]]
    texts = [getattr(e, "message", e) for e in reported]
    assert any("frame 1" in t and "disk full" in t for t in texts), texts
    assert [ln["frame"] for ln in lines if ln["kind"] == "frame"] == list(range(6))  # every record written
    assert int(cv2.VideoCapture(str(tmp_path / "b.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == 5


# --------------------------------------------------------------------------- drawing


def test_annotate_colours_and_purity():
    r = rich_result()
    before = r.frame.image.copy()
    out = ann.draw_detections(r.frame.image, r.detections, r.warnings)
    assert np.array_equal(r.frame.image, before)  # input untouched
    # box 0 has a WARNING collision warning -> red edge; box 1 tier "near" -> red; an amber case:
    assert tuple(out[50, 10]) == ann.RED
    assert tuple(out[60, 150]) == ann.RED
    colours = ann.box_colours(r.detections, [HazardWarning("collision", WarningLevel.CAUTION, object_index=1)])
    assert colours == [ann.GREEN, ann.AMBER]
    assert ann.box_label(r.detections, 0) == "#4 person 0.90 3.2m"
    assert ann.box_label(r.detections, 1) == "car 0.60"


@pytest.mark.parametrize("xyxy", [(0, 0, 320, 300), (0, 2, 200, 150), (600, 0, 640, 200)])
@pytest.mark.parametrize("inset", [False, True])
def test_box_labels_at_the_top_edge_stay_readable_beside_the_fps(xyxy, inset):
    """A box touching the top of the frame has no room for its label above it: the label goes inside
    the box, clear of the FPS counter and of the depth inset (which used to be painted over it), and
    within the frame's width."""
    image = np.full((360, 640, 3), 128, np.uint8)
    dets = Detections(np.array([xyxy], np.float32), np.array([0.9], np.float32), np.array([0]),
                      {0: "person"})
    depth = DepthMap(nearness=np.full((90, 160), 0.5, np.float32)) if inset else None
    (tw, th), base = cv2.getTextSize(ann.box_label(dets, 0), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    (fw, fh), fbase = cv2.getTextSize("7.9 FPS", cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    out = ann.annotate(FrameResult(frame=Frame(image), detections=dets, depth=depth), fps=7.9)
    if inset:  # the inset (192 x 108 at the top right) shows a mid colour; the label is not in it
        iw, ih = int(640 * ann.INSET_FRACTION), round(90 * int(640 * ann.INSET_FRACTION) / 160)
        assert not (out[:ih, 640 - iw:] == 0).all(axis=2).any()
    black = (out == 0).all(axis=2).astype(np.uint8)  # the two text backgrounds: FPS counter and label
    _, _, stats, _ = cv2.connectedComponentsWithStats(black, connectivity=8)
    # (x, y, w, h) of each background; the small ones are the counters inside glyphs (o, 9, P)
    boxes = sorted(tuple(int(v) for v in st[:4]) for st in stats[1:] if st[4] > 50)
    fps_box = (4, 18 - fh - 3, fw + 5, fh + 3 + fbase + 1)
    assert len(boxes) == 2 and fps_box in boxes, boxes  # two apart: nothing of the label under the FPS
    x, y, w, h = next(b for b in boxes if b != fps_box)
    assert w == tw + 5 and h == th + 3 + base + 1 and y >= 0 and x + w <= 640  # the whole label, in the frame


def test_draw_grid_tints_occupied_cells():
    r = rich_result()
    out = ann.draw_grid(r.frame.image, r.grid)
    cell = out[2 * 20 + 5: 3 * 20 - 5, 20 + 5: 40 - 5]  # row 2, col 1 of a 6x8 grid over 120x160
    free = out[5:15, 65:75]
    assert cell[..., 2].mean() > free[..., 2].mean() + 30  # redder
    assert np.array_equal(free, r.frame.image[5:15, 65:75])


def test_inset_and_full_overlay():
    r = rich_result()
    out = ann.draw_inset(r.frame.image, r.depth, None, "auto", fraction=0.25)
    assert not np.array_equal(out[2:20, 125:158], r.frame.image[2:20, 125:158])
    assert np.array_equal(ann.draw_inset(r.frame.image, r.depth, None, "none"), r.frame.image)
    gray = FrameResult(frame=Frame(np.zeros((60, 80), np.uint8)), decision=Decision.safe_stop("x"))
    full = ann.annotate(gray, fps=12.3)
    assert full.shape == (60, 80, 3)
    assert full[-12:, :, 2].max() > 150  # red decision text for a critical decision
    assert ann.annotate(r, fps=30.0).shape == (120, 160, 3)


def test_colour_map_invalid_black():
    v = np.array([[0.0, 1.0], [np.nan, 0.5]], np.float32)
    cmap = ann.colour_map(v)
    assert cmap.shape == (2, 2, 3) and not cmap[1, 0].any() and cmap[0, 1].sum() > cmap[0, 0].sum()


def test_serial_link_on_a_pty():
    import os

    pytest.importorskip("serial")
    from clearway.io.outputs import SerialSink

    master, slave = os.openpty()
    sink = SerialSink(os.ttyname(slave), 115200, encode=lambda g, c, a, f=0: b"G" + bytes([c]) + g.occupancy.tobytes())
    stage = OutputsStage(link=sink)
    clean = rich_result(index=5)
    clean.errors.clear()
    stage(clean)
    data = os.read(master, 1024)
    assert data[:2] == b"G\x05" and np.frombuffer(data[2:], bool).reshape(6, 8)[2, 1]
    stage.close()
    os.close(master)
    os.close(slave)


def test_serial_bad_device():
    pytest.importorskip("serial")
    with pytest.raises(OutputError, match="cannot open serial port"):
        build(load_config(overrides={"output": {"serial": "/dev/does-not-exist"}}))


def test_show_without_display_is_ignored(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    stage = build(load_config(overrides={"output": {"show": True}}))
    assert stage.window is None and "no display" in capsys.readouterr().err
    stage(rich_result())  # nothing to write, nothing fails
