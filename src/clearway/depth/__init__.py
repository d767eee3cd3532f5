"""Monocular depth, depth uncertainty, uncertainty-guided fusion and the forward-path decision (seed 003).

``load_depth_estimator(model, **options).estimate(image_bgr) -> DepthMap`` is the public entry;
the maths live in :mod:`.normalise`, :mod:`.uncertainty`, :mod:`.fusion` and :mod:`.forward_path`.
Heavy imports (OpenCV, runtimes, onnx) happen inside functions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .estimator import DepthEstimator, load_depth_estimator

__all__ = ["DepthEstimator", "load_depth_estimator"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import estimator

        return getattr(estimator, name)
    raise AttributeError(name)
