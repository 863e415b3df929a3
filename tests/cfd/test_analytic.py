"""A fast analytic check of the Lattice-Boltzmann scheme the lbmpy engine runs, against an exact solution.

Plane Poiseuille flow: air between two no-slip walls ``H`` apart, driven along x by a uniform
body force ``g``, has the exact steady profile ``u(z) = g / (2 nu) z (H - z)``. The scheme is the
engine's (lbmpy's D3Q19 single-relaxation-time collision, half-way bounce-back walls, Guo's body
force) on a tiny periodic grid, set up in physical units through :class:`windplan.cfd.units.LatticeUnits`
and read back through it. With the walls half way between nodes, the scheme's steady solution is
the parabola plus a uniform wall slip ``u_s = F (4 tau - 3)(4 tau + 1) / (24 nu)`` (lattice units,
``F`` the lattice force): exact at ``tau = 3/4``, where the bound is round-off, not a tolerance, and
second order in the spacing elsewhere (``u_s / u_max = (4 tau - 3)(4 tau + 1) / (3 H^2)``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from windplan.cfd.units import AIR_VISCOSITY, LatticeUnits
from windplan.conventions import cell_centres

pytest.importorskip("lbmpy")

NZ = 10  # cells between the walls
U_LAT = 0.05  # the peak lattice speed at tau = 3/4, as the engine's inlet top (Mach about 0.09)
FORCE = 8.0 * (0.75 - 0.5) / 3.0 * U_LAT / NZ**2  # the lattice body force that gives it


@pytest.fixture(scope="module")
def channel():
    """A D3Q19 channel of 2 x 2 x NZ cells (periodic in x and y, walls below and above) driven by FORCE, with
    the relaxation rate a parameter: one compiled kernel for every tau."""
    import sympy
    from lbmpy import ForceModel, LBMConfig, Method, Stencil
    from lbmpy.boundaries import NoSlip
    from lbmpy.scenarios import LatticeBoltzmannStep, create_data_handling
    from pystencils.slicing import slice_from_direction

    handling = create_data_handling((2, 2, NZ), periodicity=(True, True, False), default_ghost_layers=1)
    step = LatticeBoltzmannStep(data_handling=handling, name="poiseuille",
                                lbm_config=LBMConfig(stencil=Stencil.D3Q19, method=Method.SRT,
                                                     relaxation_rate=sympy.Symbol("omega"),
                                                     force_model=ForceModel.GUO, force=(FORCE, 0.0, 0.0)))
    for wall in ("B", "T"):
        step.boundary_handling.set_boundary(NoSlip(), slice_from_direction(wall, 3))
    step.pre_run()
    return step


def _steady(step, tau: float) -> np.ndarray:
    """The steady lattice velocity ``(NZ,)`` along x at relaxation time ``tau``: 40 e-folds of the slowest
    mode, which decays as ``exp(-pi^2 nu t / H^2)``."""
    step.kernel_params["omega"] = 1.0 / tau
    step.run(math.ceil(40 * NZ**2 / (math.pi**2 * (tau - 0.5) / 3.0)))
    u = np.asarray(step.velocity[:, :, :, 0], dtype=float)
    assert np.ptp(u, axis=(0, 1)).max() < 1e-12  # nothing varies along or across the flow
    return u[0, 0]


def test_plane_poiseuille_flow_is_its_exact_parabola_in_physical_units(channel):
    dx = 0.01  # [m] the spacing; the velocity scale is chosen so that the air's viscosity gives tau = 3/4
    dt = (0.75 - 0.5) / 3.0 * dx**2 / AIR_VISCOSITY  # [s] the time step of that viscosity
    units = LatticeUnits(dx=dx, u_ref=U_LAT * dx / dt, u_lat=U_LAT)
    assert units.tau == pytest.approx(0.75, rel=1e-12) and units.dt == pytest.approx(dt, rel=1e-12)
    u = units.velocity_to_physical(_steady(channel, units.tau))  # [m/s]
    g = FORCE * dx / units.dt**2  # [m/s^2] the body force per unit mass
    z, height = cell_centres(NZ, dx), NZ * dx
    exact = g / (2.0 * AIR_VISCOSITY) * z * (height - z)
    assert exact.max() == pytest.approx(units.velocity_to_physical(U_LAT) * (1 - 1 / NZ**2), rel=1e-12)
    np.testing.assert_allclose(u, exact, rtol=1e-9, atol=1e-12 * exact.max())


@pytest.mark.parametrize("tau", [0.6, 1.0])
def test_away_from_tau_three_quarters_the_walls_slip_by_the_scheme_s_second_order_amount(channel, tau):
    u = _steady(channel, tau)
    nu = (tau - 0.5) / 3.0
    z = cell_centres(NZ, 1.0)
    parabola = FORCE / (2.0 * nu) * z * (NZ - z)
    slip = FORCE * (4 * tau - 3) * (4 * tau + 1) / (24 * nu)
    np.testing.assert_allclose(u - parabola, slip, rtol=1e-7)  # the parabola shifted, not bent
    assert abs(slip) / (FORCE * NZ**2 / (8 * nu)) < 0.02  # a 2 % slip on 10 cells: second order, small
