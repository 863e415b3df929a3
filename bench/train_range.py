"""The training grid and signed-distance range of a surrogate, rebuilt from its campaign's geometry alone.

    python bench/train_range.py --experiment city --checkpoint data/models/surrogate_city.pt          # print
    python bench/train_range.py --experiment city --checkpoint data/models/surrogate_city.pt --write  # and store

Training records its grid and the range of its inputs in the statistics of every checkpoint
(``NormStats.grid``, ``sdf_max`` per height level, ``sdf_min``), and inference keeps to them (a window of
the training size over larger grids, the signed distance clipped to the range). Checkpoints trained before
that lack them. Their range needs no CFD data: the campaign (``--campaign``, ``conf/campaign/``) says
which geometries and wind directions its samples have (:func:`windplan.cfd.campaign.plan_samples` draws
them from seeds), the experiment (``conf/experiment/``) how they were split
(:func:`windplan.data.splits.split_by_geometry`, the same seed and held-out families and tiles); the
training split's model-frame signed distances are computed here exactly as the data module computes
them. ``--write`` stores the result in the checkpoint's statistics (weights untouched) and checks that
the file still loads and predicts as before on an in-range input. The range is the signed distance's
quantile per height level that training records (``--quantile``, default
:data:`windplan.data.stats.SDF_QUANTILE`) and its minimum.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from windplan.checks import ArgumentParser, argument


def sdf_range(samples: list[Any], scenes: dict[str, Any], quantile: float) -> tuple[list[int], list[float], float]:
    """The largest model-frame grid, the signed distance's ``quantile`` per height level and its smallest value
    over ``samples`` (each scene turned into its sample's wind, as :func:`windplan.data.frames.model_frame`
    does; the range as :func:`windplan.data.stats.compute_stats` records it)."""
    from windplan.data.stats import SdfRange
    from windplan.geometry.rotation import to_model_frame

    acc = SdfRange(quantile)
    grid = np.zeros(3, dtype=int)
    for s in samples:
        sdf = to_model_frame(scenes[s.geometry_id], s.wind_from_deg).sdf()
        grid = np.maximum(grid, sdf.shape)
        acc.add(sdf)
    return [int(n) for n in grid], acc.levels(), acc.minimum


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--campaign", default="dataset", help="conf/campaign/<name>.yaml (default dataset: dataset-v2)")
    parser.add_argument("--experiment", required=True, help="conf/experiment/<name>.yaml the checkpoint trained with")
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--write", action="store_true", help="store the range in the checkpoint's statistics")
    parser.add_argument("--quantile", type=argument(minimum=0, maximum=1, strict=True), default=None,
                        help="quantile per height level (default windplan.data.stats.SDF_QUANTILE, as training uses)")
    args = parser.parse_args()
    from windplan.data.transforms import padded_shape
    from windplan.model import load_surrogate

    if not args.checkpoint.is_file():
        sys.exit(f"error: no checkpoint at {args.checkpoint}")
    surrogate = load_surrogate(args.checkpoint)
    from windplan.tasks.training_split import run as training_split

    samples, scenes, train = training_split(args.campaign, args.experiment)
    if not samples:
        sys.exit(f"error: campaign {args.campaign} has no training samples at {train.data.dx} m for "
                 f"experiment={args.experiment}")
    if not math.isclose(float(train.data.dx), surrogate.dx, rel_tol=1e-9):
        sys.exit(f"error: experiment={args.experiment} trains at {train.data.dx} m, {args.checkpoint} at {surrogate.dx} m")
    from windplan.data.stats import SDF_QUANTILE

    quantile = SDF_QUANTILE if args.quantile is None else args.quantile
    grid, top, bottom = sdf_range(samples, scenes, quantile)
    grid = list(padded_shape(grid, surrogate.net.multiple, train.data.grid))
    print(f"{len(samples)} training samples of campaign={args.campaign} in experiment={args.experiment}: "
          f"grid {'x'.join(map(str, grid))}, smallest signed distance {bottom:.1f} m")
    print(f"signed distance quantile {quantile:g} per height level [m]: " + ", ".join(f"{v:.0f}" for v in top))
    if surrogate.stats.n_samples and surrogate.stats.height_scale != grid[2] * surrogate.dx:
        sys.exit(f"error: the checkpoint's height scale {surrogate.stats.height_scale} m is not the grid's "
                 f"{grid[2] * surrogate.dx} m: another campaign or experiment?")
    if not args.write:
        return
    import dataclasses

    import torch

    from windplan.model.inference import Surrogate

    stats = dataclasses.replace(surrogate.stats, grid=grid, sdf_max=top, sdf_min=bottom, sdf_quantile=quantile)
    annotated = Surrogate(surrogate.net, stats, surrogate.dx, surrogate.channels)
    probe = np.clip(np.random.default_rng(0).uniform(bottom, min(top), tuple(grid)), bottom, None).astype(np.float32)
    before = surrogate.predict_model_frame(probe, 3.0)
    annotated.save(args.checkpoint)
    after = load_surrogate(args.checkpoint)
    if after.stats != stats or not np.allclose(after.predict_model_frame(probe, 3.0), before, atol=1e-5):
        sys.exit(f"error: {args.checkpoint} does not read back as written")
    print(f"wrote the range into {args.checkpoint} ({args.checkpoint.stat().st_size / 1e6:.1f} MB; weights, "
          f"network and statistics otherwise unchanged; torch {torch.__version__})")


if __name__ == "__main__":
    main()
