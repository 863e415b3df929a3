"""rotorpy's multirotor and SE(3) controller, compiled: the same equations and the same RK45 step.

The simulator (:class:`windplan.flight.sim.SimBackend`) flies rotorpy's ``Multirotor``
(``aero=True``, ``control_abstraction="cmd_motor_speeds"``, no ground model) under rotorpy's
``SE3Control``. Both are written for clarity: one 2 ms step builds scipy ``Rotation`` objects
and small arrays dozens of times and runs ``scipy.integrate.solve_ivp``, so a flight costs
more CPU time than it lasts (docs/flight.md gives the measured rate), too much for studies of
hundreds of flights on a shared machine. This module transcribes the two into numba-compiled functions:

* :func:`state_derivative`: ``Multirotor._s_dot_fn`` with ``compute_body_wrench`` (rotor thrust
  and translational lift, rotor drag, parasitic drag, flapping and yaw moments, the motor lag,
  quaternion kinematics; the quaternion normalised before it becomes a rotation, as scipy's
  ``Rotation.from_quat`` does);
* :func:`rk45_step`: ``solve_ivp(method="RK45", first_step=dt)`` over one step, scipy's
  adaptive Dormand-Prince loop with its default tolerances (rtol 1e-3, atol 1e-6), safety
  factor and step-size rules, its Butcher tableau read from scipy itself; then the
  quaternion renormalisation and rotor-speed clip of ``Multirotor.step``;
* :func:`se3_motor_speeds`: ``SE3Control.update``'s motor speeds;
* :func:`fly_nominal`: the simulator's whole step loop (wind with its OU gusts, the position
  integral, controller, dynamics) for a flight without fail-safe, in one compiled call. It
  stops at the first fail-safe (geofence, lost tracking) or divergence and says so; the
  simulator then flies that flight step by step in Python, where the fail-safes live.

:class:`CompiledMultirotor` and :class:`CompiledSE3Control` take rotorpy's own parameter
dictionary and controller and offer the methods the simulator calls (``step``,
``compute_body_wrench``, ``update``). ``tests/flight/test_dynamics.py`` checks a step, the
wrench and the controller against rotorpy to 1e-12 and a whole flight in the CFD wind
against rotorpy's own engine. ``SimBackend(engine="compiled")`` uses them; the default stays
rotorpy's code.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from windplan.challenge.turbulence import eddy_time_scale, gust_length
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


#: :func:`fly_nominal` outcomes.
NOMINAL_COMPLETED = 0
NOMINAL_FAILSAFE = 1
NOMINAL_DIVERGED = 2


@njit(cache=True)
def fly_nominal(s0: np.ndarray, integral0: np.ndarray, ref: np.ndarray, n_settle: int, dt: float,
                ki: np.ndarray, bound: np.ndarray, gains: np.ndarray, mass: float, g: float, k_eta: float,
                inertia: np.ndarray, tm_to_f: np.ndarray, p: np.ndarray, geometry: np.ndarray,
                directions: np.ndarray, inv_inertia: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                e: np.ndarray, grid: np.ndarray, origin: np.ndarray, gdx: float, turbulence: bool,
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
        for ax in range(3):
            integral[ax] = min(max(integral[ax] + (x[ax] - ref[i, 0, ax]) * dt, -bound[ax]), bound[ax])
        target = ref[i].copy()
        target[2] = ref[i, 2] - ki * integral
        cmd = se3_motor_speeds(x, y[3:6], y[6:10], y[10:13], target, 0.0, 0.0, gains, mass, g, k_eta, inertia,
                               tm_to_f)
        cmd = np.minimum(np.maximum(cmd, p[12]), p[13])
        y = rk45_step(y, cmd, dt, p, geometry, directions, inertia, inv_inertia, a, b, c, e)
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


class CompiledMultirotor:
    """rotorpy's ``Multirotor(params, aero=True, control_abstraction="cmd_motor_speeds")``, compiled.

    Offers what the simulator uses: ``mass``, ``k_eta``, :meth:`compute_body_wrench` and
    :meth:`step` with rotorpy's state dictionaries (``x, v, q, w, wind, rotor_speeds``).
    """

    def __init__(self, params: dict[str, Any]) -> None:
        if params.get("motor_noise_std", 0.0):
            raise ValueError("the compiled multirotor has no motor noise; use engine='rotorpy'")
        self.mass = float(params["mass"])
        self.k_eta = float(params["k_eta"])
        self.num_rotors = int(params["num_rotors"])
        self._p = pack_parameters(params)
        self._geometry = np.array([params["rotor_pos"][key] for key in params["rotor_pos"]], dtype=np.float64)
        self._directions = np.asarray(params["rotor_directions"], dtype=np.float64)
        self._inertia = _inertia(params)
        self._inv_inertia = np.linalg.inv(self._inertia)
        self._tableau = _tableau()

    def compute_body_wrench(self, body_rates: np.ndarray, rotor_speeds: np.ndarray,
                            body_airspeed_vector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame force [N] and moment [N m] (rotorpy's method of the same name)."""
        return body_wrench(np.asarray(body_rates, float), np.asarray(rotor_speeds, float),
                           np.asarray(body_airspeed_vector, float), self._p, self._geometry, self._directions)

    def step(self, state: dict[str, np.ndarray], control: dict[str, np.ndarray], t_step: float) -> dict[str, np.ndarray]:
        """The state after ``t_step`` [s] of constant ``control["cmd_motor_speeds"]`` (rotorpy's ``step``)."""
        cmd = np.clip(np.asarray(control["cmd_motor_speeds"], float), self._p[12], self._p[13])
        s = np.concatenate([state["x"], state["v"], state["q"], state["w"], state["wind"], state["rotor_speeds"]])
        y = rk45_step(s.astype(np.float64), cmd, float(t_step), self._p, self._geometry, self._directions,
                      self._inertia, self._inv_inertia, *self._tableau)
        return {"x": y[0:3], "v": y[3:6], "q": y[6:10], "w": y[10:13], "wind": y[13:16], "rotor_speeds": y[16:]}


class CompiledSE3Control:
    """rotorpy's ``SE3Control(params)`` motor-speed output, compiled (gains copied from a built controller)."""

    def __init__(self, controller: Any) -> None:
        self.kp_pos = np.asarray(controller.kp_pos, float)
        self.kd_pos = np.asarray(controller.kd_pos, float)
        self.kp_att = float(controller.kp_att)
        self.kd_att = float(controller.kd_att)
        self._gains = np.concatenate([self.kp_pos, self.kd_pos, [self.kp_att, self.kd_att]])
        self._mass, self._g, self._k_eta = float(controller.mass), float(controller.g), float(controller.k_eta)
        self._inertia = np.asarray(controller.inertia, float)
        self._tm_to_f = np.asarray(controller.TM_to_f, float)

    def update(self, t: float, state: dict[str, np.ndarray], flat: dict[str, Any]) -> dict[str, np.ndarray]:
        """``{"cmd_motor_speeds": (n,)}`` for the true ``state`` and the set-point ``flat``."""
        ref = np.stack([np.asarray(flat["x"], float), np.asarray(flat["x_dot"], float),
                        np.asarray(flat["x_ddot"], float)])
        speeds = se3_motor_speeds(np.asarray(state["x"], float), np.asarray(state["v"], float),
                                  np.asarray(state["q"], float), np.asarray(state["w"], float), ref,
                                  float(flat["yaw"]), float(flat["yaw_dot"]), self._gains, self._mass, self._g,
                                  self._k_eta, self._inertia, self._tm_to_f)
        return {"cmd_motor_speeds": speeds}
