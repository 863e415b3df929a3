"""The regret bench's task: ``plan.py``'s configuration of a procedural tunnel scene, then :mod:`windplan.study.regret`.

The corridor is the default tunnel corridor (``conf/scenario/procedural.yaml``), the challenge
the paper's with its default weights (``conf/challenge/paper.yaml``), the planner's settings
``conf/planner``'s (without Crazyflie pieces: regret needs none). The held-out samples come
from the dataset's ``heldout`` split with the tunnel experiment's validation and test sizes
(``conf/experiment/tunnel.yaml``).
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from windplan.challenge.spec import ChallengeSpec
from windplan.data.datamodule import ShardDataModule
from windplan.geometry.scenario import corridor_of
from windplan.model import load_surrogate
from windplan.study.errors import StudyError
from windplan.study.regret import RegretRequest, pick, report, sample_regret, summarise
from windplan.tasks import compose, conf_dir
from windplan.tasks.plan import challenge_spec


def heldout_families() -> list[str]:
    """The families the shipped tunnel surrogate never trained on (``conf/experiment/tunnel.yaml``)."""
    return list(OmegaConf.load(conf_dir() / "experiment" / "tunnel.yaml").data.heldout_families)


def run(request: RegretRequest) -> dict[str, Any]:
    """Plan and judge the held-out pairs of ``request``, print the tables and write the JSON; returns the summary."""
    if not request.dataset.is_dir():
        raise StudyError(f"no dataset at {request.dataset}: build it with `python simulate.py campaign=dataset` or "
                         f"pass --dataset DIR")
    if not request.checkpoint.exists():
        raise StudyError(f"no checkpoint at {request.checkpoint}: train one with `python train.py experiment=tunnel`")
    families = list(request.families or heldout_families())
    tunnel = OmegaConf.load(conf_dir() / "experiment" / "tunnel.yaml")
    surrogate = load_surrogate(request.checkpoint)
    cfg = compose("plan", ["scenario=procedural", "paths.output_dir=unused"])
    corridor = corridor_of(OmegaConf.to_container(cfg.scenario, resolve=True))
    informed = ChallengeSpec("paper", challenge_spec(cfg).informed)
    planner = OmegaConf.to_container(cfg.planner, resolve=True) | {"poly4d_error_m": None}  # regret needs no pieces
    dm = ShardDataModule(request.dataset, dx=surrogate.dx, val=tunnel.data.val, test=tunnel.data.test,
                         heldout_families=families, check_finite=False, augment=False)
    dm.prepare_split()
    held = [r for r in dm.split["heldout"] if r.speed >= request.min_speed]
    rng = np.random.default_rng(request.seed)
    chosen = pick(held, families, request.samples, rng)
    if not chosen:
        raise StudyError(f"no held-out sample of {families} at {surrogate.dx:g} m and >= {request.min_speed:g} m/s "
                         f"in {request.dataset}")
    samples, rows, t0 = [], [], time.perf_counter()
    for ref in chosen:
        about, mine = sample_regret(ref, surrogate, informed, corridor, planner, request.pairs, rng)
        samples.append(about)
        rows += mine
    summary = summarise(samples, rows, families, time.perf_counter() - t0)
    print(f"{len(rows)} pairs on {len(samples)} held-out samples of {', '.join(families)} "
          f"({request.dataset.name}, {request.checkpoint.name}); {summary['seconds']:.1f} s")
    print(report(samples, rows))
    request.json.parent.mkdir(parents=True, exist_ok=True)
    request.json.write_text(json.dumps({"dataset": str(request.dataset), "checkpoint": str(request.checkpoint),
                                        "seed": request.seed, "min_speed": request.min_speed, "summary": summary,
                                        "samples": samples, "pairs": rows}, indent=2))
    print(f"\nwritten {request.json}")
    return summary
