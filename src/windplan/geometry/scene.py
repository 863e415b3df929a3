"""The :class:`Scene`: building occupancy on a regular grid, and the axis-aligned :class:`Box`.

Axis order, units and frames follow :mod:`windplan.conventions`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from windplan.checks import check_vector
from windplan.conventions import cell_centre, cell_centres, cell_index
from windplan.errors import plain
from windplan.geometry.errors import GeometryError, GeometryWarning, check_positive


def check_shape(shape: Any) -> tuple[int, int, int]:
    """Validate a grid shape ``(nx, ny, nz)`` of positive integers."""
    try:
        values = tuple(shape)
    except TypeError:
        raise GeometryError(f"grid shape must be three positive integers, got {shape!r}") from None
    if len(values) != 3:
        raise GeometryError(f"grid shape must be three positive integers (nx, ny, nz), got {shape!r}")
    out = []
    for n in values:
        if isinstance(n, bool) or not float(n).is_integer() or int(n) <= 0:
            raise GeometryError(f"grid shape must be three positive integers, got {shape!r}")
        out.append(int(n))
    return out[0], out[1], out[2]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``[lo, hi]`` in metres: an obstacle block or a flight corridor."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo = check_vector(self.lo, "a box's lower bounds", unit="m", error=GeometryError)
        hi = check_vector(self.hi, "a box's upper bounds", unit="m", error=GeometryError)
        if any(h <= l for l, h in zip(lo, hi)):
            raise GeometryError(f"box upper bounds must exceed lower bounds, got lo={lo}, hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def from_centre(cls, centre: tuple[float, float], size: tuple[float, float], z: tuple[float, float]) -> Box:
        """Box with horizontal ``centre`` (x, y) and ``size`` (sx, sy) between heights ``z = (z0, z1)``."""
        (cx, cy), (sx, sy) = centre, size
        return cls((cx - sx / 2, cy - sy / 2, z[0]), (cx + sx / 2, cy + sy / 2, z[1]))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points ``(..., 3)`` [m] inside the closed box."""
        p = np.asarray(points, dtype=float)
        return np.all((p >= self.lo) & (p <= self.hi), axis=-1)

    def as_dict(self) -> dict[str, list[float]]:
        return {"lo": list(self.lo), "hi": list(self.hi)}

    def __str__(self) -> str:
        """``lo=(0.5, 0.5, 0.3) hi=(3.5, 2.5, 2.6)``: the bounds [m] as messages show them."""
        return f"lo={plain(self.lo)} hi={plain(self.hi)}"


@dataclass(frozen=True, eq=False)
class Scene:
    """Building occupancy on a regular grid.

    Attributes
    ----------
    occupancy
        Boolean ``(nx, ny, nz)``; True where a cell centre lies inside a building (solid).
        The ground is not stored: it is the plane ``z = origin[2]``.
    dx
        Grid spacing [m], the same on all three axes.
    origin
        World coordinates [m] of the lower corner of cell ``(0, 0, 0)``.
    name
        Short identifier (``scenario1``, ``helsinki_centre@385000,6672000``...).
    source
        Provenance: where the geometry came from (file, kind, parameters, counts).
    crs
        Coordinate reference system of ``origin`` for map data (e.g. ``EPSG:32635``), else None.
    rotation_deg
        Angle from the world x axis to this grid's x axis, counter-clockwise seen from above,
        about the vertical axis through the grid's horizontal centre (see
        :mod:`windplan.conventions`). 0 for a scene in the world frame.
    """

    occupancy: np.ndarray
    dx: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "scene"
    source: dict[str, Any] = field(default_factory=dict)
    crs: str | None = None
    rotation_deg: float = 0.0

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupancy)
        if occ.ndim != 3:
            raise GeometryError(f"occupancy must be a 3-D (nx, ny, nz) array, got shape {occ.shape}")
        if min(occ.shape) == 0:
            raise GeometryError(f"occupancy must have at least one cell per axis, got shape {occ.shape}")
        if occ.dtype != bool:
            raise GeometryError(f"occupancy must be boolean, got dtype {occ.dtype}")
        occ = occ.copy()
        occ.setflags(write=False)
        object.__setattr__(self, "occupancy", occ)
        object.__setattr__(self, "dx", check_positive("dx", self.dx))
        object.__setattr__(self, "origin", check_vector(self.origin, "origin", unit="m", error=GeometryError))
        object.__setattr__(self, "rotation_deg", float(self.rotation_deg))

    # --- grid geometry -------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int]:
        return self.occupancy.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float]:
        """Size of the domain [m] along x, y, z."""
        return tuple(n * self.dx for n in self.shape)  # type: ignore[return-value]

    @property
    def bounds(self) -> Box:
        """The domain as a :class:`Box` in this scene's own coordinates [m]."""
        return Box(self.origin, tuple(o + e for o, e in zip(self.origin, self.extent)))

    def axis_centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates [m] along ``axis`` (0 = x, 1 = y, 2 = z)."""
        return cell_centres(self.shape[axis], self.dx, self.origin[axis])

    def cell_centre(self, index: tuple[int, int, int]) -> np.ndarray:
        return cell_centre(index, self.origin, self.dx)

    def index_of(self, point: tuple[float, float, float]) -> tuple[int, int, int]:
        """Index of the cell containing ``point`` [m]; raises if the point lies outside the domain."""
        p = np.asarray(point, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise GeometryError(f"a point needs three finite coordinates [m], got {point!r}")
        if not self.bounds.contains(p):
            raise GeometryError(f"point {plain(p)} lies outside the domain {self.bounds}")
        idx = cell_index(p, self.origin, self.dx, self.shape)
        return int(idx[0]), int(idx[1]), int(idx[2])

    # --- derived fields ------------------------------------------------------------------
    def sdf(self) -> np.ndarray:
        """Signed distance [m] to the nearest building surface, float32 ``(nx, ny, nz)``.

        Positive outside buildings, negative inside; the ground plane is not an obstacle.
        See :func:`windplan.geometry.sdf.signed_distance`.
        """
        from windplan.geometry.sdf import signed_distance

        return signed_distance(self.occupancy, self.dx)

    def heightmap(self) -> np.ndarray:
        """Top of the highest solid cell in each column [m above ground], ``(nx, ny)``; 0 where empty."""
        occ = self.occupancy
        top = occ.shape[2] - np.argmax(occ[:, :, ::-1], axis=2)
        return np.where(occ.any(axis=2), top * self.dx, 0.0)

    def plan_area_fraction(self) -> float:
        """Fraction of the ground covered by buildings (any solid cell in a column)."""
        return float(self.occupancy.any(axis=2).mean())

    def with_occupancy(self, occupancy: np.ndarray, **changes: Any) -> Scene:
        """A copy of this scene with another occupancy (and optionally other fields)."""
        return replace(self, occupancy=occupancy, **changes)

    def summary(self) -> dict[str, Any]:
        """Plain-data description for logs and JSON."""
        return {
            "name": self.name,
            "shape": list(self.shape),
            "dx": self.dx,
            "origin": list(self.origin),
            "extent": list(self.extent),
            "crs": self.crs,
            "rotation_deg": self.rotation_deg,
            "solid_cells": int(self.occupancy.sum()),
            "plan_area_fraction": round(self.plan_area_fraction(), 4),
            "max_height": float(self.heightmap().max()),
            "source": self.source,
        }


def grid_shape(extent: tuple[float, float, float], dx: float) -> tuple[int, int, int]:
    """Number of cells covering ``extent`` [m] at spacing ``dx`` [m] (rounded to whole cells)."""
    dx = check_positive("dx", dx)
    sizes = [check_positive(f"domain size along {a}", e) for a, e in zip("xyz", extent)]
    shape = tuple(max(1, round(float(s) / dx)) for s in sizes)
    return shape  # type: ignore[return-value]


def extrude(
    occupancy: np.ndarray,
    window: tuple[slice, slice],
    footprint: np.ndarray,
    z_centres: np.ndarray,
    dx: float,
    base: float,
    top: float,
    name: str = "a building",
) -> bool:
    """Mark solid the cells over ``footprint`` whose centre height lies in ``[base, top)``.

    ``footprint`` is a boolean mask over the horizontal ``window`` (two slices of x and y
    indices) of ``occupancy``; ``z_centres`` are the cell-centre heights [m] and ``dx`` the
    spacing. A solid above the domain top is clipped with a :class:`GeometryWarning`;
    returns True when that happened.
    """
    domain_top = float(z_centres[-1]) + dx / 2
    clipped = top > domain_top + 1e-9
    if clipped:
        warnings.warn(
            f"{name} is {top:.2f} m tall but the domain ends at {domain_top:.2f} m: clipped to the domain",
            GeometryWarning,
            stacklevel=2,
        )
    layers = (z_centres >= base) & (z_centres < top)
    if layers.any() and footprint.any():
        occupancy[window[0], window[1], layers] |= footprint[:, :, None]
    return bool(clipped)
