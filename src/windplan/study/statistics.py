"""The paired statistics of a study: per scene group and plan, against the naive plan of the same missions.

Every mission in which both plans were flown enters the comparison, fail-safes included: a
flight that a fail-safe ended (the geofence, lost tracking) keeps the displacement it flew up to
its touchdown (the target goes on along the plan while the vehicle lands, so a fail-safe costs
its distance), and it *loses* the mission to a plan of the same mission that completed, whatever
the displacements; between two plans that both completed or both failed the lower mean
displacement wins. Flight time is compared over the missions both completed. A plan the planner
refused (an end point it cannot reach safely) has no flight and is counted beside.

A study may fly each plan also with perturbed vehicles (``variants``: the flown body's mass and
drag off the nominal one, :meth:`windplan.challenge.vehicle.VehicleModel.perturbed`); their flights
sit under ``plan["variants"][name]`` and are summarised like the nominal ones.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from windplan.study.plans import PLANS

#: Paired mean displacements closer than this [m] are a tie (the same path flown with the same seed).
TIE_M = 1e-4
#: The columns of :func:`paired_rows`, trial means per plan, then whether every flight of the plan completed.
PAIRED = ("mean_displacement_m", "mean_angular_velocity_rad_s", "contacts", "duration_s")
COMPLETED = len(PAIRED)


def bootstrap_mean_ci(values: np.ndarray, *, seed: int = 0, draws: int = 10_000) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean of ``values``."""
    v = np.asarray(values, float)
    rng = np.random.default_rng(seed)
    means = v[rng.integers(len(v), size=(draws, len(v)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def flights_of(plan: dict[str, Any] | None, variant: str | None = None) -> list[dict[str, Any]] | None:
    """The flights of a journal plan (of one perturbed ``variant``, or the nominal ones); None if it was not flown."""
    if plan is None or "error" in plan:
        return None
    return plan["flights"] if variant is None else plan.get("variants", {}).get(variant)


def paired_rows(records: Iterable[dict[str, Any]], label: str, random_only: bool = True,
                variant: str | None = None) -> np.ndarray:
    """``(n, 2, 5)``: per mission (naive, ``label``) x (displacement, |omega|, contacts, time, completed), trial means
    (completed: 1 when every flight completed), over the missions where both plans were flown (module docstring)."""
    rows = []
    for r in records:
        if random_only and r["mission"] == "default":
            continue
        pair = [flights_of(r["plans"].get("naive"), variant), flights_of(r["plans"].get(label), variant)]
        if any(not p for p in pair):
            continue
        rows.append([[np.mean([f[k] for f in p]) for k in PAIRED] + [float(all(f["completed"] for f in p))]
                     for p in pair])
    return np.asarray(rows, float).reshape(-1, 2, COMPLETED + 1)


def outcomes(rows: np.ndarray) -> np.ndarray:
    """``(n,)`` per paired row: -1 the plan wins, +1 it loses, 0 a tie (module docstring: completion first,
    then the mean displacement, ties within :data:`TIE_M`)."""
    naive_ok, plan_ok = rows[:, 0, COMPLETED] > 0, rows[:, 1, COMPLETED] > 0
    diff = rows[:, 1, 0] - rows[:, 0, 0]
    by_distance = np.where(diff < -TIE_M, -1, np.where(diff > TIE_M, 1, 0))
    return np.where(plan_ok & ~naive_ok, -1, np.where(naive_ok & ~plan_ok, 1, by_distance))


def failed(plan: dict[str, Any] | None) -> bool:
    """A plan that was flown and did not complete every flight (a fail-safe: geofence, lost tracking)."""
    flights = flights_of(plan)
    return flights is not None and not all(f["completed"] for f in flights)


def compare(rows: np.ndarray) -> dict[str, Any]:
    """The paired comparison of ``rows`` (:func:`paired_rows`, at least one): means, change, the paired difference
    with its 95 % interval, win / tie rates, fail-safes, contacts, angular velocity and flight time."""
    naive, plan = rows[:, 0], rows[:, 1]
    diff = plan[:, 0] - naive[:, 0]
    outcome = outcomes(rows)
    both = (naive[:, COMPLETED] > 0) & (plan[:, COMPLETED] > 0)
    timed = both if both.any() else np.ones(len(rows), bool)
    return {
        "missions": len(rows), "failed": int((plan[:, COMPLETED] == 0).sum()),
        "naive_failed": int((naive[:, COMPLETED] == 0).sum()), "completed_both": int(both.sum()),
        "naive_mean_displacement_m": float(naive[:, 0].mean()), "mean_displacement_m": float(plan[:, 0].mean()),
        "relative_change": float(plan[:, 0].mean() / naive[:, 0].mean() - 1.0),
        "mean_difference_m": float(diff.mean()), "difference_ci95_m": bootstrap_mean_ci(diff),
        "win_rate": float(np.mean(outcome < 0)), "tie_rate": float(np.mean(outcome == 0)),
        "naive_mean_angular_velocity_rad_s": float(naive[:, 1].mean()),
        "mean_angular_velocity_rad_s": float(plan[:, 1].mean()),
        "angular_velocity_ratio": float(plan[:, 1].mean() / naive[:, 1].mean()),
        "naive_contacts": int(naive[:, 2].sum()), "contacts": int(plan[:, 2].sum()),
        "naive_mean_flight_time_s": float(naive[timed, 3].mean()), "mean_flight_time_s": float(plan[timed, 3].mean()),
        "flight_time_ratio": float(plan[timed, 3].mean() / naive[timed, 3].mean()),
    }


def summarise_study(records: list[dict[str, Any]], groups: dict[str, Sequence[str]]) -> dict[str, Any]:
    """Per group of scenes and plan: means, win rate vs naive, paired difference with its 95 % interval.

    Every mission where both plans flew enters (fail-safes as failures, module docstring);
    ``failed`` and ``naive_failed`` count the missions where a fail-safe ended a flight (the
    geofence, the corridor grown by its margin) and ``refused`` those the planner refused. With
    perturbed vehicles each plan also holds ``variants``: the same comparison per variant.
    """
    out: dict[str, Any] = {}
    labels = [p[0] for p in PLANS if any(p[0] in r["plans"] for r in records)]
    variants = sorted({v for r in records for p in r["plans"].values() for v in p.get("variants", {})})
    for group, names in groups.items():
        rs = [r for r in records if r["scene"] in names]
        randoms = [r for r in rs if r["mission"] != "default"]
        res: dict[str, Any] = {}
        for label in labels:
            if label == "naive":
                continue
            rows = paired_rows(rs, label)
            if len(rows) == 0:
                continue
            res[label] = compare(rows) | {"refused": sum(1 for r in randoms if "error" in r["plans"].get(label, {}))}
            gaps = [p["gap_m"] for r in randoms if "gap_m" in (p := r["plans"].get(label, {}))]
            if gaps:  # an exported mission: how far its straight segments lie from the planned trajectory
                res[label]["mean_gap_m"] = float(np.mean(gaps))
            perturbed = {v: compare(rows_v) for v in variants if len(rows_v := paired_rows(rs, label, variant=v))}
            if perturbed:
                res[label]["variants"] = perturbed
        if "vehicle_cfd" in res and "vehicle_surrogate" in res:
            # only a CFD improvement whose interval excludes 0 has a share worth stating
            gain_cfd = -res["vehicle_cfd"]["mean_difference_m"]
            significant = res["vehicle_cfd"]["difference_ci95_m"][1] < 0
            res["surrogate_keeps"] = float(-res["vehicle_surrogate"]["mean_difference_m"] / gain_cfd) if significant else None
        out[group] = res
    out["default_missions"] = {
        r["scene"]: {label: {"mean_displacement_m": float(np.mean([f["mean_displacement_m"] for f in p["flights"]])),
                             "std_m": float(np.std([f["mean_displacement_m"] for f in p["flights"]], ddof=1))
                             if len(p["flights"]) > 1 else 0.0,
                             "trials": len(p["flights"]), "contacts": int(sum(f["contacts"] for f in p["flights"])),
                             "completed": int(sum(bool(f["completed"]) for f in p["flights"]))}
                     for label, p in r["plans"].items() if "error" not in p}
        for r in records if r["mission"] == "default"}
    return out


def scene_family(name: str) -> str | None:
    """The family a study scene belongs to: a procedural scene's layout family (``courtyards``), a map tile's
    extract (``helsinki_centre``), None for a named scenario."""
    if "-tunnel-s" in name:
        return name.split("-tunnel-s")[0]
    if "@" in name:
        return name.split("@")[0]
    return None


def scene_groups(scenes: Sequence[str]) -> dict[str, list[str]]:
    """The groups a study is summarised over: all scenes, each family with more than one scene (procedural
    layouts by family, map tiles by extract), the procedural scenes together, and each scene."""
    families: dict[str, list[str]] = {}
    for name in scenes:
        if (family := scene_family(name)) is not None:
            families.setdefault(family, []).append(name)
    procedural = [s for s in scenes if "-tunnel-s" in s]
    groups: dict[str, list[str]] = {"all": list(scenes)}
    groups |= {f: names for f, names in families.items() if len(names) > 1}
    if procedural and len(procedural) < len(scenes) and "procedural" not in groups:
        groups["procedural"] = procedural
    return groups | {s: [s] for s in scenes}
