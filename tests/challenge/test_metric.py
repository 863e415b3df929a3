import numpy as np
import pytest

from windplan.challenge import (
    ChallengeWeights,
    NoFlyZone,
    challenge_terms,
    flight_challenge,
    minmax_normalise,
    no_fly_zone,
    velocity_gradient_magnitude,
)


@pytest.fixture
def flow():
    rng = np.random.default_rng(3)
    shape = (12, 10, 8)
    occ = np.zeros(shape, bool)
    occ[4:7, 3:6, :5] = True
    u = rng.normal(size=(3, *shape))
    k = rng.uniform(0.0, 2.0, shape)
    u[:, occ] = 0.0
    return u, k, occ


def test_gradient_uses_true_spacing():
    x = (np.arange(6) + 0.5) * 2.0
    u = np.zeros((3, 6, 5, 4))
    u[0] = 3.0 * x[:, None, None]  # du/dx = 3 1/s, linear so central differences are exact
    g = velocity_gradient_magnitude(u, 2.0)
    np.testing.assert_allclose(g, 3.0)


def test_formula_on_an_analytic_field():
    """F from numbers derived by hand: u = a x z, k = c y, one solid cell, kernel width one cell.

    ``du/dx = a z`` and ``du/dz = a x`` are exact under central and one-sided differences (the
    field is linear along each axis), so ``G = a sqrt(x^2 + z^2)``, smallest at the first cell
    centre and largest at the last. ``k`` is linear in ``y``. The Gaussian blur of one solid cell
    far from the faces is the product of three sampled, normalised 1-D Gaussians (sigma = 1
    cell, truncated at 4 sigma as scipy's filter does).
    """
    dx, a, c = 2.0, 0.7, 0.3
    shape = (14, 11, 12)
    x, y, z = ((np.arange(n) + 0.5) * dx for n in shape)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    velocity = np.stack([a * X * Z, np.zeros(shape), np.zeros(shape)])
    k = c * Y + 0.1
    occ = np.zeros(shape, bool)
    occ[6, 5, 6] = True  # 5 or more cells from every face: the kernel (radius 4) never reflects
    w = ChallengeWeights(w0=0.5, w1=1.5, w2=2.0, w3=3.0, w4=0.7, sigma_m=2.0)
    f = flight_challenge(velocity, k, occ, dx, w)

    grad = a * np.sqrt(X**2 + Z**2)
    g_lo, g_hi = a * np.hypot(x[0], z[0]), a * np.hypot(x[-1], z[-1])
    gn = (grad - g_lo) / (g_hi - g_lo)
    kn = (Y - y[0]) / (y[-1] - y[0])
    taps = np.exp(-0.5 * np.arange(-4, 5) ** 2)
    taps /= taps.sum()
    weight = dict(zip(range(-4, 5), taps))
    d = np.zeros(shape)
    for i, j, m in np.ndindex(9, 9, 9):
        d[6 + i - 4, 5 + j - 4, 6 + m - 4] = weight[i - 4] * weight[j - 4] * weight[m - 4]
    flow_term = 2.0 * gn + kn
    expected = 1.5 * flow_term**2 + 3.0 * d + 0.7 * d * flow_term + 0.5

    fluid = ~occ
    np.testing.assert_allclose(f[fluid], expected[fluid], rtol=1e-12, atol=1e-12)
    assert np.isinf(f[6, 5, 6]) and f[0, 0, 0] == pytest.approx(0.5)  # calm, far corner: only w0
    assert d[5, 5, 6] == pytest.approx(taps[3] * taps[4] ** 2)  # next to the building: e^-1/2 of its peak
    assert f[fluid].max() == pytest.approx(1.5 * 9 + 0.5, rel=1e-12)  # G = k = 1 in the far corner, D = 0 there


def test_normalisation_over_fluid_only(flow):
    u, k, occ = flow
    k = k.copy()
    k[occ] = 1e6  # values inside buildings must not set the scale
    terms = challenge_terms(u, k, occ, 1.0, 2.0)
    assert terms.tke[~occ].max() == pytest.approx(1.0)
    assert terms.tke[~occ].min() == pytest.approx(0.0)


def test_constant_field_normalises_to_zero():
    assert np.all(minmax_normalise(np.full((3, 3, 3), 7.0)) == 0)
    u = np.ones((3, 4, 4, 4))
    f = flight_challenge(u, np.ones((4, 4, 4)), np.zeros((4, 4, 4), bool), 1.0, ChallengeWeights(w3=0, w4=0))
    np.testing.assert_allclose(f, 1.0)


def test_naive_ignores_wind(flow):
    u, k, occ = flow
    naive = ChallengeWeights.naive()
    assert naive.w1 == 0 and naive.w4 == 0
    a = flight_challenge(u, k, occ, 1.0, naive)
    b = flight_challenge(5 * u**2, k**3, occ, 1.0, naive)
    np.testing.assert_array_equal(a, b)
    assert ChallengeWeights.reweighted().w2 > ChallengeWeights.informed().w2
    assert ChallengeWeights.preset("informed", w2=5.0).w2 == 5.0


@pytest.mark.parametrize("field", ["velocity", "k"])
def test_nan_names_field(flow, field):
    u, k, occ = flow
    u, k = u.copy(), k.copy()
    (u[1] if field == "velocity" else k)[2, 2, 2] = np.nan
    with pytest.raises(ValueError, match=f"^{field} contains"):
        flight_challenge(u, k, occ, 1.0)


@pytest.mark.parametrize("bad", [{"w0": 0.0}, {"w0": -1.0}, {"w3": -0.1}, {"sigma_m": 0.0}, {"w2": float("nan")}])
def test_bad_weights(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        ChallengeWeights(**bad)


def test_no_fly_zone_roundtrip(flow, tmp_path):
    u, k, occ = flow
    f = flight_challenge(u, k, occ, 2.0)
    zone = no_fly_zone(f, occ, dx=2.0, origin=(1.0, 2.0, 0.0), quantile=0.9, meta={"case": "test"})
    assert zone.mask[occ].all()
    fluid_forbidden = zone.mask[~occ].mean()
    assert 0.05 < fluid_forbidden < 0.15
    path = tmp_path / "nofly.npz"
    zone.save(path)
    back = NoFlyZone.load(path)
    np.testing.assert_array_equal(back.mask, zone.mask)
    assert back.dx == 2.0 and back.origin == (1.0, 2.0, 0.0) and back.meta["case"] == "test"
    absolute = no_fly_zone(f, occ, dx=2.0, threshold=float(np.median(f[~occ])))
    assert absolute.mask[~occ].mean() == pytest.approx(0.5, abs=0.02)
    (tmp_path / "bad.npz").write_bytes(b"nonsense")
    with pytest.raises(ValueError, match="cannot read"):
        NoFlyZone.load(tmp_path / "bad.npz")
