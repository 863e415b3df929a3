"""Compiled shortest-path searches on a padded, flattened 26-connected voxel grid.

Both kernels work on ``half_cost``: half the cell cost, flattened in C order from a grid that
carries a one-cell border of ``+inf`` on every side, so that a neighbour offset never leaves
the array and no bounds test is needed in the inner loop. The cost of the step ``u -> v`` in
direction ``d`` is ``lengths[d] * (half_cost[u] + half_cost[v])``, i.e. step length times the
mean of the two cell costs (scikit-image's ``MCP_Geometric``). ``+inf`` cells are never entered.

``parent`` stores the direction index (0..25) of the step that reached a cell, -1 for none:
one byte a cell instead of a four-byte predecessor index.

See :mod:`windplan.planning.search` for the exactness arguments.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_UNSEEN = 0
_BUCKETED = 1
_OVERFLOW = 2
_SETTLED = 3


@njit(cache=True, nogil=True)
def _heap_push(keys: np.ndarray, nodes: np.ndarray, size: int, key: float, node: int):
    """Push onto a plain binary min-heap stored in ``keys``/``nodes``; grows them when full."""
    if size == keys.size:
        grown_k = np.empty(2 * keys.size, np.float64)
        grown_n = np.empty(2 * keys.size, np.int64)
        grown_k[:size] = keys[:size]
        grown_n[:size] = nodes[:size]
        keys = grown_k
        nodes = grown_n
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        nodes[i] = nodes[p]
        i = p
    keys[i] = key
    nodes[i] = node
    return keys, nodes, size + 1


@njit(cache=True, nogil=True)
def _heap_pop(keys: np.ndarray, nodes: np.ndarray, size: int):
    """Remove the root of the plain binary min-heap; returns (key, node, new size)."""
    top_k = keys[0]
    top_n = nodes[0]
    size -= 1
    if size > 0:
        key = keys[size]
        node = nodes[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and keys[c + 1] < keys[c]:
                c += 1
            if keys[c] >= key:
                break
            keys[i] = keys[c]
            nodes[i] = nodes[c]
            i = c
        keys[i] = key
        nodes[i] = node
    return top_k, top_n, size


@njit(cache=True, nogil=True)
def bucket_search(
    half_cost: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    start: int,
    goal: int,
    delta: float,
    n_buckets: int,
):
    """Exact Dijkstra with a bucket queue of width ``delta`` < the lightest edge (Dinitz).

    Buckets form a circular window of ``n_buckets`` slots over ``[cur, cur + n_buckets)``
    (absolute bucket numbers ``floor(d / delta)``); a tentative distance past the window goes
    to an overflow binary heap and moves into its bucket when the window reaches it. Within a
    bucket cells sit on intrusive doubly-linked lists, so a decrease-key is O(1).

    Returns ``(distance to goal or inf, parent directions, number of settled cells)``.
    """
    n = half_cost.size
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, np.int8)
    state = np.zeros(n, np.uint8)
    nxt = np.empty(n, np.int32)
    prv = np.empty(n, np.int32)
    head = np.full(n_buckets, -1, np.int32)
    slot_of = np.empty(n, np.int32)
    okeys = np.empty(1024, np.float64)
    onodes = np.empty(1024, np.int64)
    osize = 0
    in_buckets = 0
    settled = 0
    n_dir = offsets.size

    dist[start] = 0.0
    head[0] = start
    nxt[start] = -1
    prv[start] = -1
    slot_of[start] = 0
    state[start] = _BUCKETED
    in_buckets = 1
    cur = 0  # absolute number of the bucket being drained

    while True:
        if in_buckets == 0:
            if osize == 0:
                break  # goal unreachable
            # the window is empty: jump straight to the bucket of the lightest overflow entry
            cur = max(cur, np.int64(okeys[0] / delta))
        # pull overflow entries whose bucket the window now covers
        while osize > 0 and np.int64(okeys[0] / delta) < cur + n_buckets:
            key, node, osize = _heap_pop(okeys, onodes, osize)
            if state[node] != _OVERFLOW or dist[node] != key:
                continue  # stale duplicate left behind by a decrease-key
            s = np.int64(key / delta) % n_buckets
            h = head[s]
            nxt[node] = h
            prv[node] = -1
            if h != -1:
                prv[h] = node
            head[s] = node
            slot_of[node] = s
            state[node] = _BUCKETED
            in_buckets += 1
        slot = cur % n_buckets
        u = head[slot]
        if u == -1:
            cur += 1
            continue
        # unlink u (the head of its list)
        h = nxt[u]
        head[slot] = h
        if h != -1:
            prv[h] = -1
        in_buckets -= 1
        state[u] = _SETTLED
        settled += 1
        if u == goal:
            break
        du = dist[u]
        hu = half_cost[u]
        for d in range(n_dir):
            v = u + offsets[d]
            if state[v] == _SETTLED:
                continue
            hv = half_cost[v]
            if hv == np.inf:
                continue
            nd = du + lengths[d] * (hu + hv)
            if nd < dist[v]:
                if state[v] == _BUCKETED:
                    s = slot_of[v]
                    a = prv[v]
                    b = nxt[v]
                    if a == -1:
                        head[s] = b
                    else:
                        nxt[a] = b
                    if b != -1:
                        prv[b] = a
                    in_buckets -= 1
                dist[v] = nd
                parent[v] = d
                absb = np.int64(nd / delta)
                if absb < cur + n_buckets:
                    s = absb % n_buckets
                    h = head[s]
                    nxt[v] = h
                    prv[v] = -1
                    if h != -1:
                        prv[h] = v
                    head[s] = v
                    slot_of[v] = s
                    state[v] = _BUCKETED
                    in_buckets += 1
                else:
                    okeys, onodes, osize = _heap_push(okeys, onodes, osize, nd, v)
                    state[v] = _OVERFLOW
    return dist[goal], parent, settled


@njit(cache=True, nogil=True)
def astar_search(
    half_cost: np.ndarray,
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
    length in cells and ``h_scale = dx * min cost``. ``steps`` are the ``(26, 3)`` index steps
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

    g[start] = 0.0
    hkeys[0] = 0.0
    hnodes[0] = start
    pos[start] = 0
    size = 1
    while size > 0:
        u = hnodes[0]
        pos[u] = -1
        size -= 1
        if size > 0:
            # sift the last entry down from the root
            key = hkeys[size]
            node = hnodes[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and hkeys[c + 1] < hkeys[c]:
                    c += 1
                if hkeys[c] >= key:
                    break
                hkeys[i] = hkeys[c]
                hnodes[i] = hnodes[c]
                pos[hnodes[i]] = i
                i = c
            hkeys[i] = key
            hnodes[i] = node
            pos[node] = i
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
                # sift up (a decrease-key or an insert)
                while i > 0:
                    p = (i - 1) >> 1
                    if hkeys[p] <= f:
                        break
                    hkeys[i] = hkeys[p]
                    hnodes[i] = hnodes[p]
                    pos[hnodes[i]] = i
                    i = p
                hkeys[i] = f
                hnodes[i] = v
                pos[v] = i
    return g[goal], parent, settled
