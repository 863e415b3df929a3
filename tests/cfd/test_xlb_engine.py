"""The XLB engine on tiny grids: protocol and factory, still air, bad inputs, boundary masks, a short run, verdicts.

One 32 x 16 x 16 grid and one configuration throughout, so XLB's operators are built and the
step jitted once per session (about 15-20 s on a loaded 2-core CPU); the rest is fast.
"""

from __future__ import annotations

import numpy as np
import pytest

from windplan.cfd import CfdError, FlowResult, Inflow, Schedule, Solver, make_solver
from windplan.conventions import FIELD_CHANNELS
from windplan.geometry import Scene

pytest.importorskip("xlb")
pytest.importorskip("jax")

from windplan.cfd.xlb_engine import SMAGORINSKY_TO_XLB, XlbSolver, _specular_top


@pytest.fixture(scope="module")
def xlb_solver() -> XlbSolver:
    return XlbSolver()


@pytest.fixture(scope="module")
def xlb_box_result(xlb_solver, box_scene) -> FlowResult:
    return xlb_solver.solve(box_scene, Inflow(5.0), Schedule(300, 151, 10, check_every=100), seed=1)


def test_factory_and_protocol():
    s = make_solver("xlb", outlet="extrapolation")
    assert isinstance(s, XlbSolver) and isinstance(s, Solver) and s.name == "xlb"
    assert s.outlet == "extrapolation" and s.lattice_name == "D3Q19"
    assert make_solver("XLB", collision="kbc").lattice_name == "D3Q27"


def test_still_air_is_exact_zero(xlb_solver, box_scene):
    res = xlb_solver.solve(box_scene, Inflow(0.0), Schedule.preset("test"))
    assert res.stable and res.diagnostics.steps == 0
    assert res.fields.shape == (len(FIELD_CHANNELS), *box_scene.shape) and np.all(res.fields == 0.0)


@pytest.mark.parametrize("options, message", [
    ({"collision": "kbc", "lattice": "D3Q19"}, "D3Q27"),
    ({"collision": "mrt"}, "collision"),
    ({"outlet": "zero_gradient"}, "outlet"),
    ({"backend": "warp"}, "JAX"),
    ({"inlet_clearance": 0}, "inlet_clearance"),
    ({"buffer_cells": -1}, "buffer_cells"),
    ({"sponge_tau": 0.5}, "sponge_tau"),
    ({"density_bounds": (1.1, 1.2)}, "enclose"),
    ({"smagorinsky": float("nan")}, "smagorinsky"),
])
def test_bad_options_raise(options, message):
    with pytest.raises(CfdError, match=message):
        XlbSolver(**options)


def test_bad_scenes_and_schedules_raise(xlb_solver, empty_scene):
    occ = np.zeros((32, 16, 16), dtype=bool)
    occ[0, 4:8, :3] = True
    with pytest.raises(CfdError, match="inlet"):
        xlb_solver.solve(Scene(occ, dx=4.0), Inflow(5.0), Schedule.preset("test"))
    occ = np.zeros((32, 16, 16), dtype=bool)
    occ[-1, 4:8, :3] = True
    with pytest.raises(CfdError, match="outlet"):
        XlbSolver(buffer_cells=0).solve(Scene(occ, dx=4.0), Inflow(5.0), Schedule.preset("test"))
    with pytest.raises(CfdError, match="buffer"):
        xlb_solver.solve(Scene(np.zeros((6, 8, 8), dtype=bool), dx=4.0), Inflow(5.0), Schedule.preset("test"))
    with pytest.raises(CfdError, match="Schedule"):
        xlb_solver.solve(empty_scene, Inflow(5.0), {"total_steps": 10})
    with pytest.raises(CfdError, match="Scene"):
        xlb_solver.solve(np.zeros((8, 8, 8)), Inflow(5.0), Schedule.preset("test"))


def test_smagorinsky_constant_matches_lbmpy_convention():
    # XLB: 36 Cx^2 sqrt(Q); lbmpy / Hou et al.: 18 sqrt(2) C^2 sqrt(Q).
    assert 36 * SMAGORINSKY_TO_XLB**2 == pytest.approx(18 * np.sqrt(2))


def test_free_slip_top_is_a_shifted_mirror():
    import jax.numpy as jnp

    from windplan.cfd.xlb_engine import _import_xlb

    xlb = _import_xlb()
    vs = xlb.velocity_set.D3Q19(precision_policy=xlb.PrecisionPolicy.FP32FP32, compute_backend=xlb.ComputeBackend.JAX)
    c = np.asarray(vs._c)
    rng = np.random.default_rng(0)
    f_pre = rng.random((19, 5, 4, 3)).astype(np.float32)
    f_post = rng.random((19, 5, 4, 3)).astype(np.float32)
    top = np.ones((5, 4), dtype=bool)
    top[2, 1] = False  # a building reaching the top keeps its values
    out = np.asarray(_specular_top(jnp.asarray(f_pre), jnp.asarray(f_post), c, jnp.asarray(top)))
    for l in range(19):
        if c[2, l] != -1:
            assert np.array_equal(out[l], f_post[l])
            continue
        m = next(i for i in range(19) if c[0, i] == c[0, l] and c[1, i] == c[1, l] and c[2, i] == 1)
        expect = np.roll(f_pre[m, :, :, -1], (c[0, l], c[1, l]), axis=(0, 1))
        assert np.array_equal(out[l][:, :, -1][top], expect[top])
        assert out[l][2, 1, -1] == f_post[l][2, 1, -1]
        assert np.array_equal(out[l][:, :, :-1], f_post[l][:, :, :-1])
    # Mass leaving the top plane upwards comes back downwards, all of it.
    up = [i for i in range(19) if c[2, i] == 1]
    down = [i for i in range(19) if c[2, i] == -1]
    full = np.asarray(_specular_top(jnp.asarray(f_pre), jnp.asarray(f_post), c, jnp.ones((5, 4), dtype=bool)))
    assert full[down][:, :, :, -1].sum() == pytest.approx(f_pre[up][:, :, :, -1].sum(), rel=1e-6)


def test_boundary_masks_on_edges(xlb_solver, box_scene):
    sim = xlb_solver.prepare(box_scene, Inflow(5.0))
    c = sim.runner.c
    a = {k: np.asarray(v) for k, v in sim.arrays.items()}
    # The inlet misses exactly the populations coming from x < 0, on every node of its plane, edges included.
    assert np.array_equal(a["inlet_missing"][:, 0, 0, 0], c[0] == 1)
    assert np.array_equal(a["outlet_missing"][:, 1, 0, -1], c[0] == -1)
    # Floor nodes miss the upward populations (their source is below ground); no top or x wrap-around.
    assert np.array_equal(a["wall_missing"][:, 5, 3, 0], c[2] == 1)
    assert not a["wall_missing"][:, :, :, -1][c[2] == -1].any()
    # Above the floor, the inlet plane's populations from x < 0 are the inlet's, not the wall's.
    assert not a["wall_missing"][:, 0, :, 1:][c[0] == 1].any()
    # A node beside the block (x = 9, block from x = 10) misses what would come out of the block.
    assert np.array_equal(a["wall_missing"][:, 9, 7, 3], (c[0] == -1) & (c[2] == 0) & (np.abs(c[1]) <= 1)
                          | ((c[0] == -1) & (c[2] == -1)) | ((c[0] == -1) & (c[2] == 1)))
    assert not a["wall_missing"][:, box_scene.occupancy].any()
    omega = a["omega"]
    assert omega[0, 0, 0] == pytest.approx(1.0 / sim.units.tau) and omega[-1, 0, 0] == pytest.approx(1.0, rel=1e-6)
    assert np.all(omega[box_scene.occupancy] == 1.0)


def test_box_run_is_stable_and_masked(xlb_box_result, box_scene):
    res = xlb_box_result
    d = res.diagnostics
    assert res.stable, d.reason
    assert d.steps == 300 and d.samples == 15 and d.engine == "xlb" and d.mlups > 0.0
    assert 0.95 < d.density_min <= d.density_max < 1.05
    assert np.all(res.fields[:, box_scene.occupancy] == 0.0) and np.isfinite(res.fields).all()
    assert np.all(res.k >= 0.0)
    # Upstream of the block the log law enters: within 15 % above the first cells.
    z = box_scene.axis_centres(2)
    inlet = res.inflow.velocity(z)
    assert np.allclose(res.u[2:6].mean(axis=(0, 1))[3:], inlet[3:], rtol=0.15)
    # Behind the block, near the floor, a wake.
    assert res.u[14:18, 7:9, 1:4].mean() < 0.3 * res.u[2:6, 7:9, 1:4].mean()


def test_verdicts_never_raise(xlb_solver, box_scene):
    strict = XlbSolver(max_lattice_velocity=0.01)
    res = strict.solve(box_scene, Inflow(5.0), Schedule(20, 10, 5, check_every=10))
    assert not res.stable and "peak lattice velocity" in res.diagnostics.reason
    assert np.isnan(res.fields).all() and res.diagnostics.verdict.startswith("unstable: ")
    sim = xlb_solver.prepare(box_scene, Inflow(5.0))
    sim.f = sim.f.at[3, 12, 3, 8].set(float("nan"))
    check = sim.check()
    assert not check.stable and "NaN" in check.reason


def test_sampled_steps_match_a_float64_numpy_accumulation(xlb_solver, box_scene):
    """The in-place sums of u and u.u give the mean and k of the per-component fp64 numpy reference."""
    sim = xlb_solver.prepare(box_scene, Inflow(5.0), seed=5)
    sim.run(100)
    ref_u = np.zeros((3, *box_scene.shape))
    ref_uu = np.zeros((3, *box_scene.shape))
    for _ in range(20):
        sim.run(3, sample=True)
        u = sim.moments()[1].astype(np.float64)
        ref_u += u
        ref_uu += u * u
    mean, k = sim.averages()
    ref_mean = ref_u / 20
    ref_k = 0.5 * np.maximum(ref_uu / 20 - ref_mean**2, 0.0).sum(axis=0)
    body = (slice(1, -1),)  # the inlet and outlet planes copy their neighbours in averages()
    assert sim.samples == 20
    assert np.abs(mean - ref_mean)[(slice(None), *body)].max() < 1e-12
    assert np.abs(k - ref_k)[body].max() < 1e-6 * ref_k[body].max()
