"""Conventions used by every stage of windplan, written down once.

Axes and indexing
    Every grid array is indexed ``(x, y, z)`` with ``z`` up; ``array[i, j, k]`` is the cell
    whose centre lies at ``origin + (i + 0.5, j + 0.5, k + 0.5) * dx``. Cell ``(i, j, k)``
    covers ``[origin + i*dx, origin + (i+1)*dx)`` on each axis. The ground is the plane
    ``z = origin[2]`` (the bottom face of layer ``k = 0``).

Stacked fields
    Multi-channel fields are stacked channel-first, ``(channels, nx, ny, nz)``, in the order
    of :data:`FIELD_CHANNELS` unless a docstring says otherwise.

Units (SI throughout)
    lengths and coordinates [m], velocities [m/s], turbulent kinetic energy [m^2/s^2],
    time [s], angles in degrees at the user-facing boundary and radians inside; gravity
    :data:`GRAVITY` points along ``-z``.

Frames
    *World frame*: for map data, x = east and y = north in a projected metric CRS (UTM);
    for wind-tunnel scenes, x runs downstream from the fan array, y across, z up.
    *Model frame*: the world grid rotated about the vertical axis through its horizontal
    centre so that the wind enters at ``x = 0`` and blows along ``+x``. A scene carries the
    angle ``rotation_deg`` from the world x axis to the model x axis (counter-clockwise,
    seen from above); 0 means the two frames coincide.

Wind direction
    ``wind_from_deg`` is the meteorological direction: the compass bearing the wind comes
    *from*, clockwise from north (+y). Wind from 270 (west) blows towards +x (east), so a
    map scene with ``wind_from_deg=270`` needs no rotation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

AXES: tuple[str, str, str] = ("x", "y", "z")

#: Flow channels in stacked order: velocity components in the frame of the grid, then TKE.
FIELD_CHANNELS: tuple[str, str, str, str] = ("u", "v", "w", "k")

UNITS: dict[str, str] = {
    "x": "m",
    "y": "m",
    "z": "m",
    "dx": "m",
    "sdf": "m",
    "u": "m/s",
    "v": "m/s",
    "w": "m/s",
    "k": "m^2/s^2",
    "t": "s",
}


#: Standard gravity [m/s^2], the one value every stage uses (vehicle hover, simulator, thrust).
GRAVITY: float = 9.81


def cell_centres(n: int, dx: float, origin: float = 0.0) -> np.ndarray:
    """Centres ``origin + (i + 0.5) dx`` [m] of the ``n`` cells along one axis: float64 ``(n,)``."""
    return float(origin) + (np.arange(int(n)) + 0.5) * float(dx)


def cell_centre(index: np.ndarray | Sequence[float], origin: np.ndarray | Sequence[float], dx: float) -> np.ndarray:
    """Centres [m] of the cells ``index`` ``(..., 3)`` (integer or fractional indices): ``origin + (index + 0.5) dx``."""
    return np.asarray(origin, dtype=float) + (np.asarray(index, dtype=float) + 0.5) * float(dx)


def cell_index(points: np.ndarray | Sequence[float], origin: np.ndarray | Sequence[float], dx: float,
               shape: Sequence[int]) -> np.ndarray:
    """Index ``(i, j, k)`` of the cell containing each point, clipped into the grid.

    Parameters
    ----------
    points
        ``(..., 3)`` [m], world coordinates on the grid's axes.
    origin
        ``(3,)`` [m], the grid's lower corner.
    dx
        Cell size [m].
    shape
        ``(nx, ny, nz)``.

    Returns
    -------
    int64 ``(..., 3)``: ``floor((p - origin) / dx)`` clipped to ``[0, n - 1]``, so a point on an
    upper face belongs to the last cell (callers that must refuse points outside check first).
    """
    idx = np.floor((np.asarray(points, dtype=float) - np.asarray(origin, dtype=float)) / dx).astype(np.int64)
    return np.clip(idx, 0, np.asarray(shape, dtype=np.int64) - 1)
