"""The paired statistics of a study: per scene group and plan, against the naive plan of the same missions."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from windplan.study.plans import PLANS

#: Paired mean displacements closer than this [m] are a tie (the same path flown with the same seed).
TIE_M = 1e-4
#: The columns of :func:`paired_rows`, trial means per plan.
PAIRED = ("mean_displacement_m", "mean_angular_velocity_rad_s", "contacts", "duration_s")


def bootstrap_mean_ci(values: np.ndarray, *, seed: int = 0, draws: int = 10_000) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean of ``values``."""
    v = np.asarray(values, float)
    rng = np.random.default_rng(seed)
    means = v[rng.integers(len(v), size=(draws, len(v)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def paired_rows(records: Iterable[dict[str, Any]], label: str, random_only: bool = True) -> np.ndarray:
    """``(n, 2, 4)``: per mission (naive, ``label``) x (displacement, |omega|, contacts, time), trial means,
    over the missions where both plans exist and every flight completed."""
    rows = []
    for r in records:
        if random_only and r["mission"] == "default":
            continue
        pair = [r["plans"].get("naive"), r["plans"].get(label)]
        if any(p is None or "error" in p or not all(f["completed"] for f in p["flights"]) for p in pair):
            continue
        rows.append([[np.mean([f[k] for f in p["flights"]]) for k in PAIRED] for p in pair])
    return np.asarray(rows, float).reshape(-1, 2, 4)


def failed(plan: dict[str, Any] | None) -> bool:
    """A plan that was flown and did not complete every flight (a fail-safe: geofence, lost tracking)."""
    return plan is not None and "error" not in plan and not all(f["completed"] for f in plan["flights"])


def summarise_study(records: list[dict[str, Any]], groups: dict[str, Sequence[str]]) -> dict[str, Any]:
    """Per group of scenes and plan: means, win rate vs naive, paired difference with its 95 % interval.

    The paired statistics are over the missions where both plans completed every flight;
    ``failed`` and ``naive_failed`` count the missions where a fail-safe ended a flight (the
    geofence, the corridor grown by its margin) and ``refused`` those the planner refused.
    """
    out: dict[str, Any] = {}
    labels = [p[0] for p in PLANS if any(p[0] in r["plans"] for r in records)]
    for group, names in groups.items():
        rs = [r for r in records if r["scene"] in names]
        res: dict[str, Any] = {}
        for label in labels:
            if label == "naive":
                continue
            rows = paired_rows(rs, label)
            if len(rows) == 0:
                continue
            naive, plan = rows[:, 0], rows[:, 1]
            diff = plan[:, 0] - naive[:, 0]
            randoms = [r for r in rs if r["mission"] != "default"]
            refused = sum(1 for r in randoms if "error" in r["plans"].get(label, {}))
            res[label] = {
                "missions": len(rows), "refused": refused,
                "failed": sum(1 for r in randoms if failed(r["plans"].get(label))),
                "naive_failed": sum(1 for r in randoms if failed(r["plans"].get("naive"))),
                "naive_mean_displacement_m": float(naive[:, 0].mean()),
                "mean_displacement_m": float(plan[:, 0].mean()),
                "relative_change": float(plan[:, 0].mean() / naive[:, 0].mean() - 1.0),
                "mean_difference_m": float(diff.mean()), "difference_ci95_m": bootstrap_mean_ci(diff),
                "win_rate": float(np.mean(diff < -TIE_M)), "tie_rate": float(np.mean(np.abs(diff) <= TIE_M)),
                "naive_mean_angular_velocity_rad_s": float(naive[:, 1].mean()),
                "mean_angular_velocity_rad_s": float(plan[:, 1].mean()),
                "naive_contacts": int(naive[:, 2].sum()), "contacts": int(plan[:, 2].sum()),
                "naive_mean_flight_time_s": float(naive[:, 3].mean()), "mean_flight_time_s": float(plan[:, 3].mean()),
                "flight_time_ratio": float(plan[:, 3].mean() / naive[:, 3].mean()),
            }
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
                             "trials": len(p["flights"]), "contacts": int(sum(f["contacts"] for f in p["flights"]))}
                     for label, p in r["plans"].items() if "error" not in p}
        for r in records if r["mission"] == "default"}
    return out


def scene_groups(scenes: Sequence[str]) -> dict[str, list[str]]:
    """The groups a study is summarised over: the procedural scenes together (if any), all, and each scene."""
    procedural = [s for s in scenes if s.count("-") >= 2]
    groups = {"all": list(scenes), **{s: [s] for s in scenes}}
    return {"held-out procedural": procedural, **groups} if procedural else groups
