import numpy as np
import pytest
from skimage.graph import MCP_Geometric

from windplan.geometry import Box
from windplan.planning import PlanningError, find_path, path_cost, polyline_cost
from windplan.planning.search import corridor_index_bounds


def oracle(cost, s, g):
    mcp = MCP_Geometric(cost)
    cum, _ = mcp.find_costs(starts=[s], ends=[g])
    return float(cum[g])


@pytest.mark.parametrize("method", ["auto", "bidir", "bucket", "astar"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_optimum_matches_skimage(seed, method, make_field):
    cost = make_field((14, 11, 7), seed)
    dx = 0.7
    origin = np.array([10.0, -3.0, 1.0])
    s, g = (0, 0, 0), (13, 10, 6)
    res = find_path(cost, origin + (np.add(s, 0.5)) * dx, origin + (np.add(g, 0.5)) * dx, dx=dx, origin=origin, method=method)
    expected = oracle(cost, s, g) * dx
    assert res.cost == pytest.approx(expected, rel=1e-9)
    check_path(res, cost, dx, s, g)
    np.testing.assert_allclose(res.points, origin + (res.cells + 0.5) * dx)


@pytest.mark.parametrize("method", ["auto", "bidir", "bucket", "astar"])
@pytest.mark.parametrize("seed", [4, 5, 6])
def test_optimum_in_corridor_matches_skimage(seed, method, make_field):
    cost = make_field((16, 16, 8), seed, blocked=0.15)
    corridor = Box((2.0, 1.0, 0.0), (11.0, 14.0, 5.0))  # dx = 1, origin 0: cells 2..10, 1..13, 0..4
    lo, hi = corridor_index_bounds(corridor, np.zeros(3), 1.0, cost.shape)
    assert tuple(lo) == (2, 1, 0) and tuple(hi) == (10, 13, 4)
    s, g = (3, 2, 0), (10, 13, 4)
    cost[s] = cost[g] = 1.0
    masked = np.full_like(cost, np.inf)
    masked[2:11, 1:14, 0:5] = cost[2:11, 1:14, 0:5]
    expected = oracle(masked, s, g)
    if not np.isfinite(expected):
        pytest.skip("this seed blocks the corridor")
    res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, corridor=corridor, method=method)
    assert res.cost == pytest.approx(expected, rel=1e-9)
    assert np.all(res.cells >= lo) and np.all(res.cells <= hi)
    check_path(res, masked, 1.0, s, g)
    # the corridor can only make the path dearer
    assert res.cost >= oracle(cost, s, g) - 1e-9


def test_finite_huge_obstacles_and_flat_field(make_field):
    cost = make_field((12, 12, 6), 9)
    cost[np.isinf(cost)] = 1e6
    for method in ("auto", "bidir", "bucket", "astar"):
        res = find_path(cost, (0.5, 0.5, 0.5), (11.5, 11.5, 5.5), dx=1.0, method=method)
        assert res.cost == pytest.approx(oracle(cost, (0, 0, 0), (11, 11, 5)), rel=1e-9)
    flat = np.ones((10, 10, 10))
    res = find_path(flat, (0.5, 0.5, 0.5), (9.5, 9.5, 9.5), dx=1.0)
    assert res.cost == pytest.approx(9 * np.sqrt(3))


METHODS = ["auto", "bidir", "bucket", "astar"]


def check_path(res, cost, dx, s, g):
    """The path runs from s to g through passable 26-neighbours and costs what it reports."""
    assert tuple(res.cells[0]) == tuple(s) and tuple(res.cells[-1]) == tuple(g)
    steps = np.abs(np.diff(res.cells, axis=0))
    assert steps.max(initial=1) == 1 and np.all(steps.sum(axis=1) >= 1)
    assert np.all(np.isfinite(cost[tuple(res.cells.T)]))
    assert path_cost(cost, res.cells, dx=dx) == pytest.approx(res.cost, rel=1e-12)


def test_auto_is_bidirectional(make_field):
    res = find_path(make_field((9, 8, 5), 11), (0.5, 0.5, 0.5), (8.5, 7.5, 4.5), dx=1.0)
    assert res.method == "bidir"


@pytest.mark.parametrize("seed", range(10, 22))
def test_bidirectional_random_pairs(seed, make_field):
    """Random endpoints on random fields: the halves meet in a cell or across an edge."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(4, 13, size=3))
    cost = make_field(shape, seed, blocked=float(rng.uniform(0.0, 0.3)))
    s, g = (tuple(int(rng.integers(0, n)) for n in shape) for _ in range(2))
    cost[s] = rng.uniform(0.5, 3.0)
    cost[g] = rng.uniform(0.5, 3.0)
    dx = float(rng.uniform(0.2, 2.0))
    expected = oracle(cost, s, g) * dx
    kw = {"dx": dx}
    if not np.isfinite(expected):
        for method in METHODS:
            with pytest.raises(PlanningError, match="cannot be reached"):
                find_path(cost, (np.add(s, 0.5)) * dx, (np.add(g, 0.5)) * dx, method=method, **kw)
        return
    for method in METHODS:
        res = find_path(cost, (np.add(s, 0.5)) * dx, (np.add(g, 0.5)) * dx, method=method, **kw)
        assert res.cost == pytest.approx(expected, rel=1e-9), method
        check_path(res, cost, dx, s, g)


def test_growing_queues_and_overflow_heap():
    """A field big enough that bucket slots and the overflow heap (finite 1e6 walls) grow."""
    rng = np.random.default_rng(3)
    cost = rng.uniform(1.0, 1.05, (40, 36, 24))
    cost[rng.random(cost.shape) < 0.1] = 1e6
    cost[10:12, :30, :20] = 1e6  # a wall to go round or through
    s, g = (0, 0, 0), (39, 35, 23)
    cost[s] = cost[g] = 1.0
    expected = oracle(cost, s, g)
    for method in METHODS:
        res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, method=method)
        assert res.cost == pytest.approx(expected, rel=1e-9), method
        check_path(res, cost, 1.0, s, g)


@pytest.mark.parametrize("method", METHODS)
def test_same_cell(method):
    res = find_path(np.ones((3, 3, 3)), (0.2, 0.2, 0.2), (0.8, 0.9, 0.1), dx=1.0, method=method)
    assert res.cost == 0.0 and len(res.cells) == 1


@pytest.mark.parametrize("method", METHODS)
def test_unreachable_pockets(method):
    """Goal or start sealed in a pocket: the pocket's half runs dry and the search says so."""
    cost = np.full((9, 9, 6), 2.0)
    cost[5:8, 5:8, 0:3] = np.inf
    cost[6, 6, 1] = 1.0  # a free cell sealed inside the block
    for a, b in (((0.5, 0.5, 0.5), (6.5, 6.5, 1.5)), ((6.5, 6.5, 1.5), (0.5, 0.5, 0.5))):
        with pytest.raises(PlanningError, match="cannot be reached"):
            find_path(cost, a, b, dx=1.0, method=method)
    # with the pocket opened up, the same search succeeds and matches the oracle
    cost[6, 6, 2] = 1.0
    res = find_path(cost, (0.5, 0.5, 0.5), (6.5, 6.5, 1.5), dx=1.0, method=method)
    assert res.cost == pytest.approx(oracle(cost, (0, 0, 0), (6, 6, 1)), rel=1e-9)


def test_errors():
    cost = np.ones((6, 6, 4))
    cost[3, :, :] = np.inf
    kw = {"dx": 1.0}
    with pytest.raises(PlanningError, match="start .* outside the domain"):
        find_path(cost, (-0.5, 1, 1), (1, 1, 1), **kw)
    with pytest.raises(PlanningError, match="goal .* outside the domain"):
        find_path(cost, (1, 1, 1), (1, 1, 9), **kw)
    with pytest.raises(PlanningError, match="start cell .* impassable"):
        find_path(cost, (3.5, 1, 1), (1, 1, 1), **kw)
    with pytest.raises(PlanningError, match="goal cell .* impassable"):
        find_path(cost, (1, 1, 1), (3.2, 2, 2), **kw)
    with pytest.raises(PlanningError, match="cannot be reached"):
        find_path(cost, (1, 1, 1), (5, 5, 1), **kw)
    open_cost = np.ones((6, 6, 4))
    corridor = Box((0, 0, 0), (6, 3, 4))
    with pytest.raises(PlanningError, match="outside the corridor"):
        find_path(open_cost, (1, 1, 1), (5, 5, 1), corridor=corridor, **kw)
    blocked = open_cost.copy()
    blocked[3, 0:3, :] = np.inf  # a wall across the corridor, but not across the domain
    find_path(blocked, (1, 1, 1), (5, 1, 1), **kw)
    with pytest.raises(PlanningError, match="inside the corridor"):
        find_path(blocked, (1, 1, 1), (5, 1, 1), corridor=corridor, **kw)
    nan = open_cost.copy()
    nan[2, 2, 2] = np.nan
    with pytest.raises(PlanningError, match="NaN"):
        find_path(nan, (1, 1, 1), (5, 5, 1), **kw)
    with pytest.raises(PlanningError, match="> 0"):
        find_path(open_cost * 0, (1, 1, 1), (5, 5, 1), **kw)
    with pytest.raises(PlanningError, match="unknown search method"):
        find_path(open_cost, (1, 1, 1), (5, 5, 1), method="dijkstra", **kw)  # type: ignore[arg-type]
    with pytest.raises(PlanningError, match="three finite"):
        find_path(open_cost, (1, np.nan, 1), (5, 5, 1), **kw)


def test_path_cost_checks_and_polyline():
    cost = np.full((5, 5, 5), 2.0)
    assert path_cost(cost, np.array([[0, 0, 0], [1, 1, 1]]), dx=0.5) == pytest.approx(np.sqrt(3))
    with pytest.raises(PlanningError, match="not 26-neighbours"):
        path_cost(cost, np.array([[0, 0, 0], [2, 0, 0]]), dx=1.0)
    pts = np.array([[0.5, 0.5, 0.5], [4.5, 0.5, 0.5]])
    assert polyline_cost(cost, pts, dx=1.0) == pytest.approx(8.0)


@pytest.mark.parametrize("late", [0, 1])
def test_bidirectional_with_one_half_starting_late(late, monkeypatch, make_field):
    """The stop rule reads the other half's progress while it runs: a half held back (as on a loaded
    machine), here until the other half has stopped, only shifts work to that half, never changes
    the optimum. An event, not a sleep, orders the halves, so the case is the same on every machine."""
    import threading

    from windplan.planning import _kernels

    real = _kernels.dial_sweep
    other_done = threading.Event()
    waited: list[bool] = []

    def ordered(*args):
        if args[5] >= 0:  # a one-way search
            return real(*args)
        if args[-1] == late:  # the half held back starts once the other has returned
            waited.append(other_done.wait(timeout=60))
            return real(*args)
        try:
            return real(*args)
        finally:
            other_done.set()

    monkeypatch.setattr(_kernels, "dial_sweep", ordered)
    cost = make_field((18, 15, 8), 31, blocked=0.15)
    s, g = (0, 0, 0), (17, 14, 7)
    res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, method="bidir")
    assert waited == [True]  # the other half stopped on its own, without the late one
    assert res.cost == pytest.approx(oracle(cost, s, g), rel=1e-9)
    check_path(res, cost, 1.0, s, g)


def test_bidirectional_falls_back_when_uncertified(monkeypatch, make_field):
    """Halves that report floors too low to certify the join make the planner rerun one way."""
    from windplan.planning import _kernels

    real = _kernels.dial_sweep
    modes = []

    def low_floors(*args):
        out = real(*args)
        modes.append(args[5] < 0)
        return (0.0, out[1]) if args[5] < 0 else out

    monkeypatch.setattr(_kernels, "dial_sweep", low_floors)
    cost = make_field((12, 10, 6), 32)
    s, g = (0, 0, 0), (11, 9, 5)
    res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, method="bidir")
    assert sorted(modes) == [False, True, True]  # both halves, then the one-way rerun
    assert res.cost == pytest.approx(oracle(cost, s, g), rel=1e-9)
    check_path(res, cost, 1.0, s, g)


def test_too_many_buckets_falls_back_to_astar():
    """A tiny cost somewhere makes the buckets far too narrow: auto takes A*, the others refuse."""
    cost = np.ones((8, 8, 4))
    cost[4, 4, 2] = 1e-12
    res = find_path(cost, (0.5, 0.5, 0.5), (7.5, 7.5, 3.5), dx=1.0)
    assert res.method == "astar"
    assert res.cost == pytest.approx(oracle(cost, (0, 0, 0), (7, 7, 3)), rel=1e-9)
    for method in ("bidir", "bucket"):
        with pytest.raises(PlanningError, match="buckets"):
            find_path(cost, (0.5, 0.5, 0.5), (7.5, 7.5, 3.5), dx=1.0, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_endpoint_cells_outside_the_corridor_cells(method, make_field):
    """A corridor face cuts the start and goal cells: only they join the corridor's cells."""
    cost = make_field((12, 10, 6), 41, blocked=0.1)
    corridor = Box((0.6, 0.6, 0.6), (10.4, 8.4, 5.0))  # cells 1..9, 1..7, 1..4 by centre
    s, g = (0, 0, 0), (10, 8, 5)
    cost[1, 1, 1] = cost[9, 7, 4] = 1.0  # their only neighbours among the corridor's cells
    masked = np.full_like(cost, np.inf)
    masked[1:10, 1:8, 1:5] = cost[1:10, 1:8, 1:5]
    masked[s], masked[g] = cost[s], cost[g]
    expected = oracle(masked, s, g)
    res = find_path(cost, (0.7, 0.7, 0.7), (10.2, 8.2, 5.0), dx=1.0, corridor=corridor, method=method)
    assert res.cost == pytest.approx(expected, rel=1e-9)
    check_path(res, masked, 1.0, s, g)
