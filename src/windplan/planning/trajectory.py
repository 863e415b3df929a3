"""Smooth, time-parametrised trajectories through waypoints, under speed and acceleration limits.

Construction (:func:`fit_trajectory`):

1. Knot times: each waypoint gets the time at which a trapezoidal speed profile (rest to
   rest, ``v_max``, ``a_max``) along the polyline's arc length reaches it.
2. A quintic interpolating B-spline in time through the waypoints, at rest at both ends
   (velocity and acceleration zero), so position..snap exist everywhere and are continuous
   (a quintic spline is C4). Cubic splines stay closer to the polyline but have piecewise
   constant jerk and no snap, which a flatness-based simulator needs.
3. Limits: speed and acceleration are sampled; if either exceeds its limit, time is
   stretched uniformly by ``max(v / v_max, sqrt(a / a_max))``. Stretching time leaves the
   curve's shape unchanged (the interpolation problem is invariant under time scaling), so
   the safety check below is unaffected.
4. Safety: positions are sampled about ``dx / 8`` apart and checked with a
   :class:`~windplan.planning.safety.ClearanceChecker` (radius plus its sampling margin for
   the largest sample spacing, so the clearance holds between samples too) and, when given,
   against a bounding box (the corridor: a flight's geofence is built from it, and an
   interpolating spline overshoots its waypoints). Where a sample fails, the midpoint of
   that piece's waypoint segment is inserted and the spline refitted; repeated until every
   sample passes (interpolating splines overshoot between far-apart waypoints; more
   waypoints pull the curve onto the safe polyline) or ``max_rounds`` is reached.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from windplan.checks import check_number
from windplan.errors import plain
from windplan.geometry.scene import Box
from windplan.planning.errors import PlanningError
from windplan.planning.safety import ClearanceChecker

DEGREE = 5


class TimedCurve(ABC):
    """What a flight follows: a position curve ``p(t)`` [m] over ``[0, duration]`` [s], yaw = 0.

    Subclasses give ``duration`` and ``_raw(t, order)``, the ``order``-th time derivative at
    times inside the flight; this class adds the rest: outside ``[0, duration]`` the vehicle
    is at rest at an end point, the named derivatives and sampling.
    """

    #: The highest derivative order the curve has.
    max_order: int = DEGREE

    @property
    @abstractmethod
    def duration(self) -> float:
        """Flight time [s]."""

    @abstractmethod
    def _raw(self, t: np.ndarray, order: int) -> np.ndarray:
        """The ``order``-th derivative ``(..., 3)`` at times ``t`` inside ``[0, duration]``."""

    def derivative(self, t: float | np.ndarray, order: int) -> np.ndarray:
        """``order``-th time derivative at ``t`` [s], shape ``(..., 3)``; t is clamped to the flight.

        Order 0..4 gives position [m], velocity [m/s], acceleration [m/s^2], jerk [m/s^3],
        snap [m/s^4]. Outside ``[0, duration]`` the vehicle is at rest at an end point.
        """
        if not 0 <= order <= self.max_order:
            raise PlanningError(f"derivative order must be 0..{self.max_order}, got {order}")
        tt = np.asarray(t, dtype=float)
        out = self._raw(np.clip(tt, 0.0, self.duration), order)
        if order > 0:
            outside = (tt < 0.0) | (tt > self.duration)
            out = np.where(outside[..., None], 0.0, out)
        return out

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Position [m], ``(..., 3)``."""
        return self.derivative(t, 0)

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Velocity [m/s], ``(..., 3)``."""
        return self.derivative(t, 1)

    def acceleration(self, t: float | np.ndarray) -> np.ndarray:
        """Acceleration [m/s^2], ``(..., 3)``."""
        return self.derivative(t, 2)

    def jerk(self, t: float | np.ndarray) -> np.ndarray:
        """Jerk [m/s^3], ``(..., 3)``."""
        return self.derivative(t, 3)

    def snap(self, t: float | np.ndarray) -> np.ndarray:
        """Snap [m/s^4], ``(..., 3)``."""
        return self.derivative(t, 4)

    def yaw(self, t: float | np.ndarray) -> np.ndarray:
        """Yaw [rad]: always 0 (the vehicle keeps its heading)."""
        return np.zeros(np.shape(t))

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Times ``(n,)`` [s] every ``dt`` (plus the end) and positions ``(n, 3)`` [m]."""
        if not dt > 0:
            raise PlanningError(f"dt must be > 0 s, got {dt!r}")
        n = max(1, math.ceil(self.duration / dt))
        t = np.linspace(0.0, self.duration, n + 1)
        return t, self.position(t)


@dataclass(frozen=True)
class Trajectory(TimedCurve):
    """A quintic spline through waypoints (:class:`TimedCurve`).

    Attributes
    ----------
    spline
        Vector-valued quintic :class:`scipy.interpolate.BSpline`, ``t -> (3,)``.
    times
        ``(m,)`` knot times [s] of the waypoints.
    waypoints
        ``(m, 3)`` waypoints [m] the curve passes through.
    """

    spline: BSpline
    times: np.ndarray
    waypoints: np.ndarray

    @property
    def duration(self) -> float:
        """Flight time [s]."""
        return float(self.times[-1])

    def _raw(self, t: np.ndarray, order: int) -> np.ndarray:
        return self.spline(t, nu=order)

    def stretched(self, factor: float) -> Trajectory:
        """The same curve flown ``factor`` times slower (times multiplied by ``factor``)."""
        sp = BSpline(self.spline.t * factor, self.spline.c, self.spline.k)
        return Trajectory(spline=sp, times=self.times * factor, waypoints=self.waypoints)


def trapezoid_times(waypoints: np.ndarray, v_max: float, a_max: float) -> np.ndarray:
    """Times [s] at which a rest-to-rest trapezoidal speed profile reaches each waypoint.

    The profile accelerates at ``a_max`` [m/s^2] to ``v_max`` [m/s] (or to the peak a short
    flight allows), cruises, and brakes at ``a_max``, along the polyline's arc length.
    """
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    v_peak = min(v_max, math.sqrt(a_max * total))
    s_acc = v_peak**2 / (2 * a_max)
    t_acc = v_peak / a_max
    t_cruise = (total - 2 * s_acc) / v_peak
    t = np.empty_like(s)
    for i, si in enumerate(s):
        if si <= s_acc:
            t[i] = math.sqrt(2 * si / a_max)
        elif si <= total - s_acc:
            t[i] = t_acc + (si - s_acc) / v_peak
        else:
            rest = max(total - si, 0.0)
            t[i] = 2 * t_acc + t_cruise - math.sqrt(2 * rest / a_max)
    return t


def _interpolate(waypoints: np.ndarray, times: np.ndarray) -> BSpline:
    zero = np.zeros(3)
    ends = [(1, zero), (2, zero)]
    return make_interp_spline(times, waypoints, k=DEGREE, bc_type=(ends, ends))


def _dedupe(waypoints: np.ndarray) -> np.ndarray:
    keep = np.concatenate([[True], np.linalg.norm(np.diff(waypoints, axis=0), axis=1) > 1e-9])
    return waypoints[keep]


def inside(box: Box, points: np.ndarray, slack: float) -> np.ndarray:
    """``box.contains`` for the box grown by ``slack`` [m]: a spline through waypoints on a face rings
    around it by a little, which a geofence (the corridor grown by decimetres) does not mind."""
    return np.all((points >= np.asarray(box.lo) - slack) & (points <= np.asarray(box.hi) + slack), axis=-1)


def limits_report(traj: Trajectory, dt: float) -> tuple[float, float]:
    """Largest sampled speed [m/s] and acceleration magnitude [m/s^2] at samples every ``dt`` [s]."""
    n = max(2, math.ceil(traj.duration / dt) + 1)
    t = np.linspace(0.0, traj.duration, n)
    v = np.linalg.norm(traj.velocity(t), axis=1).max()
    a = np.linalg.norm(traj.acceleration(t), axis=1).max()
    return float(v), float(a)


def fit_trajectory(
    waypoints: np.ndarray,
    *,
    v_max: float,
    a_max: float,
    checker: ClearanceChecker | None = None,
    max_rounds: int = 12,
    bounds: Box | None = None,
) -> Trajectory:
    """Fit a safe, limit-respecting quintic spline trajectory through ``waypoints`` (see module doc).

    Parameters
    ----------
    waypoints
        ``(m, 3)`` [m], m >= 2 distinct consecutive points (duplicates are dropped).
    v_max
        Largest speed [m/s].
    a_max
        Largest acceleration magnitude [m/s^2].
    checker
        Safety check of sampled positions; ``None`` skips it (limits are still enforced).
    max_rounds
        Rounds of midpoint insertion before giving up.
    bounds
        Box [m] the waypoints must lie in and every sample stay within ``checker.dx / 8`` of
        (used with ``checker``).

    Returns
    -------
    Trajectory
        Sampled speed <= ``v_max`` and acceleration <= ``a_max``; every sample safe.

    Raises
    ------
    PlanningError
        Bad limits or waypoints, or still unsafe after ``max_rounds`` (the message says where).
    """
    for name, value in (("v_max", v_max), ("a_max", a_max)):
        check_number(value, name, minimum=0, strict=True, error=PlanningError)
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or not np.all(np.isfinite(wp)):
        raise PlanningError(f"waypoints must be a finite (m, 3) array, got shape {wp.shape}")
    wp = _dedupe(wp)
    if len(wp) < 2:
        raise PlanningError("a trajectory needs at least two distinct waypoints")
    if checker is not None:
        bad = ~checker.safe(wp)
        if bounds is not None:
            bad |= ~inside(bounds, wp, 0.0)
        if bad.any():
            raise PlanningError(f"waypoint {int(np.argmax(bad))} at {tuple(wp[bad][0])} is itself unsafe")
    for _ in range(max_rounds + 1):
        times = trapezoid_times(wp, v_max, a_max)
        traj = Trajectory(spline=_interpolate(wp, times), times=times, waypoints=wp)
        # stretch time until the sampled limits hold (the curve's shape is unchanged)
        for _ in range(4):
            dt = min(traj.duration / 2000, 0.01 * v_max / a_max)
            v, a = limits_report(traj, dt)
            factor = max(v / v_max, math.sqrt(a / a_max))
            if factor <= 1.0:
                break
            traj = traj.stretched(factor * (1.0 + 1e-3))
        if checker is None:
            return traj
        v_peak = max(limits_report(traj, traj.duration / 200)[0], 1e-9)
        n = max(2, math.ceil(traj.duration * v_peak / (checker.dx / 8)) + 1)
        t = np.linspace(0.0, traj.duration, n)
        pos = traj.position(t)
        spacing = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).max())
        bad = ~checker.safe(pos, checker.sampling_margin(spacing))
        if bounds is not None:
            bad |= ~inside(bounds, pos, checker.dx / 8)
        if not bad.any():
            return traj
        pieces = np.unique(np.clip(np.searchsorted(traj.times, t[bad], side="right") - 1, 0, len(wp) - 2))
        mids = 0.5 * (wp[pieces] + wp[pieces + 1])
        wp = np.insert(wp, pieces + 1, mids, axis=0)
    where = traj.position(t[bad][0])
    raise PlanningError(
        f"the trajectory still leaves the safe space after {max_rounds} refinement rounds "
        f"(first at t = {t[bad][0]:.2f} s, position {plain(np.round(where, 3))}); "
        "is the waypoint polyline itself clear of buildings by the clearance radius?"
    )
