"""Monocular metric geometry (docs/geometry.md): camera model, horizon, ground-contact and size-prior distances,
their combination with stereo / depth-model distances, per-object 3D position with sigma, the metric ego
corridor and time to collision from scale change. Conventions in :mod:`clearway.geometry.camera`.

Modules: ``camera`` (model, config), ``horizon`` (vanishing point / object cues, smoothing), ``ground``
(contact-row distance), ``priors`` (class sizes), ``combine`` (inverse variance), ``position`` (per-object
X/Y/Z + sigma, footprint), ``corridor`` (in path), ``ttc`` (scale change), ``stage`` (pipeline stage);
its micro-benchmark is :mod:`clearway.bench.micro.geometry`.
"""

from .camera import CameraModel, camera_from_config
from .combine import combine
from .corridor import EgoCorridor
from .ground import ground_distance, ground_distance_sigma
from .horizon import HorizonCue, HorizonEstimator, horizon_from_lines, horizon_from_objects
from .position import ObjectGeometry, object_geometry
from .priors import HEIGHT_PRIORS, size_distance
from .ttc import ScaleTTC, ttc_two_frames

__all__ = [
    "HEIGHT_PRIORS", "CameraModel", "EgoCorridor", "HorizonCue", "HorizonEstimator", "ObjectGeometry", "ScaleTTC",
    "camera_from_config", "combine", "ground_distance", "ground_distance_sigma", "horizon_from_lines",
    "horizon_from_objects", "object_geometry", "size_distance", "ttc_two_frames",
]
