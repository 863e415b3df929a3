"""Lattice <-> physical units of the Lattice-Boltzmann engines, written down once.

A lattice simulation runs with cell size 1, time step 1 and velocities well below the lattice
speed of sound (1/sqrt(3)). The map to SI units is fixed by three numbers: the cell size ``dx``
[m], a physical velocity scale ``u_ref`` [m/s] and the lattice velocity ``u_lat`` that
represents it. Then

    dt     = u_lat * dx / u_ref                  [s per step]
    u_phys = u_lattice * u_ref / u_lat           [m/s]
    k_phys = k_lattice * (u_ref / u_lat)**2      [m^2/s^2]
    nu_lat = nu * dt / dx**2                     [-]
    tau    = 3 * nu_lat + 0.5                    [-]  (BGK relaxation time; omega = 1 / tau)

Still air (an incident speed of 0 m/s) has no velocity scale of its own: the engines do not step
it at all (its exact solution is zero flow) and :meth:`LatticeUnits.for_speed` takes the
velocity scale from ``nominal_speed`` instead, so ``dt`` and ``tau`` stay finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.checks import check_number

#: Kinematic viscosity of air at about 15 degC [m^2/s].
AIR_VISCOSITY: float = 1.5e-5

#: Velocity scale [m/s] used to define the time step of still air (incident speed 0).
STILL_AIR_NOMINAL_SPEED: float = 1.0


def check_finite(name: str, value: float, *, minimum: float | None = None, strict: bool = False) -> float:
    """Return ``value`` as a float if it is finite (and >= or > ``minimum``), else raise :class:`CfdError`
    (:func:`windplan.checks.check_number`)."""
    return check_number(value, name, minimum=minimum, strict=strict, error=CfdError)


def check_lattice_speed(name: str, value: float) -> float:
    """A lattice velocity [cells/step]: finite, > 0 and below the lattice speed of sound 1/sqrt(3)."""
    u = check_finite(name, value, minimum=0.0, strict=True)
    if u >= 1.0 / math.sqrt(3.0):
        raise CfdError(f"{name} {u} is not below the lattice speed of sound 1/sqrt(3)")
    return u


@dataclass(frozen=True)
class LatticeUnits:
    """Conversion between lattice and SI units for one simulation.

    Attributes
    ----------
    dx
        Cell size [m].
    u_ref
        Physical velocity scale [m/s] (> 0), represented on the lattice by ``u_lat``.
    u_lat
        Lattice velocity [cells/step] that represents ``u_ref``; keep it <= 0.1 (Mach number).
    nu
        Kinematic viscosity of the fluid [m^2/s].
    """

    dx: float
    u_ref: float
    u_lat: float
    nu: float = AIR_VISCOSITY

    def __post_init__(self) -> None:
        object.__setattr__(self, "dx", check_finite("dx", self.dx, minimum=0.0, strict=True))
        object.__setattr__(self, "u_ref", check_finite("velocity scale u_ref", self.u_ref, minimum=0.0, strict=True))
        object.__setattr__(self, "u_lat", check_lattice_speed("lattice velocity", self.u_lat))
        object.__setattr__(self, "nu", check_finite("viscosity nu", self.nu, minimum=0.0, strict=True))

    @classmethod
    def for_speed(
        cls, dx: float, speed: float, u_lat: float, nu: float = AIR_VISCOSITY,
        nominal_speed: float = STILL_AIR_NOMINAL_SPEED,
    ) -> LatticeUnits:
        """Units in which the physical ``speed`` [m/s] is the lattice velocity ``u_lat``.

        ``speed == 0`` (still air) takes ``nominal_speed`` [m/s] as the velocity scale instead.
        """
        speed = check_finite("speed", speed, minimum=0.0)
        scale = speed if speed > 0.0 else check_finite("nominal_speed", nominal_speed, minimum=0.0, strict=True)
        return cls(dx=dx, u_ref=scale, u_lat=u_lat, nu=nu)

    # --- derived scales -----------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Time step [s]."""
        return self.u_lat * self.dx / self.u_ref

    @property
    def velocity_factor(self) -> float:
        """Metres per second per lattice velocity unit, ``u_ref / u_lat``."""
        return self.u_ref / self.u_lat

    @property
    def nu_lattice(self) -> float:
        """Molecular viscosity in lattice units, ``nu * dt / dx**2``."""
        return self.nu * self.dt / self.dx**2

    @property
    def tau(self) -> float:
        """BGK relaxation time ``3 nu_lat + 0.5`` (0.5 is the stability limit)."""
        return 3.0 * self.nu_lattice + 0.5

    @property
    def omega(self) -> float:
        """BGK relaxation rate ``1 / tau``, in (0, 2)."""
        return 1.0 / self.tau

    # --- conversions ----------------------------------------------------------------------
    def velocity_to_physical(self, u_lattice: np.ndarray | float) -> np.ndarray | float:
        """Lattice velocity [cells/step] to [m/s]."""
        return u_lattice * self.velocity_factor

    def velocity_to_lattice(self, u: np.ndarray | float) -> np.ndarray | float:
        """Velocity [m/s] to lattice units [cells/step]."""
        return u / self.velocity_factor

    def tke_to_physical(self, k_lattice: np.ndarray | float) -> np.ndarray | float:
        """Turbulent kinetic energy in lattice units to [m^2/s^2] (scales with ``(u_ref/u_lat)**2``)."""
        return k_lattice * self.velocity_factor**2

    def time_to_physical(self, steps: float) -> float:
        """Number of time steps to seconds."""
        return steps * self.dt

    def steps_for_time(self, seconds: float) -> int:
        """Whole number of time steps covering ``seconds`` [s] (rounded up)."""
        return math.ceil(check_finite("time", seconds, minimum=0.0) / self.dt - 1e-9)

    def summary(self) -> dict[str, float]:
        """Plain-data description for logs and JSON."""
        return {"dx": self.dx, "u_ref": self.u_ref, "u_lat": self.u_lat, "nu": self.nu, "dt": self.dt,
                "nu_lattice": self.nu_lattice, "tau": self.tau}
