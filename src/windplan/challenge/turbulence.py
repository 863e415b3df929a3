"""The eddy scales of the flight stage's gust model, written once for the simulator and the challenge.

The simulator's gusts (:class:`windplan.flight.CfdWind`) are Ornstein-Uhlenbeck fluctuations
of variance ``2k/3`` per component whose correlation time is the time an eddy of Prandtl's
mixing length takes to pass the vehicle; the vehicle-aware challenge
(:mod:`windplan.challenge.vehicle`) passes the same gusts through the vehicle's position loop.
Both use these two functions (compiled ufuncs, which the simulator's compiled flight loop calls
too), so the challenge prices the gusts the simulator makes.
"""

from __future__ import annotations

import math

from numba import vectorize

#: von Karman constant of the mixing length.
KAPPA = 0.41
#: Escudier's cap of the mixing length, as a fraction of the boundary-layer depth.
ESCUDIER_CAP = 0.09
#: Smallest advection speed [m/s] of the eddies (keeps tau finite where the air is nearly still).
MIN_ADVECTION_SPEED = 0.1


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def mixing_length(height: float, wall_distance: float, dx: float, cap: float) -> float:
    """Prandtl's mixing length ``kappa d`` [m] (a ufunc: arrays broadcast, compiled code calls it too).

    ``d`` is the smaller of the ``height`` above the floor and the ``wall_distance`` to the
    nearest building [m], at least ``dx / 2`` (the grid resolves nothing closer to a wall than
    its first fluid cell centre); the length is capped at ``cap`` [m] (Escudier's
    ``0.09 delta``: away from walls eddies scale with the boundary layer, not the distance).
    """
    return min(KAPPA * max(min(height, wall_distance), dx / 2), cap)


@vectorize(["float64(float64, float64, float64)"], cache=True)
def eddy_time_scale(length: float, speed: float, k: float) -> float:
    """OU correlation time ``tau = l / max(|u| + sqrt(k), 0.1 m/s)`` [s] (Taylor's frozen turbulence; a ufunc).

    ``length`` [m] is the eddy size, ``speed`` [m/s] the mean wind speed, ``k`` [m^2/s^2] the
    TKE, whose ``sqrt`` is the eddies' own velocity and takes over where the mean flow stalls.
    """
    return length / max(speed + math.sqrt(max(k, 0.0)), MIN_ADVECTION_SPEED)
