"""The paper's two flight figures: flown extent over the challenge field, and cumulative scores.

``flights_top.png``
    The challenge field sliced at the flights' mean target height, buildings grey, each
    source's target path and the extent of its flown positions over all trials: the union,
    over consecutive log samples, of the convex hulls of all trials' positions at those two
    samples (the band the vehicle occupied), contacts marked ``x``.
``flights_cumulative.png``
    Cumulative displacement [m s], angular velocity [rad] and flight challenge against flight
    time: the mean over trials as a line, the range over trials shaded.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from windplan.conventions import cell_centre, cell_index
from windplan.errors import plural
from windplan.flight.log import FlightLog
from windplan.flight.score import cumulative
from windplan.planning import Plan
from windplan.planning.figures import COLOURS
from windplan.plotting import pyplot


def flown_extent(logs: Sequence[FlightLog]):
    """Shapely polygon of the horizontal band the trials' positions swept (see the module docstring)."""
    from shapely import MultiPoint, union_all

    n = min(len(log) for log in logs)
    xy = np.stack([log.position[:n, :2] for log in logs])  # (trials, n, 2)
    hulls = [MultiPoint(np.concatenate([xy[:, i], xy[:, i + 1]])).convex_hull.buffer(0.005) for i in range(n - 1)]
    return union_all(hulls)


def plot_flights(challenge: np.ndarray, occupancy: np.ndarray, dx: float, origin: np.ndarray,
                 flights: Mapping[str, tuple[Plan, Sequence[FlightLog]]], out_dir: str | Path,
                 title: str = "") -> list[Path]:
    """Write ``flights_top.png`` and ``flights_cumulative.png`` into ``out_dir``; returns their paths.

    ``flights`` maps a source name (surrogate, cfd, naive, ...) to its plan and the logs of its trials.
    """
    plt = pyplot()
    out = Path(out_dir)
    origin = np.asarray(origin, float)
    nx, ny, _nz = challenge.shape
    z_mean = float(np.mean([log.target[:, 2].mean() for _, logs in flights.values() for log in logs]))
    k = int(cell_index((origin[0], origin[1], z_mean), origin, dx, challenge.shape)[2])
    extent = (origin[0], origin[0] + nx * dx, origin[1], origin[1] + ny * dx)
    field = np.where(np.isfinite(challenge[:, :, k]), challenge[:, :, k], np.nan)
    fig, ax = plt.subplots(figsize=(9, 9 * ny / nx + 1.2), constrained_layout=True)
    im = ax.imshow(field.T, origin="lower", extent=extent, cmap="viridis", interpolation="nearest",
                   vmax=np.nanpercentile(field, 99.5))
    solid = occupancy[:, :, k]
    ax.imshow(np.ma.masked_where(~solid, solid).T, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=1.5,
              interpolation="nearest")
    fig.colorbar(im, ax=ax, label="flight challenge F (CFD)", shrink=0.8)
    for source, (plan, logs) in flights.items():
        colour = COLOURS.get(source, "k")
        band = flown_extent(logs)
        for poly in getattr(band, "geoms", [band]):
            ax.fill(*poly.exterior.xy, color=colour, alpha=0.45, lw=0)
        _, pos = plan.target.sample(0.02)  # the path the flight is judged against (not a compensated command)
        ax.plot(pos[:, 0], pos[:, 1], color="w", lw=2.5, ls="-")
        ax.plot(pos[:, 0], pos[:, 1], color=colour, lw=1.5, ls="--", label=f"{source}: target")
        ax.plot([], [], color=colour, lw=6, alpha=0.35, label=f"{source}: flown, {plural(len(logs), 'trial')} (band: their extent)")
        for log in logs:
            ax.plot(log.position[:, 0], log.position[:, 1], color=colour, lw=0.8, alpha=0.9)
            for ev in log.events_of("contact"):
                ax.plot(ev["position"][0], ev["position"][1], "x", color="w", ms=9, mew=2)
    ax.set(xlabel="x [m]", ylabel="y [m]", xlim=extent[:2], ylim=extent[2:],
           title=f"{title}flown extent at z = {float(cell_centre(k, origin[2], dx)):.2f} m (x: contact)")
    ax.legend(loc="upper right", fontsize=8)
    top = out / "flights_top.png"
    fig.savefig(top, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    labels = {"displacement": "cumulative displacement [m s]", "angular_velocity": "cumulative |angular velocity| [rad]",
              "challenge": "cumulative flight challenge [m x F]"}
    for source, (_, logs) in flights.items():
        curves = [cumulative(log, challenge, dx, origin) for log in logs]
        n = min(len(c["t"]) for c in curves)
        t = curves[0]["t"][:n]
        for ax, key in zip(axes, labels):
            values = np.stack([c[key][:n] for c in curves])
            ax.plot(t, values.mean(axis=0), color=COLOURS.get(source, "k"), label=source)
            ax.fill_between(t, values.min(axis=0), values.max(axis=0), color=COLOURS.get(source, "k"), alpha=0.25)
    for ax, key in zip(axes, labels):
        ax.set(xlabel="flight time [s]", ylabel=labels[key])
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"{title}cumulative scores (line: mean over trials, band: range)")
    cum = out / "flights_cumulative.png"
    fig.savefig(cum, dpi=110)
    plt.close(fig)
    return [top, cum]
