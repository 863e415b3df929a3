"""Atmospheric boundary-layer inflow after Richards & Hoxey (1993).

The neutral surface layer over a rough floor has the log-law mean velocity and constant
turbulent kinetic energy

    u(z)   = (u* / kappa) ln((z + z0) / z0)          [m/s]
    k      = u*^2 / sqrt(C_mu)                       [m^2/s^2]
    eps(z) = u*^3 / (kappa (z + z0))                 [m^2/s^3]

with von Karman's constant kappa = 0.41, C_mu = 0.09, roughness length z0 [m] and the friction
velocity u* fixed by the reference speed at the reference height,
u* = kappa U_ref / ln((z_ref + z0) / z0). Heights are above the ground plane (``z = origin[2]``).

The lattice engines impose u(z) along +x at the model-frame inlet ``x = 0``. With
``turbulence`` set (:class:`~windplan.cfd.turbulence.InflowTurbulence`), synthetic fluctuations
with target intensity, Reynolds stresses and length scales ride on that mean
(:mod:`windplan.cfd.turbulence`); without it the inlet is the laminar mean profile of the paper,
and the k and eps profiles here are for reference only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.turbulence import InflowTurbulence
from windplan.cfd.units import AIR_VISCOSITY, STILL_AIR_NOMINAL_SPEED, LatticeUnits, check_finite, check_lattice_speed

#: von Karman's constant.
KAPPA: float = 0.41
#: k-epsilon model constant of the Richards & Hoxey k profile.
C_MU: float = 0.09


@dataclass(frozen=True)
class Inflow:
    """Incident wind: a log-law profile with its direction.

    Attributes
    ----------
    speed
        Reference speed [m/s] at height ``z_ref``; 0 is still air. Negative or NaN raises.
    wind_from_deg
        Meteorological direction the wind comes *from* [deg], clockwise from north (+y);
        270 blows along world +x (see :mod:`windplan.conventions`).
    z0
        Aerodynamic roughness length [m] (> 0).
    z_ref
        Reference height [m] (> 0) at which the profile equals ``speed``.
    lattice_speed_top
        Lattice velocity [cells/step] of the profile at the domain top, its fastest point;
        0.05 keeps the Mach number near 0.09.
    viscosity
        Kinematic viscosity of the air [m^2/s].
    turbulence
        Synthetic inlet turbulence (a spec or its config mapping); None is the laminar inlet.
    """

    speed: float
    wind_from_deg: float = 270.0
    z0: float = 0.1
    z_ref: float = 10.0
    lattice_speed_top: float = 0.05
    viscosity: float = AIR_VISCOSITY
    turbulence: InflowTurbulence | None = None

    def __post_init__(self) -> None:
        try:
            speed = float(self.speed)
        except (TypeError, ValueError):
            raise CfdError(f"inflow speed must be a number of m/s, got {self.speed!r}") from None
        if math.isnan(speed) or math.isinf(speed):
            raise CfdError(f"inflow speed must be finite, got {self.speed!r}")
        if speed < 0.0:
            raise CfdError(f"inflow speed must be >= 0 m/s (set the direction with wind_from_deg), got {self.speed!r}")
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "wind_from_deg", check_finite("wind_from_deg", self.wind_from_deg))
        object.__setattr__(self, "z0", check_finite("roughness length z0", self.z0, minimum=0.0, strict=True))
        object.__setattr__(self, "z_ref", check_finite("reference height z_ref", self.z_ref, minimum=0.0, strict=True))
        object.__setattr__(self, "lattice_speed_top", check_lattice_speed("lattice_speed_top", self.lattice_speed_top))
        object.__setattr__(self, "viscosity", check_finite("viscosity", self.viscosity, minimum=0.0, strict=True))
        object.__setattr__(self, "turbulence", InflowTurbulence.from_config(self.turbulence))

    @property
    def still(self) -> bool:
        """True for still air (speed 0)."""
        return self.speed == 0.0

    @property
    def friction_velocity(self) -> float:
        """u* [m/s] such that the log law passes through ``speed`` at ``z_ref``."""
        return KAPPA * self.speed / math.log((self.z_ref + self.z0) / self.z0)

    def velocity(self, z: np.ndarray | float) -> np.ndarray:
        """Streamwise mean velocity [m/s] at heights ``z`` [m] above ground (0 at and below the ground)."""
        zz = np.maximum(np.asarray(z, dtype=float), 0.0)
        return self.friction_velocity / KAPPA * np.log((zz + self.z0) / self.z0)

    def target_tke(self, z: np.ndarray | float) -> np.ndarray:
        """TKE [m^2/s^2] the inlet imposes at heights ``z`` [m]: the synthetic turbulence's target, 0 if laminar."""
        if self.turbulence is None:
            return np.zeros(np.shape(z))
        return self.turbulence.tke_at(np.asarray(z, dtype=float), self.velocity(z), self.z0)

    def turbulence_length(self, z: np.ndarray | float) -> np.ndarray | None:
        """The inlet turbulence's longitudinal integral length ``L_u^x`` [m] at heights ``z`` [m]; None if laminar."""
        if self.turbulence is None:
            return None
        return np.asarray(self.turbulence.length_at(np.asarray(z, dtype=float), self.z0), dtype=float)

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any]) -> Inflow:
        """The inflow a :meth:`summary` describes (a CFD shard's ``inflow`` record); derived keys are ignored."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in dict(summary).items() if k in known})

    def tke(self, z: np.ndarray | float) -> np.ndarray:
        """Richards & Hoxey turbulent kinetic energy [m^2/s^2], constant with height."""
        return np.full(np.shape(z), self.friction_velocity**2 / math.sqrt(C_MU))

    def dissipation(self, z: np.ndarray | float) -> np.ndarray:
        """Richards & Hoxey dissipation rate [m^2/s^3] at heights ``z`` [m]."""
        zz = np.maximum(np.asarray(z, dtype=float), 0.0)
        return self.friction_velocity**3 / (KAPPA * (zz + self.z0))

    def lattice_units(self, dx: float, height: float) -> LatticeUnits:
        """Units in which the profile speed at the domain top ``height`` [m] is ``lattice_speed_top``.

        Still air takes :data:`~windplan.cfd.units.STILL_AIR_NOMINAL_SPEED` as its velocity scale.
        """
        height = check_finite("domain height", height, minimum=0.0, strict=True)
        top = float(self.velocity(height))
        return LatticeUnits.for_speed(dx, top, self.lattice_speed_top, nu=self.viscosity,
                                      nominal_speed=STILL_AIR_NOMINAL_SPEED)

    def reference_lattice_speed(self, units: LatticeUnits) -> float:
        """``speed`` in lattice units (0 for still air)."""
        return float(units.velocity_to_lattice(self.speed))

    def summary(self) -> dict[str, Any]:
        """Plain-data description for logs and JSON."""
        return {"speed": self.speed, "wind_from_deg": self.wind_from_deg, "z0": self.z0, "z_ref": self.z_ref,
                "lattice_speed_top": self.lattice_speed_top, "viscosity": self.viscosity,
                "friction_velocity": self.friction_velocity,
                "turbulence": None if self.turbulence is None else self.turbulence.summary()}
