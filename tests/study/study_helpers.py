"""Shared pieces of the study tests: the repository's data, the paper's weights, a challenge spec, journal records."""

from __future__ import annotations

from pathlib import Path

from windplan.challenge import ChallengeWeights
from windplan.challenge.spec import ChallengeSpec
from windplan.challenge.vehicle import Calibration, VehicleCoefficients, VehicleModel

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data"
PAPER = ChallengeWeights(w0=1.0, w1=1.0, w2=1.0, w3=2.0, w4=1.0, sigma_m=0.15)
SPEC = ChallengeSpec("vehicle", PAPER, Calibration(VehicleModel(), VehicleCoefficients(contact_weight_m_s=0.05)))


def record(mission, naive, plan, *, time=(10.0, 11.0), contacts=(0, 0), scene="a", label="vehicle_cfd"):
    """A journal record of one mission: one flight of the naive plan and one of ``label`` with these scores."""
    def flights(d, t, c):
        return {"flights": [{"mean_displacement_m": d, "mean_angular_velocity_rad_s": 0.1, "accumulated_challenge": 1.0,
                             "contacts": c, "duration_s": t, "completed": True, "seed": 0, "fail_safe": None}]}
    return {"scene": scene, "mission": mission, "plans": {"naive": flights(naive, time[0], contacts[0]),
                                                           label: flights(plan, time[1], contacts[1])}}
