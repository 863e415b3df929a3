"""Compiled shortest-path searches on a padded, flattened 26-connected voxel grid.

All kernels work on ``half_cost``: half the cell cost, flattened in C order from a grid that
carries a one-cell border of ``+inf`` on every side, so that a neighbour offset never leaves
the array and no bounds test is needed in the inner loop. The cost of the step ``u -> v`` in
direction ``d`` is ``lengths[d] * (half_cost[u] + half_cost[v])``, i.e. step length times the
mean of the two cell costs (scikit-image's ``MCP_Geometric``). ``+inf`` cells are never entered.

An optional *variation* field adds a per-edge term: ``var`` is ``(n, m)``, one ``m``-vector per
flat cell (``m = 0``: no term), and the step ``u -> v`` costs ``|var[v] - var[u]|`` (Euclidean
norm) more, so a path pays the total variation of the field along it. The term is >= 0 and
symmetric, so the searches' bounds hold with it (see :mod:`windplan.planning.search`).

The cost is symmetric, so a search from the goal over the same arrays is the backward search.

``parent`` stores the direction index (0..25) of the step that reached a cell: one byte a cell
instead of a four-byte predecessor index; the predecessor is ``v - offsets[parent[v]]``.

See :mod:`windplan.planning.search` for the exactness arguments.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: ``shared`` slots of :func:`dial_sweep`: the two searches' bucket floors, then their best meets.
TAU = 0
MU = 2
#: ``_drain`` return codes.
_BUCKET_DONE = 0
_SLOT_FULL = 1
_HEAP_FULL = 2
_TARGET = 3
#: Bucket floors are shrunk by this relative margin so that ``d < tau`` implies
#: ``floor(d / delta) < cur`` despite rounding in ``d * (1 / delta)``.
_TAU_MARGIN = 1e-12


@njit(cache=True, nogil=True)
def finite_range(values: np.ndarray):
    """``(min, max)`` of the finite entries of a 3-D array in one pass (``(inf, -inf)`` if none)."""
    lo = np.inf
    hi = -np.inf
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            for k in range(values.shape[2]):
                x = values[i, j, k]
                if x < np.inf:
                    lo = min(lo, x)
                    hi = max(hi, x)
    return lo, hi


@njit(cache=True, nogil=True)
def pad_half(sub: np.ndarray, out: np.ndarray):
    """Write ``out = 0.5 * sub`` padded by one ``+inf`` layer; return the finite ``(min, max)`` of ``sub``.

    ``out`` has shape ``sub.shape + 2``; every element is written (one pass instead of a fill,
    a copy and two reductions).
    """
    ni, nj, nk = sub.shape
    lo = np.inf
    hi = -np.inf
    out[0] = np.inf
    out[ni + 1] = np.inf
    for i in range(ni):
        o = out[i + 1]
        o[0] = np.inf
        o[nj + 1] = np.inf
        for j in range(nj):
            row = o[j + 1]
            row[0] = np.inf
            row[nk + 1] = np.inf
            for k in range(nk):
                x = sub[i, j, k]
                row[k + 1] = 0.5 * x
                if x < np.inf:
                    lo = min(lo, x)
                    hi = max(hi, x)
    return lo, hi


@njit(cache=True, nogil=True, inline="always")
def edge_variation(var: np.ndarray, u: int, v: int) -> float:
    """``|var[v] - var[u]|``, the per-edge term of the step ``u -> v`` (0 when ``var`` has no columns)."""
    total = 0.0
    for c in range(var.shape[1]):
        diff = var[v, c] - var[u, c]
        total += diff * diff
    return np.sqrt(total)


@njit(cache=True, nogil=True)
def fill(a: np.ndarray, value: float) -> None:
    """``a[:] = value`` without the GIL (so the two halves initialise their arrays in parallel)."""
    for i in range(a.size):
        a[i] = value


@njit(cache=True, nogil=True)
def _move(keys: np.ndarray, nodes: np.ndarray, dst: int, src: int, pos=None) -> None:
    """Copy heap slot ``src`` to ``dst``; with ``pos`` (node -> slot, the indexed heap of A*'s decrease-key) the
    moved node's slot is kept. Without it (None) numba compiles the plain heap, the tracking pruned away."""
    keys[dst] = keys[src]
    nodes[dst] = nodes[src]
    if pos is not None:
        pos[nodes[dst]] = dst


@njit(cache=True, nogil=True)
def _place(keys: np.ndarray, nodes: np.ndarray, i: int, key: float, node: int, pos=None) -> None:
    """Write ``(key, node)`` into heap slot ``i`` (``pos`` as in :func:`_move`)."""
    keys[i] = key
    nodes[i] = node
    if pos is not None:
        pos[node] = i


@njit(cache=True, nogil=True)
def _sift_up(keys: np.ndarray, nodes: np.ndarray, i: int, key: float, node: int, pos=None) -> None:
    """Put ``(key, node)`` at slot ``i`` of the binary min-heap in ``keys``/``nodes`` and move it up to its place."""
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        _move(keys, nodes, i, p, pos)
        i = p
    _place(keys, nodes, i, key, node, pos)


@njit(cache=True, nogil=True)
def _sift_down(keys: np.ndarray, nodes: np.ndarray, size: int, key: float, node: int, pos=None) -> None:
    """Put ``(key, node)`` at the root of the heap of ``size`` entries and move it down to its place."""
    i = 0
    while 2 * i + 1 < size:
        c = 2 * i + 1
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if keys[c] >= key:
            break
        _move(keys, nodes, i, c, pos)
        i = c
    _place(keys, nodes, i, key, node, pos)


@njit(cache=True, nogil=True)
def _oheap_push(keys: np.ndarray, nodes: np.ndarray, size: int, key: float, node: int) -> int:
    """Push onto a binary min-heap in ``keys``/``nodes`` (the caller guarantees room)."""
    _sift_up(keys, nodes, size, key, node)
    return size + 1


@njit(cache=True, nogil=True)
def _oheap_pop(keys: np.ndarray, nodes: np.ndarray, size: int):
    """Remove the root of the binary min-heap; returns ``(key, node, new size)``."""
    top_k = keys[0]
    top_n = nodes[0]
    size -= 1
    if size > 0:
        _sift_down(keys, nodes, size, keys[size], nodes[size])
    return top_k, top_n, size


@njit(cache=True, nogil=True)
def _drain(
    half_cost: np.ndarray,
    var: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    dist: np.ndarray,
    done: np.ndarray,
    parent: np.ndarray,
    bk: np.ndarray,
    cnt: np.ndarray,
    okeys: np.ndarray,
    onodes: np.ndarray,
    scal: np.ndarray,
    cur: int,
    k: int,
    inv: float,
    target: int,
    other: np.ndarray,
):
    """Settle the cells of bucket ``cur`` from list position ``k`` on (the hot loop).

    It never reallocates: rebinding a grown array inside the loop made numba keep reference
    counting in it, and that version ran several times slower. When a bucket slot or the
    overflow heap might overflow it returns ``(code, k)`` so that the caller can grow them
    and resume at ``k``. ``scal`` holds ``[overflow size, entries in window, settled, best meet,
    longest slot]``; the caller sets the longest slot when a bucket starts.
    """
    nb = cnt.size
    mask = nb - 1
    cap = bk.shape[1]
    ocap = okeys.size
    slot = cur & mask
    osize = np.int64(scal[0])
    in_window = np.int64(scal[1])
    settled = np.int64(scal[2])
    mu = scal[3]
    longest = np.int64(scal[4])
    n_dir = offsets.size
    n_var = var.shape[1] > 0
    code = _BUCKET_DONE
    while k < cnt[slot]:
        # room for every push this cell can make, checked before it is settled
        if longest + n_dir > cap:
            code = _SLOT_FULL
            break
        if osize + n_dir > ocap:
            code = _HEAP_FULL
            break
        u = bk[slot, k]
        k += 1
        if done[u]:
            continue  # a stale entry: u was settled from a lower bucket or earlier in this one
        done[u] = 1
        settled += 1
        du = dist[u]
        if u == target:
            code = _TARGET
            break
        if target < 0:
            # a meet at u: d_f(u) + (a path cost from u read from the other search)
            mu = min(mu, du + other[u])
        hu = half_cost[u]
        for d in range(n_dir):
            v = u + offsets[d]
            # an impassable v gives nd = inf, which is never < dist[v]: no branch needed
            nd = du + lengths[d] * (hu + half_cost[v])
            if n_var:
                nd += edge_variation(var, u, v)
            dv = dist[v]
            if nd < dv:  # never true for a settled v: its distance is below (cur + 1) delta < nd
                dist[v] = nd
                parent[v] = d
                b = np.int64(nd * inv)
                if dv != np.inf and np.int64(dv * inv) == b:
                    continue  # already listed in that bucket
                if b < cur + nb:
                    s = b & mask
                    bk[s, cnt[s]] = v
                    cnt[s] += 1
                    in_window += 1
                    longest = max(longest, cnt[s])
                else:
                    osize = _oheap_push(okeys, onodes, osize, nd, v)
    scal[0] = osize
    scal[1] = in_window
    scal[2] = settled
    scal[3] = mu
    scal[4] = longest
    return code, k


@njit(cache=True, nogil=True)
def dial_sweep(
    half_cost: np.ndarray,
    var: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    root: int,
    target: int,
    delta: float,
    n_slots: int,
    dist: np.ndarray,
    done: np.ndarray,
    parent: np.ndarray,
    other: np.ndarray,
    shared: np.ndarray,
    me: int,
):
    """Exact Dijkstra from ``root`` with a bucket queue of width ``delta`` < the lightest edge.

    Buckets are a circular window of ``n_slots`` (a power of two) slots over the absolute
    bucket numbers ``[cur, cur + n_slots)``, ``b(d) = floor(d / delta)``; a distance past the
    window waits in an overflow binary heap. A decrease-key appends the cell to its new
    bucket only (stale entries are skipped when met, via ``done``), so every list is a plain
    array that is drained front to back.

    Two modes:

    * ``target >= 0``: stop when ``target`` is settled; returns ``(d(target) or inf, settled)``.
    * ``target < 0``: one half of a bidirectional search, run concurrently with the other half
      (``me`` is 0 or 1). Before each bucket it publishes its bucket floor
      ``shared[TAU + me]`` (a lower bound on every key still queued) and reads the other's;
      settling ``u`` offers the meet ``dist[u] + other[u]`` (``other`` is the other half's
      distance array, read while it is written: any value read is inf or the cost of a real
      path), best published in ``shared[MU + me]``. It stops before bucket ``cur`` when
      ``tau_me + tau_other > min(mu_me, mu_other)`` or the other half ran out of cells, and
      returns ``(tau at the stop or inf when its queue ran empty, settled)``. The stop rule
      only decides when to stop; exactness is certified afterwards by :func:`meet_scan`.

    ``var`` is the ``(n, m)`` variation field of the per-edge term (``m = 0``: none).
    ``dist`` must be ``inf`` except ``dist[root] = 0``; ``done`` zero; ``parent`` is written
    for every cell reached.
    """
    cap = 1024
    bk = np.empty((n_slots, cap), np.int32)
    cnt = np.zeros(n_slots, np.int64)
    okeys = np.empty(1024, np.float64)
    onodes = np.empty(1024, np.int32)
    inv = 1.0 / delta
    scal = np.zeros(5)  # overflow size, entries in window, settled, best meet, longest slot
    scal[3] = np.inf
    bk[0, 0] = root
    cnt[0] = 1
    scal[1] = 1
    you = 1 - me
    cur = 0
    while True:
        osize = np.int64(scal[0])
        if scal[1] == 0:
            if osize == 0:
                if target < 0:
                    shared[TAU + me] = np.inf
                return np.inf, np.int64(scal[2])
            # the window is empty: jump to the bucket of the lightest overflow entry
            cur = max(cur, np.int64(okeys[0] * inv))
        # move overflow entries that the window now covers into their slots
        while osize > 0 and np.int64(okeys[0] * inv) < cur + n_slots:
            key, node, osize = _oheap_pop(okeys, onodes, osize)
            b = np.int64(key * inv)
            if done[node] or np.int64(dist[node] * inv) != b:
                continue  # settled, or its distance has since dropped to a lower bucket
            s = b & (n_slots - 1)
            if cnt[s] == cap:
                grown = np.empty((n_slots, 2 * cap), np.int32)
                grown[:, :cap] = bk
                bk = grown
                cap *= 2
            bk[s, cnt[s]] = node
            cnt[s] += 1
            scal[1] += 1
        scal[0] = osize
        slot = cur & (n_slots - 1)
        if target < 0:
            tau = cur * delta * (1.0 - _TAU_MARGIN)
            shared[TAU + me] = tau
            if scal[2] > 0:  # the root is settled: the certificate needs it
                tau_you = shared[TAU + you]
                mu = min(scal[3], shared[MU + you])
                if tau_you == np.inf or tau + tau_you > mu:
                    return tau, np.int64(scal[2])
        scal[4] = cnt.max()
        k = 0
        while True:
            code, k = _drain(half_cost, var, offsets, lengths, dist, done, parent, bk, cnt, okeys, onodes, scal, cur, k, inv,
                             target, other)
            if code == _BUCKET_DONE:
                break
            if code == _TARGET:
                return dist[target], np.int64(scal[2])
            if code == _SLOT_FULL:
                grown = np.empty((n_slots, 2 * cap), np.int32)
                grown[:, :cap] = bk
                bk = grown
                cap *= 2
            else:
                grown_k = np.empty(2 * okeys.size, np.float64)
                grown_n = np.empty(2 * okeys.size, np.int32)
                grown_k[: okeys.size] = okeys
                grown_n[: okeys.size] = onodes
                okeys = grown_k
                onodes = grown_n
        if target < 0 and scal[3] < shared[MU + me]:
            shared[MU + me] = scal[3]
        scal[1] -= cnt[slot]
        cnt[slot] = 0
        cur += 1


@njit(cache=True, nogil=True)
def meet_scan(
    half_cost: np.ndarray,
    var: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    dist_f: np.ndarray,
    done_f: np.ndarray,
    dist_b: np.ndarray,
    done_b: np.ndarray,
    tau_f: float,
    w_max: float,
):
    """Cheapest join of the two settled sets, after both halves of the search have stopped.

    Candidates: a cell settled by both (``dist_f + dist_b``) and an edge ``x -> y`` with ``x``
    settled forward, ``y`` settled backward and ``dist_f[x] >= tau_f - w_max``
    (``dist_f + w + dist_b``, ``w`` with the per-edge term of ``var``); ``w_max`` bounds every
    edge cost.

    Returns ``(cost or inf, x, d)``: the path goes through ``x`` and then ``x + offsets[d]``
    (``d = -1``: through ``x`` only).
    """
    best = np.inf
    bx = -1
    bd = -1
    shell = tau_f - w_max
    n_dir = offsets.size
    for x in range(half_cost.size):
        if not done_f[x]:
            continue
        dx = dist_f[x]
        if done_b[x] and dx + dist_b[x] < best:
            best = dx + dist_b[x]
            bx = x
            bd = -1
        if dx >= shell:
            hx = half_cost[x]
            for d in range(n_dir):
                y = x + offsets[d]
                if done_b[y]:
                    c = dx + lengths[d] * (hx + half_cost[y]) + edge_variation(var, x, y) + dist_b[y]
                    if c < best:
                        best = c
                        bx = x
                        bd = d
    return best, bx, bd


@njit(cache=True, nogil=True)
def astar_search(
    half_cost: np.ndarray,
    var: np.ndarray,
    offsets: np.ndarray,
    steps: np.ndarray,
    lengths: np.ndarray,
    start: int,
    goal: int,
    shape: np.ndarray,
    h_scale: float,
):
    """Exact A* with an indexed binary heap (decrease-key) and the octile heuristic.

    ``h(v) = h_scale * octile(v, goal)``, with ``octile`` the obstacle-free 26-connected path
    length in cells and ``h_scale = dx * min cost`` (the per-edge term of ``var`` is >= 0, so ``h``
    stays a lower bound and consistent). ``steps`` are the ``(26, 3)`` index steps
    matching ``offsets``; ``shape`` is the padded grid shape, used to recover ``(i, j, k)``
    from a flat index once per settled cell (integer division is slow in the inner loop).

    Returns ``(distance to goal or inf, parent directions, number of settled cells)``.
    """
    n = half_cost.size
    ny = shape[1]
    nz = shape[2]
    gi = goal // (ny * nz)
    gj = (goal // nz) % ny
    gk = goal % nz
    sqrt2 = np.sqrt(2.0)
    sqrt3 = np.sqrt(3.0)

    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int8)
    closed = np.zeros(n, np.bool_)
    pos = np.full(n, -1, np.int32)  # index in the heap, -1 when not in it
    hkeys = np.empty(n, np.float64)
    hnodes = np.empty(n, np.int32)
    size = 0
    settled = 0
    n_dir = offsets.size
    n_var = var.shape[1] > 0

    g[start] = 0.0
    hkeys[0] = 0.0
    hnodes[0] = start
    pos[start] = 0
    size = 1
    while size > 0:
        u = hnodes[0]
        pos[u] = -1
        size -= 1
        if size > 0:  # the last entry to the root, then down
            _sift_down(hkeys, hnodes, size, hkeys[size], hnodes[size], pos)
        closed[u] = True
        settled += 1
        if u == goal:
            break
        gu = g[u]
        hu = half_cost[u]
        ui = u // (ny * nz) - gi
        uj = (u // nz) % ny - gj
        uk = u % nz - gk
        for d in range(n_dir):
            v = u + offsets[d]
            if closed[v]:
                continue
            hv = half_cost[v]
            if hv == np.inf:
                continue
            nd = gu + lengths[d] * (hu + hv)
            if n_var:
                nd += edge_variation(var, u, v)
            if nd < g[v]:
                g[v] = nd
                parent[v] = d
                a = abs(ui + steps[d, 0])
                b = abs(uj + steps[d, 1])
                c3 = abs(uk + steps[d, 2])
                # octile distance: sort the three offsets descending
                if a < b:
                    a, b = b, a
                if b < c3:
                    b, c3 = c3, b
                if a < b:
                    a, b = b, a
                f = nd + h_scale * (sqrt3 * c3 + sqrt2 * (b - c3) + (a - b))
                i = pos[v]
                if i == -1:
                    i = size
                    size += 1
                _sift_up(hkeys, hnodes, i, f, v, pos)  # a decrease-key or an insert
    return g[goal], parent, settled
