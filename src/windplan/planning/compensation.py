"""Wind pre-compensation: command the vehicle off its path by the error the predicted wind will cause.

A position controller with an integral (:class:`windplan.flight.sim.IntegralSE3Control`, the
Crazyflie's PID) trims out a steady wind but lags behind every change of the aerodynamic force
along the flight; that lag is most of a flight's displacement in a city's or a wind tunnel's
wind. Knowing the wind along the planned curve ``r(t)``, the error is predictable: per axis
``e = x - r`` obeys ``z''' + (kd + D) z'' + kp z' + ki z = a(t) - a(0)``, ``z = int e dt``,
where ``a(t)`` is the aerodynamic acceleration of the vehicle at ``r(t)`` with its airspeed
``u(r(t)) - r'(t)`` (:meth:`windplan.challenge.vehicle.VehicleModel.disturbance`; ``a(0)`` is
trimmed by the integral while the vehicle hovers at the start). Commanding ``r - e`` instead of
``r`` puts the vehicle, to the loop's linear order, on ``r``. The command is a smooth curve
(the response of a third-order loop to the wind), flown as Poly4D pieces by a Crazyflie like
any trajectory; the plan keeps ``r`` as the path the flight is judged against. The command
starts and ends at rest where ``r`` does (the error starts at 0; the compensation fades out over
the last :data:`TAPER_S`).

Safety: the command is kept inside the corridor (the geofence is built from it) and at the
planner's clearance from buildings and the floor: around the parts of the flight where the full
compensation would leave either, it is faded out (:func:`compensated_command`), so a wrong wind
prediction never commands the vehicle closer to a wall than the plan's own path may go.
"""

from __future__ import annotations

import numpy as np
from scipy import signal
from scipy.interpolate import make_interp_spline

from windplan.challenge.vehicle import VehicleModel
from windplan.geometry.interpolate import trilinear
from windplan.geometry.scene import Box
from windplan.planning.errors import PlanningError
from windplan.planning.safety import ClearanceChecker
from windplan.planning.trajectory import Trajectory, inside

#: Sample rate [Hz] of the predicted error (the loop's bandwidth is a few rad/s).
RATE_HZ = 20.0
#: [s] the compensation fades to zero over the flight's last TAPER_S, so the command ends at rest at the goal;
#: a much shorter fade asks far more acceleration of the command than the plan does and spins the vehicle up.
TAPER_S = 2.0
#: [s] the ramps of the compensation's weight beside the parts of the flight where it is dropped for safety
#: (shorter ramps raise the mean angular velocity of the flight).
RAMP_S = 1.5


def predicted_error(trajectory: Trajectory, wind: np.ndarray, dx: float, origin: np.ndarray,
                    vehicle: VehicleModel) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(n,)`` [s] and the tracking error ``(n, 3)`` [m] the wind ``(3, nx, ny, nz)`` [m/s]
    will cause along ``trajectory`` (module docstring)."""
    w = np.asarray(wind, dtype=np.float64)
    if w.ndim != 4 or w.shape[0] != 3 or not np.all(np.isfinite(w)):
        raise PlanningError(f"the wind to compensate must be finite (3, nx, ny, nz), got shape {w.shape}")
    n = max(2, int(np.ceil(trajectory.duration * RATE_HZ)) + 1)
    t = np.linspace(0.0, trajectory.duration, n)
    r, v = trajectory.position(t), trajectory.velocity(t)
    u = trilinear(np.moveaxis(w, 0, -1), r, np.asarray(origin, float), float(dx))
    a = vehicle.disturbance((u - v).T)  # (3, n) [m/s^2]
    e = np.empty((n, 3))
    for i, poly in enumerate(vehicle.loop_polynomials()):
        _, e[:, i], _ = signal.lsim(signal.TransferFunction([1.0, 0.0], poly), a[i] - a[i, 0], t)
    return t, e


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def safety_fade(t: np.ndarray, unsafe_t: np.ndarray, window: float) -> np.ndarray:
    """The compensation's weight ``(n,)`` at the times ``t`` [s] around the unsafe times ``unsafe_t`` [s]: 0 within
    ``window`` [s] of any of them, 1 beyond ``window + RAMP_S``, a smoothstep ramp between (1 without any)."""
    if unsafe_t.size == 0:
        return np.ones(len(t))
    gap = np.min(np.abs(t[:, None] - unsafe_t[None, :]), axis=1)  # [s] to the nearest unsafe time
    return _smoothstep((gap - window) / RAMP_S)


def compensated_command(trajectory: Trajectory, wind: np.ndarray, *, dx: float, origin: np.ndarray,
                        vehicle: VehicleModel, checker: ClearanceChecker, corridor: Box | None
                        ) -> tuple[Trajectory | None, float]:
    """The command ``r - w(t) e(t)`` for ``trajectory`` and the mean weight kept, ``(None, 0)`` when no
    compensation is safe.

    ``w`` is 1 where the full command keeps the corridor and the clearance; around the times
    where it would not, ``w`` is 0 within a window that widens (0.25, 0.5, 1, 2 s) until the
    command is safe, with ``RAMP_S`` smoothstep ramps, so the vehicle is compensated everywhere
    else along the flight.
    """
    t, e = predicted_error(trajectory, wind, dx, origin, vehicle)
    r = trajectory.position(t)
    weight = _smoothstep((trajectory.duration - t) / TAPER_S)  # ends at rest at the goal, as the plan does
    rest = [(1, np.zeros(3)), (2, np.zeros(3))]
    unsafe_t = np.zeros(0)
    for window in (0.0, 0.25, 0.5, 1.0, 2.0):
        if unsafe_t.size:
            weight = np.minimum(weight, safety_fade(t, unsafe_t, window))
        cmd = r - weight[:, None] * e
        command = Trajectory(spline=make_interp_spline(t, cmd, k=5, bc_type=(rest, rest)), times=t, waypoints=cmd)
        times, dense = command.sample(max(command.duration / 2000, dx / 8))
        ok = checker.safe(dense)
        if corridor is not None:  # with the trajectory's own tolerance (fit_trajectory: dx / 8)
            ok &= inside(corridor, dense, dx / 8)
        if bool(np.all(ok)):
            return command, float(weight.mean())
        unsafe_t = np.concatenate([unsafe_t, times[~ok]])
    return None, 0.0
