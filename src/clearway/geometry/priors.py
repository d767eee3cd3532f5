"""Class-size priors and the size-prior distance ``Z = f * H_obj / h_px``.

Heights (metres, mean and standard deviation of the upright object's image-vertical extent):

=============  ======  =====  =========================================================================
class          mean    sigma  source
=============  ======  =====  =========================================================================
person         1.70    0.10   adult stature, NCD-RisC, eLife 2016 (world means 1.49-1.83 m by sex/country)
pedestrian     1.70    0.10   same as person
cyclist        1.74    0.10   rider on a bicycle, KITTI class mean (Mousavian et al., CVPR 2017, Table 1)
car            1.52    0.10   KITTI class mean 1.53 m (Mousavian et al. 2017); EU passenger cars 1.45-1.6 m
van            2.00    0.25   panel vans 1.9-2.5 m (manufacturers' data)
truck          3.20    0.60   KITTI truck mean 3.25 m; EU limit 4.0 m
bus            3.20    0.30   city buses 3.0-3.4 m (UNECE R107 limit 4.0 m)
motorcycle     1.20    0.15   machine alone, manufacturers' data
bicycle        1.05    0.10   adult bicycle with handlebars, ISO 4210 frame sizes
dog            0.55    0.20   shoulder height of common breeds (FCI standards)
=============  ======  =====  =========================================================================

Classes not listed have no prior (their size-prior distance is unknown).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .camera import CameraModel

HEIGHT_PRIORS: dict[str, tuple[float, float]] = {
    "person": (1.70, 0.10),
    "pedestrian": (1.70, 0.10),
    "cyclist": (1.74, 0.10),
    "car": (1.52, 0.10),
    "van": (2.00, 0.25),
    "truck": (3.20, 0.60),
    "bus": (3.20, 0.30),
    "motorcycle": (1.20, 0.15),
    "bicycle": (1.05, 0.10),
    "dog": (0.55, 0.20),
}
"""class name -> (height m, sigma m); see the module docstring for sources."""


def priors_for(names: Sequence[str], overrides: Mapping[str, tuple[float, float]] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """``(height_m, sigma_m)`` arrays for class names (case-insensitive); NaN for classes without a prior."""
    table = dict(HEIGHT_PRIORS)
    if overrides:
        table.update({k.lower(): (float(v[0]), float(v[1])) for k, v in overrides.items()})
    h = np.full(len(names), np.nan)
    s = np.full(len(names), np.nan)
    for i, name in enumerate(names):
        prior = table.get(str(name).lower())
        if prior is not None:
            h[i], s[i] = prior
    return h, s


def size_distance(camera: CameraModel, box_height_px: np.ndarray, object_height_m: np.ndarray,
                  object_sigma_m: np.ndarray, row_sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Z, sigma_Z)`` metres from the pinhole relation ``Z = fy * H_obj / h_px``.

    The sigma combines the prior's relative spread and the box-height error (two edges,
    ``sqrt(2) * row_sigma_px``): ``sigma_Z = Z * sqrt((s_H / H)^2 + (sqrt(2) s_px / h)^2)``.
    NaN where the prior is unknown or the box has no height.
    """
    h = np.asarray(box_height_px, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(h > 0.5, camera.fy * object_height_m / h, np.nan)
        rel = np.sqrt((object_sigma_m / object_height_m) ** 2 + (np.sqrt(2.0) * row_sigma_px / h) ** 2)
    z = np.where(np.isfinite(z) & (z > 0), z, np.nan)
    return z, np.where(np.isfinite(z), z * rel, np.nan)
