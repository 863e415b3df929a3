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
planner's clearance from buildings and the floor: where the full compensation would leave
either, it is scaled down (halved up to four times, then dropped), so a wrong wind prediction
never commands the vehicle closer to a wall than the plan's own path may go.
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
from windplan.planning.trajectory import Trajectory

#: Sample rate [Hz] of the predicted error (the loop's bandwidth is a few rad/s).
RATE_HZ = 20.0
#: [s] the compensation fades to zero over the flight's last TAPER_S, so the command ends at rest at the goal.
#: Measured on scenario 1: a 0.5 s fade asks up to 4 m/s^2 of the command (5x the plan's) and doubles the
#: mean angular velocity; 2 s keeps both near the plan's at the same displacement.
TAPER_S = 2.0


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


def compensated_command(trajectory: Trajectory, wind: np.ndarray, *, dx: float, origin: np.ndarray,
                        vehicle: VehicleModel, checker: ClearanceChecker, corridor: Box | None
                        ) -> tuple[Trajectory | None, float]:
    """The command ``r - s e`` for ``trajectory`` and the share ``s`` of the predicted error kept
    (1, or less where the full command would leave the corridor or the clearance); ``(None, 0)``
    when no share is safe."""
    t, e = predicted_error(trajectory, wind, dx, origin, vehicle)
    r = trajectory.position(t)
    # the command ends at rest at the goal, as the plan does: the compensation fades out over the last TAPER_S
    x = np.clip((trajectory.duration - t) / TAPER_S, 0.0, 1.0)
    e = e * (x * x * (3.0 - 2.0 * x))[:, None]
    rest = [(1, np.zeros(3)), (2, np.zeros(3))]
    for share in (1.0, 0.5, 0.25, 0.125, 0.0625):
        cmd = r - share * e
        command = Trajectory(spline=make_interp_spline(t, cmd, k=5, bc_type=(rest, rest)), times=t, waypoints=cmd)
        _, dense = command.sample(max(command.duration / 2000, dx / 8))
        inside = corridor is None or bool(np.all(corridor.contains(dense)))
        if inside and bool(np.all(checker.safe(dense))):
            return command, share
    return None, 0.0
