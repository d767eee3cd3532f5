"""Ground-truth readers: the navigation label format and the dataset formats in ``../shared/data``.

Every reader raises :class:`~clearway.errors.InputError` naming the file (and the line, for
line-based formats) on malformed input, on empty datasets and on labels that reference missing
images. Units: disparity in pixels, depth in metres (``NaN`` = no ground truth), boxes in pixel
``x1, y1, x2, y2`` of the image they belong to.

Navigation labels (JSON lines, one object per frame)::

    {"frame": 0, "obstacle_visible": true, "safe": false, "direction": "turn_left"}

Required keys: ``frame`` (int >= 0, unique), ``obstacle_visible`` (bool), ``safe`` (bool: going on
is safe), ``direction`` (``forward`` | ``turn_left`` | ``turn_right`` | ``stop``). Optional:
``grid`` (rows x cols list of 0/1, the GT obstacle grid), ``scenario`` (str, groups frames for
per-scenario FSR/FUR), ``image`` (image path, relative to the label file). Blank lines and lines
starting with ``#`` are skipped.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..io.decode import IMAGE_SUFFIXES
from ..metrics.navigation import DIRECTIONS


def read_text(path: Path, what: str = "label file") -> str:
    """UTF-8 text of a label file; a binary or unreadable file is an :class:`InputError` naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 text {what} (byte {exc.start} is 0x{exc.object[exc.start]:02x}; "
                         "binary file?)") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror or exc}") from None

# --------------------------------------------------------------------------- navigation labels


@dataclass(frozen=True)
class NavLabel:
    """One frame of navigation ground truth (see the module docstring for the format)."""

    frame: int
    obstacle_visible: bool
    safe: bool
    direction: str
    grid: np.ndarray | None = field(default=None, compare=False)
    scenario: str | None = None
    image: Path | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"frame": self.frame, "obstacle_visible": self.obstacle_visible, "safe": self.safe,
                             "direction": self.direction}
        if self.grid is not None:
            d["grid"] = self.grid.astype(int).tolist()
        if self.scenario is not None:
            d["scenario"] = self.scenario
        if self.image is not None:
            d["image"] = str(self.image)
        return d


def _nav_label(obj: Any, where: str, base: Path, check_images: bool) -> NavLabel:
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object, got {type(obj).__name__}")
    missing = [k for k in ("frame", "obstacle_visible", "safe", "direction") if k not in obj]
    if missing:
        raise InputError(f"{where}: missing key(s) {', '.join(missing)}")
    unknown = set(obj) - {"frame", "obstacle_visible", "safe", "direction", "grid", "scenario", "image"}
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    frame = obj["frame"]
    if not isinstance(frame, int) or isinstance(frame, bool) or frame < 0:
        raise InputError(f"{where}: 'frame' must be an integer >= 0, got {frame!r}")
    for key in ("obstacle_visible", "safe"):
        if not isinstance(obj[key], bool):
            raise InputError(f"{where}: '{key}' must be true or false, got {obj[key]!r}")
    if obj["direction"] not in DIRECTIONS:
        raise InputError(f"{where}: 'direction' must be one of {', '.join(DIRECTIONS)}, got {obj['direction']!r}")
    grid = None
    if obj.get("grid") is not None:
        try:
            grid = np.asarray(obj["grid"])
            ok = grid.ndim == 2 and grid.size > 0 and np.isin(grid, (0, 1)).all()
        except (ValueError, TypeError):
            ok = False
        if not ok:
            raise InputError(f"{where}: 'grid' must be a rows x cols list of 0/1")
        grid = grid.astype(bool)
    scenario = obj.get("scenario")
    if scenario is not None and not isinstance(scenario, str):
        raise InputError(f"{where}: 'scenario' must be a string, got {scenario!r}")
    image = None
    if obj.get("image") is not None:
        image = base / str(obj["image"])
        if check_images and not image.is_file():
            raise InputError(f"{where}: image {obj['image']!r} does not exist ({image})")
    return NavLabel(frame, obj["obstacle_visible"], obj["safe"], obj["direction"], grid, scenario, image)


def read_navigation_labels(path: str | Path, check_images: bool = True) -> list[NavLabel]:
    """Read a navigation label file (JSON lines), sorted by frame.

    Errors name ``file:line``: malformed JSON, missing or wrong-typed keys, duplicate frames,
    grids of different shapes, images that do not exist; a file with no labels is an error.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"navigation label file not found: {path}")
    labels: list[NavLabel] = []
    seen: dict[int, int] = {}
    shape = None
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file of JSON lines (is it a video? pass labels, and the video "
                         "with --source)") from None
    for lineno, line in enumerate(lines, 1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        where = f"{path}:{lineno}"
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{where}: not valid JSON ({exc.msg} at column {exc.colno})") from None
        lab = _nav_label(obj, where, path.parent, check_images)
        if lab.frame in seen:
            raise InputError(f"{where}: frame {lab.frame} already labelled on line {seen[lab.frame]}")
        seen[lab.frame] = lineno
        if lab.grid is not None:
            if shape is not None and lab.grid.shape != shape:
                raise InputError(f"{where}: grid is {lab.grid.shape}, earlier grids are {shape}")
            shape = lab.grid.shape
        labels.append(lab)
    if not labels:
        raise InputError(f"{path}: no labels (the dataset is empty)")
    return sorted(labels, key=lambda lab: lab.frame)


def write_navigation_labels(path: str | Path, labels: Iterable[NavLabel]) -> Path:
    """Write labels in the JSON-lines format :func:`read_navigation_labels` reads."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="utf-8") as fh:
        for lab in labels:
            fh.write(json.dumps(lab.to_dict()) + "\n")
    return path


# --------------------------------------------------------------------------- images, disparity, depth


def read_image(path: str | Path, flags: int | None = None) -> np.ndarray:
    """Read an image with OpenCV (BGR by default); a missing or unreadable file is an InputError."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise InputError(f"image not found: {path}")
    from ..errors import SourceError
    from ..io.decode import decode_image

    try:
        img, _ = decode_image(path, flags=cv2.IMREAD_COLOR if flags is None else flags)
    except SourceError as exc:
        raise InputError(str(exc)) from None
    return img


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM file (Middlebury disparity) into ``H x W`` float32, top row first; ``inf`` -> ``NaN``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"PFM file not found: {path}")
    with path.open("rb") as fh:
        header = fh.readline().strip()
        if header not in (b"Pf", b"PF"):
            raise InputError(f"{path}: not a PFM file (header {header[:8]!r})")
        dims = fh.readline().split()
        scale_line = fh.readline().strip()
        try:
            w, h = int(dims[0]), int(dims[1])
            scale = float(scale_line)
        except (IndexError, ValueError):
            raise InputError(f"{path}: malformed PFM header") from None
        channels = 3 if header == b"PF" else 1
        dtype = "<f4" if scale < 0 else ">f4"
        data = np.frombuffer(fh.read(), dtype=dtype)
    if data.size != w * h * channels:
        raise InputError(f"{path}: expected {w * h * channels} samples, found {data.size}")
    arr = data.reshape(h, w, channels)[::-1, :, 0 if channels == 1 else slice(None)].astype(np.float32)
    arr[~np.isfinite(arr)] = np.nan
    return np.ascontiguousarray(arr)


def _read_unchanged(path: Path, what: str) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise InputError(f"{what} not found: {path}")
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.ndim != 2:
        raise InputError(f"{path}: not a single-channel {what} image")
    return arr


def read_disparity_png(path: str | Path, scale: float | None = None) -> np.ndarray:
    """Disparity PNG -> ``H x W`` float32 pixels, ``NaN`` where 0 (no GT).

    ``scale`` defaults by bit depth: 16-bit = KITTI/DrivingStereo (value / 256), 8-bit = Middlebury
    2003 (value / 4).
    """
    path = Path(path)
    raw = _read_unchanged(path, "disparity")
    if scale is None:
        scale = 256.0 if raw.dtype == np.uint16 else 4.0
    disp = raw.astype(np.float32) / np.float32(scale)
    disp[raw == 0] = np.nan
    return disp


def read_depth_png(path: str | Path, scale: float) -> np.ndarray:
    """16-bit depth PNG -> metres (value / scale; KITTI 256, TUM 5000), ``NaN`` where 0."""
    path = Path(path)
    raw = _read_unchanged(path, "depth")
    if raw.dtype != np.uint16:
        raise InputError(f"{path}: depth PNG must be 16-bit, got {raw.dtype}")
    depth = raw.astype(np.float32) / np.float32(scale)
    depth[raw == 0] = np.nan
    return depth


def read_nyu_depth(path: str | Path) -> np.ndarray:
    """NYU Depth V2 raw Kinect PGM -> metres: ``351.3 / (1092.5 - raw)``; raw 2047 -> ``NaN``.

    The 16-bit samples of the shared file are little-endian (contrary to the PGM convention).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"NYU depth file not found: {path}")
    data = path.read_bytes()
    m = re.match(rb"P5\s+(\d+)\s+(\d+)\s+(\d+)\s", data)
    if not m:
        raise InputError(f"{path}: not a binary PGM (P5) file")
    w, h, maxval = (int(g) for g in m.groups())
    if maxval < 256:
        raise InputError(f"{path}: expected 16-bit samples, maxval is {maxval}")
    body = np.frombuffer(data, dtype="<u2", count=w * h, offset=m.end())
    raw = body.reshape(h, w).astype(np.float32)
    with np.errstate(divide="ignore"):
        depth = np.float32(351.3) / (np.float32(1092.5) - raw)
    depth[(raw >= 2047) | (depth <= 0) | ~np.isfinite(depth)] = np.nan
    return depth


# --------------------------------------------------------------------------- calibration


@dataclass(frozen=True)
class StereoGeometry:
    """Rectified stereo geometry: ``Z = focal_px * baseline_m / (d + doffs)``."""

    focal_px: float
    baseline_m: float
    doffs: float = 0.0
    ndisp: int | None = None


def stereo_geometry(path: str | Path) -> StereoGeometry:
    """Rectified geometry of a calibration file, read by ``clearway.stereo.load_calibration`` (KITTI
    object ``P2``/``P3``; KITTI raw / DrivingStereo ``P_rect_*`` with the ``|T|`` baseline when the
    half-size file keeps the full-size ``P_rect[0,3]``; Middlebury ``calib.txt``; OpenCV YAML/JSON),
    plus Middlebury's ``ndisp`` when the file has one."""
    from ..stereo import load_calibration

    path = Path(path)
    if not path.is_file():
        raise InputError(f"calibration file not found: {path}")
    cal = load_calibration(path)
    m = re.search(r"^\s*ndisp\s*=\s*(\d+)", path.read_text(encoding="utf-8", errors="replace"), re.M)
    return StereoGeometry(cal.focal_px, cal.baseline_m, cal.doffs, int(m.group(1)) if m else None)


# --------------------------------------------------------------------------- detection labels


@dataclass(frozen=True)
class KittiObject:
    """One line of a KITTI ``label_2`` file (2-D box in pixels, 3-D box in metres, camera frame)."""

    type: str
    truncated: float
    occluded: int
    alpha: float
    xyxy: tuple[float, float, float, float]
    hwl: tuple[float, float, float]
    location: tuple[float, float, float]
    rotation_y: float

    @property
    def distance_m(self) -> float:
        """Forward distance ``z`` of the 3-D box's bottom centre, metres."""
        return self.location[2]


def read_kitti_labels(path: str | Path) -> list[KittiObject]:
    """Read a KITTI object label file (15 fields per line); errors name ``file:line``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"KITTI label file not found: {path}")
    out = []
    for lineno, line in enumerate(read_text(path).splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) not in (15, 16):
            raise InputError(f"{path}:{lineno}: expected 15 fields, got {len(parts)}")
        try:
            v = [float(p) for p in parts[1:15]]
        except ValueError:
            raise InputError(f"{path}:{lineno}: non-numeric field in {line.strip()[:60]!r}") from None
        if v[5] < v[3] or v[6] < v[4]:
            raise InputError(f"{path}:{lineno}: inverted box {v[3:7]}")
        out.append(KittiObject(parts[0], v[0], int(v[1]), v[2], (v[3], v[4], v[5], v[6]),
                               (v[7], v[8], v[9]), (v[10], v[11], v[12]), v[13]))
    return out


def read_class_names(path: str | Path) -> list[str]:
    """A class-name file, one name per line (line i = class id i)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"class-name file not found: {path}")
    names = [n.strip() for n in read_text(path, "class-name file").splitlines() if n.strip()]
    if not names:
        raise InputError(f"{path}: no class names")
    return names


def read_yolo_labels(path: str | Path, width: int, height: int, n_classes: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """YOLO label file (``class cx cy w h``, normalised) -> pixel ``xyxy`` (N, 4) float32 and class ids."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"YOLO label file not found: {path}")
    boxes, classes = [], []
    for lineno, line in enumerate(read_text(path).splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 5:
            raise InputError(f"{path}:{lineno}: expected 'class cx cy w h', got {len(parts)} fields")
        try:
            cls = int(parts[0])
            cx, cy, w, h = (float(p) for p in parts[1:])
        except ValueError:
            raise InputError(f"{path}:{lineno}: malformed values {line.strip()!r}") from None
        if cls < 0 or (n_classes is not None and cls >= n_classes):
            raise InputError(f"{path}:{lineno}: class id {cls} outside 0..{(n_classes or 1) - 1}")
        if not (0 <= cx <= 1 and 0 <= cy <= 1 and 0 < w <= 1 and 0 < h <= 1):
            raise InputError(f"{path}:{lineno}: box {cx, cy, w, h} is not normalised to [0, 1]")
        boxes.append([(cx - w / 2) * width, (cy - h / 2) * height, (cx + w / 2) * width, (cy + h / 2) * height])
        classes.append(cls)
    return np.array(boxes, np.float32).reshape(-1, 4), np.array(classes, np.int64)


@dataclass
class DetectionSample:
    """One labelled image: GT boxes (pixel xyxy), class names, and ``ignore`` (iscrowd / DontCare)."""

    image: Path
    width: int
    height: int
    xyxy: np.ndarray
    names: list[str]
    ignore: np.ndarray

    def __post_init__(self) -> None:
        self.xyxy = np.asarray(self.xyxy, np.float32).reshape(-1, 4)
        self.ignore = np.asarray(self.ignore, bool).reshape(-1)


def _image_size(path: Path) -> tuple[int, int]:
    img = read_image(path, flags=0)
    return int(img.shape[1]), int(img.shape[0])


def read_coco_dataset(json_path: str | Path, images_dir: str | Path | None = None) -> list[DetectionSample]:
    """COCO instances JSON (bbox = x, y, w, h pixels) -> samples; images must exist in ``images_dir``."""
    json_path = Path(json_path)
    if not json_path.is_file():
        raise InputError(f"COCO annotation file not found: {json_path}")
    try:
        data = json.loads(read_text(json_path, "COCO annotation file"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{json_path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    images_dir = Path(images_dir) if images_dir is not None else json_path.parent / "images"
    try:
        cats = {int(c["id"]): str(c["name"]) for c in data["categories"]}
        images = data["images"]
        anns = data["annotations"]
    except (KeyError, TypeError) as exc:
        raise InputError(f"{json_path}: not a COCO instances file (missing {exc})") from None
    if not images:
        raise InputError(f"{json_path}: no images (the dataset is empty)")
    by_image: dict[int, list[dict[str, Any]]] = {}
    for i, a in enumerate(anns):
        if a.get("image_id") is None or a.get("category_id") not in cats or len(a.get("bbox", ())) != 4:
            raise InputError(f"{json_path}: annotation #{i} (id {a.get('id')}) has a bad image_id/category_id/bbox")
        by_image.setdefault(int(a["image_id"]), []).append(a)
    ids = {int(im["id"]) for im in images}
    orphans = set(by_image) - ids
    if orphans:
        raise InputError(f"{json_path}: annotations reference unknown image id(s) {sorted(orphans)[:5]}")
    out = []
    for im in images:
        path = images_dir / im["file_name"]
        if not path.is_file():
            raise InputError(f"{json_path}: image id {im['id']} references missing file {path}")
        rows = by_image.get(int(im["id"]), [])
        xywh = np.array([a["bbox"] for a in rows], np.float32).reshape(-1, 4)
        xyxy = np.concatenate([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]], axis=1)
        out.append(DetectionSample(path, int(im["width"]), int(im["height"]), xyxy,
                                   [cats[int(a["category_id"])] for a in rows],
                                   [bool(a.get("iscrowd", 0)) for a in rows]))
    return out


def _images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def read_yolo_dataset(root: str | Path) -> list[DetectionSample]:
    """``root/images/*.jpg`` + ``root/labels/*.txt`` + ``root/classes.txt`` (YOLO format).

    A label file without its image is an error; an image without a label file has no objects.
    """
    root = Path(root)
    names = read_class_names(root / "classes.txt")
    images = {p.stem: p for p in _images_in(root / "images")} if (root / "images").is_dir() else {}
    labels_dir = root / "labels"
    if not labels_dir.is_dir():
        raise InputError(f"{root}: no labels/ folder")
    for lab in sorted(labels_dir.glob("*.txt")):
        if lab.stem not in images:
            raise InputError(f"{lab}: label file references missing image {root / 'images' / lab.stem}.*")
    if not images:
        raise InputError(f"{root}/images: no images (the dataset is empty)")
    out = []
    for stem, img in images.items():
        w, h = _image_size(img)
        lab = labels_dir / f"{stem}.txt"
        xyxy, cls = read_yolo_labels(lab, w, h, len(names)) if lab.is_file() else (np.zeros((0, 4)), [])
        out.append(DetectionSample(img, w, h, xyxy, [names[c] for c in cls], np.zeros(len(cls), bool)))
    return out


def read_kitti_dataset(root: str | Path) -> list[DetectionSample]:
    """``root/image_2/*.png`` + ``root/label_2/*.txt``; ``DontCare`` boxes become ignore regions."""
    root = Path(root)
    label_dir, image_dir = root / "label_2", root / "image_2"
    labels = sorted(label_dir.glob("*.txt")) if label_dir.is_dir() else []
    if not labels:
        raise InputError(f"{label_dir}: no KITTI label files (the dataset is empty)")
    out = []
    for lab in labels:
        img = image_dir / f"{lab.stem}.png"
        if not img.is_file():
            raise InputError(f"{lab}: label file references missing image {img}")
        objs = read_kitti_labels(lab)
        w, h = _image_size(img)
        out.append(DetectionSample(img, w, h, [o.xyxy for o in objs], [o.type for o in objs],
                                   [o.type == "DontCare" for o in objs]))
    return out


def read_detection_dataset(path: str | Path, fmt: str = "auto") -> tuple[str, list[DetectionSample]]:
    """Recognise and read a detection dataset: YOLO folder, COCO JSON file/folder or KITTI folder.

    ``fmt="auto"`` prefers a folder's YOLO labels (``labels/`` + ``classes.txt``, what ``ultralytics val``
    scores) over an ``instances*.json`` beside them; ``"coco"``, ``"yolo"`` or ``"kitti"`` force one.
    """
    path = Path(path)
    if fmt not in ("auto", "coco", "yolo", "kitti"):
        raise InputError(f"detection format must be auto, coco, yolo or kitti, got {fmt!r}")
    if path.is_file() and path.suffix == ".json" and fmt in ("auto", "coco"):
        return "coco", read_coco_dataset(path)
    if not path.is_dir():
        raise InputError(f"detection dataset not found: {path}")
    jsons = sorted(path.glob("instances*.json"))
    yolo = (path / "labels").is_dir() and (path / "classes.txt").is_file()
    if fmt == "yolo" or (fmt == "auto" and yolo):
        return "yolo", read_yolo_dataset(path)
    if jsons and fmt in ("auto", "coco"):
        return "coco", read_coco_dataset(jsons[0])
    if (path / "label_2").is_dir() and fmt in ("auto", "kitti"):
        return "kitti", read_kitti_dataset(path)
    if fmt == "auto" and (path / "labels").is_dir():
        return "yolo", read_yolo_dataset(path)
    what = "COCO (instances*.json), YOLO (labels/) or KITTI (label_2/)" if fmt == "auto" else fmt
    raise InputError(f"{path}: not a {what} dataset")


# --------------------------------------------------------------------------- depth and stereo samples


@dataclass
class DepthSample:
    """An image with metric depth GT (``gt()`` loads ``H x W`` metres, ``NaN`` = none).

    ``group``: ``outdoor`` (KITTI), ``indoor`` (TUM, NYU) or ``indoor-stereo`` (Middlebury 2014)."""

    name: str
    image: Path
    loader: Any
    registered: bool = True
    note: str = ""
    group: str = "other"

    def gt(self) -> np.ndarray:
        return self.loader()


@dataclass
class StereoSample:
    """A rectified pair with GT disparity (``gt()`` loads ``H x W`` pixels, ``NaN`` = none)."""

    name: str
    left: Path
    right: Path
    loader: Any
    geometry: StereoGeometry | None
    mask_loader: Any = None
    note: str = ""

    def gt(self) -> np.ndarray:
        return self.loader()

    def gt_mask(self) -> np.ndarray | None:
        """Non-occluded mask where the dataset gives one (Middlebury ``mask0nocc == 255``)."""
        return None if self.mask_loader is None else self.mask_loader()


def _mb_depth(disp_path: Path, geo: StereoGeometry, mask_path: Path | None = None) -> np.ndarray:
    """Middlebury GT disparity -> metres ``f*B/(d + doffs)``, NaN outside the non-occluded mask (if given)."""
    d = read_pfm(disp_path)
    z = geo.focal_px * geo.baseline_m / (d + geo.doffs)
    if mask_path is not None and mask_path.is_file():
        z[_read_unchanged(mask_path, "mask") != 255] = np.nan
    return z


def _iter_subsets(path: Path) -> Iterator[Path]:
    yield path
    if path.is_dir():
        for child in sorted(p for p in path.iterdir() if p.is_dir()):
            yield from _iter_subsets(child)


def read_depth_dataset(path: str | Path, lidar: str = "filtered") -> list[DepthSample]:
    """Depth GT samples found under ``path`` (any of the layouts of ``../shared/data``).

    KITTI (``image_2`` + ``depth_lidar/<id>_{raw,filtered}.png``, /256), TUM (``TUM_depth.png``,
    /5000), NYU raw (``NYU_depth.pgm``; unregistered, flagged), Middlebury 2014 scenes
    (``disp0GT.pfm`` + ``calib.txt`` -> metres).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"depth dataset not found: {path}")
    out: list[DepthSample] = []
    for d in _iter_subsets(path):
        if (d / "image_2").is_dir() and (d / "depth_lidar").is_dir():
            for gt in sorted((d / "depth_lidar").glob(f"*_{lidar}.png")):
                stem = gt.name[: -len(f"_{lidar}.png")]
                img = d / "image_2" / f"{stem}.png"
                if not img.is_file():
                    raise InputError(f"{gt}: depth GT references missing image {img}")
                out.append(DepthSample(f"{d.name}/{stem}", img, lambda g=gt: read_depth_png(g, 256.0),
                                       group="outdoor"))
        elif (d / "TUM_depth.png").is_file():
            out.append(DepthSample(f"{d.name}/TUM", d / "TUM_color.png",
                                   lambda g=d / "TUM_depth.png": read_depth_png(g, 5000.0), group="indoor"))
        elif (d / "NYU_depth.pgm").is_file():
            out.append(DepthSample(f"{d.name}/NYU", d / "NYU_color.ppm",
                                   lambda g=d / "NYU_depth.pgm": read_nyu_depth(g),
                                   registered=False, note="raw Kinect depth is not registered to the RGB image",
                                   group="indoor"))
        elif (d / "disp0GT.pfm").is_file() and (d / "calib.txt").is_file():
            geo = stereo_geometry(d / "calib.txt")
            out.append(DepthSample(f"{d.name}", d / "im0.png",
                                   lambda g=d / "disp0GT.pfm", c=geo, m=d / "mask0nocc.png": _mb_depth(g, c, m),
                                   note="non-occluded GT pixels", group="indoor-stereo"))
    for s in out:
        if not s.image.is_file():
            raise InputError(f"{s.name}: depth GT references missing image {s.image}")
    if not out:
        raise InputError(f"{path}: no depth ground truth found (the dataset is empty)")
    return out


def read_stereo_dataset(path: str | Path, lidar: str = "filtered") -> list[StereoSample]:
    """Stereo GT samples found under ``path``: Middlebury 2014 (PFM), Middlebury 2003 (PNG /4),
    KITTI object pair (``disp_lidar`` /256) and DrivingStereo (``*-disparity.png`` /256)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"stereo dataset not found: {path}")
    out: list[StereoSample] = []
    for d in _iter_subsets(path):
        if (d / "disp0GT.pfm").is_file():
            mask = d / "mask0nocc.png"
            out.append(StereoSample(d.name, d / "im0.png", d / "im1.png", lambda g=d / "disp0GT.pfm": read_pfm(g),
                                    stereo_geometry(d / "calib.txt"),
                                    (lambda m=mask: _read_unchanged(m, "mask") == 255) if mask.is_file() else None))
        elif (d / "disp2.png").is_file() and (d / "im2.png").is_file():
            out.append(StereoSample(d.name, d / "im2.png", d / "im6.png",
                                    lambda g=d / "disp2.png": read_disparity_png(g, 4.0), None,
                                    note="no metric calibration (disparity only)"))
        elif (d / "disp_lidar").is_dir() and (d / "image_3").is_dir():
            for gt in sorted((d / "disp_lidar").glob(f"*_{lidar}.png")):
                stem = gt.name[: -len(f"_{lidar}.png")]
                out.append(StereoSample(f"{d.name}/{stem}", d / "image_2" / f"{stem}.png",
                                        d / "image_3" / f"{stem}.png",
                                        lambda g=gt: read_disparity_png(g, 256.0),
                                        stereo_geometry(d / "calib" / f"{stem}.txt"),
                                        note="GT from one LiDAR scan (sparse)"))
        elif list(d.glob("*-disparity.png")):
            calibs = sorted(d.glob("calib*.txt"))
            geo = stereo_geometry(calibs[0]) if calibs else None
            for gt in sorted(d.glob("*-disparity.png")):
                stem = gt.name[: -len("-disparity.png")]
                out.append(StereoSample(stem, d / f"{stem}-left.jpg", d / f"{stem}-right.jpg",
                                        lambda g=gt: read_disparity_png(g, 256.0), geo,
                                        note="proxy calibration of another sequence (DATA.md)"))
    for s in out:
        for img in (s.left, s.right):
            if not img.is_file():
                raise InputError(f"{s.name}: stereo GT references missing image {img}")
    if not out:
        raise InputError(f"{path}: no stereo ground truth found (the dataset is empty)")
    return out
