"""Collision and clearance checks of points and segments against building occupancy."""

from __future__ import annotations

import math

import numpy as np

from windplan.checks import check_number
from windplan.conventions import cell_centres, cell_index
from windplan.geometry.interpolate import trilinear
from windplan.geometry.sdf import signed_distance
from windplan.planning.errors import PlanningError


class ClearanceChecker:
    """Tells whether points keep a clearance radius from buildings, the floor and the domain faces.

    A point is *safe* when it lies inside the domain, at least ``radius`` above the floor
    (``z >= origin_z + radius``), outside every solid cell, and the signed distance to the
    building faces, interpolated trilinearly from the cell-centre values of
    :func:`windplan.geometry.sdf.signed_distance`, is at least ``radius``. The interpolated
    distance is exact on flat faces and errs by a fraction of ``dx`` near edges and corners;
    the solid-cell test makes "never inside a building" exact in the voxel sense.

    Parameters
    ----------
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings.
    dx
        Grid spacing [m].
    origin
        World coordinates [m] of the lower corner of cell ``(0, 0, 0)``.
    radius
        Clearance radius [m] (>= 0).
    """

    def __init__(
        self,
        occupancy: np.ndarray,
        dx: float,
        origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        radius: float = 0.0,
    ) -> None:
        occ = np.asarray(occupancy)
        if occ.ndim != 3 or occ.dtype != bool:
            raise PlanningError(f"occupancy must be a boolean (nx, ny, nz) array, got {occ.dtype} {occ.shape}")
        dx = check_number(dx, "dx", minimum=0, strict=True, unit="m", error=PlanningError)
        radius = check_number(radius, "clearance radius", minimum=0, unit="m", error=PlanningError)
        self.occupancy = occ
        self.dx = dx
        self.origin = np.asarray(origin, dtype=float)
        self.radius = float(radius)
        self.upper = self.origin + np.asarray(occ.shape) * self.dx
        self.sdf = signed_distance(occ, self.dx).astype(np.float64)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Interpolated distance [m] of ``points`` ``(n, 3)`` to the nearest building face (< 0 inside)."""
        return trilinear(self.sdf, np.atleast_2d(np.asarray(points, dtype=float)), self.origin, self.dx)

    def safe(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean ``(n,)``: which of ``points`` ``(n, 3)`` [m] are safe (see the class docstring).

        ``margin`` [m] is added to the radius for the distance test (see :meth:`sampling_margin`).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        ok = np.all((p >= self.origin) & (p <= self.upper), axis=1)
        ok &= p[:, 2] >= self.origin[2] + self.radius
        idx = cell_index(p, self.origin, self.dx, self.occupancy.shape)
        ok &= ~self.occupancy[idx[:, 0], idx[:, 1], idx[:, 2]]
        ok &= self.distance(p) >= self.radius + margin
        return ok

    @staticmethod
    def sampling_margin(step: float) -> float:
        """Extra distance [m] that samples ``step`` [m] apart must keep so every point between them keeps the radius.

        The interpolated distance changes by at most ``sqrt 3`` per metre (each axis' slope is
        an average of neighbour differences over ``dx``, at most 1), and a point between two
        samples is within ``step / 2`` of one of them.
        """
        return math.sqrt(3.0) * step / 2

    def segment_safe(self, a: np.ndarray, b: np.ndarray, step: float | None = None) -> bool:
        """True if the straight segment ``a -> b`` [m] is safe: samples at most ``step`` apart
        (default ``dx / 8``) keep the radius plus :meth:`sampling_margin`, so the interpolated
        distance holds the radius along the whole segment."""
        h = self.dx / 8 if step is None else float(step)
        length = float(np.linalg.norm(np.subtract(b, a)))
        n = max(1, math.ceil(length / h))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        pts = np.asarray(a) + s * (np.asarray(b) - np.asarray(a))
        return bool(self.safe(pts, self.sampling_margin(length / n)).all())

    def inflate(self, cost: np.ndarray, margin: float | None = None) -> np.ndarray:
        """Copy of ``cost`` with ``+inf`` where a cell centre is closer than ``radius + margin`` to a
        building or the floor (default margin ``dx / 2``), so that paths keep the clearance."""
        m = self.dx / 2 if margin is None else float(margin)
        out = np.array(cost, dtype=np.float64, copy=True)
        too_close = self.sdf < self.radius + m
        z_centres = cell_centres(self.occupancy.shape[2], self.dx, self.origin[2])
        too_close |= (z_centres < self.origin[2] + self.radius)[None, None, :]
        out[too_close] = np.inf
        return out
