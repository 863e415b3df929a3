"""The options both engines share are checked once, with the same messages (only XLB's inlet minimum differs)."""

from __future__ import annotations

import pytest

from windplan.cfd import CfdError, make_solver
from windplan.cfd.lbmpy_engine import LbmpySolver
from windplan.cfd.options import EngineOptions
from windplan.cfd.xlb_engine import XlbSolver  # a dataclass: xlb itself is imported only to run

SHARED_BAD = [({"smagorinsky": -0.1}, "smagorinsky must be >= 0.0"),
              ({"smagorinsky": float("nan")}, "smagorinsky must be finite"),
              ({"buffer_cells": -1}, "buffer_cells must be an integer >= 0"),
              ({"buffer_cells": 2.5}, "buffer_cells must be an integer >= 0"),
              ({"buffer_cells": True}, "buffer_cells must be an integer >= 0"),
              ({"inlet_clearance": 1.5}, "inlet_clearance must be an integer"),
              ({"sponge_tau": 0.5}, "sponge_tau must be > 0.5"),
              ({"initial_noise": -1.0}, "initial_noise must be >= 0.0"),
              ({"max_lattice_velocity": 0.0}, "max_lattice_velocity must be > 0.0"),
              ({"density_bounds": (1.05, 1.2)}, "density_bounds must enclose 1"),
              ({"density_bounds": 1.0}, "density_bounds must be two numbers"),
              ({"max_density_drift": "lots"}, "max_density_drift must be a number")]


@pytest.mark.parametrize(("bad", "message"), SHARED_BAD)
@pytest.mark.parametrize("engine", [LbmpySolver, XlbSolver])
def test_both_engines_refuse_the_same_bad_shared_option_with_the_same_message(engine, bad, message):
    with pytest.raises(CfdError, match=message):
        engine(**bad)


def test_the_shared_options_are_one_definition():
    lbm, xlb = LbmpySolver(threads=1, buffer_cells=4.0), XlbSolver(buffer_cells=4.0)
    assert isinstance(lbm, EngineOptions) and isinstance(xlb, EngineOptions)
    assert lbm.buffer_cells == xlb.buffer_cells == 4 and isinstance(lbm.buffer_cells, int)
    assert lbm.shared_summary() == xlb.shared_summary()
    assert lbm.buffer_cells_for(200) == 4 and LbmpySolver(threads=1).buffer_cells_for(200) == 25


def test_only_the_inlet_minimum_differs():
    assert LbmpySolver(threads=1, inlet_clearance=0).inlet_clearance == 0
    with pytest.raises(CfdError, match=r"inlet_clearance must be an integer >= 1 for XLB \(its inlet nodes"):
        XlbSolver(inlet_clearance=0)


def test_an_unknown_option_is_a_cfd_error_naming_it():
    with pytest.raises(CfdError, match="bad option for the lbmpy engine.*smagorinksy"):
        make_solver("lbmpy", smagorinksy=0.1)
