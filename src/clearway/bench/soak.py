"""Soak test of the run loop: a looped video through a preset with JSONL, MP4 and UDP on.

``python -m clearway.bench.soak VIDEO --preset pi --minutes 30 --out DIR [--faults]``

* The video is looped (frame indices keep rising) for ``--minutes`` of wall time, through
  :class:`~clearway.io.runner.Runner` exactly as ``clearway run`` drives it, with the JSONL
  log, the annotated MP4 and the UDP grid link on (a loopback receiver in this process
  decodes every datagram with :mod:`clearway.grid.wire`).
* Every ``--sample-s`` seconds it samples the process: resident memory (``VmRSS``), Python
  and OS thread counts, open file descriptors, frames, datagrams. ``samples.csv`` holds them;
  ``soak.json`` the summary: memory and thread figures after the warm-up (first 10 % of the
  run, at least one minute when the run is long enough), the least-squares memory slope
  (MiB per hour) and the run summary.
* ``--faults`` injects, in turn every ``--fault-every`` seconds: a source stall
  (``--stall-s``), model errors (the detector raises for ``--error-s``), a full disk (the
  JSONL log is switched to ``/dev/full``: a real ``ENOSPC``) and a full disk during a stall.
  For each fault it measures the time from the fault to the first STOP datagram the
  receiver gets (``FAIL_SAFE`` flag); ``faults`` in ``soak.json`` lists them all. A disabled
  log is replaced by the next part file (``soak-N.jsonl``) before the next fault, as a log
  rotation would.

Bounded: the run stops after ``--minutes``, every thread it starts is a daemon that ends
with it. Run it with ``nice`` on a shared machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FAULTS = ("stall", "model_error", "disk_full", "disk_full_stall")


def proc_status() -> dict[str, int]:
    """``VmRSS`` (KiB) and ``Threads`` of this process from ``/proc/self/status`` (Linux), fds open."""
    out: dict[str, int] = {}
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "Threads"):
                out[key] = int(value.split()[0])
        out["fds"] = len(os.listdir("/proc/self/fd"))
    except OSError:
        pass
    return out


class LoopingReader:
    """A video reader that starts over at the end (a stand-in for an endless camera)."""

    def __init__(self, path: str):
        import cv2

        self.path = path
        self._cap = cv2.VideoCapture(path)
        if not self._cap.isOpened():
            from ..errors import SourceError

            raise SourceError(f"cannot open {path} as a video")
        self.fps = self._cap.get(cv2.CAP_PROP_FPS) or 30.0
        self.loops = 0
        self.stall_until = 0.0  # set by the fault injector: read() sleeps until then

    def read(self) -> tuple[bool, Any]:
        delay = self.stall_until - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        ok, image = self._cap.read()
        if not ok:
            import cv2

            self.loops += 1
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, image = self._cap.read()
        return ok, image

    def release(self) -> None:
        self._cap.release()


class FaultyStage:
    """Wraps the detector: raises while ``failing`` (model errors), else runs it."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.name = getattr(inner, "name", "detector")
        self.failing = False

    def __call__(self, result: Any) -> None:
        if self.failing:
            raise RuntimeError("injected model error")
        self.inner(result)

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if callable(close):
            close()


class Receiver:
    """Loopback UDP receiver: decodes every datagram; keeps counts and (bounded) STOP arrival times."""

    def __init__(self, keep: int = 200000):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.target = f"127.0.0.1:{self.sock.getsockname()[1]}"
        self.count = self.stops = self.fail_safe = self.bad = self.counter_errors = self.final = 0
        self.streams: set[int] = set()
        self.stop_times: deque[float] = deque(maxlen=keep)
        self.last_counter: int | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="soak-receiver", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        from ..errors import InputError
        from ..grid.wire import counter_newer, decode_message
        from ..types import Action

        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic()
            try:
                m = decode_message(data)
            except InputError:
                self.bad += 1
                continue
            self.count += 1
            self.streams.add(m.stream_id)
            if self.last_counter is not None and not counter_newer(m.counter, self.last_counter):
                self.counter_errors += 1
            self.last_counter = m.counter
            self.final += m.final
            if m.decision is Action.STOP:
                self.stops += 1
                if m.fail_safe:
                    self.fail_safe += 1
                    self.stop_times.append(now)

    def first_stop_after(self, t: float) -> float | None:
        return next((s for s in list(self.stop_times) if s >= t), None)

    def close(self) -> None:
        time.sleep(0.3)
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


@dataclass
class Fault:
    kind: str
    t: float  # monotonic time the fault began
    duration_s: float
    frames_before: int
    stop_latency_s: float | None = None

    def to_dict(self, t0: float) -> dict[str, Any]:
        return {"kind": self.kind, "at_s": round(self.t - t0, 3), "duration_s": self.duration_s,
                "stop_latency_s": None if self.stop_latency_s is None else round(self.stop_latency_s, 3)}


@dataclass
class SoakState:
    frames: int = 0
    samples: list[dict[str, Any]] = field(default_factory=list)
    faults: list[Fault] = field(default_factory=list)


def _slope_per_hour(ts: np.ndarray, ys: np.ndarray) -> float | None:
    if len(ts) < 3 or np.ptp(ts) <= 0:
        return None
    return float(np.polyfit(ts, ys, 1)[0] * 3600.0)


def summarise(samples: list[dict[str, Any]], warmup_s: float) -> dict[str, Any]:
    """Memory / thread / fd figures over the samples taken after ``warmup_s``."""
    after = [s for s in samples if s["t_s"] >= warmup_s] or samples
    if not after:
        return {}
    t = np.array([s["t_s"] for s in after], float)
    rss = np.array([s["rss_mib"] for s in after], float)
    out: dict[str, Any] = {"warmup_s": round(warmup_s, 1), "samples": len(after)}
    out["rss_mib"] = {"first": round(rss[0], 1), "last": round(rss[-1], 1), "min": round(rss.min(), 1),
                      "max": round(rss.max(), 1), "median": round(float(np.median(rss)), 1)}
    slope = _slope_per_hour(t, rss)
    out["rss_slope_mib_per_h"] = None if slope is None else round(slope, 2)
    half = t >= (t[0] + t[-1]) / 2
    slope = _slope_per_hour(t[half], rss[half])
    out["rss_slope_second_half_mib_per_h"] = None if slope is None else round(slope, 2)
    traced = [s["py_traced_mib"] for s in after if s.get("py_traced_mib") is not None]
    if len(traced) >= 3:
        out["py_traced_mib"] = {"first": traced[0], "last": traced[-1], "max": max(traced)}
        slope = _slope_per_hour(np.array([s["t_s"] for s in after if s.get("py_traced_mib") is not None], float),
                                np.array(traced, float))
        out["py_traced_slope_mib_per_h"] = None if slope is None else round(slope, 2)
    for key in ("threads_py", "threads_os", "fds"):
        vals = [s[key] for s in after if s.get(key) is not None]
        if vals:
            out[key] = {"min": min(vals), "max": max(vals), "first": vals[0], "last": vals[-1]}
    return out


def run_soak(video: str, *, preset: str = "pi", minutes: float = 30.0, out_dir: str | Path = "soak",
             faults: bool = False, fault_every_s: float = 20.0, stall_s: float = 3.0, error_s: float = 2.0,
             sample_s: float = 10.0, overrides: list[str] | None = None, progress: bool = True,
             trace: bool = False) -> dict[str, Any]:
    """Run the soak (see the module doc); returns the summary also written to ``out_dir/soak.json``.

    ``trace``: also follow Python allocations (``tracemalloc``): ``py_traced_mib`` per sample and
    the 10 source lines whose allocations grew most between the end of the warm-up and the end,
    to tell a Python-level leak from native growth (allocator, MP4 index).
    """
    import tracemalloc

    if trace:
        tracemalloc.start(1)
    snaps: dict[str, Any] = {}
    from ..config import load_config
    from ..io.outputs import JsonlSink, OutputsStage
    from ..io.runner import Runner
    from ..io.sources import Source
    from ..pipeline import Pipeline

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rx = Receiver()
    sets = [*(overrides or []), f'output.jsonl="{out / "soak.jsonl"}"', f'output.video="{out / "soak.mp4"}"',
            f'output.udp="{rx.target}"']
    cfg = load_config(preset=preset, overrides=sets)
    reader = LoopingReader(video)
    src = Source(lambda: reader, live=False, name=Path(video).name, target_width=cfg.source.target_width,
                 skip=cfg.source.skip, grayscale=cfg.source.grayscale, fps=reader.fps, frame_count=0,
                 prefetch=0 if faults else cfg.source.prefetch)
    pipe = Pipeline.from_config(cfg)
    outputs = next(s for s in pipe.groups["outputs"] if isinstance(s, OutputsStage))
    faulty: FaultyStage | None = None
    if faults:
        perception = pipe.groups["perception"]
        k = next((i for i, s in enumerate(perception) if getattr(s, "name", "") == "detector"), None)
        faulty = FaultyStage(perception[k]) if k is not None else FaultyStage(lambda r: None)
        if k is None:
            perception.insert(0, faulty)
        else:
            perception[k] = faulty
    state = SoakState()
    stop = threading.Event()
    t0 = time.monotonic()
    end = t0 + minutes * 60.0
    warmup_s = min(max(60.0, 0.1 * minutes * 60.0), 0.5 * minutes * 60.0)

    def on_result(_result: Any) -> None:
        state.frames += 1

    runner = Runner(src, pipe, stale_after_s=cfg.pipeline.stale_after_s, on_result=on_result, handle_signals=True)

    def sample() -> None:
        st = proc_status()
        state.samples.append({"t_s": round(time.monotonic() - t0, 2), "frames": state.frames,
                              "rss_mib": round(st.get("VmRSS", 0) / 1024, 2), "threads_py": threading.active_count(),
                              "threads_os": st.get("Threads"), "fds": st.get("fds"), "datagrams": rx.count,
                              "loops": reader.loops,
                              "py_traced_mib": round(tracemalloc.get_traced_memory()[0] / 2**20, 2) if trace else None})
        if trace and "warm" not in snaps and time.monotonic() - t0 >= warmup_s:
            snaps["warm"] = tracemalloc.take_snapshot()
        if progress:
            s = state.samples[-1]
            print(f"soak {s['t_s']:8.1f} s  frames {s['frames']:7d}  rss {s['rss_mib']:7.1f} MiB  "
                  f"threads {s['threads_py']}/{s['threads_os']}  fds {s['fds']}  datagrams {s['datagrams']}",
                  file=sys.stderr, flush=True)

    def sampler() -> None:
        sample()
        while not stop.wait(sample_s):
            sample()

    part = [0]

    def new_log() -> None:
        part[0] += 1
        sink = JsonlSink(out / f"soak-{part[0]}.jsonl")
        with outputs._lock:
            outputs.jsonl = sink

    def break_log() -> None:
        with outputs._lock:
            sink = outputs.jsonl
            if sink is None:
                return
            try:
                sink._fh.close()
            except OSError:
                pass
            sink._fh = open("/dev/full", "w", encoding="utf-8")  # every flush fails with ENOSPC

    def injector() -> None:
        i = 0
        while not stop.wait(fault_every_s):
            if time.monotonic() + stall_s + 2 > end:
                return
            kind = FAULTS[i % len(FAULTS)]
            i += 1
            if outputs.jsonl is None:
                new_log()
                if stop.wait(2.0):
                    return
            now = time.monotonic()
            if kind == "stall":
                state.faults.append(Fault(kind, now, stall_s, state.frames))
                reader.stall_until = now + stall_s
            elif kind == "model_error":
                state.faults.append(Fault(kind, now, error_s, state.frames))
                assert faulty is not None
                faulty.failing = True
                stop.wait(error_s)
                faulty.failing = False
            elif kind == "disk_full":
                break_log()
                state.faults.append(Fault(kind, time.monotonic(), 0.0, state.frames))
            else:  # the disk fills during the stall: the watchdog's own log write fails (docs/reliability.md, item 8)
                state.faults.append(Fault(kind, now, stall_s, state.frames))
                reader.stall_until = now + stall_s
                if stop.wait(min(0.3, stall_s / 4)):  # the frame in flight is written; then the disk is full
                    return
                break_log()

    threads = [threading.Thread(target=sampler, name="soak-sampler", daemon=True)]
    if faults:
        threads.append(threading.Thread(target=injector, name="soak-faults", daemon=True))
    def time_up() -> None:
        stop.set()  # no sample from the shutdown (threads already ending)
        runner.stop("soak time")

    timer = threading.Timer(minutes * 60.0, time_up)
    timer.daemon = True
    for t in threads:
        t.start()
    timer.start()
    error = None
    try:
        summary = runner.run()
    except BaseException as exc:  # recorded; the soak reports what it saw
        error = f"{type(exc).__name__}: {exc}"
        summary = None
    finally:
        timer.cancel()
        stop.set()
        src.close()
        pipe.close()
        rx.close()
    wall = time.monotonic() - t0
    growth: list[str] = []
    if trace:
        if "warm" in snaps:
            stats = tracemalloc.take_snapshot().compare_to(snaps["warm"], "lineno")
            stats = sorted((st for st in stats if st.size_diff > 0), key=lambda st: -st.size_diff)
            growth = [f"{st.size_diff / 1024:+.1f} KiB ({st.count_diff:+d} blocks) {st.traceback[0]}"
                      for st in stats[:10]]
        tracemalloc.stop()
    for f in state.faults:
        first = rx.first_stop_after(f.t)
        f.stop_latency_s = None if first is None else first - f.t
    lat = [f.stop_latency_s for f in state.faults]
    result: dict[str, Any] = {
        "video": str(video), "preset": preset, "minutes": minutes, "wall_s": round(wall, 1), "faults_on": faults,
        "frames": state.frames, "fps": round(state.frames / wall, 2) if wall > 0 else 0.0, "loops": reader.loops,
        "error": error, "run": None if summary is None else summary.to_dict(),
        "memory": summarise(state.samples, warmup_s), "py_growth_after_warmup": growth,
        "link": {"datagrams": rx.count, "stops": rx.stops, "fail_safe_stops": rx.fail_safe, "bad": rx.bad,
                 "final": rx.final, "streams": len(rx.streams), "counter_not_increasing": rx.counter_errors},
        "outputs_disabled": list(outputs.disabled), "link_errors": outputs.link_errors,
        "faults": [f.to_dict(t0) for f in state.faults],
        "faults_stop_within_1s": None if not lat else sum(v is not None and v <= 1.0 for v in lat),
        "faults_max_latency_s": None if not lat or None in lat else round(max(lat), 3),
    }
    with open(out / "samples.csv", "w", newline="") as fh:
        if state.samples:
            w = csv.DictWriter(fh, fieldnames=list(state.samples[0]))
            w.writeheader()
            w.writerows(state.samples)
    (out / "soak.json").write_text(json.dumps(result, indent=2))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m clearway.bench.soak", description=__doc__.split("\n\n")[0])
    p.add_argument("video")
    p.add_argument("--preset", default="pi")
    p.add_argument("--minutes", type=float, required=True, help="wall time of the soak (the bound)")
    p.add_argument("--out", default="soak", help="folder for soak.json, samples.csv, the log and the MP4")
    p.add_argument("--faults", action="store_true", help="inject stalls, model errors and a full disk")
    p.add_argument("--fault-every", type=float, default=20.0, help="seconds between faults")
    p.add_argument("--stall-s", type=float, default=3.0)
    p.add_argument("--error-s", type=float, default=2.0)
    p.add_argument("--sample-s", type=float, default=10.0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--trace", action="store_true", help="follow Python allocations (tracemalloc)")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    res = run_soak(a.video, preset=a.preset, minutes=a.minutes, out_dir=a.out, faults=a.faults,
                   fault_every_s=a.fault_every, stall_s=a.stall_s, error_s=a.error_s, sample_s=a.sample_s,
                   overrides=a.set, progress=not a.quiet, trace=a.trace)
    print(json.dumps({k: res[k] for k in ("frames", "fps", "memory", "link", "faults_stop_within_1s",
                                          "faults_max_latency_s", "error")}, indent=2))
    if res["error"]:
        return 1
    if res["faults_on"] and (not res["faults"] or res["faults_stop_within_1s"] != len(res["faults"])):
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
