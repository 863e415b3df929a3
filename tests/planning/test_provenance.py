"""The plan's typed provenance record: it round-trips, an old (format 1) plan file loads or is refused in one
line, and a record with a missing, unknown or foreign field is refused in one line that names it."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from windplan.challenge import ChallengeWeights
from windplan.challenge.vehicle import VehicleModel
from windplan.planning import PlanningError, Provenance, load_plan, plan_flight

FULL = Provenance(scenario="helsinki_centre", scenario_option="helsinki", source="surrogate", challenge="vehicle",
                  speed=5.0, wind_from_deg=250.0, informed_weights=ChallengeWeights(sigma_m=8.0),
                  cfd_flow="/data/flows/helsinki_centre.h5", checkpoint="data/models/surrogate_city.pt",
                  vehicle=VehicleModel(), calibration="/data/calibration/crazyflie_brushless.json", crs="EPSG:32635",
                  tile_centre_xy=(385000.0, 6672000.0), tile_centre_lonlat=(24.94, 60.17), wind_compensation=0.8)


@pytest.fixture
def small_plan(tower_scene):
    occ, dx, origin = tower_scene
    cost = np.where(occ, np.inf, 1.0)
    return plan_flight(cost, occ, origin + np.array([0.75, 4.1, 0.6]), origin + np.array([9.3, 3.9, 0.6]), dx=dx,
                       origin=tuple(origin), clearance_m=0.15, poly4d_error_m=None)


def _saved(plan, tmp_path, name="plan.json"):
    path = tmp_path / name
    plan.save_json(path)
    return path, json.loads(path.read_text())


def _write(tmp_path, data, name="x.json"):
    (tmp_path / name).write_text(json.dumps(data))
    return tmp_path / name


def _legacy(record: Provenance) -> dict:
    """The free ``source`` dict plan.py wrote into format-1 plan files, from the same facts."""
    return {"scenario": record.scenario, "scenario_option": record.scenario_option, "speed": record.speed,
            "wind_from_deg": record.wind_from_deg, "challenge": record.challenge,
            "informed_weights": record.informed_weights.as_dict(), "cfd_flow": record.cfd_flow,
            "vehicle": record.vehicle.as_dict(), "calibration": record.calibration, "crs": record.crs,
            "tile_centre_xy": list(record.tile_centre_xy), "tile_centre_lonlat": list(record.tile_centre_lonlat),
            "local_frame": "x east, y north of the tile centre [m], z above the ground [m]",
            "source": record.source, "checkpoint": record.checkpoint, "wind_compensation": record.wind_compensation}


def test_the_record_round_trips_through_the_plan_file_with_its_types(small_plan, tmp_path):
    path, data = _saved(replace(small_plan, provenance=FULL), tmp_path)
    assert data["provenance"]["schema"] == "windplan.plan-provenance" and data["provenance"]["version"] == 1
    back = load_plan(path).provenance
    assert back == FULL
    assert isinstance(back.informed_weights, ChallengeWeights) and isinstance(back.vehicle, VehicleModel)
    assert back.tile_centre_xy == (385000.0, 6672000.0)


def test_an_old_plan_file_loads_its_source_dict_as_the_record(small_plan, tmp_path):
    _, data = _saved(replace(small_plan, provenance=FULL), tmp_path)
    old = {k: v for k, v in data.items() if k != "provenance"} | {"version": 1, "source": _legacy(FULL)}
    back = load_plan(_write(tmp_path, old))
    assert back.provenance == FULL
    study = dict(old, source={"scenario": "scenario1", "plan": "vehicle_cfd"})  # the flight study's record
    assert load_plan(_write(tmp_path, study)).provenance == Provenance(scenario="scenario1", source="vehicle_cfd")


def test_an_old_plan_file_with_entries_the_record_lacks_is_refused_in_one_line(small_plan, tmp_path):
    _, data = _saved(small_plan, tmp_path)
    old = {k: v for k, v in data.items() if k != "provenance"} | {"version": 1, "source": {"scene": "tower"}}
    with pytest.raises(PlanningError, match=r"\(plan format version 1\) records \['scene'\] in its source, which a "
                                            r"provenance record has no field for: re-plan it with plan.py") as info:
        load_plan(_write(tmp_path, old))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("change", "message"), [
    (lambda p: p.pop("speed"), r"its provenance lacks the field 'speed'$"),
    (lambda p: [p.pop(k) for k in ("speed", "crs")], r"its provenance lacks the field 'speed' \(and 1 more\)$"),
    (lambda p: p.update(wind="strong"), r"its provenance has fields this windplan does not know: \['wind'\]$"),
    (lambda p: p.update(version=2), (r"its provenance is 'windplan.plan-provenance' version 2; this windplan reads "
                                     r"windplan.plan-provenance version 1$")),
    (lambda p: p.update(informed_weights={"w0": -1.0}), r"its provenance is corrupt: challenge weight w0 must be >= 0"),
])
def test_a_record_with_a_missing_unknown_or_bad_field_is_one_line_naming_it(small_plan, tmp_path, change, message):
    _, data = _saved(small_plan, tmp_path)
    change(data["provenance"])
    with pytest.raises(PlanningError, match=message) as info:
        load_plan(_write(tmp_path, data))
    assert "\n" not in str(info.value) and str(info.value).startswith("plan file ")
