"""Exact minimum-cost paths on a voxel cost field, 26-connected, inside a box corridor.

Cost model (scikit-image's ``MCP_Geometric``, the test oracle): a path is a sequence of
cells, each step goes to one of the 26 neighbours, and a step from ``u`` to ``v`` costs
``|step| * (c_u + c_v) / 2`` with ``|step|`` the step length [m] (``dx``, ``sqrt 2 dx`` or
``sqrt 3 dx``). The path cost is the sum over steps; its unit is [m] times the cost unit.
Cells with cost ``+inf`` are impassable (buildings); every other cost must be finite and > 0.

Exactness
---------
Two exact searches are compiled with numba (:mod:`windplan.planning._kernels`); both stop as
soon as the goal is settled, and both search only the cells of the corridor (cropped to its
bounding index box, padded with one ``+inf`` layer), which is the largest saving.

*Bucket Dijkstra* (``method="bucket"``). Let ``w_min = dx * c_min`` where
``c_min`` is the smallest finite cost in the corridor: every edge costs at least ``w_min``
(the shortest step is ``dx`` and the mean of two costs is at least ``c_min``). Tentative
distances go into buckets of width ``delta = w_min (1 - 1e-6) < w_min``, bucket
``b(d) = floor(d / delta)``; the search drains the lowest non-empty bucket in any order.
Claim: a cell ``v`` removed from bucket ``i`` carries its true distance ``d*(v)``.
Induction on removals: let ``u`` be ``v``'s predecessor on a shortest path, then
``d*(u) = d*(v) - w(u, v) <= d(v) - w_min < (i + 1) delta - delta = i delta``, so ``u`` lies
in a lower bucket, was removed earlier with its true distance (induction hypothesis) and
relaxed ``v`` to ``d*(u) + w(u, v) = d*(v)``. Relaxing from bucket ``i`` only produces
distances ``>= i delta + w_min > (i + 1) delta``, so a drained bucket never refills and the
order inside a bucket does not matter. The 1e-6 margin absorbs rounding in ``d / delta`` for
any bucket number below about 1e9. Buckets are a circular window over the next
``ceil(w_max / delta) + 2`` buckets (capped); a distance beyond it waits in an overflow heap.
Every queue operation is O(1) except for overflow entries (e.g. 1e6-cost cells); measured
here it was nevertheless slower than A* (its list walks are less cache-friendly and it has no
heuristic), so it serves as an independent exact check. It needs ``c_min > 0`` and refuses
(``method="auto"`` never picks it) when the buckets to scan would exceed ``MAX_BUCKET_SCANS``.

*A\\** (``method="astar"``, the default) with an indexed binary heap (decrease-key over flat indices) and
``h(v) = dx * c_min * octile(v, goal)``, where ``octile`` is the obstacle-free 26-connected
path length in cells (``sqrt3 d3 + sqrt2 (d2 - d3) + (d1 - d2)`` for the sorted offsets
``d1 >= d2 >= d3``). ``h`` is consistent: one step ``u -> v`` costs at least
``c_min |step| = c_min dx octile(u, v)`` and ``octile`` obeys the triangle inequality (it is a
shortest-path metric), so ``h(u) <= w(u, v) + h(v)``, and ``h(goal) = 0``. With a consistent
heuristic A* settles each cell once with its true distance, so the goal's is optimal.

Both are checked against ``MCP_Geometric`` to 1e-9 relative in ``tests/planning``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from windplan.geometry.scene import Box
from windplan.planning import _kernels
from windplan.planning.errors import PlanningError

Method = Literal["auto", "bucket", "astar"]

#: The 26 neighbour steps (di, dj, dk), fixed order: the kernels' direction indices.
STEPS: np.ndarray = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)],
    dtype=np.int64,
)
_STEP_NORMS: np.ndarray = np.sqrt((STEPS**2).sum(axis=1).astype(float))

#: Largest circular bucket window (slots); beyond it distances wait in the overflow heap.
MAX_BUCKETS: int = 1 << 20
#: Above this many buckets to scan (goal distance estimate / bucket width) the bucket search refuses.
MAX_BUCKET_SCANS: float = 2e8


@dataclass(frozen=True)
class PathResult:
    """A minimum-cost path.

    Attributes
    ----------
    cells
        Integer ``(n, 3)`` grid indices ``(i, j, k)`` from the start cell to the goal cell,
        consecutive cells 26-neighbours.
    points
        ``(n, 3)`` cell-centre coordinates [m] of ``cells``.
    cost
        Path cost [m x cost unit], the sum of ``|step| * (c_u + c_v) / 2``.
    settled
        Number of cells the search settled (a measure of work).
    method
        ``"bucket"`` or ``"astar"``.
    seconds
        Wall time of the search itself [s].
    """

    cells: np.ndarray
    points: np.ndarray
    cost: float
    settled: int
    method: str
    seconds: float = field(default=0.0, compare=False)


def _as_point(name: str, point: object) -> np.ndarray:
    try:
        p = np.asarray(point, dtype=float)
    except (TypeError, ValueError):
        raise PlanningError(f"{name} must be three coordinates [m], got {point!r}") from None
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise PlanningError(f"{name} must be three finite coordinates [m], got {point!r}")
    return p


def check_cost(cost: np.ndarray, name: str = "cost") -> np.ndarray:
    """Return ``cost`` as float64 ``(nx, ny, nz)`` after checking it is a valid cost field.

    Raises :class:`PlanningError` on a wrong shape, NaN, ``-inf`` or a value <= 0
    (``+inf`` is allowed and marks impassable cells).
    """
    c = np.asarray(cost)
    if c.ndim != 3 or min(c.shape) == 0:
        raise PlanningError(f"{name} must be a non-empty 3-D (nx, ny, nz) array, got shape {c.shape}")
    if not np.issubdtype(c.dtype, np.number) or np.iscomplexobj(c):
        raise PlanningError(f"{name} must be a real-valued array, got dtype {c.dtype}")
    c = np.asarray(c, dtype=np.float64)
    nan = np.isnan(c)
    if nan.any():
        raise PlanningError(f"{name} contains {int(nan.sum())} NaN cells (first at {tuple(np.argwhere(nan)[0])})")
    bad = c <= 0
    if bad.any():
        raise PlanningError(
            f"{name} must be > 0 everywhere (+inf marks impassable cells); {int(bad.sum())} cells are <= 0, "
            f"minimum {c.min()!r}"
        )
    return c


def point_to_index(point: np.ndarray, origin: np.ndarray, dx: float, shape: tuple[int, ...]) -> np.ndarray:
    """Index ``(i, j, k)`` of the cell containing ``point`` [m] (upper faces belong to the last cell)."""
    idx = np.floor((point - origin) / dx).astype(np.int64)
    return np.minimum(np.maximum(idx, 0), np.asarray(shape) - 1)


def corridor_index_bounds(
    corridor: Box, origin: np.ndarray, dx: float, shape: tuple[int, int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Inclusive index bounds ``(lo, hi)`` of the cells whose centres lie in ``corridor``.

    ``hi < lo`` on some axis when no cell centre falls inside.
    """
    lo = np.ceil((np.asarray(corridor.lo) - origin) / dx - 0.5 - 1e-9).astype(np.int64)
    hi = np.floor((np.asarray(corridor.hi) - origin) / dx - 0.5 + 1e-9).astype(np.int64)
    return np.maximum(lo, 0), np.minimum(hi, np.asarray(shape) - 1)


def find_path(
    cost: np.ndarray,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float, float] | np.ndarray,
    *,
    dx: float,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    corridor: Box | None = None,
    method: Method = "auto",
) -> PathResult:
    """Minimum-cost 26-connected path between two points, inside an optional box corridor.

    Parameters
    ----------
    cost
        Cell costs ``(nx, ny, nz)``, finite and > 0, ``+inf`` for impassable cells (e.g. the
        flight challenge of :func:`windplan.challenge.flight_challenge`).
    start, goal
        Points [m] in the grid's world coordinates; each lies in a cell (its containing cell).
    dx
        Grid spacing [m].
    origin
        World coordinates [m] of the lower corner of cell ``(0, 0, 0)``; for a
        :class:`~windplan.geometry.Scene` pass ``origin=scene.origin, dx=scene.dx``.
    corridor
        Allowed flight volume [m]: the search may use the cells whose centres lie in this
        closed box (plus the start and goal cells). ``None``: the whole grid.
    method
        ``"astar"`` (A* with an indexed heap, the fastest measured here), ``"bucket"``
        (bucket-queue Dijkstra, exact too) or ``"auto"`` (A*).

    Returns
    -------
    PathResult
        The optimal path (exact, see the module docstring) and its cost.

    Raises
    ------
    PlanningError
        On NaN or non-positive costs, a start or goal outside the domain or the corridor or in
        an impassable cell, or a goal that cannot be reached inside the corridor.
    """
    dx = float(dx)
    if not math.isfinite(dx) or dx <= 0:
        raise PlanningError(f"dx must be a positive number of metres, got {dx!r}")
    c = check_cost(cost)
    org = _as_point("origin", origin)
    shape = c.shape
    p_start = _as_point("start", start)
    p_goal = _as_point("goal", goal)
    domain = Box(tuple(org), tuple(org + np.asarray(shape) * dx))
    for name, p in (("start", p_start), ("goal", p_goal)):
        if not domain.contains(p):
            raise PlanningError(f"{name} {tuple(p)} lies outside the domain {domain.as_dict()}")
        if corridor is not None and not corridor.contains(p):
            raise PlanningError(f"{name} {tuple(p)} lies outside the corridor {corridor.as_dict()}")
    s_idx = point_to_index(p_start, org, dx, shape)
    g_idx = point_to_index(p_goal, org, dx, shape)
    for name, idx in (("start", s_idx), ("goal", g_idx)):
        if not np.isfinite(c[tuple(idx)]):
            raise PlanningError(f"{name} cell {tuple(int(v) for v in idx)} is impassable (inside a building)")

    if corridor is None:
        lo, hi = np.zeros(3, np.int64), np.asarray(shape, np.int64) - 1
    else:
        lo, hi = corridor_index_bounds(corridor, org, dx, shape)
    inside_lo, inside_hi = lo.copy(), hi.copy()
    lo = np.minimum(np.minimum(lo, s_idx), g_idx)
    hi = np.maximum(np.maximum(hi, s_idx), g_idx)

    # Crop to the corridor's index box and pad by one +inf layer (no bounds tests in the kernel).
    sub = c[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1, lo[2] : hi[2] + 1]
    padded = np.full(tuple(np.asarray(sub.shape) + 2), np.inf)
    padded[1:-1, 1:-1, 1:-1] = sub
    if corridor is not None and (np.any(inside_lo > lo) or np.any(inside_hi < hi)):
        # The box grew to take in a start or goal cell whose centre is outside the corridor:
        # keep only the corridor cells and those two cells passable.
        keep = np.zeros(sub.shape, bool)
        a, b = inside_lo - lo, inside_hi - lo
        if np.all(b >= a):
            keep[a[0] : b[0] + 1, a[1] : b[1] + 1, a[2] : b[2] + 1] = True
        keep[tuple(s_idx - lo)] = True
        keep[tuple(g_idx - lo)] = True
        padded[1:-1, 1:-1, 1:-1][~keep] = np.inf
    pshape = np.asarray(padded.shape, np.int64)
    half = np.ascontiguousarray(0.5 * padded).ravel()
    strides = np.array([pshape[1] * pshape[2], pshape[2], 1], np.int64)
    offsets = STEPS @ strides
    lengths = dx * _STEP_NORMS
    s_flat = int((s_idx - lo + 1) @ strides)
    g_flat = int((g_idx - lo + 1) @ strides)

    finite = sub[np.isfinite(sub)]
    c_min = float(finite.min())
    c_max = float(finite.max())
    delta = dx * c_min * (1.0 - 1e-6)
    n_buckets = int(min(math.ceil(math.sqrt(3.0) * dx * c_max / delta) + 2, MAX_BUCKETS))
    if method == "auto":
        method = "astar"
    if method == "bucket":
        # buckets scanned ~ goal distance / delta; estimate the distance with the median cost
        estimate = np.linalg.norm(p_goal - p_start) * float(np.median(finite)) * 1.5 + dx * c_max
        if estimate / delta > MAX_BUCKET_SCANS:
            raise PlanningError(
                f"the bucket search would scan about {estimate / delta:.2g} buckets (costs span "
                f"{c_min:.3g} to {c_max:.3g}); use method='astar'"
            )
    elif method != "astar":
        raise PlanningError(f"unknown search method {method!r}; use 'auto', 'bucket' or 'astar'")

    t0 = time.perf_counter()
    if method == "bucket":
        total, parent, settled = _kernels.bucket_search(half, offsets, lengths, s_flat, g_flat, delta, n_buckets)
    else:
        total, parent, settled = _kernels.astar_search(half, offsets, STEPS, lengths, s_flat, g_flat, pshape, dx * c_min)
    seconds = time.perf_counter() - t0
    if not np.isfinite(total):
        raise PlanningError(
            f"goal {tuple(p_goal)} cannot be reached from start {tuple(p_start)}"
            + (" inside the corridor" if corridor is not None else "")
            + ": every route is blocked by impassable cells"
        )
    flat = [g_flat]
    node = g_flat
    while node != s_flat:
        node -= int(offsets[parent[node]])
        flat.append(node)
    flat_arr = np.asarray(flat[::-1], np.int64)
    cells = np.stack([flat_arr // strides[0], (flat_arr // strides[1]) % pshape[1], flat_arr % pshape[2]], axis=1)
    cells = cells - 1 + lo
    points = org + (cells + 0.5) * dx
    return PathResult(cells=cells, points=points, cost=float(total), settled=int(settled), method=method, seconds=seconds)


def path_cost(cost: np.ndarray, cells: np.ndarray, *, dx: float) -> float:
    """Cost of a 26-connected cell path on any cost field (the planner's cost model).

    Used for *path regret*: a surrogate plan's ``cells`` evaluated on the CFD challenge.

    Parameters
    ----------
    cost
        Cell costs ``(nx, ny, nz)``; ``+inf`` cells give an infinite path cost.
    cells
        Integer ``(n, 3)`` indices, consecutive cells 26-neighbours (or equal: a zero step).
    dx
        Grid spacing [m].

    Returns
    -------
    ``sum |step| * (c_u + c_v) / 2`` [m x cost unit]; 0 for a single cell.
    """
    c = np.asarray(cost, dtype=np.float64)
    idx = np.asarray(cells)
    if idx.ndim != 2 or idx.shape[1] != 3 or idx.shape[0] == 0:
        raise PlanningError(f"cells must be an (n, 3) array of indices, got shape {idx.shape}")
    if np.any(idx < 0) or np.any(idx >= np.asarray(c.shape)):
        raise PlanningError("a path cell lies outside the cost grid")
    steps = np.diff(idx, axis=0)
    if np.any(np.abs(steps) > 1):
        first = int(np.argmax(np.any(np.abs(steps) > 1, axis=1)))
        raise PlanningError(f"cells {first} and {first + 1} are not 26-neighbours")
    values = c[idx[:, 0], idx[:, 1], idx[:, 2]]
    if np.isnan(values).any():
        raise PlanningError("the cost field is NaN on the path")
    lengths = dx * np.sqrt((steps**2).sum(axis=1))
    return float(np.sum(lengths * 0.5 * (values[:-1] + values[1:])))


def polyline_cost(
    cost: np.ndarray,
    points: np.ndarray,
    *,
    dx: float,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_step: float | None = None,
) -> float:
    """Line integral of a cell cost along a polyline (a trajectory or flown positions).

    The polyline is sampled every ``max_step`` [m] at most (default ``dx / 4``); each sample
    takes the cost of the cell containing it, and the integral is the trapezoidal rule over
    arc length. Agrees with :func:`path_cost` in the limit of fine sampling on a constant field.

    Parameters
    ----------
    cost
        Cell costs ``(nx, ny, nz)``.
    points
        ``(n, 3)`` positions [m]; points outside the grid take the nearest cell.
    dx, origin
        Grid spacing [m] and lower corner [m].
    max_step
        Largest sampling step [m].

    Returns
    -------
    The integral [m x cost unit].
    """
    c = np.asarray(cost, dtype=np.float64)
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        return 0.0
    h = dx / 4 if max_step is None else float(max_step)
    seg = np.diff(p, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    total = 0.0
    org = np.asarray(origin, dtype=float)
    for a, d, length in zip(p[:-1], seg, seg_len):
        if length == 0:
            continue
        n = max(1, int(math.ceil(length / h)))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        q = a + s * d
        idx = point_to_index(q, org, dx, c.shape)
        v = c[idx[:, 0], idx[:, 1], idx[:, 2]]
        total += float(np.trapezoid(v, dx=length / n))
    return total
