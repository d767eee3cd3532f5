"""Depth quality of a monocular model on the shared ground truth (KITTI, NYU, TUM, Middlebury 2014).

``python -m clearway.depth.quality [FIXTURES] [--model PATH]`` prints a Markdown table of
AbsRel / RMSE / delta1 / Spearman (median scaling) per frame and per indoor/outdoor group.
The model's metric output (``DepthMap.metric_m``) is scored when present, else
``1 / nearness`` as relative depth (Spearman is the same either way up to ties).

The readers below are minimal private readers of the fixture formats described in
``shared/data/DATA.md``; the evaluation package (``clearway.eval``) may replace them.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..metrics.depth import DepthMetrics, depth_metrics


@dataclass
class DepthSample:
    """One image with metric GT (metres, NaN/0 = none) and its scene group."""

    name: str
    group: str  # "indoor" | "outdoor"
    image_bgr: np.ndarray
    gt_m: np.ndarray
    note: str = ""


def _imread(path: Path, flags: int | None = None) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR if flags is None else flags)
    if img is None:
        raise InputError(f"cannot read {path}")
    return img


def kitti_samples(root: Path, kind: str = "filtered") -> Iterator[DepthSample]:
    """KITTI object frames with projected LiDAR depth (uint16 PNG, metres = value / 256)."""
    import cv2

    for img_path in sorted((root / "image_2").glob("*.png")):
        gt_path = root / "depth_lidar" / f"{img_path.stem}_{kind}.png"
        if gt_path.exists():
            gt = _imread(gt_path, cv2.IMREAD_UNCHANGED).astype(np.float32) / 256.0
            yield DepthSample(f"kitti/{img_path.stem}", "outdoor", _imread(img_path), gt, f"LiDAR {kind}")


def nyu_sample(root: Path) -> DepthSample:
    """The raw NYU frame: 16-bit little-endian Kinect counts, ``depth = 351.3 / (1092.5 - raw)``, 2047 = none."""
    import cv2

    raw = _imread(root / "NYU_depth.pgm", cv2.IMREAD_UNCHANGED)
    raw = raw.byteswap() if raw.max() > 2047 else raw  # PGM is big-endian; these samples are little-endian
    raw = raw.astype(np.float32)
    with np.errstate(divide="ignore"):
        depth = np.where((raw < 2047) & (raw < 1092.5), 351.3 / (1092.5 - raw), np.nan).astype(np.float32)
    return DepthSample("nyu/raw", "indoor", _imread(root / "NYU_color.ppm"), depth,
                       "unregistered Kinect depth (not aligned to RGB)")


def tum_sample(root: Path) -> DepthSample:
    """The TUM RGB-D frame: uint16, metres = value / 5000, 0 = invalid (registered)."""
    import cv2

    depth = _imread(root / "TUM_depth.png", cv2.IMREAD_UNCHANGED).astype(np.float32) / 5000.0
    return DepthSample("tum/desk", "indoor", _imread(root / "TUM_color.png"), depth)


def read_pfm(path: Path) -> np.ndarray:
    """A grayscale PFM as float32, top row first (PFM stores rows bottom-to-top; the scale's sign is the
    byte order). OpenCV's reader multiplies by ``1/|scale|``, which breaks Middlebury's ``-1/255`` files."""
    data = Path(path).read_bytes()
    head, dims, scale, body = data.split(b"\n", 3)
    if head.strip() != b"Pf":
        raise InputError(f"{path}: not a grayscale PFM (header {head[:2]!r})")
    w, h = (int(v) for v in dims.split())
    order = "<" if float(scale) < 0 else ">"
    a = np.frombuffer(body, order + "f4", count=w * h).reshape(h, w)
    return np.ascontiguousarray(a[::-1], dtype=np.float32)


def middlebury_samples(root: Path) -> Iterator[DepthSample]:
    """Middlebury 2014 (quarter size): ``Z_mm = baseline * f / (d + doffs)`` on non-occluded GT pixels."""
    import cv2

    for scene in sorted(p for p in root.iterdir() if (p / "calib.txt").exists()):
        text = (scene / "calib.txt").read_text()
        f = float(re.search(r"cam0\s*=\s*\[\s*([\d.]+)", text).group(1))  # type: ignore[union-attr]
        doffs = float(re.search(r"doffs\s*=\s*([\d.]+)", text).group(1))  # type: ignore[union-attr]
        base = float(re.search(r"baseline\s*=\s*([\d.]+)", text).group(1))  # type: ignore[union-attr]
        disp = read_pfm(scene / "disp0GT.pfm")
        mask = _imread(scene / "mask0nocc.png", cv2.IMREAD_GRAYSCALE) == 255
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.where(mask & np.isfinite(disp), base * f / (disp + doffs) / 1000.0, np.nan).astype(np.float32)
        yield DepthSample(f"middlebury/{scene.name}", "indoor-stereo", _imread(scene / "im0.png"), depth, "stereo GT")


def shared_samples(fixtures: Path) -> list[DepthSample]:
    """Every depth sample found under a ``shared/`` fixtures folder."""
    data = fixtures / "data"
    out: list[DepthSample] = []
    if (data / "depth" / "kitti_object").is_dir():
        out += kitti_samples(data / "depth" / "kitti_object")
    if (data / "depth" / "nyu_raw").is_dir():
        out.append(nyu_sample(data / "depth" / "nyu_raw"))
    if (data / "depth" / "tum_rgbd").is_dir():
        out.append(tum_sample(data / "depth" / "tum_rgbd"))
    if (data / "stereo" / "middlebury2014_Q").is_dir():
        out += middlebury_samples(data / "stereo" / "middlebury2014_Q")
    return out


def score(estimator: object, sample: DepthSample) -> DepthMetrics:
    """Run the estimator on the sample and score it against the GT (median scaling)."""
    d = estimator.estimate(sample.image_bgr)  # type: ignore[attr-defined]
    if d.metric_m is not None:
        return depth_metrics(d.metric_m, sample.gt_m, scaling="median")
    return depth_metrics(np.maximum(d.nearness, 1e-3), sample.gt_m, pred_kind="inverse", scaling="median")


def table(estimator: object, samples: list[DepthSample]) -> str:
    """Markdown table: one row per sample, then pixel-pooled-by-frame means per group."""
    rows = ["| sample | group | valid px | AbsRel | RMSE (m) | delta1 | Spearman | median scale |",
            "|---|---|---|---|---|---|---|---|"]
    groups: dict[str, list[DepthMetrics]] = {}
    for s in samples:
        m = score(estimator, s)
        groups.setdefault(s.group, []).append(m)
        rows.append(f"| {s.name} | {s.group} | {m.n} | {m.abs_rel:.3f} | {m.rmse:.2f} | {m.delta1:.3f} | "
                    f"{m.spearman:.3f} | {m.scale:.2f} |")
    for g, ms in groups.items():
        rows.append(f"| **{g} (mean of {len(ms)})** | {g} | {sum(m.n for m in ms)} | "
                    f"{np.mean([m.abs_rel for m in ms]):.3f} | {np.mean([m.rmse for m in ms]):.2f} | "
                    f"{np.mean([m.delta1 for m in ms]):.3f} | {np.nanmean([m.spearman for m in ms]):.3f} | |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    import argparse

    from .estimator import load_depth_estimator

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fixtures", nargs="?", default="../shared")
    ap.add_argument("--model", default=None, help="depth model (default: shared fast_depth_224.tflite)")
    ap.add_argument("--normalise", default="minmax", choices=["minmax", "percentile"])
    args = ap.parse_args(argv)
    fixtures = Path(args.fixtures)
    model = args.model or fixtures / "models" / "fast_depth_224.tflite"
    est = load_depth_estimator(model, threads=2, normalise=args.normalise)
    print(table(est, shared_samples(fixtures)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
