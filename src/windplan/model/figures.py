"""Pictures of a prediction: target, prediction and error of speed and TKE on two slices."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def prediction_figure(target: np.ndarray, pred: np.ndarray, fluid: np.ndarray, dx: float,
                      title: str = "", z_index: int | None = None) -> Figure:
    """A 3 x 4 grid of slices: rows target / prediction / |error|; columns |U| and k at a
    horizontal slice (``z_index``, default a quarter of the height: pedestrian-to-roof
    level, where drones fly) and at the vertical mid-plane ``y = ny / 2``.

    Parameters
    ----------
    target, pred
        ``(4, nx, ny, nz)`` u, v, w [m/s], k [m^2/s^2] (model or world frame).
    fluid
        ``(nx, ny, nz)`` bool; other cells are blanked.
    dx
        Grid spacing [m] (for the axes).
    """
    nx, ny, nz = fluid.shape
    k = nz // 4 if z_index is None else z_index
    j = ny // 2
    speed = lambda f: np.linalg.norm(f[:3], axis=0)
    quantities = [("|U| [m/s]", speed(target), speed(pred)), ("k [m²/s²]", target[3], pred[3])]
    fig = Figure(figsize=(16, 9), layout="constrained")
    axes = fig.subplots(3, 4)
    for q, (name, t, p) in enumerate(quantities):
        t = np.where(fluid, t, np.nan)
        p = np.where(fluid, p, np.nan)
        err = np.abs(p - t)
        vmax = float(np.nanmax(t)) if np.isfinite(np.nanmax(t)) else 1.0
        for s, (cut, extent, xlabel, ylabel, where) in enumerate([
            (lambda a: a[:, :, k].T, (0, nx * dx, 0, ny * dx), "x [m]", "y [m]", f"z = {(k + 0.5) * dx:.0f} m"),
            (lambda a: a[:, j, :].T, (0, nx * dx, 0, nz * dx), "x [m]", "z [m]", f"y = {(j + 0.5) * dx:.0f} m"),
        ]):
            col = 2 * q + s
            for row, (label, arr, vmin_, vmax_, cmap) in enumerate([
                ("target", t, 0.0, vmax, "viridis"), ("prediction", p, 0.0, vmax, "viridis"),
                ("|error|", err, 0.0, max(vmax * 0.25, 1e-9), "magma")]):
                ax = axes[row, col]
                im = ax.imshow(cut(arr), origin="lower", extent=extent, vmin=vmin_, vmax=vmax_, cmap=cmap,
                               aspect="auto")
                ax.set_title(f"{name} {label}, {where}", fontsize=8)
                ax.set_xlabel(xlabel, fontsize=7)
                ax.set_ylabel(ylabel, fontsize=7)
                fig.colorbar(im, ax=ax, shrink=0.8)
    if title:
        fig.suptitle(title)
    return fig


def figure_to_array(fig: Figure) -> np.ndarray:
    """RGB ``(H, W, 3)`` uint8 pixels of a figure (for loggers that take images)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
