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

from dataclasses import dataclass

import numpy as np

from windplan.geometry.rotation import fields_to_model, model_cells_inside_world, to_model_frame, variances_to_model
from windplan.geometry.scene import Scene

__all__ = ["ModelFrameSample", "model_frame", "model_frame_sample"]


@dataclass(frozen=True)
class ModelFrameSample:
    """One sample as the surrogate sees it, unpadded, in physical units and the model frame.

    ``sdf`` ``(nx, ny, nz)`` [m]; ``fields`` ``(4, nx, ny, nz)`` u, v, w [m/s], k [m^2/s^2], 0 in
    solids; ``fluid`` ``(nx, ny, nz)`` bool; ``stderr`` ``(4, nx, ny, nz)`` the standard errors of
    ``fields`` [their units], 0 in solids, or None (a schema-v1 sample, or not asked for).
    """

    sdf: np.ndarray
    fields: np.ndarray
    fluid: np.ndarray
    stderr: np.ndarray | None = None

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.sdf, self.fields, self.fluid, self.stderr) if a is not None)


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
    s = model_frame(occupancy, sdf, fields, dx, origin, wind_from_deg)
    return s.sdf, s.fields, s.fluid


def model_frame(occupancy: np.ndarray, sdf: np.ndarray, fields: np.ndarray, dx: float,
                origin: tuple[float, float, float], wind_from_deg: float,
                stderr: np.ndarray | None = None) -> ModelFrameSample:
    """:func:`model_frame_sample` as a :class:`ModelFrameSample`, with the standard errors ``stderr``
    ``(4, nx, ny, nz)`` (world frame) turned into the model frame too: their variances are resampled
    (:func:`~windplan.geometry.rotation.variances_to_model`: u and v mix with the squared rotation, their
    covariance taken as 0) and the square root taken."""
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
    model_se = None
    if stderr is not None:
        var = variances_to_model(np.square(np.asarray(stderr, dtype=np.float32)), world, wind_from_deg)
        model_se = np.sqrt(np.maximum(var, 0.0)).astype(np.float32)
        model_se[:, solid] = 0.0
    return ModelFrameSample(model_sdf, model_fields, fluid, model_se)
