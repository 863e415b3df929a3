"""How long a simulation runs and when its time averages are sampled.

A :class:`Schedule` counts lattice time steps. Samples of the flow are added to the running
averages at steps ``average_start, average_start + average_every, ...`` up to ``total_steps``;
the flow is checked for instability every ``check_every`` steps and at the end.

Schedules can also be written in flow-through times, the time the reference speed takes to
cross the domain length (:func:`flow_through_steps`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.units import LatticeUnits, check_finite


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) or not float(value).is_integer():
        raise CfdError(f"{name} must be a whole number of time steps, got {value!r}")
    number = int(value)
    if number < minimum:
        raise CfdError(f"{name} must be >= {minimum}, got {value!r}")
    return number


@dataclass(frozen=True)
class Schedule:
    """Time-step schedule of one simulation.

    Attributes
    ----------
    total_steps
        Number of lattice time steps (>= 1).
    average_start
        First step whose flow enters the time averages (1 <= average_start <= total_steps).
    average_every
        Steps between two samples of the averages (>= 1).
    check_every
        Steps between two instability checks (>= 1).
    name
        Preset name or ``"custom"``.
    """

    total_steps: int
    average_start: int
    average_every: int
    check_every: int = 500
    name: str = "custom"

    def __post_init__(self) -> None:
        total = _check_int("total_steps", self.total_steps, 1)
        start = _check_int("average_start", self.average_start, 1)
        if start > total:
            raise CfdError(f"average_start ({start}) must not exceed total_steps ({total}): no samples would be taken")
        object.__setattr__(self, "total_steps", total)
        object.__setattr__(self, "average_start", start)
        object.__setattr__(self, "average_every", _check_int("average_every", self.average_every, 1))
        object.__setattr__(self, "check_every", _check_int("check_every", self.check_every, 1))

    @property
    def sample_steps(self) -> np.ndarray:
        """Steps (int64, ascending) after which the flow is added to the averages."""
        return np.arange(self.average_start, self.total_steps + 1, self.average_every, dtype=np.int64)

    @property
    def n_samples(self) -> int:
        """Number of samples in the averages."""
        return (self.total_steps - self.average_start) // self.average_every + 1

    def with_changes(self, **changes: Any) -> Schedule:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def preset(cls, name: str, **changes: Any) -> Schedule:
        """A named schedule, optionally changed.

        ``paper``
            3e5 steps, averages every 2,000 steps from step 1.5e5 (the paper's XLB runs).
        ``cpu``
            2e4 steps, averages every 100 steps from step 1e4: a CPU-sized production run.
        ``test``
            400 steps, averages every 10 steps from step 200: for tests on tiny grids.
        """
        try:
            base = _PRESETS[name]
        except KeyError:
            raise CfdError(f"unknown schedule preset {name!r}; choose one of {sorted(_PRESETS)}") from None
        return replace(base, **changes) if changes else base

    @classmethod
    def from_flow_throughs(
        cls, total: float, average_start: float, average_every: float, steps_per_flow_through: float,
        check_every: int = 500,
    ) -> Schedule:
        """A schedule written in flow-through times (all three durations), rounded to whole steps.

        ``steps_per_flow_through`` comes from :func:`flow_through_steps`.
        """
        per = check_finite("steps_per_flow_through", steps_per_flow_through, minimum=0.0, strict=True)
        def steps(name: str, value: float) -> int:
            return max(1, round(check_finite(name, value, minimum=0.0, strict=True) * per))
        return cls(steps("total", total), steps("average_start", average_start),
                   steps("average_every", average_every), check_every=check_every)

    def summary(self) -> dict[str, Any]:
        return {"name": self.name, "total_steps": self.total_steps, "average_start": self.average_start,
                "average_every": self.average_every, "check_every": self.check_every, "n_samples": self.n_samples}


def flow_through_steps(length: float, speed: float, units: LatticeUnits) -> float:
    """Time steps for ``speed`` [m/s] to cross ``length`` [m]; still air uses the units' velocity scale."""
    length = check_finite("length", length, minimum=0.0, strict=True)
    speed = check_finite("speed", speed, minimum=0.0)
    velocity = speed if speed > 0.0 else units.u_ref
    return length / velocity / units.dt if math.isfinite(units.dt) else math.inf


_PRESETS: dict[str, Schedule] = {
    "paper": Schedule(300_000, 150_000, 2_000, check_every=1_000, name="paper"),
    "cpu": Schedule(20_000, 10_000, 100, check_every=500, name="cpu"),
    "test": Schedule(400, 200, 10, check_every=100, name="test"),
}
