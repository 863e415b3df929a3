"""``python fly.py plan=<plan.json | plan.py run dir> backend=sim trials=3``: fly plans and score the flights.

Every plan is flown ``trials`` times; trial ``i`` of every plan uses the seed ``seed + i``
(common random numbers: the surrogate, CFD and naive plans meet the same gust sequences,
so their difference is the plans'). Every flight is scored on the **CFD** challenge field
of the scene with the informed weights, whichever source planned it, as the paper does.

Everything that can be checked is checked before the first take-off: the plan files, the
CFD wind (grid, spacing, wind case), the geofence of every plan and, for the Crazyflie, the
trajectory memory. Each log is written as soon as its flight ends, so a later failure or a
Ctrl-C keeps the flights already flown.
"""

from __future__ import annotations

import functools
import json
import logging
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from windplan.cfd.flows import inflow_length, read_flow
from windplan.challenge import ChallengeWeights, flight_challenge
from windplan.errors import plural
from windplan.flight import FlightBackend, FlightError, FlightLog, Geofence
from windplan.flight.score import score_flight, summarise
from windplan.planning import Plan, PlanningError, load_plan
from windplan.tasks.cli import TaskError, config_number

log = logging.getLogger(__name__)


class FlyTaskError(TaskError):
    """A flight request that cannot be served (names what is wrong and how to fix it)."""


@dataclass(frozen=True)
class Wind:
    """The CFD wind the flights meet and are scored on: fields (4, nx, ny, nz), buildings, grid, case."""

    path: Path
    fields: np.ndarray
    occupancy: np.ndarray
    dx: float
    origin: np.ndarray
    speed: float
    wind_from_deg: float
    inflow_length_m: np.ndarray | None = None  # (nz,) the CFD inlet's turbulence length [m]; None: laminar


def plan_files(spec: Any) -> list[Path]:
    """A plan file, or every ``plan_*.json`` of a plan.py run directory."""
    if spec is None:
        raise FlyTaskError("plan is not set: give plan=<plan.json> or plan=<a plan.py run directory>; "
                           "`python plan.py` writes them")
    path = Path(str(spec))
    if path.is_dir():
        files = sorted(path.glob("plan_*.json"))
        if not files:
            raise FlyTaskError(f"no plan_*.json in the directory {path}")
        return files
    return [path]


def load_plans(files: list[Path]) -> tuple[dict[str, Plan], dict[str, Path]]:
    """Plans by label (their planning source, else the file name) and the file of each; all from one scene and grid."""
    plans: dict[str, Plan] = {}
    where: dict[str, Path] = {}
    for f in files:
        try:
            plan = load_plan(f)
        except PlanningError as exc:
            raise FlyTaskError(str(exc)) from None
        label = str(plan.provenance.source or f.stem)
        label = label if label not in plans else f.stem
        plans[label], where[label] = plan, f
    first = next(iter(plans.values()))
    for label, plan in plans.items():
        if (plan.shape != first.shape or plan.dx != first.dx or not np.allclose(plan.origin, first.origin)
                or plan.provenance.scenario != first.provenance.scenario):
            raise FlyTaskError(f"the plans are not of one scene and grid ({label} differs); fly them separately")
    return plans, where


def read_wind(cfg_path: Any, plan: Plan, data_dir: str | os.PathLike[str]) -> Wind:
    """The CFD wind for the plans: ``cfd_flow`` if given, else the plan's own record, else ``data/flows/<scenario>.h5``."""
    record = plan.provenance
    given = [cfg_path] if cfg_path is not None else [record.cfd_flow, Path(data_dir) / "flows" / f"{record.scenario}.h5"]
    seen: dict[Path, Path] = {}  # each place once: a plan of a shipped scene records the fallback itself
    for c in given:
        if c is not None:
            seen.setdefault(Path(str(c)).resolve(), Path(str(c)))
    candidates = list(seen.values())
    path = next((c for c in candidates if c.exists()), None)
    if path is None:
        option = record.scenario_option or record.scenario
        raise FlyTaskError(f"no CFD wind for scene {record.scenario!r} (looked at {', '.join(map(str, candidates))}); "
                           f"compute one with `python simulate.py scenario={option}` and pass cfd_flow=<run dir>/flow.h5")
    try:
        sample = read_flow(path, against="the plans", grid=plan.shape, dx=plan.dx, origin=plan.origin.tolist(),
                           speed=record.speed, wind_from_deg=record.wind_from_deg)
    except ValueError as exc:
        raise FlyTaskError(str(exc)) from exc
    a = sample.attrs
    return Wind(path, sample.fields.astype(np.float64), sample.occupancy, float(a["dx"]),
                np.asarray(a["origin"], float), float(a["speed"]), float(a["wind_from_deg"]), inflow_length(sample))


def scoring_weights(plans: dict[str, Plan]) -> ChallengeWeights:
    """The informed weights: recorded by plan.py in each plan's provenance, else the weights of an informed plan
    on the paper's challenge (a plan of the vehicle-aware challenge holds its coefficients, not weights)."""
    for plan in plans.values():
        if plan.provenance.informed_weights is not None:
            return plan.provenance.informed_weights
    for plan in plans.values():
        record = plan.provenance
        if record.source != "naive" and record.challenge in (None, "paper") and plan.weights:
            try:
                return ChallengeWeights(**plan.weights)
            except (TypeError, ValueError):
                continue
    raise FlyTaskError("the plans do not record the informed challenge weights to score with; re-plan with plan.py")


def make_backend(spec: DictConfig, wind: Wind) -> FlightBackend:
    """The backend of the ``backend`` config group, built with its ``_target_``.

    A partial target (the simulator) is completed here with the CFD wind the plans meet.
    Bad options raise FlyTaskError (or the backend's own FlightError) naming them.
    """
    import hydra
    from hydra.errors import InstantiationException

    name = str(spec.get("_target_", "?")).rsplit(".", 1)[-1]
    try:
        backend = hydra.utils.instantiate(spec)
        if isinstance(backend, functools.partial):
            backend = backend(wind.fields, wind.occupancy, dx=wind.dx, origin=wind.origin,
                              wind_source=f"cfd: {wind.path}", inflow_length_m=wind.inflow_length_m)
    except InstantiationException as exc:
        cause = exc.__cause__
        if isinstance(cause, FlightError):
            raise cause from None
        if isinstance(cause, (TypeError, ValueError)):
            raise FlyTaskError(f"bad options for {name}: {cause}") from None
        raise
    except TypeError as exc:
        raise FlyTaskError(f"bad options for {name}: {exc}") from None
    return backend


def backend_options(spec: DictConfig) -> dict[str, Any]:
    """The backend config as plain values, without Hydra's keys (for metrics.json)."""
    def plain(node: Any) -> Any:
        if isinstance(node, dict):
            return {k: plain(v) for k, v in node.items() if not str(k).startswith("_")}
        return node

    return plain(OmegaConf.to_container(spec, resolve=True))


def fly_all(backend: FlightBackend, plans: dict[str, Plan], trials: int, seed: int, out: Path,
            workers: int = 1, files: dict[str, Path] | None = None) -> dict[str, list[FlightLog]]:
    """Fly every plan ``trials`` times; each log is saved (``flight_<label>_<trial>.npz`` and ``.csv``) when it lands."""
    jobs = [(label, trial) for label in plans for trial in range(trials)]
    logs: dict[str, list[FlightLog]] = {label: [] for label in plans}

    def keep(label: str, trial: int, flight: FlightLog) -> None:
        flight.meta.update(plan_label=label, plan_file=str((files or {}).get(label, "")))
        flight.save(out / f"flight_{label}_{trial}.npz")
        flight.save_csv(out / f"flight_{label}_{trial}.csv")
        logs[label].append(flight)
        log.info("%s trial %d: %d samples, %s", label, trial, len(flight), "completed" if flight.completed else
                 "fail-safe: " + ", ".join(e["kind"] for e in flight.events))

    if workers > 1 and backend.name != "cflib":  # one radio, one vehicle: real flights run one at a time
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [(label, trial, pool.submit(backend.fly, plans[label], trial=trial, seed=seed + trial))
                       for label, trial in jobs]
            for label, trial, future in futures:
                keep(label, trial, future.result())
        return logs
    for label, trial in jobs:
        try:
            flight = backend.fly(plans[label], trial=trial, seed=seed + trial)
        except (KeyboardInterrupt, FlightError) as exc:  # a Ctrl-C or a lost link: keep what was flown, then stop
            if isinstance(getattr(exc, "log", None), FlightLog):
                keep(label, trial, exc.log)
            raise
        keep(label, trial, flight)
    return logs


def dry_run(backend: FlightBackend, plans: dict[str, Plan], out: Path) -> dict[str, Any]:
    """Check every plan as a flight would and list what would be sent, without flying: ``dry_run.json``."""
    report = {}
    for label, plan in plans.items():
        flight = backend.fly(plan, trial=0, seed=0)
        report[label] = flight.meta
        print(f"{label}: dry run passed; {plural(len(flight.meta.get('commands', [])), 'command')} would be sent")
    (out / "dry_run.json").write_text(json.dumps(report, indent=2, default=str))
    return {"dry_run": report}


def format_metrics(summary: dict[str, dict[str, Any]]) -> str:
    """Per plan: mean ± std over trials of the paper's scores."""
    head = f"{'plan':>10}  {'trials':>6}  {'displacement [cm]':>18}  {'|omega| [rad/s]':>16}  {'challenge':>14}  {'contacts':>8}"
    lines = [head]
    for label, s in summary.items():
        lines.append(f"{label:>10}  {s['completed']:>3}/{s['trials']:<2}  "
                     f"{100 * s['mean_displacement_m']:>9.1f} ± {100 * s['mean_displacement_m_std']:<6.1f}  "
                     f"{s['mean_angular_velocity_rad_s']:>8.3f} ± {s['mean_angular_velocity_rad_s_std']:<5.3f}  "
                     f"{s['accumulated_challenge']:>7.2f} ± {s['accumulated_challenge_std']:<4.2f}  "
                     f"{s['contacts_total']:>8d}")
    return "\n".join(lines)


def _count(value: Any, key: str) -> int:
    """A config value that must be a whole number >= 1."""
    return config_number(value, key, minimum=1, integer=True, error=FlyTaskError)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Check, fly, score and write logs, ``metrics.json``, ``metrics.txt`` and the figures into the run directory."""
    trials, workers = _count(cfg.trials, "trials"), _count(cfg.workers, "workers")
    plans, files = load_plans(plan_files(cfg.plan))
    first = next(iter(plans.values()))
    wind = read_wind(cfg.cfd_flow, first, cfg.paths.data_dir)
    weights = scoring_weights(plans)
    challenge = flight_challenge(wind.fields[:3], wind.fields[3], wind.occupancy, wind.dx, weights)
    margin = float(cfg.geofence_margin_m)
    backend = make_backend(cfg.backend, wind)
    try:
        for label, plan in plans.items():  # refuse before anything flies
            Geofence.for_plan(plan, margin).check_plan(plan)
    except FlightError as exc:
        raise FlyTaskError(f"{label} plan: {exc}") from None
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    if getattr(backend, "dry_run", False):
        return dry_run(backend, plans, out)
    logs = fly_all(backend, plans, trials, int(cfg.seed), out, workers, files)
    # A flight stopped by a fail-safe before its trajectory started has no samples to score.
    scored = {label: [f for f in flights if len(f) >= 2] for label, flights in logs.items()}
    for label, flights in logs.items():
        if len(scored[label]) < len(flights):
            log.warning("%s: %d of %d flights ended before their trajectory started and are not scored", label,
                        len(flights) - len(scored[label]), len(flights))
    scored = {label: flights for label, flights in scored.items() if flights}
    if not scored:
        raise FlyTaskError(f"no flight reached its trajectory; the logs in {out} say why")
    per_trial = {label: [score_flight(f, challenge, wind.dx, wind.origin) for f in flights]
                 for label, flights in scored.items()}
    summary = {label: summarise(scores) for label, scores in per_trial.items()}
    metrics = {"backend": dict(backend_options(cfg.backend), name=backend.name), "trials": trials, "seed": int(cfg.seed), "cfd_flow": str(wind.path),
               "scenario": first.provenance.scenario, "scoring_weights": weights.as_dict(),
               "plans": {label: str(f) for label, f in files.items()},
               "summary": summary, "per_trial": per_trial}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    table = format_metrics(summary)
    (out / "metrics.txt").write_text(table + "\n")
    print(table)
    from windplan.flight.figures import plot_flights

    plot_flights(challenge, wind.occupancy, wind.dx, wind.origin,
                 {label: (plans[label], scored[label]) for label in scored}, out,
                 title=f"{first.provenance.scenario or ''} ({backend.name}, {plural(trials, 'trial')}): ")
    log.info("flights written to %s", out)
    return metrics
