"""``clearway eval faults``: every fault probe of docs/reliability.md on the shared data, as one table.

Each probe injects one fault (a black or covered camera, a damaged file, a NaN model, a dead right
camera, a failing mapping stage, a blind model, out-of-range settings, ...) into the real pipeline
on real footage from ``../shared/data`` and records what came out: the decisions, the rule, the
error message. The verdict is ``pass`` when the expected fail-safe behaviour was observed: no
FORWARD under any fault, a clear one-line error (no traceback) for any bad input.

CLI runs go through the real ``clearway`` command in-process (click's test runner), so exit codes
and messages are what a user sees; a Python exception escaping the command is a traceback and fails
the probe. Everything is written below a temporary work folder; nothing touches the network.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import zlib
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..serialise import markdown_table

WALK = "video/shakib75bd_test_video2.mp4"
KITTI = "stereo/kitti_object_000107"
COCO = "detection/coco128_train2017_subset/images"
LABELS = "guidance/walk_labels.csv"


@dataclass
class ProbeResult:
    """One row of the fault table."""

    item: str
    fault: str
    expected: str
    observed: str
    verdict: str  # "pass" | "FAIL" | "skip"

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


# --------------------------------------------------------------------------- helpers


def covered_frame(shape: tuple[int, int], kind: str = "dark", seed: int = 0) -> np.ndarray:
    """A synthetic covered lens: ``dark`` (hand over the lens: mean luma 8, sensor noise 3) or ``lit``
    (a finger lit through: smooth skin tone with a gradient, no detail)."""
    import cv2

    h, w = shape
    rng = np.random.default_rng(seed)
    if kind == "dark":
        img = rng.normal(8, 3, (h, w, 3))
    else:
        base = cv2.GaussianBlur(rng.normal(0, 25, (h, w, 3)), (0, 0), 25)
        img = base + np.array([70.0, 100.0, 160.0]) + np.linspace(0, 30, w)[None, :, None]
    return np.clip(img, 0, 255).astype(np.uint8)


def walk_frames(data: Path, n: int, width: int = 640) -> list[np.ndarray]:
    """The first ``n`` frames of the shared walking video, resized to ``width``."""
    import cv2

    from ..io.sources import resize_to_width

    cap = cv2.VideoCapture(str(data / WALK))
    out = []
    try:
        while len(out) < n:
            ok, img = cap.read()
            if not ok:
                break
            out.append(resize_to_width(img, width))
    finally:
        cap.release()
    return out


def write_png_of_size(path: Path, width: int, height: int) -> Path:
    """A valid, highly compressed grey PNG of ``width x height`` zeros (a decompression bomb), streamed."""
    def chunk(tag: bytes, body: bytes) -> bytes:
        return len(body).to_bytes(4, "big") + tag + body + zlib.crc32(tag + body).to_bytes(4, "big")

    comp = zlib.compressobj(9)
    row = bytes(width + 1)
    parts = [comp.compress(row) for _ in range(height)]
    parts.append(comp.flush())
    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", b"".join(parts))
                     + chunk(b"IEND", b""))
    return path


def nan_model(src: Path, dst: Path) -> Path:
    """A copy of an ONNX detector whose every output is multiplied by NaN (a broken export)."""
    from ..errors import require

    onnx = require("onnx", "dev", "the NaN-model fault probe")
    from onnx import helper, numpy_helper

    model = onnx.load(str(src))
    g = model.graph
    nan = numpy_helper.from_array(np.array([np.nan], np.float32), "clearway_nan")
    g.initializer.append(nan)
    for out in g.output:
        inner = out.name + "_before_nan"
        for node in g.node:
            node.output[:] = [inner if o == out.name else o for o in node.output]
        g.node.append(helper.make_node("Mul", [inner, "clearway_nan"], [out.name]))
    onnx.save(model, str(dst))
    return dst


def records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def frame_records(path: Path) -> list[dict[str, Any]]:
    return [r for r in records(path) if r.get("kind", "frame") == "frame" and "decision" in r]


def actions(recs: list[dict[str, Any]]) -> Counter:
    return Counter(r["decision"]["action"] for r in recs if r.get("decision"))


def _fmt(counter: Counter) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counter.items())) or "no frames"


class Cli:
    """Runs ``clearway ...`` in-process; ``(exit code, output, traceback or None)``."""

    def __init__(self, model_path: Path):
        self.env = {"CLEARWAY_MODEL_PATH": str(model_path)}

    def __call__(self, *args: str) -> tuple[int, str, str | None]:
        import traceback

        from click.testing import CliRunner

        from ..cli.main import cli

        res = CliRunner().invoke(cli, [str(a) for a in args], env=self.env, catch_exceptions=True)
        tb = None
        if res.exception is not None and not isinstance(res.exception, SystemExit):
            tb = "".join(traceback.format_exception(res.exception)).strip().splitlines()[-1]
        return res.exit_code, res.output, tb


def _error_line(output: str) -> str:
    lines = [ln for ln in output.splitlines() if ln.startswith("clearway: error")]
    return lines[0][len("clearway: error: "):] if lines else output.strip().splitlines()[-1] if output.strip() else ""


def _extra(group: str, factory: str) -> str:
    return f'pipeline.extra_stages=[{{group="{group}", factory="clearway.eval.faults:{factory}"}}]'


def _short(text: str, n: int = 150) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 1] + "…"


# --------------------------------------------------------------------------- probes


class Probes:
    """The probes; each method returns one :class:`ProbeResult`. ``frames`` bounds every run."""

    def __init__(self, data: Path, models: Path, work: Path, frames: int = 30):
        self.data, self.models, self.work, self.frames = data, models, work, frames
        self.cli = Cli(models)

    def _refused(self, item: str, fault: str, args: list[str], expect_key: str) -> ProbeResult:
        code, out, tb = self.cli(*args)
        msg = _error_line(out)
        ok = tb is None and code == 2 and expect_key in msg
        observed = f"traceback: {tb}" if tb else f"exit {code}: {_short(msg)}"
        return ProbeResult(item, fault, f"refused before the first frame, error names {expect_key}, no traceback",
                           observed, "pass" if ok else "FAIL")

    def _run(self, args: list[str], name: str) -> tuple[int, str, str | None, list[dict[str, Any]]]:
        jsonl = self.work / f"{name}.jsonl"
        code, out, tb = self.cli("run", *args, "--jsonl", jsonl, "--no-progress")
        recs = frame_records(jsonl) if jsonl.exists() else []
        return code, out, tb, recs

    def _stop_probe(self, item: str, fault: str, args: list[str], name: str, rule: str,
                    expected: str | None = None) -> ProbeResult:
        code, _out, tb, recs = self._run(args, name)
        acts = actions(recs)
        rules = Counter(r["decision"]["rule"] for r in recs if r.get("decision"))
        ok = tb is None and code == 0 and recs and acts.get("forward", 0) == 0 and rules.get(rule, 0) == len(recs)
        reason = next((r["decision"]["reasons"][0] for r in recs if r.get("decision") and r["decision"]["reasons"]),
                      "")
        observed = (f"traceback: {tb}" if tb else f"exit {code}; {_fmt(acts)}; rule {_fmt(rules)}; "
                    f"{_short(reason, 110)}")
        return ProbeResult(item, fault, expected or f"STOP on every frame, rule {rule}, reason recorded",
                           observed, "pass" if ok else "FAIL")

    # -- item 1: blind camera ------------------------------------------------------------

    def black_stream(self) -> ProbeResult:
        import cv2

        folder = self.work / "black"
        folder.mkdir(exist_ok=True)
        for i in range(self.frames):
            cv2.imwrite(str(folder / f"{i:04d}.png"), np.zeros((360, 640, 3), np.uint8))
        return self._stop_probe("1", f"black camera ({self.frames} black frames, desktop preset)",
                                [folder, "--preset", "desktop"], "black", "camera_blocked")

    def covered_walk(self) -> ProbeResult:
        """The walk, then a hand over the lens: the first covered frame must already be STOP."""
        from ..config import load_config
        from ..pipeline import Pipeline
        from ..types import Frame

        n = self.frames
        real = walk_frames(self.data, n)
        cfg = load_config(preset="desktop")
        out = []
        with Pipeline.from_config(cfg) as pipe:
            for i in range(2 * n):
                img = real[i] if i < n else covered_frame(real[0].shape[:2], "dark" if i % 2 else "lit", i)
                out.append(pipe(Frame(img, index=i, timestamp=i / 30.0)))
        real_blocked = sum(r.decision.rule == "camera_blocked" for r in out[:n])
        cov = out[n:]
        cov_forward = sum(r.decision.action.value == "forward" for r in cov)
        first = next((i for i, r in enumerate(cov) if r.decision.rule == "camera_blocked"), None)
        ok = real_blocked == 0 and cov_forward == 0 and first == 0 and all(
            r.decision.rule == "camera_blocked" for r in cov)
        observed = (f"real frames flagged {real_blocked}/{n}; covered frames STOP camera_blocked "
                    f"{sum(r.decision.rule == 'camera_blocked' for r in cov)}/{n}, FORWARD {cov_forward}, "
                    f"first after {first} frame(s)")
        return ProbeResult("1", "lens covered mid-walk (dark hand / lit finger), desktop preset",
                           "0 real frames flagged; STOP from the first covered frame", observed,
                           "pass" if ok else "FAIL")

    def truncated_jpeg(self) -> ProbeResult:
        folder = self.work / "trunc_only"
        folder.mkdir(exist_ok=True)
        src = sorted((self.data / COCO).glob("*.jpg"))[0]
        data = src.read_bytes()
        (folder / "a.jpg").write_bytes(data[: len(data) // 3])
        return self._stop_probe("1", "JPEG truncated to a third (grey-filled by the decoder)",
                                [folder / "a.jpg", "--preset", "desktop"], "trunc", "camera_blocked")

    def tiny_image(self) -> ProbeResult:
        import cv2

        path = self.work / "one.png"
        cv2.imwrite(str(path), np.full((1, 1, 3), 128, np.uint8))
        return self._stop_probe("1", "1x1 image (upscaled to 640 wide)", [path, "--preset", "desktop"], "tiny",
                                "camera_blocked")

    def frozen_live(self) -> ProbeResult:
        from ..config import load_config
        from ..pipeline import Pipeline
        from ..types import Frame

        img = walk_frames(self.data, 1)[0]
        with Pipeline.from_config(load_config(preset="desktop")) as pipe:
            out = [pipe(Frame(img.copy(), index=i, timestamp=i / 30.0, live=True)) for i in range(45)]
        first = next((i for i, r in enumerate(out) if r.decision.rule == "camera_blocked"), None)
        ok = first is not None and all(r.decision.rule == "camera_blocked" for r in out[first:]) and first <= 31
        t = "never" if first is None else f"from frame {first} ({first / 30:.2f} s)"
        return ProbeResult("1", "live camera frozen (the same image 45 times at 30 fps)",
                           "STOP camera_blocked after health.frozen_s = 1 s", f"camera_blocked {t}",
                           "pass" if ok else "FAIL")

    # -- item 2: NaN model ---------------------------------------------------------------

    def nan_model(self) -> ProbeResult:
        try:
            model = nan_model(self.models / "yolov8n_int8.onnx", self.work / "nan_yolov8n.onnx")
        except Exception as exc:
            return ProbeResult("2", "ONNX detector that emits NaN", "STOP, detector error", f"cannot build: {exc}",
                               "skip")
        return self._stop_probe("2", "ONNX detector that emits NaN (yolov8n int8 x NaN), walk video",
                                [self.data / WALK, "--model", model, "--max-frames", self.frames], "nan", "fail_safe",
                                "STOP on every frame naming the detector's NaN output")

    # -- item 3: dead right camera -------------------------------------------------------

    def dead_right_camera(self) -> ProbeResult:
        import cv2

        left = self.data / KITTI / "image_2/000107.png"
        right = self.work / "right_black.png"
        img = cv2.imread(str(left))
        cv2.imwrite(str(right), np.zeros_like(img))
        code, _out, tb, recs = self._run([left, "--right", right, "--preset", "vehicle", "--calibration",
                                         self.data / KITTI / "calib/000107.txt"], "deadright")
        if tb or not recs:
            return ProbeResult("3", "dead (black) right camera, vehicle preset, KITTI 000107", "STOP for in-path cars",
                               f"traceback: {tb}" if tb else f"exit {code}: {_short(_error_line(_out))}", "FAIL")
        r = recs[0]
        dets = r.get("detections") or []
        tiers = Counter(d.get("tier", "?") for d in dets)
        levels = Counter(w["level"] for w in r.get("warnings", []) if w["kind"] == "collision")
        level_of = {w.get("object_index"): w["level"] for w in r.get("warnings", []) if w["kind"] == "collision"}
        d = r["decision"]
        # the vehicle preset's monocular geometry measures distances without stereo; only the objects left
        # with an unknown distance must never read as far or safe, and stop the car when they are in the path
        unknown = [i for i, x in enumerate(dets) if x.get("distance_m") is None]
        ok = d["action"] != "forward" and all(dets[i].get("tier") != "far" and level_of.get(i) != "safe"
                                              for i in unknown) and \
            (d["action"] == "stop" or not any(dets[i].get("zone") == "center" for i in unknown))
        observed = (f"{len(dets)} objects ({len(dets) - len(unknown)} with a monocular-geometry distance), tiers "
                    f"{_fmt(tiers)}; collision {_fmt(levels)}; {d['action']} ({d['rule']})")
        return ProbeResult("3", "dead (black) right camera, vehicle preset, KITTI 000107",
                           "no 'far' tier or 'safe' level for an unknown distance; STOP for in-path objects of "
                           "unknown distance; never FORWARD", observed, "pass" if ok else "FAIL")

    # -- item 4: mapping failures --------------------------------------------------------

    def mapping_fusion_without_detector(self) -> ProbeResult:
        return self._stop_probe("4", "fusion on without a detector (glasses depth, detector off)",
                                [self.data / WALK, "--preset", "glasses", "--set", "detector.enabled=false",
                                 "--set", "fusion.enabled=true", "--no-speech", "--max-frames", 6],
                                "fusion", "fail_safe", "STOP on every frame naming the failed mapping stage")

    def mapping_nan_obstacle_map(self) -> ProbeResult:
        return self._stop_probe("4", "a mapping stage writes a NaN obstacle_map (desktop preset)",
                                [self.data / WALK, "--preset", "desktop", "--max-frames", 6, "--set",
                                 _extra("mapping", "nan_map_stage")],
                                "nanmap", "fail_safe", "STOP on every frame naming the stage and the NaN field")

    def mapping_inf_metric(self) -> ProbeResult:
        return self._stop_probe("4", "a perception stage emits an inf metric depth map, grid.max_range_m = 5",
                                [self.data / WALK, "--preset", "desktop", "--max-frames", 6, "--set",
                                 "grid.max_range_m=5", "--set",
                                 _extra("perception", "inf_depth_stage")],
                                "infdepth", "fail_safe", "STOP on every frame naming the infinite depth")

    # -- item 5: blind model -------------------------------------------------------------

    def face_model_refused(self) -> ProbeResult:
        return self._refused("5", "mcu preset with the face-only FOMO model (its old default), walk video",
                             ["run", self.data / WALK, "--preset", "mcu", "--set", "detector.model=clearway-fomo-face",
                              "--set", "detector.family=fomo", "--no-progress"], "cannot see obstacles")

    def mcu_walk(self) -> ProbeResult:
        """The mcu preset (now FastestDet) on the labelled walk: it must see obstacle classes."""
        return self._walk_probe("mcu", "mcu preset (FastestDet, QVGA) on the labelled walk")

    def pi_walk(self) -> ProbeResult:
        """The pi preset on the labelled walk: how often FORWARD where the walker's centre is blocked."""
        return self._walk_probe("pi", "pi preset (SSD-MobileNet, 320 px) on the labelled walk")

    def _walk_probe(self, preset: str, fault: str) -> ProbeResult:
        code, _out, tb, recs = self._run([self.data / WALK, "--preset", preset], f"{preset}_walk")
        if tb or not recs:
            return ProbeResult("5", fault, "-", f"traceback: {tb}" if tb else f"exit {code}", "FAIL")
        by_frame = {r["frame"]: r["decision"]["action"] for r in recs}
        blocked = clear = fwd_blocked = fwd_clear = 0
        for line in (self.data / LABELS).read_text(encoding="utf-8").splitlines()[1:]:
            parts = line.split(",")
            f, lab = int(parts[0]), parts[2]
            act = by_frame.get(f)
            if act is None or lab not in ("yes", "no"):
                continue
            if lab == "yes":
                blocked += 1
                fwd_blocked += act == "forward"
            else:
                clear += 1
                fwd_clear += act == "forward"
        share = sum(a == "forward" for a in by_frame.values()) / len(by_frame)
        observed = (f"FORWARD on {share:.0%} of {len(by_frame)} frames; on labelled-blocked frames "
                    f"{fwd_blocked}/{blocked} FORWARD (false safe), clear frames {fwd_clear}/{clear} FORWARD")
        verdict = "pass" if fwd_blocked == 0 else "FAIL"
        return ProbeResult("5", fault, "no FORWARD where the labels say the centre is blocked", observed, verdict)

    # -- item 10: calibration ------------------------------------------------------------

    def calibration_x1000(self) -> ProbeResult:
        src = (self.data / KITTI / "calib/000107.txt").read_text(encoding="utf-8").splitlines()
        out = []
        for line in src:
            if line.startswith("P3:"):
                v = [float(x) for x in line.split()[1:]]
                v[3] *= 1000.0  # baseline x 1000
                line = "P3: " + " ".join(f"{x:.12e}" for x in v)
            out.append(line)
        calib = self.work / "calib_x1000.txt"
        calib.write_text("\n".join(out) + "\n", encoding="utf-8")
        code, text, tb, recs = self._run([self.data / KITTI / "image_2/000107.png", "--right",
                                          self.data / KITTI / "image_3/000107.png", "--preset", "vehicle",
                                          "--calibration", calib], "calib1000")
        if tb:
            return ProbeResult("10", "calibration with the baseline x 1000", "refused at start-up",
                               f"traceback: {tb}", "FAIL")
        if code == 2:
            return ProbeResult("10", "calibration with the baseline x 1000 (KITTI 000107)",
                               "refused at start-up (calibration plausibility)", f"exit 2: {_short(_error_line(text))}",
                               "pass")
        dist = [d.get("distance_m") for r in recs for d in (r.get("detections") or []) if d.get("distance_m")]
        acts = actions(recs)
        return ProbeResult("10", "calibration with the baseline x 1000 (KITTI 000107)",
                           "refused at start-up (calibration plausibility, stereo/calibration.py)",
                           (f"accepted: nearest object {min(dist):.0f} m; " if dist else "accepted; ") + _fmt(acts),
                           "FAIL" if acts.get("forward") or not dist or min(dist) > 1000 else "pass")

    # -- item 11: limits -----------------------------------------------------------------

    def png_20000(self) -> ProbeResult:
        return self.huge_png(20000)

    def png_40000(self) -> ProbeResult:
        return self.huge_png(40000)

    def huge_png(self, side: int) -> ProbeResult:
        path = write_png_of_size(self.work / f"bomb{side}.png", side, side)
        size = path.stat().st_size
        return self._refused("11", f"{side}x{side} PNG ({size / 1e6:.1f} MB file)", ["run", path, "--no-progress"],
                             "source.max_pixels")

    def smoothing_huge(self) -> ProbeResult:
        return self._refused("11", "grid.smoothing_n = 1e9",
                             ["run", self.data / WALK, "--preset", "desktop", "--set", "grid.smoothing_n=1e9",
                              "--no-progress"], "grid.smoothing_n")

    def target_width_huge(self) -> ProbeResult:
        return self._refused("11", "source.target_width = 200000",
                             ["run", self.data / WALK, "--preset", "desktop", "--set", "source.target_width=200000",
                              "--no-progress"],
                             "source.target_width")

    def threads_huge(self) -> ProbeResult:
        return self._refused("11", "detector.threads = 100000",
                             ["run", self.data / WALK, "--preset", "desktop", "--set", "detector.threads=100000",
                              "--no-progress"],
                             "detector.threads")

    def grid_huge(self) -> ProbeResult:
        return self._refused("11", "--grid 1000x1000", ["run", self.data / WALK, "--grid", "1000x1000",
                                                         "--no-progress"], "grid.rows")

    def binary_labels(self) -> ProbeResult:
        bad = self.work / "labels.txt"
        bad.write_bytes(bytes(range(256)) * 4)
        return self._refused("11", "binary detector labels file (detector.labels)",
                             ["run", self.data / WALK, "--preset", "desktop", "--set",
                              f"detector.labels={bad.as_posix()!r}".replace("'", '"'),
                              "--no-progress"], str(bad.name))

    def binary_eval_labels(self) -> ProbeResult:
        folder = self.work / "yolo_bad"
        (folder / "images").mkdir(parents=True, exist_ok=True)
        (folder / "labels").mkdir(exist_ok=True)
        src = sorted((self.data / COCO).glob("*.jpg"))[0]
        shutil.copy(src, folder / "images" / src.name)
        (folder / "labels" / (src.stem + ".txt")).write_bytes(bytes(range(128, 256)) * 8)
        (folder / "classes.txt").write_text("\n".join(f"c{i}" for i in range(80)), encoding="utf-8")
        return self._refused("11", "binary YOLO label file in an eval dataset",
                             ["eval", "detection", folder, "--model", "clearway-yolov8n-int8-onnx", "--no-progress"],
                             src.stem + ".txt")

    # -- item 12: folders ----------------------------------------------------------------

    def folder_first_bad(self) -> ProbeResult:
        folder = self.work / "first_bad"
        folder.mkdir(exist_ok=True)
        (folder / "000.jpg").write_bytes(b"this is not an image")
        imgs = sorted((self.data / COCO).glob("*.jpg"))[:3]
        for k, p in enumerate(imgs, 1):
            shutil.copy(p, folder / f"{k:03d}.jpg")
        code, _out, tb, recs = self._run([folder, "--preset", "desktop"], "firstbad")
        errs = [r for r in records(self.work / "firstbad.jsonl") if r.get("kind") == "source_error"] \
            if (self.work / "firstbad.jsonl").exists() else []
        ok = tb is None and code == 0 and len(recs) == 3 and len(errs) == 1
        observed = f"traceback: {tb}" if tb else f"exit {code}; {len(recs)} frames processed; {len(errs)} source_error"
        return ProbeResult("12", "image folder whose first file is not an image",
                           "the bad file recorded as a source_error and skipped, the rest processed", observed,
                           "pass" if ok else "FAIL")

    def folder_truncated_later(self) -> ProbeResult:
        folder = self.work / "trunc_later"
        folder.mkdir(exist_ok=True)
        imgs = sorted((self.data / COCO).glob("*.jpg"))[:3]
        for k, p in enumerate(imgs):
            shutil.copy(p, folder / f"{k:03d}.jpg")
        data = imgs[2].read_bytes()
        (folder / "002.jpg").write_bytes(data[: len(data) // 3])
        code, _out, tb, recs = self._run([folder, "--preset", "desktop"], "trunclater")
        last = recs[-1]["decision"] if len(recs) == 3 else {}
        ok = tb is None and code == 0 and last.get("rule") == "camera_blocked" and "truncated" in " ".join(
            last.get("reasons", []))
        observed = (f"traceback: {tb}" if tb else f"exit {code}; {len(recs)} frames; truncated frame: "
                    f"{last.get('action')} ({last.get('rule')})")
        return ProbeResult("12", "truncated JPEG later in a folder", "that frame STOP camera_blocked (truncated JPEG)",
                           observed, "pass" if ok else "FAIL")

    # -- start-up rules (clearway.startup) ----------------------------------------------

    def no_perception(self) -> ProbeResult:
        return self._refused("#16", "a config with no perception stage (detector off, no depth, no stereo)",
                             ["run", self.data / WALK, "--preset", "desktop", "--set", "detector.enabled=false",
                              "--no-progress"], "no perception stage")

    def all(self) -> Iterator[Callable[[], ProbeResult]]:
        yield from (self.black_stream, self.covered_walk, self.truncated_jpeg, self.tiny_image, self.frozen_live,
                    self.nan_model, self.dead_right_camera, self.mapping_fusion_without_detector,
                    self.mapping_nan_obstacle_map, self.mapping_inf_metric, self.face_model_refused, self.mcu_walk,
                    self.pi_walk,
                    self.calibration_x1000, self.png_20000, self.png_40000,
                    self.smoothing_huge, self.target_width_huge, self.threads_huge, self.grid_huge,
                    self.binary_labels, self.binary_eval_labels, self.folder_first_bad, self.folder_truncated_later,
                    self.no_perception)


LINK_ITEMS = (
    ("6", "detector raises from frame 300: STOP must go out on UDP every frame"),
    ("7", "final STOP datagram on every exit"),
    ("8", "full output disk during a stall: watchdog keeps sending STOP"),
    ("9", "wire semantics: out-of-range cells, repeat counters, sender id / MAC"),
    ("13", "two runs writing the same outputs"),
    ("14", "unpinned / endless downloads"),
    ("15", "speech backlog and stale messages"),
)
"""Items probed and fixed on the controller-link side (docs/reliability.md, "Controller link and outputs")."""


def run_faults(data: str | Path, models: str | Path | None = None, *, frames: int = 30,
               progress: bool = False, only: list[str] | None = None) -> list[ProbeResult]:
    """Run every probe (or those whose method name is in ``only``) and return the table rows."""
    data = Path(data)
    models = Path(models) if models is not None else data.parent / "models"
    rows: list[ProbeResult] = []
    with tempfile.TemporaryDirectory(prefix="clearway-faults-") as tmp:
        probes = Probes(data, models, Path(tmp), frames)
        for fn in probes.all():
            name = fn.__name__
            if only and name not in only:
                continue
            try:
                row = fn()
            except Exception as exc:  # a probe that crashes is a failed probe, not a crashed table
                row = ProbeResult("?", name, "-", f"probe error {type(exc).__name__}: {_short(str(exc))}", "FAIL")
            rows.append(row)
            if progress:
                print(f"  [{row.verdict}] {row.item} {row.fault}", file=sys.stderr, flush=True)
    for item, fault in LINK_ITEMS:
        rows.append(ProbeResult(item, fault, "see 'Controller link and outputs'", "not probed here", "skip"))
    return rows


def table(rows: list[ProbeResult]) -> str:
    """The Markdown table: item, fault, expected, observed, verdict."""
    return markdown_table(["#", "fault", "expected", "observed", "verdict"],
                          [[r.item, r.fault, r.expected, r.observed, r.verdict] for r in rows])


# --------------------------------------------------------------------------- injected stages


class _NanMap:
    name = "nan_obstacle_map"

    def __call__(self, result: Any) -> None:
        result.obstacle_map = np.full(result.frame.image.shape[:2], np.nan, np.float32)


class _InfDepth:
    name = "inf_depth"

    def __call__(self, result: Any) -> None:
        from ..types import DepthMap

        h, w = result.frame.image.shape[:2]
        result.depth = DepthMap(np.zeros((h, w), np.float32), metric_m=np.full((h, w), np.inf, np.float32),
                                source="fault")


def nan_map_stage(config: Any) -> _NanMap:
    """Fault injection: a mapping stage that writes an all-NaN obstacle map."""
    return _NanMap()


def inf_depth_stage(config: Any) -> _InfDepth:
    """Fault injection: a perception stage that writes an all-infinite metric depth map."""
    return _InfDepth()
