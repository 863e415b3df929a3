"""The options every CFD engine shares, validated once (:class:`EngineOptions`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.units import check_finite
from windplan.checks import check_number


def _count(name: str, value: object, minimum: int, why: str = "") -> int:
    """``value`` as an int if it is a whole number >= ``minimum`` (booleans refused), else CfdError."""
    try:
        return check_number(value, name, minimum=minimum, integer=True, error=CfdError)
    except CfdError:
        raise CfdError(f"{name} must be an integer >= {minimum}{why}, got {value!r}") from None


@dataclass
class EngineOptions:
    """Lattice-Boltzmann options common to the engines (each engine adds its own).

    Parameters
    ----------
    smagorinsky
        Smagorinsky constant C in lbmpy's (Hou et al. 1996) convention; 0 switches the LES off.
    buffer_cells
        Sponge length [cells] before the outlet; None picks ``clip(nx // 8, 4, 32)``; 0 disables.
    sponge_tau
        Relaxation time reached at the outlet plane (molecular part; the LES adds to it), > 0.5.
    inlet_clearance
        Planes at the inlet that must be free of buildings (an engine may need at least
        :attr:`MIN_INLET_CLEARANCE`).
    initial_noise
        Amplitude of the seeded Gaussian perturbation of the initial velocity, as a fraction of
        the inlet's top lattice speed.
    max_lattice_velocity
        Peak lattice speed above which a run is rejected.
    density_bounds
        Allowed range of the lattice density in fluid cells; must enclose 1.
    max_density_drift
        Allowed deviation of the mean fluid density from 1.

    Raises
    ------
    CfdError
        Naming the first bad value and what it must be.
    """

    #: Smallest ``inlet_clearance`` the engine works with, and why (for the message).
    MIN_INLET_CLEARANCE: ClassVar[int] = 0
    INLET_CLEARANCE_WHY: ClassVar[str] = ""

    smagorinsky: float = 0.2
    buffer_cells: int | None = None
    sponge_tau: float = 1.0
    inlet_clearance: int = 1
    initial_noise: float = 0.01
    max_lattice_velocity: float = 0.3
    density_bounds: tuple[float, float] = (0.8, 1.2)
    max_density_drift: float = 0.05

    def __post_init__(self) -> None:
        self.smagorinsky = check_finite("smagorinsky", self.smagorinsky, minimum=0.0)
        if self.buffer_cells is not None:
            self.buffer_cells = _count("buffer_cells", self.buffer_cells, 0, " (or None)")
        self.inlet_clearance = _count("inlet_clearance", self.inlet_clearance, self.MIN_INLET_CLEARANCE,
                                      self.INLET_CLEARANCE_WHY)
        self.sponge_tau = check_finite("sponge_tau", self.sponge_tau, minimum=0.5, strict=True)
        self.initial_noise = check_finite("initial_noise", self.initial_noise, minimum=0.0)
        self.max_lattice_velocity = check_finite("max_lattice_velocity", self.max_lattice_velocity, minimum=0.0,
                                                 strict=True)
        try:
            lo, hi = (check_finite("density bound", b, minimum=0.0) for b in self.density_bounds)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, CfdError):
                raise
            raise CfdError(f"density_bounds must be two numbers [lo, hi], got {self.density_bounds!r}") from None
        if not lo < 1.0 < hi:
            raise CfdError(f"density_bounds must enclose 1, got {self.density_bounds!r}")
        self.density_bounds = (lo, hi)
        self.max_density_drift = check_finite("max_density_drift", self.max_density_drift, minimum=0.0, strict=True)

    def buffer_cells_for(self, nx: int) -> int:
        """Sponge length [cells] used on a grid of ``nx`` cells along the wind."""
        if self.buffer_cells is None:
            return int(np.clip(nx // 8, 4, 32))
        return int(self.buffer_cells)

    def shared_summary(self) -> dict[str, object]:
        """The shared options as plain data (each engine's ``summary`` adds its own)."""
        return {"smagorinsky": self.smagorinsky, "buffer_cells": self.buffer_cells, "sponge_tau": self.sponge_tau,
                "inlet_clearance": self.inlet_clearance, "initial_noise": self.initial_noise,
                "max_lattice_velocity": self.max_lattice_velocity, "density_bounds": list(self.density_bounds),
                "max_density_drift": self.max_density_drift}
