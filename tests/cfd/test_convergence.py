"""Converged statistics: batch-means errors against the truth, MSER start-up detection, the converge schedule."""

from __future__ import annotations

import json

import numpy as np
import pytest

from windplan.cfd import CfdError, Inflow, Schedule
from windplan.cfd.campaign import REJECTED_LOG, plan_samples, run_campaign
from windplan.cfd.convergence import BatchMeans, mser_truncation
from windplan.cfd.schedule import Convergence
from windplan.cfd.shards import iter_samples, list_shards


def _ar1_velocity(rng, n, shape, a, mean, sigma):
    """n samples of a 3-component AR(1) velocity field (correlation a per sample) around ``mean``."""
    u = np.empty((n, 3, *shape))
    x = rng.standard_normal((3, *shape))
    for t in range(n):
        x = a * x + np.sqrt(1 - a * a) * rng.standard_normal((3, *shape))
        u[t] = mean + sigma * x
    return u


def _batches(u, per_batch, fluid, batches=8):
    acc = BatchMeans(fluid, batches=batches)
    for b in range(len(u) // per_batch):
        chunk = u[b * per_batch:(b + 1) * per_batch]
        acc.add(chunk.sum(axis=0), (chunk * chunk).sum(axis=(0, 1)), per_batch, b * per_batch, (b + 1) * per_batch)
    return acc


def test_batch_errors_match_the_scatter_of_independent_runs():
    """The standard errors of u and k estimated inside one run equal the spread of those means across 40 runs."""
    rng = np.random.default_rng(0)
    shape, a, sigma = (6, 5, 4), 0.9, 0.3  # integral time (1 + a) / (1 - a) = 19 samples
    fluid = np.ones(shape, dtype=bool)
    runs = [_batches(_ar1_velocity(rng, 1600, shape, a, 2.0, sigma), 50, fluid).statistics() for _ in range(40)]
    means = np.stack([r.mean[0] for r in runs])
    tkes = np.stack([r.tke for r in runs])
    se_u = np.stack([r.stderr[0] for r in runs]).mean(axis=0)
    se_k = np.stack([r.stderr[3] for r in runs]).mean(axis=0)
    # Theory for the mean of an AR(1): var = sigma^2 (1 + a) / ((1 - a) N).
    theory_u = sigma * np.sqrt((1 + a) / ((1 - a) * 1600))
    assert se_u.mean() == pytest.approx(theory_u, rel=0.15)
    assert se_u.mean() == pytest.approx(means.std(axis=0, ddof=1).mean(), rel=0.15)
    assert se_k.mean() == pytest.approx(tkes.std(axis=0, ddof=1).mean(), rel=0.2)
    assert tkes.mean() == pytest.approx(1.5 * sigma**2, rel=0.05)
    err = runs[0].relative_error
    assert err["u"] == pytest.approx(np.sqrt((runs[0].stderr[0] ** 2).sum() / (runs[0].mean[0] ** 2).sum()))


def test_merging_keeps_between_b_and_2b_batches_and_the_same_mean():
    rng = np.random.default_rng(1)
    shape = (3, 3, 3)
    fluid = np.ones(shape, dtype=bool)
    u = _ar1_velocity(rng, 400, shape, 0.5, 1.0, 0.2)
    acc = _batches(u, 5, fluid, batches=4)
    assert 4 <= len(acc) < 8 and sum(acc.counts) == 400
    np.testing.assert_allclose(acc.statistics().mean, u.mean(axis=0), atol=1e-6)


def test_mser_cuts_a_start_up_transient():
    rng = np.random.default_rng(2)
    series = np.concatenate([np.linspace(5.0, 1.0, 12), 1.0 + 0.05 * rng.standard_normal(36)])
    d = mser_truncation(series)
    # The whole ramp is cut (it ends at 11); a few steady points more may go, never past the half.
    assert 11 <= d <= 24 and abs(series[d:].mean() - 1.0) < 0.03
    steady = 1.0 + 0.05 * rng.standard_normal(40)
    assert mser_truncation(steady) < 20


def test_start_up_batches_are_dropped_only_once_the_flow_is_steady():
    rng = np.random.default_rng(3)
    shape = (4, 4, 4)
    fluid = np.ones(shape, dtype=bool)
    transient = _ar1_velocity(rng, 200, shape, 0.3, 1.0, 0.05) + np.linspace(3, 0, 200)[:, None, None, None, None]
    acc = _batches(transient, 20, fluid, batches=16)
    assert acc.startup_batches() is None  # only the transient so far
    steady = _ar1_velocity(rng, 600, shape, 0.3, 1.0, 0.05)
    for b in range(30):
        chunk = steady[b * 20:(b + 1) * 20]
        acc.add(chunk.sum(axis=0), (chunk * chunk).sum(axis=(0, 1)), 20, 200 + b * 20, 220 + b * 20)
    drop = acc.startup_batches()
    assert drop is not None and drop >= 1
    kept_start = acc.starts[drop]
    acc.drop_first(drop)
    assert acc.first_step == kept_start >= 150
    assert acc.statistics().mean[0].mean() == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize(("converge", "message"), [
    ({"targets": {"q": 0.1}}, "unknown convergence target channel 'q'"),
    ({"targets": {"k": -0.1}}, "convergence target for k must be > 0"),
    ({"targets": {}}, "convergence targets must map channels"),
    ({"targets": {"k": 0.1}, "min_average": 30.0}, "unreachable within the cap"),
    ({"targets": {"k": 0.1}, "on_unconverged": "keep"}, "on_unconverged must be one of"),
    ({"targets": {"k": 0.1}, "patience": 3}, r"unknown convergence option\(s\) \['patience'\]"),
])
def test_bad_convergence_settings_are_one_line_errors(converge, message):
    with pytest.raises(CfdError, match=message) as info:
        Schedule.from_flow_throughs(20, 1, 0.02, 100.0, converge=converge)
    assert "\n" not in str(info.value)


TURBULENT = {"profile": "uniform", "intensity": 0.15, "length_scale": 24.0, "sigma_ratios": [1.0, 1.0],
             "plane_ratios": [0.5, 0.5], "shear_stress": False}


def _converge(cap_steps, targets, on_unconverged="flag"):
    return Schedule(cap_steps, 200, 4, check_every=500,
                    converge=Convergence(targets=targets, min_average_steps=400, batch_steps=40,
                                         on_unconverged=on_unconverged))


def test_a_converge_run_stops_when_its_targets_are_met(solver, box_scene):
    inflow = Inflow(5.0, z0=0.5, z_ref=10.0, turbulence=TURBULENT)
    result = solver.solve(box_scene, inflow, _converge(20000, {"u": 0.05, "k": 0.5}), seed=1)
    avg = result.averaging
    assert result.stable and avg.converged is True and avg.mode == "converge"
    assert result.diagnostics.steps < 20000 and avg.averaging_steps >= 400 and avg.startup_steps >= 196
    assert avg.relative_error["u"] <= 0.05 and avg.relative_error["k"] <= 0.5 and avg.batches >= 16
    assert result.stderr.shape == result.fields.shape and np.isfinite(result.stderr).all()
    assert (result.stderr[:, box_scene.occupancy] == 0).all() and result.stderr[3][~box_scene.occupancy].max() > 0


def test_an_unreachable_target_is_flagged_or_rejected_never_silent(tmp_path, solver, box_scene):
    inflow = {"z0": 0.5, "z_ref": 10.0, "turbulence": TURBULENT}
    result = solver.solve(box_scene, Inflow(5.0, **inflow), _converge(1200, {"k": 1e-6}), seed=1)
    assert result.stable and result.averaging.converged is False
    assert "unconverged at the cap of 1200 steps" in result.averaging.reason and "k " in result.averaging.reason
    specs = plan_samples(["box"], 2, seed=0, speed_range=(4.0, 5.0))
    flagged = run_campaign(specs, lambda gid: box_scene, solver, _converge(1200, {"k": 1e-6}), tmp_path / "flag",
                           inflow_options=inflow, progress=False)
    assert flagged.accepted == 2
    kept = [s for shard in list_shards(tmp_path / "flag") for s in iter_samples(shard)]
    assert [s.attrs["converged"] for s in kept] == [0, 0] and all(s.sampling_error["k"] > 1e-6 for s in kept)
    rejected = run_campaign(specs, lambda gid: box_scene, solver, _converge(1200, {"k": 1e-6}, "reject"),
                            tmp_path / "reject", inflow_options=inflow, progress=False)
    assert rejected.accepted == 0 and rejected.rejected == 2 and list_shards(tmp_path / "reject") == []
    lines = [json.loads(line) for line in (tmp_path / "reject" / REJECTED_LOG).read_text().splitlines()]
    assert all("unconverged at the cap" in line["reason"] for line in lines)


def test_a_fixed_schedule_records_its_sampling_error(box_result):
    avg = box_result.averaging
    assert avg.mode == "fixed" and avg.converged is None and avg.samples == box_result.diagnostics.samples
    assert 0 < avg.relative_error["u"] < 0.5 and box_result.stderr is not None
