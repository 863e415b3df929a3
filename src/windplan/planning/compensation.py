"""Wind pre-compensation: command the vehicle off its path by the error the predicted wind will cause.

A position controller with an integral (:class:`windplan.flight.sim.IntegralSE3Control`, the
Crazyflie's PID) trims out a steady wind but lags behind every change of the aerodynamic force
along the flight; that lag is most of a flight's displacement in a city's or a wind tunnel's
wind. Knowing the wind along the planned curve ``r(t)`` and the vehicle, the error is
predictable, and commanding ``r - e`` instead of ``r`` puts the vehicle on ``r``.

The error is predicted by a **rollout** (:func:`compensated_command`, the default ``model``):
the planner flies its nominal vehicle model (:class:`windplan.challenge.dynamics.Airframe`: the
rigid body, rotors, drag and lift, the controller with its clamped integral, the simulator's
equations) along the command in the **mean** wind it plans on, without gusts, and corrects the
command by the flown error, a few times (iterative learning control on the model):

    c_0 = r,   c_{k+1} = c_k - w (G * (x_k - r)),

``x_k`` the rollout of ``c_k``, ``G *`` a Gaussian smoothing over :data:`SMOOTHING_S` (the command
follows the loop's bandwidth, not the attitude loop's ripple; unsmoothed corrections raised the
angular velocity), sampled at :data:`KNOT_HZ`, ``w`` the weight below. Every nonlinearity the
model has is in the prediction: the airspeed of the vehicle's own motion (``u(r(t)) - r'(t)``,
so the heading matters), the tilt that turns rotor-axis inflow and lift into the horizontal, the
rotor speed, the integral's anti-windup clamp. It knows nothing the planner does not: its
vehicle is the nominal one, its wind the plan's source.

``model="linear"`` is the previous prediction, kept for the measured comparison
(docs/flight_challenge.md): per axis ``e = x - r`` obeys ``z''' + (kd + D) z'' + kp z' + ki z = a(t) - a(0)``,
``z = int e dt``, where ``a(t)`` is the aerodynamic acceleration of the vehicle at ``r(t)`` with its
airspeed ``u(r(t)) - r'(t)`` (:meth:`windplan.challenge.vehicle.VehicleModel.disturbance`; ``a(0)`` is
trimmed by the integral while the vehicle hovers at the start), :func:`predicted_error`: the
loop the vehicle-aware challenge's variation term is derived from.

The command is a smooth curve, flown as Poly4D pieces by a Crazyflie like any trajectory; the
plan keeps ``r`` as the path the flight is judged against. The command starts and ends at rest
where ``r`` does (the correction ramps in over :data:`RAMP_IN_S` and fades out over the last
:data:`TAPER_S`).

Safety: the command is kept inside the corridor (the geofence is built from it) and at the
planner's clearance from buildings and the floor, checked as :func:`~windplan.planning.trajectory.fit_trajectory`
checks the path (:func:`~windplan.planning.trajectory.curve_safety`: samples ``dx / 8`` metres
apart, with the sampling margin): around the parts of the flight where the full compensation
would leave either, it is faded out (:func:`safety_fade`), so a wrong wind prediction never
commands the vehicle closer to a wall than the plan's own path may go.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import signal
from scipy.interpolate import make_interp_spline
from scipy.ndimage import gaussian_filter1d, minimum_filter1d, uniform_filter1d

from windplan.challenge.dynamics import Airframe
from windplan.challenge.spec import COMPENSATION_MODELS
from windplan.challenge.vehicle import VehicleModel
from windplan.geometry.interpolate import trilinear
from windplan.geometry.scene import Box
from windplan.planning.errors import PlanningError
from windplan.planning.safety import ClearanceChecker
from windplan.planning.trajectory import Trajectory, curve_safety, inside

#: Sample rate [Hz] of the linear prediction and of the command's spline (the loop's bandwidth is a few rad/s).
RATE_HZ = 20.0
#: [Hz] knots of the rollout's correction ...
KNOT_HZ = 5.0
#: [s] ... smoothed by a Gaussian of this standard deviation (both chosen on scenarios 1 and 2: 5 Hz and 0.2 s kept
#: the displacement of 20 Hz without smoothing and the angular velocity of the uncompensated plan).
SMOOTHING_S = 0.2
#: Rounds of the rollout's correction (the fourth changes the command by millimetres).
ROUNDS = 4
#: [s] the correction ramps in over the first RAMP_IN_S (the vehicle starts at rest on the start point).
RAMP_IN_S = 0.25
#: [Hz] the rollout's integration rate: the simulator's (windplan.flight.sim, 500 Hz: 100 Hz chatters).
ROLLOUT_HZ = 500.0
#: [s] the rollout hovers this long at the start before the trajectory, as the simulator does (SimBackend.settle_s).
SETTLE_S = 2.0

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
    w = _check_wind(wind)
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


def _check_wind(wind: np.ndarray) -> np.ndarray:
    w = np.asarray(wind, dtype=np.float64)
    if w.ndim != 4 or w.shape[0] != 3 or not np.all(np.isfinite(w)):
        raise PlanningError(f"the wind to compensate must be finite (3, nx, ny, nz), got shape {w.shape}")
    return w


def _curve(t: np.ndarray, points: np.ndarray) -> Trajectory:
    rest = [(1, np.zeros(3)), (2, np.zeros(3))]
    return Trajectory(spline=make_interp_spline(t, points, k=5, bc_type=(rest, rest)), times=t, waypoints=points)


def _samples(duration: float, rate: float) -> np.ndarray:
    return np.linspace(0.0, duration, max(2, int(np.ceil(duration * rate))) + 1)


def rollout_correction(trajectory: Trajectory, wind: np.ndarray, dx: float, origin: np.ndarray, vehicle: VehicleModel,
                       weight: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """The correction ``e`` [m] (times ``(n,)`` -> ``(n, 3)``) that the command ``r - w e`` needs for the nominal
    vehicle to fly ``r`` in the mean ``wind`` ``(3, nx, ny, nz)`` [m/s] (module docstring), ``w = weight(t)``."""
    model = Airframe.nominal(vehicle)
    grid = np.moveaxis(_check_wind(wind), 0, -1)
    duration = trajectory.duration
    dt = 1.0 / ROLLOUT_HZ
    t_ref = np.arange(-round(SETTLE_S * ROLLOUT_HZ), int(np.ceil(duration * ROLLOUT_HZ - 1e-9)) + 1) * dt
    on = t_ref >= 0
    r_on = trajectory.position(np.clip(t_ref[on], 0.0, duration))
    knots = _samples(duration, KNOT_HZ)
    samples = _samples(duration, RATE_HZ)
    w_samples = weight(samples)
    correction = np.zeros((len(knots), 3))

    def at(t: np.ndarray, values: np.ndarray) -> np.ndarray:
        return make_interp_spline(knots, values, k=min(3, len(knots) - 1))(np.clip(t, 0.0, duration))

    for _ in range(ROUNDS):
        command = _curve(samples, trajectory.position(samples) - w_samples[:, None] * at(samples, correction))
        ref = np.stack([command.derivative(t_ref, order) for order in range(3)], axis=1)
        flown = model.rollout(ref, grid, dx, origin, dt)[on]
        if not np.all(np.isfinite(flown)):
            break  # the model diverged: keep the last correction
        error = gaussian_filter1d(flown - r_on, SMOOTHING_S * ROLLOUT_HZ, axis=0, mode="nearest")
        step = np.stack([np.interp(knots, t_ref[on], error[:, i]) for i in range(3)], axis=1)
        correction = correction + step
        if float(np.abs(step).max()) < 1e-4:  # [m]: converged
            break
    return lambda t: at(np.asarray(t, float), correction)


def safe_weight(r: np.ndarray, e: np.ndarray, weight: np.ndarray, checker: ClearanceChecker, corridor: Box | None,
                spacing_m: float) -> np.ndarray:
    """The largest weights ``(n,)`` (at most ``weight``, in steps of 0.1) with which the command points
    ``r - w e`` keep the clearance (plus the sampling margin of points ``spacing_m`` [m] apart) and the corridor."""
    levels = np.linspace(1.0, 0.0, 11)
    points = r[:, None, :] - (levels[None, :, None] * weight[:, None, None]) * e[:, None, :]
    ok = checker.safe(points.reshape(-1, 3), checker.sampling_margin(spacing_m)).reshape(len(r), len(levels))
    if corridor is not None:
        ok &= inside(corridor, points, checker.dx / 8)
    ok[:, -1] = True  # the plan's own path is safe (fit_trajectory)
    # the largest level below which every level is safe too: the command never crosses an unsafe stretch
    first_bad = np.where(~ok[:, ::-1].cumprod(axis=1).astype(bool), 0, 1).sum(axis=1)
    return weight * levels[::-1][np.maximum(first_bad - 1, 0)]


def smooth_below(bound: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """A smooth profile ``(n,)`` at or below ``bound`` ``(n,)`` at the evenly spaced times ``t`` [s]: the minimum over
    ``window_s`` then the mean over ``window_s`` (each mean is over minima of windows that hold its own time)."""
    if len(t) < 2:
        return bound.copy()
    half = max(1, round(0.5 * window_s / (t[1] - t[0])))
    low = minimum_filter1d(bound, 2 * half + 1, mode="nearest")
    return uniform_filter1d(low, 2 * half + 1, mode="nearest")


def compensated_command(trajectory: Trajectory, wind: np.ndarray, *, dx: float, origin: np.ndarray,
                        vehicle: VehicleModel, checker: ClearanceChecker, corridor: Box | None,
                        model: str = "rollout") -> tuple[Trajectory | None, float]:
    """The command ``r - w(t) e(t)`` for ``trajectory`` and the mean weight kept, ``(None, 0)`` when no
    compensation is safe; ``e`` by the nominal vehicle's rollout or the linear loop (``model``, module docstring).

    ``w`` is 1 where the full command keeps the corridor and the clearance (ramping in over
    :data:`RAMP_IN_S` for the rollout, out over the last :data:`TAPER_S`); around the times where
    it would not, ``w`` is 0 within a window that widens (0.25, 0.5, 1, 2 s) until the command is
    safe, with ``RAMP_S`` smoothstep ramps, so the vehicle is compensated everywhere else along
    the flight.
    """
    if model not in COMPENSATION_MODELS:
        raise PlanningError(f"unknown compensation model {model!r}; choose one of {list(COMPENSATION_MODELS)}")
    duration = trajectory.duration

    def ends(t: np.ndarray) -> np.ndarray:  # the command starts and ends at rest where the plan does
        ramp_in = _smoothstep(t / RAMP_IN_S) if model == "rollout" else 1.0
        return _smoothstep((duration - t) / TAPER_S) * ramp_in

    if model == "rollout":
        t = _samples(duration, RATE_HZ)
        e = rollout_correction(trajectory, wind, dx, np.asarray(origin, float), vehicle, ends)(t)
    else:
        t, e = predicted_error(trajectory, wind, dx, origin, vehicle)
    r = trajectory.position(t)
    weight = ends(t)
    if model == "rollout":  # as much of the correction as the clearance and the corridor allow, smoothly
        spacing = float(np.linalg.norm(np.diff(r, axis=0), axis=1).max()) if len(r) > 1 else 0.0
        weight = smooth_below(safe_weight(r, e, weight, checker, corridor, spacing), t, RAMP_S)
    unsafe_t = np.zeros(0)
    for window in (0.0, 0.25, 0.5, 1.0, 2.0):
        if unsafe_t.size:
            weight = np.minimum(weight, safety_fade(t, unsafe_t, window))
        command = _curve(t, r - weight[:, None] * e)
        times, ok = curve_safety(command, checker, corridor)  # the check fit_trajectory makes of the path
        if bool(np.all(ok)):
            return command, float(weight.mean())
        unsafe_t = np.concatenate([unsafe_t, times[~ok]])
    return None, 0.0
