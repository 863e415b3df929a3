"""The paired flight study and the calibration (windplan.tasks.study) on the shipped scenario-1 CFD wind:
real plans, real compiled flights; resuming a killed study loses and doubles nothing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from windplan.challenge import ChallengeWeights
from windplan.challenge.vehicle import Calibration, VehicleCoefficients, VehicleModel, load_calibration
from windplan.tasks.plan import ChallengeSpec
from windplan.tasks.study import (
    StudyError,
    bootstrap_mean_ci,
    calibrate,
    coefficient_grid,
    draw_missions,
    load_scene,
    markdown,
    read_records,
    run_study,
    summarise_study,
)

ROOT = Path(__file__).resolve().parents[2]
CONF, DATA = ROOT / "conf", ROOT / "data"
PAPER = ChallengeWeights(w0=1.0, w1=1.0, w2=1.0, w3=2.0, w4=1.0, sigma_m=0.15)
SPEC = ChallengeSpec("vehicle", PAPER, Calibration(VehicleModel(), VehicleCoefficients(contact_weight_m_s=0.05)))
LABELS = ("naive", "vehicle_cfd")


def _study(out: Path, tmp_path: Path, **kw):
    args = {"spec": SPEC, "missions": 3, "seed": 5, "workers": 1, "flows_dir": tmp_path / "flows", "conf_dir": CONF,
            "data_dir": DATA, "default_trials": 2, "labels": LABELS, "progress": False} | kw
    return run_study(["scenario1"], out, **args)


@pytest.fixture(scope="module")
def scenario1():
    return load_scene("scenario1", Path("/nonexistent"), CONF, DATA)


def test_missions_lie_in_the_corridor_clear_of_buildings_and_far_enough_apart(scenario1):
    missions = draw_missions(scenario1, 20, seed=3)
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        for a, b in zip(missions, draw_missions(scenario1, 20, seed=3), strict=True))
    s = scenario1.scene
    lo, hi = np.asarray(scenario1.corridor.lo), np.asarray(scenario1.corridor.hi)
    for start, goal in missions:
        assert np.linalg.norm(goal - start) >= 1.5
        for p in (start, goal):
            assert np.all(p >= lo) and np.all(p <= hi)
            assert not s.occupancy[tuple(((p - s.origin) / s.dx).astype(int))]
    other = draw_missions(scenario1, 20, seed=4)
    assert any(not np.array_equal(a[0], b[0]) for a, b in zip(missions, other, strict=True))


def test_a_killed_study_resumes_without_losing_or_doubling_a_mission(tmp_path):
    whole = _study(tmp_path / "whole", tmp_path)
    assert [r["mission"] for r in whole] == ["default", 0, 1, 2]
    assert len(whole[0]["plans"]["naive"]["flights"]) == 2  # the scenario's own mission, two trials, common seeds
    assert [f["seed"] for f in whole[0]["plans"]["naive"]["flights"]] == [
        f["seed"] for f in whole[0]["plans"]["vehicle_cfd"]["flights"]]

    out = tmp_path / "killed"
    first = _study(out, tmp_path, stop_after=2)
    assert len(first) == 2
    with open(out / "missions.jsonl", "a") as fh:  # a kill in the middle of writing the third
        fh.write('{"scene": "scenario1", "mission": 1, "pla')
    resumed = _study(out, tmp_path)
    on_disk = read_records(out / "missions.jsonl")
    assert [r["mission"] for r in on_disk] == [r["mission"] for r in resumed] == ["default", 0, 1, 2]
    for a, b in zip(whole, on_disk, strict=True):  # the same flights as the uninterrupted study
        assert a["plans"] == b["plans"]


def test_resuming_with_other_settings_or_a_corrupt_record_is_refused(tmp_path):
    out = tmp_path / "s"
    _study(out, tmp_path, missions=1, default_trials=0)
    before = (out / "missions.jsonl").read_text()
    with pytest.raises(StudyError, match=r"holds a study with other settings \(differs in \['missions'\]\)"):
        _study(out, tmp_path, missions=2, default_trials=0)
    (out / "missions.jsonl").write_text("not json\n" + before)
    with pytest.raises(StudyError, match="line 1 is corrupt"):
        _study(out, tmp_path, missions=1, default_trials=0)
    assert (out / "missions.jsonl").read_text() == "not json\n" + before  # nothing dropped


def test_a_scene_without_cfd_or_an_unknown_scene_is_one_clear_line(tmp_path):
    with pytest.raises(StudyError, match=r"scene courtyards-tunnel-s7 has no CFD wind at .*flight_study.py flows"):
        run_study(["scenario1", "courtyards-tunnel-s7"], tmp_path / "x", spec=SPEC, missions=1, seed=0, workers=1,
                  flows_dir=tmp_path / "flows", conf_dir=CONF, data_dir=DATA, progress=False)
    assert not (tmp_path / "x").exists()  # every scene is checked before anything is written
    with pytest.raises(StudyError, match="unknown study scene 'atlantis'"):
        load_scene("atlantis", tmp_path, CONF, DATA)
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "flight_study.py"), "--scenes", "atlantis",
                           "--out", str(tmp_path / "cli")], capture_output=True, text=True, check=False)
    assert done.returncode == 1 and done.stderr.strip().splitlines() == [
        done.stderr.strip().splitlines()[-1]] and done.stderr.startswith("error: unknown study scene 'atlantis'")


def _record(mission, naive, plan, *, time=(10.0, 11.0), contacts=(0, 0)):
    def flights(d, t, c):
        return {"flights": [{"mean_displacement_m": d, "mean_angular_velocity_rad_s": 0.1, "accumulated_challenge": 1.0,
                             "contacts": c, "duration_s": t, "completed": True, "seed": 0}]}
    return {"scene": "a", "mission": mission, "plans": {"naive": flights(naive, time[0], contacts[0]),
                                                         "vehicle_cfd": flights(plan, time[1], contacts[1])}}


def test_the_summary_is_the_paired_statistics_of_the_missions():
    records = [_record(0, 0.10, 0.05), _record(1, 0.20, 0.10), _record(2, 0.10, 0.12, contacts=(0, 1)),
               _record(3, 0.30, 0.15), _record(5, 0.07, 0.07)]  # the last: the same path, a tie
    blown = _record(4, 0.01, 0.01)
    blown["plans"]["naive"]["flights"][0]["completed"] = False  # a fail-safe: not a pair, but counted
    records.append(blown)
    s = summarise_study(records, {"g": ["a"]})["g"]["vehicle_cfd"]
    assert (s["failed"], s["naive_failed"], s["refused"]) == (0, 1, 0)
    assert s["missions"] == 5 and s["win_rate"] == 0.6 and s["tie_rate"] == 0.2 and s["contacts"] == 1 and s["naive_contacts"] == 0
    assert s["mean_difference_m"] == pytest.approx(np.mean([-0.05, -0.10, 0.02, -0.15, 0.0]))
    assert s["relative_change"] == pytest.approx(0.49 / 0.77 - 1)
    assert s["flight_time_ratio"] == pytest.approx(1.1)
    lo, hi = s["difference_ci95_m"]
    assert -0.15 <= lo < s["mean_difference_m"] < hi <= 0.02
    assert "| g | vehicle_cfd | 5 | 9.80 (15.40) | -36.4 % |" in markdown(summarise_study(records, {"g": ["a"]}))


def test_the_bootstrap_interval_covers_the_mean_and_shrinks_with_more_data():
    rng = np.random.default_rng(0)
    small, large = rng.normal(1.0, 1.0, 20), rng.normal(1.0, 1.0, 2000)
    (a, b), (c, d) = bootstrap_mean_ci(small), bootstrap_mean_ci(large)
    assert a < small.mean() < b and c < large.mean() < d and (d - c) < (b - a) / 5
    assert c < 1.0 < d


def test_calibration_keeps_the_best_admissible_candidate_and_writes_a_loadable_file(tmp_path):
    grid = {"time_weight_m": [0.03, 5.0]}
    assert [c.time_weight_m for c in coefficient_grid(grid, VehicleCoefficients())] == [0.03, 5.0]
    calibration, table = calibrate(["scenario1"], tmp_path / "cal", vehicle=VehicleModel(), informed=PAPER, grid=grid,
                                   missions=2, seed=1, workers=1, flows_dir=tmp_path, conf_dir=CONF, data_dir=DATA,
                                   progress=False)
    assert len(table) == 2 and all(t["missions"] >= 1 for t in table)
    admissible = [t for t in table if t["flight_time_ratio"] <= 1.25 and t["contacts"] <= t["naive_contacts"]]
    best = min(admissible, key=lambda t: t["displacement_ratio"])
    assert calibration.coefficients.time_weight_m == best["coefficients"]["time_weight_m"]
    calibration.save(tmp_path / "c.json")
    loaded = load_calibration(tmp_path / "c.json", VehicleModel())
    assert loaded.coefficients == calibration.coefficients
    assert json.loads((tmp_path / "c.json").read_text())["provenance"]["scenes"] == ["scenario1"]


def test_only_the_vehicle_the_simulator_flies_can_be_calibrated_on_its_flights(tmp_path):
    with pytest.raises(StudyError, match=r"vehicle 'other' is not what the simulator flies \(differs in \['mass_kg', 'name'\]\)"):
        calibrate(["scenario1"], tmp_path / "cal", vehicle=VehicleModel(name="other", mass_kg=0.03), informed=PAPER,
                  grid={"time_weight_m": [0.03]}, missions=1, seed=1, workers=1, flows_dir=tmp_path, conf_dir=CONF,
                  data_dir=DATA, progress=False)
    assert not (tmp_path / "cal").exists()


def test_the_surrogate_share_is_stated_only_for_a_cfd_improvement_that_excludes_zero():
    def with_surrogate(mission, naive, cfd, surrogate):
        r = _record(mission, naive, cfd)
        r["plans"]["vehicle_surrogate"] = _record(mission, naive, surrogate)["plans"]["vehicle_cfd"]
        return r

    clear = [with_surrogate(i, 0.10, 0.06, 0.08) for i in range(6)]
    assert summarise_study(clear, {"g": ["a"]})["g"]["surrogate_keeps"] == pytest.approx(0.5)
    mixed = [with_surrogate(0, 0.10, 0.06, 0.08), with_surrogate(1, 0.10, 0.13, 0.08)]  # CFD gain not significant
    assert summarise_study(mixed, {"g": ["a"]})["g"]["surrogate_keeps"] is None
