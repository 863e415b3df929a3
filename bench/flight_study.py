"""The paired flight study: does knowing the wind make simulated flights better?

    python bench/flight_study.py flows                 # CFD wind of the procedural scenes (~30 s each)
    python bench/flight_study.py calibrate             # fit the vehicle challenge on the training scenes
    python bench/flight_study.py [study]               # the study on the held-out scenes (resumable)

``study`` draws ``--missions`` random missions on each of ``--scenes`` (scenario 1, scenario 2
and two procedural scenes of families the surrogate never trained on, none used in the
calibration), plans each naive, paper-informed (CFD), vehicle-aware (CFD) and vehicle-aware
(surrogate), flies every plan once through the CFD wind (the scenarios' own default missions
three times, common seeds) and writes ``--out/missions.jsonl`` (one line per mission, as it
finishes: kill and rerun to resume), ``summary.json``, ``study.md`` and ``study.png``.

``calibrate`` does the same with vehicle-aware CFD plans for every candidate of the coefficient
grid on ``--scenes`` (default: procedural scenes of the training families, other seeds; their CFD
is made first where missing), keeps the best (windplan.tasks.study) and writes
``data/calibration/<vehicle>.json``: the fit and its data in one command.

``flows`` runs ``simulate.py`` for every procedural scene of both sets that has no CFD wind in
``--flows`` yet.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WINDPLAN_ROOT", str(ROOT))
CONF, DATA = ROOT / "conf", ROOT / "data"

#: Held-out study scenes: the paper's two scenarios and procedural scenes of the surrogate's held-out families.
STUDY_SCENES = ["scenario1", "scenario2", "courtyards-tunnel-s1000", "staggered-tunnel-s1000"]
#: Training scenes of the calibration: the surrogate's training families, seeds no study uses.
CALIBRATION_SCENES = ["blocks-tunnel-s2000", "towers-tunnel-s2000", "canyons-tunnel-s2000", "cylinders-tunnel-s2000",
                      "mixed-tunnel-s2000"]
#: Candidate coefficients of the calibration (the others stay at their first-principles values).
GRID = {"smoothing": [0.0, 0.25, 0.5], "time_weight_m": [0.003, 0.01, 0.03], "contact_weight_m_s": [0.0, 0.05, 0.2]}


def _paper_weights():
    from windplan.challenge import ChallengeWeights

    return ChallengeWeights(w0=1.0, w1=1.0, w2=1.0, w3=2.0, w4=1.0, sigma_m=0.15)


def _vehicle(name: str):
    from omegaconf import OmegaConf

    from windplan.challenge.vehicle import VehicleModel
    from windplan.tasks.study import StudyError

    path = CONF / "vehicle" / f"{name}.yaml"
    if not path.exists():
        raise StudyError(f"unknown vehicle {name!r}: no {path}")
    try:
        return VehicleModel.from_dict(OmegaConf.to_container(OmegaConf.load(path)))
    except ValueError as exc:
        raise StudyError(str(exc)) from None


def flows(args: argparse.Namespace) -> None:
    """CFD wind of every procedural scene without one (simulate.py's default schedule)."""
    from hydra import compose, initialize_config_dir

    from windplan.geometry.procedural import parse_geometry_id
    from windplan.tasks.simulate import run as simulate
    from windplan.tasks.study import flow_path

    args.flows.mkdir(parents=True, exist_ok=True)
    for name in [*STUDY_SCENES, *CALIBRATION_SCENES] if args.scenes is None else args.scenes:
        target = flow_path(name, args.flows, DATA)
        if target.exists():
            print(f"{name}: {target} exists")
            continue
        family, seed, _ = parse_geometry_id(name)
        run_dir = args.flows / f".run-{name}"
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose("simulate", ["scenario=procedural", f"scenario.family={family}", f"scenario.seed={seed}",
                                       "cfd.engine.options.threads=1", f"paths.output_dir={run_dir}", "progress=false"])
        t0 = time.perf_counter()
        simulate(cfg)
        os.replace(run_dir / "flow.h5", target)
        shutil.rmtree(run_dir)
        print(f"{name}: {target} in {time.perf_counter() - t0:.0f} s")


def study(args: argparse.Namespace) -> None:
    from windplan.tasks.study import load_spec, markdown, plot_study, run_study, summarise_study

    spec = load_spec(_vehicle(args.vehicle), _paper_weights(), args.calibration or DATA / "calibration" / f"{args.vehicle}.json")
    scenes = args.scenes or STUDY_SCENES
    t0 = time.perf_counter()
    records = run_study(scenes, args.out, spec=spec, missions=args.missions, seed=args.seed, workers=args.workers,
                        flows_dir=args.flows, conf_dir=CONF, data_dir=DATA, checkpoint=args.checkpoint,
                        default_trials=args.default_trials)
    procedural = [s for s in scenes if s.count("-") >= 2]
    groups = {"all": scenes, **{s: [s] for s in scenes}}
    if procedural:
        groups = {"held-out procedural": procedural, **groups}
    summary = summarise_study(records, groups)
    calibration = spec.calibration.provenance if spec.calibration else None
    (args.out / "summary.json").write_text(json.dumps({"summary": summary, "calibration": calibration}, indent=1))
    table = markdown(summary)
    (args.out / "study.md").write_text(table + "\n")
    plot_study(records, {k: v for k, v in groups.items() if k in ("held-out procedural", "scenario1", "scenario2")}
               or groups, args.out / "study.png")
    print(table)
    print(f"\n{len(records)} missions in {args.out} ({time.perf_counter() - t0:.0f} s this run)")


def calibrate(args: argparse.Namespace) -> None:
    from windplan.tasks.study import calibrate as fit

    vehicle = _vehicle(args.vehicle)
    t0 = time.perf_counter()
    scenes = args.scenes or CALIBRATION_SCENES
    flows(argparse.Namespace(scenes=[s for s in scenes if not (CONF / "scenario" / f"{s}.yaml").exists()],
                             flows=args.flows))  # the fit's data: the training scenes' CFD, made where missing
    calibration, table = fit(scenes, args.out, vehicle=vehicle, informed=_paper_weights(),
                             grid=GRID, missions=args.missions, seed=args.seed, workers=args.workers,
                             flows_dir=args.flows, conf_dir=CONF, data_dir=DATA)
    target = args.calibration or DATA / "calibration" / f"{args.vehicle}.json"
    calibration.save(target)
    for row in sorted(table, key=lambda t: t["displacement_ratio"]):
        print(f"{row['coefficients']}: displacement x{row['displacement_ratio']:.3f}, win {100 * row['win_rate']:.0f} %, "
              f"time x{row['flight_time_ratio']:.2f}, contacts {row['contacts']} (naive {row['naive_contacts']})")
    print(f"best: {calibration.coefficients.as_dict()} -> {target} ({time.perf_counter() - t0:.0f} s)")


def main(argv: list[str] | None = None) -> int:
    import logging

    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    logging.getLogger("windplan").setLevel(logging.INFO)

    from windplan.tasks.study import StudyError

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("command", nargs="?", default="study", choices=["study", "calibrate", "flows"])
    parser.add_argument("--scenes", nargs="+", help="scenes: conf/scenario names or <family>-tunnel-s<seed>")
    parser.add_argument("--missions", type=int, default=None, help="random missions per scene (study 40, calibrate 12)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--default-trials", type=int, default=3, help="flights of a scenario's own default mission")
    parser.add_argument("--vehicle", default="crazyflie_brushless", help="a conf/vehicle name")
    parser.add_argument("--calibration", type=Path, help="calibration file (default data/calibration/<vehicle>.json)")
    parser.add_argument("--checkpoint", help="surrogate for the vehicle_surrogate plans (default: the scenario's)")
    parser.add_argument("--flows", type=Path, default=ROOT / "outputs" / "flight_study" / "flows")
    parser.add_argument("--out", type=Path, help="output folder (default outputs/flight_study/<command>)")
    args = parser.parse_args(argv)
    args.out = args.out or ROOT / "outputs" / "flight_study" / args.command
    if args.missions is None:
        args.missions = 12 if args.command == "calibrate" else 40
    try:
        {"study": study, "calibrate": calibrate, "flows": flows}[args.command](args)
    except (StudyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
