"""Wind direction: rotate a scene so the wind enters at x = 0 along +x, and fields back.

The model grid is the world grid rotated about the vertical axis through its horizontal
centre ``c`` by the flow angle ``phi`` (counter-clockwise from the world x axis, seen from
above). Both grids have the same shape, spacing and origin; a point maps as

    p_world = c + R(phi) (p_model - c),        p_model = c + R(-phi) (p_world - c).

Vector components rotate the same way (``v_world = R(phi) v_model``); ``w`` and ``k`` do
not change. Corners of the model grid that fall outside the world domain hold no
buildings. See :mod:`windplan.conventions` for the meteorological ``wind_from_deg``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from windplan.checks import check_number
from windplan.geometry.errors import GeometryError
from windplan.geometry.scene import Scene


def flow_angle_deg(wind_from_deg: float) -> float:
    """Angle [deg] of the flow direction, counter-clockwise from world +x, for a wind from ``wind_from_deg``.

    Wind from 270 (west) flows along +x (0); from 180 (south) along +y (90).
    """
    value = check_number(wind_from_deg, "wind direction", unit="deg", error=GeometryError)
    return (270.0 - value) % 360.0


def _rotation(phi_deg: float) -> np.ndarray:
    phi = math.radians(phi_deg)
    return np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])


def horizontal_centre(scene: Scene) -> np.ndarray:
    """Centre ``c`` [m] of the domain in x and y, the pivot of every rotation."""
    return np.asarray(scene.origin[:2]) + np.asarray(scene.extent[:2]) / 2


def rotate_points(points: np.ndarray, scene: Scene, phi_deg: float) -> np.ndarray:
    """Rotate points ``(..., 3)`` [m] by ``phi_deg`` about the vertical axis through the scene's centre."""
    p = np.array(points, dtype=float, copy=True)
    c = horizontal_centre(scene)
    p[..., :2] = (p[..., :2] - c) @ _rotation(phi_deg).T + c
    return p


def _source_indices(scene: Scene, phi_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Fractional cell indices ``(fi, fj)``, each ``(nx, ny)``, of the cell centres rotated by ``phi_deg``.

    Sampling a grid there gives that grid as seen from a frame turned by ``-phi_deg``.
    """
    xs, ys = scene.axis_centres(0), scene.axis_centres(1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    turned = rotate_points(np.stack([X, Y, np.zeros_like(X)], axis=-1), scene, phi_deg)
    fi = (turned[..., 0] - scene.origin[0]) / scene.dx - 0.5
    fj = (turned[..., 1] - scene.origin[1]) / scene.dx - 0.5
    return fi, fj


def to_model_frame(scene: Scene, wind_from_deg: float) -> Scene:
    """The scene seen in the model frame for a wind from ``wind_from_deg`` (meteorological degrees).

    Occupancy is resampled by nearest cell centre (exact for multiples of 90 degrees on a
    square grid). Map data should prefer rotating polygons before rasterising
    (:func:`windplan.geometry.tiles.cut_tile` does so); this resampling serves every scene.
    """
    if scene.rotation_deg != 0.0:
        raise GeometryError(f"scene {scene.name!r} is already rotated by {scene.rotation_deg} deg; start from its world frame")
    phi = flow_angle_deg(wind_from_deg)
    if phi == 0.0:
        return scene
    inside, i, j = _nearest_sources(scene, phi)
    occ = np.zeros(scene.shape, dtype=bool)
    occ[inside] = scene.occupancy[i[inside], j[inside]]
    source = dict(scene.source, wind_from_deg=float(wind_from_deg))
    return scene.with_occupancy(occ, rotation_deg=phi, source=source)


def _nearest_sources(scene: Scene, phi_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # Rounding to the nearest centre keeps 90-degree turns exact.
    fi, fj = _source_indices(scene, phi_deg)
    i, j = np.rint(fi).astype(int), np.rint(fj).astype(int)
    inside = (i >= 0) & (i < scene.shape[0]) & (j >= 0) & (j < scene.shape[1])
    return inside, i, j


def model_cells_inside_world(world_scene: Scene, wind_from_deg: float) -> np.ndarray:
    """Boolean ``(nx, ny, nz)``: model-frame cells whose centre lies inside the world domain.

    The corners of a rotated model grid fall outside the world domain and hold no data.
    """
    phi = flow_angle_deg(wind_from_deg)
    nz = world_scene.shape[2]
    if phi == 0.0:
        return np.ones(world_scene.shape, dtype=bool)
    inside, _, _ = _nearest_sources(world_scene, phi)
    return np.repeat(inside[:, :, None], nz, axis=2)


def _turn_fields(fields: np.ndarray, scene: Scene, angle_deg: float, vector_channels: tuple[int, int],
                 variances: bool = False) -> np.ndarray:
    """Fields on ``scene``'s grid seen from a frame turned by ``-angle_deg``: trilinear resampling
    at the centres rotated by ``-angle_deg``, horizontal vectors rotated by ``+angle_deg`` (with
    ``variances``, the channels are variances of independent components, which mix with the
    squared rotation matrix)."""
    arr = np.asarray(fields, dtype=np.float32)
    if arr.ndim != 4 or arr.shape[1:] != scene.shape:
        raise GeometryError(f"fields must be (channels, {', '.join(map(str, scene.shape))}), got {arr.shape}")
    if angle_deg % 360.0 == 0.0:
        return arr.copy()
    fi, fj = _source_indices(scene, -angle_deg)
    nz = scene.shape[2]
    coords = np.stack(
        [np.repeat(fi[..., None], nz, axis=2), np.repeat(fj[..., None], nz, axis=2),
         np.broadcast_to(np.arange(nz, dtype=float), fi.shape + (nz,))]
    )
    # Cells outside the source grid take the nearest value there.
    out = np.stack([ndimage.map_coordinates(ch, coords, order=1, mode="nearest") for ch in arr])
    a, b = vector_channels
    rot = _rotation(angle_deg)
    if variances:
        rot = rot**2
    ua, ub = out[a].copy(), out[b].copy()
    out[a] = rot[0, 0] * ua + rot[0, 1] * ub
    out[b] = rot[1, 0] * ua + rot[1, 1] * ub
    return out.astype(np.float32)


def fields_to_world(fields: np.ndarray, model_scene: Scene, vector_channels: tuple[int, int] = (0, 1)) -> np.ndarray:
    """Resample model-frame fields onto the world grid and rotate their horizontal vectors.

    Parameters
    ----------
    fields
        ``(channels, nx, ny, nz)`` on the grid of ``model_scene``; channels
        ``vector_channels`` are the model-frame x and y velocity components [m/s]
        (by default u and v of :data:`windplan.conventions.FIELD_CHANNELS`).
    model_scene
        The scene the fields were computed on (its ``rotation_deg`` says how to undo it).

    Returns
    -------
    ``(channels, nx, ny, nz)`` on the world grid (same shape, spacing and origin), trilinear
    interpolation; world cells outside the model domain take the nearest model value.
    """
    return _turn_fields(fields, model_scene, model_scene.rotation_deg, vector_channels)


def variances_to_world(variances: np.ndarray, model_scene: Scene, vector_channels: tuple[int, int] = (0, 1)) -> np.ndarray:
    """:func:`fields_to_world` for variances ``(channels, nx, ny, nz)`` of u, v, ... [(m/s)^2, ...].

    The horizontal components' variances mix with the squared rotation matrix (their covariance,
    which the engines do not keep, is taken as 0).
    """
    return _turn_fields(variances, model_scene, model_scene.rotation_deg, vector_channels, variances=True)


def fields_to_model(fields: np.ndarray, world_scene: Scene, wind_from_deg: float,
                    vector_channels: tuple[int, int] = (0, 1)) -> np.ndarray:
    """The inverse of :func:`fields_to_world`: world-frame fields onto the model grid of ``wind_from_deg``.

    ``fields`` is ``(channels, nx, ny, nz)`` on ``world_scene``'s grid (world-frame u, v in
    ``vector_channels``); the result has u along the wind. Model cells outside the world
    domain take the nearest world value (see :func:`model_cells_inside_world`).
    """
    return _turn_fields(fields, world_scene, -flow_angle_deg(wind_from_deg), vector_channels)


def variances_to_model(variances: np.ndarray, world_scene: Scene, wind_from_deg: float,
                       vector_channels: tuple[int, int] = (0, 1)) -> np.ndarray:
    """:func:`fields_to_model` for variances ``(channels, nx, ny, nz)`` of u, v, ... [(m/s)^2, ...]: the inverse
    of :func:`variances_to_world` (covariances of the horizontal components taken as 0)."""
    return _turn_fields(variances, world_scene, -flow_angle_deg(wind_from_deg), vector_channels, variances=True)
