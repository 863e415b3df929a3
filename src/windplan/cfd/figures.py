"""Pictures of a flow field: horizontal and vertical slices of speed and TKE (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from windplan.conventions import cell_centre
from windplan.geometry.scene import Scene
from windplan.plotting import pyplot


def plot_flow_slices(fields: np.ndarray, scene: Scene, path: str | Path, height: float | None = None,
                     title: str = "") -> Path:
    """Write a 2 x 2 figure: speed |u| [m/s] and TKE k [m^2/s^2] at one height and on the mid-y plane.

    ``fields`` is ``(4, nx, ny, nz)`` (u, v, w, k) on ``scene``'s grid; ``height`` [m above ground]
    defaults to a third of the domain height. Buildings are drawn grey.
    """
    plt = pyplot()

    path = Path(path)
    speed = np.linalg.norm(fields[:3], axis=0)
    k = fields[3]
    nz = scene.shape[2]
    kz = min(nz - 1, int((height if height is not None else scene.extent[2] / 3) / scene.dx))
    jy = scene.shape[1] // 2
    ex, ey, ez = scene.extent
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for col, (data, label) in enumerate(((speed, "|u| [m/s]"), (k, "k [m²/s²]"))):
        for row, (cut, solid, extent, xlabel, ylabel, name) in enumerate((
            (data[:, :, kz], scene.occupancy[:, :, kz], (0, ex, 0, ey), "x [m]", "y [m]",
             f"z = {float(cell_centre(kz, 0.0, scene.dx)):.2f} m"),
            (data[:, jy, :], scene.occupancy[:, jy, :], (0, ex, 0, ez), "x [m]", "z [m]",
             f"y = {float(cell_centre(jy, 0.0, scene.dx)):.2f} m"),
        )):
            ax = axes[row, col]
            im = ax.imshow(np.ma.masked_where(solid, cut).T, origin="lower", extent=extent, cmap="magma",
                           interpolation="nearest")
            ax.imshow(np.ma.masked_where(~solid, solid).T, origin="lower", extent=extent, cmap="Greys",
                      vmin=0, vmax=2, interpolation="nearest")
            ax.set(xlabel=xlabel, ylabel=ylabel, title=f"{label} at {name}")
            fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle(title or scene.name)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
