"""The study's protocol (conf/study.yaml): sets with roles, a test set that is never calibrated on and only studied
whole, and the bench's one-line refusals of what it forbids."""

from __future__ import annotations

import runpy

import pytest
from study_helpers import ROOT

from windplan.study import SceneSet, StudyError, check_protocol

SETS = {"cal": SceneSet("cal", "calibration", ("blocks-tunnel-s2000",), 12, 0),
        "test": SceneSet("test", "test", ("courtyards-tunnel-s3000", "staggered-tunnel-s3000"), 40, 3000)}


def test_a_calibration_on_the_test_set_is_refused_and_the_test_set_is_studied_only_whole():
    check_protocol("calibrate", ("blocks-tunnel-s2000",), SETS, SETS["cal"], 12, 0)
    check_protocol("study", ("scenario1",), SETS, None, 3, 1)  # a free study of other scenes
    check_protocol("study", SETS["test"].scenes, SETS, SETS["test"], 40, 3000)  # the test set, whole
    with pytest.raises(StudyError, match="belongs to the test set 'test': a calibration on the test set is refused"):
        check_protocol("calibrate", ("blocks-tunnel-s2000", "staggered-tunnel-s3000"), SETS, None, 12, 0)
    for scenes, chosen, missions, seed in ((("courtyards-tunnel-s3000",), None, 40, 3000),
                                           (SETS["test"].scenes, SETS["test"], 10, 3000),
                                           (SETS["test"].scenes, SETS["test"], 40, 1)):
        with pytest.raises(StudyError, match=r"measured only whole, with its own missions and seed: run "
                                             r"`python bench/flight_study.py study --set test`"):
            check_protocol("study", scenes, SETS, chosen, missions, seed)
    with pytest.raises(StudyError, match="unknown role 'tuning'"):
        SceneSet("x", "tuning", ("a",), 1, 0)


def test_the_shipped_protocol_keeps_its_sets_apart():
    from windplan.tasks.study import protocol

    sets, rest = protocol()
    roles = {name: s.role for name, s in sets.items()}
    assert roles["test"] == roles["city_test"] == "test" and roles["calibration"] == "calibration"
    test_scenes = {n for s in sets.values() if s.role == "test" for n in s.scenes}
    other = {n for s in sets.values() if s.role != "test" for n in s.scenes}
    assert not test_scenes & other
    assert len(sets["test"].scenes) >= 4 and sets["test"].missions >= 40
    assert {n.split("-tunnel-")[0] for n in sets["test"].scenes} == {"courtyards", "staggered"}  # held out of training
    assert len({n.rsplit("@", 1)[0] for n in sets["city_test"].scenes}) >= 3 and sets["city_test"].missions >= 20
    assert {n.rsplit("@", 1)[1] for n in sets["city_test"].scenes} == {"270", "225"}
    assert rest["perturbations"] == ["mass=0.9", "mass=1.1", "drag=0.7", "drag=1.3"]


@pytest.mark.parametrize(("args", "line"), [
    (["calibrate", "--set", "test"], "error: scene courtyards-tunnel-s3000 belongs to the test set 'test': a calibration"),
    (["study", "--scenes", "staggered-tunnel-s3001"], "error: scene staggered-tunnel-s3001 belongs to the test set"),
    (["study", "--set", "test", "--missions", "5"], "error: scene courtyards-tunnel-s3000 belongs to the test set"),
    (["study", "--set", "holdout"], "error: unknown scene set 'holdout'"),
    (["study", "--scenes", "scenario1", "--perturb", "mass=0"], "error: the mass perturbation of vehicle"),
    (["study", "--scenes", "scenario1", "--perturb", "wings=2"], "error: unknown perturbation ['wings']"),
    (["study", "--scenes", "scenario1", "--plans", "oracle"], "error: unknown plans ['oracle']"),
    (["study", "--scenes", "scenario1", "--vehicle", "px4_sihsim_quadx"], "error: no vehicle calibration at"),
])
def test_the_bench_refuses_what_the_protocol_forbids_in_one_line(tmp_path, capsys, args, line):
    main = runpy.run_path(str(ROOT / "bench" / "flight_study.py"))["main"]
    code = main([*args, "--out", str(tmp_path / "o"), "--flows", str(tmp_path / "flows")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith(line), lines
    assert not (tmp_path / "o").exists()
