"""The paired flight study: does knowing the wind make simulated flights better?

    python bench/flight_study.py flows                 # CFD wind of the procedural scenes (~30 s each)
    python bench/flight_study.py calibrate             # fit the vehicle challenge on the training scenes
    python bench/flight_study.py [study]               # the study on the held-out scenes (resumable)

``study`` draws ``--missions`` random missions on each of ``--scenes`` (scenario 1, scenario 2
and two procedural scenes of families the surrogate never trained on, none used in the
calibration: the ``study`` set of ``windplan.study.SCENE_SETS``), plans each naive,
paper-informed (CFD), vehicle-aware (CFD) and vehicle-aware (surrogate), flies every plan once
through the CFD wind (the scenarios' own default missions three times, common seeds) and writes
``--out/missions.jsonl`` (one line per mission, as it finishes: kill and rerun to resume),
``summary.json``, ``study.md`` and ``study.png``.

``calibrate`` does the same with vehicle-aware CFD plans for every candidate of the coefficient
grid on ``--scenes`` (default: the ``calibration`` set, procedural scenes of the training
families, other seeds; their CFD is made first where missing), keeps the best
(``windplan.study.calibration``) and writes ``data/calibration/<vehicle>.json``: the fit and
its data in one command.

``flows`` runs ``simulate.py`` for every procedural scene of both sets that has no CFD wind in
``--flows`` yet. The work is ``windplan.tasks.study``'s; this script reads the command line.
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
    parser.add_argument("--scenes", nargs="+", help="scenes: conf/scenario names or <family>-tunnel-s<seed>")
    parser.add_argument("--missions", type=at_least_1, default=None,
                        help="random missions per scene (study 40, calibrate 12)")
    parser.add_argument("--seed", type=count, default=0)
    parser.add_argument("--workers", type=at_least_1, default=2)
    parser.add_argument("--default-trials", type=count, default=3, help="flights of a scenario's own default mission")
    parser.add_argument("--vehicle", default="crazyflie_brushless", help="a conf/vehicle name")
    parser.add_argument("--calibration", type=Path, help="calibration file (default data/calibration/<vehicle>.json)")
    parser.add_argument("--checkpoint", help="surrogate for the vehicle_surrogate plans (default: the scenario's)")
    parser.add_argument("--flows", type=Path, default=ROOT / "outputs" / "flight_study" / "flows")
    parser.add_argument("--out", type=Path, help="output folder (default outputs/flight_study/<command>)")
    args = parser.parse_args(argv)
    missions = args.missions if args.missions is not None else 12 if args.command == "calibrate" else 40
    request = StudyRequest(args.command, args.out or ROOT / "outputs" / "flight_study" / args.command, args.flows,
                           None if args.scenes is None else tuple(args.scenes), missions, args.seed, args.workers,
                           args.default_trials, args.vehicle, args.calibration, args.checkpoint)
    from windplan.tasks.study import run

    return exit_code(lambda: run(request))


if __name__ == "__main__":
    sys.exit(main())
