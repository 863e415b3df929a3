"""plan.py end to end on scenario 1 at a coarse spacing, with a real (tiny) CFD flow."""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from skimage.graph import MCP_Geometric

from windplan.challenge import ChallengeWeights
from windplan.challenge.spec import paper_field
from windplan.conventions import cell_index
from windplan.planning import ClearanceChecker, load_plan
from windplan.tasks.plan import PlanTaskError, run

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
COARSE = ["scenario.dx=0.25", "planner.poly4d_error_m=0.05"]


def _compose(name, overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


@pytest.fixture(scope="module")
def coarse_flow(tmp_path_factory):
    """A real lbmpy flow over scenario 1 at 0.25 m (20 x 12 x 12), written by simulate's task."""
    pytest.importorskip("lbmpy")
    from windplan.tasks.simulate import run as simulate

    out = tmp_path_factory.mktemp("flow")
    simulate(_compose("simulate", ["scenario=scenario1", "scenario.dx=0.25", "schedule.preset=test",
                                   "cfd.engine.options.threads=1", f"paths.output_dir={out}"]))
    return out / "flow.h5"


def _files(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir()) if path.exists() else []


def test_naive_plan_writes_plan_files_and_figures(tmp_path):
    rows = run(_compose("plan", ["source=naive", *COARSE, f"paths.output_dir={tmp_path}",
                                 f"cfd_flow={tmp_path / 'none.h5'}"]))
    assert [r["source"] for r in rows] == ["naive"] and "regret" not in rows[0]
    for name in ("plan_naive.json", "plan_naive.csv", "plan_naive.poly4d", "plans_top.png", "plans_side.png",
                 "no_fly.png", "nofly.npz", "comparison.json", "comparison.csv", "comparison.txt"):
        assert (tmp_path / name).stat().st_size > 0, name
    plan = load_plan(tmp_path / "plan_naive.json")
    _, pos = plan.trajectory.sample(0.05)
    assert np.allclose(pos[0], [0.7, 2.0, 0.8]) and np.allclose(pos[-1], [3.3, 1.0, 0.8], atol=1e-6)
    assert plan.corridor is not None and plan.corridor.contains(pos).all()
    # fly.py scores every plan with the informed weights, even a naive one, and finds the wind it was judged on.
    assert plan.weights["w1"] == 0 and plan.provenance.informed_weights.w1 == 1.0
    assert plan.provenance.cfd_flow == str((tmp_path / "none.h5").resolve())
    assert (tmp_path / "plan_naive.poly4d").stat().st_size == 132 * len(plan.poly4d) <= 4096
    from windplan.flight.crazyswarm import load_crazyswarm_csv

    assert sum(p.duration for p in load_crazyswarm_csv(tmp_path / "plan_naive_crazyswarm.csv")) == pytest.approx(
        plan.trajectory.duration, rel=1e-6)


def test_compare_judges_every_plan_on_the_cfd_field(tmp_path, coarse_flow):
    rows = run(_compose("plan", ["source=cfd", *COARSE, f"paths.output_dir={tmp_path / 'cfd'}",
                                 f"cfd_flow={coarse_flow}"]))
    assert rows[0]["regret"] == pytest.approx(0.0, abs=1e-12)
    assert rows[0]["cost_on_cfd"] == pytest.approx(rows[0]["cfd_optimal_cost"], rel=1e-12)
    naive = run(_compose("plan", ["source=naive", *COARSE, f"paths.output_dir={tmp_path / 'naive'}",
                                  f"cfd_flow={coarse_flow}"]))
    # Judged on the CFD field, the naive path cannot beat the CFD optimum; its regret says by how much.
    assert naive[0]["cfd_optimal_cost"] == pytest.approx(rows[0]["cfd_optimal_cost"], rel=1e-12)
    assert naive[0]["regret"] == pytest.approx(naive[0]["cost_on_cfd"] / rows[0]["cost_on_cfd"] - 1, abs=1e-12)
    assert naive[0]["regret"] >= -1e-9  # no clamp in the task: a negative regret would be a bug
    assert "CFD cost" in (tmp_path / "cfd" / "comparison.txt").read_text()


def test_the_vehicle_challenge_plans_on_its_own_field_and_judges_there(tmp_path, coarse_flow):
    rows = run(_compose("plan", ["challenge=vehicle", "compare=false", "source=cfd", *COARSE,
                                 f"paths.output_dir={tmp_path / 'cfd'}", f"cfd_flow={coarse_flow}"]))
    assert rows[0]["regret"] == pytest.approx(0.0, abs=1e-12)  # the optimum of the vehicle field on the CFD wind
    plan = load_plan(tmp_path / "cfd" / "plan_cfd.json")
    assert plan.provenance.challenge == "vehicle" and plan.provenance.vehicle.name == "crazyflie_brushless"
    assert set(plan.weights) >= {"wind_change", "time_weight_m"} and plan.provenance.informed_weights.w1 == 1.0
    assert plan.command is not None and 0 < plan.provenance.wind_compensation <= 1  # commanded the compensated curve
    run(_compose("plan", ["challenge=vehicle", "challenge.compensate_wind=false", "source=cfd", *COARSE,
                          f"paths.output_dir={tmp_path / 'plain'}", f"cfd_flow={coarse_flow}"]))
    plain = load_plan(tmp_path / "plain" / "plan_cfd.json")
    assert plain.command is None and plain.provenance.wind_compensation is None
    np.testing.assert_allclose(plain.waypoints, plan.waypoints)  # the same path, only the command differs
    naive = run(_compose("plan", ["challenge=vehicle", "source=naive", *COARSE, f"paths.output_dir={tmp_path / 'n'}",
                                  f"cfd_flow={coarse_flow}"]))
    naive_plan = load_plan(tmp_path / "n" / "plan_naive.json")
    assert naive_plan.provenance.challenge == "paper" and naive_plan.weights["w1"] == 0  # the paper's flow-naive plan
    assert naive[0]["cfd_optimal_cost"] == pytest.approx(rows[0]["cfd_optimal_cost"], rel=1e-12)
    assert naive[0]["cost_on_cfd"] >= rows[0]["cost_on_cfd"] - 1e-9
    paper = run(_compose("plan", ["challenge=paper", "challenge.w2=3", "source=cfd", *COARSE,
                                  f"paths.output_dir={tmp_path / 'p'}", f"cfd_flow={coarse_flow}"]))
    assert load_plan(tmp_path / "p" / "plan_cfd.json").weights["w2"] == 3.0 and paper[0]["regret"] == pytest.approx(0)


def test_auto_plans_for_the_scenario_s_vehicle_where_it_is_calibrated_at_this_scale(tmp_path, coarse_flow):
    import json

    run(_compose("plan", ["challenge=auto", "source=cfd", *COARSE, f"paths.output_dir={tmp_path / 'a'}",
                          f"cfd_flow={coarse_flow}"]))
    plan = load_plan(tmp_path / "a" / "plan_cfd.json")
    assert plan.provenance.challenge == "vehicle" and plan.provenance.vehicle.name == "crazyflie_brushless"
    # a calibration fitted at city scale does not hold in the tunnel: auto falls back, vehicle names the command
    city = json.loads((CONF_DIR.parent / "data" / "calibration" / "crazyflie_brushless.json").read_text())
    city["provenance"]["dx_m"] = [4.0]
    (tmp_path / "city.json").write_text(json.dumps(city))
    run(_compose("plan", ["challenge=auto", f"challenge.calibration={tmp_path / 'city.json'}", "source=cfd", *COARSE,
                          f"paths.output_dir={tmp_path / 'b'}", f"cfd_flow={coarse_flow}"]))
    assert load_plan(tmp_path / "b" / "plan_cfd.json").provenance.challenge == "paper"
    with pytest.raises(PlanTaskError) as info:
        run(_compose("plan", ["challenge=vehicle", f"challenge.calibration={tmp_path / 'city.json'}", "source=cfd",
                              *COARSE, f"paths.output_dir={tmp_path / 'c'}", f"cfd_flow={coarse_flow}"]))
    line = str(info.value)
    assert "\n" not in line and "vehicle 'crazyflie_brushless' has no calibration at this scenario's scale (dx = 0.25 m" \
        in line and "`python bench/flight_study.py calibrate --vehicle crazyflie_brushless" in line
    assert not (tmp_path / "c").exists() or _files(tmp_path / "c") == []
    # a scenario whose vehicle has no calibration file plans on the paper's challenge too
    run(_compose("plan", ["challenge=auto", "scenario.vehicle=crazyflie_2", "source=cfd", *COARSE,
                          f"paths.output_dir={tmp_path / 'd'}", f"cfd_flow={coarse_flow}"]))
    assert load_plan(tmp_path / "d" / "plan_cfd.json").provenance.challenge == "paper"
    # anything else wrong with the vehicle-aware challenge is an error, not a quiet fall-back to the paper's
    with pytest.raises(PlanTaskError, match="smoothnes"):
        run(_compose("plan", ["challenge=auto", "+challenge.coefficients.smoothnes=0.5", "source=cfd", *COARSE,
                              f"paths.output_dir={tmp_path / 'e'}", f"cfd_flow={coarse_flow}"]))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["start=[1.4,1.8,0.5]"], "start .* inside a building"),
        (["goal=[4.5,1.0,0.8]"], "goal .* outside the corridor"),
        (["goal=[3.3,1.0,7.0]"], "outside the domain"),
        (["start=[0.7,2.0]"], "three finite coordinates"),
        (["challenge=paper", "challenge.w3=-1.0"], "bad challenge weights"),
        (["challenge.paper.w3=-1.0"], "bad challenge weights"),
        (["challenge=paper", "challenge.w0=0.0"], "w0 must be > 0"),
        (["scenario.corridor.lo=[0.5,1.55,0.3]", "scenario.corridor.hi=[3.5,2.05,0.9]",
          "start=[0.6,1.8,0.6]", "goal=[3.3,1.8,0.6]"], "no path|unreachable|blocked"),
        (["source=cfd"], "no CFD flow"),
        (["source=surrogate", "checkpoint=/nonexistent.ckpt"], "no surrogate checkpoint"),
        (["source=wind"], "unknown source"),
        (["challenge.name=tke"], r"unknown challenge 'tke'; choose one of \['paper', 'vehicle', 'auto'\]"),
        (["challenge=vehicle", "challenge.compensate_wind=maybe"], "challenge.compensate_wind must be true or false"),
        (["challenge=vehicle", "vehicle.mass_kg=0"], "mass_kg must be > 0, got 0"),
        (["challenge=vehicle", "vehicle.rotor_drag=-1e-6"], "rotor_drag must be >= 0, got -1e-06"),
        (["challenge=vehicle", "vehicle.ki=[4,4,0]"], "bandwidth"),
        (["challenge=vehicle", "vehicle.mass_kg=0.05"], "fitted for another vehicle"),
        (["challenge=vehicle", "challenge.calibration=/nonexistent.json"], "no vehicle calibration"),
    ],
)
def test_bad_requests_fail_clearly_and_write_nothing(tmp_path, overrides, message):
    out = tmp_path / "out"
    cfg = _compose("plan", ["source=naive", *COARSE, f"paths.output_dir={out}", f"cfd_flow={tmp_path / 'none.h5'}",
                            *overrides])
    with pytest.raises(PlanTaskError, match=message):
        run(cfg)
    assert _files(out) == []


def test_a_flow_with_nan_is_refused(tmp_path, coarse_flow):
    broken = tmp_path / "broken.h5"
    broken.write_bytes(coarse_flow.read_bytes())
    with h5py.File(broken, "a") as f:
        (group,) = f["samples"].values()
        u = group["u"][...]
        u[3, 3, 3] = np.nan
        group["u"][...] = u
    out = tmp_path / "out"
    with pytest.raises(PlanTaskError, match="NaN"):
        run(_compose("plan", ["source=cfd", *COARSE, f"paths.output_dir={out}", f"cfd_flow={broken}"]))
    assert _files(out) == []


def test_flows_for_another_scene_or_wind_are_refused(tmp_path, coarse_flow):
    for overrides, message in ((["scenario.dx=0.5"], "grid"), (["speed=3.0"], "m/s")):
        with pytest.raises(PlanTaskError, match=message):
            run(_compose("plan", ["source=cfd", *COARSE, f"paths.output_dir={tmp_path}", f"cfd_flow={coarse_flow}",
                                  *overrides]))


def test_plan_script_exits_non_zero_with_the_reason(tmp_path):
    proc = subprocess.run([sys.executable, str(CONF_DIR.parent / "plan.py"), "source=naive", *COARSE,
                           "start=[1.4,1.8,0.5]", f"hydra.run.dir={tmp_path / 'run'}"], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 1 and proc.stderr.strip().splitlines()[-1].startswith("error: start")
    assert "inside a building" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()  # the refused run left nothing, not even Hydra's files


def test_naive_plan_over_a_real_osm_tile(tmp_path):
    from windplan.geometry.scenario import build_scene

    overrides = ["scenario=helsinki", "scenario.dx=8.0", "scenario.shape=[64,64,16]", "scenario.footprint=400.0"]
    scene = build_scene(_compose("plan", [*overrides, "paths.output_dir=unused"]).scenario)
    cx, cy = scene.source["centre_xy"]
    start, goal = [-190.0, -190.0, 30.0], [190.0, 190.0, 30.0]  # tile-local: metres from the tile centre
    rows = run(_compose("plan", [*overrides, "source=naive", f"start={start}", f"goal={goal}",
                                 f"paths.output_dir={tmp_path}", f"cfd_flow={tmp_path / 'none.h5'}"]))
    plan = load_plan(tmp_path / "plan_naive.json")
    assert np.allclose(plan.start, [cx - 190.0, cy - 190.0, 30.0]) and np.allclose(plan.goal, [cx + 190.0, cy + 190.0, 30.0])
    _, pos = plan.trajectory.sample(0.5)
    assert not scene.occupancy[tuple(cell_index(pos, scene.origin, scene.dx, scene.shape).T)].any()
    # The grid path is the optimum of the field the planner searched (the naive challenge with the
    # clearance cells made impassable), by scikit-image's independent Dijkstra between the end cells.
    searched = ClearanceChecker(scene.occupancy, scene.dx, scene.origin, 2.0).inflate(
        paper_field(None, scene, ChallengeWeights(**plan.weights)))
    s, g = (tuple(cell_index(p, scene.origin, scene.dx, scene.shape)) for p in (plan.start, plan.goal))
    cumulative, _ = MCP_Geometric(searched).find_costs(starts=[s], ends=[g])
    assert rows[0]["cost_own_field"] == pytest.approx(cumulative[g] * scene.dx, rel=1e-9)
    assert plan.poly4d == [] and not (tmp_path / "plan_naive.poly4d").exists()  # no Crazyflie export at city scale


SHIPPED = CONF_DIR.parent / "data" / "models" / "surrogate_tunnel.pt"


@pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped surrogate in data/models")
def test_the_shipped_default_plans_with_the_surrogate_and_the_naive_baseline(tmp_path):
    rows = run(_compose("plan", [f"paths.output_dir={tmp_path}"]))
    assert [r["source"] for r in rows] == ["surrogate", "naive"]
    for row in rows:  # judged on the shipped CFD wind of scenario 1
        assert row["regret"] >= -1e-9 and row["cost_on_cfd"] >= row["cfd_optimal_cost"] - 1e-9
    for source in ("surrogate", "naive"):
        plan = load_plan(tmp_path / f"plan_{source}.json")
        assert plan.provenance.source == source and 0 < len(plan.poly4d) <= 31
