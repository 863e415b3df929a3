"""Calibrating the vehicle-aware challenge on simulated flights: a grid of coefficients, each flown as a study.

A calibration flies vehicle-aware CFD plans of missions on training scenes for every candidate
set of the challenge's coefficients (:func:`coefficient_grid`) and keeps the set whose flights
are best by :func:`choose`: the lowest mean displacement relative to the naive plans of the
same missions, among the candidates that fly at most :data:`MAX_TIME_RATIO` the naive flight
time and :data:`MAX_OMEGA_RATIO` its mean angular velocity, with no more contacts and no more
fail-safes (a fail-safe is a failed mission, :mod:`windplan.study.statistics`). The result is written to ``data/calibration/<vehicle>.json`` with
the scenes, their grid spacing (the scale it holds at), missions and the score of every
candidate. The grid and the scenes are the protocol's (``conf/study.yaml``); a test set is never
calibrated on (:func:`windplan.study.scenes.check_protocol`).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from windplan.challenge.spec import ChallengeSpec
from windplan.challenge.vehicle import Calibration, VehicleCoefficients, VehicleModel
from windplan.challenge.weights import ChallengeWeights
from windplan.study.errors import StudyError
from windplan.study.runner import run_study
from windplan.study.scenes import SceneConfig
from windplan.study.statistics import compare, paired_rows

log = logging.getLogger(__name__)

#: A calibration candidate may fly at most this much longer than the naive plans ...
MAX_TIME_RATIO = 1.25
#: ... and with at most this much of their mean angular velocity.
MAX_OMEGA_RATIO = 1.3
RULE = (f"lowest mean displacement / naive with flight time <= {MAX_TIME_RATIO}x naive, mean |omega| <= "
        f"{MAX_OMEGA_RATIO}x naive, no more contacts and no more fail-safes")


def coefficient_grid(grid: dict[str, Sequence[float]], base: VehicleCoefficients) -> list[VehicleCoefficients]:
    """Every combination of the candidate values in ``grid`` (other coefficients from ``base``)."""
    names = sorted(grid)
    return [base.with_(**dict(zip(names, values, strict=True))) for values in itertools.product(*(grid[n] for n in names))]


SCORE_KEYS = ("missions", "win_rate", "flight_time_ratio", "angular_velocity_ratio", "contacts", "naive_contacts",
              "failed", "naive_failed")


def score_candidate(coefficients: VehicleCoefficients, records: list[dict[str, Any]],
                    label: str = "vehicle_cfd") -> dict[str, Any]:
    """One candidate's row: its flights (``label`` records paired with their ``naive`` ones) against naive."""
    rows = paired_rows(records, label)
    if len(rows) == 0:  # nothing flown: NaN ratios, never admissible
        nan = float("nan")
        return {"coefficients": coefficients.as_dict(), "missions": 0, "displacement_ratio": nan, "win_rate": nan,
                "flight_time_ratio": nan, "angular_velocity_ratio": nan, "contacts": 0, "naive_contacts": 0,
                "failed": 0, "naive_failed": 0}
    s = compare(rows)
    return {"coefficients": coefficients.as_dict(), "displacement_ratio": s["relative_change"] + 1.0,
            **{k: s[k] for k in SCORE_KEYS}}


def admissible(row: dict[str, Any]) -> bool:
    """Whether a candidate's row meets the constraints of :data:`RULE` (NaN ratios never do)."""
    return bool(row["flight_time_ratio"] <= MAX_TIME_RATIO and row["angular_velocity_ratio"] <= MAX_OMEGA_RATIO
                and row["contacts"] <= row["naive_contacts"] and row["failed"] <= row["naive_failed"])


def choose(table: list[dict[str, Any]]) -> dict[str, Any]:
    """The best row of ``table`` by :data:`RULE`; StudyError when none is admissible."""
    candidates = [t for t in table if admissible(t)]
    if not candidates:
        raise StudyError(f"no candidate flies within {MAX_TIME_RATIO}x the naive flight time and {MAX_OMEGA_RATIO}x its "
                         f"angular velocity without more contacts or fail-safes; widen the grid")
    return min(candidates, key=lambda t: t["displacement_ratio"])


def calibrate(scenes: Sequence[SceneConfig], out: Path, *, vehicle: VehicleModel, informed: ChallengeWeights,
              grid: dict[str, Sequence[float]], missions: int, seed: int, workers: int, flows_dir: Path,
              data_dir: Path, base: VehicleCoefficients | None = None, progress: bool = True
              ) -> tuple[Calibration, list[dict[str, Any]]]:
    """Fly every candidate of ``grid`` on the missions of the training ``scenes`` (each candidate a resumable
    study under ``out/candidate-<values>``, the naive plans once under ``out/naive``) and return the best
    calibration with every candidate's score."""
    candidates = coefficient_grid(grid, base or VehicleCoefficients())
    study = {"missions": missions, "seed": seed, "workers": workers, "flows_dir": flows_dir, "data_dir": data_dir,
             "default_trials": 0, "progress": progress}
    # the naive plans do not depend on the coefficients: flown once, by the same vehicle
    naive = run_study(scenes, out / "naive", spec=ChallengeSpec("vehicle", informed, Calibration(vehicle, candidates[0])),
                      labels=("naive",), **study)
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
    dx = sorted({float(c.scenario["dx"]) for c in scenes})
    provenance = {"source": "calibrated on simulated flights (windplan.study.calibration.calibrate)",
                  "scenes": [c.name for c in scenes], "dx_m": dx, "missions_per_scene": int(missions), "seed": int(seed),
                  "rule": RULE, "grid": {k: list(map(float, v)) for k, v in grid.items()}, "candidates": table}
    return Calibration(vehicle, VehicleCoefficients(**best["coefficients"]), provenance), table
