"""City planning from plan.py on a real OSM tile: the default corridor, start and goal, lon/lat end points,
the city surrogate (a tiny real 4 m checkpoint), map exports read back, and every refusal."""

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from windplan.geometry import Box, Scene
from windplan.geometry.frame import TileFrame
from windplan.geometry.scenario import build_scene
from windplan.geometry.tiles import xy_to_lonlat
from windplan.planning import ClearanceChecker, load_plan
from windplan.tasks import city
from windplan.tasks.plan import PlanTaskError, run

REPO = Path(__file__).resolve().parents[2]
CONF_DIR = REPO / "conf"
# The city grid at its real 4 m spacing (the checkpoint's), on a 256 m x 256 m x 64 m domain.
SMALL = ["scenario=helsinki", "scenario.shape=[64,64,16]", "scenario.footprint=200.0", "scenario.auto.ceiling_m=50.0",
         "scenario.auto.endpoint_inset_m=20.0"]


def _compose(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="plan", overrides=overrides)


def _plan(tmp_path, *overrides):
    out = tmp_path / "out"
    return out, _compose([*SMALL, f"paths.output_dir={out}", f"cfd_flow={tmp_path / 'none.h5'}", *overrides])


def _files(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir()) if path.exists() else []


@pytest.fixture(scope="module")
def tile() -> Scene:
    return build_scene(_compose([*SMALL, "paths.output_dir=unused"]).scenario)


def test_city_scenarios_name_the_city_model_and_the_paper_footprint():
    for name in ("helsinki", "kotka"):
        cfg = _compose([f"scenario={name}", "paths.output_dir=unused"])
        assert Path(cfg.checkpoint).name == "surrogate_city.pt" and cfg.source is None
        assert list(cfg.scenario.shape) == [256, 256, 32] and cfg.scenario.dx == 4.0 and cfg.scenario.clip
        assert cfg.scenario.footprint == 500.0
    assert Path(_compose(["paths.output_dir=unused"]).checkpoint).name == "surrogate_tunnel.pt"


def test_helsinki_plans_with_the_city_surrogate_by_default(tmp_path, tile, trained_checkpoint):
    out, cfg = _plan(tmp_path, f"checkpoint={trained_checkpoint}")
    rows = run(cfg)
    assert [r["source"] for r in rows] == ["surrogate", "naive"]
    frame = TileFrame.of(tile)
    checker = ClearanceChecker(tile.occupancy, tile.dx, tile.origin, cfg.scenario.clearance_m)
    for source in ("surrogate", "naive"):
        for suffix in (".json", ".csv", ".geojson", ".plan", ".waypoints"):
            assert (out / f"plan_{source}{suffix}").stat().st_size > 0
        plan = load_plan(out / f"plan_{source}.json")
        assert plan.provenance.tile_centre_lonlat == pytest.approx(frame.centre_lonlat)
        assert plan.limits["v_max"] == 5.0 and plan.poly4d == []
        # The default end points: 20 m inside the corridor's SW and NE corners at 20 m, on clear columns.
        assert np.abs(frame.to_local(plan.start) - [-80.0, -80.0, 20.0]).max() <= 2 * tile.dx
        assert np.abs(frame.to_local(plan.goal) - [80.0, 80.0, 20.0]).max() <= 2 * tile.dx
        for p in (plan.start, plan.goal):
            column = np.column_stack([np.full(20, p[0]), np.full(20, p[1]), np.linspace(2.0, p[2], 20)])
            assert checker.safe(column).all()
        # The mission flies the waypoint polyline: every segment keeps the clearance.
        assert all(checker.segment_safe(a, b) for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:]))
        assert plan.corridor.contains(plan.trajectory.sample(0.5)[1]).all()
        mission = json.loads((out / f"plan_{source}.plan").read_text())["mission"]
        takeoff = mission["items"][0]
        assert takeoff["command"] == 22 and takeoff["params"][4:6] == pytest.approx(
            xy_to_lonlat(plan.start[0], plan.start[1], tile.crs)[::-1], abs=1e-9)
        geo = json.loads((out / f"plan_{source}.geojson").read_text())
        assert geo["features"][0]["properties"]["source"] == source
    assert "plans_top.png" in _files(out) and "no_fly.png" in _files(out)


def test_default_end_points_take_the_nearest_clear_column():
    occ = np.zeros((30, 30, 10), dtype=bool)
    occ[:8, :8, :6] = True  # a 6 m block over the south-west corner
    scene = Scene(occ, dx=1.0)
    spec = {"auto": {"endpoint_altitude_m": 3.0, "endpoint_inset_m": 5.0}}
    start, goal = city.default_endpoints(spec, scene, Box((0, 0, 1), (30, 30, 8)), clearance_m=0.5, sdf=scene.sdf())
    # Columns at x or y = 8.5 are 0.5 m from the block, short of 0.5 + dx/2; (9.5, 4.5) and (4.5, 9.5) tie for the
    # nearest clear column to (5, 5): the lower index (4, 9) wins. The goal's four neighbours tie too.
    assert start.tolist() == [4.5, 9.5, 3.0] and goal.tolist() == [24.5, 24.5, 3.0]
    near = {"auto": {"endpoint_altitude_m": 3.0, "endpoint_inset_m": 2.0}}
    with pytest.raises(city.CityRequestError, match="no column of the corridor is clear"):
        city.default_endpoints(near, scene, Box((0, 0, 1), (9, 9, 8)), clearance_m=0.5, sdf=scene.sdf())


def test_lonlat_and_tile_local_end_points(tmp_path, tile):
    frame = TileFrame.of(tile)
    lon, lat = xy_to_lonlat(frame.centre_xy[0] - 60.0, frame.centre_xy[1] + 70.0, tile.crs)
    out, cfg = _plan(tmp_path, "source=naive", f"start_lonlat=[{lon},{lat},25.0]", "goal=[60.0,-70.0,30.0]")
    run(cfg)
    plan = load_plan(out / "plan_naive.json")
    assert np.abs(frame.to_local(plan.start) - [-60.0, 70.0, 25.0]).max() < 1e-6
    assert np.abs(frame.to_local(plan.goal) - [60.0, -70.0, 30.0]).max() < 1e-9


def _far_but_in_the_extract(tile):
    frame = TileFrame.of(tile)
    x, y = frame.centre_xy[0] + 300.0, frame.centre_xy[1]
    ext = frame.data_extent_xy
    assert ext[0] <= x <= ext[2] and ext[1] <= y <= ext[3]
    return xy_to_lonlat(x, y, tile.crs)


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"start_lonlat": [23.76, 61.50, 20.0]}, (r"start_lonlat \(23.760000, 61.500000\) lies outside the extract .*"
                                                  r"helsinki_centre.osm.pbf, which covers lon")),
        ({"goal_lonlat": "FAR"}, r"goal_lonlat .* outside this tile .* scenario.centre_lonlat="),
        ({"start_lonlat": [24.9, 60.1]}, r"start_lonlat must be three finite numbers \[lon, lat \[deg\], alt"),
        ({"start_lonlat": [24.9, 91.0, 20.0]}, r"start_lonlat: .*lat in \[-90, 90\]"),
        ({"start": [200.0, 0.0, 20.0]}, (r"start \(200.0, 0.0, 20.0\) m \(tile-local\) lies outside the tile: the tile "
                                        r"spans x in \[-128, 128\]")),
        ({"goal": [90.0, 0.0, 70.0]}, r"goal .* lies outside the tile"),
        ({"goal": [0.0, 110.0, 20.0]}, r"goal .* lies outside the corridor"),
        ({"goal": [0.0, 0.0, "high"]}, r"goal must be three finite numbers \[tile-local x, y, z in m\]"),
        ({"start": [0.0, 0.0, 20.0], "start_lonlat": [24.9, 60.1, 20.0]}, "not both"),
        ({"start": "SOLID"}, r"start \(.*\) m \(tile-local\) lies inside a building"),
    ],
)
def test_bad_city_end_points_are_refused_in_tile_local_terms(tile, given, message):
    frame = TileFrame.of(tile)
    spec = _compose([*SMALL, "paths.output_dir=unused"]).scenario
    box = city.corridor(spec, tile, frame)
    if given.get("goal_lonlat") == "FAR":  # inside the extract, 300 m east of the tile centre: outside the tile
        x, y = frame.centre_xy[0] + 300.0, frame.centre_xy[1]
        ext = frame.data_extent_xy
        assert ext[0] <= x <= ext[2] and ext[1] <= y <= ext[3]
        given = {"goal_lonlat": [*xy_to_lonlat(x, y, tile.crs), 20.0]}
    if given.get("start") == "SOLID":  # a building cell at 12-16 m, inside the corridor
        i, j = np.argwhere(tile.occupancy[:, :, 3])[0]
        given = {"start": frame.to_local(tile.cell_centre((i, j, 3))).tolist()}
    with pytest.raises(city.CityRequestError, match=message) as info:
        city.endpoints(spec, tile, box, 2.0, given)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["start_lonlat=[23.76,61.50,20.0]"], r"start_lonlat .* lies outside the extract"),
        (["scenario.auto.ceiling_m=80.0"], r"auto.ceiling_m <= the domain top \(64 m\)"),
        (["source=surrogate", "checkpoint=MISSING"], (r"no surrogate checkpoint at .*surrogate_city.pt: train one at 4 m "
                                                     r"cells with `python train.py experiment=city`.*source=naive")),
        (["source=surrogate", "checkpoint=TUNNEL"], (r"trained at 0.125 m cells but scene helsinki_centre "
                                                                  r"has 4 m cells")),
    ],
)
def test_bad_city_requests_fail_in_one_line_and_write_nothing(tmp_path, trained_checkpoint, overrides, message):
    from windplan.model import Surrogate, load_surrogate

    city_model = load_surrogate(trained_checkpoint)
    tunnel = Surrogate(city_model.net, city_model.stats, dx=0.125).save(tmp_path / "tunnel.pt")  # a tunnel spacing
    overrides = [o.replace("MISSING", str(tmp_path / "surrogate_city.pt")).replace("TUNNEL", str(tunnel))
                 for o in overrides]
    out, cfg = _plan(tmp_path, "source=naive", *overrides)
    with pytest.raises(PlanTaskError, match=message) as info:
        run(cfg)
    assert "\n" not in str(info.value)
    assert _files(out) == []


def test_wind_tunnel_scenes_write_no_map_files(tmp_path, caplog):
    out = tmp_path / "out"
    with caplog.at_level(logging.INFO, logger="windplan.tasks.city"):
        run(_compose(["source=naive", "scenario.dx=0.25", "planner.poly4d_error_m=0.05", f"paths.output_dir={out}",
                      f"cfd_flow={tmp_path / 'none.h5'}"]))
    assert not [f for f in _files(out) if f.endswith((".geojson", ".plan", ".waypoints"))]
    assert "no map CRS: no GeoJSON or ground-station mission" in caplog.text
    with pytest.raises(PlanTaskError, match="start_lonlat needs a map tile"):
        run(_compose(["source=naive", "scenario.dx=0.25", "start_lonlat=[24.9,60.1,1.0]",
                      f"paths.output_dir={tmp_path / 'other'}"]))


def test_plan_script_refuses_a_far_lonlat_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "plan.py"), *SMALL, "source=naive", "start_lonlat=[10.0,50.0,20.0]",
                           f"hydra.run.dir={tmp_path / 'run'}"], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1].startswith("error: start_lonlat (10.000000, 50.000000) lies outside")
    assert "Traceback" not in proc.stderr and not (tmp_path / "run").exists()
