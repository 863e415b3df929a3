"""Every task's run directory comes from the one conf/hydra/default.yaml, named as before."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
TIME = r"\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d"


@pytest.mark.parametrize(("task", "overrides", "run", "sweep"), [
    ("plan", [], "plan/scenario1", "plan-multirun"),
    ("plan", ["scenario=scenario2"], "plan/scenario2", "plan-multirun"),
    ("scene", ["scenario=helsinki"], "scene/helsinki_centre", "scene-multirun"),
    ("fly", [], "fly", "fly-multirun"),
    ("simulate", [], "simulate", "simulate-multirun"),
    ("train", [], "train", "train-multirun"),
    ("train", ["experiment=smoke"], "smoke", "smoke-multirun"),
])
def test_run_and_sweep_directories(task, overrides, run, sweep):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name=task, overrides=overrides, return_hydra_config=True)
    log_dir = re.escape(str(cfg.paths.log_dir))
    assert re.fullmatch(f"{log_dir}/{re.escape(run)}/{TIME}", cfg.hydra.run.dir)
    assert re.fullmatch(f"{log_dir}/{re.escape(sweep)}/{TIME}", cfg.hydra.sweep.dir)
    assert OmegaConf.to_container(cfg.hydra.sweep)["subdir"] == "${hydra.job.num}" and cfg.hydra.job.chdir is False


def test_no_task_config_pastes_its_own_hydra_block():
    for path in CONF_DIR.glob("*.yaml"):
        assert not re.search(r"^hydra:", path.read_text(), re.MULTILINE), path.name
