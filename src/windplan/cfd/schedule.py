"""How long a simulation runs and when its time averages are sampled.

A :class:`Schedule` counts lattice time steps. Samples of the flow are added to the running
averages at steps ``average_start, average_start + average_every, ...`` up to ``total_steps``;
the flow is checked for instability every ``check_every`` steps and at the end.

Schedules can also be written in flow-through times, the time the reference speed takes to
cross the domain length (:func:`flow_through_steps`).

A schedule with ``converge`` set (:class:`Convergence`) runs until its time averages are
converged instead: ``total_steps`` becomes the cap, ``average_start`` the shortest start-up,
and the run stops once the flow has been detected statistically steady and the sampling errors
meet their targets (:mod:`windplan.cfd.convergence`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.units import LatticeUnits, check_finite
from windplan.conventions import FIELD_CHANNELS

ON_UNCONVERGED: tuple[str, ...] = ("flag", "reject")


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) or not float(value).is_integer():
        raise CfdError(f"{name} must be a whole number of time steps, got {value!r}")
    number = int(value)
    if number < minimum:
        raise CfdError(f"{name} must be >= {minimum}, got {value!r}")
    return number


@dataclass(frozen=True)
class Convergence:
    """Run until the time averages are converged (see :mod:`windplan.cfd.convergence`).

    Attributes
    ----------
    targets
        Channel (``u``, ``v``, ``w``, ``k``) -> largest relative sampling error, ``||se|| / ||mean||``
        over the fluid (e.g. ``{"u": 0.01, "k": 0.1}``).
    min_average_steps
        Shortest averaging after the detected start-up [steps].
    batch_steps
        Length of the first batches [steps]; batches double as the run grows.
    batches
        ``B``: the errors rest on ``B`` to ``2 B`` batches (>= 4).
    on_unconverged
        What a run that reaches the cap unconverged becomes: ``"flag"`` (kept, marked unconverged,
        with its errors) or ``"reject"`` (never written, with the reason).
    """

    targets: dict[str, float]
    min_average_steps: int
    batch_steps: int
    batches: int = 16
    on_unconverged: str = "flag"

    def __post_init__(self) -> None:
        if not isinstance(self.targets, dict) or not self.targets:
            raise CfdError(f"convergence targets must map channels {FIELD_CHANNELS} to relative errors, "
                           f"got {self.targets!r}")
        targets = {}
        for name, value in self.targets.items():
            if name not in FIELD_CHANNELS:
                raise CfdError(f"unknown convergence target channel {name!r}; channels are {FIELD_CHANNELS}")
            targets[name] = check_finite(f"convergence target for {name}", value, minimum=0.0, strict=True)
        object.__setattr__(self, "targets", targets)
        object.__setattr__(self, "min_average_steps", _check_int("min_average_steps", self.min_average_steps, 1))
        object.__setattr__(self, "batch_steps", _check_int("batch_steps", self.batch_steps, 1))
        object.__setattr__(self, "batches", _check_int("batches", self.batches, 4))
        if self.on_unconverged not in ON_UNCONVERGED:
            raise CfdError(f"on_unconverged must be one of {ON_UNCONVERGED}, got {self.on_unconverged!r}")

    def summary(self) -> dict[str, Any]:
        return {"targets": dict(self.targets), "min_average_steps": self.min_average_steps,
                "batch_steps": self.batch_steps, "batches": self.batches, "on_unconverged": self.on_unconverged}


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
    converge
        None for a fixed schedule; a :class:`Convergence` makes ``total_steps`` the cap and
        ``average_start`` the shortest start-up of a run that stops once converged.
    """

    total_steps: int
    average_start: int
    average_every: int
    check_every: int = 500
    name: str = "custom"
    converge: Convergence | None = None

    def __post_init__(self) -> None:
        total = _check_int("total_steps", self.total_steps, 1)
        start = _check_int("average_start", self.average_start, 1)
        if start > total:
            raise CfdError(f"average_start ({start}) must not exceed total_steps ({total}): no samples would be taken")
        object.__setattr__(self, "total_steps", total)
        object.__setattr__(self, "average_start", start)
        object.__setattr__(self, "average_every", _check_int("average_every", self.average_every, 1))
        object.__setattr__(self, "check_every", _check_int("check_every", self.check_every, 1))
        conv = self.converge
        if conv is not None:
            if not isinstance(conv, Convergence):
                raise CfdError(f"converge must be a windplan.cfd.schedule.Convergence, got {type(conv).__name__}")
            if start + conv.min_average_steps > total:
                raise CfdError(
                    f"the convergence target is unreachable within the cap: the shortest start-up ({start} steps) plus "
                    f"the shortest averaging ({conv.min_average_steps}) exceed total_steps ({total}); raise the cap")
            if conv.batch_steps < self.average_every:
                raise CfdError(f"batch_steps ({conv.batch_steps}) must hold at least one sample "
                               f"(average_every {self.average_every})")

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
        check_every: int = 500, converge: dict[str, Any] | None = None,
    ) -> Schedule:
        """A schedule written in flow-through times (all durations), rounded to whole steps.

        ``steps_per_flow_through`` comes from :func:`flow_through_steps`. ``converge`` (optional)
        holds :class:`Convergence`'s fields with ``min_average`` and ``batch`` in flow-throughs
        instead of ``min_average_steps`` and ``batch_steps``; then ``total`` is the cap and
        ``average_start`` the shortest start-up.
        """
        per = check_finite("steps_per_flow_through", steps_per_flow_through, minimum=0.0, strict=True)

        def steps(name: str, value: float) -> int:
            return max(1, round(check_finite(name, value, minimum=0.0, strict=True) * per))

        conv = None
        if converge is not None:
            options = dict(converge)
            unknown = sorted(set(options) - {"targets", "min_average", "batch", "batches", "on_unconverged"})
            if unknown:
                raise CfdError(f"unknown convergence option(s) {unknown}; known: targets, min_average [flow-throughs], "
                               f"batch [flow-throughs], batches, on_unconverged")
            conv = Convergence(targets=dict(options.get("targets") or {}),
                               min_average_steps=steps("min_average", options.get("min_average", 2.0)),
                               batch_steps=steps("batch", options.get("batch", 0.125)),
                               batches=options.get("batches", 16), on_unconverged=options.get("on_unconverged", "flag"))
        return cls(steps("total", total), steps("average_start", average_start),
                   steps("average_every", average_every), check_every=check_every,
                   name="converge" if conv is not None else "custom", converge=conv)

    def summary(self) -> dict[str, Any]:
        out = {"name": self.name, "total_steps": self.total_steps, "average_start": self.average_start,
               "average_every": self.average_every, "check_every": self.check_every, "n_samples": self.n_samples}
        if self.converge is not None:
            out["converge"] = self.converge.summary()
        return out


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
