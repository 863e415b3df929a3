"""The ``sim`` backend: a Crazyflie 2.1 Brushless in rotorpy, flying a plan through the CFD wind.

One flight (:meth:`SimBackend.fly`)

1. The plan is checked against its geofence (:meth:`~windplan.flight.geofence.Geofence.check_plan`,
   trajectory and Poly4D pieces); a plan that leaves it raises
   :class:`~windplan.flight.errors.FlightError` and nothing flies. The vehicle flies the plan's
   :attr:`~windplan.planning.Plan.reference`: its Poly4D pieces when it has them, as a
   Crazyflie's high-level commander does, else its (wind-compensated) command or the spline.
2. The vehicle starts at rest at the plan's start with hover rotor speeds and hovers there
   in the wind for ``settle_s`` (real flights hover before starting; the position integral
   takes up the steady drag), at negative times; ``t = 0`` is the start of the trajectory.
3. Every step (``sim_rate_hz``, 500 Hz by default: rotorpy's 100 Hz default chatters, 500 Hz
   and 1 kHz agree): the wind is sampled at the vehicle
   (:class:`~windplan.flight.wind.CfdWind`), contacts with buildings and the floor are
   checked, the fail-safes are checked, the controller computes motor speeds from the true
   state, and rotorpy's ``Multirotor.step`` integrates the dynamics (rotor drag and
   translational lift driven by the airspeed ``v - wind``) for one step.
4. The log is sampled at ``log_rate_hz`` on :func:`~windplan.flight.backend.log_clock`
   (linear interpolation between steps, slerp for the attitude); its ``target`` is the plan's
   :attr:`~windplan.planning.Plan.target` at the same time (the path it should fly).

Fail-safes: leaving the geofence in flight (event ``geofence``) or losing tracking
(``tracking_lost``, injected with ``tracking_lost_at_s``) starts a landing: the set-point
descends vertically from where the vehicle is, accelerating at 1 m/s^2 to ``landing_speed_m_s``, until the vehicle
touches the floor (``landing`` then ``landed``; ``timeout`` if it has not landed 5 s after
it should have). The log is kept, up to touchdown, with ``meta["completed"] = False`` and
``meta["failsafe_t"]``. The simulator knows the true state during the descent, which a real
vehicle that lost tracking would only estimate.

Contacts: the vehicle is a disc of radius ``vehicle_radius_m`` in its rotor plane (the prop
guards) plus a foot point ``foot_m`` below its centre along the body z axis (battery and
legs). A building is touched when a point of the disc's rim or the foot has a negative
signed distance (:meth:`windplan.planning.ClearanceChecker.distance`, the planner's own
interpolated building distance; the floor is not in it), the floor when one lies below
``z = origin_z``. Each new touch logs one ``contact`` event (detail ``building`` or
``floor``); a touch ends once every point is 5 mm clear again, so that grazing does not
count many touches (rim samples lie within 1 mm of the circle). rotorpy has no collision forces: the flight goes on through the
contact, as the paper's naive vehicle brushed the tiered building with its guards and flew on.

rotorpy is the optional ``flight`` extra and is imported only here, when a backend is built.
"""

from __future__ import annotations

import copy
import math
import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from windplan.checks import check_number, check_vector
from windplan.conventions import GRAVITY
from windplan.flight.backend import log_clock, resample, resample_attitude
from windplan.flight.dynamics import rotation_matrix
from windplan.flight.errors import FlightError
from windplan.flight.geofence import DEFAULT_MARGIN_M, Geofence
from windplan.flight.log import FlightLog
from windplan.flight.wind import CfdWind, _check_grid, check_occupancy
from windplan.planning import ClearanceChecker, Plan

INSTALL_HINT = 'pip install -e ".[flight]"'

#: Crazyflie 2.1 Brushless: arm 0.043 m (rotorpy's params) + 55 mm propeller radius 0.0275 m
#: + about 1 cm of prop guard beyond the tips.
DEFAULT_VEHICLE_RADIUS_M = 0.08
#: Rotor plane above the lowest point (battery, legs) of a Crazyflie standing on the floor.
DEFAULT_FOOT_M = 0.03
#: Position integral gain [1/s^3] (x, y, z), acceleration per metre-second of error.
DEFAULT_KI = (4.0, 4.0, 8.0)
#: Largest integral acceleration [m/s^2] (x, y, z): anti-windup clamp. Steady rotor drag at
#: 5 m/s is about 3.8 m/s^2 horizontally and translational lift about 2.5 m/s^2 up.
DEFAULT_INTEGRAL_LIMIT = (6.0, 6.0, 4.0)
#: Hysteresis [m]: a touch ends when every point of the vehicle is this far clear again.
CONTACT_RELEASE_M = 0.005
#: Seconds a landing may overrun its expected duration before a ``timeout`` event ends it.
LANDING_GRACE_S = 5.0
#: Rim samples are this close [m] to the circle between them (the chord's sag), so that a rim
#: point turning with the vehicle cannot fake a new touch within the hysteresis.
RIM_SAG_M = 0.001
#: Vehicle dynamics engines: rotorpy's own code, or the same equations compiled (windplan.flight.dynamics).
ENGINES = ("rotorpy", "compiled")
#: The fail-safe descent accelerates to its speed at this rate [m/s^2] (the planner's default a_max).
LANDING_ACCELERATION_M_S2 = 1.0


def _rotorpy() -> dict[str, Any]:
    """rotorpy's vehicle, controller and Crazyflie 2.1 Brushless parameters, or a FlightError with the install hint."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyfliebrushless_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as exc:
        raise FlightError(f"the sim backend needs rotorpy (the flight extra): {INSTALL_HINT} ({exc})") from exc
    return {"Multirotor": Multirotor, "SE3Control": SE3Control, "quad_params": quad_params}


def _number(name: str, value: Any, *, strict: bool = False) -> float:
    """``value`` as a float that is finite and >= 0 (> 0 when ``strict``), else FlightError."""
    return check_number(value, name, minimum=0, strict=strict, error=FlightError)


def _vector3(name: str, value: Any) -> np.ndarray:
    return np.array(check_vector(value, name, minimum=0, broadcast=True, error=FlightError))


class IntegralSE3Control:
    """rotorpy's ``SE3Control`` with a clamped position integral.

    ``SE3Control`` commands ``F = m (-kp e - kd de + a_ref + g)`` and has no integral, so a
    steady wind leaves a steady offset ``drag / kp`` (0.5 m at 5 m/s). This wrapper adds
    ``-ki I`` to the reference acceleration, ``I = int e dt`` (``e`` = position - set-point),
    as the Crazyflie firmware's Mellinger controller does, and clamps ``ki I`` per axis to
    ``limit`` [m/s^2] (anti-windup: the integral cannot grow beyond what the limit lets it
    command). With ``kp = (6.5, 6.5, 15)``, ``kd = (4, 4, 9)`` (rotorpy's defaults) the loop
    ``s^3 + kd s^2 + kp s + ki`` is stable for ``ki < kp kd`` (26 and 135); the defaults
    (4, 4, 8) make its slowest pole about as fast as these kp, kd allow: -1.30 1/s
    horizontally (the best, at ki = 4) and -0.99 1/s vertically (best -1.00, at ki = 7).

    Parameters
    ----------
    controller
        An ``SE3Control``.
    ki
        ``(3,)`` integral gain [1/s^3]; 0 switches an axis' integral off.
    limit
        ``(3,)`` largest integral acceleration [m/s^2].
    """

    def __init__(self, controller: Any, ki: np.ndarray, limit: np.ndarray) -> None:
        self.controller = controller
        self.ki = np.asarray(ki, float)
        self.limit = np.asarray(limit, float)
        self._bound = np.divide(self.limit, self.ki, out=np.zeros(3), where=self.ki > 0)
        self.reset()

    def reset(self, acceleration: np.ndarray | None = None) -> None:
        """Zero the integral, or preset it so that it commands ``acceleration`` ``(3,)`` [m/s^2] (clamped)."""
        self.integral = np.zeros(3)
        if acceleration is not None:
            self.integral = np.clip(np.divide(acceleration, self.ki, out=np.zeros(3), where=self.ki > 0),
                                    -self._bound, self._bound)

    def update(self, t: float, state: dict[str, np.ndarray], flat: dict[str, Any], dt: float) -> dict[str, Any]:
        """Motor commands for ``state`` and the set-point ``flat``, integrating the error over ``dt`` [s]."""
        self.integral = np.clip(self.integral + (state["x"] - flat["x"]) * dt, -self._bound, self._bound)
        if self.ki.any():
            flat = dict(flat, x_ddot=flat["x_ddot"] - self.ki * self.integral)
        return self.controller.update(t, state, flat)

    def gains(self) -> dict[str, Any]:
        c = self.controller
        return {"kp_pos": np.asarray(c.kp_pos, float).tolist(), "kd_pos": np.asarray(c.kd_pos, float).tolist(),
                "kp_att": float(c.kp_att), "kd_att": float(c.kd_att), "ki_pos": self.ki.tolist(),
                "integral_limit_m_s2": self.limit.tolist()}


class ContactMonitor:
    """Counts touches of buildings and the floor by the vehicle (see the module docstring).

    Parameters
    ----------
    occupancy
        Boolean ``(nx, ny, nz)``, True in buildings.
    dx, origin
        Grid spacing [m] and lower corner [m]; the floor is ``z = origin[2]``.
    radius_m
        Disc (prop guard) radius [m].
    foot_m
        Lowest point [m] below the centre along the body z axis.
    """

    def __init__(self, occupancy: np.ndarray, dx: float, origin: np.ndarray, radius_m: float, foot_m: float) -> None:
        self.checker = ClearanceChecker(occupancy, dx, origin, 0.0)
        self.floor = float(np.asarray(origin, float)[2])
        n_rim = max(8, math.ceil(math.pi / math.acos(max(1.0 - RIM_SAG_M / radius_m, -1.0))))
        phi = 2 * np.pi * np.arange(n_rim) / n_rim
        rim = radius_m * np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
        self.body_points = np.vstack([rim, [0.0, 0.0, -foot_m]])
        self.touching = {"building": False, "floor": False}

    def clearances(self, position: np.ndarray, rotation: np.ndarray) -> dict[str, float]:
        """Smallest distance [m] of the vehicle to a building and to the floor (< 0: touching)."""
        pts = position + self.body_points @ rotation.T
        return {"building": float(self.checker.distance(pts).min()), "floor": float(pts[:, 2].min() - self.floor)}

    def update(self, t: float, position: np.ndarray, rotation: np.ndarray, *, floor: bool = True) -> list[dict[str, Any]]:
        """``contact`` events of the touches that begin at this state (``floor=False`` ignores the floor)."""
        return self._transition(t, position, self.clearances(position, rotation), floor)

    def _transition(self, t: float, position: np.ndarray, clearances: dict[str, float], floor: bool) -> list[dict[str, Any]]:
        events = []
        for what, clearance in clearances.items():
            if what == "floor" and not floor:
                continue
            if not self.touching[what] and clearance < 0:
                self.touching[what] = True
                events.append({"t": float(t), "kind": "contact", "detail": what, "position": np.asarray(position, float).tolist()})
            elif self.touching[what] and clearance > CONTACT_RELEASE_M:
                self.touching[what] = False
        return events

    def replay(self, t: np.ndarray, positions: np.ndarray, rotations: np.ndarray) -> list[dict[str, Any]]:
        """The events :meth:`update` gives for states ``(n, 3)`` positions and ``(n, 3, 3)`` rotations at
        times ``t`` ``(n,)`` one after the other, with the clearances computed in one vectorised pass."""
        pts = positions[:, None, :] + np.einsum("kj,nij->nki", self.body_points, rotations)  # (n, points, 3)
        building = self.checker.distance(pts.reshape(-1, 3)).reshape(len(t), -1).min(axis=1)
        floor = pts[:, :, 2].min(axis=1) - self.floor
        events = []
        for i in range(len(t)):
            events += self._transition(t[i], positions[i], {"building": float(building[i]), "floor": float(floor[i])},
                                       True)
        return events


class SimBackend:
    """Flies plans with rotorpy's Crazyflie 2.1 Brushless in a CFD wind (see the module docstring).

    Parameters
    ----------
    fields
        ``(4, nx, ny, nz)`` u, v, w [m/s, world frame], k [m^2/s^2]; zeros for still air.
    occupancy
        Boolean ``(nx, ny, nz)``, True in buildings.
    dx, origin
        Grid spacing [m] and lower corner [m] of the wind and building grid (the floor is at
        ``origin[2]``).
    sim_rate_hz
        Controller and integration rate [Hz] (500).
    log_rate_hz
        Log rate [Hz] (100), at most ``sim_rate_hz``.
    turbulence
        False flies in the mean field only.
    length_scale_m, max_length_scale_m, inflow_length_m
        Turbulence length scale options of :class:`~windplan.flight.wind.CfdWind` (``inflow_length_m``:
        the CFD inlet's ``L_u^x`` per cell height, None for a laminar or unknown inlet).
    vehicle_radius_m
        Prop-guard radius [m] for contacts (0.08: see :data:`DEFAULT_VEHICLE_RADIUS_M`).
    foot_m
        Depth [m] of the vehicle's lowest point below its rotor plane (0.03).
    position_ki
        Position integral gain [1/s^3], one or (x, y, z); 0 switches it off (rotorpy's plain
        ``SE3Control``). See :class:`IntegralSE3Control`.
    integral_limit_m_s2
        Anti-windup clamp of the integral acceleration [m/s^2], one or (x, y, z).
    settle_s
        Hover [s] at the start before the trajectory (2.0). The vehicle starts in the hover
        equilibrium of the mean wind there (attitude, rotor speeds, integral), so the settle
        lets the gusts and the controller's residual settle, as a real vehicle hovers after
        take-off; without the integral it lets the drag offset build (PD poles -2 +- 1.6j 1/s).
    geofence_margin_m
        Growth [m] of the plan's corridor for the geofence
        (:data:`~windplan.flight.geofence.DEFAULT_MARGIN_M`, as every backend).
    landing_speed_m_s
        Descent speed [m/s] of the fail-safe landing (0.3).
    tracking_lost_at_s
        Fault injection: tracking is lost at this trajectory time [s]; None (default) never.
    wind_source
        Free text naming the wind (file, scenario), stored in the log's metadata.
    engine
        ``"rotorpy"`` (default): rotorpy's ``Multirotor.step`` and ``SE3Control``;
        ``"compiled"``: the same equations and RK45 step compiled with numba
        (:mod:`windplan.flight.dynamics`, checked against rotorpy in the tests), for studies of
        many flights.
    """

    name = "sim"

    def __init__(
        self,
        fields: np.ndarray,
        occupancy: np.ndarray,
        dx: float,
        origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        *,
        sim_rate_hz: float = 500.0,
        log_rate_hz: float = 100.0,
        turbulence: bool = True,
        length_scale_m: float | None = None,
        max_length_scale_m: float | None = None,
        inflow_length_m: np.ndarray | None = None,
        vehicle_radius_m: float = DEFAULT_VEHICLE_RADIUS_M,
        foot_m: float = DEFAULT_FOOT_M,
        position_ki: float | tuple[float, float, float] = DEFAULT_KI,
        integral_limit_m_s2: float | tuple[float, float, float] = DEFAULT_INTEGRAL_LIMIT,
        settle_s: float = 2.0,
        geofence_margin_m: float = DEFAULT_MARGIN_M,
        landing_speed_m_s: float = 0.3,
        tracking_lost_at_s: float | None = None,
        wind_source: str = "cfd",
        engine: str = "rotorpy",
    ) -> None:
        self.sim_rate_hz = _number("sim_rate_hz", sim_rate_hz, strict=True)
        self.log_rate_hz = _number("log_rate_hz", log_rate_hz, strict=True)
        if self.log_rate_hz > self.sim_rate_hz:
            raise FlightError(f"log_rate_hz ({self.log_rate_hz}) must not exceed sim_rate_hz ({self.sim_rate_hz}): "
                              "the log would hold interpolated, not simulated, samples")
        self.vehicle_radius_m = _number("vehicle_radius_m", vehicle_radius_m, strict=True)
        self.foot_m = _number("foot_m", foot_m)
        self.position_ki = _vector3("position_ki", position_ki)
        self.integral_limit = _vector3("integral_limit_m_s2", integral_limit_m_s2)
        self.settle_s = _number("settle_s", settle_s)
        self.geofence_margin_m = _number("geofence_margin_m", geofence_margin_m)
        self.landing_speed_m_s = _number("landing_speed_m_s", landing_speed_m_s, strict=True)
        self.tracking_lost_at_s = None if tracking_lost_at_s is None else _number("tracking_lost_at_s", tracking_lost_at_s)
        self.wind_source = str(wind_source)
        if engine not in ENGINES:
            raise FlightError(f"unknown sim engine {engine!r}; choose one of {list(ENGINES)}")
        self.engine = str(engine)
        self.wind = CfdWind(fields, dx, origin, occupancy=occupancy, turbulence=turbulence,
                            length_scale_m=length_scale_m, max_length_scale_m=max_length_scale_m,
                            inflow_length_m=inflow_length_m)
        self.dx, self.origin = _check_grid(dx, origin)
        self.occupancy = check_occupancy(occupancy, self.wind.shape)
        self._rp = _rotorpy()

    # --- one flight ---------------------------------------------------------------------------
    def _vehicle(self, start: np.ndarray) -> tuple[Any, dict[str, np.ndarray], IntegralSE3Control]:
        params = copy.deepcopy(self._rp["quad_params"])
        hover = math.sqrt(params["mass"] * GRAVITY / (params["num_rotors"] * params["k_eta"]))
        state = {"x": start.copy(), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
                 "wind": np.zeros(3), "rotor_speeds": np.full(params["num_rotors"], hover)}
        se3 = self._rp["SE3Control"](params)
        if self.engine == "compiled":
            from windplan.flight.dynamics import CompiledMultirotor, CompiledSE3Control

            return CompiledMultirotor(params), state, IntegralSE3Control(CompiledSE3Control(se3), self.position_ki,
                                                                         self.integral_limit)
        # RK45 as rotorpy's default, started at the full step: rotorpy would pick the first step
        # by scipy's heuristic each step (two extra evaluations of the dynamics), which the error
        # control then takes back to the step anyway (bit-identical flights, less CPU)
        vehicle = self._rp["Multirotor"](params, initial_state=copy.deepcopy(state),
                                         control_abstraction="cmd_motor_speeds", aero=True,
                                         integrator_kwargs={"method": "RK45", "first_step": 1.0 / self.sim_rate_hz})
        return vehicle, state, IntegralSE3Control(se3, self.position_ki, self.integral_limit)

    @staticmethod
    def _hover(vehicle: Any, state: dict[str, np.ndarray], wind: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Attitude ``(3, 3)``, rotor speeds [rad/s] and aerodynamic acceleration [m/s^2] (world) of
        the vehicle hovering at rest in ``wind`` [m/s], with zero yaw.

        A fixed point: the attitude and rotor speeds that hold the vehicle still depend on the
        aerodynamic force (rotor drag, translational lift, inflow), which depends on them
        through the body-frame airspeed. Starting level at hover speeds, ten rounds converge
        to well below a millimetre per second squared in 5 m/s.
        """
        n = len(state["rotor_speeds"])
        weight = np.array([0.0, 0.0, vehicle.mass * GRAVITY])
        rot, omega, aero = np.eye(3), state["rotor_speeds"].copy(), np.zeros(3)
        for _ in range(10):
            force_b, _ = vehicle.compute_body_wrench(np.zeros(3), omega, rot.T @ -np.asarray(wind, float))
            aero = rot @ (force_b - np.array([0.0, 0.0, vehicle.k_eta * np.sum(omega**2)]))
            need = weight - aero  # the rotors' commanded thrust vector
            b3 = need / np.linalg.norm(need)
            b2 = np.cross(b3, [1.0, 0.0, 0.0])
            b2 /= np.linalg.norm(b2)
            rot = np.column_stack([np.cross(b2, b3), b2, b3])
            omega = np.full(n, math.sqrt(np.linalg.norm(need) / (n * vehicle.k_eta)))
        return rot, omega, aero / vehicle.mass

    def _descent(self, p0: np.ndarray, tau: float) -> dict[str, np.ndarray]:
        """Set-point ``tau`` [s] into the fail-safe descent from ``p0``: accelerate down at
        :data:`LANDING_ACCELERATION_M_S2` to ``landing_speed_m_s``, then descend at that speed."""
        v, a = self.landing_speed_m_s, LANDING_ACCELERATION_M_S2
        t_ramp = v / a
        if tau < t_ramp:
            dz, vz, az = 0.5 * a * tau**2, a * tau, a
        else:
            dz, vz, az = 0.5 * a * t_ramp**2 + v * (tau - t_ramp), v, 0.0
        return {"x": p0 - np.array([0.0, 0.0, dz]), "x_dot": np.array([0.0, 0.0, -vz]),
                "x_ddot": np.array([0.0, 0.0, -az]), "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3)}

    def _fly_nominal(self, vehicle: Any, state: dict[str, np.ndarray], control: IntegralSE3Control, ref: np.ndarray,
                     n_settle: int, dt: float, fence: Geofence, seed: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The whole flight in one compiled call (:func:`windplan.flight.dynamics.fly_nominal`): step times
        and records ``(n, 13)``, or None when a fail-safe or a divergence stops it."""
        from windplan.flight.dynamics import NOMINAL_COMPLETED, fly_nominal

        n = len(ref)
        t = (np.arange(n) - n_settle) * dt
        lost = -1
        if self.tracking_lost_at_s is not None:
            hit = np.flatnonzero(t >= self.tracking_lost_at_s - 1e-12)
            lost = int(hit[0]) if hit.size else -1
        wind = self.wind
        normals = np.random.default_rng(int(seed)).standard_normal((n, 3))  # CfdWind's draws, in its order
        s0 = np.concatenate([state["x"], state["v"], state["q"], state["w"], np.zeros(3), state["rotor_speeds"]])
        se3 = control.controller
        records, steps, outcome = fly_nominal(
            s0.astype(np.float64), control.integral.astype(np.float64), np.ascontiguousarray(ref), int(n_settle),
            float(dt), control.ki, control._bound, se3._gains, se3._mass, se3._g, se3._k_eta, se3._inertia,
            se3._tm_to_f, vehicle._p, vehicle._geometry, vehicle._directions, vehicle._inv_inertia,
            *vehicle._tableau, wind._grid, wind.origin, wind.dx, wind.turbulence,
            -1.0 if wind.length_scale_m is None else wind.length_scale_m, wind.max_length_scale_m, normals,
            np.asarray(fence.box.lo, float), np.asarray(fence.box.hi, float), lost)
        if outcome != NOMINAL_COMPLETED:
            return None
        return t[:steps], records

    def _failsafe_reason(self, t: float, x: np.ndarray, fence: Geofence) -> tuple[str, str] | None:
        """Event kind and detail of a fail-safe that triggers at time ``t`` and position ``x``, or None."""
        if self.tracking_lost_at_s is not None and t >= self.tracking_lost_at_s - 1e-12:
            return "tracking_lost", f"tracking lost (fault injected at {self.tracking_lost_at_s:g} s)"
        if not fence.contains(x):
            excess = float(fence.excess(x))
            return "geofence", f"left the geofence lo={fence.box.lo} hi={fence.box.hi} by {excess:.3f} m"
        return None

    def fly(self, plan: Plan, *, trial: int = 0, seed: int = 0) -> FlightLog:
        """Fly ``plan`` once; ``seed`` drives the turbulence (same seed, same log).

        Raises
        ------
        FlightError
            If the plan leaves its geofence (before anything flies), the seed is negative, or
            the simulated vehicle diverges.
        """
        fence = Geofence.for_plan(plan, self.geofence_margin_m)
        fence.check_plan(plan)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise FlightError(f"seed must be an integer >= 0, got {seed!r}")
        traj = plan.reference
        dt = 1.0 / self.sim_rate_hz
        n_settle = round(self.settle_s * self.sim_rate_hz)
        n_traj = math.ceil(traj.duration * self.sim_rate_hz - 1e-9)
        # the set-points of the whole trajectory, vectorised (t < 0 clamps to the start, at rest)
        t_ref = np.arange(-n_settle, n_traj + 1) * dt
        ref = [traj.derivative(t_ref, order) for order in range(5)]
        start = ref[0][0].copy()
        vehicle, state, control = self._vehicle(start)
        # as after a long hover: the vehicle starts still, tilted into the mean wind at the hover
        # rotor speeds there, its integral cancelling the wind's force; the settle removes the rest
        rot0, omega0, acc0 = self._hover(vehicle, state, self.wind.mean(start))
        state.update(q=Rotation.from_matrix(rot0).as_quat(), rotor_speeds=omega0)
        control.reset(acc0)
        contacts = ContactMonitor(self.occupancy, self.dx, self.origin, self.vehicle_radius_m, self.foot_m)
        self.wind.reset(int(seed))

        events: list[dict[str, Any]] = []
        rec_t: list[float] = []
        rec: list[np.ndarray] = []
        failsafe: tuple[float, np.ndarray] | None = None  # time and position where the landing began
        failsafe_kind: str | None = None
        landing_deadline = math.inf
        completed = False
        wall0 = time.perf_counter()
        k = -n_settle
        if self.engine == "compiled":
            nominal = self._fly_nominal(vehicle, state, control, np.stack(ref[:3], axis=1), n_settle, dt, fence, seed)
            if nominal is not None:  # else a fail-safe triggers: fly it step by step below, where they live
                rec_t, rec = nominal
                rots = np.stack([rotation_matrix(q) for q in rec[:, 6:10]])
                events = contacts.replay(rec_t, rec[:, 0:3], rots)
                completed = True
        while not completed:
            t = k * dt
            x = state["x"]
            rot = rotation_matrix(np.asarray(state["q"], dtype=np.float64))
            state["wind"] = self.wind.update(t, x)
            rec_t.append(t)
            rec.append(np.concatenate([x, state["v"], state["q"], state["w"]]))
            events += contacts.update(t, x, rot, floor=failsafe is None)

            if failsafe is None:
                if k >= n_traj:
                    completed = True
                    break
                reason = self._failsafe_reason(t, x, fence)
                if reason is not None:
                    failsafe, failsafe_kind = (t, x.copy()), reason[0]
                    events.append({"t": t, "kind": reason[0], "detail": reason[1], "position": x.tolist()})
                    events.append({"t": t, "kind": "landing", "detail": f"vertical descent at {self.landing_speed_m_s:g} m/s "
                                   f"from z = {x[2]:.3f} m", "position": x.tolist()})
                    height = max(x[2] - self.origin[2] - self.foot_m, 0.0)
                    ramp = self.landing_speed_m_s / LANDING_ACCELERATION_M_S2
                    landing_deadline = t + ramp + height / self.landing_speed_m_s + LANDING_GRACE_S
            if failsafe is not None:
                if contacts.clearances(x, rot)["floor"] <= 0:
                    events.append({"t": t, "kind": "landed", "detail": f"on the floor {t - failsafe[0]:.2f} s after the "
                                   f"{failsafe_kind} fail-safe", "position": x.tolist()})
                    break
                if t >= landing_deadline:
                    events.append({"t": t, "kind": "timeout", "detail": f"not on the floor {t - failsafe[0]:.2f} s after "
                                   f"the {failsafe_kind} fail-safe; simulation stopped", "position": x.tolist()})
                    break
                flat = self._descent(failsafe[1], t - failsafe[0])
            else:
                i = k + n_settle
                flat = {"x": ref[0][i], "x_dot": ref[1][i], "x_ddot": ref[2][i], "x_dddot": ref[3][i], "x_ddddot": ref[4][i]}
            flat.update(yaw=0.0, yaw_dot=0.0, yaw_ddot=0.0)
            cmd = control.update(t, state, flat, dt)
            state = vehicle.step(state, cmd, dt)
            if not (np.all(np.isfinite(state["x"])) and np.linalg.norm(state["v"]) < 100.0):
                raise FlightError(f"the simulated vehicle diverged at t={t + dt:.3f} s (position {state['x']}, "
                                  f"velocity {state['v']}); try a higher sim_rate_hz")
            k += 1
        wall = time.perf_counter() - wall0

        t_fs = None if failsafe is None else float(failsafe[0])
        t0 = 0.0 if t_fs is None else min(0.0, t_fs)  # a fail-safe while settling: the log starts there
        t_end = traj.duration if completed else rec_t[-1]
        t_log = t0 + log_clock(t_end - t0, self.log_rate_hz)
        position, velocity, attitude, rates = _resample(np.asarray(rec_t), np.asarray(rec), t_log)
        meta = {
            "backend": self.name, "trial": int(trial), "seed": int(seed),
            "sim_rate_hz": self.sim_rate_hz, "log_rate_hz": self.log_rate_hz, "settle_s": self.settle_s,
            "wind": dict(self.wind.describe(), source=self.wind_source),
            "vehicle": "Crazyflie 2.1 Brushless (rotorpy crazyfliebrushless_params, aero=True, cmd_motor_speeds)",
            "vehicle_radius_m": self.vehicle_radius_m, "foot_m": self.foot_m,
            "gains": control.gains(), "geofence": {"lo": list(fence.box.lo), "hi": list(fence.box.hi)},
            "tracking_lost_at_s": self.tracking_lost_at_s, "landing_speed_m_s": self.landing_speed_m_s,
            "completed": completed, "failsafe": failsafe_kind, "failsafe_t": t_fs,
            "simulated_s": float(rec_t[-1] - rec_t[0]), "wall_s": wall,
            "reference": "poly4d" if plan.poly4d else "spline", "wind_compensated": plan.command is not None,
            "engine": self.engine,
        }
        return FlightLog(t=t_log, position=position, velocity=velocity, attitude=attitude, angular_velocity=rates,
                         target=plan.target.position(t_log), events=events, meta=meta)


def _resample(t: np.ndarray, states: np.ndarray, t_log: np.ndarray) -> tuple[np.ndarray, ...]:
    """Position, velocity, attitude and body rates at ``t_log`` from the step records ``states``
    ``(n, 13)`` (x, v, q, w) at times ``t``: linear in between, slerp for the attitude."""
    keep = t >= t_log[0] - (t[1] - t[0] if len(t) > 1 else 0.0)
    t, states = t[keep], states[keep]
    return (resample(t_log, t, states[:, 0:3]), resample(t_log, t, states[:, 3:6]),
            resample_attitude(t_log, t, states[:, 6:10]), resample(t_log, t, states[:, 10:13]))
