"""Path regret of surrogate-informed plans on held-out geometry, judged on the CFD field.

    python bench/regret.py [--checkpoint data/models/surrogate_cpu_small.pt]
                           [--data datasets/dataset-v1] [--dx 0.125] [--pairs 24]

For every held-out (test-split) sample of the dataset, with the split the surrogate was
trained with, random start / goal pairs are drawn in free air inside the tunnel corridor.
Each pair is planned exactly (the planner's search, with its clearance) on the surrogate's
challenge field and on the flow-naive one; both paths are then costed on the CFD challenge
field and compared with the exact CFD optimum:

    regret = C_cfd(path) / C_cfd(CFD-optimal path) - 1.

The naive plans are the baseline measured in the same run. Goal: median surrogate
regret <= 5 %. Samples at (near) still air are left out: every field is calm there.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from windplan.cfd.shards import iter_samples
from windplan.challenge import ChallengeWeights, flight_challenge
from windplan.data.datamodule import ShardDataModule
from windplan.geometry import Box, Scene
from windplan.model import load_surrogate
from windplan.planning import ClearanceChecker, find_path, path_cost

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR = Box((0.5, 0.5, 0.3), (3.5, 2.5, 2.0))  # the tunnel's flight box, scenario 1's less the top
CLEARANCE = 0.1
SIGMA = 0.15


def draw_pairs(checker: ClearanceChecker, rng: np.random.Generator, n: int, min_distance: float = 1.5):
    """``n`` start/goal pairs [m] in safe air inside the corridor, at least ``min_distance`` apart."""
    lo, hi = np.asarray(CORRIDOR.lo), np.asarray(CORRIDOR.hi)
    pairs = []
    while len(pairs) < n:
        p = rng.uniform(lo, hi, size=(2, 3))
        if np.linalg.norm(p[0] - p[1]) >= min_distance and checker.safe(p, margin=0.1).all():
            pairs.append((tuple(p[0]), tuple(p[1])))
    return pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", default=ROOT / "data" / "models" / "surrogate_cpu_small.pt", type=Path)
    parser.add_argument("--data", default=ROOT / "datasets" / "dataset-v1", type=Path)
    parser.add_argument("--dx", default=0.125, type=float)
    parser.add_argument("--pairs", default=24, type=int, help="start/goal pairs in all (>= 20)")
    parser.add_argument("--min-speed", default=1.0, type=float, help="leave out samples slower than this [m/s]")
    parser.add_argument("--seed", default=0, type=int)
    args = parser.parse_args()

    surrogate = load_surrogate(args.checkpoint, dx=args.dx)
    # The split of the shipped experiment (conf/experiment/shipped.yaml): val 0.1, test 0.1, seed 0.
    dm = ShardDataModule(args.data, dx=args.dx, val=0.1, test=0.1, seed=0, augment=False)
    dm.prepare_split()
    held_out = [r for r in dm.split["test"] if r.speed >= args.min_speed]
    if not held_out:
        raise SystemExit(f"no held-out sample of at least {args.min_speed} m/s in {args.data}")
    per_sample = max(1, -(-args.pairs // len(held_out)))
    informed, naive = ChallengeWeights.informed(sigma_m=SIGMA), ChallengeWeights.naive(sigma_m=SIGMA)
    rng = np.random.default_rng(args.seed)
    rows, t0 = [], time.perf_counter()
    for ref in held_out:
        (sample,) = [s for s in iter_samples(ref.shard) if s.sample_id == ref.sample_id]
        scene = Scene(sample.occupancy, ref.dx, ref.origin, name=ref.geometry_id)
        checker = ClearanceChecker(scene.occupancy, scene.dx, scene.origin, CLEARANCE)
        predicted = surrogate.predict(scene, ref.speed, ref.wind_from_deg)
        fields = {"cfd": sample.fields, "surrogate": predicted, "naive": np.zeros_like(sample.fields)}
        costs = {name: flight_challenge(f[:3], f[3], scene.occupancy, scene.dx, naive if name == "naive" else informed)
                 for name, f in fields.items()}
        searched = {name: checker.inflate(c) for name, c in costs.items()}
        for start, goal in draw_pairs(checker, rng, per_sample):
            kw = {"dx": scene.dx, "origin": scene.origin, "corridor": CORRIDOR}
            optimum = find_path(searched["cfd"], start, goal, **kw).cost
            row = {"sample": ref.sample_id, "speed": ref.speed}
            for name in ("surrogate", "naive"):
                cells = find_path(searched[name], start, goal, **kw).cells
                row[name] = path_cost(costs["cfd"], cells, dx=scene.dx) / optimum - 1.0
            rows.append(row)
    seconds = time.perf_counter() - t0
    print(f"{len(rows)} pairs on {len(held_out)} held-out samples ({', '.join(sorted({r.geometry_id for r in held_out}))}); "
          f"{seconds:.1f} s")
    print(f"{'plans':<12}{'median regret':>15}{'mean':>10}{'90th pct':>10}{'max':>10}")
    for name in ("surrogate", "naive"):
        values = [r[name] for r in rows]
        print(f"{name:<12}{statistics.median(values):>15.2%}{np.mean(values):>10.2%}"
              f"{np.percentile(values, 90):>10.2%}{max(values):>10.2%}")
    med_s, med_n = statistics.median(r["surrogate"] for r in rows), statistics.median(r["naive"] for r in rows)
    print(f"median regret, surrogate / naive: {med_s / med_n if med_n else float('nan'):.2f}; "
          f"goal: surrogate median <= 5 % ({'met' if med_s <= 0.05 else 'not met'})")


if __name__ == "__main__":
    main()
