"""Plan regret of the surrogate on held-out dataset samples, judged on the CFD field.

In each sample, random start / goal pairs in free air inside a corridor are planned by
:func:`~windplan.planning.sources.plan_source` on three wind fields with the paper's challenge
(the rule of :meth:`~windplan.challenge.spec.ChallengeSpec.source_cost`): the sample's CFD
field, the surrogate's prediction and still air (the flow-naive plan, ``w1 = w4 = 0``). Every
plan is judged on the CFD challenge field against the exact CFD optimum,

    regret = C_cfd(plan) / C_cfd(CFD-optimal path) - 1

(0 for the CFD plan).
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from windplan.challenge.spec import ChallengeSpec
from windplan.data.dataset import SampleRef, read_sample
from windplan.geometry import Box, Scene
from windplan.model.inference import Surrogate
from windplan.model.metrics import normalised_l2
from windplan.planning import ClearanceChecker, PlanningError
from windplan.planning.sources import Judge, plan_source

SOURCES = ("cfd", "surrogate", "naive")
#: [m] the least distance between a pair's start and goal.
MIN_DISTANCE_M = 1.5


def pick(refs: list[SampleRef], families: Sequence[str], n: int, rng: np.random.Generator) -> list[SampleRef]:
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
              min_distance: float = MIN_DISTANCE_M) -> tuple[tuple[float, ...], tuple[float, ...]]:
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


def sample_regret(ref: SampleRef, surrogate: Surrogate, informed: ChallengeSpec, corridor: Box,
                  planner: Mapping[str, Any], pairs: int, rng: np.random.Generator
                  ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One held-out sample: its description (with the surrogate's error) and one row per planned pair."""
    sample = read_sample(ref)
    scene = Scene(sample.occupancy, ref.dx, ref.origin, name=ref.geometry_id)
    predicted = surrogate.predict(scene, ref.speed, ref.wind_from_deg)
    flows = {"cfd": sample.fields, "surrogate": predicted, "naive": None}
    v = float(planner["v_max"])
    costs = {s: informed.source_cost(s, flows[s], scene, v) for s in SOURCES}
    judge = Judge(costs["cfd"].cost, None, scene, planner["clearance_m"])
    checker = ClearanceChecker(scene.occupancy, scene.dx, scene.origin, planner["clearance_m"])
    about = {"sample": ref.label, "geometry_id": ref.geometry_id, "family": ref.family, "speed": ref.speed,
             "surrogate_nl2": field_error(predicted, sample.fields, scene.occupancy)}
    rows: list[dict[str, Any]] = []
    tries = 0
    while len(rows) < pairs and tries < 20 * pairs:
        tries += 1
        start, goal = draw_pair(checker, corridor, rng)
        try:
            judged = {s: plan_source(costs[s], scene, start, goal, corridor=corridor, planner=planner,
                                     judge=judge).row for s in SOURCES}
        except PlanningError:  # an end point boxed in by buildings: draw another pair
            continue
        rows.append({"sample": ref.label, "family": ref.family, "speed": ref.speed,
                     "start": list(start), "goal": list(goal), "cfd_optimal_cost": judged["cfd"]["cfd_optimal_cost"],
                     **{f"cost_on_cfd_{s}": judged[s]["cost_on_cfd"] for s in SOURCES},
                     **{f"regret_{s}": judged[s]["regret"] for s in SOURCES}})
    return about, rows


def summarise(samples: list[dict[str, Any]], rows: list[dict[str, Any]], families: Sequence[str],
              seconds: float) -> dict[str, Any]:
    """Median and mean regret per source, how often the surrogate's plan is cheaper than the naive one."""
    regret = {s: [r[f"regret_{s}"] for r in rows] for s in SOURCES}
    better = sum(r["cost_on_cfd_surrogate"] < r["cost_on_cfd_naive"] for r in rows)
    tied = sum(r["cost_on_cfd_surrogate"] == r["cost_on_cfd_naive"] for r in rows)
    return {
        "pairs": len(rows), "samples": len(samples), "families": list(families), "seconds": seconds,
        **{f"median_regret_{s}": statistics.median(regret[s]) for s in SOURCES},
        **{f"mean_regret_{s}": float(np.mean(regret[s])) for s in SOURCES},
        "surrogate_cheaper_than_naive": better / len(rows), "surrogate_equal_to_naive": tied / len(rows),
        "median_surrogate_nl2": statistics.median(s["surrogate_nl2"] for s in samples),
    }


def report(samples: list[dict[str, Any]], rows: list[dict[str, Any]]) -> str:
    """The printed tables: per sample, then per source, then the surrogate against the naive plan."""
    lines = [f"{'sample':<30}{'family':<12}{'speed':>7}{'nl2':>8}{'surrogate':>11}{'naive':>9}  (median regret)"]
    for s in samples:
        mine = [r for r in rows if r["sample"] == s["sample"]]
        lines.append(f"{s['sample'].rsplit(':', 1)[-1]:<30}{s['family']:<12}{s['speed']:>7.2f}{s['surrogate_nl2']:>8.1%}"
                     f"{statistics.median(r['regret_surrogate'] for r in mine):>11.2%}"
                     f"{statistics.median(r['regret_naive'] for r in mine):>9.2%}")
    lines.append(f"{'plans':<12}{'median regret':>15}{'mean':>10}{'90th pct':>10}{'max':>10}")
    for name in ("surrogate", "naive"):
        values = [r[f"regret_{name}"] for r in rows]
        lines.append(f"{name:<12}{statistics.median(values):>15.2%}{np.mean(values):>10.2%}"
                     f"{np.percentile(values, 90):>10.2%}{max(values):>10.2%}")
    better = sum(r["cost_on_cfd_surrogate"] < r["cost_on_cfd_naive"] for r in rows)
    tied = sum(r["cost_on_cfd_surrogate"] == r["cost_on_cfd_naive"] for r in rows)
    lines.append(f"surrogate plan cheaper on the CFD field than the naive plan in {better} of {len(rows)} pairs "
                 f"({better / len(rows):.0%}; equal in {tied})")
    return "\n".join(lines)


@dataclass(frozen=True)
class RegretRequest:
    """What ``bench/regret.py`` asks for: the dataset, the held-out ``families`` (None: those the shipped
    surrogate never trained on, ``conf/experiment/tunnel.yaml``'s), the checkpoint, how many ``samples``
    and ``pairs`` per sample, the slowest sample speed [m/s], the seed and the JSON file to write."""

    dataset: Path
    checkpoint: Path
    json: Path
    families: tuple[str, ...] | None = None
    samples: int = 6
    pairs: int = 5
    min_speed: float = 1.0
    seed: int = 0
