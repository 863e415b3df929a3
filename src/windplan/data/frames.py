"""World-frame CFD samples to the surrogate's model frame (the wind enters at ``x = 0`` along ``+x``).

Shards store fields in the world frame of their scene (see :mod:`windplan.cfd.shards`);
the surrogate learns and predicts in the model frame. Fields go through
:func:`windplan.geometry.rotation.fields_to_model` (the inverse of ``fields_to_world``),
the occupancy through :func:`windplan.geometry.rotation.to_model_frame`, and the
model-frame signed distance is recomputed from it, exactly as
:meth:`windplan.model.inference.Surrogate.predict` does at inference: training inputs and
inference inputs come from one code path.
"""

from __future__ import annotations

import numpy as np

from windplan.geometry.rotation import fields_to_model, model_cells_inside_world, to_model_frame
from windplan.geometry.scene import Scene

__all__ = ["model_frame_sample"]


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
    fluid = ~solid & model_cells_inside_world(world, wind_from_deg)
    return model_sdf, model_fields, fluid
