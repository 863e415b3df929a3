"""Line-of-sight shortcutting of a grid path into a few waypoints."""

from __future__ import annotations

import numpy as np

from windplan.planning.errors import PlanningError
from windplan.planning.safety import ClearanceChecker
from windplan.planning.search import polyline_cost


def shortcut(
    points: np.ndarray,
    checker: ClearanceChecker,
    cost: np.ndarray | None = None,
    *,
    rel_tol: float = 0.05,
    variation: np.ndarray | None = None,
) -> np.ndarray:
    """Reduce a dense path to waypoints joined by straight, safe segments.

    Greedy line of sight: from the current waypoint ``p_i`` the path is followed while the
    straight segment to the next path point stays safe (:meth:`ClearanceChecker.segment_safe`)
    and, when ``cost`` is given, costs at most ``(1 + rel_tol)`` times the sub-path it replaces
    (both measured by :func:`~windplan.planning.search.polyline_cost`); the last such point
    becomes the next waypoint. Segments partition the path, so the waypoint polyline costs at
    most ``(1 + rel_tol)`` times the dense path. A step of the original path is always kept,
    even where it is itself unsafe: shortcutting never makes the path less safe.

    Parameters
    ----------
    points
        ``(n, 3)`` path positions [m], e.g. :attr:`PathResult.points`.
    checker
        Collision checker for the scene.
    cost
        Optional cost field ``(nx, ny, nz)`` on the checker's grid.
    rel_tol
        Largest allowed relative cost increase per replaced sub-path (>= 0).
    variation
        Optional per-edge term ``(m, nx, ny, nz)`` of the cost (see
        :func:`~windplan.planning.search.find_path`), counted in both costs compared.

    Returns
    -------
    ``(m, 3)`` waypoints [m], ``m <= n``, starting and ending with the path's end points.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise PlanningError(f"points must be an (n, 3) array, got shape {p.shape}")
    if rel_tol < 0:
        raise PlanningError(f"rel_tol must be >= 0, got {rel_tol!r}")
    if len(p) <= 2:
        return p.copy()
    kw = {"dx": checker.dx, "origin": tuple(checker.origin), "variation": variation}
    if cost is not None:
        step_cost = np.array([polyline_cost(cost, p[i : i + 2], **kw) for i in range(len(p) - 1)])
        cum = np.concatenate([[0.0], np.cumsum(step_cost)])
    out = [p[0]]
    i = 0
    n = len(p)
    while i < n - 1:
        best = i + 1
        for j in range(i + 2, n):
            if not checker.segment_safe(p[i], p[j]):
                break
            if cost is not None:
                direct = polyline_cost(cost, p[[i, j]], **kw)
                if direct > (1.0 + rel_tol) * (cum[j] - cum[i]) + 1e-12:
                    continue  # dearer now, but a later point may pay off again
            best = j
        out.append(p[best])
        i = best
    return np.asarray(out)
