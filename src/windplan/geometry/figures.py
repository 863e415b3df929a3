"""Pictures of a scene: a top-down height map and a 3D view (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from windplan.geometry.scene import Box, Scene
from windplan.plotting import pyplot


def _axis_offset(scene: Scene) -> tuple[np.ndarray, str]:
    """Map scenes are drawn in metres from their origin (UTM coordinates are 10^6 m large)."""
    if scene.crs is None:
        return np.zeros(3), ""
    x0, y0, _ = scene.origin
    return np.array([x0, y0, 0.0]), f" from ({x0:.0f}, {y0:.0f}) {scene.crs}"


def plot_heightmap(scene: Scene, path: str | Path, corridor: Box | None = None) -> Path:
    """Write a top-down map of building heights [m] (PNG), with an optional corridor outline.

    Axes are the scene's own x and y [m] (model frame when ``scene.rotation_deg != 0``),
    counted from the origin for map scenes.
    """
    plt = pyplot()
    path = Path(path)
    offset, note = _axis_offset(scene)
    x0, y0, _ = np.asarray(scene.origin) - offset
    ex, ey, _ = scene.extent
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * ey / ex + 0.8), constrained_layout=True)
    heights = np.ma.masked_equal(scene.heightmap(), 0.0)
    im = ax.imshow(heights.T, origin="lower", extent=(x0, x0 + ex, y0, y0 + ey), cmap="viridis",
                   interpolation="nearest", vmin=0.0, vmax=max(float(heights.max() or 0.0), scene.dx))
    ax.set_facecolor("#f2f2f2")
    fig.colorbar(im, ax=ax, label="building height [m]", shrink=0.8)
    if corridor is not None:
        (cx0, cy0, _), (cx1, cy1, _) = np.asarray(corridor.lo) - offset, np.asarray(corridor.hi) - offset
        ax.plot([cx0, cx1, cx1, cx0, cx0], [cy0, cy0, cy1, cy1, cy0], "r--", lw=1.2, label="corridor")
        ax.legend(loc="upper right")
    frame = f", model frame {scene.rotation_deg:.0f}°" if scene.rotation_deg else ""
    ax.set(xlabel=f"x [m]{note}", ylabel="y [m]", title=f"{scene.name}: heights, dx = {scene.dx:g} m{frame}")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _coarsen(occupancy: np.ndarray, max_cells: int) -> tuple[np.ndarray, int]:
    """Max-pool occupancy by an integer factor so that no axis exceeds ``max_cells``."""
    factor = max(1, int(np.ceil(max(occupancy.shape) / max_cells)))
    if factor == 1:
        return occupancy, 1
    padded = [int(np.ceil(n / factor)) * factor for n in occupancy.shape]
    grid = np.zeros(padded, dtype=bool)
    grid[tuple(slice(0, n) for n in occupancy.shape)] = occupancy
    nx, ny, nz = (n // factor for n in padded)
    return grid.reshape(nx, factor, ny, factor, nz, factor).any(axis=(1, 3, 5)), factor


def plot_scene_3d(scene: Scene, path: str | Path, max_cells: int = 64) -> Path:
    """Write a 3D voxel view of the buildings (PNG), coarsened to at most ``max_cells`` per axis.

    Coarsening keeps a coarse cell solid when any fine cell in it is (drawing 10^6 voxels
    would take minutes); the title states the factor.
    """
    plt = pyplot()
    path = Path(path)
    occ, factor = _coarsen(scene.occupancy, max_cells)
    step = scene.dx * factor
    offset, note = _axis_offset(scene)
    origin = np.asarray(scene.origin) - offset
    edges = [origin[a] + np.arange(occ.shape[a] + 1) * step for a in range(3)]
    X, Y, Z = np.meshgrid(*edges, indexing="ij")
    fig = plt.figure(figsize=(7, 6), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    if occ.any():
        heights = Z[:-1, :-1, :-1] + step
        colours = plt.get_cmap("viridis")(heights / max(heights[occ].max(), 1e-9))
        ax.voxels(X, Y, Z, occ, facecolors=colours, edgecolor="none")
    ex, ey, ez = scene.extent
    ax.set_box_aspect((ex, ey, ez))
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", xlim=(origin[0], origin[0] + ex),
           ylim=(origin[1], origin[1] + ey), zlim=(origin[2], origin[2] + ez))
    coarse = f" (voxels {step:g} m)" if factor > 1 else ""
    ax.set_title(f"{scene.name}{coarse}{note}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
