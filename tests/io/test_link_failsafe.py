"""The controller link fails safe: STOP on every failing frame, from the
watchdog with fresh counters, on every exit path; failing outputs are disabled, never fatal."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import jsonschema
import numpy as np
import pytest

from clearway.config import load_config
from clearway.errors import OutputError
from clearway.grid import wire
from clearway.io.outputs import JsonlSink, OutputsStage, UdpSink, record_schema
from clearway.io.runner import Runner, run
from clearway.pipeline import Pipeline
from clearway.types import Action, Detections

from support.fake_stages import Failing, FakeSource, Sleepy, build_decide, build_grid
from support.media import write_avi
from support.paths import TESTS


class Receiver:
    """A loopback UDP receiver collecting decoded messages with their arrival time (bounded run)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.target = f"127.0.0.1:{self.sock.getsockname()[1]}"
        self.messages: list[tuple[float, object]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        deadline = time.monotonic() + 120
        while not self._stop.is_set() and time.monotonic() < deadline:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            self.messages.append((time.monotonic(), wire.decode_message(data)))

    def close(self, settle=0.2):
        time.sleep(settle)
        self._stop.set()
        self._thread.join(2)
        self.sock.close()
        return [m for _, m in self.messages]


def link_pipeline(cfg, rx, tmp_path, *perception):
    outputs = OutputsStage(jsonl=JsonlSink(tmp_path / "o.jsonl"), link=UdpSink(rx.target),
                           grid_shape=(cfg.grid.rows, cfg.grid.cols))
    return Pipeline(list(perception), [build_grid(cfg)], [build_decide(cfg)], [outputs], config=cfg)


def test_failing_detector_sends_stop_on_every_failing_frame(tmp_path):
    """A detector raising from frame 3 on: every failing frame sends STOP (the link is not left at FORWARD)."""
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    path = write_avi(tmp_path / "v.avi", 10)

    class FailFrom:
        name = "detector"

        def __call__(self, result):
            if result.frame.index >= 3:
                raise RuntimeError("model died")
            result.detections = Detections.empty()

    from clearway.grid.stage import build as build_grid_stage

    outputs = OutputsStage(link=UdpSink(rx.target), jsonl=JsonlSink(tmp_path / "o.jsonl"), grid_shape=(6, 8))
    pipe = Pipeline([FailFrom()], [build_grid_stage(cfg)], [], [outputs], config=cfg)  # the real grid stage
    run(path, cfg, pipeline=pipe)
    msgs = rx.close()
    frame_msgs = [m for m in msgs if not m.final]
    by_frame = {m.frame: m for m in frame_msgs}
    assert sorted(by_frame) == list(range(10))  # one message per frame, failing frames included
    for f in range(3, 10):
        m = by_frame[f]
        assert m.decision is Action.STOP and m.fail_safe and m.occupancy.all()
    assert msgs[-1].decision is Action.STOP and msgs[-1].final
    # frames 0-2: a grid and no decision (no reasoning stage): the grid goes out as it is, decision none
    assert all(by_frame[f].decision is None and not by_frame[f].fail_safe for f in range(3))
    # the log says when and why the link went to fail-safe frames
    recs = [json.loads(line) for line in (tmp_path / "o.jsonl").read_text().splitlines()]
    for r in recs:
        jsonschema.validate(r, record_schema())
    fs = [r for r in recs if r["kind"] == "fail_safe"]
    assert len(fs) == 1 and fs[0]["cause"] == "frame_error" and fs[0]["last_frame"] == 3
    assert "detector: RuntimeError: model died" in fs[0]["errors"][0]


def test_final_stop_on_normal_end(tmp_path):
    """A clean end sends a final STOP (the link is not left at its last FORWARD)."""
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    path = write_avi(tmp_path / "v.avi", 4)
    run(path, cfg, pipeline=link_pipeline(cfg, rx, tmp_path))
    msgs = rx.close()
    assert msgs[-1].decision is Action.STOP and msgs[-1].final and msgs[-1].occupancy.all()
    assert sum(m.final for m in msgs) == 1


def test_final_stop_when_the_loop_raises(tmp_path):
    """An exception out of the loop (here from on_result) still sends the final STOP."""
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    pipe = link_pipeline(cfg, rx, tmp_path)

    def explode(result):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Runner(FakeSource(n_ok=5), pipe, handle_signals=False, on_result=explode).run()
    msgs = rx.close()
    assert msgs and msgs[-1].decision is Action.STOP and msgs[-1].final


def test_final_stop_on_sigterm(tmp_path):
    """SIGTERM ends the run with a final STOP datagram."""
    rx = Receiver()
    video = write_avi(tmp_path / "v.avi", 400)
    conf = tmp_path / "slow.toml"
    from support.fake_stages import standin_toml

    conf.write_text(standin_toml(extra='\n[[pipeline.extra_stages]]\ngroup = "perception"\n'
                                       'factory = "support.fake_stages:build_sleepy"\noptions = { seconds = 0.02 }\n'))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS.parent / "src"), str(TESTS)]))
    proc = subprocess.Popen([sys.executable, "-m", "clearway.cli.main", "run", str(video), "--config", str(conf),
                             "--udp", rx.target, "--no-progress"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(rx.messages) < 5:
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    msgs = rx.close()
    assert len(msgs) >= 5 and msgs[-1].decision is Action.STOP and msgs[-1].final


def test_watchdog_repeats_carry_fresh_counters(tmp_path):
    """Watchdog repeats carry fresh frame counters (with a reused one firmware cannot tell a repeat from a replay)."""
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    path = write_avi(tmp_path / "v.avi", 4)
    pipe = link_pipeline(cfg, rx, tmp_path, Sleepy(0.8, on={2}))
    run(path, cfg.model_copy(update={"pipeline": cfg.pipeline.model_copy(update={"stale_after_s": 0.1})}),
        pipeline=pipe)
    msgs = rx.close()
    stops = [m for m in msgs if m.fail_safe and m.frame == 1]
    assert len(stops) >= 3  # the stall was repeated
    counters = [m.counter for m in msgs]
    assert counters == sorted(counters) and len(set(counters)) == len(counters)  # strictly increasing
    assert len({m.stream_id for m in msgs}) == 1


class FullDisk:
    """A file object whose writes fail like a full disk (ENOSPC)."""

    def write(self, _text):
        raise OSError(28, "No space left on device")

    def flush(self):
        raise OSError(28, "No space left on device")

    def close(self):
        pass


def test_full_disk_during_a_stall_keeps_the_watchdog_sending_stop(tmp_path):
    """An OSError while logging (full disk) leaves the watchdog thread alive: STOP goes on during the stall."""
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    path = write_avi(tmp_path / "v.avi", 5)
    from clearway.io.outputs import VideoSink

    outputs = OutputsStage(jsonl=JsonlSink(tmp_path / "o.jsonl"), link=UdpSink(rx.target),
                           video=VideoSink(tmp_path / "o.mp4"), grid_shape=(6, 8))
    pipe = Pipeline([], [build_grid(cfg)], [build_decide(cfg)], [outputs], config=cfg)

    class DiskFillsThenStall:
        name = "stall"

        def __call__(self, result):
            if result.frame.index == 2:
                outputs.jsonl._fh = FullDisk()
                time.sleep(1.0)

    pipe.groups["perception"].append(DiskFillsThenStall())
    summary = run(path, cfg.model_copy(update={"pipeline": cfg.pipeline.model_copy(update={"stale_after_s": 0.1})}),
                  pipeline=pipe)
    msgs = rx.close()
    stall_stops = [m for m in msgs if m.fail_safe and m.frame == 1]
    assert len(stall_stops) >= 5  # repeated every 0.1 s through the 1 s stall
    assert summary.frames == 5  # the run went on without its log
    assert msgs[-1].final and msgs[-1].decision is Action.STOP
    from support.media import video_info

    assert video_info(tmp_path / "o.mp4")[0] == 5  # the MP4 was finalised and plays


def test_failing_output_is_recorded_and_disabled(tmp_path):
    """Outputs never take guidance down: a closed socket or a full disk disables that output only."""
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    pipe = link_pipeline(cfg, rx, tmp_path)
    outputs = pipe.groups["outputs"][0]
    path = write_avi(tmp_path / "v.avi", 6)

    class BreakLog:
        name = "break"

        def __call__(self, result):
            if result.frame.index == 2:
                outputs.jsonl._fh = FullDisk()

    pipe.groups["perception"].append(BreakLog())
    summary = run(path, cfg, pipeline=pipe)
    msgs = rx.close()
    assert summary.frames == 6
    assert outputs.disabled and "jsonl" in outputs.disabled[0]
    assert {m.frame for m in msgs if not m.final} == set(range(6))
    # the frame whose log write failed sent a STOP; later frames are guided normally again
    assert any(m.frame == 2 and m.fail_safe for m in msgs)


def test_two_runs_cannot_write_the_same_outputs(tmp_path):
    """A second run on the same JSONL / video path is refused instead of interleaving."""
    first = JsonlSink(tmp_path / "o.jsonl")
    try:
        with pytest.raises(OutputError, match="in use by another"):
            JsonlSink(tmp_path / "o.jsonl")
        first.write({"kind": "x"})
    finally:
        first.close()
    JsonlSink(tmp_path / "o.jsonl").close()  # free again after close
    from clearway.io.outputs import VideoSink

    video = VideoSink(tmp_path / "o.mp4")
    try:
        with pytest.raises(OutputError, match="in use by another"):
            VideoSink(tmp_path / "o.mp4")
    finally:
        video.close()
    VideoSink(tmp_path / "o.mp4").close()


def test_two_udp_senders_to_one_target_are_refused(tmp_path):
    """A second UDP sender to the same target is refused (two would interleave overlapping counters)."""
    rx = Receiver()
    a = UdpSink(rx.target)
    try:
        with pytest.raises(OutputError, match="in use by another"):
            UdpSink(rx.target)
    finally:
        a.close()
        rx.close(0)


def test_second_cli_run_on_same_outputs_is_refused(tmp_path):
    video = write_avi(tmp_path / "v.avi", 200)
    out = tmp_path / "o.jsonl"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS.parent / "src"), str(TESTS)]))
    from support.fake_stages import standin_toml

    conf = tmp_path / "slow.toml"
    conf.write_text(standin_toml(extra='\n[[pipeline.extra_stages]]\ngroup = "perception"\n'
                                       'factory = "support.fake_stages:build_sleepy"\noptions = { seconds = 0.02 }\n'))
    cmd = [sys.executable, "-m", "clearway.cli.main", "run", str(video), "--config", str(conf), "--jsonl", str(out),
           "--no-progress"]
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120  # a loaded machine starts slowly
        while time.monotonic() < deadline and not (out.exists() and out.read_text().count('"kind":"frame"') >= 2):
            time.sleep(0.02)
        assert first.poll() is None, "the first run ended before the second one started"
        second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
        assert second.returncode != 0 and "in use by another" in second.stderr + second.stdout
        assert "Traceback" not in second.stderr
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=30)
    lines = out.read_text().splitlines()
    recs = [json.loads(line) for line in lines]  # no corrupt line
    assert [r["kind"] for r in recs].count("summary") == 1


def test_failing_frames_sent_stop_grid_shape(tmp_path):
    """A frame with no grid at all (mapping failed) still gets an all-blocked STOP of the configured size."""
    cfg = load_config(overrides={"source": {"target_width": None}, "grid": {"rows": 3, "cols": 4}})
    rx = Receiver()
    outputs = OutputsStage(link=UdpSink(rx.target), grid_shape=(3, 4))
    pipe = Pipeline([Failing(fail_on={1})], [], [], [outputs], config=cfg)
    run(write_avi(tmp_path / "v.avi", 3), cfg, pipeline=pipe)
    msgs = rx.close()
    assert all((m.rows, m.cols) == (3, 4) for m in msgs)
    assert all(m.decision is Action.STOP and m.occupancy.all() for m in msgs)  # no grid: STOP
    assert np.asarray([m.frame for m in msgs if not m.final]).tolist() == [0, 1, 2]


def test_closed_socket_disables_the_link_and_the_run_goes_on(tmp_path):
    cfg = load_config(overrides={"source": {"target_width": None}})
    rx = Receiver()
    pipe = link_pipeline(cfg, rx, tmp_path)
    outputs = pipe.groups["outputs"][0]

    class CloseSocket:
        name = "close"

        def __call__(self, result):
            if result.frame.index == 2:
                outputs.link._sock.close()

    pipe.groups["perception"].append(CloseSocket())
    summary = run(write_avi(tmp_path / "v.avi", 5), cfg, pipeline=pipe)
    msgs = rx.close()
    assert summary.frames == 5 and [m.frame for m in msgs] == [0, 1]
    assert outputs.disabled and outputs.disabled[0].startswith("link: OSError")
    recs = [json.loads(line) for line in (tmp_path / "o.jsonl").read_text().splitlines()]
    frames = [r for r in recs if r["kind"] == "frame"]
    assert [r["frame"] for r in frames] == list(range(5))  # the log went on
    assert "grid link: OSError" in frames[2]["errors"][0]["message"] and frames[3]["errors"] == []
    assert any(r["kind"] == "output_error" and "link" in r["errors"][0] for r in recs)


def test_no_decision_safe_stop_goes_out_as_fail_safe(tmp_path):
    """A pipeline with reasoning that made no decision gets Decision.safe_stop(rule "no_decision")."""
    from clearway.io.outputs import is_safe_stop
    from clearway.types import Decision, Frame, FrameResult, ObstacleGrid

    r = FrameResult(Frame(np.zeros((4, 4, 3), np.uint8)), grid=ObstacleGrid(np.zeros((6, 8), bool)),
                    decision=Decision.safe_stop("no decision was made on this frame", rule="no_decision"))
    assert is_safe_stop(r)
    r.decision = Decision(Action.FORWARD, "Path clear.")
    assert not is_safe_stop(r)
