"""The whole pipeline on a tiny case, through the tasks the scripts run: shards -> training -> checkpoint ->
plan -> flight -> scores.

Synthetic shards on the planning grid of scenario 1 (40 x 24 x 24 at 0.125 m) train a tiny
surrogate for one epoch (train.py's task); plan.py's task plans scenario 1 with that
checkpoint and judges the plan on the shipped CFD wind; fly.py's task flies it with the
null backend (perfect tracking, the reference) and with the compiled simulator through that wind
(gusts, common seeds), and scores the flights on the same wind.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from windplan.flight import load_flight_log
from windplan.model import load_surrogate
from windplan.planning import load_plan

REPO = Path(__file__).resolve().parents[1]
CFD_FLOW = REPO / "data" / "flows" / "scenario1.h5"


def _compose(name: str, overrides: list[str]):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


@pytest.mark.skipif(not CFD_FLOW.exists(), reason="needs the shipped CFD wind of scenario 1")
def test_shards_to_training_to_plan_to_flight_to_scores(tmp_path):
    from windplan.tasks.fly import run as fly
    from windplan.tasks.plan import run as plan
    from windplan.tasks.train import run as train

    shards, train_dir, plan_dir, fly_dir = (tmp_path / d for d in ("shards", "train", "plan", "fly"))
    metrics = train(_compose("train", [
        "+synthetic={n_geometries: 4, speeds: [2.0, 5.0], grid: [40, 24, 24], dx: 0.125, wind_from_deg: [270.0]}",
        f"data.data_dir={shards}", "data.val=0.25", "data.test=0.25", "logger=csv", "trainer.max_epochs=1", "+trainer.log_every_n_steps=1",
        "model.width=4", "model.depth=3", "model.emb_dim=8", "model.lr=1e-3", "callbacks.progress_bar.refresh_rate=0",
        f"paths.output_dir={train_dir}"]))
    checkpoint = Path(metrics["best_model_path"])
    assert len(list(shards.glob("*.h5"))) == 4 and checkpoint.is_file()
    assert np.isfinite([metrics["train/loss"], metrics["val/nl2"], metrics["test/nl2"]]).all()
    assert load_surrogate(checkpoint, dx=0.125).net.config["width"] == 4

    # the paper's challenge: its plan commands the path itself, so perfect tracking flies it exactly (the default
    # challenge=auto commands a wind-compensated curve off the path, which only a vehicle in the wind flies onto it)
    rows = plan(_compose("plan", ["source=surrogate", "challenge=paper", f"checkpoint={checkpoint}",
                                  f"cfd_flow={CFD_FLOW}", f"paths.output_dir={plan_dir}"]))
    (row,) = rows
    flown = load_plan(plan_dir / "plan_surrogate.json")
    assert flown.provenance.checkpoint == str(checkpoint) and 0 < len(flown.poly4d) <= 31
    _, positions = flown.trajectory.sample(0.02)
    assert flown.corridor is not None and flown.corridor.contains(positions).all()
    assert np.allclose(positions[0], [0.7, 2.0, 0.8]) and np.allclose(positions[-1], [3.3, 1.0, 0.8], atol=1e-6)
    assert row["regret"] >= -1e-9 and row["cost_on_cfd"] >= row["cfd_optimal_cost"] * (1 - 1e-9)

    scores = fly(_compose("fly", [f"plan={plan_dir}", "backend=none", "trials=1", f"paths.output_dir={fly_dir}"]))
    summary = scores["summary"]["surrogate"]
    assert summary["completed"] == 1 and summary["trials"] == 1 and summary["contacts_total"] == 0
    assert summary["mean_displacement_m"] == 0.0 and summary["max_displacement_m"] == 0.0  # perfect tracking
    assert scores["cfd_flow"] == str(CFD_FLOW) and json.loads((fly_dir / "metrics.json").read_text()) == scores
    log = load_flight_log(fly_dir / "flight_surrogate_0.npz")
    assert log.completed and np.array_equal(log.position, log.target)
    # The flight is scored on the field the plan was judged on: the line integral of the CFD challenge
    # along the flown path matches the plan's own along its trajectory (different sampling only: 0.06 % here).
    assert summary["accumulated_challenge"] == pytest.approx(row["trajectory_cost_on_cfd"], rel=0.01)
    assert summary["duration_s"] == pytest.approx(row["flight_time_s"], abs=1e-9)

    sim_dir = tmp_path / "sim"
    flown = fly(_compose("fly", [f"plan={plan_dir}", "backend=sim", "backend.engine=compiled", "trials=2",
                                 f"paths.output_dir={sim_dir}"]))
    summary = flown["summary"]["surrogate"]
    assert summary["completed"] == 2 and summary["trials"] == 2
    # The wind displaces the vehicle (a perfect tracker's 0 is not a simulated flight's), but both flights end
    # without a fail-safe and on average keep within the margin the geofence allows around the corridor (0.3 m):
    # a simulator that lost the plan would not.
    margin = _compose("fly", []).geofence_margin_m
    assert 0.0 < summary["mean_displacement_m"] < margin
    a, b = (load_flight_log(sim_dir / f"flight_surrogate_{t}.npz") for t in (0, 1))
    assert a.meta["seed"] != b.meta["seed"] and not np.array_equal(a.position, b.position)  # its own gusts each
