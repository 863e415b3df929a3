"""fly.py end to end with the null backend: files, metrics, figures, and every bad request refused cleanly."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from windplan.flight import FlightError, load_flight_log
from windplan.tasks.fly import FlyTaskError, run

REPO = Path(__file__).resolve().parents[2]


def _compose(overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="fly", overrides=overrides)


@pytest.fixture()
def plan_dir(tmp_path, scenario1_plan, short_plan):
    d = tmp_path / "plans"
    d.mkdir()
    scenario1_plan.save_json(d / "plan_cfd.json")
    naive = json.loads((d / "plan_cfd.json").read_text())
    naive["provenance"]["source"] = "naive"
    (d / "plan_naive.json").write_text(json.dumps(naive))
    return d


def test_fly_a_plan_directory_writes_logs_metrics_and_figures(plan_dir, tmp_path):
    out = tmp_path / "out"
    metrics = run(_compose([f"plan={plan_dir}", "backend=none", "trials=2", f"paths.output_dir={out}"]))
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([f"flight_{s}_{i}.{e}" for s in ("cfd", "naive") for i in (0, 1) for e in ("npz", "csv")]
                           + ["metrics.json", "metrics.txt", "flights_top.png", "flights_cumulative.png"])
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(metrics))
    assert set(metrics["summary"]) == {"cfd", "naive"} and metrics["trials"] == 2
    cfd = metrics["summary"]["cfd"]
    assert cfd["mean_displacement_m"] == 0 and cfd["completed"] == 2 and cfd["accumulated_challenge"] > 0
    assert metrics["cfd_flow"].endswith("data/flows/scenario1.h5")
    log = load_flight_log(out / "flight_naive_1.npz")
    assert log.meta["trial"] == 1 and log.meta["seed"] == 1 and log.meta["plan_label"] == "naive"
    assert "displacement [cm]" in (out / "metrics.txt").read_text()


def _refused(tmp_path, overrides, match):
    out = tmp_path / "refused"
    with pytest.raises(FlyTaskError, match=match):
        run(_compose([*overrides, f"paths.output_dir={out}"]))
    assert not out.exists() or not any(out.iterdir())  # nothing flown, nothing written


def test_missing_corrupt_and_wrong_version_plans_are_refused(plan_dir, tmp_path):
    _refused(tmp_path, ["backend=none"], "plan is not set")
    _refused(tmp_path, [f"plan={tmp_path / 'nope.json'}", "backend=none"], "does not exist")
    (tmp_path / "corrupt.json").write_text('{"format": "windplan.plan", "version": 1, "traj')
    _refused(tmp_path, [f"plan={tmp_path / 'corrupt.json'}", "backend=none"], "not readable JSON")
    plan = json.loads((plan_dir / "plan_cfd.json").read_text())
    (tmp_path / "v3.json").write_text(json.dumps(dict(plan, version=3)))
    _refused(tmp_path, [f"plan={tmp_path / 'v3.json'}", "backend=none"], "version 3")
    del plan["trajectory"]["knots"]
    (tmp_path / "cut.json").write_text(json.dumps(plan))
    _refused(tmp_path, [f"plan={tmp_path / 'cut.json'}", "backend=none"], "lacks the field 'knots'")
    empty = tmp_path / "empty"
    empty.mkdir()
    _refused(tmp_path, [f"plan={empty}", "backend=none"], "no plan_")
    _refused(tmp_path, [f"plan={plan_dir}", "backend=none", "trials=0"], "trials")


def test_unknown_backends_and_bad_backend_options_are_refused(plan_dir, tmp_path):
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match="backend/warp"):
        _compose([f"plan={plan_dir}", "backend=warp"])
    _refused(tmp_path, [f"plan={plan_dir}", "backend=none", "+backend.speed=2"], "bad options for NullBackend.*speed")
    with pytest.raises(FlightError, match="unknown controller 'pd'"):
        run(_compose([f"plan={plan_dir}", "backend=cflib", "backend.options.controller=pd",
                      f"paths.output_dir={tmp_path / 'out'}"]))
    assert not (tmp_path / "out").exists()


def test_a_plan_leaving_the_geofence_or_meeting_another_wind_is_refused(plan_dir, tmp_path):
    plan = json.loads((plan_dir / "plan_cfd.json").read_text())
    narrow = dict(plan, corridor={"lo": [0.5, 0.5, 0.3], "hi": [3.5, 1.8, 2.6]})
    (tmp_path / "plan_narrow.json").write_text(json.dumps(narrow))
    _refused(tmp_path, [f"plan={tmp_path / 'plan_narrow.json'}", "backend=none"], "leaves the geofence")
    windy = dict(plan, provenance=dict(plan["provenance"], speed=3.0))
    (tmp_path / "plan_windy.json").write_text(json.dumps(windy))
    _refused(tmp_path, [f"plan={tmp_path / 'plan_windy.json'}", "backend=none"], "5.0 m/s from 270.0 deg.*3.0 m/s")
    _refused(tmp_path, [f"plan={plan_dir}", "backend=none", f"cfd_flow={tmp_path / 'no.h5'}"], "no CFD wind")


def test_fly_py_exits_nonzero_with_the_reason(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "fly.py"), f"plan={tmp_path / 'nope.json'}", "backend=none",
                           f"hydra.run.dir={tmp_path / 'run'}"], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stderr.strip().splitlines()[-1].startswith("error: plan file")
    assert "does not exist" in proc.stderr and not (tmp_path / "run").exists()  # a refusal leaves no run directory


@pytest.fixture()
def short_plan_file(tmp_path, short_plan):
    path = tmp_path / "plan_short.json"
    short_plan.save_json(path)
    return path


def test_fly_py_sim_flies_trials_in_parallel_with_common_seeds(short_plan_file, tmp_path):
    pytest.importorskip("rotorpy")
    first = run(_compose([f"plan={short_plan_file}", "backend=sim", "trials=2", "workers=2", "seed=5",
                          "backend.settle_s=0.5", f"paths.output_dir={tmp_path / 'a'}"]))
    (a0, a1) = first["per_trial"]["cfd"]
    assert a0["seed"] == 5 and a1["seed"] == 6 and a0["completed"] and a1["completed"]
    assert 0 < a0["mean_displacement_m"] < 0.3 and a0["mean_displacement_m"] != a1["mean_displacement_m"]
    again = run(_compose([f"plan={short_plan_file}", "backend=sim", "trials=1", "seed=6",
                          "backend.settle_s=0.5", f"paths.output_dir={tmp_path / 'b'}"]))
    assert again["per_trial"]["cfd"][0]["mean_displacement_m"] == a1["mean_displacement_m"]  # same seed, same gusts
    assert load_flight_log(tmp_path / "a" / "flight_cfd_1.npz").meta["wind"]["source"].startswith("cfd: ")


def test_tracking_lost_in_the_sim_lands_and_keeps_the_log(short_plan_file, tmp_path):
    pytest.importorskip("rotorpy")
    metrics = run(_compose([f"plan={short_plan_file}", "backend=sim", "trials=1", "backend.settle_s=0.5",
                            "backend.tracking_lost_at_s=0.6", f"paths.output_dir={tmp_path}"]))
    log = load_flight_log(tmp_path / "flight_cfd_0.npz")
    assert [e["kind"] for e in log.events][:1] == ["tracking_lost"] and log.events[-1]["kind"] == "landed"
    assert not log.completed and log.position[-1, 2] < 0.1 and metrics["summary"]["cfd"]["completed"] == 0


def test_fly_py_cflib_dry_run_checks_and_lists_without_a_radio(plan_dir, tmp_path):
    pytest.importorskip("cflib")
    report = run(_compose([f"plan={plan_dir / 'plan_cfd.json'}", "backend=cflib", "backend.options.dry_run=true",
                           f"paths.output_dir={tmp_path / 'out'}"]))["dry_run"]
    commands = [c.get("name") or c.get("op") for c in report["cfd"]["commands"]]
    assert "stabilizer.controller" in commands and report["cfd"]["upload"]["bytes"] == 132 * 2
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["dry_run.json"]


def test_fly_py_cflib_without_a_crazyradio_says_so_and_writes_no_log(plan_dir, tmp_path):
    pytest.importorskip("cflib")
    from windplan.flight.cflib import check_radio

    try:
        check_radio("radio://0/80/2M/E7E7E7E7E7")
        pytest.skip("a Crazyradio is plugged in")
    except FlightError:
        pass
    with pytest.raises(FlightError, match="no Crazyradio"):
        run(_compose([f"plan={plan_dir / 'plan_cfd.json'}", "backend=cflib", f"paths.output_dir={tmp_path}"]))
    assert not list(tmp_path.glob("flight_*"))
