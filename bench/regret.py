"""Plan regret of the surrogate on the dataset's held-out families, judged on the CFD field.

    python bench/regret.py [--dataset datasets/dataset-v2] [--families courtyards staggered]
                           [--samples 6] [--pairs 5] [--checkpoint data/models/surrogate_tunnel.pt]
                           [--json outputs/bench/regret.json]

The held-out families (default: those of ``conf/experiment/tunnel.yaml``, which the shipped
surrogate never trained on) go whole to the dataset's ``heldout`` split (``ShardDataModule``).
``--samples`` of its samples at the checkpoint's spacing and at least ``--min-speed`` are drawn,
spread over the families. In each, ``--pairs`` random start / goal pairs are drawn in free air
inside the default tunnel corridor (``conf/scenario/procedural.yaml``), and each pair is planned
by plan.py's own functions (``windplan.tasks.plan``: the paper's challenge with its default
weights, ``conf/challenge/paper.yaml``, the planner's clearance) on three wind fields: the
sample's CFD field, the surrogate's prediction and still air (the flow-naive plan, ``w1 = w4 = 0``).
Every plan is judged on the CFD challenge field against the exact CFD optimum:

    regret = C_cfd(plan) / C_cfd(CFD-optimal path) - 1

(0 for the CFD plan). Prints a table and writes every pair and the summary as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from windplan.data.datamodule import ShardDataModule
from windplan.data.dataset import SampleRef, read_sample
from windplan.geometry import Box, Scene
from windplan.model import load_surrogate
from windplan.model.metrics import normalised_l2
from windplan.planning import ClearanceChecker, PlanningError, plan_flight
from windplan.tasks.plan import Case, challenge_field, challenge_spec, comparison
from windplan.tasks.scenario import corridor_of

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
SOURCES = ("cfd", "surrogate", "naive")


def plan_config(overrides: list[str]) -> Any:
    """plan.py's configuration for a procedural tunnel scene: corridor, challenge and planner."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="plan", overrides=["scenario=procedural", "paths.output_dir=unused", *overrides])


def pick(refs: list[SampleRef], families: list[str], n: int, rng: np.random.Generator) -> list[SampleRef]:
    """``n`` samples of ``refs``, in random order within each family, taken from the families in turn."""
    queues = [[refs[i] for i in rng.permutation([i for i, r in enumerate(refs) if r.family == f]).astype(int)]
              for f in families]
    chosen: list[SampleRef] = []
    while len(chosen) < n and any(queues):
        for queue in queues:
            if queue and len(chosen) < n:
                chosen.append(queue.pop(0))
    return chosen


def draw_pair(checker: ClearanceChecker, corridor: Box, rng: np.random.Generator,
              min_distance: float = 1.5) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A start / goal pair [m] in safe air inside ``corridor``, at least ``min_distance`` apart."""
    lo, hi = np.asarray(corridor.lo), np.asarray(corridor.hi)
    while True:
        p = rng.uniform(lo, hi, size=(2, 3))
        if np.linalg.norm(p[0] - p[1]) >= min_distance and checker.safe(p, margin=checker.dx / 2).all():
            return tuple(p[0]), tuple(p[1])


def field_error(pred: np.ndarray, target: np.ndarray, occupancy: np.ndarray) -> float:
    """The model card's normalised L2 error of one field over the fluid cells, physical units."""
    fluid = torch.from_numpy(~occupancy)[None, None].float()
    nl2, _ = normalised_l2(torch.from_numpy(pred[None]).float(), torch.from_numpy(target[None]).float(), fluid)
    return float(nl2[0])


def main() -> None:
    tunnel = OmegaConf.load(CONF / "experiment" / "tunnel.yaml")
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default=ROOT / "datasets" / "dataset-v2", type=Path)
    parser.add_argument("--families", nargs="+", default=list(tunnel.data.heldout_families),
                        help="held-out families (default: conf/experiment/tunnel.yaml's)")
    parser.add_argument("--checkpoint", default=ROOT / "data" / "models" / "surrogate_tunnel.pt", type=Path)
    parser.add_argument("--samples", default=6, type=int, help="held-out samples")
    parser.add_argument("--pairs", default=5, type=int, help="start / goal pairs per sample")
    parser.add_argument("--min-speed", default=1.0, type=float,
                        help="leave out slower samples [m/s] (near still air every field is calm)")
    parser.add_argument("--seed", default=0, type=int)
    parser.add_argument("--json", default=ROOT / "outputs" / "bench" / "regret.json", type=Path)
    args = parser.parse_args()
    if not args.dataset.is_dir():
        sys.exit(f"no dataset at {args.dataset}: build it with `python simulate.py campaign=dataset` or pass --dataset DIR")
    if not args.checkpoint.exists():
        sys.exit(f"no checkpoint at {args.checkpoint}: train one with `python train.py experiment=tunnel`")

    surrogate = load_surrogate(args.checkpoint)
    cfg = plan_config([])
    spec = OmegaConf.to_container(cfg.scenario, resolve=True)
    corridor = corridor_of(spec)
    informed = challenge_spec(cfg).informed
    planner = OmegaConf.to_container(cfg.planner, resolve=True) | {"poly4d_error_m": None}  # regret needs no pieces
    dm = ShardDataModule(args.dataset, dx=surrogate.dx, val=tunnel.data.val, test=tunnel.data.test,
                         heldout_families=args.families, check_finite=False, augment=False)
    dm.prepare_split()
    held = [r for r in dm.split["heldout"] if r.speed >= args.min_speed]
    rng = np.random.default_rng(args.seed)
    chosen = pick(held, args.families, args.samples, rng)
    if not chosen:
        sys.exit(f"no held-out sample of {args.families} at {surrogate.dx:g} m and >= {args.min_speed:g} m/s in {args.dataset}")

    samples, rows, t0 = [], [], time.perf_counter()
    for ref in chosen:
        sample = read_sample(ref)
        scene = Scene(sample.occupancy, ref.dx, ref.origin, name=ref.geometry_id)
        predicted = surrogate.predict(scene, ref.speed, ref.wind_from_deg)
        flows = {"cfd": sample.fields, "surrogate": predicted, "naive": None}
        weights = {s: informed.with_(w1=0.0, w4=0.0) if s == "naive" else informed for s in SOURCES}
        fields = {s: challenge_field(flows[s], scene, weights[s]) for s in SOURCES}
        checker = ClearanceChecker(scene.occupancy, scene.dx, scene.origin, planner["clearance_m"])
        samples.append({"sample": ref.label, "geometry_id": ref.geometry_id, "family": ref.family, "speed": ref.speed,
                        "surrogate_nl2": field_error(predicted, sample.fields, scene.occupancy)})
        done = tries = 0
        while done < args.pairs and tries < 20 * args.pairs:
            tries += 1
            start, goal = draw_pair(checker, corridor, rng)
            try:
                cases = [Case(s, flows[s], weights[s], fields[s],
                              plan=plan_flight(fields[s], scene.occupancy, start, goal, dx=scene.dx, origin=scene.origin,
                                               corridor=corridor, **planner))
                         for s in SOURCES]
            except PlanningError:  # an end point boxed in by buildings: draw another pair
                continue
            judged = {r["source"]: r for r in comparison(cases, scene, (fields["cfd"], None), start, goal, corridor,
                                                         planner["clearance_m"])}
            rows.append({"sample": ref.label, "family": ref.family, "speed": ref.speed,
                         "start": list(start), "goal": list(goal), "cfd_optimal_cost": judged["cfd"]["cfd_optimal_cost"],
                         **{f"cost_on_cfd_{s}": judged[s]["cost_on_cfd"] for s in SOURCES},
                         **{f"regret_{s}": judged[s]["regret"] for s in SOURCES}})
            done += 1
    seconds = time.perf_counter() - t0

    regret = {s: [r[f"regret_{s}"] for r in rows] for s in SOURCES}
    better = sum(r["cost_on_cfd_surrogate"] < r["cost_on_cfd_naive"] for r in rows)
    tied = sum(r["cost_on_cfd_surrogate"] == r["cost_on_cfd_naive"] for r in rows)
    summary = {
        "pairs": len(rows), "samples": len(samples), "families": args.families, "seconds": seconds,
        **{f"median_regret_{s}": statistics.median(regret[s]) for s in SOURCES},
        **{f"mean_regret_{s}": float(np.mean(regret[s])) for s in SOURCES},
        "surrogate_cheaper_than_naive": better / len(rows), "surrogate_equal_to_naive": tied / len(rows),
        "median_surrogate_nl2": statistics.median(s["surrogate_nl2"] for s in samples),
    }
    print(f"{len(rows)} pairs on {len(samples)} held-out samples of {', '.join(args.families)} "
          f"({args.dataset.name}, {args.checkpoint.name}); {seconds:.1f} s")
    print(f"{'sample':<30}{'family':<12}{'speed':>7}{'nl2':>8}{'surrogate':>11}{'naive':>9}  (median regret)")
    for s in samples:
        mine = [r for r in rows if r["sample"] == s["sample"]]
        print(f"{s['sample'].rsplit(':', 1)[-1]:<30}{s['family']:<12}{s['speed']:>7.2f}{s['surrogate_nl2']:>8.1%}"
              f"{statistics.median(r['regret_surrogate'] for r in mine):>11.2%}"
              f"{statistics.median(r['regret_naive'] for r in mine):>9.2%}")
    print(f"{'plans':<12}{'median regret':>15}{'mean':>10}{'90th pct':>10}{'max':>10}")
    for name in ("surrogate", "naive"):
        values = regret[name]
        print(f"{name:<12}{statistics.median(values):>15.2%}{np.mean(values):>10.2%}"
              f"{np.percentile(values, 90):>10.2%}{max(values):>10.2%}")
    print(f"surrogate plan cheaper on the CFD field than the naive plan in {better} of {len(rows)} pairs "
          f"({better / len(rows):.0%}; equal in {tied})")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"dataset": str(args.dataset), "checkpoint": str(args.checkpoint),
                                     "seed": args.seed, "min_speed": args.min_speed, "summary": summary,
                                     "samples": samples, "pairs": rows}, indent=2))
    print(f"\nwritten {args.json}")


if __name__ == "__main__":
    main()
