"""Reproduce the paper's flight study in the simulator: plan, fly three times, score, compare.

    python bench/reproduce.py [--trials 3] [--workers 2] [--out outputs/reproduce] [--challenges paper vehicle]
                              [--cases scenario1 scenario2 scenario2_w2] [--set backend.turbulence=false ...]

For each challenge and case, ``plan.py compare=true challenge=<challenge>`` plans with the
surrogate, CFD and naive sources on the scene's shipped wind (scenario 2 again with
``challenge.w2=3``, the paper's re-weighting, for the paper's challenge only), then
``fly.py backend=sim backend.engine=compiled`` flies every plan ``--trials`` times through
the **CFD** wind of the scene (always the CFD field, whichever source planned; common seeds)
and scores the flights. The table prints our mean displacement beside the paper's (Renn,
Stefan-Zavala et al., wind-tunnel flights with Crazyflies): what the simulator shows, not what
we hoped. The naive plan is the same under both challenges (the paper's weights, w1 = w4 = 0).

Goals: in scenario 1 the naive plan's mean displacement is >= 2x that of both informed plans
(the paper's ordering, with its challenge) and >= 1.5x that of the vehicle-aware CFD plan.
Outputs (plans, flight logs, metrics, figures) are kept under ``--out/<challenge>/<case>/{plan,fly}``;
``--out/reproduce.json`` and ``.md`` hold the table.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from windplan.checks import ArgumentParser, argument
from windplan.errors import WindplanError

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


#: The cases each challenge runs (the w2 re-weighting is a weight of the paper's challenge).
CHALLENGE_CASES = {"paper": list(CASES), "vehicle": ["scenario1", "scenario2"]}


def run_case(challenge: str, case: str, out: Path, trials: int, workers: int, fly_overrides: list[str]) -> dict:
    from windplan.tasks import compose
    from windplan.tasks.fly import run as fly
    from windplan.tasks.plan import run as plan

    where = out / challenge / case
    t0 = time.perf_counter()
    plan(compose("plan", [*CASES[case], f"challenge={challenge}", "compare=true", f"paths.output_dir={where / 'plan'}"]))
    t1 = time.perf_counter()
    metrics = fly(compose("fly", [f"plan={where / 'plan'}", "backend=sim", "backend.engine=compiled", f"trials={trials}",
                                   f"workers={workers}", f"paths.output_dir={where / 'fly'}", *fly_overrides]))
    t2 = time.perf_counter()
    return {"summary": metrics["summary"], "plan_seconds": t1 - t0, "fly_seconds": t2 - t1}


def table(results: dict) -> str:
    lines = [("| challenge | case | plan | ours: mean displacement [cm] | paper [cm] | ours: mean angular velocity "
              "[rad/s] | ours: accumulated challenge | contacts | completed |"), "|---|---|---|---|---|---|---|---|---|"]
    for key, res in results.items():
        challenge, case = key.split("/")
        for source in ("surrogate", "cfd", "naive"):
            s = res["summary"][source]
            paper = PAPER_CM[case].get(source) if challenge == "paper" else None
            lines.append(
                f"| {challenge} | {case} | {source} | {100 * s['mean_displacement_m']:.1f} ± "
                f"{100 * s['mean_displacement_m_std']:.1f} "
                f"| {'-' if paper is None else paper} | {s['mean_angular_velocity_rad_s']:.3f} "
                f"| {s['accumulated_challenge']:.2f} | {s['contacts_total']} | {s['completed']}/{s['trials']} |")
    return "\n".join(lines)


def goal(results: dict) -> str:
    lines = []
    for challenge, need in (("paper", 2.0), ("vehicle", 1.5)):
        if f"{challenge}/scenario1" not in results:
            lines.append(f"{challenge}: goal not evaluated (scenario 1 not run)")
            continue
        s = {k: v["mean_displacement_m"] for k, v in results[f"{challenge}/scenario1"]["summary"].items()}
        ratio = s["naive"] / s["cfd"] if challenge == "vehicle" else min(s["naive"] / s["surrogate"], s["naive"] / s["cfd"])
        verdict = "met" if ratio >= need else "NOT met"
        lines.append(f"{challenge}: scenario 1 naive / informed mean displacement = {s['naive'] / s['surrogate']:.2f}x "
                     f"(surrogate), {s['naive'] / s['cfd']:.2f}x (CFD); goal >= {need:g}x "
                     f"({'CFD' if challenge == 'vehicle' else 'both'}): {verdict}")
    return "\n".join(lines)


def main() -> None:
    import argparse

    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=argument(minimum=1, integer=True), default=3)
    ap.add_argument("--workers", type=argument(minimum=1, integer=True), default=2,
                    help="simulated flights in parallel processes")
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "reproduce")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--challenges", nargs="+", default=list(CHALLENGE_CASES), choices=list(CHALLENGE_CASES))
    ap.add_argument("--set", nargs="*", default=[], help="extra fly.py overrides, e.g. backend.turbulence=false")
    args = ap.parse_args()
    results = {}
    for challenge in args.challenges:
        for case in [c for c in args.cases if c in CHALLENGE_CASES[challenge]]:
            key = f"{challenge}/{case}"
            try:
                results[key] = run_case(challenge, case, args.out, args.trials, args.workers, args.set)
            except WindplanError as exc:  # a bad --set override, a missing wind: one line, as the root scripts say it
                sys.exit(f"error: {exc}")
            print(f"{key}: planned in {results[key]['plan_seconds']:.1f} s, flown in {results[key]['fly_seconds']:.1f} s",
                  flush=True)
    text = table(results) + "\n\n" + goal(results)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "reproduce.json").write_text(json.dumps({"paper_cm": PAPER_CM, "trials": args.trials,
                                                         "fly_overrides": args.set, "results": results}, indent=2))
    (args.out / "reproduce.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
