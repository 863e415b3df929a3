"""Poly4D pieces as the CSV that Crazyswarm2's ``crazyflie_py.uav_trajectory.Trajectory.loadcsv`` reads.

The file is one header line, ``Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7``,
then one row per piece: its duration [s] and the eight coefficients of x, y, z [m] and yaw [rad]
in ascending powers of the piece's local time, which is the firmware's Poly4D layout (loadcsv
reads it with ``np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(33))``).

Frames: Crazyswarm2 flies in its motion-capture frame, so with ``world = mocap + frame_offset``
(as for :class:`~windplan.flight.cflib.CflibBackend`) the pieces are written shifted by
``-frame_offset``. Start them with ``startTrajectory(..., relative=False)``: crazyflie_py's
default, ``relative=True``, would move the trajectory to wherever the Crazyflie hovers.

One piece: ``np.loadtxt`` reads a one-row file as a 1-D array, on which loadcsv fails, so a
one-piece trajectory is written as its two halves (the same polynomial re-expanded about its
midpoint; identical up to float rounding).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from windplan.flight.cflib.sequence import to_mocap_frame
from windplan.flight.errors import FlightError
from windplan.planning import Plan
from windplan.planning.crazyflie import Poly4DPiece

CSV_COLUMNS: tuple[str, ...] = ("Duration",) + tuple(f"{a}^{k}" for a in ("x", "y", "z", "yaw") for k in range(8))


def split_piece(piece: Poly4DPiece, at: float) -> tuple[Poly4DPiece, Poly4DPiece]:
    """The piece cut at local time ``at`` [s]: the second half re-expanded about ``at`` (float64, then float32)."""
    if not 0.0 < at < piece.duration:
        raise FlightError(f"cannot split a {piece.duration} s piece at {at} s")
    shift = np.array([[math.comb(k, j) * at ** (k - j) if k >= j else 0.0 for k in range(8)] for j in range(8)])
    second = {a: (shift @ np.asarray(getattr(piece, a), np.float64)).astype(np.float32) for a in ("x", "y", "z", "yaw")}
    return (replace(piece, duration=float(at)), Poly4DPiece(duration=float(piece.duration - at), **second))


def save_crazyswarm_csv(source: Plan | Sequence[Poly4DPiece], path: str | os.PathLike[str], *,
                        frame_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> list[Poly4DPiece]:
    """Write the plan's (or the world-frame pieces') trajectory for Crazyswarm2; returns the pieces written.

    Parameters
    ----------
    source
        A plan with Poly4D pieces, or the pieces, in the world frame.
    path
        The CSV file.
    frame_offset
        ``(3,)`` [m], ``world = mocap + frame_offset``; the file is in the mocap frame.
    """
    pieces = list(source.poly4d if isinstance(source, Plan) else source)
    if not pieces:
        raise FlightError("no Poly4D pieces to write; re-plan with poly4d_error_m set")
    pieces = to_mocap_frame(pieces, frame_offset)
    if len(pieces) == 1:
        pieces = list(split_piece(pieces[0], pieces[0].duration / 2))
    rows = [",".join(CSV_COLUMNS)]
    for p in pieces:
        values = [float(np.float32(p.duration))] + [float(v) for v in p.coefficients().ravel()]
        rows.append(",".join(repr(v) for v in values))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(rows) + "\n")
    return pieces


def load_crazyswarm_csv(path: str | os.PathLike[str]) -> list[Poly4DPiece]:
    """Read a Crazyswarm2 trajectory CSV (the columns of :data:`CSV_COLUMNS`) back as pieces, as written."""
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(name, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise FlightError(f"{name!r} is not a readable trajectory CSV: {exc}") from None
    if tuple(h.strip() for h in header) != CSV_COLUMNS or data.shape[1] != len(CSV_COLUMNS):
        raise FlightError(f"{name!r} does not have the {len(CSV_COLUMNS)} columns {','.join(CSV_COLUMNS[:3])},...")
    return [Poly4DPiece(duration=float(r[0]), **{a: r[1 + 8 * i:9 + 8 * i].astype(np.float32)
                                                 for i, a in enumerate(("x", "y", "z", "yaw"))}) for r in data]
