"""The eddy scales of the flight stage's gust model, written once for the simulator and the challenge.

The simulator's gusts (:class:`windplan.flight.CfdWind`) are Ornstein-Uhlenbeck fluctuations
of variance ``2k/3`` per component whose correlation time is the time an eddy of the local
length scale takes to pass the vehicle; the vehicle-aware challenge
(:mod:`windplan.challenge.vehicle`) passes the same gusts through the vehicle's position loop.
Both use these functions (compiled ufuncs, which the simulator's compiled flight loop calls
too), so the challenge prices the gusts the simulator makes.

The length scale (:func:`gust_length`)
    With a turbulent inlet the CFD's turbulence is the inflow's, carried through the domain and
    remade in the wakes. In open air its eddies are the inflow's: the longitudinal integral
    length ``L_u^x(z)`` the inlet imposed at that height (:meth:`windplan.cfd.Inflow.turbulence_length`;
    EN 1991-1-4's 45 m at 10 m over a city, 1 m in the tunnel preset). Near a building they are
    limited by the distance ``d`` to it, as the mixing length ``kappa d`` says (``>= dx/2``, the grid's
    first fluid cell). So ``l = min(L_u^x(z), kappa d)``. Without a turbulent inlet (the paper's
    laminar one, or a flow that does not record its inflow) the older rule stays: Prandtl's mixing
    length of the nearest wall, floor included, capped at Escudier's ``0.09 delta``
    (:func:`mixing_length`).

The time scale (:func:`eddy_time_scale`)
    Taylor's frozen turbulence, ``tau = l / U_a`` with the rms advection speed
    ``U_a = sqrt(|u|^2 + 2 k)``: the mean wind in free stream, where it reproduces the inlet's own
    integral time ``L_u^x / U`` (to 0.2 % at 5 % intensity, 9 % at 33 %), and the eddies' own
    ``sqrt(2k)`` where the mean flow stalls (recirculation behind buildings).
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


@vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)
def gust_length(height: float, wall_distance: float, dx: float, cap: float, inflow_length: float) -> float:
    """The gusts' length scale [m] (a ufunc; see the module doc).

    ``inflow_length`` > 0 is the inlet's ``L_u^x`` [m] at this height: then
    ``min(inflow_length, kappa max(wall_distance, dx / 2))`` with ``wall_distance`` [m] to the
    nearest building (the floor is part of the inflow's profile). ``inflow_length <= 0`` (no
    turbulent inlet known) gives :func:`mixing_length` of ``height``, ``wall_distance`` and ``cap``.
    """
    if inflow_length > 0.0:
        return min(inflow_length, KAPPA * max(wall_distance, dx / 2))
    return mixing_length(height, wall_distance, dx, cap)


@vectorize(["float64(float64, float64, float64)"], cache=True)
def eddy_time_scale(length: float, speed: float, k: float) -> float:
    """OU correlation time ``tau = l / max(sqrt(|u|^2 + 2k), 0.1 m/s)`` [s] (Taylor's frozen turbulence; a ufunc).

    ``length`` [m] is the eddy size, ``speed`` [m/s] the mean wind speed, ``k`` [m^2/s^2] the
    TKE: the rms advection speed is the mean wind in free stream and ``sqrt(2k)`` where the mean
    flow stalls.
    """
    return length / max(math.sqrt(speed * speed + 2.0 * max(k, 0.0)), MIN_ADVECTION_SPEED)
