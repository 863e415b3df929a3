"""The paper's flight scores, computed from flight logs.

Per flight (one trial), on the log's own clock (``t`` from the trajectory start):

``mean_displacement_m``
    Mean over samples of ``|p(t) - p_target(t)|`` [m]: flown and target position at the same
    time index, as the paper measures tracking.
``mean_angular_velocity_rad_s``
    Mean over samples of ``|omega(t)|`` [rad/s], the body rates (the gyro's).
``accumulated_challenge``
    Line integral of the flight challenge F along the *flown* positions,
    ``sum_i 0.5 (F(p_i) + F(p_{i+1})) |p_{i+1} - p_i|`` [m x cost unit], F looked up in the cell
    containing each sample (nearest cell outside the grid). F is the CFD challenge field with
    the informed weights, whichever source planned the flight, so plans are comparable. A
    sample inside a building (F = inf) counts as the worst fluid cell and is counted in
    ``samples_in_buildings``.
``contacts``
    Separate touches of a building or the floor (``contact`` events of the log).

The cumulative curves (:func:`cumulative`) are the running time integrals of displacement
[m s] and angular velocity [rad] and the running challenge integral, against flight time:
the paper's cumulative figure.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from windplan.conventions import cell_index
from windplan.flight.errors import FlightError
from windplan.flight.log import FlightLog

SCALARS = ("mean_displacement_m", "max_displacement_m", "mean_angular_velocity_rad_s", "accumulated_challenge",
           "contacts", "duration_s")


def _challenge_at(challenge: np.ndarray, points: np.ndarray, dx: float, origin: np.ndarray) -> tuple[np.ndarray, int]:
    """F at the cells containing ``points`` ``(n, 3)``; inf replaced by the worst finite value, and how many were inf."""
    c = np.asarray(challenge, dtype=np.float64)
    finite = np.isfinite(c)
    if not finite.any():
        raise FlightError("the challenge field has no finite (fluid) cell")
    idx = cell_index(points, origin, dx, c.shape)
    values = c[idx[:, 0], idx[:, 1], idx[:, 2]]
    inside = ~np.isfinite(values)
    values = np.where(inside, c[finite].max(), values)
    return values, int(inside.sum())


def _running(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Trapezoidal running integral of per-sample ``values`` with per-interval ``weights`` (dt or ds)."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * weights)])


def _path_lengths(log: FlightLog) -> np.ndarray:
    return np.linalg.norm(np.diff(log.position, axis=0), axis=1)


def cumulative(log: FlightLog, challenge: np.ndarray, dx: float, origin: np.ndarray) -> dict[str, np.ndarray]:
    """Running integrals against ``t``: ``displacement`` [m s], ``angular_velocity`` [rad], ``challenge`` [m x cost]."""
    disp = np.linalg.norm(log.position - log.target, axis=1)
    rate = np.linalg.norm(log.angular_velocity, axis=1)
    f, _ = _challenge_at(challenge, log.position, dx, origin)
    dt = np.diff(log.t)
    return {"t": log.t, "displacement": _running(disp, dt), "angular_velocity": _running(rate, dt),
            "challenge": _running(f, _path_lengths(log))}


def score_flight(log: FlightLog, challenge: np.ndarray, dx: float, origin: np.ndarray) -> dict[str, Any]:
    """The scores of one flight (see the module docstring)."""
    if len(log) < 2:
        raise FlightError(f"a flight log needs at least two samples to score, got {len(log)}")
    if np.ndim(challenge) != 3:
        raise FlightError(f"the challenge field must be (nx, ny, nz), got {np.shape(challenge)}")
    disp = np.linalg.norm(log.position - log.target, axis=1)
    f, inside = _challenge_at(challenge, log.position, dx, origin)
    return {
        "trial": log.meta.get("trial"),
        "seed": log.meta.get("seed"),
        "mean_displacement_m": float(disp.mean()),
        "max_displacement_m": float(disp.max()),
        "mean_angular_velocity_rad_s": float(np.linalg.norm(log.angular_velocity, axis=1).mean()),
        "accumulated_challenge": float(_running(f, _path_lengths(log))[-1]),
        "contacts": log.contacts,
        "samples_in_buildings": inside,
        "duration_s": float(log.t[-1] - log.t[0]),
        "completed": log.completed,
    }


def summarise(scores: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and standard deviation over trials of each scalar score, the trial count and how many completed."""
    if not scores:
        raise FlightError("no flights to summarise")
    out: dict[str, Any] = {"trials": len(scores), "completed": int(sum(bool(s["completed"]) for s in scores))}
    for key in SCALARS:
        values = np.array([s[key] for s in scores], dtype=float)
        out[key] = float(values.mean())
        out[f"{key}_std"] = float(values.std(ddof=1)) if len(values) > 1 else 0.0
    out["contacts_total"] = int(sum(s["contacts"] for s in scores))
    return out
