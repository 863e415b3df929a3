"""XLB against lbmpy on one box building: the time-averaged flows must agree (slow, needs both engines).

Case: 48 x 24 x 24 cells of 4 m, one 8-cell cube 12 cells behind the inlet, city-scale log-law
wind of 5 m/s at 10 m, both engines with Smagorinsky C = 0.2 (lbmpy's convention), periodic
sides, free-slip top, their default sponge + pressure outlets; 4,000 steps (about 3.7
flow-throughs), averages every 10 steps from step 2,001. About 45 s of XLB and 8 s of lbmpy
on a loaded 2-core CPU.

Measured here (December 2026, xlb 0.3.1 / jax 0.10.1, lbmpy 2.0, seed 1), normalised L2
difference ||a_xlb - a_lbmpy||_2 / ||a_lbmpy||_2 over fluid cells:

    mean velocity (u, v, w together) 0.040;  u 0.030,  v 0.28,  w 0.33;  k 0.67

and for k, fields without skill against lbmpy: still air 1 (exactly), the best uniform k 0.980,
XLB's k values shuffled over the fluid cells 1.318.

v and w are small (their norms are a few % of u's), so their relative differences are large
although their absolute ones are as small as u's. k: mean over the block's wake (12 cells
behind it, block width, up to 2 cells above the roof) 0.0226 m^2/s^2 lbmpy, 0.0198 XLB;
mean over all fluid cells 0.0031 lbmpy, 0.0106 XLB (XLB keeps a background of about 0.01
upstream of the block, lbmpy about 1e-4), both far below the inlet top's 1/2 U^2 = 27.5.
Before the lbmpy engine used the discrete D3Q19 equilibrium (it had lbmpy's default
continuous-Maxwellian one), lbmpy's k grew downstream at every height, in the empty channel
too (0.005 -> 2.0 m^2/s^2 across 40 cells), k's nL2 was 0.99 and the mean velocity's 0.090.
"""

from __future__ import annotations

import numpy as np
import pytest

from windplan.cfd import Inflow, Schedule
from windplan.geometry import Scene

pytest.importorskip("xlb")
pytest.importorskip("lbmpy")

SHAPE = (48, 24, 24)
K_NL2_BOUND = 0.8  # measured 0.667; fields without skill: still air 1, uniform k 0.980, shuffled 1.318


def _nl2(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return float(np.linalg.norm((a - b)[..., mask]) / np.linalg.norm(b[..., mask]))


@pytest.mark.slow
def test_xlb_agrees_with_lbmpy_on_a_box_building():
    from windplan.cfd.lbmpy_engine import LbmpySolver
    from windplan.cfd.xlb_engine import XlbSolver

    nx, ny, nz = SHAPE
    occ = np.zeros(SHAPE, dtype=bool)
    h = nz // 3
    occ[nx // 4:nx // 4 + h, ny // 2 - h // 2:ny // 2 + h // 2, :h] = True
    scene = Scene(occ, dx=4.0, name="cross-validation box")
    schedule = Schedule(4000, 2001, 10, check_every=500)
    ref = LbmpySolver(threads=1, smagorinsky=0.2).solve(scene, Inflow(5.0), schedule, seed=1)
    res = XlbSolver(smagorinsky=0.2).solve(scene, Inflow(5.0), schedule, seed=1)
    assert ref.stable, ref.diagnostics.reason
    assert res.stable, res.diagnostics.reason

    fluid = ~occ
    overall = _nl2(res.fields[:3], ref.fields[:3], fluid)
    per_channel = [_nl2(res.fields[i], ref.fields[i], fluid) for i in range(3)]
    k = _nl2(res.fields[3], ref.fields[3], fluid)
    print(f"\nnL2 mean velocity {overall:.4f}; u, v, w {per_channel[0]:.4f} {per_channel[1]:.4f} "
          f"{per_channel[2]:.4f}; k {k:.4f}; MLUPS lbmpy {ref.diagnostics.mlups:.1f} xlb {res.diagnostics.mlups:.2f}")
    assert overall < 0.08
    assert per_channel[0] < 0.06
    # The cross components are small: bound their difference against the streamwise scale instead.
    for i in (1, 2):
        assert np.linalg.norm((res.fields[i] - ref.fields[i])[fluid]) < 0.1 * np.linalg.norm(ref.fields[0][fluid])
    # Both see the block's recirculation on the floor behind it.
    wake = (slice(nx // 4 + h, nx // 4 + h + 4), slice(ny // 2 - 1, ny // 2 + 1), 0)
    assert res.u[wake].mean() < 0.0 and ref.u[wake].mean() < 0.0
    assert np.isfinite(k) and np.all(res.k >= 0.0)
    # k is unsteadiness: small everywhere against the inlet top's kinetic energy (lbmpy's was
    # ~1 m^2/s^2 on average before its equilibrium was fixed) ...
    top_ke = 0.5 * float(Inflow(5.0).velocity(np.array([(nz - 0.5) * scene.dx]))[0]) ** 2
    assert res.k[fluid].mean() < 1e-3 * top_ke and ref.k[fluid].mean() < 1e-3 * top_ke
    # ... and the block's wake carries the same k in both engines.
    behind = (slice(nx // 4 + h, nx // 4 + h + 12), slice(ny // 2 - h // 2, ny // 2 + h // 2), slice(0, h + 2))
    ratio = ref.k[behind].mean() / res.k[behind].mean()
    print(f"wake k lbmpy {ref.k[behind].mean():.4f} xlb {res.k[behind].mean():.4f} (ratio {ratio:.2f}); "
          f"fluid-mean k lbmpy {ref.k[fluid].mean():.4f} xlb {res.k[fluid].mean():.4f}; 1/2 U_top^2 {top_ke:.1f}")
    assert 0.67 < ratio < 1.5
    # k's field agrees better than any prediction without skill: still air (nL2 = 1 exactly), the best
    # uniform k, and XLB's own values put into the wrong cells (shuffled); each of them fails the bound.
    bound = K_NL2_BOUND
    no_skill = {"still air": np.zeros_like(ref.k), "uniform k": np.full_like(ref.k, ref.k[fluid].mean()),
                "shuffled": _shuffled(res.k, fluid)}
    for name, field in no_skill.items():
        print(f"k nL2 of {name}: {_nl2(field, ref.k, fluid):.3f}")
        assert _nl2(field, ref.k, fluid) > bound, name
    assert k < bound


def _shuffled(field: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``field`` with its values over ``mask`` permuted (a field with the right values in the wrong places)."""
    out = field.copy()
    out[mask] = np.random.default_rng(0).permutation(field[mask])
    return out
