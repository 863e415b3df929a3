"""World-frame CFD samples to the surrogate's model frame (the wind enters at ``x = 0`` along ``+x``).

Shards store fields in the world frame of their scene (see :mod:`windplan.cfd.shards`);
the surrogate learns and predicts in the model frame. This module is the inverse of
:func:`windplan.geometry.rotation.fields_to_world`: it samples world fields at the
rotated model cell centres and rotates the horizontal velocity by ``-phi``. Both go
through :func:`windplan.geometry.rotation.to_model_frame` for the occupancy, and the
model-frame signed distance is recomputed from it, exactly as
:meth:`windplan.model.inference.Surrogate.predict` does at inference: training inputs and
inference inputs come from one code path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from windplan.geometry.rotation import flow_angle_deg, rotate_points, to_model_frame
from windplan.geometry.scene import Scene


def _model_cell_sources(world_scene: Scene, phi_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Fractional world indices ``(fi, fj)``, each ``(nx, ny)``, of the model grid's cell centres."""
    xs, ys = world_scene.axis_centres(0), world_scene.axis_centres(1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    plane = np.stack([X, Y, np.zeros_like(X)], axis=-1)
    world = rotate_points(plane, world_scene, phi_deg)
    fi = (world[..., 0] - world_scene.origin[0]) / world_scene.dx - 0.5
    fj = (world[..., 1] - world_scene.origin[1]) / world_scene.dx - 0.5
    return fi, fj


def inside_world(world_scene: Scene, wind_from_deg: float) -> np.ndarray:
    """Boolean ``(nx, ny, nz)``: model cells whose centre lies inside the world domain.

    The corners of a rotated model grid fall outside the world domain; they hold no
    simulated flow and are masked out of the loss.
    """
    phi = flow_angle_deg(wind_from_deg)
    nx, ny, nz = world_scene.shape
    if phi == 0.0:
        return np.ones((nx, ny, nz), dtype=bool)
    fi, fj = _model_cell_sources(world_scene, phi)
    i, j = np.rint(fi).astype(int), np.rint(fj).astype(int)
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    return np.repeat(inside[:, :, None], nz, axis=2)


def fields_to_model(fields: np.ndarray, world_scene: Scene, wind_from_deg: float) -> np.ndarray:
    """Resample world-frame fields onto the model grid of ``wind_from_deg`` and rotate u, v into it.

    Parameters
    ----------
    fields
        ``(4, nx, ny, nz)`` u, v, w [m/s, world frame] and k [m^2/s^2] on ``world_scene``'s grid.
    world_scene
        The world-frame scene of the sample (``rotation_deg`` 0).
    wind_from_deg
        Meteorological wind direction [deg].

    Returns
    -------
    ``(4, nx, ny, nz)`` float32 in the model frame (u along the wind). Trilinear
    interpolation; exact for multiples of 90 degrees on a square grid. Model cells outside
    the world domain take the nearest world value (see :func:`inside_world`).
    """
    arr = np.asarray(fields, dtype=np.float32)
    phi = flow_angle_deg(wind_from_deg)
    if phi == 0.0:
        return arr.copy()
    fi, fj = _model_cell_sources(world_scene, phi)
    nz = world_scene.shape[2]
    coords = np.stack([np.repeat(fi[..., None], nz, axis=2), np.repeat(fj[..., None], nz, axis=2),
                       np.broadcast_to(np.arange(nz, dtype=float), fi.shape + (nz,))])
    out = np.stack([ndimage.map_coordinates(ch, coords, order=1, mode="nearest") for ch in arr])
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    u, v = out[0].copy(), out[1].copy()
    # v_model = R(-phi) v_world
    out[0] = c * u + s * v
    out[1] = -s * u + c * v
    return out.astype(np.float32)


def model_frame_sample(
    occupancy: np.ndarray,
    sdf: np.ndarray,
    fields: np.ndarray,
    dx: float,
    origin: tuple[float, float, float],
    wind_from_deg: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A world-frame sample as the surrogate sees it: ``(sdf, fields, fluid)`` in the model frame.

    Parameters
    ----------
    occupancy, sdf
        ``(nx, ny, nz)`` world-frame building occupancy (bool) and signed distance [m].
    fields
        ``(4, nx, ny, nz)`` world-frame u, v, w [m/s] and k [m^2/s^2].
    dx, origin
        Grid spacing [m] and the world coordinates of the grid's lower corner [m].
    wind_from_deg
        Meteorological wind direction of the sample [deg].

    Returns
    -------
    sdf
        ``(nx, ny, nz)`` float32 model-frame signed distance [m] (ground excluded); the
        stored one when no rotation is needed, else recomputed from the rotated occupancy.
    fields
        ``(4, nx, ny, nz)`` float32 model-frame fields, 0 in solid cells.
    fluid
        ``(nx, ny, nz)`` bool: fluid cells inside the world domain (where the loss counts).
    """
    world = Scene(np.asarray(occupancy, dtype=bool), dx=dx, origin=origin)
    model = to_model_frame(world, wind_from_deg)
    if model is world:
        model_sdf = np.asarray(sdf, dtype=np.float32)
    else:
        model_sdf = model.sdf()
    model_fields = fields_to_model(fields, world, wind_from_deg)
    solid = model.occupancy
    model_fields[:, solid] = 0.0
    fluid = ~solid & inside_world(world, wind_from_deg)
    return model_sdf, model_fields, fluid
