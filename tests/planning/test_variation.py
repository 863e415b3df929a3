"""The per-edge (variation) term of the exact searches, against SciPy's Dijkstra on the explicit graph."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from windplan.geometry import Box
from windplan.planning import (
    ClearanceChecker,
    PlanningError,
    find_path,
    path_cost,
    plan_flight,
    polyline_cost,
    shortcut,
)
from windplan.planning.search import STEPS


def explicit_graph(cost: np.ndarray, variation: np.ndarray, dx: float):
    """Every 26-neighbour edge between passable cells, weight |step| (c_u + c_v) / 2 + |V(v) - V(u)|."""
    shape = cost.shape
    idx = np.arange(cost.size).reshape(shape)
    rows, cols, weights = [], [], []
    for step in STEPS:
        src = tuple(slice(max(0, -s), n - max(0, s)) for s, n in zip(step, shape))
        dst = tuple(slice(max(0, s), n - max(0, -s)) for s, n in zip(step, shape))
        cu, cv = cost[src], cost[dst]
        ok = np.isfinite(cu) & np.isfinite(cv)
        jump = np.sqrt(((variation[(slice(None), *dst)] - variation[(slice(None), *src)]) ** 2).sum(axis=0))
        w = dx * np.linalg.norm(step) * 0.5 * (cu + cv) + jump
        rows.append(idx[src][ok])
        cols.append(idx[dst][ok])
        weights.append(w[ok])
    n = cost.size
    return coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def oracle(cost, variation, dx, s, g):
    graph = explicit_graph(cost, variation, dx)
    flat = np.ravel_multi_index
    return float(dijkstra(graph, indices=flat(s, cost.shape))[flat(g, cost.shape)])


def variation_field(shape, seed, components=3, scale=2.0):
    rng = np.random.default_rng(seed + 100)
    return scale * rng.standard_normal((components, *shape))


@pytest.mark.parametrize("method", ["bidir", "bucket", "astar"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_optimum_with_variation_matches_scipy_dijkstra(seed, method, make_field):
    cost = make_field((9, 8, 6), seed)
    var = variation_field(cost.shape, seed)
    dx = 0.5
    s, g = (0, 0, 0), (8, 7, 5)
    res = find_path(cost, (np.add(s, 0.5)) * dx, (np.add(g, 0.5)) * dx, dx=dx, method=method, variation=var)
    expected = oracle(cost, var, dx, s, g)
    assert np.isfinite(expected)
    assert res.cost == pytest.approx(expected, rel=1e-9)
    # the path's own cost is the search cost, with the term counted along it
    assert path_cost(cost, res.cells, dx=dx, variation=var) == pytest.approx(res.cost, rel=1e-12)
    # and the term matters: without it the optimum is cheaper and (here) another path
    plain = find_path(cost, (np.add(s, 0.5)) * dx, (np.add(g, 0.5)) * dx, dx=dx, method=method)
    assert plain.cost < res.cost
    assert path_cost(cost, plain.cells, dx=dx, variation=var) >= res.cost - 1e-9


@pytest.mark.parametrize("method", ["bidir", "bucket", "astar"])
def test_variation_in_a_corridor_and_one_component(method, make_field):
    cost = make_field((12, 12, 6), 7, blocked=0.1)
    var = variation_field(cost.shape, 7, components=1, scale=5.0)
    corridor = Box((1.0, 2.0, 0.0), (10.0, 11.0, 5.0))  # dx = 1: cells 1..9, 2..10, 0..4
    s, g = (1, 2, 0), (9, 10, 4)
    cost[s] = cost[g] = 1.0
    masked = np.full_like(cost, np.inf)
    masked[1:10, 2:11, 0:5] = cost[1:10, 2:11, 0:5]
    expected = oracle(masked, var, 1.0, s, g)
    res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, corridor=corridor, method=method, variation=var)
    assert res.cost == pytest.approx(expected, rel=1e-9)


def test_bidirectional_with_variation_on_random_pairs(make_field):
    """Many start / goal pairs: the two halves meet with the term on the meeting edge too."""
    cost = make_field((10, 9, 5), 11, blocked=0.1)
    var = variation_field(cost.shape, 11, scale=8.0)  # large jumps: the meet shell grows with the edge bound
    graph = explicit_graph(cost, var, 1.0)
    rng = np.random.default_rng(3)
    free = np.argwhere(np.isfinite(cost))
    dist_all = dijkstra(graph)
    for _ in range(15):
        s, g = (tuple(free[i]) for i in rng.choice(len(free), 2, replace=False))
        expected = dist_all[np.ravel_multi_index(s, cost.shape), np.ravel_multi_index(g, cost.shape)]
        try:
            res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, method="bidir", variation=var)
        except PlanningError:
            assert not np.isfinite(expected)
            continue
        assert res.cost == pytest.approx(expected, rel=1e-9)


def test_constant_variation_changes_nothing(make_field):
    cost = make_field((8, 8, 5), 4)
    var = np.full((2, *cost.shape), 3.0)
    a = find_path(cost, (0.5, 0.5, 0.5), (7.5, 7.5, 4.5), dx=1.0)
    b = find_path(cost, (0.5, 0.5, 0.5), (7.5, 7.5, 4.5), dx=1.0, variation=var)
    assert b.cost == pytest.approx(a.cost, rel=1e-12)


def test_bad_variation_fields(make_field):
    cost = make_field((6, 6, 4), 2)
    ends = {"start": (0.5, 0.5, 0.5), "goal": (5.5, 5.5, 3.5), "dx": 1.0}
    with pytest.raises(PlanningError, match=r"variation must be \(m, nx, ny, nz\)"):
        find_path(cost, variation=np.zeros((6, 6, 4)), **ends)
    with pytest.raises(PlanningError, match="variation must be"):
        find_path(cost, variation=np.zeros((3, 6, 6, 5)), **ends)
    var = np.zeros((3, 6, 6, 4))
    var[1, 0, 0, 0] = np.nan  # a passable cell (the start)
    with pytest.raises(PlanningError, match="NaN or infinite in 1 passable cells"):
        find_path(cost, variation=var, **ends)
    var = np.zeros((3, 6, 6, 4))
    var[:, ~np.isfinite(cost)] = np.nan  # impassable cells may hold anything
    find_path(cost, variation=var, **ends)


def test_polyline_and_shortcut_count_the_term():
    """A polyline crossing a step of V pays the jump once; shortcutting does not cut through a block of V."""
    shape = (10, 6, 3)
    cost = np.ones(shape)
    var = np.zeros((1, *shape))
    var[0, :, 3:, :] = 4.0  # y >= 3 m
    crossing = np.array([[0.5, 2.5, 0.5], [9.5, 3.5, 0.5]])
    plain = polyline_cost(cost, crossing, dx=1.0)
    assert polyline_cost(cost, crossing, dx=1.0, variation=var) == pytest.approx(plain + 4.0)
    var = np.zeros((1, *shape))
    var[0, 3:7, 1:4, :] = 4.0  # a block of V inside the corner of an L-shaped path
    checker = ClearanceChecker(np.zeros(shape, bool), 1.0)
    dense = np.array([[0.5 + i, 4.5, 0.5] for i in range(10)] + [[9.5, 4.5 - j, 0.5] for j in range(1, 5)])
    assert np.allclose(shortcut(dense, checker, cost, rel_tol=0.05), dense[[0, -1]])  # straight across, blind to V
    out = shortcut(dense, checker, cost, rel_tol=0.05, variation=var)
    kw = {"dx": 1.0, "variation": var}
    assert polyline_cost(cost, out, **kw) <= 1.05 * polyline_cost(cost, dense, **kw) + 1e-9
    assert polyline_cost(cost, dense[[0, -1]], **kw) > 1.3 * polyline_cost(cost, dense, **kw)  # through the block


def test_plan_flight_avoids_a_band_of_variation():
    """A band of alternating V across the straight line: the plan goes around it and its costs count the term."""
    shape = (24, 12, 6)
    occ = np.zeros(shape, bool)
    cost = np.ones(shape)
    var = np.zeros((1, *shape))
    var[0, 8:16, :8, :] = np.where(np.arange(8)[:, None, None] % 2 == 0, 0.0, 1.0)  # x = 8..16, y < 8
    kw = {"dx": 1.0, "clearance_m": 0.0, "v_max": 1.0, "a_max": 1.0, "poly4d_error_m": None}
    start, goal = (1.5, 3.5, 2.5), (22.5, 3.5, 2.5)
    straight = plan_flight(cost, occ, start, goal, **kw)
    around = plan_flight(cost, occ, start, goal, variation=var, **kw)
    assert straight.waypoints[:, 1].max() < 4.0
    assert around.cells[:, 1].max() >= 8  # it passes the band at y >= 8
    assert around.costs["grid_path"] == pytest.approx(around.costs["grid_path_on_cost"], rel=1e-12)
    assert around.costs["grid_path"] < path_cost(cost, straight.cells, dx=1.0, variation=var)
