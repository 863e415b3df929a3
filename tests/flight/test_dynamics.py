"""The compiled multirotor and controller against rotorpy's own code: the same numbers."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from windplan.flight.dynamics import CompiledMultirotor, CompiledSE3Control, rotation_matrix
from windplan.flight.sim import SimBackend

rotorpy = pytest.importorskip("rotorpy")
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.vehicles.crazyfliebrushless_params import quad_params
from rotorpy.vehicles.multirotor import Multirotor


def _random_state(rng):
    q = rng.normal(size=4)
    return {"x": rng.normal(size=3), "v": rng.normal(size=3), "q": q / np.linalg.norm(q), "w": 2 * rng.normal(size=3),
            "wind": 5 * rng.normal(size=3), "rotor_speeds": rng.uniform(1000, 2500, 4)}


def test_a_step_the_wrench_and_the_controller_match_rotorpy():
    rng = np.random.default_rng(0)
    params = dict(quad_params, k_flap=2e-7, c_Dx=1e-4, c_Dy=2e-4, c_Dz=3e-4)  # every term of the wrench in play
    ref = Multirotor(params, control_abstraction="cmd_motor_speeds", aero=True,
                     integrator_kwargs={"method": "RK45", "first_step": 0.002})  # as the simulator builds it
    fast = CompiledMultirotor(params)
    control, fast_control = SE3Control(params), CompiledSE3Control(SE3Control(params))
    for _ in range(50):
        state = _random_state(rng)
        cmd = {"cmd_motor_speeds": rng.uniform(-200, 3500, 4)}  # outside the motor range too: clipped alike
        a, b = ref.step(copy.deepcopy(state), cmd, 0.002), fast.step(copy.deepcopy(state), cmd, 0.002)
        for key in a:
            np.testing.assert_allclose(b[key], a[key], rtol=1e-10, atol=1e-10, err_msg=key)  # summation order
        airspeed = 4 * rng.normal(size=3)
        for x, y in zip(ref.compute_body_wrench(state["w"], state["rotor_speeds"], airspeed),
                        fast.compute_body_wrench(state["w"], state["rotor_speeds"], airspeed)):
            np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-15)
        flat = {"x": rng.normal(size=3), "x_dot": rng.normal(size=3), "x_ddot": rng.normal(size=3),
                "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3), "yaw": float(rng.normal()), "yaw_dot": float(rng.normal())}
        np.testing.assert_allclose(fast_control.update(0.0, state, flat)["cmd_motor_speeds"],
                                   control.update(0.0, state, flat)["cmd_motor_speeds"], rtol=1e-12)
        np.testing.assert_allclose(rotation_matrix(state["q"] * 3.0),
                                   __import__("scipy.spatial.transform").spatial.transform.Rotation.from_quat(
                                       state["q"]).as_matrix(), atol=1e-15)


def test_a_stiff_step_is_subdivided_as_scipy_does():
    """A 0.2 s step in a fast spin makes RK45 reject and subdivide: the compiled loop follows scipy's rules."""
    rng = np.random.default_rng(1)
    ref = Multirotor(quad_params, control_abstraction="cmd_motor_speeds", aero=True,
                     integrator_kwargs={"method": "RK45", "first_step": 0.2})
    fast = CompiledMultirotor(quad_params)
    state = _random_state(rng)
    state["w"] = np.array([30.0, -20.0, 10.0])
    cmd = {"cmd_motor_speeds": np.array([3000.0, 500.0, 3000.0, 500.0])}
    a, b = ref.step(copy.deepcopy(state), cmd, 0.2), fast.step(copy.deepcopy(state), cmd, 0.2)
    for key in a:
        np.testing.assert_allclose(b[key], a[key], rtol=1e-10, atol=1e-10, err_msg=key)


@pytest.mark.parametrize("inflow_length", [None, 1.0])
def test_a_whole_flight_in_the_cfd_wind_is_the_same_in_both_engines(scenario1_flow, short_plan, inflow_length):
    nz = scenario1_flow.fields.shape[3]
    kw = {"settle_s": 0.5, "inflow_length_m": None if inflow_length is None else np.full(nz, inflow_length)}
    ref = SimBackend(scenario1_flow.fields, scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin, **kw)
    fast = SimBackend(scenario1_flow.fields, scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin,
                      engine="compiled", **kw)
    a, b = ref.fly(short_plan, seed=4), fast.fly(short_plan, seed=4)
    assert b.meta["engine"] == "compiled" and a.meta["engine"] == "rotorpy"
    np.testing.assert_allclose(b.position, a.position, atol=1e-9)
    np.testing.assert_allclose(b.attitude, a.attitude, atol=1e-9)
    assert b.events == a.events


def test_an_unknown_engine_or_motor_noise_is_refused(scenario1_flow):
    from windplan.flight import FlightError

    with pytest.raises(FlightError, match="unknown sim engine 'jax'"):
        SimBackend(scenario1_flow.fields, scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin,
                   engine="jax")
    with pytest.raises(ValueError, match="no motor noise"):
        CompiledMultirotor(dict(quad_params, motor_noise_std=1.0))


def test_a_fail_safe_in_the_compiled_engine_flies_as_rotorpy_does(scenario1_flow, short_plan):
    """A lost tracking stops the compiled loop; the flight is then flown step by step, as rotorpy's engine does."""
    kw = {"settle_s": 0.2, "tracking_lost_at_s": 0.4, "landing_speed_m_s": 1.0}
    flow = (scenario1_flow.fields, scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin)
    a = SimBackend(*flow, **kw).fly(short_plan, seed=2)
    b = SimBackend(*flow, engine="compiled", **kw).fly(short_plan, seed=2)
    assert [e["kind"] for e in b.events] == ["tracking_lost", "landing", "landed"] and not b.completed
    np.testing.assert_allclose(b.position, a.position, atol=1e-9)
    assert [(e["kind"], e["t"]) for e in b.events] == [(e["kind"], e["t"]) for e in a.events]
