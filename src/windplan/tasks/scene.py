"""``python scene.py``: build a scenario's scene, write its pictures, arrays and summary."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from windplan.geometry import GeometryError
from windplan.geometry.figures import plot_heightmap, plot_scene_3d
from windplan.geometry.rotation import flow_angle_deg
from windplan.geometry.scenario import build_scene, corridor_of, osm_load_options

log = logging.getLogger(__name__)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Build the scene of ``cfg.scenario`` and write into ``cfg.paths.output_dir``:

    ``heightmap.png`` (top-down heights, with the corridor), ``scene3d.png`` (3D view),
    ``scene.npz`` (occupancy and signed distance [m], world frame or the model frame of
    ``wind_from_deg``) and ``summary.json``. Returns the summary.
    """
    spec = OmegaConf.to_container(cfg.scenario, resolve=True, throw_on_missing=True)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.list_tiles:
        return _list_tiles(spec, out, cfg.top_tiles)
    wind_from = cfg.wind_from_deg if cfg.wind_from_deg is not None else spec.get("wind_from_deg", 270.0)
    rotated = flow_angle_deg(wind_from) != 0.0
    scene = build_scene(spec, wind_from_deg=wind_from if rotated else None)
    corridor = None if rotated else corridor_of(spec)  # the corridor is given in the world frame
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


def _list_tiles(spec: dict[str, Any], out: Path, top: int) -> dict[str, Any]:
    """Print and save (``tiles.json``) the densest candidate tiles of an OSM scenario's file."""
    if spec.get("kind") != "osm":
        raise GeometryError(f"list_tiles needs an OSM scenario, not kind {spec.get('kind')!r}")
    from windplan.geometry.osm import load_buildings
    from windplan.geometry.tiles import list_tiles

    buildings, report = load_buildings(spec["file"], **osm_load_options(spec))
    tiles = list_tiles(buildings, spec["footprint"], extent=report.extent)
    rows = [{"centre": [round(c[0], 1), round(c[1], 1)], "plan_area_fraction": round(f, 4), "buildings": n}
            for c, f, n in tiles[:top]]
    log.info("%d candidate %g m tiles in %s (%s); densest first:", len(tiles), spec["footprint"], spec["file"], report.crs)
    for row in rows:
        log.info("  centre=[%.1f, %.1f]  plan-area fraction %.3f  %d buildings", *row["centre"],
                 row["plan_area_fraction"], row["buildings"])
    result = {"file": spec["file"], "crs": report.crs, "candidates": len(tiles), "tiles": rows,
              "report": report.as_dict()}
    (out / "tiles.json").write_text(json.dumps(result, indent=2, default=str))
    return result
