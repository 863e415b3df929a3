"""Does weighting the loss by the targets' sampling errors help? A controlled measurement where the truth is known.

    python bench/noise_loss.py                       # 3 seeds, noise 0.3, 300 steps per run, every loss
    python bench/noise_loss.py --noise 0.5 --steps 600 --seeds 0 1 2 3

The synthetic stand-in flow (:mod:`windplan.data.synthetic`) is written twice with the same seed: exact, and
as a time average of finite length (``--noise``: the standard error of u, v, w is ``noise * sqrt(2k/3)``, of
k ``2 * noise * k``, the written fields one draw of it, as schema-v2 shards carry them; every
``--unconverged-every``-th sample has 4 times the errors and is flagged ``converged = 0``). Networks of the same size, seed and
schedule train on the noisy shards with each loss (``--losses``: ``mse``, ``inverse_variance`` at a few
``noise_tau``), and are judged on the held-out samples twice: against the noisy targets (what evaluation
on real data sees, with the noise floor beside it) and against the exact fields (the mean flow the CFD
estimates, which only this synthetic set knows). Every loss runs in this one process on the same data, so
the comparison is a ratio; the CPU's load changes only the time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch

from windplan.checks import ArgumentParser, argument

LOSSES = {"mse": {}, "mse+mask": {"unconverged_k": "mask"},
          "iv-0.1": {"noise": "inverse_variance", "noise_tau": 0.1},
          "iv-0.3": {"noise": "inverse_variance", "noise_tau": 0.3},
          "iv-1.0": {"noise": "inverse_variance", "noise_tau": 1.0},
          "iv-0.3+mask": {"noise": "inverse_variance", "noise_tau": 0.3, "unconverged_k": "mask"}}


def judge(module: Any, dm: Any, clean: Any, split: str) -> dict[str, np.ndarray]:
    """Per-sample overall and per-channel nl2 of ``module`` on ``split``: against the noisy targets, against the
    exact fields, and the noise floor (``||se|| / ||target||``)."""
    from windplan.data.dataset import read_model_frame_sample
    from windplan.model.metrics import normalised_l2

    exact = {r.sample_id: r for r in clean.refs}
    out: dict[str, list[list[float]]] = {"noisy": [], "exact": [], "floor": []}
    module.eval()
    for ref in dm.split[split]:
        s = read_model_frame_sample(ref, stderr=True)
        c = read_model_frame_sample(exact[ref.sample_id])
        grid = dm.grid
        from windplan.data.transforms import fit_grid, unfit_grid

        sdf = torch.from_numpy(fit_grid(s.sdf[None], grid, float(s.sdf.max())))[None]
        speed = torch.tensor([ref.speed])
        with torch.no_grad():
            pred = unfit_grid(module.denormalise(module(sdf, speed), speed)[0].numpy(), s.sdf.shape) * s.fluid
        fluid = torch.from_numpy(s.fluid.astype(np.float32))[None, None]
        for key, target, p in (("noisy", s.fields, pred), ("exact", c.fields, pred),
                               ("floor", s.fields, s.fields + s.stderr * s.fluid)):
            t = torch.from_numpy(target)[None]
            q = torch.from_numpy(np.asarray(p, dtype=np.float32))[None]
            out[key].append([float(normalised_l2(q, t, fluid, ch)[0][0]) for ch in (None, [0], [1], [2], [3])])
    return {k: np.array(v) for k, v in out.items()}


def train_one(noisy: Path, options: dict[str, Any], steps: int, seed: int, out: Path) -> Any:
    from windplan.data.datamodule import ShardDataModule
    from windplan.model.module import SurrogateModule

    L.seed_everything(seed, workers=True)
    dm = ShardDataModule(noisy, multiple=4, val=0.2, test=0.0, seed=0, batch_size=4, stderr=True, augment=True,
                         k_transform="sqrt")
    dm.setup("fit")
    module = SurrogateModule(dm.stats.as_dict(), dm.dx, width=8, depth=3, emb_dim=16, lr=2e-3, channels_last=True,
                             **options)
    trainer = L.Trainer(accelerator="cpu", max_steps=steps, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0,
                        limit_val_batches=0, default_root_dir=out)
    trainer.fit(module, datamodule=dm)
    return module, dm


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--noise", type=argument(minimum=0), default=0.3, help="sampling-error level of the targets (default 0.3)")
    parser.add_argument("--unconverged-every", type=argument(minimum=1, integer=True), default=4, help="every n-th sample 4x noisier (default 4)")
    parser.add_argument("--steps", type=argument(minimum=1, integer=True), default=300, help="training steps per run (default 300)")
    parser.add_argument("--seeds", type=argument(minimum=0, integer=True), nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    parser.add_argument("--geometries", type=argument(minimum=1, integer=True), default=24, help="synthetic geometries, 2 speeds each (default 24)")
    parser.add_argument("--losses", nargs="+", default=list(LOSSES), choices=list(LOSSES))
    parser.add_argument("--threads", type=argument(minimum=1, integer=True), default=1)
    args = parser.parse_args()
    from windplan.data.datamodule import ShardDataModule
    from windplan.data.synthetic import write_synthetic_dataset

    torch.set_num_threads(args.threads)
    print(f"load average before: {os.getloadavg()[0]:.2f}; noise {args.noise}, {args.steps} steps, seeds {args.seeds}")
    results: dict[str, list[dict[str, np.ndarray]]] = {name: [] for name in args.losses}
    with tempfile.TemporaryDirectory(prefix="bench-noise-") as tmp:
        root = Path(tmp)
        spec = {"n_geometries": args.geometries, "speeds": (2.0, 5.0), "grid": (32, 24, 16), "dx": 4.0,
                "wind_from_deg": (270.0,), "seed": 7}
        write_synthetic_dataset(root / "clean", **spec)
        write_synthetic_dataset(root / "noisy", noise=args.noise, unconverged_every=args.unconverged_every, **spec)
        clean = ShardDataModule(root / "clean", multiple=4, val=0.2, test=0.0, seed=0)
        clean.prepare_split()
        for seed in args.seeds:
            for name in args.losses:
                t0 = time.perf_counter()
                module, dm = train_one(root / "noisy", LOSSES[name], args.steps, seed, root / "runs")
                results[name].append(judge(module, dm, clean, "val"))
                r = results[name][-1]
                print(f"  seed {seed} {name:7s}: val nl2 vs noisy targets {100 * r['noisy'][:, 0].mean():.2f} %, vs the "
                      f"exact flow {100 * r['exact'][:, 0].mean():.2f} % ({time.perf_counter() - t0:.0f} s)", flush=True)
    floor = results[args.losses[0]][0]["floor"]
    print(f"\n{len(floor)} validation samples; noise floor (a perfect model against the noisy targets): overall "
          f"{100 * floor[:, 0].mean():.1f} %, u {100 * floor[:, 1].mean():.1f} %, v {100 * floor[:, 2].mean():.1f} %, "
          f"w {100 * floor[:, 3].mean():.1f} %, k {100 * floor[:, 4].mean():.1f} %")
    print("| loss | vs noisy targets: overall | vs the exact flow: overall | u | v | w | k | x mse (exact, overall) |")
    print("|---|---|---|---|---|---|---|---|")
    base = statistics.mean(float(r["exact"][:, 0].mean()) for r in results[args.losses[0]])
    for name, runs in results.items():
        noisy = np.mean([r["noisy"][:, 0].mean() for r in runs])
        exact = np.array([r["exact"].mean(axis=0) for r in runs])  # seeds x 5
        spread = exact[:, 0].std()
        print(f"| {name} | {100 * noisy:.2f} % | {100 * exact[:, 0].mean():.2f} % (seed spread {100 * spread:.2f}) | "
              + " | ".join(f"{100 * exact[:, c].mean():.1f} %" for c in range(1, 5))
              + f" | {exact[:, 0].mean() / base:.3f} |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
