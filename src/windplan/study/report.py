"""The study's report: its Markdown tables and its figure (paired scatter and the CDF of the differences)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from windplan.study.plans import PLANS
from windplan.study.statistics import paired_rows


def markdown(summary: dict[str, Any]) -> str:
    """The study's tables: paired results per scene group, then the scenarios' default missions."""
    lines = [("| scenes | plan | missions | mean displacement [cm] (naive) | change | paired diff [cm] (95 % CI) "
             "| win rate (ties) | mean abs(omega) [rad/s] (naive) | contacts (naive) | flight time [s] (naive) "
              "| fail-safes (naive) |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for group, res in summary.items():
        if group == "default_missions":
            continue
        for label, s in res.items():
            if label == "surrogate_keeps":
                continue
            lo, hi = s["difference_ci95_m"]
            lines.append(
                f"| {group} | {label} | {s['missions']} | {100 * s['mean_displacement_m']:.2f} "
                f"({100 * s['naive_mean_displacement_m']:.2f}) | {100 * s['relative_change']:+.1f} % "
                f"| {100 * s['mean_difference_m']:+.2f} ({100 * lo:+.2f}, {100 * hi:+.2f}) | {100 * s['win_rate']:.0f} % ({100 * s['tie_rate']:.0f} %) "
                f"| {s['mean_angular_velocity_rad_s']:.3f} ({s['naive_mean_angular_velocity_rad_s']:.3f}) "
                f"| {s['contacts']} ({s['naive_contacts']}) | {s['mean_flight_time_s']:.1f} "
                f"({s['naive_mean_flight_time_s']:.1f}) | {s['failed']} ({s['naive_failed']}) |")
        if res.get("surrogate_keeps") is not None:
            lines.append(f"| {group} | surrogate keeps | | {100 * res['surrogate_keeps']:.0f} % of the vehicle CFD "
                         f"plans' improvement | | | | | | | |")
    if summary.get("default_missions"):
        lines += ["", "| scenario default mission | plan | mean displacement [cm] | trials | contacts | naive / plan |",
                  "|---|---|---|---|---|---|"]
        for scene, plans in summary["default_missions"].items():
            naive = plans.get("naive", {}).get("mean_displacement_m")
            for label, s in plans.items():
                ratio = f"{naive / s['mean_displacement_m']:.2f}" if naive else "-"
                lines.append(f"| {scene} | {label} | {100 * s['mean_displacement_m']:.2f} ± {100 * s['std_m']:.2f} "
                             f"| {s['trials']} | {s['contacts']} | {ratio} |")
    return "\n".join(lines)


def plot_study(records: list[dict[str, Any]], groups: dict[str, Sequence[str]], path: Path) -> None:
    """Paired scatter (naive vs each plan, per mission) and the CDF of the paired differences."""
    from windplan.plotting import pyplot

    plt = pyplot()
    labels = [p[0] for p in PLANS[1:] if any(p[0] in r["plans"] for r in records)]
    fig, axes = plt.subplots(len(groups), 2, figsize=(10, 4.2 * len(groups)), squeeze=False)
    for (group, names), (scatter, cdf) in zip(groups.items(), axes, strict=True):
        rs = [r for r in records if r["scene"] in names]
        top = 0.0
        for label in labels:
            rows = paired_rows(rs, label)
            if len(rows) == 0:
                continue
            scatter.scatter(100 * rows[:, 0, 0], 100 * rows[:, 1, 0], s=12, alpha=0.7, label=label)
            top = max(top, 100 * rows[:, :, 0].max())
            diff = np.sort(100 * (rows[:, 1, 0] - rows[:, 0, 0]))
            cdf.step(diff, np.arange(1, len(diff) + 1) / len(diff), where="post", label=label)
        scatter.plot([0, top], [0, top], "k--", lw=0.8)
        scatter.set(xlabel="naive: mean displacement [cm]", ylabel="plan: mean displacement [cm]", title=group)
        cdf.axvline(0.0, color="k", lw=0.8)
        cdf.set(xlabel="plan - naive: mean displacement [cm]", ylabel="fraction of missions", title=f"{group}: CDF")
        scatter.legend(fontsize=8)
        cdf.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
