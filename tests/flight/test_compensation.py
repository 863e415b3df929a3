"""Wind pre-compensation (windplan.planning.compensation) flown in the simulator through the shipped
scenario-1 CFD wind: the command cancels most of the mean wind's tracking error, stays safe, and
round-trips through the plan file."""

from __future__ import annotations

import numpy as np
import pytest

from windplan.challenge import ChallengeWeights
from windplan.challenge.vehicle import VehicleModel
from windplan.flight import Geofence
from windplan.flight.score import score_flight
from windplan.flight.sim import SimBackend
from windplan.geometry import Box
from windplan.planning import PlanningError, load_plan, plan_flight
from windplan.planning.compensation import predicted_error

CORRIDOR = Box((0.5, 0.5, 0.3), (3.5, 2.5, 2.6))  # conf/scenario/scenario1.yaml
WEIGHTS = ChallengeWeights(sigma_m=0.15)
START, GOAL = (0.7, 2.0, 0.8), (3.3, 1.0, 0.8)  # scenario 1's default mission


def _plan(flow, *, wind=None, corridor=CORRIDOR, poly4d_error_m=0.02):
    return plan_flight(flow.challenge(), flow.occupancy, START, GOAL, dx=flow.dx, origin=flow.origin,
                       corridor=corridor, clearance_m=0.1, v_max=0.5, a_max=1.0, poly4d_error_m=poly4d_error_m,
                       weights=WEIGHTS.as_dict(), wind=wind, vehicle=None if wind is None else VehicleModel())


@pytest.fixture(scope="module")
def plans(scenario1_flow):
    return _plan(scenario1_flow), _plan(scenario1_flow, wind=scenario1_flow.fields[:3])


def test_the_compensated_command_flies_the_planned_path_closer(scenario1_flow, plans):
    plain, compensated = plans
    # the path hugs the tower at the clearance and the wind pushes it off: part of the command would cross it
    assert 0 < compensated.provenance.wind_compensation <= 1.0 and plain.command is None
    np.testing.assert_allclose(compensated.trajectory.position(np.linspace(0, 5, 50)),
                               plain.trajectory.position(np.linspace(0, 5, 50)))  # the same path to fly
    assert np.abs(compensated.command.position(np.linspace(0, 8, 80)) - plain.trajectory.position(
        np.linspace(0, 8, 80))).max() > 0.03  # commanded off it by the predicted error
    sim = SimBackend(*_flow(scenario1_flow), turbulence=False, engine="compiled")
    a, b = sim.fly(plain, seed=0), sim.fly(compensated, seed=0)
    np.testing.assert_allclose(b.target, compensated.trajectory.position(b.t))  # judged against the path
    da = score_flight(a, scenario1_flow.challenge(), scenario1_flow.dx, scenario1_flow.origin)["mean_displacement_m"]
    db = score_flight(b, scenario1_flow.challenge(), scenario1_flow.dx, scenario1_flow.origin)["mean_displacement_m"]
    assert db < 0.8 * da, (da, db)


def test_still_air_needs_no_compensation(scenario1_flow, plans):
    plain, _ = plans
    t, e = predicted_error(plain.trajectory, np.zeros_like(scenario1_flow.fields[:3]), scenario1_flow.dx,
                           scenario1_flow.origin, VehicleModel())
    # the vehicle's own airspeed still drags: only that part, small and smooth, remains
    assert np.abs(e).max() < 0.05 and t[0] == 0 and t[-1] == pytest.approx(plain.trajectory.duration)
    still = _plan(scenario1_flow, wind=np.zeros_like(scenario1_flow.fields[:3]))
    drift = np.abs(still.command.position(t) - still.trajectory.position(t)).max()
    assert drift == pytest.approx(np.abs(e).max(), rel=0.5)


def test_the_command_stays_in_the_corridor_and_the_plan_file_keeps_it(tmp_path, scenario1_flow, plans):
    _, compensated = plans
    lo, hi = np.asarray(CORRIDOR.lo), np.asarray(CORRIDOR.hi)
    _, pos = compensated.command.sample(0.01)
    tol = scenario1_flow.dx / 8  # the trajectory's own tolerance
    assert np.all(pos >= lo - tol) and np.all(pos <= hi + tol)
    Geofence.for_plan(compensated, 0.3).check_plan(compensated)  # its pieces (of the command) inside the fence
    compensated.save_json(tmp_path / "p.json")
    back = load_plan(tmp_path / "p.json")
    t = np.linspace(0, compensated.trajectory.duration, 200)
    np.testing.assert_allclose(back.command.position(t), compensated.command.position(t), atol=1e-12)
    np.testing.assert_allclose(back.target.position(t), compensated.trajectory.position(t), atol=1e-12)
    # a tight box leaves no room for the full compensation: it is faded out there, never outside
    tight = Box((0.55, 0.9, 0.7), (3.4, 2.1, 1.05))
    narrow = _plan(scenario1_flow, wind=10 * scenario1_flow.fields[:3], corridor=tight, poly4d_error_m=None)
    assert narrow.provenance.wind_compensation < 1.0
    if narrow.command is not None:
        _, pos = narrow.command.sample(0.01)
        assert np.all(pos >= np.asarray(tight.lo) - tol) and np.all(pos <= np.asarray(tight.hi) + tol)


def test_compensation_needs_a_vehicle_and_a_finite_wind(scenario1_flow):
    with pytest.raises(PlanningError, match="wind compensation needs the vehicle model"):
        plan_flight(scenario1_flow.challenge(), scenario1_flow.occupancy, START, GOAL, dx=scenario1_flow.dx,
                    origin=scenario1_flow.origin, corridor=CORRIDOR, clearance_m=0.1, poly4d_error_m=None,
                    wind=scenario1_flow.fields[:3])
    bad = scenario1_flow.fields[:3].copy()
    bad[0, 3, 3, 3] = np.nan
    with pytest.raises(PlanningError, match=r"must be finite \(3, nx, ny, nz\)"):
        _plan(scenario1_flow, wind=bad, poly4d_error_m=None)


def _flow(flow):
    return flow.fields, flow.occupancy, flow.dx, flow.origin
