"""The CFD wind as a simulator's wind profile: interpolated mean flow plus seeded turbulence.

:class:`CfdWind` turns a stacked CFD field ``(4, nx, ny, nz)`` (u, v, w [m/s], k [m^2/s^2],
world frame, axes and cell centres as in :mod:`windplan.conventions`) into the object
rotorpy calls once per simulation step, ``update(t, position) -> (3,)`` world-frame wind
[m/s]::

    wind = CfdWind(fields, dx, origin, occupancy=occupancy, seed=7)
    w = wind.update(0.0, np.array([1.0, 2.0, 0.8]))

Mean flow
    Trilinear interpolation between cell centres; outside the hull of the centres (the half
    cell along each face, and beyond the grid) the value of the nearest edge cell is used.
    Solid cells carry the solver's zero velocity, so the wind fades to zero at walls.

Turbulence
    Each component gets an Ornstein-Uhlenbeck (OU) fluctuation with the stationary standard
    deviation of isotropic turbulence, ``sigma = sqrt(2 k / 3)``, with ``k`` interpolated at the
    vehicle, and correlation time ``tau`` (see :meth:`CfdWind.time_scale`). The state is kept
    in units of ``sigma``: ``z <- a z + sqrt(1 - a^2) xi``, ``a = exp(-dt / tau)``, ``xi`` standard
    normal, ``dt`` the time since the previous call, and the fluctuation is ``sigma(x) z``. For
    a constant ``sigma`` this is exactly the OU update ``x <- a x + sigma sqrt(1 - a^2) xi`` (the
    exact discretisation, valid for any ``dt``); where ``sigma`` varies along the flight it
    keeps the local variance at ``2 k / 3`` instead of lagging behind it. The first call draws
    ``z`` from the stationary distribution. Where ``k = 0`` (still air) the fluctuation is exactly
    zero.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from windplan.challenge.turbulence import ESCUDIER_CAP, KAPPA, MIN_ADVECTION_SPEED, eddy_time_scale, gust_length
from windplan.checks import check_number, check_vector
from windplan.flight.errors import FlightError
from windplan.geometry.interpolate import trilinear
from windplan.geometry.sdf import signed_distance

__all__ = ["ESCUDIER_CAP", "KAPPA", "MIN_ADVECTION_SPEED", "CfdWind", "check_fields", "check_occupancy"]


def _check_grid(dx: float, origin: Any) -> tuple[float, np.ndarray]:
    dx = check_number(dx, "dx", minimum=0, strict=True, unit="m", error=FlightError)
    return dx, np.array(check_vector(origin, "origin", unit="m", error=FlightError))


def _optional_length(name: str, value: Any) -> float | None:
    if value is None:
        return None
    return check_number(value, name, minimum=0, strict=True, unit="m", error=FlightError)


def check_fields(fields: Any) -> np.ndarray:
    """``fields`` as float64 ``(4, nx, ny, nz)``: finite, with ``k >= 0``; else :class:`FlightError`."""
    f = np.asarray(fields, dtype=np.float64)
    if f.ndim != 4 or f.shape[0] != 4 or min(f.shape[1:]) < 1:
        raise FlightError(f"wind fields must be (4, nx, ny, nz) = u, v, w [m/s], k [m^2/s^2], got shape {f.shape}")
    for c, name in enumerate("uvwk"):
        bad = int(np.count_nonzero(~np.isfinite(f[c])))
        if bad:
            raise FlightError(f"wind field {name} has {bad} non-finite values (NaN or inf)")
    if f[3].min() < 0:
        raise FlightError(f"turbulent kinetic energy k must be >= 0, got a minimum of {f[3].min():.3g} m^2/s^2 "
                          f"in {int(np.count_nonzero(f[3] < 0))} cells")
    return f


def check_inflow_length(profile: Any, nz: int) -> np.ndarray | None:
    """The inflow length profile ``(nz,)`` [m] as float64, all finite and > 0, or None; else :class:`FlightError`."""
    if profile is None:
        return None
    p = np.asarray(profile, dtype=np.float64)
    if p.shape != (nz,) or not np.all(np.isfinite(p)) or not np.all(p > 0):
        raise FlightError(f"inflow_length_m must be {nz} finite lengths > 0 [m], one per cell height, "
                          f"got shape {p.shape}")
    return p


def check_occupancy(occupancy: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``occupancy`` as a boolean array of the grid's ``shape``; else :class:`FlightError`."""
    occ = np.asarray(occupancy)
    if occ.dtype != bool or occ.shape != tuple(shape):
        raise FlightError(f"occupancy must be a boolean {tuple(shape)} array (True in buildings), "
                          f"got {occ.dtype} {occ.shape}")
    return occ


class CfdWind:
    """Wind from a CFD field: trilinear mean flow plus seeded OU turbulence of variance ``2k/3``.

    Parameters
    ----------
    fields
        ``(4, nx, ny, nz)`` u, v, w [m/s, world frame] and k [m^2/s^2] at the cell centres.
    dx
        Grid spacing [m].
    origin
        ``(3,)`` lower corner [m] of cell ``(0, 0, 0)``; its z is the floor.
    occupancy
        Boolean ``(nx, ny, nz)``, True in buildings, for the mixing length's distance to the
        nearest building; None counts the floor only.
    turbulence
        False gives the mean field only.
    seed
        Seed of the fluctuations (an int or a :class:`numpy.random.Generator`).
    length_scale_m
        Fixed eddy length scale [m]; None (default) uses the mixing length (see
        :meth:`length_scale`).
    max_length_scale_m
        Cap of the mixing length [m]; None (default) takes ``0.09`` times the domain height
        ``nz * dx`` (see :meth:`length_scale`).
    inflow_length_m
        ``(nz,)``: the CFD inlet turbulence's integral length ``L_u^x`` [m] at the cell heights
        (:meth:`windplan.cfd.Inflow.turbulence_length`), which sets the gusts' length in open air
        (:func:`~windplan.challenge.turbulence.gust_length`); None for a laminar inlet or an unknown
        one (the mixing length).
    """

    def __init__(
        self,
        fields: np.ndarray,
        dx: float,
        origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        *,
        occupancy: np.ndarray | None = None,
        turbulence: bool = True,
        seed: int | np.random.Generator | None = 0,
        length_scale_m: float | None = None,
        max_length_scale_m: float | None = None,
        inflow_length_m: np.ndarray | None = None,
    ) -> None:
        f = check_fields(fields)
        self.dx, self.origin = _check_grid(dx, origin)
        self.shape: tuple[int, int, int] = tuple(int(n) for n in f.shape[1:])  # type: ignore[assignment]
        self.turbulence = bool(turbulence)
        self.length_scale_m = _optional_length("length_scale_m", length_scale_m)
        cap = _optional_length("max_length_scale_m", max_length_scale_m)
        self.max_length_scale_m = ESCUDIER_CAP * self.shape[2] * self.dx if cap is None else cap
        occ = np.zeros(self.shape, bool) if occupancy is None else check_occupancy(occupancy, self.shape)
        self.has_buildings = bool(occ.any())
        # without buildings this is the domain diagonal, a finite stand-in for "far"
        sdf = signed_distance(occ, self.dx).astype(np.float64)
        self.inflow_length_m = check_inflow_length(inflow_length_m, self.shape[2])
        inflow = np.zeros(self.shape) if self.inflow_length_m is None else np.broadcast_to(self.inflow_length_m,
                                                                                            self.shape)
        # channels last, so that one gather per corner fetches u, v, w, k, the building distance and the
        # inflow's length at that height (0: none)
        self._grid = np.ascontiguousarray(np.concatenate([f, sdf[None], inflow[None]], axis=0).transpose(1, 2, 3, 0))
        self.reset(seed)

    # --- the fields at points -----------------------------------------------------------------
    def _interp(self, points: np.ndarray) -> np.ndarray:
        """``(n, 6)`` u, v, w, k, building distance, inflow length at ``points`` ``(n, 3)`` [m] (clamped to the edge cells)."""
        return trilinear(self._grid, points, self.origin, self.dx)

    @staticmethod
    def _points(points: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
        p = np.asarray(points, dtype=float)
        if p.ndim == 0 or p.shape[-1] != 3:
            raise FlightError(f"points must have shape (..., 3) [m], got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise FlightError("points must be finite coordinates [m], got NaN or inf")
        return p.reshape(-1, 3), p.shape[:-1]

    def mean(self, points: np.ndarray) -> np.ndarray:
        """Mean wind [m/s, world frame] at ``points`` ``(..., 3)`` [m]: shape ``(..., 3)``."""
        p, lead = self._points(points)
        return self._interp(p)[:, :3].reshape(*lead, 3)

    def tke(self, points: np.ndarray) -> np.ndarray:
        """Turbulent kinetic energy k [m^2/s^2] at ``points`` ``(..., 3)`` [m]: shape ``(...)``."""
        p, lead = self._points(points)
        return self._interp(p)[:, 3].reshape(lead)

    def sigma(self, points: np.ndarray) -> np.ndarray:
        """Per-component standard deviation ``sqrt(2 k / 3)`` [m/s] of the fluctuations: shape ``(...)``."""
        return np.sqrt(2.0 * self.tke(points) / 3.0)

    def _length(self, p: np.ndarray, row: np.ndarray) -> np.ndarray:
        if self.length_scale_m is not None:
            return np.full(len(p), self.length_scale_m)
        return gust_length(p[:, 2] - self.origin[2], row[:, 4], self.dx, self.max_length_scale_m, row[:, 5])

    def _tau(self, row: np.ndarray, length: np.ndarray) -> np.ndarray:
        return eddy_time_scale(length, np.linalg.norm(row[:, :3], axis=1), row[:, 3])

    def length_scale(self, points: np.ndarray) -> np.ndarray:
        """Eddy length scale ``l`` [m] at ``points`` ``(..., 3)``: shape ``(...)``.

        ``length_scale_m`` when given; otherwise :func:`~windplan.challenge.turbulence.gust_length`:
        with ``inflow_length_m``, the inflow's ``L_u^x`` at the point's height limited to
        ``kappa d`` beside buildings (``d`` the interpolated distance to the nearest one,
        :func:`windplan.geometry.sdf.signed_distance`); without it, Prandtl's mixing length
        ``kappa d`` with ``d`` the smaller of the height above the floor and the building distance,
        at least ``dx / 2`` (the grid's first fluid cell centre), capped by ``max_length_scale_m``,
        Escudier's ``0.09 delta`` with the domain height as the boundary-layer depth ``delta`` by
        default.
        """
        p, lead = self._points(points)
        return self._length(p, self._interp(p)).reshape(lead)

    def time_scale(self, points: np.ndarray) -> np.ndarray:
        """OU correlation time ``tau`` [s] at ``points`` ``(..., 3)``: shape ``(...)``.

        ``tau = l / max(sqrt(|u|^2 + 2k), 0.1 m/s)``: Taylor's frozen turbulence, an eddy of size
        ``l`` (:meth:`length_scale`) swept past the vehicle at the rms advection speed, the mean
        wind in free stream and the eddies' own ``sqrt(2k)`` where the mean flow stalls
        (:func:`~windplan.challenge.turbulence.eddy_time_scale`). The vehicle's own speed is
        neglected against the wind's.
        """
        p, lead = self._points(points)
        row = self._interp(p)
        return self._tau(row, self._length(p, row)).reshape(lead)

    # --- the wind profile -----------------------------------------------------------------------
    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        """Forget the fluctuation state and the last update time; reseed when ``seed`` is given."""
        if seed is not None or not hasattr(self, "_rng"):
            if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed < 0:
                raise FlightError(f"seed must be >= 0, got {seed}")
            self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._z: np.ndarray | None = None
        self._t: float | None = None

    def update(self, t: float, position: np.ndarray) -> np.ndarray:
        """World-frame wind [m/s] ``(3,)`` at time ``t`` [s] and ``position`` ``(3,)`` [m].

        Calls must come in non-decreasing time; a repeated time returns the same fluctuation.

        Raises
        ------
        FlightError
            If ``t`` goes back in time (call :meth:`reset` first) or the position is not finite.
        """
        p = np.asarray(position, dtype=float).reshape(1, 3)
        if not np.all(np.isfinite(p)):
            raise FlightError(f"the vehicle position is not finite at t={t}: {p[0]}")
        row = self._interp(p)
        mean = row[0, :3]
        if not self.turbulence:
            return mean
        t = float(t)
        if self._z is None:
            self._z = self._rng.standard_normal(3)
        else:
            dt = t - self._t  # type: ignore[operator]
            if dt < 0:
                raise FlightError(f"wind updates must not go back in time ({self._t} s then {t} s); call reset() first")
            if dt > 0:
                a = math.exp(-dt / float(self._tau(row, self._length(p, row))[0]))
                self._z = a * self._z + math.sqrt(1.0 - a * a) * self._rng.standard_normal(3)
        self._t = t
        return mean + math.sqrt(2.0 * row[0, 3] / 3.0) * self._z

    def describe(self) -> dict[str, Any]:
        """Plain-data description for flight-log metadata."""
        return {
            "kind": "cfd",
            "shape": list(self.shape),
            "dx": self.dx,
            "origin": self.origin.tolist(),
            "turbulence": self.turbulence,
            "model": "trilinear mean + OU per component, sigma = sqrt(2k/3)" if self.turbulence else "trilinear mean",
            "length_scale_m": self.length_scale_m,
            "max_length_scale_m": self.max_length_scale_m,
            "mixing_length": self.length_scale_m is None and self.inflow_length_m is None,
            "inflow_length_m": None if self.inflow_length_m is None else
            [float(self.inflow_length_m.min()), float(self.inflow_length_m.max())],
            "buildings": self.has_buildings,
        }
