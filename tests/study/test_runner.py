"""The paired flight study (windplan.study) on the shipped scenario-1 CFD wind: real plans, real compiled flights;
resuming a killed study loses and doubles nothing; a bad request is one clear line."""

from __future__ import annotations

import runpy

import numpy as np
import pytest
from study_helpers import DATA, ROOT, SPEC

from windplan.study import StudyError, draw_missions, load_scene, read_records, run_study

LABELS = ("naive", "vehicle_cfd")


def _study(config, out, tmp_path, **kw):
    args = {"spec": SPEC, "missions": 3, "seed": 5, "workers": 1, "flows_dir": tmp_path / "flows", "data_dir": DATA,
            "default_trials": 2, "labels": LABELS, "progress": False} | kw
    return run_study([config], out, **args)


@pytest.fixture(scope="module")
def scenario1(scenario1_config, tmp_path_factory):
    return load_scene(scenario1_config, tmp_path_factory.mktemp("none"), DATA)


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


def test_a_killed_study_resumes_without_losing_or_doubling_a_mission(scenario1_config, tmp_path):
    whole = _study(scenario1_config, tmp_path / "whole", tmp_path)
    assert [r["mission"] for r in whole] == ["default", 0, 1, 2]
    assert len(whole[0]["plans"]["naive"]["flights"]) == 2  # the scenario's own mission, two trials, common seeds
    assert [f["seed"] for f in whole[0]["plans"]["naive"]["flights"]] == [
        f["seed"] for f in whole[0]["plans"]["vehicle_cfd"]["flights"]]
    assert all(f["fail_safe"] is None for r in whole for p in r["plans"].values() for f in p["flights"]
               if f["completed"])  # every flight records the fail-safe that ended it, none here

    out = tmp_path / "killed"
    first = _study(scenario1_config, out, tmp_path, stop_after=2)
    assert len(first) == 2
    with open(out / "missions.jsonl", "a") as fh:  # a kill in the middle of writing the third
        fh.write('{"scene": "scenario1", "mission": 1, "pla')
    resumed = _study(scenario1_config, out, tmp_path)
    on_disk = read_records(out / "missions.jsonl")
    assert [r["mission"] for r in on_disk] == [r["mission"] for r in resumed] == ["default", 0, 1, 2]
    for a, b in zip(whole, on_disk, strict=True):  # the same flights as the uninterrupted study
        assert a["plans"] == b["plans"]


def test_resuming_with_other_settings_or_a_corrupt_record_is_refused(scenario1_config, tmp_path):
    out = tmp_path / "s"
    _study(scenario1_config, out, tmp_path, missions=1, default_trials=0)
    before = (out / "missions.jsonl").read_text()
    with pytest.raises(StudyError, match=r"holds a study with other settings \(differs in \['missions'\]\)"):
        _study(scenario1_config, out, tmp_path, missions=2, default_trials=0)
    (out / "missions.jsonl").write_text("not json\n" + before)
    with pytest.raises(StudyError, match="line 1 is corrupt"):
        _study(scenario1_config, out, tmp_path, missions=1, default_trials=0)
    assert (out / "missions.jsonl").read_text() == "not json\n" + before  # nothing dropped


def test_a_scene_without_cfd_or_an_unknown_scene_is_one_clear_line(scenario1_config, tmp_path):
    from windplan.tasks.study import scene_config

    with pytest.raises(StudyError, match=r"scene courtyards-tunnel-s7 has no CFD wind at .*flight_study.py flows"):
        run_study([scenario1_config, scene_config("courtyards-tunnel-s7", DATA)], tmp_path / "x", spec=SPEC,
                  missions=1, seed=0, workers=1, flows_dir=tmp_path / "flows", data_dir=DATA, progress=False)
    assert not (tmp_path / "x").exists()  # every scene is checked before anything is written
    with pytest.raises(StudyError, match="unknown study scene 'atlantis'"):
        scene_config("atlantis", DATA)
    with pytest.raises(StudyError, match="the vehicle_surrogate plans need the surrogate's wind"):
        run_study([scenario1_config], tmp_path / "y", spec=SPEC, missions=1, seed=0, workers=1,
                  flows_dir=tmp_path / "flows", data_dir=DATA, default_trials=0, progress=False)


@pytest.mark.parametrize(("args", "line"), [
    (["--scenes", "atlantis"], "error: unknown study scene 'atlantis'"),
    (["--missions", "0"], "error: argument --missions: must be >= 1, got 0"),
    (["--workers", "two"], "error: argument --workers: must be a number, got two"),
    (["survey"], "error: argument command: invalid choice: 'survey'"),
])
def test_the_bench_refuses_a_bad_request_in_one_line(tmp_path, capsys, args, line):
    main = runpy.run_path(str(ROOT / "bench" / "flight_study.py"))["main"]
    try:
        code = main([*args, "--out", str(tmp_path / "o")])
    except SystemExit as exc:  # argparse's refusal
        code = exc.code
    lines = capsys.readouterr().err.strip().splitlines()
    assert code in (1, 2) and len(lines) == 1 and lines[0].startswith(line), lines
    assert not (tmp_path / "o").exists()
