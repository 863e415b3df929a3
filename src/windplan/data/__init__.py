"""Data stage: CFD shards to geometry-split, normalised, model-frame batches for the surrogate.

Imports only :mod:`windplan.conventions`, :mod:`windplan.geometry` and
:mod:`windplan.cfd.shards`; arrays follow the axis order and units of the conventions.
"""

from windplan.data.errors import DataError
from windplan.data.splits import split_by_geometry
from windplan.data.stats import NormStats, compute_stats
from windplan.data.transforms import fit_grid, mirror_y, padded_shape, unfit_grid

__all__ = ["DataError", "NormStats", "compute_stats", "fit_grid", "mirror_y", "padded_shape",
           "split_by_geometry", "unfit_grid"]
