"""Wind pre-compensation (windplan.planning.compensation) flown in the simulator through the shipped
scenario-1 CFD wind: the loop model predicts the simulator's tracking error (in the wind and in still
air), the command flies the path closer, fades out only where it would be unsafe, stays safe, and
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
from windplan.planning.compensation import RAMP_S, TAPER_S, predicted_error, safety_fade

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


def _flown_error(flow, plan, fields):
    """The simulator's tracking error ``(n, 3)`` [m] of ``plan`` (mean wind ``fields``, no gusts) at the times of
    :func:`predicted_error`, and that prediction."""
    sim = SimBackend(fields, flow.occupancy, flow.dx, flow.origin, turbulence=False, engine="compiled")
    log = sim.fly(plan, seed=0)
    t, predicted = predicted_error(plan.trajectory, fields[:3], flow.dx, flow.origin, VehicleModel())
    on = (log.t >= 0) & (log.t <= plan.trajectory.duration)
    flown = np.stack([np.interp(t, log.t[on], (log.position - log.target)[on, i]) for i in range(3)], axis=1)
    return t, flown, predicted


def _rms(e):
    return float(np.sqrt((e**2).sum(axis=1).mean()))


def test_the_loop_model_predicts_the_simulator_s_tracking_error_in_the_wind(scenario1_flow, plans):
    plain, _ = plans
    _, flown, predicted = _flown_error(scenario1_flow, plain, scenario1_flow.fields)
    for axis in (0, 1):  # along and across the wind, where the drag of the mean wind acts
        x, y = predicted[:, axis], flown[:, axis]
        # r^2 > 1/4: the model explains at least a quarter of the axis's error variance (a wrong or absent
        # model explains none); slope in (0.5, 1.5): commanding r - e removes at least half of the error the
        # model predicts, |1 - slope| < 0.5, the premise of the compensation
        assert np.corrcoef(x, y)[0, 1] > 0.5, axis
        assert 0.5 < np.polyfit(x, y, 1)[0] < 1.5, axis
    # What the compensation leaves to first order, e_flown - e_predicted, is less than the error itself
    # (with no prediction it would be all of it). Not asserted on z: the per-axis linear model predicts the
    # vertical error poorly here (correlation about 0.1), and the compensation's z part is small (a few cm).
    assert _rms(flown - predicted) < 0.8 * _rms(flown)


def test_in_still_air_the_prediction_is_the_flown_error(scenario1_flow, plans):
    plain, _ = plans
    t, flown, predicted = _flown_error(scenario1_flow, plain, np.zeros_like(scenario1_flow.fields))
    # Still air leaves only the drag of the vehicle's own airspeed, linear in both the simulator and the
    # model; what they do not share is the attitude loop's lag, small at 0.5 m/s: the prediction is the error.
    assert 0.005 < _rms(flown) < 0.05  # a small error, but there is one
    assert _rms(flown - predicted) < 0.25 * _rms(flown)
    for axis in (0, 1):
        assert np.corrcoef(predicted[:, axis], flown[:, axis])[0, 1] > 0.95, axis
    # and the still-air plan commands exactly that prediction away, until the taper of its last TAPER_S
    still = _plan(scenario1_flow, wind=np.zeros_like(scenario1_flow.fields[:3]))
    early = t <= still.trajectory.duration - TAPER_S
    np.testing.assert_allclose((still.trajectory.position(t) - still.command.position(t))[early], predicted[early],
                               atol=1e-9)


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
    # Closer, not by a fitted factor: how much it can gain is bounded by the prediction test above.
    assert db < da, (da, db)


def test_the_fade_drops_the_compensation_on_one_unsafe_stretch_only():
    t = np.linspace(0.0, 20.0, 2001)
    window = 0.5
    weight = safety_fade(t, np.linspace(8.0, 9.0, 11), window)  # one unsafe stretch, 8 to 9 s
    inside = (t >= 8.0 - window) & (t <= 9.0 + window)
    outside = (t <= 8.0 - window - RAMP_S) | (t >= 9.0 + window + RAMP_S)
    assert np.all(weight[inside] == 0.0) and np.all(weight[outside] == 1.0)
    ramp_in = (t > 8.0 - window - RAMP_S) & (t < 8.0 - window)
    assert np.all(np.diff(weight[ramp_in]) <= 0) and 0 < weight[ramp_in].min() and weight[ramp_in].max() < 1
    mid = np.argmin(np.abs(t - (8.0 - window - RAMP_S / 2)))
    assert weight[mid] == pytest.approx(0.5)  # a smoothstep, half-way down half-way along
    np.testing.assert_array_equal(safety_fade(t, np.zeros(0), window), np.ones_like(t))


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
