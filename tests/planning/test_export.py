"""Map exports read back with real parsers: GDAL (pyogrio) for GeoJSON, pymavlink for QGC WPL, JSON Schema for .plan."""

import json

import jsonschema
import numpy as np
import pyogrio
import pytest
import shapely
from pymavlink import mavwp

from windplan.planning import PlanningError, Provenance, plan_flight
from windplan.planning.export import from_lonlat, qgc_plan_of, save_geojson, save_qgc_plan, save_wpl, to_lonlat

CRS = "EPSG:32635"  # Helsinki's UTM zone
ORIGIN = (385400.0, 6671300.0, 0.0)
DX = 4.0

# The parts of QGroundControl's Plan file format (file version 1, mission version 2) that the export writes.
SIMPLE_ITEM = {
    "type": "object",
    "required": ["type", "command", "frame", "params", "autoContinue", "doJumpId"],
    "properties": {
        "type": {"const": "SimpleItem"},
        "command": {"type": "integer"},
        "frame": {"type": "integer"},
        "autoContinue": {"type": "boolean"},
        "doJumpId": {"type": "integer", "minimum": 1},
        "params": {"type": "array", "minItems": 7, "maxItems": 7, "items": {"type": ["number", "null"]}},
        "Altitude": {"type": "number"},
        "AltitudeMode": {"type": "integer"},
    },
}
LAT_LON_ALT = {"type": "array", "minItems": 3, "maxItems": 3, "items": {"type": "number"}}
PLAN_SCHEMA = {
    "type": "object",
    "required": ["fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"],
    "properties": {
        "fileType": {"const": "Plan"},
        "version": {"const": 1},
        "groundStation": {"type": "string"},
        "mission": {
            "type": "object",
            "required": ["version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "plannedHomePosition",
                         "items"],
            "properties": {"version": {"const": 2}, "firmwareType": {"enum": [3, 12]}, "vehicleType": {"const": 2},
                           "cruiseSpeed": {"type": "number", "exclusiveMinimum": 0},
                           "hoverSpeed": {"type": "number", "exclusiveMinimum": 0},
                           "plannedHomePosition": LAT_LON_ALT,
                           "items": {"type": "array", "minItems": 1, "items": SIMPLE_ITEM}},
        },
        "geoFence": {"type": "object", "required": ["version", "circles", "polygons"]},
        "rallyPoints": {"type": "object", "required": ["version", "points"]},
    },
}


@pytest.fixture(scope="module")
def plan():
    """A real plan around a 40 m tower on a 4 m grid placed in UTM zone 35 (Helsinki)."""
    occ = np.zeros((40, 30, 16), dtype=bool)
    occ[15:25, 10:20, :10] = True
    cost = np.where(occ, np.inf, 1.0)
    start = (ORIGIN[0] + 10.0, ORIGIN[1] + 60.0, 20.0)
    goal = (ORIGIN[0] + 150.0, ORIGIN[1] + 60.0, 30.0)
    return plan_flight(cost, occ, start, goal, dx=DX, origin=ORIGIN, clearance_m=2.0, v_max=5.0, a_max=2.0,
                       poly4d_error_m=None, provenance=Provenance(scenario="tower"))


def _metres(lonlat: np.ndarray) -> np.ndarray:
    return from_lonlat(lonlat, CRS)


def test_geojson_reads_back_with_gdal_to_a_tenth_of_a_millimetre(plan, tmp_path):
    path = save_geojson(plan, tmp_path / "plan.geojson", CRS, properties={"source": "naive", "scenario": "tower"},
                        sample_dt=0.5)
    meta, _, geometry, fields = pyogrio.raw.read(path)
    assert meta["crs"] == "EPSG:4326"
    props = {name: values for name, values in zip(meta["fields"], fields)}
    assert list(props["role"]) == ["trajectory", "mission", "start", "goal"]
    assert set(props["source"]) == {"naive"} and "above the tile's ground" in props["altitude_reference"][0]
    shapes = shapely.from_wkb(geometry)
    assert all(shapely.has_z(shapes))
    _, samples = plan.trajectory.sample(0.5)
    back = _metres(shapely.get_coordinates(shapes[0], include_z=True))
    assert back.shape == samples.shape and np.abs(back - samples).max() < 1e-4
    assert np.abs(_metres(shapely.get_coordinates(shapes[1], include_z=True)) - plan.waypoints).max() < 1e-4
    assert np.abs(_metres(shapely.get_coordinates(shapes[2], include_z=True))[0] - plan.start).max() < 1e-4
    assert np.abs(_metres(shapely.get_coordinates(shapes[3], include_z=True))[0] - plan.goal).max() < 1e-4
    assert float(props["duration_s"][0]) == pytest.approx(plan.trajectory.duration)


def test_geojson_altitudes_follow_a_given_ground_height(plan, tmp_path):
    doc = json.loads(save_geojson(plan, tmp_path / "plan.geojson", CRS, ground_altitude_m=12.5).read_text())
    start = doc["features"][2]
    assert start["geometry"]["coordinates"][2] == pytest.approx(plan.start[2] + 12.5)
    assert "ellipsoid" in start["properties"]["altitude_reference"]


def test_wpl_reads_back_with_pymavlink(plan, tmp_path):
    path = save_wpl(plan, tmp_path / "plan.waypoints", CRS)
    assert path.read_text().splitlines()[0] == "QGC WPL 110"
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    items = [loader.wp(i) for i in range(n)]
    assert n == len(plan.waypoints) + 2  # home, takeoff, change speed, the waypoints after the start
    home, takeoff, speed, *waypoints = items
    assert (home.frame, home.command, home.current) == (0, 16, 1)
    assert (takeoff.command, takeoff.frame) == (22, 3)
    assert (speed.command, speed.param1, speed.param2) == (178, 1.0, 5.0)
    assert all((w.command, w.frame) == (16, 3) for w in waypoints)
    got = _metres(np.array([[w.y, w.x, w.z] for w in [takeoff, *waypoints]]))
    assert np.abs(got - plan.waypoints).max() < 0.1
    assert np.abs(_metres(np.array([[home.y, home.x, 0.0]]))[0, :2] - plan.start[:2]).max() < 0.1


def test_qgc_plan_matches_the_schema_and_round_trips(plan, tmp_path):
    fence = [(ORIGIN[0], ORIGIN[1]), (ORIGIN[0] + 160, ORIGIN[1]), (ORIGIN[0] + 160, ORIGIN[1] + 120),
             (ORIGIN[0], ORIGIN[1] + 120)]
    doc = json.loads(save_qgc_plan(plan, tmp_path / "plan.plan", CRS, fence_xy=fence).read_text())
    jsonschema.validate(doc, PLAN_SCHEMA)
    mission = doc["mission"]
    assert mission["firmwareType"] == 12 and mission["cruiseSpeed"] == 5.0
    nav = [i for i in mission["items"] if i["command"] in (16, 22)]
    assert [i["command"] for i in nav] == [22] + [16] * (len(plan.waypoints) - 1)
    assert all(i["frame"] == 3 and i["AltitudeMode"] == 1 and i["Altitude"] == i["params"][6] for i in nav)
    got = _metres(np.array([[i["params"][5], i["params"][4], i["params"][6]] for i in nav]))
    assert np.abs(got - plan.waypoints).max() < 0.1
    lat, lon, alt = mission["plannedHomePosition"]
    assert np.abs(_metres(np.array([[lon, lat, 0.0]]))[0, :2] - plan.start[:2]).max() < 0.1 and alt == 0.0
    (polygon,) = doc["geoFence"]["polygons"]
    ring = _metres(np.array([[lon, lat, 0.0] for lat, lon in polygon["polygon"]]))[:, :2]
    assert polygon["inclusion"] and np.abs(ring - np.asarray(fence)).max() < 0.1


def test_mission_options_and_refusals(plan, tmp_path):
    ardu = qgc_plan_of(plan, CRS, firmware="ardupilot", land=True)
    assert ardu["mission"]["firmwareType"] == 3
    last = ardu["mission"]["items"][-1]
    assert last["command"] == 21 and last["params"][6] == 0.0
    assert np.abs(_metres(np.array([[last["params"][5], last["params"][4], 0.0]]))[0, :2] - plan.goal[:2]).max() < 0.1
    with pytest.raises(PlanningError, match="unknown firmware 'betaflight'"):
        qgc_plan_of(plan, CRS, firmware="betaflight")
    with pytest.raises(PlanningError, match="cannot write a map file"):
        save_geojson(plan, tmp_path / "bad.geojson", CRS, properties={"x": float("nan")})
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_lonlat_conversion_is_the_inverse_of_itself():
    points = np.array([[385944.2, 6671800.9, 20.0], [385000.0, 6670000.0, 100.0]])
    geo = to_lonlat(points, CRS)
    assert np.allclose(geo[0, :2], [24.94457, 60.16714], atol=1e-5) and np.array_equal(geo[:, 2], points[:, 2])
    assert np.abs(from_lonlat(geo, CRS) - points).max() < 1e-6
    assert np.abs(to_lonlat(points - [385000.0, 6670000.0, 0.0], CRS, origin_xy=(385000.0, 6670000.0)) - geo).max() < 1e-9
    with pytest.raises(PlanningError, match="finite"):
        to_lonlat(np.array([[np.nan, 0.0, 0.0]]), CRS)
