"""The installed environment is the one uv.lock describes, with one OpenCV and a working ByteTrack."""

from __future__ import annotations

import importlib.metadata as md
import os
import re
import sys

import numpy as np
import pytest

from support.paths import REPO

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CV2_DISTS = ("opencv-python", "opencv-python-headless", "opencv-contrib-python", "opencv-contrib-python-headless")


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _locked_versions() -> dict[str, set[str]]:
    """Package name → versions in uv.lock (several where Python versions resolve differently)."""
    lock = tomllib.loads((REPO / "uv.lock").read_text(encoding="utf-8"))
    out: dict[str, set[str]] = {}
    for pkg in lock["package"]:
        out.setdefault(_normal(pkg["name"]), set()).add(pkg.get("version", ""))
    return out


def _installed(dist: str) -> bool:
    try:
        md.version(dist)
    except md.PackageNotFoundError:
        return False
    return True


def test_exactly_one_opencv_distribution_provides_cv2():
    installed = [d for d in CV2_DISTS if _installed(d)]
    assert installed == ["opencv-contrib-python-headless"], installed
    import cv2

    assert hasattr(cv2, "ximgproc"), "the contrib build (WLS filter) must be the cv2 in use"


def test_lock_covers_every_extra_with_hashes():
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    locked = _locked_versions()
    requirements = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        requirements += [r for r in extra if not r.startswith("clearway[")]
    missing = []
    for req in requirements:
        name = _normal(re.split(r"[\s<>=!~;\[]", req, maxsplit=1)[0])
        if name not in locked and "python_version < '3.11'" not in req:
            missing.append(name)
    assert not missing, f"in pyproject.toml but not in uv.lock (run `make lock`): {missing}"
    text = (REPO / "uv.lock").read_text(encoding="utf-8")
    assert text.count("sha256:") > len(locked), "uv.lock must carry the artefact hashes"
    # the GUI opencv-python (wanted by ultralytics) is locked only behind a marker that never matches
    edges = re.findall(r'\{ name = "opencv-python"(?:, marker = "([^"]*)")? \}', text)
    assert edges and all(m == "sys_platform == 'never'" for m in edges), edges


@pytest.mark.skipif(os.environ.get("CLEARWAY_UNLOCKED") == "1", reason="make test-latest installs unlocked versions")
def test_installed_versions_are_the_locked_ones():
    locked = _locked_versions()
    drift = []
    for dist in md.distributions():
        name = _normal(dist.metadata["Name"])
        if name in locked and name != "clearway" and dist.version not in locked[name]:
            drift.append(f"{name} {dist.version} (lock: {sorted(locked[name])})")
    assert not drift, "installed versions differ from uv.lock (install with `make install-dev`): " + ", ".join(drift)


def test_bytetrack_from_the_track_extra_keeps_ids():
    pytest.importorskip("trackers")
    from clearway.tracking import Tracker
    from clearway.types import Detections

    tracker = Tracker(min_frames=1)
    ids = []
    for step in range(5):
        box = np.array([[100 + 4 * step, 80, 180 + 4 * step, 200]], np.float32)
        out = tracker.update(Detections(box, np.array([0.9], np.float32), np.array([0]), {0: "person"}))
        ids.append(int(out.track_id[0]))
    assert ids[-1] >= 0 and len(set(ids[1:])) == 1, ids
