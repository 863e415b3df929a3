"""A vehicle-aware flight challenge in physical units: the tracking error a wind field will cost.

The paper's challenge (:mod:`windplan.challenge.metric`) scores the air by normalised gradient
and TKE. This one prices what actually displaces a small multirotor flying a trajectory with
a position controller: the changes of the **mean** wind it meets, which change its rotor drag
faster than the position loop can reject them. Every term is a time-integrated tracking error
[m s]; a path's cost is the expected ``int |p(t) - p_target(t)| dt`` plus a price for its
flight time, so ``cost / flight time`` is a predicted mean displacement [m].

Disturbance
    A vehicle hovering in the wind ``u`` [m/s] feels the aerodynamic acceleration
    (rotorpy's ``Multirotor`` with ``aero=True``): rotor drag ``-omega_i K (v_air)`` per rotor
    with ``K = diag(k_d, k_d, k_z)`` in the body frame, and translational lift ``k_h |v_air,xy|^2``
    per rotor along the rotor axis. At the hover rotor speed ``omega_h = sqrt(m g / (n k_eta))``
    and for a vehicle at rest relative to the ground (its own 0.5 m/s is neglected against the
    wind's metres per second)::

        a(u) = (D_h u_x, D_h u_y, D_z u_z + L (u_x^2 + u_y^2)),
        D_h = n k_d omega_h / m,   D_z = n k_z omega_h / m,   L = n k_h / m

    (the Crazyflie 2.1 Brushless: ``D_h = 0.755 1/s``, ``D_z = 1.77 1/s``, ``L = 0.101 1/m``).

Position loop
    With the integral of :class:`windplan.flight.sim.IntegralSE3Control`, each axis obeys
    ``e'' + (kd + D) e' + kp e + ki int e = a_d(t) - a_d(0)`` (the drag of the vehicle's own
    error velocity adds ``D`` to the damping). Hence ``e = k * da/dt`` with ``k`` the impulse
    response of ``1 / P(s)``, ``P(s) = s^3 + (kd + D) s^2 + kp s + ki``, and

        int |e| dt = TV(k * a),

    the total variation of the disturbance filtered by the loop: every change ``delta a`` of
    the disturbance costs ``|delta a| / ki`` of integrated error (``int k = 1 / P(0) = 1 / ki``,
    the final-value theorem) unless the next change undoes it within the loop's memory.
    Along a flight at speed ``v`` the filter is, to second order, a delay (which the total
    variation ignores) and a spread ``sigma_t`` (the kernel's standard deviation,
    ``sqrt(a1^2 - 2 a2 a0) / a0`` for ``P = s^3 + a2 s^2 + a1 s + a0``), i.e. a smoothing of the
    field over ``v sigma_t`` along the path. The challenge therefore carries the *variation
    field* ``V = beta diag(1 / ki) G_s * a(u)`` [m s]: the disturbance smoothed by a Gaussian of
    ``smoothing * v * sigma_t`` [m] per axis (over fluid cells only) and weighted per axis by
    ``1 / ki``; the planner adds ``|V(v) - V(u)|`` to each step
    (:func:`windplan.planning.find_path`), so a path pays the total variation of ``V``.

Gusts
    The simulator's OU gusts of variance ``2k/3`` and correlation time ``tau``
    (:mod:`windplan.challenge.turbulence`) reach the error through ``D s / P(s)``; their rms
    error ``e_g(x) = D sigma_u sqrt(int |j w / P(j w)|^2 S_tau(w) dw / 2 pi)`` per axis, for the
    OU spectrum ``S_tau(w) = 2 tau / (1 + w^2 tau^2)``, costs ``gust * |e_g| / v`` per metre.

Proximity
    A touch needs a tracking error larger than the clearance between the vehicle's rim
    (``radius_m``) and a building (or its foot and the floor); with an error of typical size
    ``contact_width_m``, ``contact_weight_m_s * exp(-c^2 / (2 w^2)) / v`` per metre, ``c`` the
    clearance at the cell centre (0 when negative).

Time
    Each second of flight costs ``time_weight_m`` [m s per s], ``time_weight_m / v`` per metre:
    what keeps detours short (> 0, it bounds every cell's cost from below).

The coefficients ``wind_change`` (beta), ``smoothing``, ``gust``, ``time_weight_m``,
``contact_weight_m_s`` and ``contact_width_m`` are calibrated on simulated flights
(``python bench/flight_study.py calibrate``) and stored per vehicle in
``data/calibration/<vehicle>.json`` (:func:`load_calibration`); first principles give
``wind_change = smoothing = gust = 1``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
from scipy import ndimage

from windplan.challenge.turbulence import ESCUDIER_CAP, eddy_time_scale, gust_length
from windplan.checks import check_number, check_vector
from windplan.conventions import GRAVITY, cell_centres
from windplan.files import atomic_path, read_json
from windplan.geometry.sdf import signed_distance

CALIBRATION_FORMAT = "windplan.vehicle-calibration"
#: A calibration holds on grids whose spacing is within this factor of the ones it was fitted on (the same scale).
SCALE_FACTOR = 2.0
CALIBRATION_VERSION = 1
#: The challenges ``plan.py`` knows (``challenge=<name>``): ``auto`` is the vehicle-aware one where the scenario's
#: vehicle has a calibration at its scale, else the paper's (:meth:`windplan.challenge.spec.ChallengeSpec.from_config`).
CHALLENGES = ("paper", "vehicle", "auto")


def check_challenge_name(name: Any) -> str:
    """``name`` if it is one of :data:`CHALLENGES`, else a one-line ValueError naming the choices."""
    if name not in CHALLENGES:
        raise ValueError(f"unknown challenge {name!r}; choose one of {list(CHALLENGES)}")
    return str(name)


def _positive(owner: str, name: str, value: Any, *, strict: bool = True) -> float:
    return check_number(value, f"{owner} {name}", minimum=0, strict=strict)


#: The Crazyflie 2.1 Brushless's rotors (rotorpy ``crazyfliebrushless_params``): arm 0.043 m on the diagonals.
_BRUSHLESS_ARM = 0.043 * 0.70710678118  # rotorpy writes the diagonal so
_BRUSHLESS_ROTORS = ((_BRUSHLESS_ARM, _BRUSHLESS_ARM, 0.0), (_BRUSHLESS_ARM, -_BRUSHLESS_ARM, 0.0),
                     (-_BRUSHLESS_ARM, -_BRUSHLESS_ARM, 0.0), (-_BRUSHLESS_ARM, _BRUSHLESS_ARM, 0.0))
#: Smallest thrust-to-weight ratio a vehicle must have: the rotors at full speed lift this much more than its weight.
MIN_THRUST_TO_WEIGHT = 1.2


def _triple(owner: str, name: str, value: Any, *, strict: bool) -> tuple[float, float, float]:
    return check_vector(value, f"{owner} {name} (x, y, z)", minimum=0, strict=strict, broadcast=True)


@dataclass(frozen=True)
class VehicleModel:
    """A multirotor and its position controller in SI units: what the planner knows of the vehicle it plans for.

    The defaults are rotorpy's Crazyflie 2.1 Brushless (``crazyfliebrushless_params``) with
    rotorpy's ``SE3Control`` gains and the simulator's position integral; ``conf/vehicle/`` holds
    them and other vehicles. The challenge uses the aerodynamic and loop parameters (module
    docstring); the compensation's rollout (:mod:`windplan.planning.compensation`) and the
    simulator (:class:`windplan.flight.sim.SimBackend`) fly the whole rigid body
    (:meth:`multirotor_params`, rotorpy's parameter dictionary).

    Attributes
    ----------
    name
        Label (the calibration file is ``data/calibration/<name>.json``).
    mass_kg
        Mass [kg] (> 0).
    num_rotors
        Number of rotors (>= 1, the length of ``rotor_positions_m``).
    thrust_coefficient
        ``k_eta`` [N/(rad/s)^2]: thrust ``k_eta omega^2`` per rotor (> 0).
    rotor_drag
        ``k_d`` [N/(rad m/s) = kg/rad]: in-plane rotor drag (H force) ``-k_d omega v_air`` per rotor (>= 0).
    inflow_drag
        ``k_z`` [kg/rad]: the same along the rotor axis (>= 0).
    translational_lift
        ``k_h`` [kg/m]: extra thrust ``k_h |v_air,xy|^2`` per rotor (>= 0).
    parasitic_drag
        ``(c_Dx, c_Dy, c_Dz)`` [N/(m/s)^2]: the frame's drag ``-|v_air| c_D v_air`` in the body frame (>= 0).
    kp, kd, ki
        Position-loop gains per axis (x, y, z): [1/s^2], [1/s], [1/s^3] (> 0; ``ki`` below
        ``kp (kd + D)`` for a stable loop).
    integral_limit_m_s2
        Anti-windup clamp [m/s^2] (x, y, z) of the position integral's acceleration (> 0).
    kp_att, kd_att
        Attitude gains of rotorpy's ``SE3Control`` [1/s^2], [1/s] (> 0).
    max_tilt_deg
        Largest tilt [deg] the position controller commands (in (0, 90)), its vertical thrust kept, as
        PX4's ``MPC_TILTMAX_AIR``; None: no limit (rotorpy's ``SE3Control``).
    radius_m
        Radius of the prop guards [m] (> 0): a touch is the rim reaching a building.
    foot_m
        Lowest point below the rotor plane [m] (>= 0), for the floor.
    inertia_kg_m2
        Principal moments of inertia ``(Ixx, Iyy, Izz)`` [kg m^2] (> 0).
    rotor_positions_m
        Rotor hubs ``((x, y, z), ...)`` [m] in the body frame.
    rotor_directions
        Spin sign of each rotor (+1 or -1): the sign of its yaw moment.
    yaw_moment_coefficient
        ``k_m`` [N m/(rad/s)^2] (> 0).
    flapping_coefficient
        ``k_flap`` [N m/(rad m/s)] (>= 0).
    motor_time_constant_s
        ``tau_m`` [s] of the rotors' first-order response (> 0).
    rotor_speed_min, rotor_speed_max
        Rotor speed limits [rad/s] (0 <= min < max; the rotors at ``max`` lift at least
        :data:`MIN_THRUST_TO_WEIGHT` times the weight).
    """

    name: str = "crazyflie_brushless"
    mass_kg: float = 0.044
    num_rotors: int = 4
    thrust_coefficient: float = 4.052e-08
    rotor_drag: float = 5.09e-06
    inflow_drag: float = 1.19e-05
    translational_lift: float = 1.11e-03
    parasitic_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kp: tuple[float, float, float] = (6.5, 6.5, 15.0)
    kd: tuple[float, float, float] = (4.0, 4.0, 9.0)
    ki: tuple[float, float, float] = (4.0, 4.0, 8.0)
    integral_limit_m_s2: tuple[float, float, float] = (6.0, 6.0, 4.0)
    kp_att: float = 3264.54
    kd_att: float = 361.58
    max_tilt_deg: float | None = None
    radius_m: float = 0.08
    foot_m: float = 0.03
    inertia_kg_m2: tuple[float, float, float] = (3.3e-5, 3.6e-5, 5.9e-5)
    rotor_positions_m: tuple[tuple[float, float, float], ...] = _BRUSHLESS_ROTORS
    rotor_directions: tuple[int, ...] = (1, -1, 1, -1)
    yaw_moment_coefficient: float = 7.8e-10
    flapping_coefficient: float = 0.0
    motor_time_constant_s: float = 0.05
    rotor_speed_min: float = 0.0
    rotor_speed_max: float = 3100.0

    def __post_init__(self) -> None:
        owner = f"vehicle {self.name!r}"
        for name in ("mass_kg", "thrust_coefficient", "radius_m", "kp_att", "kd_att", "yaw_moment_coefficient",
                     "motor_time_constant_s", "rotor_speed_max"):
            object.__setattr__(self, name, _positive(owner, name, getattr(self, name)))
        for name in ("rotor_drag", "inflow_drag", "translational_lift", "foot_m", "flapping_coefficient",
                     "rotor_speed_min"):
            object.__setattr__(self, name, _positive(owner, name, getattr(self, name), strict=False))
        object.__setattr__(self, "num_rotors", check_number(self.num_rotors, f"{owner} num_rotors", minimum=1,
                                                            integer=True))
        for name in ("kp", "kd", "ki"):
            object.__setattr__(self, name, check_vector(getattr(self, name), f"{owner} {name} (the position loop's "
                                                        f"bandwidth, x, y, z)", minimum=0, strict=True, broadcast=True))
        if self.max_tilt_deg is not None:
            object.__setattr__(self, "max_tilt_deg", check_number(self.max_tilt_deg, f"{owner} max_tilt_deg", minimum=0,
                                                                  maximum=90, strict=True, strict_maximum=True))
        object.__setattr__(self, "parasitic_drag", _triple(owner, "parasitic_drag", self.parasitic_drag, strict=False))
        object.__setattr__(self, "integral_limit_m_s2", _triple(owner, "integral_limit_m_s2",
                                                                self.integral_limit_m_s2, strict=True))
        object.__setattr__(self, "inertia_kg_m2", _triple(owner, "inertia_kg_m2", self.inertia_kg_m2, strict=True))
        rotors = tuple(check_vector(p, f"{owner} rotor position [m]") for p in self.rotor_positions_m)
        if len(rotors) != self.num_rotors:
            raise ValueError(f"{owner}: {len(rotors)} rotor positions for num_rotors = {self.num_rotors}")
        object.__setattr__(self, "rotor_positions_m", rotors)
        spins = tuple(int(d) if d in (1, -1) and not isinstance(d, bool) else 0 for d in self.rotor_directions)
        if len(spins) != self.num_rotors or 0 in spins:
            raise ValueError(f"{owner}: rotor_directions must be {self.num_rotors} signs +1 or -1, got "
                             f"{list(self.rotor_directions)}")
        object.__setattr__(self, "rotor_directions", spins)
        if self.rotor_speed_min >= self.rotor_speed_max:
            raise ValueError(f"{owner}: rotor_speed_min ({self.rotor_speed_min:g}) must be below rotor_speed_max "
                             f"({self.rotor_speed_max:g}) rad/s")
        lift = self.num_rotors * self.thrust_coefficient * self.rotor_speed_max ** 2
        if lift < MIN_THRUST_TO_WEIGHT * self.mass_kg * GRAVITY:
            raise ValueError(f"{owner} cannot fly: its rotors at full speed lift {lift:.3g} N, less than "
                             f"{MIN_THRUST_TO_WEIGHT:g} times its weight ({self.mass_kg * GRAVITY:.3g} N)")
        damping = np.asarray(self.kd) + self.drag_rate
        unstable = np.asarray(self.ki) >= np.asarray(self.kp) * damping
        if unstable.any():
            axis = "xyz"[int(np.argmax(unstable))]
            raise ValueError(f"{owner}: the position loop is unstable on {axis} (ki must be < kp (kd + D) = "
                             f"{float((np.asarray(self.kp) * damping)[int(np.argmax(unstable))]):.3g}, "
                             f"got ki = {self.ki[int(np.argmax(unstable))]})")

    @classmethod
    def from_rotorpy(cls, params: dict[str, Any], name: str, **controller: Any) -> VehicleModel:
        """A model from a rotorpy ``quad_params`` dict (inertia, rotors, aerodynamics, motors, attitude gains);
        the position gains, integral, radius and foot come from ``controller`` or the defaults."""
        rotors = tuple(tuple(float(v) for v in params["rotor_pos"][key]) for key in params["rotor_pos"])
        return cls(name=name, mass_kg=params["mass"], num_rotors=int(params["num_rotors"]),
                   thrust_coefficient=params["k_eta"], rotor_drag=params.get("k_d", 0.0),
                   inflow_drag=params.get("k_z", 0.0), translational_lift=params.get("k_h", 0.0),
                   parasitic_drag=(params.get("c_Dx", 0.0), params.get("c_Dy", 0.0), params.get("c_Dz", 0.0)),
                   kp_att=params.get("kp_att", ROTORPY_ATTITUDE_GAINS[0]),
                   kd_att=params.get("kd_att", ROTORPY_ATTITUDE_GAINS[1]),
                   inertia_kg_m2=(params["Ixx"], params["Iyy"], params["Izz"]), rotor_positions_m=rotors,
                   rotor_directions=tuple(int(d) for d in params["rotor_directions"]),
                   yaw_moment_coefficient=params["k_m"], flapping_coefficient=params.get("k_flap", 0.0),
                   motor_time_constant_s=params["tau_m"], rotor_speed_min=params["rotor_speed_min"],
                   rotor_speed_max=params["rotor_speed_max"], **controller)

    @classmethod
    def from_dict(cls, spec: dict[str, Any]) -> VehicleModel:
        """From a plain dict (a ``conf/vehicle`` entry); unknown keys are an error naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(spec) - known)
        if unknown:
            raise ValueError(f"unknown vehicle parameters {unknown}; known: {sorted(known)}")
        values = dict(spec)
        for name in _VECTORS:
            if name in values and np.ndim(values[name]) > 0:
                values[name] = tuple(float(v) for v in values[name])
        if "rotor_positions_m" in values:
            values["rotor_positions_m"] = tuple(tuple(float(v) for v in p) for p in values["rotor_positions_m"])
        if "rotor_directions" in values:
            values["rotor_directions"] = tuple(values["rotor_directions"])
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        for name in (*_VECTORS, "rotor_directions"):
            out[name] = list(out[name])
        out["rotor_positions_m"] = [list(p) for p in self.rotor_positions_m]
        return out

    def perturbed(self, mass: float = 1.0, drag: float = 1.0) -> VehicleModel:
        """The same airframe with its mass (and inertia) times ``mass`` and every drag coefficient (rotor,
        inflow and frame drag) times ``drag``: a vehicle the planner's model gets wrong.

        Raises
        ------
        ValueError
            A mass factor that is not a finite number > 0, a drag factor that is not one >= 0, or a
            vehicle that could no longer fly (one line).
        """
        m = check_number(mass, f"the mass perturbation of vehicle {self.name!r} (a factor)", minimum=0, strict=True)
        d = check_number(drag, f"the drag perturbation of vehicle {self.name!r} (a factor)", minimum=0)
        if (m, d) == (1.0, 1.0):
            return self
        return replace(self, mass_kg=self.mass_kg * m, inertia_kg_m2=tuple(i * m for i in self.inertia_kg_m2),
                       rotor_drag=self.rotor_drag * d, inflow_drag=self.inflow_drag * d,
                       parasitic_drag=tuple(c * d for c in self.parasitic_drag))

    def multirotor_params(self) -> dict[str, Any]:
        """rotorpy's ``quad_params`` dictionary of this vehicle (what ``Multirotor`` and ``SE3Control`` take)."""
        ixx, iyy, izz = self.inertia_kg_m2
        cx, cy, cz = self.parasitic_drag
        return {"mass": self.mass_kg, "Ixx": ixx, "Iyy": iyy, "Izz": izz, "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0,
                "num_rotors": self.num_rotors,
                "rotor_pos": {f"r{i + 1}": np.asarray(p, float) for i, p in enumerate(self.rotor_positions_m)},
                "rotor_directions": np.asarray(self.rotor_directions, float), "rI": np.zeros(3),
                "c_Dx": cx, "c_Dy": cy, "c_Dz": cz, "k_eta": self.thrust_coefficient,
                "k_m": self.yaw_moment_coefficient, "k_d": self.rotor_drag, "k_z": self.inflow_drag,
                "k_h": self.translational_lift, "k_flap": self.flapping_coefficient,
                "tau_m": self.motor_time_constant_s, "rotor_speed_min": self.rotor_speed_min,
                "rotor_speed_max": self.rotor_speed_max, "motor_noise_std": 0.0, "kp_att": self.kp_att,
                "kd_att": self.kd_att}

    # --- derived physics ----------------------------------------------------------------------
    @property
    def tilt_tangent(self) -> float:
        """``tan(max_tilt_deg)``, 0 without a limit (the controller's encoding, :func:`windplan.challenge.dynamics.tilt_excess`)."""
        return 0.0 if self.max_tilt_deg is None else math.tan(math.radians(self.max_tilt_deg))

    @property
    def hover_rotor_speed(self) -> float:
        """``omega_h = sqrt(m g / (n k_eta))`` [rad/s]."""
        return math.sqrt(self.mass_kg * GRAVITY / (self.num_rotors * self.thrust_coefficient))

    @property
    def drag_rate(self) -> np.ndarray:
        """``(D_h, D_h, D_z)`` [1/s]: rotor drag acceleration per m/s of airspeed at hover (module docstring)."""
        per = self.num_rotors * self.hover_rotor_speed / self.mass_kg
        return np.array([self.rotor_drag, self.rotor_drag, self.inflow_drag]) * per

    @property
    def lift_rate(self) -> float:
        """``L = n k_h / m`` [1/m]: vertical acceleration per (m/s)^2 of horizontal airspeed."""
        return self.num_rotors * self.translational_lift / self.mass_kg

    def disturbance(self, velocity: np.ndarray) -> np.ndarray:
        """Aerodynamic acceleration ``a(u)`` [m/s^2] of the vehicle at rest in the wind ``velocity``
        ``(3, ...)`` [m/s]: shape ``(3, ...)`` (rotor drag, translational lift and the frame's drag)."""
        u = np.asarray(velocity, float)
        shape = (3,) + (1,) * (u.ndim - 1)
        a = self.drag_rate.reshape(shape) * u
        a[2] = a[2] + self.lift_rate * (u[0] ** 2 + u[1] ** 2)
        if any(self.parasitic_drag):
            a = a + np.asarray(self.parasitic_drag).reshape(shape) / self.mass_kg * np.linalg.norm(u, axis=0) * u
        return a

    def gust_rate(self, velocity: np.ndarray) -> np.ndarray:
        """``(3, ...)`` [1/s]: the acceleration per m/s of a small gust in the wind ``velocity`` ``(3, ...)``,
        the derivative of :meth:`disturbance` along each axis (rotor drag, plus the frame's quadratic drag:
        ``c (|u| + u_i^2 / |u|) / m``)."""
        u = np.asarray(velocity, float)
        shape = (3,) + (1,) * (u.ndim - 1)
        rate = np.broadcast_to(self.drag_rate.reshape(shape), u.shape).copy()
        if any(self.parasitic_drag):
            speed = np.linalg.norm(u, axis=0)
            along = np.divide(u**2, speed, out=np.zeros_like(u), where=speed > 0)
            rate += np.asarray(self.parasitic_drag).reshape(shape) / self.mass_kg * (speed + along)
        return rate

    def loop_polynomials(self) -> np.ndarray:
        """``(3, 4)`` coefficients ``[1, kd + D, kp, ki]`` of ``P(s)`` per axis (highest power first)."""
        return np.column_stack([np.ones(3), np.asarray(self.kd) + self.drag_rate, self.kp, self.ki])

    def error_per_change(self) -> np.ndarray:
        """``(3,)`` [s^2]: ``int e dt`` per unit step of the disturbance (``1 / ki``)."""
        return 1.0 / np.asarray(self.ki)

    def loop_spread_s(self) -> np.ndarray:
        """``(3,)`` [s]: standard deviation of the loop's error kernel ``1 / P(s)`` (see the module docstring)."""
        _, a2, a1, a0 = self.loop_polynomials().T
        return np.sqrt(np.maximum(a1**2 - 2.0 * a2 * a0, 0.0)) / a0

    def gust_response(self, tau: np.ndarray) -> np.ndarray:
        """``(3, ...)`` [m s]: rms tracking error per m/s^2 of OU acceleration noise of unit variance and
        correlation time ``tau`` [s] (any shape): ``sqrt(int |j w / P(j w)|^2 S_tau(w) dw / 2 pi)``;
        times :meth:`gust_rate` and the gusts' standard deviation it is the rms error [m]."""
        t = np.asarray(tau, float)
        grid = np.geomspace(1e-4, 1e2, 64)  # [s]: interpolate in log tau
        w = np.geomspace(1e-4, 1e4, 4000)  # [rad/s]
        out = np.empty((3, *t.shape))
        for i, poly in enumerate(self.loop_polynomials()):
            h2 = np.abs(1j * w / np.polyval(poly, 1j * w)) ** 2
            spectrum = 2.0 * grid[:, None] / (1.0 + (w[None, :] * grid[:, None]) ** 2)
            table = np.sqrt(np.trapezoid(h2[None, :] * spectrum, w, axis=1) / np.pi)  # both signs of w
            out[i] = np.interp(np.log(np.clip(t, grid[0], grid[-1])), np.log(grid), table)
        return out


#: rotorpy ``SE3Control``'s attitude gains when a parameter file gives none (``kp_att``, ``kd_att``).
ROTORPY_ATTITUDE_GAINS = (310.0, 57.0)
_VECTORS = ("kp", "kd", "ki", "parasitic_drag", "integral_limit_m_s2", "inertia_kg_m2")


@dataclass(frozen=True)
class VehicleCoefficients:
    """The few free numbers of the vehicle-aware challenge (module docstring), calibrated on flights.

    Attributes
    ----------
    wind_change
        ``beta`` (dimensionless, >= 0): the share of ``|delta a| / ki`` that a change of the mean
        wind really costs (1 for the linear loop).
    smoothing
        Multiplier (>= 0) of the smoothing length ``v sigma_t`` of the disturbance field (0: none).
    gust
        Multiplier (>= 0) of the gusts' rms error.
    time_weight_m
        [m s per s] (> 0): the price of one second of flight.
    contact_weight_m_s
        [m s] (>= 0): the price of a second spent at zero clearance.
    contact_width_m
        [m] (> 0): the tracking error against which a clearance is measured.
    """

    wind_change: float = 1.0
    smoothing: float = 1.0
    gust: float = 1.0
    time_weight_m: float = 0.05
    contact_weight_m_s: float = 0.0
    contact_width_m: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            strict = f.name in ("time_weight_m", "contact_width_m")
            object.__setattr__(self, f.name, _positive("vehicle challenge coefficient", f.name,
                                                       getattr(self, f.name), strict=strict))

    def with_(self, **overrides: float) -> VehicleCoefficients:
        """A copy with some coefficients replaced (validated again)."""
        return replace(self, **overrides)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Calibration:
    """Calibrated coefficients of one vehicle, with where they came from (a ``data/calibration`` file)."""

    vehicle: VehicleModel
    coefficients: VehicleCoefficients
    provenance: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the versioned JSON (atomically: a half-written file never replaces a good one)."""
        data = {"format": CALIBRATION_FORMAT, "version": CALIBRATION_VERSION, "vehicle": self.vehicle.as_dict(),
                "coefficients": self.coefficients.as_dict(), "provenance": self.provenance}
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")

    @property
    def scales_m(self) -> list[float]:
        """The grid spacings [m] of the scenes it was fitted on (its scale: 0.125 m the tunnel, 4 m a city)."""
        return [float(v) for v in self.provenance.get("dx_m", [])]

    def holds_at(self, dx: float) -> bool:
        """Whether it was fitted at the scale of a grid of spacing ``dx`` [m]: within :data:`SCALE_FACTOR` of a
        fitted spacing (a tunnel calibration at 0.125 m holds on 0.0625-0.25 m grids, not on a city's 4 m)."""
        return any(v / SCALE_FACTOR <= float(dx) <= v * SCALE_FACTOR for v in self.scales_m)

    def check_scale(self, dx: float) -> None:
        """A one-line ValueError naming the calibrate command unless it was fitted at ``dx`` [m]."""
        if not self.holds_at(dx):
            fitted = ", ".join(f"{v:g} m" for v in self.scales_m) or "no recorded scale"
            raise ValueError(f"vehicle {self.vehicle.name!r} has no calibration at this scenario's scale (dx = "
                             f"{float(dx):g} m; its calibration is for {fitted}): run `python bench/flight_study.py "
                             f"calibrate --vehicle {self.vehicle.name} --set <a calibration set at {float(dx):g} m>` "
                             f"(conf/study.yaml)")


def load_calibration(path: str | os.PathLike[str], vehicle: VehicleModel | None = None) -> Calibration:
    """Read a calibration written by :meth:`Calibration.save`.

    With ``vehicle`` given, the file must be for that vehicle (same parameters): coefficients
    fitted for one airframe and controller do not carry over to another.

    Raises
    ------
    ValueError
        A missing, unreadable or foreign file, another version, or another vehicle (one line).
    """
    name = os.fspath(path)
    data = read_json(name, "vehicle calibration",
                     missing=f"no vehicle calibration at {name!r}; run `python bench/flight_study.py calibrate"
                             f"{'' if vehicle is None else f' --vehicle {vehicle.name}'} --set <a calibration set at the "
                             f"scenario's scale, conf/study.yaml>`")
    if not isinstance(data, dict) or data.get("format") != CALIBRATION_FORMAT or data.get("version") != CALIBRATION_VERSION:
        raise ValueError(f"{name!r} is not a {CALIBRATION_FORMAT} version {CALIBRATION_VERSION} file")
    try:
        model = VehicleModel.from_dict(data["vehicle"])
        coefficients = VehicleCoefficients(**data["coefficients"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"vehicle calibration {name!r} is corrupt: {exc}") from None
    if vehicle is not None and model != vehicle:
        differ = sorted(k for k, v in vehicle.as_dict().items() if model.as_dict().get(k) != v)
        raise ValueError(f"vehicle calibration {name!r} was fitted for another vehicle (differs in {differ}); "
                         f"recalibrate with `python bench/flight_study.py calibrate --vehicle {vehicle.name}`")
    return Calibration(model, coefficients, dict(data.get("provenance", {})))


@dataclass(frozen=True)
class VehicleChallenge:
    """The vehicle-aware challenge on a grid: what :func:`windplan.planning.plan_flight` takes.

    Attributes
    ----------
    cost
        ``(nx, ny, nz)`` [s] (m s of integrated error per metre of path), ``+inf`` in buildings.
    variation
        ``(3, nx, ny, nz)`` [m s]: the per-edge term's field ``V``; a step costs ``|V(v) - V(u)|``.
    terms
        The parts of ``cost`` per metre [s]: ``time``, ``gust``, ``contact``; and ``disturbance``
        ``(3, nx, ny, nz)`` [m/s^2], the smoothed ``a(u)``.
    """

    cost: np.ndarray
    variation: np.ndarray
    terms: dict[str, np.ndarray]


def _smooth_over_fluid(field_: np.ndarray, fluid: np.ndarray, sigma_cells: float) -> np.ndarray:
    """Gaussian smoothing that averages fluid cells only (normalised convolution): buildings'
    zero velocity must not leak into the air next to them."""
    if sigma_cells <= 0:
        return field_.copy()
    w = ndimage.gaussian_filter(fluid.astype(np.float64), sigma_cells, mode="nearest")
    s = ndimage.gaussian_filter(np.where(fluid, field_, 0.0), sigma_cells, mode="nearest")
    return np.where(w > 1e-9, s / np.maximum(w, 1e-9), 0.0)


def vehicle_challenge(
    velocity: np.ndarray,
    k: np.ndarray,
    occupancy: np.ndarray,
    dx: float,
    vehicle: VehicleModel,
    coefficients: VehicleCoefficients,
    speed: float,
    inflow_length_m: np.ndarray | None = None,
) -> VehicleChallenge:
    """The vehicle-aware challenge of a mean wind (see the module docstring).

    Parameters
    ----------
    velocity
        Time-averaged wind ``(3, nx, ny, nz)`` [m/s] (zeros for a flow-naive plan).
    k
        TKE ``(nx, ny, nz)`` [m^2/s^2].
    occupancy
        Boolean ``(nx, ny, nz)``, True in buildings.
    dx
        Grid spacing [m].
    vehicle, coefficients
        The vehicle model and the calibrated coefficients.
    speed
        Cruise speed [m/s] of the plans (the planner's ``v_max``): converts time to path length.
        The floor is the grid's lower face (:mod:`windplan.conventions`).
    inflow_length_m
        ``(nz,)`` the wind's inlet turbulence length ``L_u^x`` [m] per cell height, for the gusts'
        time scale (:func:`~windplan.challenge.turbulence.gust_length`, as the simulator's); None for
        a laminar or unknown inlet.

    Raises
    ------
    ValueError
        Bad shapes, NaN in the wind, or a speed that is not a positive number (one line each).
    """
    from windplan.challenge.metric import _check_inputs  # one set of input checks for both challenges

    u, kk, occ = _check_inputs(velocity, k, occupancy, dx)
    v = _positive("vehicle challenge", "speed", speed)
    fluid = ~occ
    dx = float(dx)
    c = coefficients

    sigma_cells = c.smoothing * v * vehicle.loop_spread_s() / dx
    raw = vehicle.disturbance(u)
    smooth = np.stack([_smooth_over_fluid(raw[i], fluid, float(sigma_cells[i])) for i in range(3)])
    variation = c.wind_change * vehicle.error_per_change()[:, None, None, None] * smooth

    sdf = signed_distance(occ, dx).astype(np.float64)
    height = np.broadcast_to(cell_centres(occ.shape[2], dx)[None, None, :], occ.shape)
    inflow = np.zeros(occ.shape[2]) if inflow_length_m is None else np.asarray(inflow_length_m, np.float64)
    if inflow.shape != (occ.shape[2],) or not np.all(np.isfinite(inflow)) or inflow.min() < 0:
        raise ValueError(f"vehicle challenge: inflow_length_m must be {occ.shape[2]} finite lengths >= 0 [m], "
                         f"one per cell height, got shape {inflow.shape}")
    length = gust_length(height, sdf, dx, ESCUDIER_CAP * occ.shape[2] * dx, np.broadcast_to(inflow, occ.shape))
    tau = eddy_time_scale(length, np.linalg.norm(u, axis=0), kk)
    sigma_u = np.sqrt(2.0 * np.maximum(kk, 0.0) / 3.0)
    gust = c.gust * np.linalg.norm(vehicle.gust_response(tau) * vehicle.gust_rate(u), axis=0) * sigma_u / v

    clearance = np.maximum(np.minimum(sdf - vehicle.radius_m, height - vehicle.foot_m), 0.0)
    contact = c.contact_weight_m_s * np.exp(-0.5 * (clearance / c.contact_width_m) ** 2) / v
    time = np.full(occ.shape, c.time_weight_m / v)

    cost = time + gust + contact
    cost[occ] = np.inf
    return VehicleChallenge(cost=cost, variation=variation,
                            terms={"time": time, "gust": gust, "contact": contact, "disturbance": smooth})
