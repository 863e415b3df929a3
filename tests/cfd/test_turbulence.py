"""The synthetic inflow turbulence: its statistics, its target profiles, its refusals, and the engine's turbulent inlet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windplan.cfd import CfdError, Inflow, Schedule
from windplan.cfd.turbulence import DigitalFilterInflow, InflowTurbulence, en1991_z_min
from windplan.geometry import Scene


def _signal(spec: InflowTurbulence, inflow: Inflow, ny=24, nz=12, dx=4.0, dt=0.5, n=6000, periodic=True):
    z = (np.arange(nz) + 0.5) * dx
    gen = DigitalFilterInflow(spec, z, inflow.velocity(z), inflow.friction_velocity, inflow.z0, ny, dx, dt,
                              periodic, seed=3)
    return gen, np.stack([gen.advance() for _ in range(n)])  # (n, 3, ny, nz)


def _integral(acf: np.ndarray, step: float) -> float:
    """Integral of an autocorrelation up to its first zero crossing (trapezoid)."""
    stop = int(np.argmax(acf <= 0)) if (acf <= 0).any() else acf.size
    return float(np.trapezoid(acf[:stop], dx=step)) if stop > 1 else 0.0


def test_the_generator_imposes_the_target_stresses_and_scales():
    inflow = Inflow(5.0, z0=0.5, z_ref=10.0)
    spec = InflowTurbulence(profile="uniform", intensity=0.2, length_scale=40.0, sigma_ratios=(0.75, 0.5),
                            plane_ratios=(0.3, 0.3), shear_stress=True)
    gen, x = _signal(spec, inflow)
    k = 6  # a cell 26 m up
    sigma = x.std(axis=(0, 2))
    # 6,000 planes of 0.5 s hold ~400 integral times (T = 40 m / ~6 m/s): the sample variance is within ~10 %.
    np.testing.assert_allclose(sigma[:, k], gen.sigma[:, k], rtol=0.1)
    uw = (x[:, 0, :, k] * x[:, 2, :, k]).mean()
    assert uw == pytest.approx(-inflow.friction_velocity**2, rel=0.15)
    assert abs((x[:, 0, :, k] * x[:, 1, :, k]).mean()) < 0.1 * gen.sigma[0, k] * gen.sigma[1, k]
    u = x[:, 0, :, k] - x[:, 0, :, k].mean(axis=0)
    acf_t = np.array([(u[: len(u) - lag] * u[lag:]).mean() for lag in range(60)]) / (u * u).mean()
    assert _integral(acf_t, gen.dt) == pytest.approx(gen.time_scale[k], rel=0.25)
    acf_y = np.array([(u * np.roll(u, lag, axis=1)).mean() for lag in range(12)]) / (u * u).mean()
    # The lateral integral length against L^y = 0.3 * 40 m (3 cells: the trapezoid over 4 m cells is coarse).
    assert _integral(acf_y, 4.0) == pytest.approx(12.0, rel=0.3)


def test_en1991_profiles_follow_the_standard():
    spec = InflowTurbulence()
    assert en1991_z_min(0.3) == pytest.approx(5.0) and en1991_z_min(1.0) == pytest.approx(10.0)
    assert en1991_z_min(0.001) == 1.0 and en1991_z_min(5.0) == 10.0  # clipped to the table's ends
    z0 = 0.5
    assert spec.intensity_at(10.0, z0) == pytest.approx(1.0 / math.log(20.0))
    alpha = 0.67 + 0.05 * math.log(z0)
    assert spec.length_at(50.0, z0) == pytest.approx(300.0 * (50.0 / 200.0) ** alpha)
    low = en1991_z_min(z0)
    assert spec.intensity_at(1.0, z0) == pytest.approx(spec.intensity_at(low, z0))
    inflow = Inflow(5.0, z0=z0, turbulence={"profile": "en1991"})
    sig = spec.sigmas(np.array([20.0]), inflow.velocity(np.array([20.0])), z0)
    assert inflow.target_tke(np.array([20.0]))[0] == pytest.approx(0.5 * (sig**2).sum())


@pytest.mark.parametrize(("options", "message"), [
    ({"profile": "uniform", "intensity": -0.1, "length_scale": 1.0}, r"intensity must lie in \[0, 1\]"),
    ({"profile": "uniform", "intensity": 1.5, "length_scale": 1.0}, r"intensity must lie in \[0, 1\]"),
    ({"profile": "uniform", "intensity": 0.1, "length_scale": 0.0}, "length_scale .* must be > 0"),
    ({"profile": "uniform", "intensity": 0.1, "length_scale": -2.0}, "length_scale .* must be > 0"),
    ({"profile": "uniform", "intensity": 0.1}, "needs intensity and length_scale"),
    ({"generator": "sem"}, "unknown inflow turbulence generator 'sem'"),
    ({"profile": "karman"}, "unknown inflow turbulence profile 'karman'"),
    ({"intensty": 0.1}, r"unknown inflow turbulence option\(s\) \['intensty'\]"),
    ({"sigma_ratios": [0.7]}, "sigma_ratios must be two numbers"),
])
def test_bad_turbulence_options_are_one_line_errors(options, message):
    with pytest.raises(CfdError, match=message) as info:
        Inflow(5.0, turbulence=options)
    assert "\n" not in str(info.value)


def test_length_scales_larger_than_the_domain_are_refused(solver):
    scene = Scene(np.zeros((24, 12, 12), dtype=bool), dx=1.0)
    inflow = Inflow(5.0, z0=0.01, z_ref=5.0,
                    turbulence={"profile": "uniform", "intensity": 0.1, "length_scale": 30.0})
    with pytest.raises(CfdError, match="longitudinal L_u\\^x 30 m exceeds the domain's 24 m"):
        solver.solve(scene, inflow, Schedule.preset("test"))
    wide = Inflow(5.0, z0=0.01, z_ref=5.0, turbulence={"profile": "uniform", "intensity": 0.1, "length_scale": 10.0,
                                                       "plane_ratios": [2.0, 0.5]})
    with pytest.raises(CfdError, match="lateral L\\^y 20 m exceeds the domain's 12 m"):
        solver.solve(scene, wide, Schedule.preset("test"))


def test_laminar_is_the_absence_of_turbulence():
    assert Inflow(5.0).turbulence is None
    assert Inflow(5.0, turbulence={"generator": "none"}).turbulence is None
    assert Inflow(5.0, turbulence=None).target_tke(np.array([10.0]))[0] == 0.0


def test_the_turbulent_inlet_feeds_turbulence_the_laminar_one_does_not(solver):
    """An empty channel: the synthetic inlet's k reaches the middle of the domain near its target."""
    scene = Scene(np.zeros((32, 16, 12), dtype=bool), dx=4.0)
    turbulent = Inflow(5.0, z0=0.5, z_ref=10.0,
                       turbulence={"profile": "uniform", "intensity": 0.15, "length_scale": 24.0,
                                   "sigma_ratios": [1.0, 1.0], "plane_ratios": [0.5, 0.5], "shear_stress": False})
    schedule = Schedule(3000, 600, 6, check_every=500)
    hot = solver.solve(scene, turbulent, schedule, seed=2)
    cold = solver.solve(scene, Inflow(5.0, z0=0.5, z_ref=10.0), schedule, seed=2)
    assert hot.stable and cold.stable
    z = (np.arange(12) + 0.5) * 4.0
    mid = slice(2, 10)
    k_hot = hot.k[8:16, :, mid].mean()
    target = turbulent.target_tke(z[mid]).mean()
    # 2,400 averaged steps are ~30 integral times: k is known to ~25 %; the inlet decays little over 48 m.
    assert 0.5 * target < k_hot < 1.5 * target
    assert cold.k[8:16, :, mid].mean() < 0.02 * target
    summary = hot.diagnostics.extra["inlet_turbulence"]
    assert summary["profile"] == "uniform" and summary["update_every_steps"] >= 1


def test_the_xlb_engine_refuses_a_turbulent_inlet_in_one_line():
    from windplan.cfd.xlb_engine import XlbSolver

    scene = Scene(np.zeros((16, 8, 8), dtype=bool), dx=4.0)
    with pytest.raises(CfdError, match="the xlb engine takes no turbulent inlet .* use cfd/engine=lbmpy") as info:
        XlbSolver().model_scene(scene, Inflow(5.0, turbulence={"profile": "en1991"}))
    assert "\n" not in str(info.value)
