"""Weights of the flight-challenge metric, with the presets used in the paper's comparison."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from windplan.checks import check_number


@dataclass(frozen=True)
class ChallengeWeights:
    """Weights of ``F = w1 (w2 G + k)^2 + w3 D + w4 D (w2 G + k) + w0``.

    All weights are dimensionless (``G``, ``k`` and ``D`` are normalised to [0, 1]); F is
    therefore a dimensionless cost per metre of flight.

    Attributes
    ----------
    w0
        Bias > 0: the cost of one metre of flight in calm, open air; discourages detours and
        is the lower bound the planner's A* heuristic relies on.
    w1
        Weight of the squared flow term (velocity-gradient magnitude and TKE).
    w2
        Weight of the velocity-gradient magnitude relative to TKE inside the flow term; the
        paper raised it to keep a surrogate-informed path out of a near wake.
    w3
        Weight of the building-proximity penalty ``D``.
    w4
        Weight of the coupling ``D x flow term``: turbulence near walls is worse.
    sigma_m
        Width [m] of the Gaussian kernel that spreads the building occupancy into ``D``.

    The defaults (:meth:`informed`) were chosen so that, with normalised inputs, the worst
    flow costs about ``w1 (w2 + 1)^2 = 4`` times the open-air bias, walls add up to
    ``w3 = 2`` and the coupling up to ``w4 (w2 + 1) = 2``: flow and obstacles matter about
    equally and a detour of up to a few times the direct length is worth avoiding bad air.
    """

    w0: float = 1.0
    w1: float = 1.0
    w2: float = 1.0
    w3: float = 2.0
    w4: float = 1.0
    sigma_m: float = 8.0

    def __post_init__(self) -> None:
        for name in ("w0", "w1", "w2", "w3", "w4", "sigma_m"):
            object.__setattr__(self, name, check_number(getattr(self, name), f"challenge weight {name}", minimum=0))
        if self.w0 <= 0:
            raise ValueError(f"challenge weight w0 must be > 0 (it bounds every cell's cost from below), got {self.w0!r}")
        if self.sigma_m <= 0:
            raise ValueError(f"sigma_m must be > 0 metres, got {self.sigma_m!r}")

    @classmethod
    def informed(cls, **overrides: float) -> ChallengeWeights:
        """The default flow-informed weights, optionally with some overridden."""
        return replace(cls(), **overrides)

    @classmethod
    def naive(cls, **overrides: float) -> ChallengeWeights:
        """The paper's flow-naive baseline of the default weights (:meth:`flow_naive`), some overridden."""
        return replace(cls().flow_naive(), **overrides)

    def flow_naive(self) -> ChallengeWeights:
        """These weights without the wind: ``w1 = w4 = 0`` (obstacles known, wind ignored), the paper's
        flow-naive plan. The one place the rule is written."""
        return replace(self, w1=0.0, w4=0.0)

    @classmethod
    def reweighted(cls, w2: float = 3.0, **overrides: float) -> ChallengeWeights:
        """The paper's re-weighting: a larger ``w2`` (velocity gradient over TKE)."""
        return replace(cls(), w2=w2, **overrides)

    @classmethod
    def preset(cls, name: str, **overrides: float) -> ChallengeWeights:
        """Weights by name: ``"informed"``, ``"naive"`` or ``"reweighted"``."""
        makers = {"informed": cls.informed, "naive": cls.naive, "reweighted": cls.reweighted}
        if name not in makers:
            raise ValueError(f"unknown challenge preset {name!r}; choose one of {sorted(makers)}")
        return makers[name](**overrides)

    def with_(self, **overrides: float) -> ChallengeWeights:
        """A copy with some weights replaced (validated again)."""
        return replace(self, **overrides)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
