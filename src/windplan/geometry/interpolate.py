"""Trilinear interpolation of cell-centred grid values at points, clamped at the grid's edges.

One compiled kernel for every stage that reads a field between cell centres (the planner's
building distance, the simulator's wind): values sit at ``origin + (i + 1/2) dx``
(:mod:`windplan.conventions`), and outside the hull of the centres the nearest edge value is
held, as ``scipy.ndimage.map_coordinates(order=1, mode="nearest")`` does.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _trilinear(grid: np.ndarray, points: np.ndarray, origin: np.ndarray, dx: float) -> np.ndarray:
    nx, ny, nz, nc = grid.shape
    n = np.array([nx, ny, nz])
    out = np.zeros((points.shape[0], nc))
    for p in range(points.shape[0]):
        i0 = np.empty(3, np.int64)
        i1 = np.empty(3, np.int64)
        f = np.empty(3)
        for a in range(3):
            g = (points[p, a] - origin[a]) / dx - 0.5
            g = min(max(g, 0.0), n[a] - 1.0)
            lo = min(np.int64(np.floor(g)), max(n[a] - 2, 0))
            i0[a] = lo
            i1[a] = min(lo + 1, n[a] - 1)
            f[a] = g - lo
        for cx in range(2):
            ix = i1[0] if cx else i0[0]
            wx = f[0] if cx else 1.0 - f[0]
            for cy in range(2):
                iy = i1[1] if cy else i0[1]
                wy = f[1] if cy else 1.0 - f[1]
                for cz in range(2):
                    iz = i1[2] if cz else i0[2]
                    w = wx * wy * (f[2] if cz else 1.0 - f[2])
                    for c in range(nc):
                        out[p, c] += w * grid[ix, iy, iz, c]
    return out


def trilinear(grid: np.ndarray, points: np.ndarray, origin: np.ndarray, dx: float) -> np.ndarray:
    """Values of ``grid`` ``(nx, ny, nz)`` or ``(nx, ny, nz, C)`` at ``points`` ``(n, 3)`` [m]: ``(n,)`` or ``(n, C)``.

    ``origin`` [m] is the grid's lower corner and ``dx`` [m] its spacing; the inputs are trusted
    (checked where they enter the stages).
    """
    g = np.asarray(grid, dtype=np.float64)
    flat = g.ndim == 3
    if flat:
        g = g[..., None]
    out = _trilinear(np.ascontiguousarray(g), np.ascontiguousarray(points, dtype=np.float64),
                     np.asarray(origin, dtype=np.float64), float(dx))
    return out[:, 0] if flat else out
