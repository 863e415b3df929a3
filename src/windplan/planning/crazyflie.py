"""Crazyflie piecewise polynomials (Poly4D): fitting, evaluation and packing for upload.

The firmware stores ``struct poly4d { float p[4][8]; float duration; }``: for each piece,
eight float32 coefficients each for x, y, z and yaw in ascending powers of the piece's local
time ``tau`` in ``[0, duration]`` [s], then the duration; 132 bytes a piece. The trajectory
memory holds 4,096 bytes, i.e. at most 31 pieces (cflib itself checks no size).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from windplan.planning.errors import PlanningError
from windplan.planning.trajectory import TimedCurve, Trajectory

PIECE_BYTES = 4 * (4 * 8 + 1)
TRAJECTORY_MEMORY_BYTES = 4096
MAX_PIECES = TRAJECTORY_MEMORY_BYTES // PIECE_BYTES  # 31


@dataclass(frozen=True)
class Poly4DPiece:
    """One piece: ``duration`` [s] and float32 ``(8,)`` coefficients per axis (ascending powers)."""

    duration: float
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray

    def coefficients(self) -> np.ndarray:
        """``(4, 8)`` float32: rows x, y, z, yaw."""
        return np.stack([self.x, self.y, self.z, self.yaw])


def _hermite_matrix() -> np.ndarray:
    """Rows: d^n/dtau^n of tau^k at tau = 0 and tau = 1, n = 0..3 (unit-length piece)."""
    m = np.zeros((8, 8))
    for n in range(4):
        for k in range(n, 8):
            falling = math.perm(k, n)
            m[n, k] = falling if k == n else 0.0
            m[4 + n, k] = falling
    return m


_HERMITE = _hermite_matrix()


def fit_piece(traj: Trajectory, t0: float, t1: float) -> Poly4DPiece:
    """7th-order piece matching position, velocity, acceleration and jerk of ``traj`` at ``t0`` and ``t1``.

    Solved on the unit interval ``u = tau / T`` for conditioning, then rescaled:
    ``c_k = a_k / T^k``.
    """
    T = t1 - t0
    rows = []
    for t in (t0, t1):
        for n in range(4):
            rows.append(traj.derivative(t, n) * T**n)
    rhs = np.asarray(rows)  # (8, 3)
    a = np.linalg.solve(_HERMITE, rhs)  # (8, 3) in powers of u
    c = a / (T ** np.arange(8))[:, None]
    c32 = c.astype(np.float32)
    return Poly4DPiece(duration=float(T), x=c32[:, 0], y=c32[:, 1], z=c32[:, 2], yaw=np.zeros(8, np.float32))


def evaluate_poly4d(pieces: list[Poly4DPiece], t: np.ndarray, order: int = 0) -> np.ndarray:
    """Evaluate the pieces (as the float32 coefficients) at times ``t`` [s]; ``(n, 3)`` x, y, z.

    ``order`` is the time derivative (0 position [m] .. 3 jerk [m/s^3]); t is clamped to the
    flight. Evaluation is in float64 from the stored float32 coefficients.
    """
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
    tt = np.clip(tt, 0.0, starts[-1])
    idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((tt.size, 3))
    powers = np.arange(8)
    for i, piece in enumerate(pieces):
        sel = idx == i
        if not sel.any():
            continue
        tau = tt[sel] - starts[i]
        coef = piece.coefficients()[:3].astype(np.float64)  # (3, 8)
        k = powers[order:]
        factor = np.array([math.perm(int(kk), order) for kk in k], dtype=float)
        basis = factor * tau[:, None] ** (k - order)  # (n, 8 - order)
        out[sel] = basis @ coef[:, order:].T
    return out


@dataclass(frozen=True)
class PieceTrajectory(TimedCurve):
    """Poly4D pieces flown one after the other, a :class:`~windplan.planning.trajectory.TimedCurve`
    (what a Crazyflie's high-level commander flies).

    Positions and derivatives come from the stored float32 coefficients
    (:func:`evaluate_poly4d`); outside ``[0, duration]`` the vehicle is at rest at an end point.
    """

    pieces: tuple[Poly4DPiece, ...]
    max_order = 7  # degree-7 polynomials

    @property
    def duration(self) -> float:
        """Flight time [s]: the sum of the pieces' durations."""
        return float(sum(p.duration for p in self.pieces))

    def _raw(self, t: np.ndarray, order: int) -> np.ndarray:
        return evaluate_poly4d(list(self.pieces), t.ravel(), order).reshape(*t.shape, 3)


def fit_poly4d(
    traj: Trajectory, *, max_error_m: float = 0.01, max_pieces: int = MAX_PIECES
) -> tuple[list[Poly4DPiece], float]:
    """Fewest equal-duration pieces (up to ``max_pieces``) reproducing ``traj`` within ``max_error_m``.

    The error is the largest position distance [m] between the pieces (float32 coefficients)
    and the trajectory, sampled 50 times per piece.

    Returns
    -------
    (pieces, error) with error [m] <= ``max_error_m``.

    Raises
    ------
    PlanningError
        If no split into at most ``max_pieces`` (31 fill the 4,096-byte trajectory memory)
        meets the tolerance; the message says how many pieces would be needed and how many
        bytes that exceeds the memory by.
    """
    if not max_error_m > 0:
        raise PlanningError(f"max_error_m must be > 0, got {max_error_m!r}")
    limit = max(1, int(max_pieces))
    for n in range(1, 4 * max(limit, MAX_PIECES) + 1):
        edges = np.linspace(0.0, traj.duration, n + 1)
        pieces = [fit_piece(traj, edges[i], edges[i + 1]) for i in range(n)]
        t = np.linspace(0.0, traj.duration, 50 * n + 1)
        err = float(np.linalg.norm(evaluate_poly4d(pieces, t) - traj.position(t), axis=1).max())
        if err <= max_error_m:
            if n > limit:
                over = n * PIECE_BYTES - min(limit * PIECE_BYTES, TRAJECTORY_MEMORY_BYTES)
                raise PlanningError(
                    f"the trajectory needs {n} Poly4D pieces ({n * PIECE_BYTES} bytes) to stay within "
                    f"{max_error_m} m, {n - limit} pieces ({over} bytes) more than the allowed {limit} "
                    f"({TRAJECTORY_MEMORY_BYTES}-byte Crazyflie memory); loosen max_error_m or plan fewer waypoints"
                )
            return pieces, err
    raise PlanningError(
        f"the trajectory needs more than {4 * max(limit, MAX_PIECES)} Poly4D pieces to stay within {max_error_m} m "
        f"(over {4 * max(limit, MAX_PIECES) * PIECE_BYTES - TRAJECTORY_MEMORY_BYTES} bytes beyond the "
        f"{TRAJECTORY_MEMORY_BYTES}-byte memory)"
    )


def pack_poly4d(pieces: list[Poly4DPiece]) -> bytes:
    """Firmware bytes of the pieces (little-endian float32, x, y, z, yaw coefficients then duration).

    Raises :class:`PlanningError` if they do not fit the 4,096-byte trajectory memory, saying
    by how many bytes and pieces.
    """
    size = len(pieces) * PIECE_BYTES
    if size > TRAJECTORY_MEMORY_BYTES or len(pieces) > MAX_PIECES:
        raise PlanningError(
            f"{len(pieces)} Poly4D pieces take {size} bytes, {size - TRAJECTORY_MEMORY_BYTES} bytes "
            f"({len(pieces) - MAX_PIECES} pieces) more than the Crazyflie's {TRAJECTORY_MEMORY_BYTES}-byte "
            f"trajectory memory ({MAX_PIECES} pieces)"
        )
    out = bytearray()
    for p in pieces:
        out += struct.pack("<32ff", *p.coefficients().ravel().tolist(), float(np.float32(p.duration)))
    return bytes(out)
