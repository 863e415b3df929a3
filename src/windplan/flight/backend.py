"""The flight backends' one interface, and the null backend (perfect tracking).

A backend flies a :class:`~windplan.planning.Plan` and returns a
:class:`~windplan.flight.log.FlightLog`::

    log = backend.fly(plan, trial=0, seed=1234)

``trial`` numbers the repeat of the same plan, ``seed`` drives everything random in it
(the simulator's turbulence). Backends check the plan against their geofence before moving.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from windplan.conventions import GRAVITY
from windplan.flight.geofence import DEFAULT_MARGIN_M, Geofence
from windplan.flight.log import FlightLog
from windplan.planning import Plan


class FlightBackend(Protocol):
    """Flies plans: ``null`` (perfect tracking), ``sim`` (rotorpy in the CFD wind), ``cflib`` (a Crazyflie)."""

    name: str

    def fly(self, plan: Plan, *, trial: int, seed: int) -> FlightLog: ...


def log_clock(duration: float, rate_hz: float) -> np.ndarray:
    """Sample times [s] from 0 to ``duration`` inclusive at ``rate_hz``."""
    n = int(np.floor(duration * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    return t if t[-1] >= duration - 1e-9 else np.append(t, duration)


def resample(t: np.ndarray, ts: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Columns of ``values`` ``(n, m)`` sampled at times ``ts`` (increasing), linearly interpolated at ``t``
    (held at the end values outside ``[ts[0], ts[-1]]``)."""
    return np.column_stack([np.interp(t, ts, values[:, j]) for j in range(values.shape[1])]).reshape(len(t), -1)


def resample_attitude(t: np.ndarray, ts: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Quaternions ``(n, 4)`` (x, y, z, w) at times ``ts`` slerped at ``t`` (held outside), ``(len(t), 4)``."""
    rot = Rotation.from_quat(quat)
    if len(ts) == 1:
        return rot[np.zeros(len(t), int)].as_quat()
    return Slerp(ts, rot)(np.clip(t, ts[0], ts[-1])).as_quat()


def flat_attitude(acceleration: np.ndarray, yaw: float = 0.0) -> Rotation:
    """Attitude a quadrotor needs for ``acceleration`` ``(n, 3)`` [m/s^2] (differential flatness).

    The thrust axis is along ``a + g e_z``; with yaw ``yaw`` [rad] the body x axis is the
    heading projected onto the plane normal to it.
    """
    thrust = np.asarray(acceleration, float) + np.array([0.0, 0.0, GRAVITY])
    z_b = thrust / np.linalg.norm(thrust, axis=1, keepdims=True)
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y_b = np.cross(z_b, heading)
    y_b /= np.linalg.norm(y_b, axis=1, keepdims=True)
    x_b = np.cross(y_b, z_b)
    return Rotation.from_matrix(np.stack([x_b, y_b, z_b], axis=2))


def body_rates(attitude: Rotation, t: np.ndarray) -> np.ndarray:
    """Body angular velocity [rad/s] ``(n, 3)`` of a sampled attitude (central differences)."""
    if len(t) < 2:
        return np.zeros((len(t), 3))
    steps = (attitude[:-1].inv() * attitude[1:]).as_rotvec() / np.diff(t)[:, None]
    rates = np.empty((len(t), 3))
    rates[0], rates[-1] = steps[0], steps[-1]
    rates[1:-1] = 0.5 * (steps[:-1] + steps[1:])
    return rates


class NullBackend:
    """Perfect tracking: the vehicle is exactly on what it is commanded (the plan's
    :attr:`~windplan.planning.Plan.reference`: its Poly4D pieces when it has them), with the
    attitude flatness implies, in still air.

    The reference for scoring (zero displacement, or for a wind-compensated plan the
    compensation itself: the offset a perfect tracker without wind would fly) and the backend
    of the tests.
    """

    name = "null"

    def __init__(self, *, log_rate_hz: float = 100.0, geofence_margin_m: float = DEFAULT_MARGIN_M) -> None:
        self.log_rate_hz = float(log_rate_hz)
        self.geofence_margin_m = float(geofence_margin_m)

    def fly(self, plan: Plan, *, trial: int = 0, seed: int = 0) -> FlightLog:
        Geofence.for_plan(plan, self.geofence_margin_m).check_plan(plan)
        traj = plan.reference
        t = log_clock(traj.duration, self.log_rate_hz)
        pos, vel, acc = traj.position(t), traj.velocity(t), traj.derivative(t, 2)
        att = flat_attitude(acc)
        return FlightLog(t=t, position=pos, velocity=vel, attitude=att.as_quat(), angular_velocity=body_rates(att, t),
                         target=plan.target.position(t), meta={"backend": self.name, "trial": trial, "seed": seed,
                                                  "log_rate_hz": self.log_rate_hz, "completed": True})
