"""Write and read the synthetic scene folder (format documented in ``docs/synthetic.md``).

Layout of a scene folder::

    scene.json          format name/version, camera, GT rules, object table, the generating spec
    camera.yaml         OpenCV FileStorage calibration (K1 D1 K2 D2 R T R1 R2 P1 P2 Q, size, f, B)
    left/000000.png     left image, 8-bit BGR
    right/000000.png    right image
    depth/000000.png    uint16 camera depth Z in millimetres, 0 = none (sky, or >= 65.535 m)
    disparity/000000.png uint16 KITTI style: disparity_px * 256, 0 = none
    ids/000000.png      uint16 object id per pixel (ids in scene.json)
    nocc/000000.png     uint8 255 = visible in both views (not occluded), 0 = occluded / no GT
    frames.jsonl        {"frame", "timestamp", "nuisances", "facts"} per frame
    grids.jsonl         {"frame", "rows", "cols", "cells", "nearest_m", "range_m"} per frame
    boxes.jsonl         {"frame", "boxes": [{"object_id", "class_name", "xyxy", "distance_m", ...}]}
    navigation.jsonl    {"frame", "obstacle_visible", "safe", "direction", "grid", "scenario", "image"}
                        (the eval label format: four required keys plus its optional ones)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import InputError, OutputError
from ..types import ObstacleGrid
from .scene import GroundTruthRules, GTBox, NavigationLabel, ObjectInfo, Scene, SceneFrame, StereoCameraSpec

FORMAT = "clearway-synthetic"
VERSION = 1
_DIRS = {"left": "left", "right": "right", "depth_m": "depth", "disparity_px": "disparity",
         "object_id": "ids", "nocc": "nocc"}


def _name(i: int) -> str:
    return f"{i:06d}.png"


def encode_depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """Metres -> uint16 millimetres (rounded); NaN, <= 0 and >= 65.535 m become 0 (= none)."""
    mm = np.nan_to_num(depth_m * 1000.0, nan=0.0) + 0.5
    return np.where((mm >= 1) & (mm < 65535.5), mm, 0).astype(np.uint16)


def decode_depth_mm(png: np.ndarray) -> np.ndarray:
    z = png.astype(np.float32) / 1000.0
    z[png == 0] = np.nan
    return z


def encode_disparity_kitti(disp_px: np.ndarray) -> np.ndarray:
    """Pixels -> uint16 ``round(d * 256)`` (KITTI stereo format); values <= 0 or unknown become 0."""
    v = np.nan_to_num(disp_px * 256.0, nan=0.0) + 0.5
    return np.where((v >= 1) & (v < 65535.5), v, 0).astype(np.uint16)


def decode_disparity_kitti(png: np.ndarray) -> np.ndarray:
    return png.astype(np.float32) / 256.0


def write_calibration(path: Path, camera: StereoCameraSpec) -> None:
    """OpenCV FileStorage YAML of the rectified pair (identity rectification, no distortion).

    ``T = [-B, 0, 0]`` (a left-camera point X maps to the right camera as ``R X + T``);
    ``P2[0, 3] = -f * B`` as OpenCV's ``stereoRectify`` writes it.
    """
    f, cx, cy, b = camera.f, camera.cx, camera.cy, camera.baseline_m
    k = camera.K
    p1 = np.hstack([k, np.zeros((3, 1))])
    p2 = p1.copy()
    p2[0, 3] = -f * b
    q = np.array([[1, 0, 0, -cx], [0, 1, 0, -cy], [0, 0, 0, f], [0, 0, 1 / b, 0]], np.float64)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise OutputError(f"cannot write calibration {path}")
    try:
        fs.write("image_width", camera.width)
        fs.write("image_height", camera.height)
        for name, value in (("K1", k), ("D1", np.zeros((1, 5))), ("K2", k), ("D2", np.zeros((1, 5))),
                            ("R", np.eye(3)), ("T", np.array([[-b], [0.0], [0.0]])), ("R1", np.eye(3)),
                            ("R2", np.eye(3)), ("P1", p1), ("P2", p2), ("Q", q)):
            fs.write(name, np.asarray(value, np.float64))
        fs.write("focal_px", float(f))
        fs.write("baseline_m", float(b))
        fs.write("rectified", 1)
    finally:
        fs.release()


def _write_png(path: Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img):
        raise OutputError(f"cannot write {path}")


def _jsonl(path: Path, records: list[dict]) -> None:
    with path.open("w", encoding="utf-8") as fh:
        for r in records:
            fh.write(json.dumps(r, separators=(",", ":")) + "\n")


def write_scene(scene: Scene | str | Path, folder: str | Path | None = None) -> Path:
    """Write ``scene`` into ``folder`` (created; existing files of the same names are replaced).

    ``write_scene(folder)`` alone writes a short default scene there (1 s of ``street``, seed 0, with
    nuisances), handy for tests and a first ``clearway eval``.
    """
    if folder is None and isinstance(scene, (str, Path)):
        from .generator import generate_scene

        scene, folder = generate_scene("street", 0, nuisances=True, duration_s=1.0), scene
    if not isinstance(scene, Scene) or folder is None:
        raise InputError("write_scene(scene, folder): need a Scene and a folder")
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for d in _DIRS.values():
            (folder / d).mkdir(exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create scene folder {folder}: {exc}") from exc
    cam = scene.camera
    camera = {**{k: getattr(cam, k) for k in cam.__dataclass_fields__}, "focal_px": cam.f, "cx": cam.cx,
              "cy": cam.cy}
    meta = {
        "format": FORMAT, "version": VERSION, "name": scene.name, "seed": scene.seed,
        "n_frames": len(scene.frames), "fps": cam.fps, "camera": camera,
        "rules": {k: getattr(scene.rules, k) for k in scene.rules.__dataclass_fields__},
        "objects": [{"id": o.id, "kind": o.kind, "class_name": o.class_name} for o in scene.objects],
        "spec": scene.spec,
    }
    (folder / "scene.json").write_text(json.dumps(meta, indent=1, default=str), encoding="utf-8")
    write_calibration(folder / "camera.yaml", cam)
    frames, grids, boxes = [], [], []
    for fr in scene.frames:
        name = _name(fr.index)
        _write_png(folder / "left" / name, fr.left)
        _write_png(folder / "right" / name, fr.right)
        _write_png(folder / "depth" / name, encode_depth_mm(fr.depth_m))
        _write_png(folder / "disparity" / name, encode_disparity_kitti(fr.disparity_px))
        _write_png(folder / "ids" / name, fr.object_id.astype(np.uint16))
        _write_png(folder / "nocc" / name, fr.nocc.astype(np.uint8) * 255)
        frames.append({"frame": fr.index, "timestamp": round(fr.timestamp, 6), "nuisances": list(fr.nuisances),
                       "facts": fr.facts})
        grids.append({"frame": fr.index, **fr.grid.to_dict(), "range_m": scene.rules.range_m})
        boxes.append({"frame": fr.index, "boxes": [b.to_dict() for b in fr.boxes]})
    _jsonl(folder / "frames.jsonl", frames)
    _jsonl(folder / "grids.jsonl", grids)
    _jsonl(folder / "boxes.jsonl", boxes)
    _jsonl(folder / "navigation.jsonl", scene.labels)
    scene.folder = str(folder)
    return folder


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise InputError(f"scene file missing: {path}")
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}:{n}: not valid JSON ({exc.msg})") from None
        if not isinstance(rec, dict) or "frame" not in rec:
            raise InputError(f"{path}:{n}: expected an object with a 'frame' key")
        out.append(rec)
    return out


def _by_frame(path: Path, n: int) -> dict[int, dict]:
    recs = {int(r["frame"]): r for r in _read_jsonl(path)}
    missing = sorted(set(range(n)) - set(recs))
    if missing:
        raise InputError(f"{path}: no record for frame(s) {missing[:5]}{'...' if len(missing) > 5 else ''}")
    return recs


def read_scene(folder: str | Path) -> Scene:
    """Read a scene folder written by :func:`write_scene`; images and dense GT load lazily per frame."""
    folder = Path(folder)
    meta_path = folder / "scene.json"
    if not meta_path.is_file():
        raise InputError(f"not a synthetic scene folder (no scene.json): {folder}")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{meta_path}: not valid JSON ({exc.msg})") from None
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise InputError(f"{meta_path}: format {meta.get('format')!r} v{meta.get('version')!r}, "
                         f"expected {FORMAT!r} v{VERSION}")
    cam_d = {k: v for k, v in meta["camera"].items() if k in StereoCameraSpec.__dataclass_fields__}
    camera = StereoCameraSpec(**cam_d)
    rules = GroundTruthRules(**meta["rules"])
    objects = [ObjectInfo(int(o["id"]), o["kind"], o["class_name"]) for o in meta["objects"]]
    n = int(meta["n_frames"])
    frames_meta = _by_frame(folder / "frames.jsonl", n)
    grids = _by_frame(folder / "grids.jsonl", n)
    boxes = _by_frame(folder / "boxes.jsonl", n)
    nav = _by_frame(folder / "navigation.jsonl", n)

    def load(i: int, name: str) -> np.ndarray:
        path = folder / _DIRS[name] / _name(i)
        flag = cv2.IMREAD_COLOR if name in ("left", "right") else cv2.IMREAD_UNCHANGED
        img = cv2.imread(str(path), flag)
        if img is None:
            raise InputError(f"cannot read {path}")
        if name == "depth_m":
            return decode_depth_mm(img)
        if name == "disparity_px":
            return decode_disparity_kitti(img)
        if name == "nocc":
            return img > 0
        return img

    frames = []
    for i in range(n):
        try:
            grid = ObstacleGrid.from_dict(grids[i])
            gt_boxes = [GTBox.from_dict(b) for b in boxes[i]["boxes"]]
            label = NavigationLabel.from_dict(nav[i])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{folder}: bad labels for frame {i}: {exc}") from None
        fm = frames_meta[i]
        frames.append(SceneFrame(i, float(fm["timestamp"]), grid, gt_boxes, label, tuple(fm.get("nuisances", ())),
                                 fm.get("facts", {}), loader=load))
    return Scene(meta["name"], int(meta["seed"]), camera, rules, objects, frames, meta.get("spec", {}), str(folder))
