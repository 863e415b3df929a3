"""The calibration: its rule picks a known winner from journal records, and it runs end to end on scenario 1."""

from __future__ import annotations

import json

import pytest
from study_helpers import DATA, PAPER, record

from windplan.challenge.vehicle import VehicleCoefficients, VehicleModel, load_calibration
from windplan.study import StudyError, calibrate, choose, coefficient_grid, score_candidate


def _candidate(time_weight_m, pairs):
    """A candidate's score from records of (naive, plan) displacement, (naive, plan) time and contacts."""
    records = [record(i, naive, plan, time=time, contacts=contacts)
               for i, ((naive, plan), time, contacts) in enumerate(pairs)]
    return score_candidate(VehicleCoefficients(time_weight_m=time_weight_m), records)


def test_the_rule_keeps_the_lowest_displacement_among_candidates_no_slower_and_no_more_contacts():
    table = [
        _candidate(0.001, [((0.10, 0.05), (10.0, 13.0), (0, 0))] * 3),  # half the displacement, but 1.3x the time
        _candidate(0.01, [((0.10, 0.08), (10.0, 11.0), (0, 0)), ((0.20, 0.16), (10.0, 11.0), (1, 1))]),  # x0.8
        _candidate(0.02, [((0.10, 0.07), (10.0, 10.5), (0, 1))] * 2),  # x0.7, but two contacts more than naive
        _candidate(0.05, [((0.10, 0.09), (10.0, 10.0), (0, 0))] * 2),  # x0.9, admissible
    ]
    assert [round(t["displacement_ratio"], 6) for t in table] == [0.5, 0.8, 0.7, 0.9]
    assert [t["flight_time_ratio"] for t in table] == pytest.approx([1.3, 1.1, 1.05, 1.0])
    assert (table[1]["contacts"], table[1]["naive_contacts"], table[1]["missions"]) == (1, 1, 2)
    assert choose(table)["coefficients"]["time_weight_m"] == 0.01
    with pytest.raises(StudyError, match="no candidate flies within 1.25x the naive flight time"):
        choose([table[0], table[2]])


def test_a_candidate_with_no_completed_pair_is_never_chosen():
    blown = record(0, 0.10, 0.01)
    blown["plans"]["vehicle_cfd"]["flights"][0]["completed"] = False
    row = score_candidate(VehicleCoefficients(), [blown])
    assert row["missions"] == 0
    with pytest.raises(StudyError):
        choose([row])


def test_calibration_flies_every_candidate_and_writes_a_loadable_file(scenario1_config, tmp_path):
    grid = {"time_weight_m": [0.03, 5.0]}
    assert [c.time_weight_m for c in coefficient_grid(grid, VehicleCoefficients())] == [0.03, 5.0]
    calibration, table = calibrate([scenario1_config], tmp_path / "cal", vehicle=VehicleModel(), informed=PAPER,
                                   grid=grid, missions=2, seed=1, workers=1, flows_dir=tmp_path, data_dir=DATA,
                                   progress=False)
    assert [t["coefficients"]["time_weight_m"] for t in table] == [0.03, 5.0] and all(t["missions"] >= 1 for t in table)
    assert calibration.coefficients == VehicleCoefficients(**choose(table)["coefficients"])
    assert sorted(p.name for p in (tmp_path / "cal").iterdir()) == ["candidate-time_weight_m=0.03",
                                                                    "candidate-time_weight_m=5", "naive"]
    calibration.save(tmp_path / "c.json")
    loaded = load_calibration(tmp_path / "c.json", VehicleModel())
    assert loaded.coefficients == calibration.coefficients
    saved = json.loads((tmp_path / "c.json").read_text())["provenance"]
    assert saved["scenes"] == ["scenario1"] and saved["candidates"] == table


def test_only_the_vehicle_the_simulator_flies_can_be_calibrated_on_its_flights(scenario1_config, tmp_path):
    with pytest.raises(StudyError, match=r"vehicle 'other' is not what the simulator flies \(differs in \['mass_kg', 'name'\]\)"):
        calibrate([scenario1_config], tmp_path / "cal", vehicle=VehicleModel(name="other", mass_kg=0.03),
                  informed=PAPER, grid={"time_weight_m": [0.03]}, missions=1, seed=1, workers=1, flows_dir=tmp_path,
                  data_dir=DATA, progress=False)
    assert not (tmp_path / "cal").exists()
