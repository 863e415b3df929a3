"""Flight fixtures: the shipped CFD wind of scenario 1 and real plans made on it by the planner."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from windplan.cfd.shards import iter_samples
from windplan.challenge import ChallengeWeights, flight_challenge
from windplan.geometry import Box
from windplan.planning import Plan, Provenance, plan_flight

REPO = Path(__file__).resolve().parents[2]
CORRIDOR = Box((0.5, 0.5, 0.3), (3.5, 2.5, 2.6))  # conf/scenario/scenario1.yaml
WEIGHTS = ChallengeWeights(sigma_m=0.15)  # conf/challenge/paper.yaml with scenario 1's kernel width


@dataclass(frozen=True)
class Flow:
    """A CFD wind sample: fields (4, nx, ny, nz) world frame [m/s, m^2/s^2], buildings, grid."""

    fields: np.ndarray
    occupancy: np.ndarray
    dx: float
    origin: np.ndarray

    def challenge(self) -> np.ndarray:
        return flight_challenge(self.fields[:3], self.fields[3], self.occupancy, self.dx, WEIGHTS)


@pytest.fixture(scope="session")
def scenario1_flow() -> Flow:
    (sample,) = list(iter_samples(REPO / "data" / "flows" / "scenario1.h5"))[:1]
    return Flow(sample.fields.astype(np.float64), sample.occupancy, float(sample.attrs["dx"]),
                np.asarray(sample.attrs["origin"], float))


def _plan(flow: Flow, start, goal) -> Plan:
    return plan_flight(flow.challenge(), flow.occupancy, start, goal, dx=flow.dx, origin=flow.origin,
                       corridor=CORRIDOR, clearance_m=0.1, v_max=0.5, a_max=1.0, poly4d_error_m=0.02,
                       weights=WEIGHTS.as_dict(),
                       provenance=Provenance(scenario="scenario1", speed=5.0, wind_from_deg=270.0, source="cfd",
                                             challenge="paper", informed_weights=WEIGHTS))


@pytest.fixture(scope="session")
def scenario1_plan(scenario1_flow: Flow) -> Plan:
    """The CFD plan of the paper's scenario 1 (about 11 s of flight, around the tower)."""
    return _plan(scenario1_flow, (0.7, 2.0, 0.8), (3.3, 1.0, 0.8))


@pytest.fixture(scope="session")
def short_plan(scenario1_flow: Flow) -> Plan:
    """A short hop upstream of the tower (about 2 s), for simulator tests."""
    return _plan(scenario1_flow, (0.7, 2.0, 0.8), (1.0, 2.3, 0.9))
