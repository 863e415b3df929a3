"""Reading the one flow sample a planning or flight task uses, checked against what uses it (:func:`read_flow`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def inflow_length(sample: Any) -> np.ndarray | None:
    """The inlet turbulence's length ``L_u^x`` [m] per cell height of a flow sample (its ``inflow`` record,
    shard schema v2), the gusts' length scale in open air; None for a laminar inlet or a version-1 sample."""
    from windplan.cfd.inflow import Inflow
    from windplan.conventions import cell_centres

    record = sample.attrs.get("inflow")
    if not record:
        return None
    inflow = Inflow.from_summary(json.loads(record) if isinstance(record, str) else record)
    return inflow.turbulence_length(cell_centres(sample.occupancy.shape[2], float(sample.attrs["dx"])))


def read_flow(path: Path, *, against: str, grid: Sequence[int], dx: float, speed: float | None,
              wind_from_deg: float | None, origin: Sequence[float] | None = None,
              occupancy: np.ndarray | None = None) -> Any:
    """The one sample of the flow shard ``path`` (a :class:`~windplan.cfd.shards.Sample`), checked against
    what uses it (``against``, e.g. "the scene"): its grid and spacing, and when given its origin, its
    buildings and its wind case (speed [m/s], direction [deg]). A mismatch or an unreadable shard
    raises ValueError naming both sides.
    """
    from windplan.cfd.shards import ShardError, iter_samples

    try:
        (sample,) = list(iter_samples(path))[:1]
    except (ShardError, ValueError, OSError) as exc:
        raise ValueError(f"cannot read the CFD flow {path}: {exc}") from exc
    a = sample.attrs
    if (tuple(a["grid"]) != tuple(grid) or not np.isclose(a["dx"], dx)
            or (origin is not None and not np.allclose(a["origin"], origin))):
        where = f" from {list(a['origin'])}" if origin is not None else ""
        mine = f" from {list(origin)}" if origin is not None else ""
        raise ValueError(f"the CFD flow {path} is on a {tuple(a['grid'])} grid at dx={a['dx']} m{where}, "
                         f"{against} on {tuple(grid)} at dx={dx} m{mine}")
    if occupancy is not None and not np.array_equal(sample.occupancy, occupancy):
        raise ValueError(f"the CFD flow {path} was computed for other buildings than {against}")
    if speed is not None and not (np.isclose(a["speed"], speed, atol=1e-6) and np.isclose(
            a["wind_from_deg"] % 360, float(wind_from_deg) % 360, atol=1e-6)):
        raise ValueError(f"the CFD flow {path} is for {a['speed']} m/s from {a['wind_from_deg']} deg, "
                         f"{against} for {speed} m/s from {wind_from_deg} deg")
    return sample
