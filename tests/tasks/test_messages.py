"""What a user sees when a request is refused: one plain line, a reason, a fix; never a leaked internal.

The tasks are called in-process with composed configs; ``tests/test_scripts.py`` runs the
root scripts themselves.
"""

from __future__ import annotations

import datetime
import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from hydra.errors import InstantiationException, MissingConfigException
from matplotlib.figure import Figure

from windplan.errors import plain, plural
from windplan.planning import PlanningError
from windplan.tasks.cli import TaskError, config_number, one_line, refusals
from windplan.tasks.plan import PlanTaskError
from windplan.tasks.plan import run as plan
from windplan.tasks.scenario import scenario_option
from windplan.tasks.winds import cfd_flow

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
COARSE = ["scenario.dx=0.25", "planner.poly4d_error_m=0.05"]


def _compose(name: str, overrides: list[str], **kw):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name=name, overrides=overrides, **kw)


def _refusal(exc_type, call) -> str:
    """The message of the refusal ``call`` raises, checked to be one plain line."""
    with pytest.raises(exc_type) as info:
        call()
    text = str(info.value)
    assert "\n" not in text and "np." not in text and "\x1b" not in text, text
    return text


def _plan(tmp_path, *overrides):
    return lambda: plan(_compose("plan", ["source=naive", *COARSE, f"paths.output_dir={tmp_path / 'out'}",
                                          f"cfd_flow={tmp_path / 'none.h5'}", *overrides]))


def test_numbers_in_messages_are_plain(tmp_path):
    text = _refusal(PlanTaskError, _plan(tmp_path, "goal=[3.3,1.0,7.0]"))
    assert text == "goal (3.3, 1, 7) lies outside the domain lo=(0, 0, 0) hi=(5, 3, 3)"
    text = _refusal(PlanTaskError, _plan(tmp_path, "start=[0.2,2.0,0.8]"))
    assert text == "start (0.2, 2, 0.8) lies outside the corridor lo=(0.5, 0.5, 0.3) hi=(3.5, 2.5, 2.6)"
    assert plain((np.float64(10.0), np.float32(0.1), np.int64(3), 2.5e-7)) == "(10, 0.1, 3, 2.5e-07)"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("speed", "message"), [("-1", "speed must be >= 0 m/s, got speed=-1"),
                                                ("fast", r"speed must be a number \[m/s\], got speed=fast"),
                                                ("nan", r"speed must be finite \[m/s\], got speed=nan")])
def test_a_bad_speed_is_refused_before_anything_else(tmp_path, caplog, speed, message):
    with caplog.at_level(logging.WARNING):
        text = _refusal(PlanTaskError, _plan(tmp_path, f"speed={speed}"))
    assert re.fullmatch(message, text) and caplog.records == []  # no CFD warning first
    assert config_number("3.5", "speed") == 3.5


def test_a_plan_not_judged_on_cfd_says_why(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="windplan.tasks.plan"):
        plan(_compose("plan", ["source=naive", *COARSE, f"paths.output_dir={tmp_path}",
                               f"cfd_flow={tmp_path / 'none.h5'}"]))
    (record,) = caplog.records
    assert record.getMessage() == (
        f"plans are not judged on the CFD field: no CFD flow for scenario1 at {tmp_path / 'none.h5'}; compute it "
        f"with `python simulate.py scenario=scenario1 speed=5 wind_from_deg=270` and pass cfd_flow=<run dir>/flow.h5")


def test_the_cfd_hint_names_the_scenario_config_not_the_scene(tmp_path, two_box_occupancy):
    from windplan.geometry import Scene

    cfg = _compose("plan", ["scenario=helsinki", f"paths.output_dir={tmp_path}", f"cfd_flow={tmp_path / 'no.h5'}"],
                   return_hydra_config=True)
    assert cfg.scenario.name == "helsinki_centre" and cfg.hydra.runtime.choices.scenario == "helsinki"
    HydraConfig.instance().set_config(cfg)  # what @hydra.main does before the task runs
    try:
        scene = Scene(two_box_occupancy, 4.0, name=cfg.scenario.name)
        text = _refusal(PlanTaskError, lambda: cfd_flow(cfg.cfd_flow, scene, 5.0, 270.0,
                                                             scenario_option=scenario_option(cfg)))
    finally:
        HydraConfig.instance().cfg = None
    assert "`python simulate.py scenario=helsinki speed=5 wind_from_deg=270`" in text


def test_fly_hints_at_the_scenario_config_the_plan_recorded(tmp_path):
    from windplan.tasks.fly import FlyTaskError
    from windplan.tasks.fly import run as fly

    plan(_compose("plan", ["source=naive", *COARSE, f"paths.output_dir={tmp_path / 'plan'}",
                           f"cfd_flow={tmp_path / 'none.h5'}"]))
    saved = json.loads((tmp_path / "plan" / "plan_naive.json").read_text())
    assert saved["provenance"]["scenario_option"] == "scenario1"
    # plan.py records the default flow path of the scene, data/flows/<scene>.h5, which is also fly.py's fallback
    flows = tmp_path / "data" / "flows"
    saved["provenance"].update(scenario="helsinki_centre", scenario_option="helsinki",
                               cfd_flow=str(flows / "helsinki_centre.h5"))
    (tmp_path / "plan_city.json").write_text(json.dumps(saved))
    text = _refusal(FlyTaskError, lambda: fly(_compose("fly", [f"plan={tmp_path / 'plan_city.json'}", "backend=none",
                                                              f"paths.data_dir={tmp_path / 'data'}",
                                                              f"paths.output_dir={tmp_path / 'fly'}"])))
    assert "`python simulate.py scenario=helsinki speed=5 wind_from_deg=270`" in text and not (tmp_path / "fly").exists()
    assert text.count("helsinki_centre.h5") == 1, text  # the one place looked at, named once


def test_a_broken_checkpoint_is_one_clear_line_that_never_advises_unsafe_loading(tmp_path):
    empty = tmp_path / "empty.ckpt"
    empty.touch()
    text = _refusal(PlanTaskError, _plan(tmp_path, "source=surrogate", f"checkpoint={empty}"))
    assert text.endswith(f"checkpoint {empty} is empty (0 bytes): an interrupted copy or save? copy it again or "
                         f"re-train")

    foreign = tmp_path / "foreign.ckpt"  # a pickled object: unpickling it would import and call code
    torch.save({"state_dict": {}, "x": datetime.timedelta(seconds=1)}, foreign)
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"\x80\x02not a checkpoint" * 50)
    for path, reason in ((foreign, "holds Python objects besides tensors and plain data"),
                         (garbage, "not a PyTorch file of tensors and plain data")):
        text = _refusal(PlanTaskError, _plan(tmp_path, "source=surrogate", f"checkpoint={path}"))
        assert reason in text and "weights_only" not in text and "Re-running" not in text, text
    assert not (tmp_path / "out").exists()


def test_the_fly_yaml_examples_compose_and_the_crazyflie_one_dry_runs(tmp_path, short_plan_file):
    examples = [line.split("python fly.py", 1)[1].split("#")[0].replace("<that run dir>", str(tmp_path))
                .replace("<plan.json>", str(short_plan_file)).split()
                for line in (CONF_DIR / "fly.yaml").read_text().splitlines() if "python fly.py" in line]
    assert len(examples) == 3 and ["backend=cflib", "backend.options.uri=radio://0/80/2M/E7E7E7E7E7"] == examples[2][1:]
    for overrides in examples:
        assert _compose("fly", [*overrides, "paths.output_dir=unused"]).backend._target_.startswith("windplan.flight.")
    pytest.importorskip("cflib")
    from windplan.tasks.fly import run as fly

    report = fly(_compose("fly", [f"plan={short_plan_file}", *examples[2][1:], "backend.options.dry_run=true",
                                  f"paths.output_dir={tmp_path / 'dry'}"]))["dry_run"]
    assert next(iter(report.values()))["uri"] == "radio://0/80/2M/E7E7E7E7E7"


@pytest.fixture()
def short_plan_file(tmp_path):
    plan(_compose("plan", ["source=naive", "planner.poly4d_error_m=0.05", "goal=[1.2,2.2,0.8]",
                           f"paths.output_dir={tmp_path / 'p'}", f"cfd_flow={tmp_path / 'none.h5'}"]))
    return tmp_path / "p" / "plan_naive.json"


def test_figure_titles_count_in_the_right_number(tmp_path, short_plan_file, monkeypatch):
    from windplan.tasks.fly import run as fly

    texts: list[str] = []
    real_savefig = Figure.savefig

    def record(self, *args, **kwargs):
        texts.extend(t.get_text() for t in self.findobj(lambda o: hasattr(o, "get_text")))
        return real_savefig(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    fly(_compose("fly", [f"plan={short_plan_file}", "backend=none", "trials=1", f"paths.output_dir={tmp_path / 'fly'}"]))
    joined = "\n".join(texts)
    assert "(null, 1 trial)" in joined and "flown, 1 trial " in joined and "1 trials" not in joined
    assert [plural(n, "trial") for n in (0, 1, 2)] == ["0 trials", "1 trial", "2 trials"]


def test_refusals_turns_user_errors_into_one_line_and_lets_bugs_raise():
    @refusals
    def refused(cfg):
        raise PlanningError("start (1, 2, 3) is inside a building\n(and a second line)")

    @refusals
    def wrapped(cfg):  # what hydra.utils.instantiate makes of a stage's error
        try:
            raise TaskError("data_dir /nowhere holds no shards")
        except TaskError as exc:
            raise InstantiationException("Error in call to target 'x':\nTaskError(...)\nfull_key: data") from exc

    @refusals
    def buggy(cfg):
        return {}["missing"]

    with pytest.raises(SystemExit, match=r"^error: start \(1, 2, 3\) is inside a building; \(and a second line\)$"):
        refused(None)
    with pytest.raises(SystemExit, match=r"^error: data_dir /nowhere holds no shards$"):
        wrapped(None)
    with pytest.raises(KeyError):
        buggy(None)
    with pytest.raises(MissingConfigException) as info:
        _compose("fly", ["backend=warp"])
    assert one_line(info.value) == "In 'fly': Could not find 'backend/warp'; the options are cflib, none, sim"


def test_an_unset_mandatory_value_is_one_line():
    cfg = _compose("scene", ["scenario=mesh", "paths.output_dir=unused"])

    @refusals
    def task(cfg):
        return cfg.scenario.file

    with pytest.raises(SystemExit, match=r"^error: scenario.file is not set \(\?\?\? in the config\): give "
                                         r"scenario.file=<value>$"):
        task(cfg)


@pytest.mark.parametrize("wrote_results", [False, True])
def test_a_refused_run_leaves_its_directory_only_if_it_wrote_results(tmp_path, wrote_results):
    run_dir = tmp_path / "outputs" / "plan" / "scenario1" / "now"
    cfg = _compose("plan", ["paths.output_dir=unused"], return_hydra_config=True)
    cfg.hydra.runtime.output_dir = str(run_dir)
    (run_dir / ".hydra").mkdir(parents=True)
    (run_dir / ".hydra" / "config.yaml").write_text("source: naive\n")
    log_file = logging.FileHandler(run_dir / f"{cfg.hydra.job.name}.log")  # what Hydra's job logging opens
    logging.getLogger().addHandler(log_file)
    if wrote_results:
        (run_dir / "diagnostics.json").write_text("{}")  # e.g. simulate.py's record of an unstable run

    @refusals
    def task(cfg):
        raise PlanningError("goal (9, 9, 9) lies outside the domain")

    HydraConfig.instance().set_config(cfg)
    try:
        with pytest.raises(SystemExit, match="error: goal"):
            task(cfg)
        closed = log_file.stream is None and log_file not in logging.getLogger().handlers
    finally:
        HydraConfig.instance().cfg = None
        logging.getLogger().removeHandler(log_file)
        log_file.close()
    assert run_dir.exists() == wrote_results and (tmp_path / "outputs").exists()
    assert closed == (not wrote_results)  # the log was closed before its folder went


def test_a_config_the_task_layer_cannot_compose_is_one_task_error_line():
    from windplan.tasks import compose

    with pytest.raises(TaskError, match=r"^Could not override 'backend.bogus'.*\+backend.bogus=1$") as info:
        compose("fly", ["backend.bogus=1"])
    assert "\n" not in str(info.value)
    with pytest.raises(TaskError, match="Could not find 'backend/warp'; the options are cflib, none, sim"):
        compose("fly", ["backend=warp"])
