"""CfdWind: trilinear mean flow, OU turbulence statistics, still air, seeds and bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windplan.flight import CfdWind, FlightError
from windplan.flight.wind import ESCUDIER_CAP, KAPPA
from windplan.geometry.sdf import signed_distance

DX = 0.25
ORIGIN = np.array([1.0, -2.0, 0.5])


def _centres(shape: tuple[int, int, int]) -> np.ndarray:
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    return idx, ORIGIN + (idx + 0.5) * DX


def _random_fields(shape=(5, 4, 3), seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    f = rng.normal(size=(4, *shape))
    f[3] = np.abs(f[3])
    return f


def _uniform(u=(3.0, 0.0, 0.0), k=0.6, shape=(4, 4, 4)) -> np.ndarray:
    f = np.zeros((4, *shape))
    f[:3] = np.asarray(u)[:, None, None, None]
    f[3] = k
    return f


def test_interpolation_is_exact_at_cell_centres():
    f = _random_fields()
    wind = CfdWind(f, DX, ORIGIN, turbulence=False)
    idx, pts = _centres(f.shape[1:])
    i, j, k = idx.T
    np.testing.assert_allclose(wind.mean(pts), f[:3, i, j, k].T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(wind.tke(pts), f[3, i, j, k], rtol=0, atol=1e-12)


def test_interpolation_is_linear_between_centres():
    # trilinear interpolation reproduces any field linear in x, y, z exactly inside the centres' hull
    shape = (5, 4, 3)
    _, c = _centres(shape)
    lin = np.array([[0.5, 1.0, -2.0, 3.0], [1.0, 0.0, 0.5, 0.0], [-1.0, 2.0, 0.0, 1.0], [2.0, 0.1, 0.2, 0.3]])
    f = np.stack([(a + c @ np.array([b, cc, d])).reshape(shape) for a, b, cc, d in lin])
    wind = CfdWind(f, DX, ORIGIN, turbulence=False)
    rng = np.random.default_rng(1)
    lo, hi = ORIGIN + 0.5 * DX, ORIGIN + (np.array(shape) - 0.5) * DX
    pts = lo + rng.random((200, 3)) * (hi - lo)
    expect = lin[:, :1].T + pts @ lin[:, 1:].T
    np.testing.assert_allclose(wind.mean(pts), expect[:, :3], atol=1e-12)
    np.testing.assert_allclose(wind.tke(pts), expect[:, 3], atol=1e-12)
    # and a random field is the average of its two neighbours halfway between them
    g = _random_fields(shape, seed=3)
    w2 = CfdWind(g, DX, ORIGIN, turbulence=False)
    mid = ORIGIN + (np.array([1, 2, 1]) + 0.5 + np.array([0.5, 0.0, 0.0])) * DX
    np.testing.assert_allclose(w2.mean(mid), 0.5 * (g[:3, 1, 2, 1] + g[:3, 2, 2, 1]), atol=1e-12)


def test_outside_the_grid_takes_the_edge_values():
    f = _random_fields()
    wind = CfdWind(f, DX, ORIGIN, turbulence=False)
    nx, ny, nz = f.shape[1:]
    # beyond the low corner, in the half cell along a face, and far beyond the high corner
    np.testing.assert_allclose(wind.mean(ORIGIN - 10.0), f[:3, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(wind.mean(ORIGIN + np.array([0.1, 0.5, 0.5]) * DX), f[:3, 0, 0, 0], atol=1e-12)
    far = ORIGIN + np.array([nx, ny, nz]) * DX + 3.0
    np.testing.assert_allclose(wind.tke(far), f[3, -1, -1, -1], atol=1e-12)


def test_still_air_gives_exactly_zero_wind():
    wind = CfdWind(np.zeros((4, 6, 5, 4)), DX, ORIGIN, seed=5)
    for i in range(200):
        w = wind.update(i * 0.002, ORIGIN + np.array([0.3, 0.6, 0.2]) + 0.001 * i)
        assert w.shape == (3,)
        assert np.all(w == 0.0)


def test_turbulence_off_gives_the_mean():
    f = _random_fields()
    wind = CfdWind(f, DX, ORIGIN, turbulence=False)
    p = ORIGIN + np.array([0.4, 0.3, 0.5])
    for i in range(5):
        np.testing.assert_array_equal(wind.update(0.01 * i, p), wind.mean(p))


def test_ou_fluctuations_have_variance_two_thirds_k_and_exponential_autocorrelation():
    u, k, ell = 3.0, 0.6, 0.2
    wind = CfdWind(_uniform((u, 0.0, 0.0), k), DX, ORIGIN, length_scale_m=ell, seed=11)
    p = ORIGIN + 2 * DX
    tau = ell / math.sqrt(u * u + 2 * k)  # the rms advection speed
    assert float(wind.time_scale(p)) == pytest.approx(tau)
    dt = tau / 5
    n = 15000
    x = np.array([wind.update(i * dt, p) for i in range(n)]) - np.array([u, 0.0, 0.0])
    var = x.var(axis=0)
    # the estimator's relative standard error here is about 2.5 %: 8 % fails sigma = sqrt(k) or sqrt(2k)
    np.testing.assert_allclose(var, 2 * k / 3, rtol=0.08)
    a = math.exp(-dt / tau)
    z = (x - x.mean(0)) / x.std(0)
    for lag, tol in ((1, 0.015), (5, 0.04), (10, 0.05)):
        rho = (z[:-lag] * z[lag:]).mean(axis=0)
        np.testing.assert_allclose(rho, a**lag, atol=tol)
    # the three components are independent
    cross = (z[:, 0] * z[:, 1]).mean(), (z[:, 1] * z[:, 2]).mean(), (z[:, 0] * z[:, 2]).mean()
    assert np.all(np.abs(cross) < 0.06)


def test_sigma_follows_the_local_tke():
    f = _uniform((0.0, 0.0, 0.0), 0.0, shape=(4, 2, 2))
    f[3, 2:] = 1.5  # k jumps between x cells 1 and 2
    wind = CfdWind(f, DX, ORIGIN, length_scale_m=0.05, seed=2)
    calm, gusty = ORIGIN + np.array([0.5, 1.0, 1.0]) * DX, ORIGIN + np.array([3.5, 1.0, 1.0]) * DX
    assert float(wind.sigma(gusty)) == pytest.approx(1.0)
    xs = np.array([wind.update(i * 0.01, gusty if i % 2 else calm) for i in range(4000)])
    assert np.all(xs[::2] == 0.0)
    np.testing.assert_allclose(xs[1::2].var(axis=0), 1.0, rtol=0.1)


def test_mixing_length_scale():
    shape = (8, 8, 8)
    occ = np.zeros(shape, bool)
    occ[5:, :, :] = True  # a wall filling x >= 5 cells
    f = _uniform((2.0, 0.0, 0.0), 0.1, shape)
    f[:, occ] = 0.0
    wind = CfdWind(f, DX, ORIGIN, occupancy=occ)
    cap = ESCUDIER_CAP * shape[2] * DX
    sdf = signed_distance(occ, DX)
    near_floor = ORIGIN + (np.array([1, 4, 0]) + 0.5) * DX  # 0.125 m up, 0.875 m from the wall
    near_wall = ORIGIN + (np.array([4, 4, 5]) + 0.5) * DX  # 1.375 m up, 0.125 m from the wall
    high = ORIGIN + (np.array([0, 4, 7]) + 0.5) * DX  # far from both: the cap
    assert float(wind.length_scale(near_floor)) == pytest.approx(KAPPA * 0.5 * DX)
    assert float(wind.length_scale(near_wall)) == pytest.approx(KAPPA * float(sdf[4, 4, 5]))
    assert float(wind.length_scale(high)) == pytest.approx(min(cap, KAPPA * min(7.5 * DX, float(sdf[0, 4, 7]))))
    assert float(wind.length_scale(high)) == pytest.approx(cap)
    speed = math.sqrt(2.0**2 + 2 * 0.1)
    assert float(wind.time_scale(near_wall)) == pytest.approx(KAPPA * float(sdf[4, 4, 5]) / speed)
    # a given length scale overrides the mixing length, a given cap replaces Escudier's
    assert float(CfdWind(f, DX, ORIGIN, occupancy=occ, length_scale_m=0.3).length_scale(near_wall)) == 0.3
    assert float(CfdWind(f, DX, ORIGIN, occupancy=occ, max_length_scale_m=0.02).length_scale(high)) == 0.02


def test_time_scale_of_the_shipped_flow_is_short(scenario1_flow):
    wind = CfdWind(scenario1_flow.fields, scenario1_flow.dx, scenario1_flow.origin, occupancy=scenario1_flow.occupancy)
    tau = wind.time_scale(np.array([[0.7, 2.0, 0.8], [2.0, 1.5, 2.4], [1.0, 2.3, 0.9]]))
    assert np.all((tau > 0.005) & (tau < 0.2))
    assert wind.describe()["buildings"] is True


def test_seeds():
    f = _uniform()
    p = ORIGIN + 2 * DX

    def run(seed):
        w = CfdWind(f, DX, ORIGIN, seed=seed)
        return np.array([w.update(i * 0.002, p) for i in range(50)])

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.allclose(run(3), run(4))
    w = CfdWind(f, DX, ORIGIN, seed=3)
    first = np.array([w.update(i * 0.002, p) for i in range(50)])
    w.reset(3)
    np.testing.assert_array_equal(np.array([w.update(i * 0.002, p) for i in range(50)]), first)


def test_update_times():
    w = CfdWind(_uniform(), DX, ORIGIN, seed=0)
    p = ORIGIN + 2 * DX
    a = w.update(1.0, p)
    np.testing.assert_array_equal(w.update(1.0, p), a)  # the same time: the same gust
    w.update(1.1, p)
    with pytest.raises(FlightError, match="back in time"):
        w.update(1.05, p)
    w.reset()
    w.update(0.0, p)
    with pytest.raises(FlightError, match="not finite"):
        w.update(0.1, np.array([np.nan, 0.0, 0.0]))


def test_usable_as_a_rotorpy_wind_profile():
    pytest.importorskip("rotorpy")
    from rotorpy.wind.default_winds import NoWind

    w = CfdWind(_uniform(), DX, ORIGIN)
    out = w.update(0.0, np.zeros(3))
    assert isinstance(out, np.ndarray) and out.shape == np.asarray(NoWind().update(0.0, np.zeros(3))).shape


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fields": np.zeros((3, 4, 4, 4))}, r"\(4, nx, ny, nz\)"),
        ({"fields": np.zeros((4, 4, 4))}, r"\(4, nx, ny, nz\)"),
        ({"fields": np.zeros((4, 0, 4, 4))}, r"\(4, nx, ny, nz\)"),
        ({"fields": np.where(np.arange(4)[:, None, None, None] == 1, np.nan, np.zeros((4, 4, 4, 4)))}, "v has 64 non-finite"),
        ({"fields": np.concatenate([np.zeros((3, 4, 4, 4)), -np.ones((1, 4, 4, 4))])}, "k must be >= 0"),
        ({"dx": 0.0}, "dx must be"),
        ({"dx": float("nan")}, "dx must be"),
        ({"dx": "big"}, "dx must be"),
        ({"origin": (0.0, 0.0)}, "origin must be"),
        ({"origin": (0.0, np.inf, 0.0)}, "origin must be"),
        ({"occupancy": np.zeros((4, 4, 3), bool)}, "occupancy must be a boolean"),
        ({"occupancy": np.zeros((4, 4, 4), int)}, "occupancy must be a boolean"),
        ({"length_scale_m": -0.1}, "length_scale_m must be"),
        ({"length_scale_m": float("nan")}, "length_scale_m must be"),
        ({"max_length_scale_m": 0.0}, "max_length_scale_m must be"),
        ({"seed": -1}, "seed must be >= 0"),
    ],
)
def test_bad_inputs_are_refused(kwargs, message):
    args = {"fields": _uniform(), "dx": DX, "origin": ORIGIN} | kwargs
    with pytest.raises(FlightError, match=message):
        CfdWind(args.pop("fields"), args.pop("dx"), args.pop("origin"), **args)


def test_bad_points_are_refused():
    w = CfdWind(_uniform(), DX, ORIGIN)
    with pytest.raises(FlightError, match=r"\(\.\.\., 3\)"):
        w.mean(np.zeros((5, 2)))
    with pytest.raises(FlightError, match="finite"):
        w.tke(np.array([0.0, np.nan, 1.0]))
    assert w.mean(np.zeros((2, 7, 3))).shape == (2, 7, 3)
    assert w.tke(np.zeros(3)).shape == ()


def test_an_inflow_length_sets_the_gusts_in_open_air_and_walls_still_limit_them():
    """With the inlet's L_u^x known, open air takes it (the inlet's own integral time L/U at low intensity);
    beside a building the mixing length of that building wins; the floor no longer caps it."""
    shape = (8, 8, 8)
    occ = np.zeros(shape, bool)
    occ[5:, :, :] = True
    f = _uniform((2.0, 0.0, 0.0), 1e-4, shape)
    f[:, occ] = 0.0
    profile = np.linspace(0.3, 1.0, shape[2])
    wind = CfdWind(f, DX, ORIGIN, occupancy=occ, inflow_length_m=profile)
    sdf = signed_distance(occ, DX)
    open_air = ORIGIN + (np.array([0, 4, 6]) + 0.5) * DX   # 0.625 m from the wall: kappa d = 0.26 m < L
    assert float(wind.length_scale(open_air)) == pytest.approx(min(profile[6], KAPPA * float(sdf[0, 4, 6])))
    far = CfdWind(f, DX, ORIGIN, occupancy=np.zeros(shape, bool), inflow_length_m=profile)
    low = ORIGIN + (np.array([2, 4, 0]) + 0.5) * DX
    assert float(far.length_scale(low)) == pytest.approx(profile[0])  # no floor cap: the inflow's own profile
    assert float(far.time_scale(low)) == pytest.approx(profile[0] / math.sqrt(4.0 + 2e-4))
    with pytest.raises(FlightError, match="inflow_length_m must be 8 finite lengths > 0"):
        CfdWind(f, DX, ORIGIN, inflow_length_m=np.ones(7))
    with pytest.raises(FlightError, match="inflow_length_m must be 8 finite lengths > 0"):
        CfdWind(f, DX, ORIGIN, inflow_length_m=np.zeros(8))
