"""Synthetic stereo scenes with exact ground truth, rendered by clearway's own ray caster.

    from clearway.synthetic import generate_scene, write_scene, read_scene
    scene = generate_scene("street", seed=1, nuisances=True, duration_s=3.0)
    write_scene(scene, "out/street")            # PNGs + JSONL labels + camera.yaml
    scene = read_scene("out/street")            # what `clearway eval` reads

Conventions, formats and ground-truth rules: ``docs/synthetic.md``.
"""

from __future__ import annotations

from .generator import generate_scene
from .io import read_scene, write_scene
from .scene import (
    SCENARIOS,
    Box,
    DropOff,
    GroundTruthRules,
    GTBox,
    Interval,
    NavigationLabel,
    Nuisances,
    Person,
    Pole,
    Scene,
    SceneFrame,
    SceneSpec,
    StereoCameraSpec,
    Wall,
    scenario,
)

__all__ = [
    "SCENARIOS",
    "Box",
    "DropOff",
    "GTBox",
    "GroundTruthRules",
    "Interval",
    "NavigationLabel",
    "Nuisances",
    "Person",
    "Pole",
    "Scene",
    "SceneFrame",
    "SceneSpec",
    "StereoCameraSpec",
    "Wall",
    "generate_scene",
    "read_scene",
    "scenario",
    "write_scene",
]
