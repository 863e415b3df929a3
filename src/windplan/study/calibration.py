"""Calibrating the vehicle-aware challenge on simulated flights: a grid of coefficients, each flown as a study.

A calibration flies vehicle-aware CFD plans of missions on training scenes for every candidate
set of the challenge's coefficients (:func:`coefficient_grid`) and keeps the set whose flights
are best by :func:`choose`: the lowest mean displacement relative to the naive plans of the
same missions, among the candidates that fly at most :data:`MAX_TIME_RATIO` the naive flight
time with no more contacts. The result is written to ``data/calibration/<vehicle>.json`` with
the scenes, missions and the score of every candidate. Scenes used here must not be studied
(:data:`windplan.study.scenes.SCENE_SETS`).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from windplan.challenge.spec import ChallengeSpec
from windplan.challenge.vehicle import Calibration, VehicleCoefficients, VehicleModel
from windplan.challenge.weights import ChallengeWeights
from windplan.study.errors import StudyError
from windplan.study.runner import run_study
from windplan.study.scenes import SceneConfig
from windplan.study.statistics import paired_rows

log = logging.getLogger(__name__)

#: The candidate coefficients ``bench/flight_study.py calibrate`` flies (the others stay at their first-principles values).
GRID = {"smoothing": [0.0, 0.25, 0.5], "time_weight_m": [0.003, 0.01, 0.03], "contact_weight_m_s": [0.0, 0.05, 0.2]}
#: A calibration candidate may fly at most this much longer than the naive plans.
MAX_TIME_RATIO = 1.25
RULE = f"lowest mean displacement / naive with flight time <= {MAX_TIME_RATIO}x naive and no more contacts"


def coefficient_grid(grid: dict[str, Sequence[float]], base: VehicleCoefficients) -> list[VehicleCoefficients]:
    """Every combination of the candidate values in ``grid`` (other coefficients from ``base``)."""
    names = sorted(grid)
    return [base.with_(**dict(zip(names, values, strict=True))) for values in itertools.product(*(grid[n] for n in names))]


def score_candidate(coefficients: VehicleCoefficients, records: list[dict[str, Any]]) -> dict[str, Any]:
    """One candidate's row: its flights (``vehicle_cfd`` records paired with their ``naive`` ones) against naive."""
    rows = paired_rows(records, "vehicle_cfd")
    if len(rows) == 0:  # no completed pair: NaN ratios, never admissible
        nan = float("nan")
        return {"coefficients": coefficients.as_dict(), "missions": 0, "displacement_ratio": nan, "win_rate": nan,
                "flight_time_ratio": nan, "contacts": 0, "naive_contacts": 0}
    return {"coefficients": coefficients.as_dict(), "missions": len(rows),
            "displacement_ratio": float(rows[:, 1, 0].mean() / rows[:, 0, 0].mean()),
            "win_rate": float(np.mean(rows[:, 1, 0] < rows[:, 0, 0])),
            "flight_time_ratio": float(rows[:, 1, 3].mean() / rows[:, 0, 3].mean()),
            "contacts": int(rows[:, 1, 2].sum()), "naive_contacts": int(rows[:, 0, 2].sum())}


def choose(table: list[dict[str, Any]]) -> dict[str, Any]:
    """The best row of ``table`` by :data:`RULE`; StudyError when none is admissible."""
    admissible = [t for t in table if t["flight_time_ratio"] <= MAX_TIME_RATIO and t["contacts"] <= t["naive_contacts"]]
    if not admissible:
        raise StudyError(f"no candidate flies within {MAX_TIME_RATIO}x the naive flight time without more contacts; "
                         f"widen the grid")
    return min(admissible, key=lambda t: t["displacement_ratio"])


def calibrate(scenes: Sequence[SceneConfig], out: Path, *, vehicle: VehicleModel, informed: ChallengeWeights,
              grid: dict[str, Sequence[float]], missions: int, seed: int, workers: int, flows_dir: Path,
              data_dir: Path, base: VehicleCoefficients | None = None, progress: bool = True
              ) -> tuple[Calibration, list[dict[str, Any]]]:
    """Fly every candidate of ``grid`` on the missions of the training ``scenes`` (each candidate a resumable
    study under ``out/candidate-<values>``, the naive plans once under ``out/naive``) and return the best
    calibration with every candidate's score."""
    flown = VehicleModel()  # rotorpy's Crazyflie 2.1 Brushless with the simulator's loop: what backend=sim flies
    if vehicle != flown:
        differ = sorted(k for k, v in vehicle.as_dict().items() if flown.as_dict().get(k) != v)
        raise StudyError(f"vehicle {vehicle.name!r} is not what the simulator flies (differs in {differ}): its "
                         f"flights cannot calibrate it; the simulator flies {flown.name!r} only")
    candidates = coefficient_grid(grid, base or VehicleCoefficients())
    study = {"missions": missions, "seed": seed, "workers": workers, "flows_dir": flows_dir, "data_dir": data_dir,
             "default_trials": 0, "progress": progress}
    naive = run_study(scenes, out / "naive", spec=ChallengeSpec("paper", informed), labels=("naive",), **study)
    reference = {(r["scene"], r["mission"]): r["plans"]["naive"] for r in naive}
    table = []
    for i, coefficients in enumerate(candidates):
        spec = ChallengeSpec("vehicle", informed, Calibration(vehicle, coefficients))
        slug = "-".join(f"{name}={getattr(coefficients, name):g}" for name in sorted(grid))
        records = run_study(scenes, out / f"candidate-{slug}", spec=spec, labels=("vehicle_cfd",), **study)
        for r in records:
            r["plans"]["naive"] = reference[(r["scene"], r["mission"])]
        table.append(score_candidate(coefficients, records))
        row = table[-1]
        log.info("candidate %d/%d %s: displacement x%.3f, time x%.2f, contacts %d (naive %d)", i + 1, len(candidates),
                 row["coefficients"], row["displacement_ratio"], row["flight_time_ratio"], row["contacts"],
                 row["naive_contacts"])
    best = choose(table)
    provenance = {"source": "calibrated on simulated flights (windplan.study.calibration.calibrate)",
                  "scenes": [c.name for c in scenes], "missions_per_scene": int(missions), "seed": int(seed),
                  "rule": RULE, "grid": {k: list(map(float, v)) for k, v in grid.items()}, "candidates": table}
    return Calibration(vehicle, VehicleCoefficients(**best["coefficients"]), provenance), table
