"""The lbmpy engine on tiny grids: still air, channel, box wake, rotation, instability, bad inputs."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from windplan.cfd import CfdError, EngineUnavailableError, FlowResult, Inflow, Schedule, Solver, make_solver
from windplan.conventions import FIELD_CHANNELS
from windplan.geometry import Scene

pytest.importorskip("lbmpy")


def test_solver_satisfies_the_protocol(solver):
    assert isinstance(solver, Solver) and solver.name == "lbmpy"


def test_still_air_stays_still(solver, box_scene, test_schedule):
    res = solver.solve(box_scene, Inflow(0.0), test_schedule)
    assert res.stable and res.fields.shape == (len(FIELD_CHANNELS), *box_scene.shape)
    assert np.all(res.fields == 0.0) and not np.isnan(res.fields).any()


def test_channel_keeps_the_inlet_profile(empty_result: FlowResult, empty_scene):
    d = empty_result.diagnostics
    assert empty_result.stable, d.reason
    assert d.samples == Schedule.preset("test").n_samples and d.steps == 400
    assert 0.97 < d.density_min <= d.density_max < 1.03
    z = empty_scene.axis_centres(2)
    inlet = empty_result.inflow.velocity(z)
    u = empty_result.u[4:24].mean(axis=(0, 1))
    # Above the first cells (where the no-slip floor grows its own boundary layer) the log law survives.
    assert np.allclose(u[3:], inlet[3:], rtol=0.15), (u, inlet)
    assert np.abs(empty_result.v).mean() < 0.05 * inlet.max()
    assert np.all(empty_result.k >= 0.0)


def test_box_makes_a_wake_and_a_roof_speed_up(box_result: FlowResult, empty_result: FlowResult):
    assert box_result.stable, box_result.diagnostics.reason
    solid = box_result.solid
    assert np.all(box_result.fields[:, solid] == 0.0)
    # Near-floor centre line right behind the block (x = 14..17) against the empty channel.
    wake = box_result.u[14:18, 7:9, 1:4].mean()
    free = empty_result.u[14:18, 7:9, 1:4].mean()
    assert wake < 0.3 * free, (wake, free)
    # Above the roof's separated layer (z index 8..10, roof top at 6) the flow is faster than in the empty channel.
    roof = box_result.u[10:14, 7:9, 8:11].mean()
    assert roof > 1.05 * empty_result.u[10:14, 7:9, 8:11].mean()
    assert box_result.k[14:20, 6:10, :8].mean() > empty_result.k[14:20, 6:10, :8].mean()


def test_rotated_wind_comes_back_in_the_world_frame(solver, test_schedule):
    occ = np.zeros((24, 24, 12), dtype=bool)
    occ[10:14, 10:14, :4] = True
    scene = Scene(occ, dx=4.0)
    # Wind from the south (180) blows towards +y (north) in the world frame.
    res = solver.solve(scene, Inflow(5.0, wind_from_deg=180.0), test_schedule)
    assert res.stable, res.diagnostics.reason
    upper = (slice(None), slice(None), slice(6, 12))
    assert res.v[upper].mean() > 3.0
    assert abs(res.u[upper].mean()) < 0.1 * res.v[upper].mean()
    assert np.all(res.fields[:, occ] == 0.0)
    # The block's wake lies north of it (+y), not east.
    behind = res.v[11:13, 15:18, 1:3].mean()
    beside = res.v[15:18, 11:13, 1:3].mean()
    assert behind < 0.5 * beside


def test_injected_instability_is_detected_with_its_reason(box_scene):
    from windplan.cfd.lbmpy_engine import LbmpySolver

    # No LES at tau - 0.5 ~ 1e-7 and a fast inlet: the run blows up and must say so, not raise.
    unstable = LbmpySolver(threads=1, smagorinsky=0.0)
    res = unstable.solve(box_scene, Inflow(5.0, lattice_speed_top=0.2), Schedule(2000, 1000, 10, check_every=50))
    d = res.diagnostics
    assert not res.stable and d.verdict.startswith("unstable: ")
    assert ("NaN" in d.reason) or ("peak lattice velocity" in d.reason) or ("density" in d.reason)
    assert d.steps < 2000 and np.isnan(res.fields).all()


def test_too_fast_inlet_is_rejected_at_the_first_check(solver, box_scene):
    res = solver.solve(box_scene, Inflow(5.0, lattice_speed_top=0.45), Schedule(200, 100, 10, check_every=20))
    assert not res.stable
    assert "peak lattice velocity" in res.diagnostics.reason or "NaN" in res.diagnostics.reason


def test_seed_is_reproducible(solver, box_scene):
    sched = Schedule(60, 30, 10, check_every=30)
    a = solver.solve(box_scene, Inflow(4.0), sched, seed=3)
    b = solver.solve(box_scene, Inflow(4.0), sched, seed=3)
    c = solver.solve(box_scene, Inflow(4.0), sched, seed=4)
    assert np.array_equal(a.fields, b.fields) and not np.array_equal(a.fields, c.fields)


def test_blocked_inlet_raises(solver, test_schedule):
    occ = np.zeros((32, 16, 16), dtype=bool)
    occ[0:3, :, :8] = True
    with pytest.raises(CfdError, match="inlet"):
        solver.solve(Scene(occ, dx=4.0), Inflow(5.0), test_schedule)


def test_building_in_the_buffer_raises(solver, test_schedule):
    occ = np.zeros((32, 16, 16), dtype=bool)
    occ[29:31, 6:10, :4] = True
    with pytest.raises(CfdError, match="buffer"):
        solver.solve(Scene(occ, dx=4.0), Inflow(5.0), test_schedule)


def test_grid_too_small_for_the_buffer_raises(solver, test_schedule):
    with pytest.raises(CfdError, match="too small"):
        solver.solve(Scene(np.zeros((6, 16, 16), dtype=bool), dx=4.0), Inflow(5.0), test_schedule)


def test_bad_options_raise():
    from windplan.cfd.lbmpy_engine import LbmpySolver

    with pytest.raises(CfdError, match="sides"):
        LbmpySolver(sides="open")
    with pytest.raises(CfdError, match="outlet"):
        LbmpySolver(outlet="none")
    with pytest.raises(CfdError, match="smagorinsky"):
        LbmpySolver(smagorinsky=-0.1)
    with pytest.raises(CfdError, match="boundary_kernels"):
        LbmpySolver(boundary_kernels="lists")


def test_factory(solver):
    assert make_solver("lbmpy", threads=1).name == "lbmpy"
    with pytest.raises(CfdError, match="unknown CFD engine"):
        make_solver("openfoam")


@pytest.mark.skipif(importlib.util.find_spec("xlb") is not None, reason="xlb is installed")
def test_missing_xlb_gives_the_install_hint():
    with pytest.raises(EngineUnavailableError, match=r"pip install -e \"\.\[xlb\]\".*xlb==0\.3\.1 warp-lang==1\.10\.1"):
        make_solver("xlb")


@pytest.mark.slow
@pytest.mark.parametrize("vectorize", ["avx", "none"])
def test_other_vector_targets_agree(solver, box_scene, vectorize):
    """Scalar and AVX2 builds (compiled on first use, ~20 s each) match the default build to fp32 round-off."""
    from windplan.cfd.lbmpy_engine import LbmpySolver
    from windplan.cfd.lbmpy_kernels import _cpu_flags

    if vectorize == "avx" and not {"avx2", "fma"} <= _cpu_flags():
        pytest.skip("CPU without AVX2/FMA")
    sched = Schedule(100, 50, 10, check_every=50)
    ref = solver.solve(box_scene, Inflow(5.0), sched, seed=2)
    other = LbmpySolver(threads=1, vectorize=vectorize).solve(box_scene, Inflow(5.0), sched, seed=2)
    assert other.stable and np.allclose(other.fields[:3], ref.fields[:3], atol=1e-3)


def test_solving_keeps_the_callers_log_level():
    """lbmpy's pyximport resets the root logger once per process: check in a fresh one."""
    import subprocess
    import sys

    code = (
        "import logging, numpy as np\n"
        "from windplan.cfd import Inflow, Schedule, make_solver\n"
        "from windplan.geometry import Scene\n"
        "logging.getLogger().setLevel(logging.INFO)\n"
        "occ = np.zeros((32, 16, 16), bool); occ[10:14, 6:10, :6] = True\n"
        "make_solver('lbmpy', threads=1).solve(Scene(occ, 4.0), Inflow(3.0), Schedule(50, 25, 5, check_every=25))\n"
        "print(logging.getLogger().level)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == str(20)


def test_empty_channel_stays_steady_while_a_box_sheds_a_wake(solver):
    """k measures unsteadiness: ~0 in an empty channel with a steady inlet, clearly not behind a block.

    The bound is 1e-4 of the inlet-top kinetic energy 1/2 U_top^2, a third of the seeded initial
    noise's energy (3/2 (0.01 U_top)^2 = 3e-4 of it): the start-up noise must decay, not grow.
    Measured here: 7e-7 of it (peak 1.7e-5 m^2/s^2); with lbmpy's default continuous-Maxwellian
    D3Q19 equilibrium the peak was 2.3 m^2/s^2 (0.1 of it), growing downstream to the sponge.
    About 4 s.
    """
    shape = (32, 16, 16)
    sched = Schedule(3000, 1501, 10, check_every=500)
    empty = solver.solve(Scene(np.zeros(shape, dtype=bool), dx=4.0), Inflow(5.0), sched, seed=1)
    occ = np.zeros(shape, dtype=bool)
    occ[10:14, 6:10, :6] = True
    box = solver.solve(Scene(occ, dx=4.0), Inflow(5.0), sched, seed=1)
    assert empty.stable and box.stable, (empty.diagnostics.reason, box.diagnostics.reason)
    top_ke = 0.5 * float(empty.inflow.velocity(np.array([(shape[2] - 0.5) * 4.0]))[0]) ** 2
    bound = 1e-4 * top_ke
    body = slice(0, shape[0] - solver.buffer_cells_for(shape[0]))  # upstream of the sponge
    assert empty.k[body].max() < bound, (empty.k[body].max(), bound)
    wake = (slice(14, 22), slice(5, 11), slice(0, 8))
    # Measured: wake 3.6e-3 m^2/s^2 (1.5 x bound), about 700 x the empty channel's in the same cells.
    assert box.k[wake].mean() > 0.5 * bound, (box.k[wake].mean(), bound)
    assert box.k[wake].mean() > 100.0 * empty.k[wake].mean()


def test_sampled_steps_match_a_float64_numpy_accumulation(solver, box_scene):
    """``run(n, sample=True)`` (the fused sampling) and ``accumulate()`` agree with fp64 numpy sums over the PDFs.

    The reference is the per-component accumulation the engine used before: u from the
    post-collision populations in fp64, running sums of u and u^2 per component, k from the
    three clipped variances. The sampled step must not change the flow itself either.
    """
    inflow = Inflow(5.0)
    fused = solver.prepare(box_scene, inflow, seed=5)
    plain = solver.prepare(box_scene, inflow, seed=5)
    c = fused.kernels.stencil.astype(np.float64)  # (19, 3)
    ref_u = np.zeros((*box_scene.shape, 3))
    ref_uu = np.zeros((*box_scene.shape, 3))
    fused.run(150)
    plain.run(150)
    for _ in range(30):
        fused.run(3, sample=True)
        plain.run(3)
        u = plain.pdfs[1:-1, 1:-1, 1:-1].astype(np.float64) @ c
        ref_u += u
        ref_uu += u * u
        plain.accumulate()
    assert np.array_equal(fused.pdfs, plain.pdfs)
    n = 30
    ref_mean = ref_u / n
    ref_k = 0.5 * np.maximum(ref_uu / n - ref_mean**2, 0.0).sum(axis=-1)
    fluid = ~box_scene.occupancy
    scale_u = inflow.lattice_speed_top
    assert fused.samples == plain.samples == n
    for sim in (fused, plain):
        mean, k = sim.averages()
        mean = np.moveaxis(mean, 0, -1)
        # fp32 round-off of the velocity (the fused kernel sums the pre-collision populations).
        assert np.abs(mean - ref_mean)[fluid].max() < 1e-6 * scale_u
        assert np.abs(k - ref_k)[fluid].max() < 2e-6 * ref_k[fluid].max()
    assert ref_k[fluid].max() > 1e-4 * scale_u**2  # the box wake is unsteady: k is tested on real fluctuations



def _boundary_scene(buffer_cells: int | None) -> Scene:
    """Buildings at the periodic seam, against the top, and (without a sponge) against the outlet plane."""
    occ = np.zeros((40, 16, 14), dtype=bool)
    occ[10:14, 6:10, :6] = True
    occ[20:23, 0:3, :9] = True
    occ[20:23, 14:16, :4] = True
    occ[25:27, 8:10, :] = True
    if buffer_cells == 0:
        occ[38:40, 5:8, :5] = True
    return Scene(occ, dx=4.0)


_BOUNDARY_CASES = [pytest.param(sides, outlet, marks=() if (sides, outlet) == ("periodic", "fixed_density")
                                else pytest.mark.slow)
                   for sides in ("periodic", "free_slip") for outlet in ("fixed_density", "extrapolation")]


@pytest.mark.parametrize(("sides", "outlet"), _BOUNDARY_CASES)
@pytest.mark.parametrize("buffer_cells", [None, 0])
def test_fused_boundaries_match_the_index_list_kernels(sides, outlet, buffer_cells):
    """The plane kernels (floor, top, fixed-density outlet) and the five-population periodic copy give lbmpy's flow.

    Against ``boundary_kernels="index"`` (every boundary from lbmpy's index lists, all 19
    populations copied across the seam) after 60 steps of an unsteady box wake on the same vector
    target: the extrapolation cases are bitwise equal; the fixed-density outlet sums its velocity
    in another order, so there the fluid populations agree to fp32 round-off (measured 4e-8 of
    populations up to 1.5e-2; a wrong link gave 1e-3).
    """
    from windplan.cfd.lbmpy_engine import LbmpySolver
    from windplan.cfd.lbmpy_kernels import _resolve_vectorize

    scene = _boundary_scene(buffer_cells)
    fluid = ~scene.occupancy
    vectorize = _resolve_vectorize("auto")  # one target for both, whatever nx
    pdfs = {}
    for mode in ("index", "fused"):
        solver = LbmpySolver(threads=1, sides=sides, outlet=outlet, buffer_cells=buffer_cells, vectorize=vectorize,
                             boundary_kernels=mode)
        sim = solver.prepare(scene, Inflow(5.0), seed=3)
        sim.run(60)
        pdfs[mode] = sim.pdfs[1:-1, 1:-1, 1:-1][fluid]
    ref, new = pdfs["index"], pdfs["fused"]
    scale = np.abs(ref).max()
    assert np.isfinite(ref).all() and scale > 1e-3
    if outlet == "extrapolation":
        assert np.array_equal(new, ref)
    else:
        assert np.abs(new - ref).max() < 2e-5 * scale


def test_auto_vectorisation_takes_avx2_wherever_the_cpu_has_it(monkeypatch):
    """The memory-bound kernel gains nothing from wider vectors: ``auto`` is AVX2 on every grid, AVX-512 only
    on a CPU without AVX2, scalar without either; an explicit choice is honoured."""
    from windplan.cfd import lbmpy_kernels

    monkeypatch.setattr(lbmpy_kernels, "_cpu_flags", lambda: {"avx512f", "avx2", "fma"})
    assert [lbmpy_kernels._resolve_vectorize("auto", nx) for nx in (40, 64, 256, 44, None)] == ["avx"] * 5
    assert lbmpy_kernels._resolve_vectorize("avx512", 40) == "avx512"
    monkeypatch.setattr(lbmpy_kernels, "_cpu_flags", lambda: {"avx512f"})
    assert lbmpy_kernels._resolve_vectorize("auto", 64) == "avx512"
    monkeypatch.setattr(lbmpy_kernels, "_cpu_flags", lambda: {"sse2"})
    assert lbmpy_kernels._resolve_vectorize("auto", 64) == "none"
