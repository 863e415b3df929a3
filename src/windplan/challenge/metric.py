"""The flight-challenge metric of the paper, on a voxel grid.

``F = w1 (w2 G + k)^2 + w3 D + w4 D (w2 G + k) + w0`` where

- ``G`` is the Frobenius norm of the velocity-gradient tensor ``du_i/dx_j`` (second-order
  central differences with the true spacing ``dx``, one-sided at the domain faces), min-max
  normalised to [0, 1] over the fluid cells;
- ``k`` is the turbulent kinetic energy, min-max normalised to [0, 1] over the fluid cells;
- ``D`` is the building occupancy (1 solid, 0 fluid) smoothed by a Gaussian kernel of
  standard deviation ``sigma_m`` [m] (``scipy.ndimage.gaussian_filter``, ``sigma = sigma_m /
  dx``, reflecting at the domain faces): 1 deep inside buildings, about 0.5 on their faces.

Building cells get ``+inf`` (impassable); the planner never enters them. Fluid cells have
``F >= w0 > 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from windplan.challenge.weights import ChallengeWeights
from windplan.checks import check_number


def _check_finite(name: str, field: np.ndarray) -> None:
    bad = ~np.isfinite(field)
    if bad.any():
        first = tuple(int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"{name} contains {int(bad.sum())} NaN/Inf values (first at index {first})")


def _check_inputs(velocity: np.ndarray, k: np.ndarray, occupancy: np.ndarray, dx: float) -> tuple[np.ndarray, ...]:
    u = np.asarray(velocity, dtype=np.float64)
    kk = np.asarray(k, dtype=np.float64)
    occ = np.asarray(occupancy)
    if u.ndim != 4 or u.shape[0] != 3:
        raise ValueError(f"velocity must have shape (3, nx, ny, nz) [m/s], got {u.shape}")
    if kk.shape != u.shape[1:]:
        raise ValueError(f"k must have shape {u.shape[1:]} like the velocity, got {kk.shape}")
    if occ.shape != u.shape[1:]:
        raise ValueError(f"occupancy must have shape {u.shape[1:]} like the velocity, got {occ.shape}")
    if occ.dtype != bool:
        raise ValueError(f"occupancy must be boolean, got dtype {occ.dtype}")
    check_number(dx, "dx", minimum=0, strict=True, unit="m")
    if min(u.shape[1:]) < 2:
        raise ValueError(f"the grid needs at least 2 cells per axis for finite differences, got {u.shape[1:]}")
    _check_finite("velocity", u)
    _check_finite("k", kk)
    return u, kk, occ


def velocity_gradient_magnitude(velocity: np.ndarray, dx: float) -> np.ndarray:
    """Frobenius norm of the velocity-gradient tensor [1/s], shape ``(nx, ny, nz)``.

    Parameters
    ----------
    velocity
        ``(3, nx, ny, nz)`` [m/s], components along the grid axes.
    dx
        Grid spacing [m]: ``np.gradient`` is given the true spacing.
    """
    u = np.asarray(velocity, dtype=np.float64)
    total = np.zeros(u.shape[1:])
    for comp in u:
        for deriv in np.gradient(comp, dx):
            total += deriv * deriv
    return np.sqrt(total)


def minmax_normalise(field: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Map ``field`` to [0, 1] by its minimum and maximum over ``mask`` (True = counted).

    Cells outside the mask are scaled the same way (and may fall outside [0, 1]). A field
    that is constant over the mask (or an empty mask) normalises to 0 everywhere.
    """
    f = np.asarray(field, dtype=np.float64)
    values = f if mask is None else f[mask]
    if values.size == 0:
        return np.zeros_like(f)
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo
    if not span > 0:
        return np.zeros_like(f)
    return (f - lo) / span


def proximity(occupancy: np.ndarray, sigma_m: float, dx: float) -> np.ndarray:
    """Building-proximity penalty ``D`` in [0, 1]: the occupancy blurred by a Gaussian.

    Parameters
    ----------
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings.
    sigma_m
        Kernel standard deviation [m].
    dx
        Grid spacing [m]; the filter's ``sigma`` is ``sigma_m / dx`` cells.
    """
    return ndimage.gaussian_filter(np.asarray(occupancy, dtype=np.float64), sigma=sigma_m / dx, mode="reflect")


@dataclass(frozen=True)
class ChallengeTerms:
    """The metric's inputs on the grid, each ``(nx, ny, nz)`` and dimensionless.

    Attributes
    ----------
    gradient
        ``G``: normalised velocity-gradient magnitude (0..1 over fluid cells).
    tke
        ``k``: normalised TKE (0..1 over fluid cells).
    proximity
        ``D``: blurred occupancy (0..1).
    """

    gradient: np.ndarray
    tke: np.ndarray
    proximity: np.ndarray


def challenge_terms(
    velocity: np.ndarray, k: np.ndarray, occupancy: np.ndarray, dx: float, sigma_m: float
) -> ChallengeTerms:
    """Normalised ``G``, ``k`` and ``D`` (see the module docstring); normalisation over fluid cells only.

    Parameters
    ----------
    velocity
        ``(3, nx, ny, nz)`` [m/s].
    k
        ``(nx, ny, nz)`` [m^2/s^2].
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings.
    dx
        Grid spacing [m].
    sigma_m
        Proximity kernel width [m].
    """
    u, kk, occ = _check_inputs(velocity, k, occupancy, dx)
    fluid = ~occ
    g = minmax_normalise(velocity_gradient_magnitude(u, float(dx)), fluid)
    kn = minmax_normalise(kk, fluid)
    return ChallengeTerms(gradient=g, tke=kn, proximity=proximity(occ, sigma_m, float(dx)))


def flight_challenge(
    velocity: np.ndarray,
    k: np.ndarray,
    occupancy: np.ndarray,
    dx: float,
    weights: ChallengeWeights | None = None,
) -> np.ndarray:
    """The flight challenge ``F`` per cell, float64 ``(nx, ny, nz)``; ``+inf`` in buildings.

    Parameters
    ----------
    velocity
        Time-averaged velocity ``(3, nx, ny, nz)`` [m/s] in the grid's frame.
    k
        Turbulent kinetic energy ``(nx, ny, nz)`` [m^2/s^2].
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings.
    dx
        Grid spacing [m].
    weights
        Metric weights; default :meth:`ChallengeWeights.informed`.

    Returns
    -------
    F, dimensionless cost per metre, ``>= w0`` on fluid cells (``G`` and ``k`` are min-max
    normalised over the fluid cells only, so values inside buildings never set the scale).

    Raises
    ------
    ValueError
        On NaN/Inf in ``velocity`` or ``k`` (the message names the field), bad shapes or dx.
    """
    w = weights if weights is not None else ChallengeWeights.informed()
    if not isinstance(w, ChallengeWeights):
        raise TypeError(f"weights must be a ChallengeWeights, got {type(w).__name__}")
    terms = challenge_terms(velocity, k, occupancy, dx, w.sigma_m)
    # G and k may leave [0, 1] inside buildings only; clip the fluid terms to be safe anyway
    flow = w.w2 * np.clip(terms.gradient, 0.0, 1.0) + np.clip(terms.tke, 0.0, 1.0)
    d = terms.proximity
    f = w.w1 * flow**2 + w.w3 * d + w.w4 * d * flow + w.w0
    f[np.asarray(occupancy, dtype=bool)] = np.inf
    return f
