"""Figures of plans: the challenge field at the corridor floor with the paths, a side view, the no-fly map."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from windplan.conventions import cell_centre
from windplan.geometry.scene import Box, Scene
from windplan.planning.plan import Plan
from windplan.plotting import pyplot

COLOURS = {"surrogate": "tab:blue", "cfd": "tab:green", "naive": "tab:red"}


def _outline(ax, lo: Sequence[float], hi: Sequence[float], axes: tuple[int, int]) -> None:
    a, b = axes
    ax.plot([lo[a], hi[a], hi[a], lo[a], lo[a]], [lo[b], lo[b], hi[b], hi[b], lo[b]], "w--", lw=1.0, label="corridor")


def plot_plans(scene: Scene, corridor: Box | None, plans: Sequence[tuple[str, Plan]], challenge: np.ndarray,
               challenge_label: str, no_fly: np.ndarray, out_dir: str | Path, *,
               local_origin: tuple[float, float] | None = None, place: str | None = None) -> list[Path]:
    """Write ``plans_top.png``, ``plans_side.png`` and ``no_fly.png`` into ``out_dir``.

    ``challenge`` and ``no_fly`` are ``(nx, ny, nz)`` on ``scene``'s grid; buildings (infinite
    challenge) are drawn grey. The top view slices at the corridor floor (or the start's height
    without a corridor), as the paper's figure does; the side view is the plane y = mean of the paths.

    ``local_origin`` (x, y) [m, scene coordinates] is drawn as (0, 0): a map tile's figures
    are in metres east and north of its centre instead of UTM; ``place`` (e.g. the tile
    centre's lon / lat) is added to the titles.
    """
    plt = pyplot()
    out = Path(out_dir)
    if local_origin is not None:
        shift = np.array([local_origin[0], local_origin[1], 0.0])
        scene = scene.with_occupancy(scene.occupancy, origin=tuple(np.asarray(scene.origin) - shift))
        corridor = None if corridor is None else Box(tuple(np.subtract(corridor.lo, shift)),
                                                     tuple(np.subtract(corridor.hi, shift)))
        plans = [(source, _shifted(plan, shift)) for source, plan in plans]
    words = ("x east of the tile centre [m]", "y north of the tile centre [m]", "z above ground [m]") \
        if local_origin is not None else ("x [m]", "y [m]", "z [m]")
    where = f"\n{place}" if place else ""
    ox, oy, oz = scene.origin
    ex, ey, ez = scene.extent
    z_floor = corridor.lo[2] if corridor is not None else float(plans[0][1].start[2])
    y_mid = float(np.mean([p.trajectory.sample(0.05)[1][:, 1].mean() for _, p in plans]))
    _, j, k = scene.index_of((ox + ex / 2, y_mid, z_floor))
    field = np.where(np.isfinite(challenge), challenge, np.nan)
    vmax = np.nanpercentile(field, 99.5)
    paths = []
    views = [("plans_top.png", field[:, :, k], scene.occupancy[:, :, k], (ox, ox + ex, oy, oy + ey), (0, 1),
              f"{challenge_label} at z = {float(cell_centre(k, oz, scene.dx)):.2f} m (corridor floor)"),
             ("plans_side.png", field[:, j, :], scene.occupancy[:, j, :], (ox, ox + ex, oz, oz + ez), (0, 2),
              f"{challenge_label} at y = {float(cell_centre(j, oy, scene.dx)):.2f} m")]
    for name, cut, solid, extent, axes, title in views:
        fig, ax = plt.subplots(figsize=(8, 8 * (extent[3] - extent[2]) / (extent[1] - extent[0]) + 1.2),
                               constrained_layout=True)
        im = ax.imshow(cut.T, origin="lower", extent=extent, cmap="viridis", vmax=vmax, interpolation="nearest")
        ax.imshow(np.ma.masked_where(~solid, solid).T, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=1.5,
                  interpolation="nearest")
        fig.colorbar(im, ax=ax, label="flight challenge F", shrink=0.8)
        if corridor is not None:
            _outline(ax, corridor.lo, corridor.hi, axes)
        for source, plan in plans:
            _, pos = plan.trajectory.sample(0.02)
            ax.plot(pos[:, axes[0]], pos[:, axes[1]], color=COLOURS.get(source, "k"), lw=2, label=f"{source} plan")
            ax.plot(*plan.waypoints[:, list(axes)].T, "o", color=COLOURS.get(source, "k"), ms=3)
        ax.plot(*plans[0][1].start[list(axes)], "w^", ms=9, label="start")
        ax.plot(*plans[0][1].goal[list(axes)], "w*", ms=12, label="goal")
        ax.set(xlabel=words[axes[0]], ylabel=words[axes[1]], title=f"{scene.name}: {title}{where}")
        ax.legend(loc="upper right", fontsize=8)
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        paths.append(out / name)
    fig, ax = plt.subplots(figsize=(8, 8 * ey / ex + 1.2), constrained_layout=True)
    layers = no_fly & ~scene.occupancy
    if corridor is not None:
        z = scene.axis_centres(2)
        layers = layers & ((z >= corridor.lo[2]) & (z <= corridor.hi[2]))[None, None, :]
    ax.imshow(layers.mean(axis=2).T, origin="lower", extent=(ox, ox + ex, oy, oy + ey), cmap="Reds", vmin=0, vmax=1,
              interpolation="nearest")
    ax.imshow(np.ma.masked_where(~scene.occupancy.any(axis=2), scene.occupancy.any(axis=2)).T, origin="lower",
              extent=(ox, ox + ex, oy, oy + ey), cmap="Greys", vmin=0, vmax=1.5, interpolation="nearest")
    if corridor is not None:
        _outline(ax, corridor.lo, corridor.hi, (0, 1))
    for source, plan in plans:
        _, pos = plan.trajectory.sample(0.02)
        ax.plot(pos[:, 0], pos[:, 1], color=COLOURS.get(source, "k"), lw=1.5, label=f"{source} plan")
    ax.set(xlabel=words[0], ylabel=words[1],
           title=f"{scene.name}: no-fly zone (share of the corridor's height that is forbidden){where}")
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(out / "no_fly.png", dpi=110)
    plt.close(fig)
    paths.append(out / "no_fly.png")
    return paths


def _shifted(plan: Plan, shift: np.ndarray) -> Plan:
    """The plan moved by ``-shift`` [m] (for drawing only: the spline's coefficients are positions)."""
    from dataclasses import replace

    from scipy.interpolate import BSpline

    sp = plan.trajectory.spline
    traj = replace(plan.trajectory, spline=BSpline(sp.t, np.asarray(sp.c) - shift, sp.k),
                   waypoints=plan.trajectory.waypoints - shift)
    return replace(plan, start=plan.start - shift, goal=plan.goal - shift, waypoints=plan.waypoints - shift,
                   trajectory=traj, origin=plan.origin - shift)
