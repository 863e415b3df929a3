"""Units, inflow profile and schedules: pure numpy, no engine needed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windplan.cfd import KAPPA, CfdError, Inflow, LatticeUnits, Schedule, flow_through_steps


def test_lattice_units_round_trip():
    units = LatticeUnits(dx=4.0, u_ref=5.0, u_lat=0.05)
    assert units.dt == pytest.approx(0.05 * 4.0 / 5.0)
    assert units.velocity_to_physical(0.05) == pytest.approx(5.0)
    assert units.velocity_to_lattice(units.velocity_to_physical(0.0123)) == pytest.approx(0.0123)
    assert units.tke_to_physical(1.0) == pytest.approx((5.0 / 0.05) ** 2)
    assert units.nu_lattice == pytest.approx(1.5e-5 * units.dt / 16.0)
    # City scale: the paper's relaxation time "approaching 0.5".
    assert units.tau - 0.5 == pytest.approx(1.125e-7, rel=1e-3)


def test_still_air_units_use_the_nominal_speed():
    units = LatticeUnits.for_speed(dx=4.0, speed=0.0, u_lat=0.05)
    assert math.isfinite(units.dt) and units.u_ref == 1.0
    assert Inflow(0.0).lattice_units(4.0, 64.0).tau > 0.5


def test_log_law_profile():
    inflow = Inflow(5.0, z0=0.1, z_ref=10.0)
    assert inflow.velocity(10.0) == pytest.approx(5.0)
    assert inflow.velocity(0.0) == pytest.approx(0.0)
    assert inflow.friction_velocity == pytest.approx(KAPPA * 5.0 / math.log(101.0))
    z = np.linspace(1.0, 60.0, 20)
    assert np.all(np.diff(inflow.velocity(z)) > 0)
    assert np.allclose(inflow.tke(z), inflow.friction_velocity**2 / 0.3)
    units = inflow.lattice_units(4.0, 64.0)
    assert units.velocity_to_lattice(inflow.velocity(64.0)) == pytest.approx(0.05)


@pytest.mark.parametrize("speed", [-1.0, math.nan, math.inf, "fast"])
def test_bad_speed_raises(speed):
    with pytest.raises(CfdError, match="speed"):
        Inflow(speed)


@pytest.mark.parametrize("kwargs", [{"z0": 0.0}, {"z_ref": -1.0}, {"lattice_speed_top": 0.7},
                                    {"wind_from_deg": math.nan}])
def test_bad_inflow_parameters_raise(kwargs):
    with pytest.raises(CfdError):
        Inflow(5.0, **kwargs)


def test_schedule_presets_and_samples():
    paper = Schedule.preset("paper")
    assert (paper.total_steps, paper.average_start, paper.average_every) == (300_000, 150_000, 2_000)
    assert paper.n_samples == len(paper.sample_steps) == 76
    test = Schedule.preset("test")
    assert test.sample_steps[0] == test.average_start and test.sample_steps[-1] <= test.total_steps
    with pytest.raises(CfdError, match="unknown schedule"):
        Schedule.preset("forever")
    with pytest.raises(CfdError, match="average_start"):
        Schedule(100, 200, 10)
    with pytest.raises(CfdError):
        Schedule(100, 50, 0)


def test_schedule_in_flow_through_times():
    units = Inflow(5.0).lattice_units(4.0, 64.0)
    per = flow_through_steps(128.0, 5.0, units)
    assert per == pytest.approx(128.0 / 5.0 / units.dt)
    sched = Schedule.from_flow_throughs(4.0, 2.0, 0.1, per)
    assert sched.total_steps == round(4 * per) and sched.average_start == round(2 * per)
