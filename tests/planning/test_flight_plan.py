import json
from itertools import pairwise

import numpy as np
import pytest

from windplan.geometry import Box
from windplan.planning import (
    MAX_PIECES,
    PLAN_VERSION,
    ClearanceChecker,
    PlanningError,
    Provenance,
    evaluate_poly4d,
    find_path,
    fit_poly4d,
    fit_trajectory,
    load_plan,
    pack_poly4d,
    plan_flight,
    polyline_cost,
    shortcut,
)
from windplan.planning.crazyflie import fit_piece


@pytest.fixture
def tower_plan(tower_scene):
    occ, dx, origin = tower_scene
    rng = np.random.default_rng(0)
    cost = 1.0 + rng.uniform(0, 2, occ.shape)
    cost[occ] = np.inf
    start = origin + np.array([0.75, 4.1, 0.6])
    goal = origin + np.array([9.3, 3.9, 0.6])
    plan = plan_flight(cost, occ, start, goal, dx=dx, origin=tuple(origin), clearance_m=0.15, v_max=0.8, a_max=1.5,
                       provenance=Provenance(scenario="tower"), weights={"w0": 1.0})
    return plan, cost, occ, dx, origin


def dense_samples(a, b, h):
    n = int(np.ceil(np.linalg.norm(b - a) / h)) + 1
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def test_shortcut_never_crosses_buildings_and_bounds_cost(tower_scene, make_field):
    occ, dx, origin = tower_scene
    checker = ClearanceChecker(occ, dx, origin, radius=0.1)
    for seed in range(3):
        cost = make_field(occ.shape, seed, blocked=0.0)
        cost[occ] = np.inf
        res = find_path(checker.inflate(cost), origin + [0.6, 0.6, 0.4], origin + [9.6, 7.4, 0.4], dx=dx, origin=tuple(origin))
        for tol in (0.0, 0.05, 0.5):
            wp = shortcut(res.points, checker, cost, rel_tol=tol)
            assert len(wp) < len(res.points)
            np.testing.assert_array_equal(wp[0], res.points[0])
            np.testing.assert_array_equal(wp[-1], res.points[-1])
            kw = {"dx": dx, "origin": tuple(origin)}
            assert polyline_cost(cost, wp, **kw) <= (1 + tol) * polyline_cost(cost, res.points, **kw) + 1e-9
            for a, b in pairwise(wp):
                pts = dense_samples(a, b, dx / 50)
                idx = np.floor((pts - origin) / dx).astype(int)
                assert not occ[tuple(idx.T)].any(), "a shortcut enters a building"
                assert checker.distance(pts).min() >= 0.1 - 1e-6


def test_trajectory_limits_clearance_and_ends(tower_plan):
    plan, _cost, occ, dx, origin = tower_plan
    traj = plan.trajectory
    t = np.linspace(0, traj.duration, 20000)
    assert np.linalg.norm(traj.velocity(t), axis=1).max() <= 0.8 * (1 + 1e-6)
    assert np.linalg.norm(traj.acceleration(t), axis=1).max() <= 1.5 * (1 + 1e-3)
    pos = traj.position(t)
    idx = np.floor((pos - origin) / dx).astype(int)
    assert np.all(idx >= 0) and np.all(idx < occ.shape)
    assert not occ[tuple(idx.T)].any()
    checker = ClearanceChecker(occ, dx, origin, radius=0.15)
    assert checker.safe(pos).all()
    assert pos[:, 2].min() >= origin[2] + 0.15
    np.testing.assert_allclose(traj.position(0.0), plan.start, atol=1e-9)
    np.testing.assert_allclose(traj.position(traj.duration), plan.goal, atol=1e-9)
    np.testing.assert_allclose(traj.velocity(np.array([0.0, traj.duration])), 0.0, atol=1e-9)
    for order in (3, 4):
        assert np.all(np.isfinite(traj.derivative(t[::100], order)))
    # snap is the derivative of jerk
    h = 1e-5
    tm = traj.duration / 3
    fd = (traj.jerk(tm + h) - traj.jerk(tm - h)) / (2 * h)
    np.testing.assert_allclose(fd, traj.snap(tm), rtol=1e-4, atol=1e-6)


def test_midpoint_insertion_fixes_overshoot():
    # an L-shaped corridor: a wall fills the inside corner, waypoints far apart
    occ = np.zeros((40, 40, 4), bool)
    occ[4:40, 4:40, :] = True
    checker = ClearanceChecker(occ, 0.25, radius=0.05)
    wp = np.array([[0.5, 9.5, 0.5], [0.5, 0.5, 0.5], [9.5, 0.5, 0.5]])
    traj = fit_trajectory(wp, v_max=2.0, a_max=2.0, checker=checker)
    assert len(traj.waypoints) > 3
    t = np.linspace(0, traj.duration, 5000)
    assert checker.safe(traj.position(t)).all()
    with pytest.raises(PlanningError, match="refinement rounds"):
        fit_trajectory(wp, v_max=2.0, a_max=2.0, checker=checker, max_rounds=0)
    with pytest.raises(PlanningError, match="itself unsafe"):
        fit_trajectory(np.array([[0.5, 9.5, 0.5], [5.0, 5.0, 0.5]]), v_max=1.0, a_max=1.0, checker=checker)
    with pytest.raises(PlanningError, match="v_max"):
        fit_trajectory(wp, v_max=0.0, a_max=1.0)


def test_the_trajectory_stays_inside_its_bounding_box():
    """Waypoints along the box's edges with sharp turns: the spline overshoots out of the box until
    midpoints are inserted (a geofence is built from the corridor, so this decides whether it flies)."""
    checker = ClearanceChecker(np.zeros((40, 24, 24), bool), 0.125)
    box = Box((0.5, 0.5, 0.3), (3.5, 2.5, 2.6))
    wp = np.array([[0.6, 0.5, 0.4], [3.5, 0.5, 0.4], [3.5, 2.5, 0.4], [0.6, 2.5, 2.6]])
    t = np.linspace(0.0, 1.0, 4001)
    loose = fit_trajectory(wp, v_max=0.5, a_max=1.0, checker=checker)
    assert not box.contains(loose.position(t * loose.duration)).all()
    tight = fit_trajectory(wp, v_max=0.5, a_max=1.0, checker=checker, bounds=box)
    grown = Box(tuple(np.subtract(box.lo, 0.125 / 8)), tuple(np.add(box.hi, 0.125 / 8)))
    assert grown.contains(tight.position(t * tight.duration)).all() and len(tight.waypoints) > len(wp)
    with pytest.raises(PlanningError, match="itself unsafe"):
        fit_trajectory(wp + [0.0, -0.1, 0.0], v_max=0.5, a_max=1.0, checker=checker, bounds=box)


def test_poly4d_reproduces_trajectory(tower_plan):
    plan, *_ = tower_plan
    traj = plan.trajectory
    pieces, err = fit_poly4d(traj, max_error_m=0.005)
    assert 1 <= len(pieces) <= MAX_PIECES and err <= 0.005
    t = np.linspace(0, traj.duration, 3000)
    assert np.linalg.norm(evaluate_poly4d(pieces, t) - traj.position(t), axis=1).max() <= 0.005
    # each piece matches position..jerk at its ends (up to float32 rounding)
    piece = fit_piece(traj, 1.0, 2.5)
    for order in range(4):
        np.testing.assert_allclose(evaluate_poly4d([piece], np.array([0.0, 1.5]), order),
                                   traj.derivative(np.array([1.0, 2.5]), order), atol=2e-4)
    blob = pack_poly4d(pieces)
    assert len(blob) == 132 * len(pieces)
    first = np.frombuffer(blob[:132], "<f4")
    np.testing.assert_array_equal(first[:8], pieces[0].x)
    assert first[32] == np.float32(pieces[0].duration)
    assert np.all(pieces[0].yaw == 0)


def test_poly4d_memory_limits(tower_plan):
    plan, *_ = tower_plan
    pieces, _ = fit_poly4d(plan.trajectory, max_error_m=0.005)
    with pytest.raises(PlanningError, match=r"32 Poly4D pieces take 4224 bytes, 128 bytes \(1 pieces\) more"):
        pack_poly4d(pieces[:1] * 32)
    with pytest.raises(PlanningError, match="more than the allowed 1"):
        fit_poly4d(plan.trajectory, max_error_m=1e-4, max_pieces=1)


def test_plan_costs_and_json_round_trip(tower_plan, tmp_path):
    plan, cost, _occ, dx, origin = tower_plan
    assert plan.costs["grid_path"] == pytest.approx(plan.costs["grid_path_on_cost"], rel=1e-12)
    assert plan.costs["waypoints"] <= (1 + 0.05) * polyline_cost(cost, np.vstack([plan.start, (plan.cells[1:-1] + 0.5) * dx + origin, plan.goal]), dx=dx, origin=tuple(origin)) + 1e-9
    path = tmp_path / "plan.json"
    plan.save_json(path)
    data = json.loads(path.read_text())
    assert data["format"] == "windplan.plan" and data["version"] == PLAN_VERSION == 2
    back = load_plan(path)
    t = np.linspace(0, plan.trajectory.duration, 200)
    np.testing.assert_array_equal(back.trajectory.position(t), plan.trajectory.position(t))
    np.testing.assert_array_equal(back.cells, plan.cells)
    assert back.costs == plan.costs and back.weights == {"w0": 1.0}
    assert back.provenance == plan.provenance == Provenance(scenario="tower")
    assert len(back.poly4d) == len(plan.poly4d)
    np.testing.assert_array_equal(back.poly4d[0].x, plan.poly4d[0].x)
    csv_path = tmp_path / "plan.csv"
    plan.save_csv(csv_path, dt=0.1)
    rows = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    assert csv_path.read_text().splitlines()[0] == "t,x,y,z"
    np.testing.assert_allclose(rows[:, 1:], plan.trajectory.position(rows[:, 0]), atol=1e-5)


def test_bad_plan_files(tower_plan, tmp_path):
    plan, *_ = tower_plan
    with pytest.raises(PlanningError, match="does not exist"):
        load_plan(tmp_path / "missing.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(PlanningError, match="not readable JSON"):
        load_plan(tmp_path / "junk.json")
    good = plan.to_dict()
    for change, message in (({"format": "other"}, "not a windplan.plan"), ({"version": 3}, "version 3")):
        (tmp_path / "x.json").write_text(json.dumps({**good, **change}))
        with pytest.raises(PlanningError, match=message):
            load_plan(tmp_path / "x.json")
    broken = dict(good)
    del broken["waypoints"]
    (tmp_path / "x.json").write_text(json.dumps(broken))
    with pytest.raises(PlanningError, match="lacks the field 'waypoints'"):
        load_plan(tmp_path / "x.json")
    broken = {**good, "trajectory": {**good["trajectory"], "knots": [0.0]}}
    (tmp_path / "x.json").write_text(json.dumps(broken))
    with pytest.raises(PlanningError, match="corrupt"):
        load_plan(tmp_path / "x.json")


def test_plan_flight_errors(tower_scene):
    occ, dx, origin = tower_scene
    cost = np.ones(occ.shape)
    cost[occ] = np.inf
    with pytest.raises(PlanningError, match="inside a building or within"):
        plan_flight(cost, occ, origin + [5.0, 4.0, 1.0], origin + [0.5, 0.5, 0.5], dx=dx, origin=tuple(origin), clearance_m=0.1)
    corridor = Box(tuple(origin), tuple(origin + [10.0, 1.5, 5.0]))
    with pytest.raises(PlanningError, match="outside the corridor"):
        plan_flight(cost, occ, origin + [0.5, 0.5, 0.5], origin + [9.5, 7.5, 0.5], dx=dx, origin=tuple(origin), corridor=corridor)
