import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from PIL import Image

from windplan.geometry import GeometryError
from windplan.geometry.scenario import build_scene
from windplan.tasks.scene import run

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def _compose(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="scene", overrides=overrides)


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_scene_task_writes_pictures_arrays_and_summary(tmp_path, scenario):
    cfg = _compose([f"scenario={scenario}", "scenario.dx=0.1", f"paths.output_dir={tmp_path}"])
    summary = run(cfg)
    for name in ("heightmap.png", "scene3d.png"):
        with Image.open(tmp_path / name) as im:
            assert im.size[0] > 300 and im.size[1] > 300
            assert len(np.unique(np.asarray(im.convert("RGB")).reshape(-1, 3), axis=0)) > 20  # a real picture, not a blank canvas
    arrays = np.load(tmp_path / "scene.npz")
    assert arrays["occupancy"].shape == (50, 30, 30) and arrays["sdf"].dtype == np.float32
    assert (arrays["sdf"][arrays["occupancy"]] < 0).all()
    assert json.loads((tmp_path / "summary.json").read_text())["solid_cells"] == summary["solid_cells"] > 0


def test_scene_task_rotates_into_the_model_frame(tmp_path):
    cfg = _compose(["scenario=scenario1", "scenario.dx=0.1", "wind_from_deg=180", f"paths.output_dir={tmp_path}"])
    assert run(cfg)["rotation_deg"] == 90.0


def test_scenario_configs_carry_corridors_inside_their_domains():
    for name in ("scenario1", "scenario2"):
        cfg = _compose([f"scenario={name}", "paths.output_dir=unused"])
        scene = build_scene(cfg.scenario)
        domain = scene.bounds
        lo, hi = np.array(cfg.scenario.corridor.lo), np.array(cfg.scenario.corridor.hi)
        assert (lo >= domain.lo).all() and (hi <= domain.hi).all()
        for point in (cfg.scenario.start, cfg.scenario.goal):
            assert ((np.array(point) >= lo) & (np.array(point) <= hi)).all()
            assert not scene.occupancy[scene.index_of(tuple(point))]


def test_unknown_scenario_kind_is_refused():
    with pytest.raises(GeometryError, match="unknown scenario kind"):
        build_scene({"kind": "lidar"})


@pytest.mark.parametrize("city", ["helsinki", "kotka"])
def test_scene_task_cuts_a_real_osm_tile(tmp_path, city):
    cfg = _compose([f"scenario={city}", "scenario.dx=8.0", "scenario.shape=[96,96,20]", f"paths.output_dir={tmp_path}"])
    summary = run(cfg)
    assert summary["crs"] == "EPSG:32635" and summary["shape"] == [96, 96, 20]
    assert summary["solid_cells"] > 0 and 0.02 < summary["plan_area_fraction"] < 0.5
    assert summary["source"]["n_buildings"] > 10
    rotated = run(_compose([f"scenario={city}", "scenario.dx=8.0", "scenario.shape=[96,96,20]", "wind_from_deg=180",
                            f"paths.output_dir={tmp_path / 'rotated'}"]))
    assert rotated["rotation_deg"] == 90.0
    assert rotated["solid_cells"] == pytest.approx(summary["solid_cells"], rel=0.05)


def test_scene_task_lists_the_densest_tiles(tmp_path):
    result = run(_compose(["scenario=kotka", "list_tiles=true", "top_tiles=4", f"paths.output_dir={tmp_path}"]))
    fractions = [t["plan_area_fraction"] for t in result["tiles"]]
    assert len(fractions) == 4 and fractions == sorted(fractions, reverse=True) and result["candidates"] >= 4
    assert json.loads((tmp_path / "tiles.json").read_text())["tiles"] == result["tiles"]
    with pytest.raises(GeometryError, match="needs an OSM scenario"):
        run(_compose(["scenario=scenario1", "list_tiles=true", f"paths.output_dir={tmp_path}"]))
