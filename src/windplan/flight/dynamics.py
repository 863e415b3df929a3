"""The simulator's compiled flight and rotorpy's multirotor and controller as the simulator calls them.

The equations and the loop step are :mod:`windplan.challenge.dynamics` (compiled with numba,
shared with the planner's rollout); this module adds

* :func:`~windplan.challenge.dynamics.fly_nominal` (re-exported): the simulator's whole step
  loop (wind with its OU gusts, the position integral, controller, dynamics) for a flight
  without fail-safe, in one compiled call. It stops at the first fail-safe (geofence, lost
  tracking) or divergence and says so; the simulator then flies that flight step by step in
  Python, where the fail-safes live;
* :class:`CompiledMultirotor` and :class:`CompiledSE3Control`, which take rotorpy's own parameter
  dictionary and controller and offer the methods the simulator calls (``step``,
  ``compute_body_wrench``, ``update``).

The simulator (:class:`windplan.flight.sim.SimBackend`) flies rotorpy's ``Multirotor`` and
``SE3Control``, written for clarity: one 2 ms step builds scipy ``Rotation`` objects and small
arrays dozens of times and runs ``scipy.integrate.solve_ivp``, so a flight costs more CPU time
than it lasts (docs/flight.md gives the measured rate), too much for studies of hundreds of
flights on a shared machine. ``SimBackend(engine="compiled")`` uses these; the default stays
rotorpy's code. ``tests/flight/test_dynamics.py`` checks a step, the wrench and the controller
against rotorpy to 1e-12 and a whole flight in the CFD wind against rotorpy's own engine.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from windplan.challenge.dynamics import (
    NOMINAL_COMPLETED,
    NOMINAL_DIVERGED,
    NOMINAL_FAILSAFE,
    _inertia,
    _tableau,
    body_wrench,
    fly_nominal,
    pack_parameters,
    rk45_step,
    rotation_matrix,
    se3_motor_speeds,
)

__all__ = ["NOMINAL_COMPLETED", "NOMINAL_DIVERGED", "NOMINAL_FAILSAFE", "CompiledMultirotor", "CompiledSE3Control",
           "fly_nominal", "rotation_matrix"]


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
