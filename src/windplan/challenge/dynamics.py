"""The multirotor's equations of motion and its position loop, compiled: what the planner rolls out and the simulator flies.

rotorpy's ``Multirotor`` (``aero=True``, ``control_abstraction="cmd_motor_speeds"``, no ground
model) under rotorpy's ``SE3Control`` with the simulator's position integral
(:class:`windplan.flight.sim.IntegralSE3Control`), transcribed into numba-compiled functions:

* :func:`state_derivative`: ``Multirotor._s_dot_fn`` with ``compute_body_wrench`` (rotor thrust
  and translational lift, rotor drag, parasitic drag, flapping and yaw moments, the motor lag,
  quaternion kinematics; the quaternion normalised before it becomes a rotation, as scipy's
  ``Rotation.from_quat`` does);
* :func:`rk45_step`: ``solve_ivp(method="RK45", first_step=dt)`` over one step, scipy's
  adaptive Dormand-Prince loop with its default tolerances (rtol 1e-3, atol 1e-6), safety
  factor and step-size rules, its Butcher tableau read from scipy itself; then the
  quaternion renormalisation and rotor-speed clip of ``Multirotor.step``;
* :func:`se3_motor_speeds`: ``SE3Control.update``'s motor speeds;
* :func:`control_step`: one step of the loop (the clamped position integral, the tilt limit, the
  controller, the dynamics), which the simulator's compiled flight (:func:`fly_nominal`: the wind
  with its OU gusts, the step, the fail-safe checks, for a flight without fail-safe) and the
  planner's rollout (:meth:`Airframe.rollout`: the mean wind only) both take. They live in one
  module because numba's cache of a compiled function is invalidated by its own file only.

:class:`Airframe` packs a :class:`~windplan.challenge.vehicle.VehicleModel` into the arrays the
kernels read (:meth:`Airframe.nominal` the vehicle's own, the controller's allocation computed
as ``SE3Control`` computes it) and rolls the vehicle out along a reference in a mean wind
(:meth:`Airframe.rollout`: the wind-compensation's model, :mod:`windplan.planning.compensation`).
``tests/flight/test_dynamics.py`` checks a step, the wrench and the controller against rotorpy
to 1e-12 and a whole flight in the CFD wind against rotorpy's own engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from windplan.challenge.turbulence import eddy_time_scale, gust_length
from windplan.challenge.vehicle import VehicleModel
from windplan.conventions import GRAVITY
from windplan.geometry.interpolate import _trilinear

#: scipy's RK45 step-size rules (``scipy.integrate._ivp.rk``).
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_RTOL = 1e-3
_ATOL = 1e-6


def _tableau() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Dormand-Prince coefficients as scipy's RK45 holds them (so both integrate alike)."""
    from scipy.integrate import RK45

    return (np.asarray(RK45.A, float), np.asarray(RK45.B, float), np.asarray(RK45.C, float),
            np.asarray(RK45.E, float))


@njit(cache=True)
def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(3, 3)`` (body to world) of the quaternion ``(x, y, z, w)``, normalised first
    (scipy's ``Rotation.from_quat(q).as_matrix()``, without building a ``Rotation``)."""
    n = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    x, y, z, w = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    r = np.empty((3, 3))
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - z * w)
    r[0, 2] = 2 * (x * z + y * w)
    r[1, 0] = 2 * (x * y + z * w)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - x * w)
    r[2, 0] = 2 * (x * z - y * w)
    r[2, 1] = 2 * (y * z + x * w)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    return r


@njit(cache=True)
def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def body_wrench(w: np.ndarray, rotor_speeds: np.ndarray, airspeed_b: np.ndarray, p: np.ndarray,
                geometry: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame force [N] and moment [N m]: ``Multirotor.compute_body_wrench`` with ``aero=True``.

    ``p`` packs the scalar parameters (see :func:`pack_parameters`), ``geometry`` is ``(n, 3)``
    rotor positions [m], ``directions`` ``(n,)`` spin signs.
    """
    k_eta, k_m, k_d, k_z, k_h, k_flap = p[0], p[1], p[2], p[3], p[4], p[5]
    c_dx, c_dy, c_dz = p[6], p[7], p[8]
    speed = np.sqrt(airspeed_b[0] ** 2 + airspeed_b[1] ** 2 + airspeed_b[2] ** 2)
    force = np.array([-speed * c_dx * airspeed_b[0], -speed * c_dy * airspeed_b[1], -speed * c_dz * airspeed_b[2]])
    moment = np.zeros(3)
    for i in range(geometry.shape[0]):
        r = geometry[i]
        local = airspeed_b + _cross(w, r)
        om = rotor_speeds[i]
        f = np.array([-om * k_d * local[0], -om * k_d * local[1],
                      k_eta * om * om - om * k_z * local[2] + k_h * (local[0] ** 2 + local[1] ** 2)])
        force += f
        moment += _cross(r, f)
        # flapping moment -k_flap om (local x e_z) and the rotor's drag torque about z
        moment[0] += -k_flap * om * local[1]
        moment[1] += k_flap * om * local[0]
        moment[2] += directions[i] * k_m * om * om
    return force, moment


@njit(cache=True)
def state_derivative(s: np.ndarray, cmd: np.ndarray, p: np.ndarray, geometry: np.ndarray, directions: np.ndarray,
                     inertia: np.ndarray, inv_inertia: np.ndarray) -> np.ndarray:
    """``Multirotor._s_dot_fn``: the derivative of the 20-vector (x, v, q, w, wind, rotor speeds)."""
    mass, g, tau_m = p[9], p[10], p[11]
    q = s[6:10]
    w = s[10:13]
    rot = rotation_matrix(q)
    out = np.zeros(s.size)
    out[0:3] = s[3:6]
    out[16:] = (cmd - s[16:]) / tau_m
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    out[6] = 0.5 * (q3 * w[0] - q2 * w[1] + q1 * w[2])
    out[7] = 0.5 * (q2 * w[0] + q3 * w[1] - q0 * w[2])
    out[8] = 0.5 * (-q1 * w[0] + q0 * w[1] + q3 * w[2])
    out[9] = 0.5 * (-q0 * w[0] - q1 * w[1] - q2 * w[2])
    airspeed_b = rot.T @ (s[3:6] - s[13:16])
    force_b, moment_b = body_wrench(w, s[16:], airspeed_b, p, geometry, directions)
    force = rot @ force_b
    out[3] = force[0] / mass
    out[4] = force[1] / mass
    out[5] = (force[2] - mass * g) / mass
    out[10:13] = inv_inertia @ (moment_b - _cross(w, inertia @ w))
    return out


@njit(cache=True)
def rk45_step(s: np.ndarray, cmd: np.ndarray, dt: float, p: np.ndarray, geometry: np.ndarray,
              directions: np.ndarray, inertia: np.ndarray, inv_inertia: np.ndarray, a: np.ndarray,
              b: np.ndarray, c: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``Multirotor.step`` for constant motor commands ``cmd`` (already clipped): scipy's adaptive
    RK45 from 0 to ``dt`` starting at the full step, then the quaternion renormalised and the
    rotor speeds clipped. Returns the new 20-vector."""
    n = s.size
    stages = b.size
    k = np.zeros((stages + 1, n))
    t = 0.0
    y = s.copy()
    f = state_derivative(y, cmd, p, geometry, directions, inertia, inv_inertia)
    h_abs = dt
    while t < dt:
        min_step = 10.0 * np.abs(np.nextafter(t, np.inf) - t)
        h_abs = max(h_abs, min_step)
        rejected = False
        while True:
            t_new = t + h_abs
            t_new = min(t_new, dt)
            h = t_new - t
            h_abs = np.abs(h)
            k[0] = f
            for st in range(1, stages):
                dy = np.zeros(n)
                for j in range(st):
                    dy += k[j] * a[st, j]
                k[st] = state_derivative(y + dy * h, cmd, p, geometry, directions, inertia, inv_inertia)
            acc = np.zeros(n)
            for j in range(stages):
                acc += k[j] * b[j]
            y_new = y + h * acc
            f_new = state_derivative(y_new, cmd, p, geometry, directions, inertia, inv_inertia)
            k[stages] = f_new
            err = np.zeros(n)
            for j in range(stages + 1):
                err += k[j] * e[j]
            total = 0.0
            for i in range(n):
                scale = _ATOL + max(np.abs(y[i]), np.abs(y_new[i])) * _RTOL
                total += (err[i] * h / scale) ** 2
            norm = np.sqrt(total / n)
            if norm < 1:
                factor = _MAX_FACTOR if norm == 0 else min(_MAX_FACTOR, _SAFETY * norm ** -0.2)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(_MIN_FACTOR, _SAFETY * norm ** -0.2)
            rejected = True
            if h_abs < min_step:
                raise RuntimeError("RK45 step size too small")
        t = t_new
        y = y_new
        f = f_new
    y[6:10] /= np.sqrt(y[6] ** 2 + y[7] ** 2 + y[8] ** 2 + y[9] ** 2)
    y[16:] = np.minimum(np.maximum(y[16:], p[12]), p[13])
    return y


@njit(cache=True)
def se3_motor_speeds(x: np.ndarray, v: np.ndarray, q: np.ndarray, w: np.ndarray, ref: np.ndarray, yaw: float,
                     yaw_dot: float, gains: np.ndarray, mass: float, g: float, k_eta: float, inertia: np.ndarray,
                     tm_to_f: np.ndarray) -> np.ndarray:
    """``SE3Control.update``'s ``cmd_motor_speeds`` [rad/s]: ``ref`` is ``(3, 3)`` position, velocity and
    acceleration set-points; ``gains`` ``(8,)`` kp_pos (3), kd_pos (3), kp_att, kd_att."""
    f_des = mass * (-gains[0:3] * (x - ref[0]) - gains[3:6] * (v - ref[1]) + ref[2] + np.array([0.0, 0.0, g]))
    rot = rotation_matrix(q)
    u1 = f_des[0] * rot[0, 2] + f_des[1] * rot[1, 2] + f_des[2] * rot[2, 2]
    b3 = f_des / np.sqrt(f_des[0] ** 2 + f_des[1] ** 2 + f_des[2] ** 2)
    c1 = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    b2 = _cross(b3, c1)
    b2 = b2 / np.sqrt(b2[0] ** 2 + b2[1] ** 2 + b2[2] ** 2)
    b1 = _cross(b2, b3)
    r_des = np.empty((3, 3))
    r_des[:, 0] = b1
    r_des[:, 1] = b2
    r_des[:, 2] = b3
    s_err = 0.5 * (r_des.T @ rot - rot.T @ r_des)
    att_err = np.array([-s_err[1, 2], s_err[0, 2], -s_err[0, 1]])
    w_err = w - np.array([0.0, 0.0, yaw_dot])
    u2 = inertia @ (-gains[6] * att_err - gains[7] * w_err) + _cross(w, inertia @ w)
    tm = np.array([u1, u2[0], u2[1], u2[2]])
    speeds = (tm_to_f @ tm) / k_eta
    return np.sign(speeds) * np.sqrt(np.abs(speeds))


@njit(cache=True)
def tilt_excess(x: np.ndarray, v: np.ndarray, target: np.ndarray, gains: np.ndarray, g: float) -> np.ndarray:
    """``(3,)`` [m/s^2]: what to add to the set-point acceleration ``target[2]`` so that ``SE3Control``'s commanded
    thrust (``-kp e - kd e' + a + g``) leans at most ``atan(gains[8])`` from the vertical, its vertical part kept
    (as PX4's position controller limits the tilt, ``MPC_TILTMAX_AIR``): the horizontal part is scaled down. Without
    it a vehicle asked for more side force than its thrust gives leans past the point where it holds its height."""
    acc = -gains[0:3] * (x - target[0]) - gains[3:6] * (v - target[1]) + target[2]
    up = max(acc[2] + g, 0.1 * g)
    side = np.sqrt(acc[0] ** 2 + acc[1] ** 2)
    out = np.zeros(3)
    limit = gains[8] * up
    if side > limit:
        out[0] = acc[0] * (limit / side - 1.0)
        out[1] = acc[1] * (limit / side - 1.0)
    out[2] = up - (acc[2] + g)
    return out


@njit(cache=True)
def control_step(y: np.ndarray, integral: np.ndarray, ref: np.ndarray, dt: float, ki: np.ndarray, bound: np.ndarray,
                 gains: np.ndarray, mass: float, g: float, k_eta: float, c_inertia: np.ndarray, tm_to_f: np.ndarray,
                 p: np.ndarray, geometry: np.ndarray, directions: np.ndarray, inertia: np.ndarray,
                 inv_inertia: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, e: np.ndarray) -> np.ndarray:
    """One step of the loop from the 20-vector ``y`` (its wind slot already set) towards the set-point ``ref``
    ``(3, 3)`` (position, velocity, acceleration): the clamped position integral ``integral`` ``(3,)`` is updated in
    place, the commanded tilt limited (:func:`tilt_excess`, when ``gains`` has a ninth entry > 0), the controller's
    motor speeds (its ``gains``, ``mass``, ``k_eta``, ``c_inertia`` and allocation ``tm_to_f``) clipped, and the
    body's dynamics (``p``, rotors, ``inertia``) integrated over ``dt``; returns the new ``y``."""
    x = y[0:3]
    for ax in range(3):
        integral[ax] = min(max(integral[ax] + (x[ax] - ref[0, ax]) * dt, -bound[ax]), bound[ax])
    target = ref.copy()
    target[2] = ref[2] - ki * integral
    if gains.size > 8 and gains[8] > 0:
        target[2] = target[2] + tilt_excess(x, y[3:6], target, gains, g)
    cmd = se3_motor_speeds(x, y[3:6], y[6:10], y[10:13], target, 0.0, 0.0, gains, mass, g, k_eta, c_inertia, tm_to_f)
    cmd = np.minimum(np.maximum(cmd, p[12]), p[13])
    return rk45_step(y, cmd, dt, p, geometry, directions, inertia, inv_inertia, a, b, c, e)


@njit(cache=True)
def _rollout(s0: np.ndarray, integral0: np.ndarray, ref: np.ndarray, dt: float, ki: np.ndarray, bound: np.ndarray,
             gains: np.ndarray, mass: float, g: float, k_eta: float, c_inertia: np.ndarray, tm_to_f: np.ndarray,
             p: np.ndarray, geometry: np.ndarray, directions: np.ndarray, inertia: np.ndarray, inv_inertia: np.ndarray,
             a: np.ndarray, b: np.ndarray, c: np.ndarray, e: np.ndarray, grid: np.ndarray, origin: np.ndarray,
             gdx: float) -> tuple[np.ndarray, bool]:
    """Positions ``(n, 3)`` at every step of the loop along ``ref`` ``(n, 3, 3)`` in the mean wind ``grid``
    ``(nx, ny, nz, 3)``, and whether it stayed finite."""
    n = ref.shape[0]
    out = np.empty((n, 3))
    y = s0.copy()
    integral = integral0.copy()
    point = np.empty((1, 3))
    for i in range(n):
        out[i] = y[0:3]
        if i == n - 1:
            break
        point[0] = y[0:3]
        y[13:16] = _trilinear(grid, point, origin, gdx)[0]
        y = control_step(y, integral, ref[i], dt, ki, bound, gains, mass, g, k_eta, c_inertia, tm_to_f, p, geometry,
                         directions, inertia, inv_inertia, a, b, c, e)
        if not (np.all(np.isfinite(y[0:3])) and np.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2) < 100.0):
            out[i + 1:] = np.nan
            return out, False
    return out, True


#: :func:`fly_nominal` outcomes.
NOMINAL_COMPLETED = 0
NOMINAL_FAILSAFE = 1
NOMINAL_DIVERGED = 2


@njit(cache=True)
def fly_nominal(s0: np.ndarray, integral0: np.ndarray, ref: np.ndarray, n_settle: int, dt: float,
                ki: np.ndarray, bound: np.ndarray, gains: np.ndarray, mass: float, g: float, k_eta: float,
                c_inertia: np.ndarray, tm_to_f: np.ndarray, p: np.ndarray, geometry: np.ndarray,
                directions: np.ndarray, inertia: np.ndarray, inv_inertia: np.ndarray, a: np.ndarray, b: np.ndarray,
                c: np.ndarray, e: np.ndarray, grid: np.ndarray, origin: np.ndarray, gdx: float, turbulence: bool,
                fixed_length: float, cap: float, normals: np.ndarray, fence_lo: np.ndarray, fence_hi: np.ndarray,
                lost_step: int) -> tuple[np.ndarray, int, int]:
    """The simulator's loop (:meth:`windplan.flight.sim.SimBackend.fly`) without fail-safes, compiled.

    ``ref`` is ``(n, 3, 3)``: position, velocity and acceleration set-points of every step
    (settle included; ``n - 1 - n_settle`` trajectory steps); ``normals`` ``(n, 3)`` the wind's
    standard normal draws in the order :class:`~windplan.flight.wind.CfdWind` makes them; the
    wind ``grid`` is ``(nx, ny, nz, 6)`` u, v, w, k, building distance, inflow length (0: none);
    ``fixed_length <= 0`` uses :func:`~windplan.challenge.turbulence.gust_length` (``cap`` caps the
    mixing length where no inflow length is known); ``lost_step`` is the step whose time reaches an
    injected loss of tracking (-1: none).

    Returns ``(records, steps, outcome)``: ``records`` ``(steps, 13)`` x, v, q, w at each step's
    start, and :data:`NOMINAL_COMPLETED`, :data:`NOMINAL_FAILSAFE` (a fail-safe would trigger at
    the last record) or :data:`NOMINAL_DIVERGED`.
    """
    n = ref.shape[0]
    rec = np.empty((n, 13))
    y = s0.copy()
    integral = integral0.copy()
    z = np.zeros(3)
    t_prev = 0.0
    point = np.empty((1, 3))
    for i in range(n):
        t = (i - n_settle) * dt
        x = y[0:3]
        point[0] = x
        row = _trilinear(grid, point, origin, gdx)[0]
        wind = row[0:3].copy()
        if turbulence:
            if i == 0:
                z = normals[0].copy()
            else:
                step = t - t_prev
                if step > 0:
                    speed = np.sqrt(row[0] ** 2 + row[1] ** 2 + row[2] ** 2)
                    length = fixed_length if fixed_length > 0 else gust_length(x[2] - origin[2], row[4], gdx, cap,
                                                                               row[5])
                    decay = np.exp(-step / eddy_time_scale(length, speed, row[3]))
                    z = decay * z + np.sqrt(1.0 - decay * decay) * normals[i]
            t_prev = t
            wind = wind + np.sqrt(2.0 * row[3] / 3.0) * z
        y[13:16] = wind
        rec[i, 0:6] = y[0:6]
        rec[i, 6:13] = y[6:13]
        if i == n - 1:
            return rec, n, NOMINAL_COMPLETED
        if i == lost_step:
            return rec[: i + 1], i + 1, NOMINAL_FAILSAFE
        for ax in range(3):
            if x[ax] < fence_lo[ax] or x[ax] > fence_hi[ax]:
                return rec[: i + 1], i + 1, NOMINAL_FAILSAFE
        y = control_step(y, integral, ref[i], dt, ki, bound, gains, mass, g, k_eta, c_inertia, tm_to_f, p, geometry,
                         directions, inertia, inv_inertia, a, b, c, e)
        if not (np.all(np.isfinite(y[0:3])) and np.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2) < 100.0):
            return rec[: i + 1], i + 1, NOMINAL_DIVERGED
    return rec, n, NOMINAL_COMPLETED


def pack_parameters(params: dict[str, Any]) -> np.ndarray:
    """rotorpy's ``quad_params`` as the flat array the kernels read (order fixed here)."""
    return np.array([params["k_eta"], params["k_m"], params.get("k_d", 0.0), params.get("k_z", 0.0),
                     params.get("k_h", 0.0), params.get("k_flap", 0.0), params.get("c_Dx", 0.0),
                     params.get("c_Dy", 0.0), params.get("c_Dz", 0.0), params["mass"], GRAVITY, params["tau_m"],
                     params["rotor_speed_min"], params["rotor_speed_max"]], dtype=np.float64)


def _inertia(params: dict[str, Any]) -> np.ndarray:
    return np.array([[params["Ixx"], params["Ixy"], params["Ixz"]], [params["Ixy"], params["Iyy"], params["Iyz"]],
                     [params["Ixz"], params["Iyz"], params["Izz"]]], dtype=np.float64)


def allocation(vehicle: VehicleModel) -> np.ndarray:
    """``(4, n)``: rotor forces from thrust and moments, ``SE3Control``'s ``TM_to_f`` for the vehicle's rotors."""
    k = vehicle.yaw_moment_coefficient / vehicle.thrust_coefficient
    f_to_tm = np.vstack([np.ones((1, vehicle.num_rotors)),
                         np.column_stack([np.cross(np.asarray(r, float), [0.0, 0.0, 1.0])[0:2]
                                          for r in vehicle.rotor_positions_m]),
                         (k * np.asarray(vehicle.rotor_directions, float)).reshape(1, -1)])
    return np.linalg.inv(f_to_tm) if f_to_tm.shape[0] == f_to_tm.shape[1] else np.linalg.pinv(f_to_tm)


def hover(wrench: Any, mass: float, k_eta: float, rotor_speeds: np.ndarray, wind: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Attitude ``(3, 3)``, rotor speeds [rad/s] and aerodynamic acceleration [m/s^2] (world) of a vehicle
    hovering at rest in ``wind`` [m/s] with zero yaw; ``wrench(body_rates, rotor_speeds, body_airspeed)`` is its
    body-frame force and moment, ``rotor_speeds`` a first guess.

    A fixed point: the attitude and rotor speeds that hold the vehicle still depend on the
    aerodynamic force (rotor drag, translational lift, inflow, frame drag), which depends on them
    through the body-frame airspeed. Starting level at the guess, ten rounds converge to well
    below a millimetre per second squared in 5 m/s.
    """
    n = len(rotor_speeds)
    weight = np.array([0.0, 0.0, mass * GRAVITY])
    rot, omega, aero = np.eye(3), np.asarray(rotor_speeds, float).copy(), np.zeros(3)
    for _ in range(10):
        force_b, _ = wrench(np.zeros(3), omega, rot.T @ -np.asarray(wind, float))
        aero = rot @ (force_b - np.array([0.0, 0.0, k_eta * np.sum(omega**2)]))
        need = weight - aero  # the rotors' commanded thrust vector
        b3 = need / np.linalg.norm(need)
        b2 = np.cross(b3, [1.0, 0.0, 0.0])
        b2 /= np.linalg.norm(b2)
        rot = np.column_stack([np.cross(b2, b3), b2, b3])
        omega = np.full(n, math.sqrt(np.linalg.norm(need) / (n * k_eta)))
    return rot, omega, aero / mass


def quaternion(rot: np.ndarray) -> np.ndarray:
    """The unit quaternion ``(x, y, z, w)`` of a rotation matrix (scipy's ``Rotation.from_matrix(rot).as_quat()``)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rot).as_quat()


@dataclass(frozen=True)
class Airframe:
    """A :class:`~windplan.challenge.vehicle.VehicleModel` packed for the kernels: the flown body (``body``,
    possibly perturbed) under the controller of the nominal vehicle (``controller``)."""

    body: VehicleModel
    controller: VehicleModel

    @classmethod
    def nominal(cls, vehicle: VehicleModel) -> Airframe:
        """The vehicle under its own controller: what the planner knows."""
        return cls(vehicle, vehicle)

    def body_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``p``, rotor ``geometry``, spin ``directions``, ``inertia`` and its inverse of the body."""
        params = self.body.multirotor_params()
        inertia = _inertia(params)
        return (pack_parameters(params), np.asarray(self.body.rotor_positions_m, float),
                np.asarray(self.body.rotor_directions, float), inertia, np.linalg.inv(inertia))

    def controller_arrays(self) -> tuple[np.ndarray, float, float, float, np.ndarray, np.ndarray]:
        """``gains`` (kp, kd, kp_att, kd_att, the tilt limit's tangent or 0), mass, g, k_eta, inertia and allocation
        of the controller."""
        c = self.controller
        gains = np.concatenate([c.kp, c.kd, [c.kp_att, c.kd_att, c.tilt_tangent]]).astype(np.float64)
        return gains, c.mass_kg, GRAVITY, c.thrust_coefficient, _inertia(c.multirotor_params()), allocation(c)

    def rollout(self, reference: np.ndarray, wind: np.ndarray, dx: float, origin: np.ndarray, dt: float
                ) -> np.ndarray:
        """Positions ``(n, 3)`` [m] of the vehicle at every step ``dt`` [s] following ``reference`` ``(n, 3, 3)``
        (position, velocity, acceleration set-points) in the mean ``wind`` ``(nx, ny, nz, 3)`` [m/s] (channels last,
        on the grid ``dx``, ``origin``), from the hover at the first set-point: the simulator's loop without gusts.
        NaN from a divergence on."""
        p, geometry, directions, inertia, inv_inertia = self.body_arrays()
        gains, mass, g, k_eta, c_inertia, tm_to_f = self.controller_arrays()
        start = np.asarray(reference[0, 0], float)
        grid = np.ascontiguousarray(wind, dtype=np.float64)
        here = _trilinear(grid, start[None], np.asarray(origin, float), float(dx))[0]

        def wrench(w: np.ndarray, omega: np.ndarray, air: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return body_wrench(w, omega, air, p, geometry, directions)

        rot, omega, acc = hover(wrench, self.body.mass_kg, self.body.thrust_coefficient,
                                np.full(self.body.num_rotors, self.body.hover_rotor_speed), here)
        ki = np.asarray(self.controller.ki, float)
        bound = np.asarray(self.controller.integral_limit_m_s2, float) / ki
        integral = np.clip(acc / ki, -bound, bound)
        s0 = np.concatenate([start, np.zeros(3), quaternion(rot), np.zeros(3), here, omega])
        out, _ = _rollout(s0, integral, np.ascontiguousarray(reference, dtype=np.float64), float(dt), ki, bound, gains,
                          mass, g, k_eta, c_inertia, tm_to_f, p, geometry, directions, inertia, inv_inertia,
                          *_tableau(), grid, np.asarray(origin, float), float(dx))
        return out
