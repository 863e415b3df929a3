"""Plan regret of the surrogate on the dataset's held-out families, judged on the CFD field.

    python bench/regret.py [--dataset datasets/dataset-v2] [--families courtyards staggered]
                           [--samples 6] [--pairs 5] [--checkpoint data/models/surrogate_tunnel.pt]
                           [--json outputs/bench/regret.json]

The held-out families (default: those of ``conf/experiment/tunnel.yaml``, which the shipped
surrogate never trained on) go whole to the dataset's ``heldout`` split (``ShardDataModule``).
``--samples`` of its samples at the checkpoint's spacing and at least ``--min-speed`` are drawn,
spread over the families. In each, ``--pairs`` random start / goal pairs are drawn in free air
inside the default tunnel corridor (``conf/scenario/procedural.yaml``), and each pair is planned
by plan.py's own function (``windplan.planning.sources.plan_source``: the paper's challenge with its
default weights, ``conf/challenge/paper.yaml``, the planner's clearance) on three wind fields: the
sample's CFD field, the surrogate's prediction and still air (the flow-naive plan, ``w1 = w4 = 0``).
Every plan is judged on the CFD challenge field against the exact CFD optimum:

    regret = C_cfd(plan) / C_cfd(CFD-optimal path) - 1

(0 for the CFD plan). Prints a table and writes every pair and the summary as JSON. The work is
``windplan.tasks.regret``'s (``windplan.study.regret``); this script reads the command line.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from windplan.checks import ArgumentParser, argument
from windplan.errors import exit_code
from windplan.study.regret import RegretRequest

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("WINDPLAN_ROOT", str(ROOT))
    parser = ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", default=ROOT / "datasets" / "dataset-v2", type=Path)
    parser.add_argument("--families", nargs="+", help="held-out families (default: conf/experiment/tunnel.yaml's)")
    parser.add_argument("--checkpoint", default=ROOT / "data" / "models" / "surrogate_tunnel.pt", type=Path)
    parser.add_argument("--samples", default=6, type=argument(minimum=1, integer=True), help="held-out samples")
    parser.add_argument("--pairs", default=5, type=argument(minimum=1, integer=True), help="start / goal pairs per sample")
    parser.add_argument("--min-speed", default=1.0, type=argument(minimum=0, unit="m/s"),
                        help="leave out slower samples [m/s] (near still air every field is calm)")
    parser.add_argument("--seed", default=0, type=argument(minimum=0, integer=True))
    parser.add_argument("--json", default=ROOT / "outputs" / "bench" / "regret.json", type=Path)
    args = parser.parse_args(argv)
    request = RegretRequest(args.dataset, args.checkpoint, args.json, None if args.families is None
                            else tuple(args.families), args.samples, args.pairs, args.min_speed, args.seed)
    from windplan.tasks.regret import run

    return exit_code(lambda: run(request))


if __name__ == "__main__":
    sys.exit(main())
