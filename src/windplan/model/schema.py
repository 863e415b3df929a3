"""What every surrogate checkpoint carries, and the input normalisation shared by training and inference.

Kept free of Lightning so that a planner loading a surrogate imports only torch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from windplan.data.stats import NormStats

#: Key of the plain-data description in every checkpoint: ``format``, ``windplan_version``,
#: ``net`` (FilmUNet keyword arguments), ``stats`` (NormStats.as_dict), ``dx`` [m], ``channels``.
CHECKPOINT_KEY = "windplan_surrogate"
#: Format 1: outputs are normalised targets scaled by the incident speed
#: (:func:`windplan.data.stats.speed_scale_factors`); a change of that meaning bumps the format.
CHECKPOINT_FORMAT = 1


def describe_checkpoint(net: Mapping[str, Any], stats: NormStats, dx: float, channels: Sequence[str]) -> dict[str, Any]:
    """The plain-data description under :data:`CHECKPOINT_KEY` (no classes: safe under ``weights_only=True``):
    the network's keyword arguments, the normalisation statistics, the grid spacing [m] and the channels."""
    from windplan import __version__

    return {"format": CHECKPOINT_FORMAT, "windplan_version": __version__, "net": dict(net), "stats": stats.as_dict(),
            "dx": float(dx), "channels": [str(c) for c in channels]}


def sdf_limits(stats: NormStats, nz: int) -> tuple[np.ndarray | None, float | None]:
    """The training range of the signed distance on ``nz`` height levels: the largest value per level
    ``(nz,)`` [m] (levels above the training grid take its top level's) and the smallest [m]; None where
    the statistics do not record them (older checkpoints)."""
    top = None
    if stats.sdf_max is not None:
        levels = np.asarray(stats.sdf_max, dtype=np.float32)
        top = levels[np.minimum(np.arange(nz), len(levels) - 1)]
    return top, stats.sdf_min


def normalise_inputs(sdf: torch.Tensor, dx: float, stats: NormStats) -> torch.Tensor:
    """Network input ``(B, 2, X, Y, Z)`` from a signed distance ``(B, 1, X, Y, Z)`` [m]:
    ``sdf / sdf_scale`` and the cell-centre height ``z / height_scale``.

    The height channel is there because the signed distance excludes the ground (as the
    paper's input does) while the inflow's log-law profile depends on height above it.
    The signed distance is first clipped to its training range (:func:`sdf_limits`): a
    larger distance than any seen at that height (open terrain around a city tile) would be
    an input the network never learned from.
    """
    nz = sdf.shape[-1]
    top, bottom = sdf_limits(stats, nz)
    if top is not None:
        sdf = torch.minimum(sdf, torch.as_tensor(top, dtype=sdf.dtype, device=sdf.device))
    if bottom is not None:
        sdf = sdf.clamp_min(float(bottom))
    z = (torch.arange(nz, device=sdf.device, dtype=sdf.dtype) + 0.5) * (dx / stats.height_scale)
    return torch.cat([sdf / stats.sdf_scale, z.expand_as(sdf)], dim=1)
