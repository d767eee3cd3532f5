"""ROS 2 message definitions (``ros2msg``) of every topic the bridges publish, and the topic table.

The definitions are the upstream ones (ROS 2 Humble: ``std_msgs``, ``builtin_interfaces``,
``geometry_msgs``, ``sensor_msgs``, ``nav_msgs``, ``vision_msgs`` 4.x and ``foxglove_msgs``) with
comments removed and every nested type written ``package/Type``. :func:`msgdef` concatenates a
type with its dependencies the way rosbag2 stores them in MCAP (``====...`` + ``MSG: pkg/Type``),
so any ROS 2 decoder (``mcap-ros2-support``, ``rosbags``, Foxglove, ``ros2 bag``) can read the data
without the packages installed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/String": "string data",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance",
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "nav_msgs/MapMetaData": (
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n"
        "geometry_msgs/Pose origin"
    ),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data",
    "vision_msgs/Point2D": "float64 x\nfloat64 y",
    "vision_msgs/Pose2D": "vision_msgs/Point2D position\nfloat64 theta",
    "vision_msgs/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y",
    "vision_msgs/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size",
    "vision_msgs/ObjectHypothesis": "string class_id\nfloat64 score",
    "vision_msgs/ObjectHypothesisWithPose": (
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose"
    ),
    "vision_msgs/Detection2D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox2D bbox\nstring id"
    ),
    "vision_msgs/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections",
    "vision_msgs/Detection3D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox3D bbox\nstring id"
    ),
    "vision_msgs/Detection3DArray": "std_msgs/Header header\nvision_msgs/Detection3D[] detections",
    "foxglove_msgs/Point2": "float64 x\nfloat64 y",
    "foxglove_msgs/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a",
    "foxglove_msgs/CircleAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\nfloat64 thickness\n"
        "foxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color"
    ),
    "foxglove_msgs/PointsAnnotation": (
        "uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\nuint8 LINE_LIST=4\n"
        "builtin_interfaces/Time timestamp\nuint8 type\nfoxglove_msgs/Point2[] points\n"
        "foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\nfoxglove_msgs/Color fill_color\n"
        "float64 thickness"
    ),
    "foxglove_msgs/TextAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\nfloat64 font_size\n"
        "foxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color"
    ),
    "foxglove_msgs/ImageAnnotations": (
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n"
        "foxglove_msgs/TextAnnotation[] texts"
    ),
}

_SEPARATOR = "=" * 80
_TYPE_RE = re.compile(r"^([A-Za-z_][\w]*/[A-Za-z_]\w*)(\[\d*\])?\s")


def _short(name: str) -> str:
    """``"sensor_msgs/msg/CompressedImage"`` -> ``"sensor_msgs/CompressedImage"``."""
    pkg, _, rest = name.partition("/")
    return f"{pkg}/{rest.split('/')[-1]}"


def _deps(short: str) -> list[str]:
    return [m.group(1) for line in DEFINITIONS[short].splitlines() if (m := _TYPE_RE.match(line))]


@cache
def msgdef(datatype: str) -> str:
    """The full ``ros2msg`` definition of ``datatype`` (``pkg/msg/Type``) with its dependencies."""
    root = _short(datatype)
    if root not in DEFINITIONS:
        raise KeyError(f"no ROS 2 definition for {datatype}")
    order: list[str] = []

    def visit(name: str) -> None:
        for dep in _deps(name):
            if dep not in order and dep != root:
                order.append(dep)
                visit(dep)

    visit(root)
    parts = [DEFINITIONS[root]]
    for dep in order:
        parts += [_SEPARATOR, f"MSG: {dep}", DEFINITIONS[dep]]
    return "\n".join(parts) + "\n"


def split_msgdef(datatype: str, text: str) -> dict[str, str]:
    """The inverse of :func:`msgdef`: ``{pkg/msg/Type: its own ros2msg text}`` for ``datatype`` and every
    ``MSG:`` section of ``text`` (a schema as written to an MCAP file)."""
    parts = text.split(_SEPARATOR + "\n")
    out = {datatype: parts[0]}
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        if not head.startswith("MSG: "):
            raise ValueError(f"{datatype}: a schema section starts with {head!r}, not 'MSG: pkg/Type'")
        pkg, name = head[5:].strip().split("/")
        out[f"{pkg}/msg/{name}"] = body
    return out


_INFINITE = "{sec: 2147483647, nsec: 4294967295}"


def offered_qos_profiles(reliable: bool, depth: int = 5) -> str:
    """The ``offered_qos_profiles`` channel metadata of the MCAP ``ros2`` profile (rosbag2's YAML).

    Keep-last ``depth``, volatile, reliable (1) or best effort (2), no deadline / lifespan / lease: what
    the rclpy node offers, so ``ros2 bag play`` republishes with the same QoS.
    """
    return (f"- history: 1\n  depth: {depth}\n  reliability: {1 if reliable else 2}\n  durability: 2\n"
            f"  deadline: {_INFINITE}\n  lifespan: {_INFINITE}\n  liveliness: 1\n"
            f"  liveliness_lease_duration: {_INFINITE}\n  avoid_ros_namespace_conventions: false\n")


@dataclass(frozen=True)
class Topic:
    """One published topic: its name under the prefix, ROS 2 type and what it carries."""

    key: str
    suffix: str
    datatype: str
    description: str

    def name(self, prefix: str) -> str:
        return prefix.rstrip("/") + "/" + self.suffix

    @property
    def reliable(self) -> bool:
        """Best effort for the camera image (the newest frame matters), reliable for the rest."""
        return self.key != "image"


TOPICS: tuple[Topic, ...] = (
    Topic("image", "image/compressed", "sensor_msgs/msg/CompressedImage", "the camera frame, JPEG"),
    Topic("detections", "detections", "vision_msgs/msg/Detection2DArray",
          "boxes (pixels) with class, score and the metric position in the optical frame"),
    Topic("detections_3d", "detections_3d", "vision_msgs/msg/Detection3DArray",
          "the detections whose metric position is known, as 3-D boxes in the optical frame"),
    Topic("annotations", "image/annotations", "foxglove_msgs/msg/ImageAnnotations",
          "boxes and labels for Foxglove's Image panel"),
    Topic("grid", "grid", "nav_msgs/msg/OccupancyGrid", "the smoothed obstacle grid"),
    Topic("decision", "decision", "std_msgs/msg/String", "the decision and warnings as one JSON object"),
)
TOPIC_BY_KEY = {t.key: t for t in TOPICS}
