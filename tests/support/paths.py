"""Where the tests find things. Real fixtures come from ``CLEARWAY_FIXTURES`` (default ``../shared``).

A test that needs a fixture calls :func:`shared_path` (or :func:`asset_path` for the Ultralytics sample
images; the ``shared`` and ``assets`` fixtures of ``conftest.py`` hand out the same functions). When the
file is absent the test is skipped with the reason, except under ``CI=true`` where a missing fixture fails.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def fixtures_root() -> Path:
    return Path(os.environ.get("CLEARWAY_FIXTURES", REPO.parent / "shared")).resolve()


def assets_root() -> Path:
    """Sample images (bus.jpg, zidane.jpg) unpacked by ``make assets`` from the ultralytics wheel."""
    return Path(os.environ.get("CLEARWAY_ASSETS", REPO / ".cache" / "assets")).resolve()


def _missing(what: str, path: Path) -> None:
    msg = f"fixture {what} not found at {path}"
    if IN_CI:
        pytest.fail(f"{msg} (under CI=true a missing fixture is a failure)")
    pytest.skip(msg)


def shared_path(*parts: str) -> Path:
    """Path of a file or folder under the shared fixtures; skip (or fail in CI) when absent."""
    path = fixtures_root().joinpath(*parts)
    if not path.exists():
        _missing("/".join(parts), path)
    return path


def asset_path(name: str) -> Path:
    """Path of a sample image under :func:`assets_root`; skip (or fail in CI) when absent."""
    path = assets_root() / name
    if not path.exists():
        _missing(name, path)
    return path
