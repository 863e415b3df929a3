"""Reproduce the paper's flight study in the simulator: plan, fly three times, score, compare.

    python bench/reproduce.py [--trials 3] [--workers 2] [--out outputs/reproduce]
                              [--cases scenario1 scenario2 scenario2_w2] [--set backend.turbulence=false ...]

For each case, ``plan.py compare=true`` plans with the surrogate, CFD and naive sources on
the scene's shipped wind (scenario 2 again with ``challenge.w2=3``, the paper's
re-weighting), then ``fly.py backend=sim`` flies every plan ``--trials`` times through the
**CFD** wind of the scene (always the CFD field, whichever source planned) and scores the
flights. The table prints our mean displacement beside the paper's (Renn, Stefan-Zavala et
al., wind-tunnel flights with Crazyflies): what the simulator shows, not what we hoped.

Goal: in scenario 1 the naive plan's mean displacement is >= 2x that of both
informed plans, the paper's ordering. Outputs (plans, flight logs, metrics, figures) are kept
under ``--out/<case>/{plan,fly}``; ``--out/reproduce.json`` and ``.md`` hold the table.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WINDPLAN_ROOT", str(ROOT))

#: The paper's mean displacement from the target [cm] (its flight experiments).
PAPER_CM = {
    "scenario1": {"cfd": 7.7, "surrogate": 7.4, "naive": 18.8},
    "scenario2": {"surrogate": 6.7, "cfd": 5.4, "naive": 5.5},
    "scenario2_w2": {"surrogate": 4.9, "cfd": 5.3},
}
CASES = {"scenario1": ["scenario=scenario1"], "scenario2": ["scenario=scenario2"],
         "scenario2_w2": ["scenario=scenario2", "challenge.w2=3"]}


def _compose(name: str, overrides: list[str]):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


def run_case(case: str, out: Path, trials: int, workers: int, fly_overrides: list[str]) -> dict:
    from windplan.tasks.fly import run as fly
    from windplan.tasks.plan import run as plan

    t0 = time.perf_counter()
    plan(_compose("plan", [*CASES[case], "compare=true", f"paths.output_dir={out / case / 'plan'}"]))
    t1 = time.perf_counter()
    metrics = fly(_compose("fly", [f"plan={out / case / 'plan'}", "backend=sim", f"trials={trials}",
                                   f"workers={workers}", f"paths.output_dir={out / case / 'fly'}", *fly_overrides]))
    t2 = time.perf_counter()
    return {"summary": metrics["summary"], "plan_seconds": t1 - t0, "fly_seconds": t2 - t1}


def table(results: dict) -> str:
    lines = [("| case | plan | ours: mean displacement [cm] | paper [cm] | ours: mean angular velocity [rad/s] "
              "| ours: accumulated challenge | contacts | completed |"), "|---|---|---|---|---|---|---|---|"]
    for case, res in results.items():
        for source in ("surrogate", "cfd", "naive"):
            s = res["summary"][source]
            paper = PAPER_CM[case].get(source)
            lines.append(
                f"| {case} | {source} | {100 * s['mean_displacement_m']:.1f} ± {100 * s['mean_displacement_m_std']:.1f} "
                f"| {'-' if paper is None else paper} | {s['mean_angular_velocity_rad_s']:.3f} "
                f"| {s['accumulated_challenge']:.2f} | {s['contacts_total']} | {s['completed']}/{s['trials']} |")
    return "\n".join(lines)


def goal(results: dict) -> str:
    if "scenario1" not in results:
        return "goal not evaluated (scenario 1 not run)"
    s = {k: v["mean_displacement_m"] for k, v in results["scenario1"]["summary"].items()}
    ratio = min(s["naive"] / s["surrogate"], s["naive"] / s["cfd"])
    verdict = "met" if ratio >= 2 else "NOT met"
    return (f"scenario 1: naive / informed mean displacement = {s['naive'] / s['surrogate']:.2f}x (surrogate), "
            f"{s['naive'] / s['cfd']:.2f}x (CFD); goal >= 2x: {verdict}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2, help="simulated flights in parallel processes")
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "reproduce")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--set", nargs="*", default=[], help="extra fly.py overrides, e.g. backend.turbulence=false")
    args = ap.parse_args()
    results = {}
    for case in args.cases:
        results[case] = run_case(case, args.out, args.trials, args.workers, args.set)
        print(f"{case}: planned in {results[case]['plan_seconds']:.1f} s, flown in {results[case]['fly_seconds']:.1f} s",
              flush=True)
    text = table(results) + "\n\n" + goal(results)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "reproduce.json").write_text(json.dumps({"paper_cm": PAPER_CM, "trials": args.trials,
                                                         "fly_overrides": args.set, "results": results}, indent=2))
    (args.out / "reproduce.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
