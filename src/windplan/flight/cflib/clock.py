"""The firmware's log clock mapped onto the host's.

Logged samples carry the firmware's 24-bit millisecond clock. They are placed on the host's
monotonic clock by the smallest (host receive - firmware) difference seen, the packet that
was delayed least, then on the trajectory clock (seconds since ``start_trajectory``).
"""

from __future__ import annotations

import math

import numpy as np

#: One logged sample: host monotonic receive time [s], firmware timestamp [ms], values.
Row = tuple[float, int, tuple[float, ...]]


def unwrap_ms(ts: np.ndarray) -> np.ndarray:
    """The firmware's 24-bit millisecond timestamps made monotonic."""
    ts = ts.astype(np.int64)
    steps = np.diff(ts)
    wraps = np.concatenate([[0], np.cumsum(steps < -(1 << 23))])
    return ts + wraps * (1 << 24)


def clock_offset(raw: dict[str, list[Row]]) -> float:
    """Host monotonic minus firmware seconds, the smallest seen (the least-delayed packet); 0 without samples."""
    best = math.inf
    for rows in raw.values():
        if rows:
            host = np.array([r[0] for r in rows])
            fw = unwrap_ms(np.array([r[1] for r in rows])) / 1000.0
            best = min(best, float(np.min(host - fw)))
    return 0.0 if not math.isfinite(best) else best


def sample_series(rows: list[Row], offset: float, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] on the trajectory clock (``t0``: host time of its start) and values, strictly increasing."""
    ts = unwrap_ms(np.array([r[1] for r in rows])) / 1000.0 + offset - t0
    values = np.array([r[2] for r in rows], dtype=np.float64)
    order = np.argsort(ts, kind="stable")
    ts, values = ts[order], values[order]
    keep = np.concatenate([[True], np.diff(ts) > 0])
    return ts[keep], values[keep]
