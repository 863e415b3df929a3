"""The study's paired statistics and report on journal records whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest
from study_helpers import record

from windplan.study import bootstrap_mean_ci, markdown, scene_groups, summarise_study


def test_the_summary_is_the_paired_statistics_of_the_missions():
    records = [record(0, 0.10, 0.05), record(1, 0.20, 0.10), record(2, 0.10, 0.12, contacts=(0, 1)),
               record(3, 0.30, 0.15), record(5, 0.07, 0.07)]  # the last: the same path, a tie
    blown = record(4, 0.01, 0.01)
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


def test_the_surrogate_share_is_stated_only_for_a_cfd_improvement_that_excludes_zero():
    def with_surrogate(mission, naive, cfd, surrogate):
        r = record(mission, naive, cfd)
        r["plans"]["vehicle_surrogate"] = record(mission, naive, surrogate)["plans"]["vehicle_cfd"]
        return r

    clear = [with_surrogate(i, 0.10, 0.06, 0.08) for i in range(6)]
    assert summarise_study(clear, {"g": ["a"]})["g"]["surrogate_keeps"] == pytest.approx(0.5)
    mixed = [with_surrogate(0, 0.10, 0.06, 0.08), with_surrogate(1, 0.10, 0.13, 0.08)]  # CFD gain not significant
    assert summarise_study(mixed, {"g": ["a"]})["g"]["surrogate_keeps"] is None


def test_scene_groups_put_the_procedural_scenes_together():
    assert scene_groups(["scenario1", "courtyards-tunnel-s1000"]) == {
        "held-out procedural": ["courtyards-tunnel-s1000"], "all": ["scenario1", "courtyards-tunnel-s1000"],
        "scenario1": ["scenario1"], "courtyards-tunnel-s1000": ["courtyards-tunnel-s1000"]}
    assert list(scene_groups(["scenario1"])) == ["all", "scenario1"]
