"""Fixtures shared by every test folder. Plain helpers live in ``tests/support`` (imported normally).

``shared`` and ``assets`` are :func:`support.paths.shared_path` and :func:`support.paths.asset_path`:
a missing fixture file skips the test with the reason, or fails it under ``CI=true``.
"""

from __future__ import annotations

import pytest

from support.paths import asset_path, shared_path


@pytest.fixture
def shared():
    """The :func:`support.paths.shared_path` helper as a fixture."""
    return shared_path


@pytest.fixture
def assets():
    """The :func:`support.paths.asset_path` helper as a fixture."""
    return asset_path
