"""Synthetic inflow turbulence for the atmospheric inlet: the digital-filter method.

Why this generator
    An LES inlet must carry turbulence with the right intensity, Reynolds stresses and length
    scales, or the flow it feeds is laminar until the buildings trip it. Three families exist:
    a precursor or recycling simulation (PALM's turbulence recycling; it doubles the domain),
    synthetic eddies (the divergence-free SEM of Poletto, Craft & Revell 2013; cost grows with
    the number of eddies times the cells each covers) and digital filters (Klein, Sadiki &
    Janicka 2003). windplan uses the digital filter in the form of Xie & Castro (2008): one
    spatially filtered random plane per update and an exponential time correlation, so the cost
    is a few small matrix products per update, independent of the domain length, and the
    Lund, Wu & Squires (1998) transform imposes a target Reynolds-stress tensor exactly. Its
    field is not divergence-free; in the weakly compressible lattice the small pressure waves
    that makes are carried out through the fixed-density outlet and its sponge.

The signal
    Per component and inlet cell, a unit-variance field psi is filtered in the inlet plane (y, z)
    with exponential kernels ``exp(-2|j| / n)``, ``n = L / dx``, whose autocorrelation
    ``(1 + r/m) exp(-r/m)``, ``m = L/2``, integrates to the length scale L (Xie & Castro's
    ``exp(-pi|j|/n)`` integrates to ``2L/pi``), and correlated in time as an AR(1) process
    ``psi(t) = a psi(t - dt) + sqrt(1 - a^2) r(t)``, ``a = exp(-dt / T)``, whose correlation
    ``exp(-t/T)`` integrates to the time scale ``T = L_x / U(z)`` (Taylor's frozen turbulence).
    The fluctuation is ``u'_i = A_ij psi_j`` with ``A`` the Cholesky factor of the target
    Reynolds stresses (Lund et al. 1998).

Target profiles (:class:`InflowTurbulence`)
    ``en1991``: the atmosphere over terrain of roughness z0 after EN 1991-1-4 (4.4 and B.1) with
    k_l = c_0 = 1: intensity ``I_u(z) = 1 / ln(z / z0)`` and longitudinal integral length
    ``L_u^x(z) = 300 (z / 200)^alpha`` [m], ``alpha = 0.67 + 0.05 ln z0``, both taken at
    ``z_min`` below ``z_min`` (EN's Table 4.1 by terrain category, interpolated in ln z0); the
    shear stress ``<u'w'> = -u*^2`` of the log law. ``uniform``: a constant intensity and length
    scale with no shear stress, the nearly isotropic background turbulence of a fan-array wind
    tunnel. ``sigma_v / sigma_u`` and ``sigma_w / sigma_u`` and the in-plane length scales as
    fractions of ``L_u^x`` are fields of the spec; the scenario configs give the values used
    and their sources.

Units: metres, seconds, m/s; arrays ``(component, y, z)`` with components (u, v, w) of the model
frame (u along the wind).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.units import check_finite
from windplan.conventions import cell_centres

GENERATORS: tuple[str, ...] = ("digital_filter",)
PROFILES: tuple[str, ...] = ("en1991", "uniform")

#: EN 1991-1-4 Table 4.1: (z0 [m], z_min [m]) of terrain categories 0, I, II, III, IV.
EN1991_TERRAIN: tuple[tuple[float, float], ...] = ((0.003, 1.0), (0.01, 1.0), (0.05, 2.0), (0.3, 5.0), (1.0, 10.0))
#: EN 1991-1-4 B.1: reference height z_t [m] and length L_t [m] of the turbulence length scale.
EN1991_Z_T, EN1991_L_T = 200.0, 300.0
#: Largest |correlation| of u' and w' kept when the log law's shear stress is not realisable near the floor.
MAX_UW_CORRELATION: float = 0.9

#: Named targets (configs say ``turbulence: en1991`` or ``{preset: tunnel, intensity: 0.08}``).
#: ``en1991``: the atmosphere over the scenario's z0 (EN 1991-1-4) with sigma_v / sigma_u = 0.75 and
#: sigma_w / sigma_u = 0.5 and in-plane lengths 0.3 and 0.2 of L_u^x, the near-neutral surface-layer
#: ratios of ESDU 85020 and Counihan (1975), and the log law's shear stress.
#: ``tunnel``: a fan-array wind tunnel run steady, nearly isotropic background turbulence without
#: shear stress: 5 % intensity (the middle of the few per cent such tunnels report) and L_u^x = 1 m,
#: in-plane 0.5 m = 4 cells at 0.125 m, the smallest eddies that cross the 5 m test section
#: without decaying by more than ~10 % on that grid (0.5 m eddies lost 22 % by 3/4 of it).
PRESETS: dict[str, dict[str, Any]] = {
    "en1991": {"profile": "en1991", "sigma_ratios": (0.75, 0.5), "plane_ratios": (0.3, 0.2), "shear_stress": True},
    "tunnel": {"profile": "uniform", "intensity": 0.05, "length_scale": 1.0, "sigma_ratios": (1.0, 1.0),
               "plane_ratios": (0.5, 0.5), "shear_stress": False},
}


def en1991_z_min(z0: float) -> float:
    """EN 1991-1-4's minimum height z_min [m] for roughness ``z0`` [m], interpolated in ln z0 between categories."""
    z0s = np.log([c[0] for c in EN1991_TERRAIN])
    zmins = [c[1] for c in EN1991_TERRAIN]
    return float(np.interp(math.log(z0), z0s, zmins))


@dataclass(frozen=True)
class InflowTurbulence:
    """Target statistics of the inlet's synthetic turbulence.

    Attributes
    ----------
    generator
        ``"digital_filter"`` (the only one; see the module doc).
    profile
        ``"en1991"`` (intensity and length scale of the atmosphere, from z0) or ``"uniform"``.
    intensity
        ``uniform``: longitudinal intensity ``sigma_u / U(z)`` in [0, 1]. Ignored by ``en1991``.
    length_scale
        ``uniform``: longitudinal integral length ``L_u^x`` [m] (> 0). Ignored by ``en1991``.
    sigma_ratios
        ``(sigma_v / sigma_u, sigma_w / sigma_u)``, each in [0, 2].
    plane_ratios
        ``(L^y / L^x, L^z / L^x)``: the in-plane integral lengths as fractions of ``L_u^x`` (> 0).
    shear_stress
        True imposes the log law's ``<u'w'> = -u*^2`` (correlation capped at
        :data:`MAX_UW_CORRELATION` where that is not realisable); False leaves u' and w' uncorrelated.
    z_min
        ``en1991``: height [m] below which intensity and length take their z_min values; None uses
        :func:`en1991_z_min`.
    update_every
        Lattice steps between two generated planes (linear in between); None picks the largest of
        1..8 that keeps at least 20 updates per integral time.
    """

    generator: str = "digital_filter"
    profile: str = "en1991"
    intensity: float | None = None
    length_scale: float | None = None
    sigma_ratios: tuple[float, float] = (0.75, 0.5)
    plane_ratios: tuple[float, float] = (0.3, 0.2)
    shear_stress: bool = True
    z_min: float | None = None
    update_every: int | None = None

    def __post_init__(self) -> None:
        if self.generator not in GENERATORS:
            raise CfdError(f"unknown inflow turbulence generator {self.generator!r}; choose one of {GENERATORS}")
        if self.profile not in PROFILES:
            raise CfdError(f"unknown inflow turbulence profile {self.profile!r}; choose one of {PROFILES}")
        if self.profile == "uniform":
            if self.intensity is None or self.length_scale is None:
                raise CfdError("the uniform inflow turbulence profile needs intensity and length_scale")
            intensity = check_finite("turbulence intensity", self.intensity)
            if not 0.0 <= intensity <= 1.0:
                raise CfdError(f"turbulence intensity must lie in [0, 1] (sigma_u / U), got {self.intensity!r}")
            object.__setattr__(self, "intensity", intensity)
            object.__setattr__(self, "length_scale",
                               check_finite("turbulence length_scale [m]", self.length_scale, minimum=0.0, strict=True))
        object.__setattr__(self, "sigma_ratios", self._pair("sigma_ratios", self.sigma_ratios, 0.0, 2.0, strict=False))
        object.__setattr__(self, "plane_ratios", self._pair("plane_ratios", self.plane_ratios, 0.0, 10.0, strict=True))
        if self.z_min is not None:
            object.__setattr__(self, "z_min", check_finite("z_min [m]", self.z_min, minimum=0.0, strict=True))
        if self.update_every is not None:
            n = self.update_every
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise CfdError(f"update_every must be a whole number of steps >= 1, got {n!r}")
        object.__setattr__(self, "shear_stress", bool(self.shear_stress))

    @staticmethod
    def _pair(name: str, value: Any, lo: float, hi: float, strict: bool) -> tuple[float, float]:
        try:
            a, b = (check_finite(name, v) for v in value)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, CfdError):
                raise
            raise CfdError(f"{name} must be two numbers, got {value!r}") from None
        for v in (a, b):
            if (v <= lo if strict else v < lo) or v > hi:
                raise CfdError(f"{name} must lie in {'(' if strict else '['}{lo}, {hi}], got {value!r}")
        return a, b

    @classmethod
    def from_config(cls, value: InflowTurbulence | Mapping[str, Any] | str | None) -> InflowTurbulence | None:
        """A spec from a config value: a preset name (:data:`PRESETS`), a mapping (optionally with
        ``preset:`` and changes to it), or ``None`` / ``"laminar"`` / ``{generator: none}`` for the laminar inlet."""
        if value is None or isinstance(value, InflowTurbulence):
            return value
        if isinstance(value, str):
            value = {"preset": value}
        if not isinstance(value, Mapping):
            raise CfdError(f"inflow turbulence must be a preset name, a mapping or null, got {value!r}")
        options = dict(value)
        preset = options.pop("preset", None)
        if preset in ("laminar", "none"):
            return None
        if preset is not None:
            if preset not in PRESETS:
                raise CfdError(f"unknown inflow turbulence preset {preset!r}; choose one of {sorted(PRESETS)} or laminar")
            options = {**PRESETS[preset], **options}
        if options.get("generator") in (None, "none", "laminar") and "generator" in options:
            return None
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise CfdError(f"unknown inflow turbulence option(s) {unknown}; known: {sorted(known)}")
        for key in ("sigma_ratios", "plane_ratios"):
            if key in options and options[key] is not None:
                options[key] = tuple(options[key])
        return cls(**options)

    # --- target profiles ----------------------------------------------------------------------
    def _z_eff(self, z: np.ndarray, z0: float) -> np.ndarray:
        z_min = self.z_min if self.z_min is not None else en1991_z_min(z0)
        return np.maximum(np.asarray(z, dtype=float), z_min)

    def intensity_at(self, z: np.ndarray | float, z0: float) -> np.ndarray:
        """Longitudinal intensity ``sigma_u / U`` at heights ``z`` [m] above ground."""
        if self.profile == "uniform":
            return np.full(np.shape(z), float(self.intensity))
        return 1.0 / np.log(self._z_eff(z, z0) / z0)

    def length_at(self, z: np.ndarray | float, z0: float) -> np.ndarray:
        """Longitudinal integral length ``L_u^x`` [m] at heights ``z`` [m]."""
        if self.profile == "uniform":
            return np.full(np.shape(z), float(self.length_scale))
        alpha = 0.67 + 0.05 * math.log(z0)
        return EN1991_L_T * (self._z_eff(z, z0) / EN1991_Z_T) ** alpha

    def sigmas(self, z: np.ndarray, mean_speed: np.ndarray, z0: float) -> np.ndarray:
        """``(3, nz)`` standard deviations [m/s] of u', v', w' over the mean profile ``mean_speed`` [m/s]."""
        su = self.intensity_at(z, z0) * np.asarray(mean_speed, dtype=float)
        rv, rw = self.sigma_ratios
        return np.stack([su, rv * su, rw * su])

    def tke_at(self, z: np.ndarray, mean_speed: np.ndarray, z0: float) -> np.ndarray:
        """Target turbulent kinetic energy [m^2/s^2] ``(sigma_u^2 + sigma_v^2 + sigma_w^2) / 2``."""
        return 0.5 * (self.sigmas(z, mean_speed, z0) ** 2).sum(axis=0)

    def check_domain(self, z: np.ndarray, z0: float, extent: tuple[float, float, float]) -> None:
        """Refuse length scales larger than the domain: ``L_u^x`` beyond its length, in-plane ones beyond the inlet."""
        lx = self.length_at(z, z0)
        ry, rz = self.plane_ratios
        length, width, height = extent
        for name, value, limit in (("longitudinal L_u^x", lx.max(), length), ("lateral L^y", ry * lx.max(), width),
                                   ("vertical L^z", rz * lx.max(), height)):
            if value > limit:
                raise CfdError(f"inflow turbulence {name} {value:.3g} m exceeds the domain's {limit:.3g} m; "
                               f"lower the length scale (or its ratio) or enlarge the domain")

    def summary(self) -> dict[str, Any]:
        """Plain data for logs, JSON and shard metadata."""
        out = asdict(self)
        out["sigma_ratios"], out["plane_ratios"] = list(self.sigma_ratios), list(self.plane_ratios)
        return out


def _exp_kernel(n_cells: float, half_width: int) -> np.ndarray:
    """Unit-energy exponential filter ``exp(-2|j| / n)``, ``j = -half_width..half_width``."""
    j = np.arange(-half_width, half_width + 1)
    b = np.exp(-2.0 * np.abs(j) / max(n_cells, 1e-9))
    return b / np.sqrt((b * b).sum())


def _filter_matrix(widths: np.ndarray, n_out: int, periodic: bool) -> np.ndarray:
    """``(len(widths), n_out, n_in)``: for output row set k, the filter of width ``widths[k]`` [cells].

    Periodic filters wrap (``n_in == n_out``); others read ``pad`` ghost cells on each side
    (``n_in == n_out + 2 pad`` with the largest half-width as ``pad``).
    """
    halves = np.ceil(2.5 * np.maximum(widths, 0.5)).astype(int)
    pad = 0 if periodic else int(halves.max())
    n_in = n_out if periodic else n_out + 2 * pad
    out = np.zeros((len(widths), n_out, n_in))
    rows = np.arange(n_out)
    for k, (n, h) in enumerate(zip(widths, halves)):
        b = _exp_kernel(n, int(h))
        for offset, value in zip(range(-int(h), int(h) + 1), b):
            cols = (rows + offset) % n_out if periodic else rows + offset + pad
            np.add.at(out[k], (rows, cols), value)
        if periodic:  # a kernel longer than the period folds onto itself: keep unit energy
            out[k] /= np.sqrt((out[k] ** 2).sum(axis=1, keepdims=True))
    return out


class DigitalFilterInflow:
    """The inlet's fluctuating velocity, plane after plane (see the module doc).

    Parameters
    ----------
    spec
        The target statistics.
    heights
        ``(nz,)`` heights [m] above ground of the inlet cells' centres.
    mean_speed
        ``(nz,)`` mean streamwise speed [m/s] at those heights (the log law).
    friction_velocity
        u* [m/s] of the log law (the shear stress ``-u*^2``).
    z0
        Roughness length [m] (the ``en1991`` profile).
    ny
        Inlet cells across the wind.
    dx
        Cell size [m].
    dt
        Time between two planes [s].
    periodic
        True when the lateral sides are periodic: the field wraps in y.
    seed
        Seed of the random planes.
    """

    def __init__(self, spec: InflowTurbulence, heights: np.ndarray, mean_speed: np.ndarray, friction_velocity: float,
                 z0: float, ny: int, dx: float, dt: float, periodic: bool,
                 seed: int | np.random.SeedSequence) -> None:
        z = np.asarray(heights, dtype=float)
        speed = np.asarray(mean_speed, dtype=float)
        self.spec, self.ny, self.nz, self.dt = spec, int(ny), len(z), float(dt)
        self.sigma = spec.sigmas(z, speed, z0)
        lx = spec.length_at(z, z0)
        ry, rz = spec.plane_ratios
        # Cells near the floor barely move: their time scale uses at least a tenth of the fastest speed.
        advect = np.maximum(speed, 0.1 * max(float(speed.max()), 1e-9))
        self.time_scale = lx / advect
        self.a = np.exp(-self.dt / self.time_scale)          # (nz,)
        self.b = np.sqrt(1.0 - self.a**2)
        self._fz = _filter_matrix(rz * lx / dx, self.nz, periodic=False)   # (nz, nz, nz_in), one row used per k
        self._fz = self._fz[np.arange(self.nz), np.arange(self.nz)]         # (nz, nz_in): row k filters for height k
        self._fy = _filter_matrix(ry * lx / dx, self.ny, periodic=periodic)  # (nz, ny, ny_in)
        self.cholesky = self._cholesky(friction_velocity)                    # (nz, 3, 3)
        self._rng = np.random.default_rng(seed)
        self.psi = self._filtered_noise()

    def _cholesky(self, friction_velocity: float) -> np.ndarray:
        su, sv, sw = self.sigma
        uw = np.zeros_like(su)
        if self.spec.shear_stress:
            uw = -np.minimum(friction_velocity**2, MAX_UW_CORRELATION * su * sw)
        a = np.zeros((self.nz, 3, 3))
        a[:, 0, 0] = su
        a[:, 1, 1] = sv
        safe = np.where(su > 0.0, su, 1.0)
        a[:, 2, 0] = np.where(su > 0.0, uw / safe, 0.0)
        a[:, 2, 2] = np.sqrt(np.maximum(sw**2 - a[:, 2, 0] ** 2, 0.0))
        return a

    def _filtered_noise(self) -> np.ndarray:
        """``(3, ny, nz)`` unit-variance noise filtered in the plane."""
        ny_in, nz_in = self._fy.shape[2], self._fz.shape[1]
        r = self._rng.standard_normal((3, ny_in, nz_in), dtype=np.float32)
        along_z = r @ self._fz.T                                  # (3, ny_in, nz)
        # Row k of the lateral filter belongs to height k: a batched product over heights.
        along_y = self._fy @ along_z.transpose(2, 1, 0)           # (nz, ny, 3)
        return along_y.transpose(2, 1, 0)

    def advance(self) -> np.ndarray:
        """The next plane: fluctuations ``(3, ny, nz)`` [m/s] of u, v, w, one ``dt`` after the last."""
        self.psi = self.a * self.psi + self.b * self._filtered_noise()
        return self.current()

    def current(self) -> np.ndarray:
        """The current plane's fluctuations ``(3, ny, nz)`` [m/s]."""
        # u'_i = A_ij psi_j per height: (nz, 3, 3) @ (nz, 3, ny) -> (nz, 3, ny).
        return (self.cholesky @ self.psi.transpose(2, 0, 1)).transpose(1, 2, 0)


def update_interval(spec: InflowTurbulence, time_scale_min: float, dt: float) -> int:
    """Steps between two planes: ``spec.update_every`` or the largest of 1..8 with >= 20 planes per time scale."""
    if spec.update_every is not None:
        return int(spec.update_every)
    return int(np.clip(math.floor(time_scale_min / (20.0 * dt)), 1, 8))


class TurbulentInlet:
    """The inlet fluctuations an engine imposes, in lattice units, step after step.

    Planes come from :class:`DigitalFilterInflow` every ``every`` steps and are interpolated
    linearly in between (at <= 1/20 of the integral time per plane this loses < 0.5 % of the
    variance). ``inflow`` carries the spec (``inflow.turbulence``), ``units`` the lattice units;
    the inlet cells are ``ny x nz`` at spacing ``dx``, their centres ``(k + 0.5) dx`` above ground.
    """

    def __init__(self, inflow: Any, units: Any, extent: tuple[float, float, float], ny: int, nz: int, dx: float,
                 periodic: bool, seed: int) -> None:
        spec: InflowTurbulence = inflow.turbulence
        heights = cell_centres(nz, dx)
        spec.check_domain(heights, inflow.z0, extent)
        mean = np.asarray(inflow.velocity(heights), dtype=float)
        extent_hint = spec.length_at(heights, inflow.z0) / np.maximum(mean, 0.1 * max(float(mean.max()), 1e-9))
        self.every = update_interval(spec, float(extent_hint.min()), units.dt)
        # A seed of its own: the inlet's planes must not repeat the initial perturbation's numbers.
        self.generator = DigitalFilterInflow(spec, heights, mean, inflow.friction_velocity, inflow.z0, ny, dx,
                                             self.every * units.dt, periodic, seed=np.random.SeedSequence([seed, 1]))
        self._to_lattice = 1.0 / units.velocity_factor
        self.previous = self.generator.current() * self._to_lattice
        self.next = self.generator.advance() * self._to_lattice
        self._phase = 0
        self._fresh = True

    def advance_step(self) -> tuple[float, bool]:
        """Move one step on: the coming step's weight of :attr:`next` against :attr:`previous` (planes
        ``(3, ny, nz)`` [lattice units]), and whether the pair of planes is new since the last call."""
        fresh = self._fresh
        if self._phase == self.every:
            self.previous, self.next, self._phase = self.next, self.generator.advance() * self._to_lattice, 0
            fresh = True
        frac = self._phase / self.every
        self._phase += 1
        self._fresh = False
        return frac, fresh

    def plane(self) -> np.ndarray:
        """Fluctuations ``(3, ny, nz)`` [lattice units] for the coming step; advances one step."""
        frac, _ = self.advance_step()
        return self.previous + frac * (self.next - self.previous)

    def summary(self) -> dict[str, Any]:
        return {**self.generator.spec.summary(), "update_every_steps": self.every,
                "time_scale_s": [float(self.generator.time_scale.min()), float(self.generator.time_scale.max())]}
