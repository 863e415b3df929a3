"""``python scene.py``: build a scenario's scene, write its pictures, arrays and summary."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from windplan.geometry.plots import plot_heightmap, plot_scene_3d
from windplan.geometry.rotation import to_model_frame
from windplan.tasks.scenes import build_scene, corridor_of

log = logging.getLogger(__name__)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Build the scene of ``cfg.scenario`` and write into ``cfg.paths.output_dir``:

    ``heightmap.png`` (top-down heights, with the corridor), ``scene3d.png`` (3D view),
    ``scene.npz`` (occupancy and signed distance [m], world frame or the model frame of
    ``wind_from_deg``) and ``summary.json``. Returns the summary.
    """
    spec = OmegaConf.to_container(cfg.scenario, resolve=True)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene = build_scene(spec)
    wind_from = cfg.wind_from_deg if cfg.wind_from_deg is not None else spec.get("wind_from_deg", 270.0)
    corridor = corridor_of(spec)
    if scene.rotation_deg == 0.0 and wind_from != 270.0:
        scene = to_model_frame(scene, wind_from)
        corridor = None  # the corridor is drawn in the world frame only
    sdf = scene.sdf()
    plot_heightmap(scene, out / "heightmap.png", corridor=corridor)
    plot_scene_3d(scene, out / "scene3d.png")
    np.savez_compressed(out / "scene.npz", occupancy=scene.occupancy, sdf=sdf, dx=scene.dx,
                        origin=np.asarray(scene.origin), rotation_deg=scene.rotation_deg)
    summary = scene.summary() | {"sdf_range_m": [float(sdf.min()), float(sdf.max())]}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    log.info("scene %s: %s cells at %g m, %d solid, plan-area fraction %.3f, outputs in %s",
             scene.name, "x".join(map(str, scene.shape)), scene.dx, summary["solid_cells"],
             summary["plan_area_fraction"], out)
    return summary
