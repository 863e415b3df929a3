"""The paired flight study: does knowing the wind make simulated flights better?

    python bench/flight_study.py flows [--set NAME]           # converged CFD wind of the protocol's scenes
    python bench/flight_study.py calibrate [--set calibration] # fit the vehicle challenge on a calibration set
    python bench/flight_study.py [study] [--set development]   # a paired study of a scene set (resumable)
    python bench/flight_study.py study --set test --perturb protocol   # the test set, once, at the end

The protocol is ``conf/study.yaml``: scene sets with a role (calibration, development, test), their
scenes, missions per scene and mission seed, fixed before measuring. ``study`` draws the set's
random missions on each of its scenes, plans each with the plans of ``windplan.study.PLANS``
(naive; naive compensated for still air; paper-informed; the vehicle-aware path alone; with
the linear and the rollout compensation; with the surrogate's wind), flies every plan once
through the CFD wind (a scenario's own default mission three times, common seeds), with
``--perturb`` also with perturbed simulated vehicles (``mass=1.1``, ``drag=0.7``; ``protocol``:
those of ``conf/study.yaml``), and writes ``--out/missions.jsonl`` (one line per mission, as it
finishes: kill and rerun to resume), ``summary.json``, ``study.md`` and ``study.png``. A test
set runs only whole, with its own missions and seed; ``--scenes`` studies other scenes freely.

``calibrate`` flies vehicle-aware CFD plans for every candidate of the set's grid, keeps the best
(``windplan.study.calibration``) and writes ``data/calibration/<vehicle>.json``: the fit and its
data in one command. A calibration on a test scene is refused.

``flows`` runs ``simulate.py`` (converged, as dataset-v3) for every procedural scene and map tile
of the sets (or ``--set``, ``--scenes``) that has no CFD wind in ``--flows`` yet. The work is
``windplan.tasks.study``'s; this script reads the command line.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

from windplan.checks import ArgumentParser, argument
from windplan.errors import exit_code
from windplan.study import StudyRequest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WINDPLAN_ROOT", str(ROOT))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    logging.getLogger("windplan").setLevel(logging.INFO)
    count, at_least_1 = argument(minimum=0, integer=True), argument(minimum=1, integer=True)
    parser = ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("command", nargs="?", default="study", choices=["study", "calibrate", "flows"])
    parser.add_argument("--set", dest="scene_set", help="a scene set of conf/study.yaml (study: development, "
                        "calibrate: calibration)")
    parser.add_argument("--scenes", nargs="+", help="scenes instead of a set: conf/scenario names, "
                        "<family>-tunnel-s<seed> or <extract>@<x>,<y>@<wind from>")
    parser.add_argument("--missions", type=at_least_1, default=None, help="random missions per scene (the set's)")
    parser.add_argument("--seed", type=count, default=None, help="mission seed (the set's)")
    parser.add_argument("--plans", nargs="+", help="plan labels to fly (default: all of windplan.study.PLANS)")
    parser.add_argument("--perturb", nargs="+", default=[], help="also fly with perturbed vehicles: mass=<f>, "
                        "drag=<f> or 'protocol'")
    parser.add_argument("--workers", type=at_least_1, default=2)
    parser.add_argument("--default-trials", type=count, default=3, help="flights of a scenario's own default mission")
    parser.add_argument("--vehicle", help="a conf/vehicle name (default: the set's, else crazyflie_brushless)")
    parser.add_argument("--calibration", type=Path, help="calibration file (default data/calibration/<vehicle>.json)")
    parser.add_argument("--checkpoint", help="surrogate for the vehicle_surrogate plans (default: the scenario's)")
    parser.add_argument("--flows", type=Path, default=ROOT / "outputs" / "flight_study" / "flows")
    parser.add_argument("--out", type=Path, help="output folder (default outputs/flight_study/<command>)")
    args = parser.parse_args(argv)
    out = args.out or ROOT / "outputs" / "flight_study" / (args.scene_set or args.command)
    request = StudyRequest(args.command, out, args.flows, None if args.scenes is None else tuple(args.scenes),
                           args.missions, args.seed, args.workers, args.default_trials, args.vehicle, args.calibration,
                           args.checkpoint, args.scene_set, None if args.plans is None else tuple(args.plans),
                           tuple(args.perturb))
    from windplan.tasks.study import run

    return exit_code(lambda: run(request))


if __name__ == "__main__":
    sys.exit(main())
