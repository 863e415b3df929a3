"""Fixtures of the CFD tests: one compiled lbmpy solver and a few tiny scenes, shared per session.

Kernels do not depend on grid size or geometry, so one compilation (or disk-cache load)
serves every test. One OpenMP thread: on tiny grids the fork/join of threads costs more than
it saves, and the CPU is shared.
"""

from __future__ import annotations

import numpy as np
import pytest

from windplan.cfd import FlowResult, Inflow, Schedule
from windplan.geometry import Scene

NX, NY, NZ = 32, 16, 16
DX = 4.0


@pytest.fixture(scope="session")
def solver():
    pytest.importorskip("lbmpy")
    from windplan.cfd.lbmpy_engine import LbmpySolver

    s = LbmpySolver(threads=1)
    s.kernels()
    return s


@pytest.fixture(scope="session")
def empty_scene() -> Scene:
    return Scene(np.zeros((NX, NY, NZ), dtype=bool), dx=DX, name="channel")


@pytest.fixture(scope="session")
def box_scene() -> Scene:
    """One 16 m x 16 m x 24 m block, 40 m behind the inlet."""
    occ = np.zeros((NX, NY, NZ), dtype=bool)
    occ[10:14, 6:10, :6] = True
    return Scene(occ, dx=DX, name="box")


@pytest.fixture(scope="session")
def test_schedule() -> Schedule:
    return Schedule.preset("test")


@pytest.fixture(scope="session")
def empty_result(solver, empty_scene, test_schedule) -> FlowResult:
    return solver.solve(empty_scene, Inflow(5.0), test_schedule, seed=1)


@pytest.fixture(scope="session")
def box_result(solver, box_scene, test_schedule) -> FlowResult:
    return solver.solve(box_scene, Inflow(5.0), test_schedule, seed=1)
