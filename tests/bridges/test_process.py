"""The bridges' worker process (clearway.bridges.process): off the frame process, never outliving it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clearway.config import Config

from support.bridges import make_result, read_mcap

pytest.importorskip("mcap_ros2")

TESTS = Path(__file__).resolve().parents[1]  # tests/ (holds support/)


def _gone(pid: int) -> bool:
    """The process has exited (a zombie nobody reaped counts as exited)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False
    return state in ("Z", "X")


def _wait(pred, timeout: float = 15.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return pred()


def _cfg(path: Path, **bridges) -> Config:
    # no fail-safe publication from a slow (loaded) test machine: these tests count frames
    return Config.model_validate({"bridges": {"mcap": str(path), **bridges}, "pipeline": {"stale_after_s": 60.0}})


def test_messages_are_built_and_encoded_outside_the_frame_process(tmp_path, monkeypatch):
    """The pure-Python CDR encoding (and the MCAP writer) must not run in the frame process: they held its GIL."""
    from clearway.bridges import cdr, encoded
    from clearway.bridges.stage import build

    def not_here(*a, **k):
        raise AssertionError("CDR encoding in the frame process")

    monkeypatch.setattr(cdr, "encode", not_here)
    monkeypatch.setattr(encoded, "encode_frame", not_here)
    stage = build(_cfg(tmp_path / "p.mcap"))
    for i in range(5):
        stage(make_result(i, i / 10))
    stage.close()
    stats = stage.stats()
    assert stats["encoder"]["errors"] == 0, stats["encoder"]["last_error"]
    assert stats["mcap"]["frames"] == 5
    assert stats["encoder"]["process"]["frames"] == 5 and stats["encoder"]["process"]["pid"] != os.getpid()
    summary, _ = read_mcap(tmp_path / "p.mcap")
    assert set(summary.statistics.channel_message_counts.values()) == {5}


@pytest.mark.skipif(not hasattr(os, "getpriority") or not sys.platform.startswith("linux"),
                    reason="per-thread niceness is Linux's")
def test_recording_work_yields_the_cores_to_the_frame_loop(tmp_path):
    """bridges.nice: the bridges process and the bridges thread run at a lower CPU priority than the
    frame loop; MAVLink (a drone's obstacle input) keeps the frame loop's priority."""
    from clearway.bridges.stage import build

    base = os.getpriority(os.PRIO_PROCESS, 0)
    stage = build(_cfg(tmp_path / "n.mcap", mavlink="udpout:127.0.0.1:14599"))
    try:
        stage(make_result(0, 0.0))
        assert _wait(lambda: stage._worker.native_id is not None and stage.mavlink._worker.native_id is not None)
        assert os.getpriority(os.PRIO_PROCESS, stage.process.pid) == min(19, base + 10)
        assert _wait(lambda: os.getpriority(os.PRIO_PROCESS, stage._worker.native_id) == min(19, base + 10))
        assert os.getpriority(os.PRIO_PROCESS, stage.mavlink._worker.native_id) == base
        assert os.getpriority(os.PRIO_PROCESS, 0) == base  # the frame loop itself is untouched
    finally:
        stage.close()
    same = build(_cfg(tmp_path / "m.mcap", nice=0))
    try:
        same(make_result(0, 0.0))
        assert os.getpriority(os.PRIO_PROCESS, same.process.pid) == base
    finally:
        same.close()


def test_process_and_thread_write_the_same_bytes(tmp_path):
    """The worker process writes exactly what the in-process path (kept for the rclpy node) writes."""
    from clearway.bridges.stage import build

    results = [make_result(i, i / 10) for i in range(4)]
    records = {}
    for mode in (True, False):
        stage = build(_cfg(tmp_path / f"{mode}.mcap"), worker_process=mode)
        assert (stage.process is not None) is mode
        stage.clock = lambda t: 1_700_000_000_000_000_000 + int(t * 1e9)  # the same stamps in both runs
        for r in results:
            stage(r)
        stage.close()
        _, msgs = read_mcap(tmp_path / f"{mode}.mcap")
        records[mode] = [(c.topic, m.log_time, m.sequence, m.data) for c, _, m, _ in msgs]
    assert len(records[True]) == 4 * 6 and records[True] == records[False]


def test_the_worker_exits_when_its_process_closes_it(tmp_path):
    from clearway.bridges.stage import build

    stage = build(_cfg(tmp_path / "c.mcap"))
    pid = stage.process.pid
    assert not _gone(pid)
    stage(make_result(0))
    stage.close()
    assert _gone(pid)


_SCRIPT = """
import sys, time
sys.path.insert(0, {tests!r})
from support.bridges import make_result
from clearway.config import Config
from clearway.bridges.stage import build
stage = build(Config.model_validate({{"bridges": {{"mcap": {path!r}}}, "pipeline": {{"stale_after_s": 60.0}}}}))
print(stage.process.pid, flush=True)
i = 0
try:
    while True:
        stage(make_result(i, i / 10))
        i += 1
        if i == 3:  # the worker has recorded 3 frames (what the frame process still queues is lost to a SIGKILL)
            while stage.process.status.get("frames", 0) < 3:
                time.sleep(0.01)
            print("ready", flush=True)
        time.sleep(0.02)
finally:
    stage.close()
    print("closed", i, flush=True)
"""


def _start(tmp_path: Path, name: str) -> tuple[subprocess.Popen, int, Path]:
    path = tmp_path / name
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT.format(tests=str(TESTS), path=str(path))],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    pid = int(proc.stdout.readline())
    assert proc.stdout.readline().strip() == "ready"
    return proc, pid, path


def test_the_worker_does_not_outlive_a_killed_frame_process(tmp_path):
    """SIGKILL of the frame process (no clean-up at all): the worker sees end-of-file, closes the file, exits."""
    proc, pid, path = _start(tmp_path, "k.mcap")
    proc.kill()
    proc.wait(10)
    assert _wait(lambda: _gone(pid)), "the bridges process outlived the frame process"
    summary, _ = read_mcap(path)  # closed by the worker: indexed and valid
    counts = set(summary.statistics.channel_message_counts.values())
    assert len(counts) == 1 and min(counts) >= 3


def test_ctrl_c_closes_the_recording_in_order(tmp_path):
    """Ctrl-C reaches the whole foreground process group: the worker ignores it and is closed by the frame process."""
    proc, pid, path = _start(tmp_path, "i.mcap")
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode != 0 and out.startswith("closed")  # KeyboardInterrupt, after the finally: close()
    n = int(out.split()[1])
    assert _wait(lambda: _gone(pid))
    summary, _ = read_mcap(path)
    counts = set(summary.statistics.channel_message_counts.values())
    assert len(counts) == 1 and counts <= {n, n + 1}  # every handed-over frame (+ one interrupted mid-call)


def test_a_dead_worker_is_counted_never_a_crash_or_a_hang(tmp_path):
    from clearway.bridges.stage import build

    stage = build(_cfg(tmp_path / "d.mcap"))
    stage(make_result(0))
    os.kill(stage.process.pid, signal.SIGKILL)
    assert _wait(lambda: not stage.process.alive())
    t0 = time.monotonic()
    for i in range(1, 20):
        stage(make_result(i, i / 10))
    stage.close()
    assert time.monotonic() - t0 < 15
    enc = stage.stats()["encoder"]
    assert enc["errors"] >= 1 and "exited" in enc["last_error"]


def test_a_port_in_use_is_a_clear_error_and_leaves_no_process(tmp_path):
    import socket

    from clearway.bridges.stage import build
    from clearway.errors import OutputError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        before = set(_children())
        with pytest.raises(OutputError, match="Foxglove server"):
            build(Config.model_validate({"bridges": {"foxglove": f"127.0.0.1:{port}"}}))
    assert _wait(lambda: not (set(_children()) - before), 5)


def _children() -> list[int]:
    try:
        text = Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").read_text()
    except OSError:
        pytest.skip("no /proc children list on this system")
    return [int(p) for p in text.split() if not _gone(int(p))]


def test_a_dead_foxglove_worker_counts_frames_as_no_client():
    """With the server's process gone nobody can be subscribed: frames are not encoded for nobody."""
    from clearway.bridges.stage import build

    stage = build(Config.model_validate({"bridges": {"foxglove": "127.0.0.1:0"}}))
    stage.process.wanted_now = True  # as if a client had been subscribed when the child died
    os.kill(stage.process.pid, signal.SIGKILL)
    assert _wait(lambda: not stage.foxglove.wanted())
    for i in range(3):
        stage(make_result(i, i / 10))
    stage.close()
    assert stage.no_client == 3 and stage.stats()["encoder"]["submitted"] == 0
