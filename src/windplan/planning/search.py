"""Exact minimum-cost paths on a voxel cost field, 26-connected, inside a box corridor.

Cost model (scikit-image's ``MCP_Geometric``, the test oracle): a path is a sequence of
cells, each step goes to one of the 26 neighbours, and a step from ``u`` to ``v`` costs
``|step| * (c_u + c_v) / 2`` with ``|step|`` the step length [m] (``dx``, ``sqrt 2 dx`` or
``sqrt 3 dx``). The path cost is the sum over steps; its unit is [m] times the cost unit.
Cells with cost ``+inf`` are impassable (buildings); every other cost must be finite and > 0.

Per-edge term (optional). A *variation* field ``V`` of ``m``-vectors per cell adds
``|V(v) - V(u)|`` (Euclidean norm) to the step ``u -> v``, so a path pays the total variation of
``V`` along it as well: the vehicle-aware challenge's cost of the mean-wind changes a flight meets
(:mod:`windplan.challenge.vehicle`). The term is >= 0 and symmetric in ``u, v``; it enters the
arguments below only through these two facts and through the edge bound ``w_max``, which grows
by the largest possible term ``|range of V|`` (the norm of the per-component ranges of ``V`` over
the passable cells: no two of them differ by more).

Exactness
---------
Three exact searches are compiled with numba (:mod:`windplan.planning._kernels`). All search
only the cells of the corridor (cropped to its bounding index box, padded with one ``+inf``
layer), which is the largest saving. Below, ``d_s(v)`` and ``d_g(v)`` are the true
minimum costs from the start ``s`` to ``v`` and from ``v`` to the goal ``g`` (the step cost is
symmetric, so ``d_g`` is also the distance from ``g``), and ``L = d_s(g)``.

*Bucket Dijkstra* (``method="bucket"``, Dial's algorithm with narrow buckets). Let
``w_min = dx * c_min`` where ``c_min`` is the smallest finite cost the search may use: every
edge costs at least ``w_min`` (the shortest step is ``dx``, the mean of two costs is at
least ``c_min`` and the per-edge term is >= 0). Tentative distances go into buckets of width ``delta = w_min (1 - 1e-6) <
w_min``, bucket ``b(d) = floor(d / delta)``; the search drains the lowest non-empty bucket in
any order. A decrease-key appends the cell to its new bucket and leaves the old entry, which
is skipped when met because the cell is settled by then (its new bucket is lower).
Claim: a cell ``v`` settled from bucket ``i`` carries its true distance ``d_s(v)``.
Induction on settlements: let ``u`` be ``v``'s predecessor on a shortest path, then
``d_s(u) = d_s(v) - w(u, v) <= d(v) - w_min < (i + 1) delta - delta = i delta``, so ``u`` lies
in a lower bucket, was settled earlier with its true distance (induction hypothesis) and
relaxed ``v`` to ``d_s(u) + w(u, v) = d_s(v)``. Relaxing from bucket ``i`` only produces
distances ``>= i delta + w_min > (i + 1) delta``, so a drained bucket never refills and the
order inside a bucket does not matter. The 1e-6 margin absorbs rounding in ``d / delta`` for
any bucket number below about 1e9 (the search refuses beyond ``MAX_BUCKET_SCANS``). Buckets
are a circular window of at most ``MAX_SLOTS`` slots; a distance beyond it waits in an
overflow heap until the window reaches its bucket. The search stops when ``g`` is settled.
A consequence used below, *invariant (I)*: when the search is about to drain bucket ``cur``,
every cell with ``d_s(x) < tau = cur delta`` is settled (with its true distance). Otherwise
take such an unsettled ``x`` and the first unsettled cell ``z`` on a shortest path to it; its
predecessor is settled, so ``z`` is queued at ``d_s(z) <= d_s(x) < tau``, in a bucket below
``cur``; but those are drained and empty. (``tau`` is shrunk by 1e-12 relative so that the
rounding of ``d / delta`` cannot break this.)

*Bidirectional bucket Dijkstra* (``method="bidir"``, the default). Two such searches run at
once, one from ``s`` (forward) in the calling thread and one from ``g`` (backward) in a second
thread; the kernels release the GIL, so on two cores each does about half of the work, and
the two balls of radius about ``L / 2`` hold fewer cells than one of radius ``L``. Each half
owns its distance, settled and parent arrays; the only shared data are the cost (read only),
each half's published bucket floor ``tau`` and best meet ``mu``, and each half reads the other
half's distance array while it is being written. Racy reads only decide *when to stop*;
exactness rests on a check done after both threads have been joined:

1. *Join.* With ``tau_f, tau_b`` the two floors at the stop (``inf`` for a half whose queue
   ran empty), :func:`~windplan.planning._kernels.meet_scan` computes
   ``M = min( dist_f(x) + dist_b(x)`` over cells settled by both,
   ``dist_f(x) + w(x, y) + dist_b(y)`` over edges with ``x`` settled forward,
   ``dist_f(x) >= tau_f - w_max`` and ``y`` settled backward``)``; ``w_max`` bounds every
   edge cost. Settled distances are exact path costs, so ``M >= L``.
2. *Claim.* If ``tau_f + tau_b > L`` (in particular if one is ``inf``) then ``M = L``. Take a
   shortest path ``P``; along it ``d_s + d_g = L``. If ``tau_f = inf`` the forward half settled
   everything reachable, ``g`` included, and ``g`` is settled backward (a half settles its root
   before it may stop): a both-settled candidate of cost ``L``. Otherwise let ``x`` be the last
   cell of ``P`` with ``d_s(x) < tau_f`` (``s`` qualifies: a half settles its root in bucket 0,
   so it stops at ``cur >= 1`` and ``tau_f > 0``); by (I) it is settled forward. If ``x = g``
   it is settled by both, again a candidate of cost ``L``. Else its successor ``y`` has
   ``d_s(y) >= tau_f``, so ``d_g(y) = L - d_s(y) <= L - tau_f < tau_b`` and by (I) for the
   backward half ``y`` is settled backward; and ``d_s(x) = d_s(y) - w(x, y) >= tau_f - w_max``,
   so ``(x, y)`` is an edge candidate of cost ``L``. Hence ``M <= L``.
3. *Certificate.* The code checks ``tau_f + tau_b > M`` (or an ``inf`` floor) on the joined,
   fully visible arrays; since ``M >= L`` this implies the hypothesis of 2, so ``M`` is the
   optimum whatever the threads saw while running (``M = inf``: unreachable). The path is
   the forward parent chain to ``x``, the meet step, and the backward chain from ``y``.
4. *Why the check passes.* A half stops before a bucket when its queue is empty, when the
   other's floor reads ``inf``, or when ``tau_me + tau_other > mu`` with ``mu`` the smaller of
   the two halves' best meets ``dist_me(u) + dist_other(u)`` (``u`` settled by this half).
   Floors only grow, so a floor read is at most the other's final floor; every value of a
   distance array is ``inf`` or the cost of a real path, so ``mu >= L`` (aligned 8-byte loads
   and stores are single instructions on x86-64, so a racy read returns some written value).
   Thus ``tau_f + tau_b > L`` at the end and 2 gives ``M = L < tau_f + tau_b``. A read that
   lags only delays the stop. Should the check ever fail, the one-way search is rerun.

How fast each method is, and how many cells it settles, is measured by ``python bench/planner.py``
(it prints both); the current figures, with their date and load, are in ``docs/benchmarks.md``.

*A\\** (``method="astar"``, kept as an independent cross-check) with an indexed binary heap
(decrease-key over flat indices) and
``h(v) = dx * c_min * octile(v, goal)``, where ``octile`` is the obstacle-free 26-connected
path length in cells (``sqrt3 d3 + sqrt2 (d2 - d3) + (d1 - d2)`` for the sorted offsets
``d1 >= d2 >= d3``). ``h`` is consistent: one step ``u -> v`` costs at least
``c_min |step| = c_min dx octile(u, v)`` (the per-edge term only adds) and ``octile`` obeys the triangle inequality (it is a
shortest-path metric), so ``h(u) <= w(u, v) + h(v)``, and ``h(goal) = 0``. With a consistent
heuristic A* settles each cell once with its true distance, so the goal's is optimal.
On the benchmark field (costs 1-4, ``c_min = 1``) its heuristic saves few settlements and its
heap costs more per cell than the buckets (``python bench/planner.py --methods astar bucket``).

Rounding: the arguments are in exact arithmetic; the margins above keep the bucket and floor
inequalities true under float64 rounding, and distances differ from scikit-image's only by
summation order (about 1e-15 relative).

All three are checked against ``MCP_Geometric`` to 1e-9 relative in ``tests/planning``, and with
a variation field against SciPy's ``csgraph.dijkstra`` on the explicitly built 26-connected graph.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from windplan.checks import check_number
from windplan.conventions import cell_centre, cell_index
from windplan.errors import plain
from windplan.geometry.scene import Box
from windplan.planning import _kernels
from windplan.planning.errors import PlanningError

Method = Literal["auto", "bidir", "bucket", "astar"]

#: The 26 neighbour steps (di, dj, dk), fixed order: the kernels' direction indices.
STEPS: np.ndarray = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)],
    dtype=np.int64,
)
_STEP_NORMS: np.ndarray = np.sqrt((STEPS**2).sum(axis=1).astype(float))

#: Largest circular bucket window (slots); beyond it distances wait in the overflow heap.
MAX_SLOTS: int = 64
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
        Number of cells the search settled, both halves together for ``"bidir"`` (a measure
        of work).
    method
        The search that ran: ``"bidir"``, ``"bucket"`` or ``"astar"``.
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


def check_endpoint(
    name: str,
    point: object,
    impassable: np.ndarray,
    *,
    dx: float,
    origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
    corridor: Box | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Check a start or goal point [m] against the grid: ``(point, cell index)`` or :class:`PlanningError`.

    ``impassable`` is a boolean ``(nx, ny, nz)`` grid (building cells, or a cost's infinite
    cells). The point must be three finite coordinates inside the domain and the corridor, in
    a passable cell.
    """
    p = _as_point(name, point)
    org = _as_point("origin", origin)
    shape = np.shape(impassable)
    domain = Box(tuple(org), tuple(org + np.asarray(shape) * dx))
    if not domain.contains(p):
        raise PlanningError(f"{name} {plain(p)} lies outside the domain {domain}")
    if corridor is not None and not corridor.contains(p):
        raise PlanningError(f"{name} {plain(p)} lies outside the corridor {corridor}")
    idx = cell_index(p, org, dx, shape)
    if impassable[tuple(idx)]:
        raise PlanningError(f"{name} cell {tuple(int(v) for v in idx)} is impassable: it lies inside a building")
    return p, idx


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
        raise PlanningError(f"{name} contains {int(nan.sum())} NaN cells (first at {plain(np.argwhere(nan)[0])})")
    bad = c <= 0
    if bad.any():
        raise PlanningError(
            f"{name} must be > 0 everywhere (+inf marks impassable cells); {int(bad.sum())} cells are <= 0, "
            f"minimum {plain(c.min())}"
        )
    return c


def check_variation(variation: np.ndarray | None, cost: np.ndarray, name: str = "variation") -> np.ndarray | None:
    """``variation`` as float64 ``(m, nx, ny, nz)`` on the grid of ``cost``, finite on its passable cells.

    None stays None (no per-edge term). Raises :class:`PlanningError` on another grid, no
    component, or NaN / inf where ``cost`` is finite.
    """
    if variation is None:
        return None
    v = np.asarray(variation)
    if v.ndim != 4 or v.shape[1:] != np.shape(cost) or v.shape[0] < 1:
        raise PlanningError(f"{name} must be (m, nx, ny, nz) with m >= 1 on the cost's grid {np.shape(cost)}, "
                            f"got shape {v.shape}")
    if not np.issubdtype(v.dtype, np.number) or np.iscomplexobj(v):
        raise PlanningError(f"{name} must be a real-valued array, got dtype {v.dtype}")
    v = np.asarray(v, dtype=np.float64)
    bad = ~np.isfinite(v).all(axis=0) & np.isfinite(cost)
    if bad.any():
        raise PlanningError(f"{name} is NaN or infinite in {int(bad.sum())} passable cells "
                            f"(first at {tuple(int(i) for i in np.argwhere(bad)[0])})")
    return v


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
    variation: np.ndarray | None = None,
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
        ``"bidir"`` (bidirectional bucket Dijkstra, the two halves on two threads, the
        fastest measured here), ``"bucket"`` (one-way bucket Dijkstra), ``"astar"`` (A* with
        an indexed heap) or ``"auto"``: ``"bidir"``, or ``"astar"`` where the cost range would
        make the buckets too many to scan (``MAX_BUCKET_SCANS``). All are exact.
    variation
        Optional per-edge term ``(m, nx, ny, nz)``: a step ``u -> v`` costs ``|V(v) - V(u)|`` more
        (see the module docstring), in the cost's unit times metres; finite on passable cells.

    Returns
    -------
    PathResult
        The optimal path (exact, see the module docstring) and its cost.

    Raises
    ------
    PlanningError
        On NaN or non-positive costs, a start or goal outside the domain or the corridor or in
        an impassable cell, a goal that cannot be reached inside the corridor, or a variation
        field of another grid or not finite on passable cells.
    """
    dx = check_number(dx, "dx", minimum=0, strict=True, unit="m", error=PlanningError)
    c = check_cost(cost)
    var = check_variation(variation, c)
    org = _as_point("origin", origin)
    shape = c.shape
    impassable = ~np.isfinite(c)
    p_start, s_idx = check_endpoint("start", start, impassable, dx=dx, origin=org, corridor=corridor)
    p_goal, g_idx = check_endpoint("goal", goal, impassable, dx=dx, origin=org, corridor=corridor)

    if corridor is None:
        lo, hi = np.zeros(3, np.int64), np.asarray(shape, np.int64) - 1
    else:
        lo, hi = corridor_index_bounds(corridor, org, dx, shape)
    inside_lo, inside_hi = lo.copy(), hi.copy()
    lo = np.minimum(np.minimum(lo, s_idx), g_idx)
    hi = np.maximum(np.maximum(hi, s_idx), g_idx)

    # Crop to the corridor's index box and pad by one +inf layer (no bounds tests in the kernel).
    sub = c[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1, lo[2] : hi[2] + 1]
    half3 = np.empty(tuple(np.asarray(sub.shape) + 2))
    inner = half3[1:-1, 1:-1, 1:-1]
    c_min, c_max = (float(v) for v in _kernels.pad_half(sub, half3))  # over the passable cells
    if corridor is not None and (np.any(inside_lo > lo) or np.any(inside_hi < hi)):
        # The box grew to take in a start or goal cell whose centre is outside the corridor:
        # keep only the corridor cells and those two cells passable.
        keep = np.zeros(sub.shape, bool)
        a, b = inside_lo - lo, inside_hi - lo
        if np.all(b >= a):
            keep[a[0] : b[0] + 1, a[1] : b[1] + 1, a[2] : b[2] + 1] = True
        keep[tuple(s_idx - lo)] = True
        keep[tuple(g_idx - lo)] = True
        inner[~keep] = np.inf
        c_min, c_max = (2.0 * float(v) for v in _kernels.finite_range(inner))  # over the kept cells
    pshape = np.asarray(half3.shape, np.int64)
    half = half3.ravel()
    # the variation of the cropped box, one row per padded cell (the +inf border's rows are never used)
    var_flat = np.zeros((half.size, 0 if var is None else var.shape[0]))
    var_bound = 0.0
    if var is not None:
        var_sub = var[:, lo[0] : hi[0] + 1, lo[1] : hi[1] + 1, lo[2] : hi[2] + 1]
        padded = np.zeros((var.shape[0], *half3.shape))
        padded[:, 1:-1, 1:-1, 1:-1] = np.where(np.isfinite(var_sub), var_sub, 0.0)  # impassable cells: any value
        var_flat = np.ascontiguousarray(padded.reshape(var.shape[0], -1).T)
        passable = np.isfinite(inner)
        if passable.any():
            ranges = [float(np.ptp(comp[passable])) for comp in var_sub]
            var_bound = math.sqrt(sum(r * r for r in ranges))
    strides = np.array([pshape[1] * pshape[2], pshape[2], 1], np.int64)
    offsets = STEPS @ strides
    lengths = dx * _STEP_NORMS
    s_flat = int((s_idx - lo + 1) @ strides)
    g_flat = int((g_idx - lo + 1) @ strides)

    delta = dx * c_min * (1.0 - 1e-6)
    w_max = (math.sqrt(3.0) * dx * c_max + var_bound) * (1.0 + 1e-9)
    if method in ("auto", "bidir", "bucket"):
        # buckets scanned ~ goal distance / delta; estimate the distance with a typical cost,
        # the median of every 64th cell (robust to a few huge costs, and cheap)
        sample = inner[::4, ::4, ::4][np.isfinite(inner[::4, ::4, ::4])]
        typical = 2.0 * float(np.median(sample)) if sample.size else c_max
        estimate = np.linalg.norm(p_goal - p_start) * typical * 1.5 + w_max + var_bound
        if estimate / delta > MAX_BUCKET_SCANS:
            if method != "auto":
                raise PlanningError(
                    f"the bucket search would scan about {estimate / delta:.2g} buckets (costs span "
                    f"{c_min:.3g} to {c_max:.3g}); use method='astar'"
                )
            method = "astar"
        elif method == "auto":
            method = "bidir"
    elif method != "astar":
        raise PlanningError(f"unknown search method {method!r}; use 'auto', 'bidir', 'bucket' or 'astar'")
    n_slots = 1 << max(1, math.ceil(math.log2(min(math.ceil(w_max / delta) + 2, MAX_SLOTS))))

    t0 = time.perf_counter()
    if s_flat == g_flat:
        total, flat, settled = 0.0, [s_flat], 1
    elif method == "bidir":
        total, flat, settled = _bidirectional(half, var_flat, offsets, lengths, s_flat, g_flat, delta, n_slots, w_max)
    elif method == "bucket":
        total, flat, settled = _one_way(half, var_flat, offsets, lengths, s_flat, g_flat, delta, n_slots)
    else:
        total, parent, settled = _kernels.astar_search(half, var_flat, offsets, STEPS, lengths, s_flat, g_flat, pshape,
                                                       dx * c_min)
        flat = _trace(parent, offsets, g_flat, s_flat)[::-1] if np.isfinite(total) else []
    seconds = time.perf_counter() - t0
    if not np.isfinite(total):
        raise PlanningError(
            f"goal {tuple(p_goal)} cannot be reached from start {tuple(p_start)}"
            + (" inside the corridor" if corridor is not None else "")
            + ": every route is blocked by impassable cells"
        )
    flat_arr = np.asarray(flat, np.int64)
    cells = np.stack([flat_arr // strides[0], (flat_arr // strides[1]) % pshape[1], flat_arr % pshape[2]], axis=1)
    cells = cells - 1 + lo
    points = cell_centre(cells, org, dx)
    return PathResult(cells=cells, points=points, cost=float(total), settled=int(settled), method=method, seconds=seconds)


def _trace(parent: np.ndarray, offsets: np.ndarray, node: int, root: int) -> list[int]:
    """Flat indices from ``node`` back to ``root`` along the parent directions."""
    out = [node]
    while node != root:
        node -= int(offsets[parent[node]])
        out.append(node)
    return out


def _one_way(
    half: np.ndarray, var: np.ndarray, offsets: np.ndarray, lengths: np.ndarray, s: int, g: int, delta: float,
    n_slots: int,
) -> tuple[float, list[int], int]:
    """One-way bucket search from ``s`` until ``g`` is settled.

    Returns ``(cost or inf, flat indices from s to g, cells settled)``.
    """
    dist = np.full(half.size, np.inf)
    dist[s] = 0.0
    parent = np.empty(half.size, np.int8)  # read only along the goal's chain, all written
    done = np.zeros(half.size, np.uint8)
    # ``dist`` stands in for the other half's distances and ``shared``: unused in this mode
    total, settled = _kernels.dial_sweep(half, var, offsets, lengths, s, g, delta, n_slots, dist, done, parent, dist,
                                         np.zeros(4), 0)
    flat = _trace(parent, offsets, g, s)[::-1] if np.isfinite(total) else []
    return float(total), flat, int(settled)


def _bidirectional(
    half: np.ndarray,
    var: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    s: int,
    g: int,
    delta: float,
    n_slots: int,
    w_max: float,
) -> tuple[float, list[int], int]:
    """Both halves of the bidirectional bucket search at once, then the certified join.

    The backward half runs in a second thread (the kernels release the GIL); see the module
    docstring for why the racy reads between them cannot make the result inexact.

    Returns ``(cost or inf, flat indices from s to g, cells settled by both halves)``.
    """
    n = half.size
    # Each half fills its own distance array in its own thread (page faults in parallel); the
    # barrier makes sure that neither reads the other's distances before they are filled.
    dist_f = np.empty(n)
    dist_b = np.empty(n)
    done_f = np.zeros(n, np.uint8)  # zeroed pages come from the OS on first touch, for free
    done_b = np.zeros(n, np.uint8)
    parent_f = np.empty(n, np.int8)  # read only along settled cells' chains, all written
    parent_b = np.empty(n, np.int8)
    shared = np.array([0.0, 0.0, np.inf, np.inf])  # tau_f, tau_b, mu_f, mu_b
    ready = threading.Barrier(2)
    back: list[tuple[float, int] | Exception] = []

    def half_search(
        root: int, me: int, dist: np.ndarray, done: np.ndarray, parent: np.ndarray, other: np.ndarray
    ) -> tuple[float, int]:
        _kernels.fill(dist, np.inf)
        dist[root] = 0.0
        ready.wait()
        return _kernels.dial_sweep(half, var, offsets, lengths, root, -1, delta, n_slots, dist, done, parent, other,
                                   shared, me)

    def backward() -> None:
        try:
            back.append(half_search(g, 1, dist_b, done_b, parent_b, dist_f))
        except Exception as exc:  # noqa: BLE001 (any failure of this thread is handed to the caller below)
            ready.abort()
            back.append(exc)

    worker = threading.Thread(target=backward, name="windplan-backward-search")
    worker.start()
    try:
        tau_f, settled_f = half_search(s, 0, dist_f, done_f, parent_f, dist_b)
    except BaseException:
        ready.abort()
        worker.join()
        if back and isinstance(back[0], Exception):
            raise back[0]  # the backward half failed first; that is the error to report
        raise
    worker.join()
    if isinstance(back[0], Exception):
        raise back[0]
    tau_b, settled_b = back[0]
    total, x, d = _kernels.meet_scan(half, var, offsets, lengths, dist_f, done_f, dist_b, done_b, tau_f, w_max)
    settled = int(settled_f + settled_b)
    # The certificate of the module docstring. It cannot fail (the stop rule implies it), but
    # the answer is only proven optimal with it, so a failure falls back to the one-way search.
    if not (tau_f == np.inf or tau_b == np.inf or tau_f + tau_b > total):
        total, flat, more = _one_way(half, var, offsets, lengths, s, g, delta, n_slots)
        return total, flat, settled + more
    if not np.isfinite(total):
        return np.inf, [], settled
    forward = _trace(parent_f, offsets, x, s)[::-1]
    if d < 0:  # the halves meet in the cell x
        flat = forward + _trace(parent_b, offsets, x, g)[1:]
    else:  # ... or across the edge from x to its neighbour in direction d
        flat = forward + _trace(parent_b, offsets, x + int(offsets[d]), g)
    return float(total), flat, settled


def path_cost(cost: np.ndarray, cells: np.ndarray, *, dx: float, variation: np.ndarray | None = None) -> float:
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
    variation
        Optional per-edge term ``(m, nx, ny, nz)`` (see :func:`find_path`).

    Returns
    -------
    ``sum |step| * (c_u + c_v) / 2 (+ |V(v) - V(u)|)`` [m x cost unit]; 0 for a single cell.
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
    total = float(np.sum(lengths * 0.5 * (values[:-1] + values[1:])))
    var = check_variation(variation, c)
    if var is not None:
        total += variation_along(var, idx)
    return total


def variation_along(variation: np.ndarray, cells: np.ndarray) -> float:
    """Total variation ``sum |V(c_{i+1}) - V(c_i)|`` of a ``(m, nx, ny, nz)`` field along the ``(n, 3)`` cells."""
    vals = np.asarray(variation, dtype=np.float64)[:, cells[:, 0], cells[:, 1], cells[:, 2]]  # (m, n)
    return float(np.sqrt((np.diff(vals, axis=1) ** 2).sum(axis=0)).sum())


def polyline_cost(
    cost: np.ndarray,
    points: np.ndarray,
    *,
    dx: float,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_step: float | None = None,
    variation: np.ndarray | None = None,
) -> float:
    """Line integral of a cell cost along a polyline (a trajectory or flown positions).

    The polyline is sampled every ``max_step`` [m] at most (default ``dx / 4``); each sample
    takes the cost of the cell containing it, and the integral is the trapezoidal rule over
    arc length. Agrees with :func:`path_cost` in the limit of fine sampling on a constant field.
    With a ``variation`` field the total variation of its values at the samples' cells is
    added, the per-edge term of :func:`find_path` along the curve.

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
    variation
        Optional per-edge term ``(m, nx, ny, nz)``.

    Returns
    -------
    The integral [m x cost unit].
    """
    c = np.asarray(cost, dtype=np.float64)
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        return 0.0
    var = check_variation(variation, c)
    h = dx / 4 if max_step is None else float(max_step)
    seg = np.diff(p, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    total = 0.0
    org = np.asarray(origin, dtype=float)
    visited = []
    for a, d, length in zip(p[:-1], seg, seg_len):
        if length == 0:
            continue
        n = max(1, math.ceil(length / h))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        q = a + s * d
        idx = cell_index(q, org, dx, c.shape)
        v = c[idx[:, 0], idx[:, 1], idx[:, 2]]
        total += float(np.trapezoid(v, dx=length / n))
        visited.append(idx)
    if var is not None and visited:
        total += variation_along(var, np.concatenate(visited))
    return total
