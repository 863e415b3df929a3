"""Signed distance field of building occupancy, with the ground plane excluded.

The distance is measured between cell centres and shifted by half a cell, so that the
zero level sits on the faces between solid and fluid cells: a fluid cell next to a wall
gets +dx/2, a solid cell next to fluid gets -dx/2. Only buildings count as obstacles;
the floor is not one (the surrogate's input, as the paper specifies).
"""

from __future__ import annotations

import os
from typing import Literal

import numpy as np
from scipy import ndimage

from windplan.geometry.errors import check_positive

Method = Literal["edt", "scipy"]


def _distance_to_false(mask: np.ndarray, dx: float, method: Method) -> np.ndarray:
    """Euclidean distance [m] from each True cell centre to the nearest False cell centre (0 on False)."""
    if method == "edt":
        import edt

        if not mask.flags.writeable:  # edt's Cython signature refuses read-only buffers
            mask = mask.copy()
        return edt.edt(
            mask, anisotropy=(dx, dx, dx), black_border=False, parallel=os.cpu_count() or 1
        ).astype(np.float32, copy=False)
    if method == "scipy":
        return ndimage.distance_transform_edt(mask, sampling=dx).astype(np.float32)
    raise ValueError(f"unknown distance method {method!r}; use 'edt' or 'scipy'")


def signed_distance(occupancy: np.ndarray, dx: float, method: Method = "edt") -> np.ndarray:
    """Signed distance [m] to the nearest building face, float32 ``(nx, ny, nz)``.

    Parameters
    ----------
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings.
    dx
        Grid spacing [m].
    method
        ``"edt"`` (the multithreaded ``edt`` package, the default: faster here, see
        ``bench/geometry.py``) or ``"scipy"`` (``scipy.ndimage.distance_transform_edt``).

    Returns
    -------
    Positive outside, negative inside buildings. A scene without buildings has no finite
    distance: every cell gets the domain diagonal, a finite stand-in for "far".
    """
    dx = check_positive("dx", dx)
    occ = np.asarray(occupancy, dtype=bool)
    if not occ.any():
        return np.full(occ.shape, np.float32(dx * np.linalg.norm(occ.shape)), dtype=np.float32)
    if occ.all():
        return np.full(occ.shape, np.float32(-dx * np.linalg.norm(occ.shape)), dtype=np.float32)
    outside = _distance_to_false(~occ, dx, method)
    inside = _distance_to_false(occ, dx, method)
    half = np.float32(dx / 2)
    return np.where(occ, half - inside, outside - half).astype(np.float32)
