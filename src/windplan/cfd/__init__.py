"""CFD stage: Lattice-Boltzmann wind fields over a :class:`~windplan.geometry.Scene`.

``make_solver("lbmpy")`` gives the CPU engine; ``make_solver("xlb")`` the paper's GPU solver
(needs its own extra). Every engine takes a world-frame scene, an :class:`Inflow` (log-law
wind with a direction) and a :class:`Schedule`, and returns a :class:`FlowResult` with
time-averaged u, v, w [m/s] and k [m^2/s^2] in the world frame plus diagnostics and a
stability verdict. lbmpy and pystencils are imported only when an engine is built.
"""

from windplan.cfd.engines import make_solver
from windplan.cfd.errors import CfdError, EngineFailure, EngineUnavailableError
from windplan.cfd.inflow import KAPPA, Inflow
from windplan.cfd.schedule import Schedule, flow_through_steps
from windplan.cfd.solver import Diagnostics, FlowResult, Solver
from windplan.cfd.units import AIR_VISCOSITY, LatticeUnits

__all__ = [
    "AIR_VISCOSITY",
    "KAPPA",
    "CfdError",
    "Diagnostics",
    "EngineFailure",
    "EngineUnavailableError",
    "FlowResult",
    "Inflow",
    "LatticeUnits",
    "Schedule",
    "Solver",
    "flow_through_steps",
    "make_solver",
]
