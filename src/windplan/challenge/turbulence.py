"""The eddy scales of the flight stage's gust model, written once for the simulator and the challenge.

The simulator's gusts (:class:`windplan.flight.CfdWind`) are Ornstein-Uhlenbeck fluctuations
of variance ``2k/3`` per component whose correlation time is the time an eddy of Prandtl's
mixing length takes to pass the vehicle; the vehicle-aware challenge
(:mod:`windplan.challenge.vehicle`) passes the same gusts through the vehicle's position loop.
Both use these two functions, so the challenge prices the gusts the simulator makes.
"""

from __future__ import annotations

import numpy as np

#: von Karman constant of the mixing length.
KAPPA = 0.41
#: Escudier's cap of the mixing length, as a fraction of the boundary-layer depth.
ESCUDIER_CAP = 0.09
#: Smallest advection speed [m/s] of the eddies (keeps tau finite where the air is nearly still).
MIN_ADVECTION_SPEED = 0.1


def mixing_length(height: np.ndarray, wall_distance: np.ndarray, dx: float, cap: float) -> np.ndarray:
    """Prandtl's mixing length ``kappa d`` [m], shape of the inputs.

    ``d`` is the smaller of the ``height`` above the floor and the ``wall_distance`` to the
    nearest building [m], at least ``dx / 2`` (the grid resolves nothing closer to a wall than
    its first fluid cell centre); the length is capped at ``cap`` [m] (Escudier's
    ``0.09 delta``: away from walls eddies scale with the boundary layer, not the distance).
    """
    d = np.minimum(np.asarray(height, float), np.asarray(wall_distance, float))
    return np.clip(KAPPA * np.maximum(d, dx / 2), None, cap)


def eddy_time_scale(length: np.ndarray, speed: np.ndarray, k: np.ndarray) -> np.ndarray:
    """OU correlation time ``tau = l / max(|u| + sqrt(k), 0.1 m/s)`` [s] (Taylor's frozen turbulence).

    ``length`` [m] is the eddy size, ``speed`` [m/s] the mean wind speed, ``k`` [m^2/s^2] the
    TKE, whose ``sqrt`` is the eddies' own velocity and takes over where the mean flow stalls.
    """
    advection = np.asarray(speed, float) + np.sqrt(np.maximum(np.asarray(k, float), 0.0))
    return np.asarray(length, float) / np.maximum(advection, MIN_ADVECTION_SPEED)
