"""Scene descriptions for the synthetic stereo generator (pure data, no rendering).

World frame (metres): ``X`` right, ``Y`` **up**, ``Z`` forward (the direction the
camera drives). The ground is the plane ``Y = 0``; a :class:`DropOff` lowers it
to ``Y = -depth_m`` for ``Z >= z_m``. The camera frame is OpenCV's: ``x`` right,
``y`` down, ``z`` forward (optical axis). Object positions are world positions at
time ``t = 0`` plus ``velocity * t``; the camera starts at ``(x0, height_m, 0)``
and moves forward at ``speed_mps``.

Nuisance intervals are fractions of the clip (``0.155-0.26`` is frames 22-37 of
the 142-frame clip of seed 000 Fig. 4), so they scale with the clip length.
Everything is deterministic from ``SceneSpec.seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError

Vec2 = tuple[float, float]


@dataclass(frozen=True)
class StereoCameraSpec:
    """A rectified pinhole stereo pair moving forward (both cameras identical, left is the reference).

    Attributes:
        width, height: image size, pixels.
        hfov_deg: horizontal field of view; sets ``focal_px`` unless that is given.
        focal_px: focal length in pixels (``fx = fy``); ``None`` = from ``hfov_deg``.
        baseline_m: distance between the optical centres (right camera at ``+baseline_m`` along camera x).
        height_m: camera height above the ground plane.
        pitch_deg: downward tilt of the optical axis (0 = level).
        x_m: lateral position of the left camera in the world.
        fps: frame rate, frames per second.
        speed_mps: forward speed of the camera along world ``Z``.
    """

    width: int = 640
    height: int = 360
    hfov_deg: float = 80.0
    focal_px: float | None = None
    baseline_m: float = 0.12
    height_m: float = 1.3
    pitch_deg: float = 0.0
    x_m: float = 0.0
    fps: float = 12.0
    speed_mps: float = 1.0

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise InputError(f"camera size must be at least 16x16, got {self.width}x{self.height}")
        if not 1.0 < self.hfov_deg < 170.0:
            raise InputError(f"hfov_deg must be in (1, 170), got {self.hfov_deg}")
        if self.focal_px is not None and not self.focal_px > 0:
            raise InputError(f"focal_px must be positive, got {self.focal_px}")
        if not self.baseline_m > 0:
            raise InputError(f"baseline_m must be positive, got {self.baseline_m}")
        if not self.height_m > 0:
            raise InputError(f"camera height_m must be positive, got {self.height_m}")
        if not self.fps > 0:
            raise InputError(f"fps must be positive, got {self.fps}")

    @property
    def f(self) -> float:
        """Focal length in pixels."""
        if self.focal_px is not None:
            return float(self.focal_px)
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        """Principal point x: the image centre, ``(width - 1) / 2`` (pixel centres at integer coordinates)."""
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix of either camera."""
        return np.array([[self.f, 0, self.cx], [0, self.f, self.cy], [0, 0, 1]], dtype=np.float64)


@dataclass(frozen=True)
class Box:
    """An axis-aligned box standing on the ground (a bin, crate, bench, parked car)."""

    center: Vec2  # (x, z) of the footprint centre at t = 0
    size: tuple[float, float, float] = (0.6, 0.6, 1.0)  # width (x), depth (z), height (y)
    velocity: Vec2 = (0.0, 0.0)  # (vx, vz) m/s
    class_name: str = "box"
    color: tuple[float, float, float] | None = None  # BGR in [0, 1]; None = from the seed


@dataclass(frozen=True)
class Pole:
    """A vertical cylinder standing on the ground (pole, column, bollard, tree trunk)."""

    center: Vec2
    radius: float = 0.1
    height: float = 3.0
    velocity: Vec2 = (0.0, 0.0)
    class_name: str = "pole"
    color: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Person:
    """A person-like shape: a cylinder body plus a sphere head, total height ``height``."""

    center: Vec2
    height: float = 1.75
    radius: float = 0.22
    velocity: Vec2 = (0.0, 0.0)
    class_name: str = "person"
    color: tuple[float, float, float] | None = None


Obstacle = Box | Pole | Person


@dataclass(frozen=True)
class Wall:
    """A vertical wall in the plane ``X = x_m`` (corridor sides, building facades), from ``z0`` to ``z1``."""

    x_m: float
    height: float = 2.6
    z_range: Vec2 = (-1e3, 1e3)
    color: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class DropOff:
    """A descending step across the whole width: the ground is ``depth_m`` lower for ``Z >= z_m``."""

    z_m: float
    depth_m: float = 0.5


@dataclass(frozen=True)
class Interval:
    """A part of the clip as fractions ``[start, end)`` of its length."""

    start: float
    end: float

    def contains(self, frame: int, n_frames: int) -> bool:
        pos = frame / max(n_frames, 1)
        return self.start <= pos < self.end


@dataclass(frozen=True)
class Nuisances:
    """Optional image and scene nuisances (seed 000 Fig. 4: camera shake, distant object).

    Photometric nuisances (noise, blur, brightness, dropout) change the images only; ground
    truth is computed from the clean render. Shake and the distant object change the scene
    itself, so their ground truth follows them.

    Attributes:
        noise_sigma: Gaussian pixel noise, grey levels, independent per camera (every frame).
        shake: frames with camera shake: random rig rotation each frame plus motion blur.
        shake_deg: rotation amplitude of the shake (yaw, pitch, roll), degrees.
        shake_dy_px: during shake the right image is also offset vertically by up to this many pixels
            (the two sensors expose a few milliseconds apart, so a shaking rig is no longer rectified).
        blur: frames with motion blur only (kernel length ``blur_px``).
        blur_px: length of the motion-blur kernel, pixels.
        brightness: frames whose brightness is multiplied by ``brightness_gain``.
        brightness_gain: gain of those frames (< 1 darker, > 1 brighter).
        dropout_p: probability that a frame is washed out (glare: contrast ``dropout_contrast``),
            which makes perception miss what is there.
        dropout_contrast: contrast left in a washed-out frame.
        distant_object: frames in which a large box stays ahead at ``distant_factor * range_m``
            (beyond the range, so not an obstacle in GT, but near the edge of what stereo resolves).
        distant_factor: its distance as a multiple of the grid range.
    """

    noise_sigma: float = 0.0
    shake: Interval | None = None
    shake_deg: float = 1.5
    shake_dy_px: float = 3.0
    blur: Interval | None = None
    blur_px: int = 7
    brightness: Interval | None = None
    brightness_gain: float = 0.6
    dropout_p: float = 0.0
    dropout_contrast: float = 0.02
    distant_object: Interval | None = None
    distant_factor: float = 1.05

    def __post_init__(self) -> None:
        if self.noise_sigma < 0 or not 0 <= self.dropout_p <= 1:
            raise InputError("noise_sigma must be >= 0 and dropout_p in [0, 1]")


@dataclass(frozen=True)
class GroundTruthRules:
    """How ground truth is derived (see ``docs/synthetic.md``).

    Attributes:
        rows, cols: GT grid size.
        range_m: an obstacle pixel must be nearer than this (camera Z), metres.
        min_share: a cell is occupied when at least this share of its pixels are obstacle pixels.
        min_height_m: obstacle pixels must be at least this high above the local ground.
        min_visible_px: an object counts as visible (and gets a GT box) with at least this many pixels.
        safe_distance_m: the path ahead must be free for this distance to be "safe".
        path_half_width_m: half width of the corridor the camera carrier sweeps.
        side_offset_m: lateral offset of the left / right corridors used to choose a turn.
    """

    rows: int = 6
    cols: int = 8
    range_m: float = 5.0
    min_share: float = 0.1
    min_height_m: float = 0.05
    min_visible_px: int = 30
    safe_distance_m: float = 2.5
    path_half_width_m: float = 0.4
    side_offset_m: float = 1.0

    def __post_init__(self) -> None:
        if not (1 <= self.rows <= 64 and 1 <= self.cols <= 64):
            raise InputError(f"grid size must be 1..64 x 1..64, got {self.rows}x{self.cols}")
        if not self.range_m > 0:
            raise InputError(f"range_m must be positive, got {self.range_m}")


@dataclass(frozen=True)
class SceneSpec:
    """Everything needed to generate one clip, deterministically from ``seed``."""

    name: str = "custom"
    seed: int = 0
    duration_s: float = 4.0
    camera: StereoCameraSpec = field(default_factory=StereoCameraSpec)
    obstacles: tuple[Obstacle, ...] = ()
    walls: tuple[Wall, ...] = ()
    dropoff: DropOff | None = None
    nuisances: Nuisances = field(default_factory=Nuisances)
    rules: GroundTruthRules = field(default_factory=GroundTruthRules)
    texel_m: float = 0.01  # world size of one texel of the procedural texture

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise InputError(f"duration_s must be positive, got {self.duration_s}")

    @property
    def n_frames(self) -> int:
        return max(1, round(self.duration_s * self.camera.fps))

    def time_of(self, frame: int) -> float:
        """Timestamp of a frame, seconds."""
        return frame / self.camera.fps


# --------------------------------------------------------------------------- presets

SCENARIOS = ("corridor", "street", "dropoff")


def _demo_nuisances() -> Nuisances:
    """Seed 000 Fig. 4's two hard segments (frames 22-37 shake, 75-99 distant object) plus noise and dropout."""
    return Nuisances(
        noise_sigma=2.0,
        shake=Interval(22 / 142, 38 / 142),
        distant_object=Interval(75 / 142, 100 / 142),
        dropout_p=0.08,
        brightness=Interval(0.85, 0.95),
    )


def scenario(name: str, seed: int = 0, *, nuisances: bool | Nuisances = False, **changes: object) -> SceneSpec:
    """A named scene preset: ``"corridor"``, ``"street"`` or ``"dropoff"``.

    ``seed`` jitters object positions and speeds a little (and seeds textures and
    nuisances); ``nuisances=True`` switches on the seed 000 nuisance set;
    ``changes`` replace :class:`SceneSpec` fields (e.g. ``duration_s=2.0`` or
    ``camera=StereoCameraSpec(width=320, height=180)``).
    """
    rng = np.random.default_rng(seed)

    def j(scale: float) -> float:
        return float(rng.uniform(-scale, scale))

    if name == "corridor":
        spec = SceneSpec(
            name=name,
            camera=StereoCameraSpec(height_m=1.5, speed_mps=1.0),
            walls=(Wall(-1.6, 2.6), Wall(1.6, 2.6)),
            obstacles=(
                Box((0.15 + j(0.1), 6.5 + j(0.3)), (0.7, 0.5, 0.9), class_name="box"),
                Pole((-1.1 + j(0.05), 4.0 + j(0.3)), radius=0.18, height=2.6, class_name="column"),
                Person((-0.9 + j(0.1), 9.0 + j(0.5)), velocity=(0.0, -0.6 + j(0.1))),
            ),
        )
    elif name == "street":
        spec = SceneSpec(
            name=name,
            camera=StereoCameraSpec(height_m=1.4, speed_mps=1.0),
            walls=(Wall(-4.5, 6.0), Wall(4.5, 6.0)),
            obstacles=(
                Person((-2.6 + j(0.2), 7.0 + j(0.4)), velocity=(0.9 + j(0.1), 0.0)),
                Pole((1.4 + j(0.1), 3.5 + j(0.4)), radius=0.08, height=3.5, class_name="pole"),
                Pole((1.5 + j(0.1), 9.0 + j(0.4)), radius=0.08, height=3.5, class_name="pole"),
                Box((0.3 + j(0.15), 6.0 + j(0.3)), (0.6, 0.6, 1.1), class_name="box"),
                Box((-2.2 + j(0.2), 12.0 + j(0.5)), (0.9, 0.6, 1.2), class_name="box"),
            ),
        )
    elif name == "dropoff":
        spec = SceneSpec(
            name=name,
            camera=StereoCameraSpec(height_m=1.4, speed_mps=0.8, pitch_deg=10.0),
            dropoff=DropOff(z_m=4.5 + j(0.2), depth_m=0.6),
            obstacles=(
                Pole((-1.6 + j(0.1), 3.0 + j(0.3)), radius=0.1, height=1.0, class_name="bollard"),
                Box((1.8 + j(0.1), 2.5 + j(0.3)), (0.5, 0.5, 0.8), class_name="box"),
            ),
        )
    else:
        raise InputError(f"unknown scenario '{name}'; choose one of {', '.join(SCENARIOS)}")
    if nuisances is True:
        spec = replace(spec, nuisances=_demo_nuisances())
    elif isinstance(nuisances, Nuisances):
        spec = replace(spec, nuisances=nuisances)
    spec = replace(spec, seed=seed)
    return replace(spec, **changes) if changes else spec


# --------------------------------------------------------------------------- generated clips


@dataclass(frozen=True)
class ObjectInfo:
    """One entry of a scene's object table: id, kind (``sky``/``ground``/``wall``/``obstacle``), class name."""

    id: int
    kind: str
    class_name: str


@dataclass(frozen=True)
class GTBox:
    """A ground-truth box: tight pixel box ``x1, y1, x2, y2`` of the object's visible pixels, distances in metres."""

    object_id: int
    class_name: str
    xyxy: tuple[float, float, float, float]
    distance_m: float  # median camera depth of the visible pixels
    nearest_m: float  # minimum camera depth of the visible pixels
    visible_px: int
    in_range: bool  # at least min_visible_px of its pixels are obstacle pixels (nearer than the range)
    truncated: bool  # touches the image border

    def to_dict(self) -> dict:
        return {
            "object_id": self.object_id, "class_name": self.class_name,
            "xyxy": [round(v, 2) for v in self.xyxy], "distance_m": round(self.distance_m, 4),
            "nearest_m": round(self.nearest_m, 4), "visible_px": self.visible_px,
            "in_range": self.in_range, "truncated": self.truncated,
        }

    @classmethod
    def from_dict(cls, d: dict) -> GTBox:
        return cls(int(d["object_id"]), str(d["class_name"]), tuple(float(v) for v in d["xyxy"]),
                   float(d["distance_m"]), float(d["nearest_m"]), int(d["visible_px"]), bool(d["in_range"]),
                   bool(d["truncated"]))


DIRECTIONS = ("forward", "turn_left", "turn_right", "stop")


@dataclass(frozen=True)
class NavigationLabel:
    """Per-frame navigation ground truth, in the label format read by ``clearway eval``."""

    frame: int
    obstacle_visible: bool
    safe: bool
    direction: str  # one of DIRECTIONS

    def to_dict(self) -> dict:
        return {"frame": self.frame, "obstacle_visible": self.obstacle_visible, "safe": self.safe,
                "direction": self.direction}

    @classmethod
    def from_dict(cls, d: dict) -> NavigationLabel:
        if d.get("direction") not in DIRECTIONS:
            raise InputError(f"navigation label of frame {d.get('frame')}: direction {d.get('direction')!r} "
                             f"is not one of {', '.join(DIRECTIONS)}")
        return cls(int(d["frame"]), bool(d["obstacle_visible"]), bool(d["safe"]), str(d["direction"]))


_ARRAYS = ("left", "right", "depth_m", "disparity_px", "object_id", "nocc")


class SceneFrame:
    """One generated (or read-back) frame: images, dense GT and labels.

    It also reads like a stereo :class:`~clearway.types.Frame` (``image`` = left, ``right``, ``index``,
    ``timestamp``, ``width``, ``height``), so ``Pipeline.process(scene_frame)`` works; use
    :meth:`to_frame` for a validated ``Frame``.

    Dense arrays (``left``, ``right``: BGR uint8; ``depth_m``: float32 camera Z in metres, NaN = none/sky;
    ``disparity_px``: float32 ``f*B/Z`` of the left image, 0 = none; ``object_id``: uint16;
    ``nocc``: bool, visible in both views) are loaded lazily when the frame comes from a folder.
    """

    def __init__(self, index: int, timestamp: float, grid, boxes: list[GTBox], navigation: NavigationLabel,
                 nuisances: tuple[str, ...] = (), facts: dict | None = None, arrays: dict | None = None,
                 loader=None):
        self.index = index
        self.timestamp = timestamp
        self.grid = grid  # clearway.types.ObstacleGrid
        self.boxes = boxes
        self.navigation = navigation
        self.nuisances = tuple(nuisances)
        self.facts = dict(facts or {})
        self._arrays = dict(arrays or {})
        self._loader = loader

    def _get(self, name: str) -> np.ndarray:
        if name not in self._arrays:
            if self._loader is None:
                raise InputError(f"frame {self.index} has no '{name}' array")
            self._arrays[name] = self._loader(self.index, name)
        return self._arrays[name]

    left = property(lambda self: self._get("left"))
    image = property(lambda self: self._get("left"))  # so a SceneFrame also reads like a clearway Frame
    right = property(lambda self: self._get("right"))
    depth_m = property(lambda self: self._get("depth_m"))
    disparity_px = property(lambda self: self._get("disparity_px"))
    object_id = property(lambda self: self._get("object_id"))
    nocc = property(lambda self: self._get("nocc"))

    source = "synthetic"
    is_stereo = True

    @property
    def width(self) -> int:
        return int(self.left.shape[1])

    @property
    def height(self) -> int:
        return int(self.left.shape[0])

    def to_frame(self, source: str = "synthetic"):
        """The stereo :class:`~clearway.types.Frame` the pipeline consumes."""
        from ..types import Frame

        return Frame(self.left, index=self.index, timestamp=self.timestamp, right=self.right, source=source)

    def detections(self):
        """GT boxes as :class:`~clearway.types.Detections` (confidence 1, ``distance_m`` = median depth)."""
        from ..types import Detections

        names: dict[int, str] = {}
        ids = []
        for b in self.boxes:
            cid = next((k for k, v in names.items() if v == b.class_name), len(names))
            names[cid] = b.class_name
            ids.append(cid)
        if not self.boxes:
            return Detections.empty()
        return Detections(xyxy=[b.xyxy for b in self.boxes], confidence=np.ones(len(self.boxes)), class_id=ids,
                          names=names, distance_m=[b.distance_m for b in self.boxes],
                          data={"object_id": np.array([b.object_id for b in self.boxes])})


@dataclass
class Scene:
    """A generated clip with ground truth (what :func:`generate_scene` returns and ``read_scene`` reads back)."""

    name: str
    seed: int
    camera: StereoCameraSpec
    rules: GroundTruthRules
    objects: list[ObjectInfo]
    frames: list[SceneFrame]
    spec: dict = field(default_factory=dict)  # the SceneSpec as plain data (for the record)
    folder: str | None = None

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self):
        return iter(self.frames)

    def __getitem__(self, i: int) -> SceneFrame:
        return self.frames[i]

    @property
    def fps(self) -> float:
        return self.camera.fps

    @property
    def focal_px(self) -> float:
        return self.camera.f

    @property
    def baseline_m(self) -> float:
        return self.camera.baseline_m

    def stereo_frames(self):
        """Iterate :class:`~clearway.types.Frame` stereo pairs in order."""
        for fr in self.frames:
            yield fr.to_frame(self.folder or f"synthetic:{self.name}")

    def grids(self) -> list:
        return [fr.grid for fr in self.frames]

    def navigation(self) -> list[NavigationLabel]:
        return [fr.navigation for fr in self.frames]

    @property
    def labels(self) -> list[dict]:
        """Navigation labels in the eval label format, with the optional ``grid``, ``scenario`` and ``image``."""
        return [{**fr.navigation.to_dict(), "grid": fr.grid.occupancy.astype(int).tolist(), "scenario": self.name,
                 "image": f"left/{fr.index:06d}.png"} for fr in self.frames]
