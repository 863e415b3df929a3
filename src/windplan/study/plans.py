"""The plans a study compares and one mission flown with all of them.

Every mission is planned with each of :data:`PLANS` (a label, its challenge, its wind source,
whether it commands the wind-compensated curve); the costs of one scene are built once
(:class:`SceneCosts`, by :meth:`~windplan.challenge.spec.ChallengeSpec.source_cost`, the rule
``plan.py`` uses) and every plan is made by :func:`~windplan.planning.sources.plan_source`.
The plans of one mission and trial fly with the same seed (common random numbers): their
difference is the plans'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from windplan.challenge.spec import ChallengeSpec, SourceCost
from windplan.flight.score import score_flight
from windplan.flight.sim import SimBackend
from windplan.planning import PlanningError, Provenance
from windplan.planning.sources import plan_source
from windplan.study.errors import StudyError
from windplan.study.journal import flight_record
from windplan.study.scenes import StudyScene

#: The plans of every mission: (label, challenge, wind source, wind-compensated command). ``vehicle_cfd_path``
#: is the vehicle-aware path without the compensation: what the path alone gains.
PLANS = (("naive", "paper", None, False), ("paper_cfd", "paper", "cfd", False),
         ("vehicle_cfd_path", "vehicle", "cfd", False), ("vehicle_cfd", "vehicle", "cfd", True),
         ("vehicle_surrogate", "vehicle", "surrogate", True))
LABELS = tuple(p[0] for p in PLANS)


def scene_spec(spec: ChallengeSpec, scene: StudyScene) -> ChallengeSpec:
    """``spec`` with the paper's informed weights at the scene's proximity width (its scenario's ``proximity_sigma_m``)."""
    return replace(spec, informed=spec.informed.with_(sigma_m=scene.sigma_m))


@dataclass(frozen=True)
class SceneCosts:
    """The cost of every plan of :data:`PLANS` asked for, on one scene: what its missions are planned on."""

    scene: StudyScene
    costs: dict[str, SourceCost]

    @classmethod
    def build(cls, scene: StudyScene, spec: ChallengeSpec, labels: Sequence[str], surrogate: np.ndarray | None = None
              ) -> SceneCosts:
        """The costs of ``labels`` under ``spec`` (its vehicle calibration for the vehicle plans)."""
        here = scene_spec(spec, scene)
        paper = ChallengeSpec("paper", here.informed)
        v = float(scene.planner["v_max"])
        costs = {}
        for label, challenge, source, compensate in PLANS:
            if label not in labels:
                continue
            if source == "surrogate" and surrogate is None:
                raise StudyError(f"plan {label} needs the surrogate's wind of {scene.name}")
            flow = {"cfd": scene.cfd, "surrogate": surrogate, None: None}[source]
            chosen = replace(here, compensate_wind=compensate) if challenge == "vehicle" else paper
            costs[label] = chosen.source_cost(label, flow, scene.scene, v, scene.inflow_length_m)
        return cls(scene, costs)

    def plan(self, label: str, start: np.ndarray, goal: np.ndarray) -> Any:
        """The plan of ``label`` for a mission [m]; PlanningError when the planner refuses it."""
        s = self.scene
        return plan_source(self.costs[label], s.scene, start, goal, corridor=s.corridor, planner=s.planner,
                           provenance=Provenance(scenario=s.scene.name)).plan


def fly_mission(costs: SceneCosts, sim: SimBackend, paper_cfd: np.ndarray, start: np.ndarray, goal: np.ndarray,
                seeds: Sequence[int]) -> dict[str, Any]:
    """Plan the mission with every cost of ``costs`` and fly each plan once per seed: the records per plan.

    A plan the planner refuses (e.g. an end point too close to a wall) is recorded with its
    error instead of flights.
    """
    s = costs.scene.scene
    out: dict[str, Any] = {}
    for label in costs.costs:
        try:
            plan = costs.plan(label, start, goal)
        except PlanningError as exc:
            out[label] = {"error": str(exc)}
            continue
        flights = []
        for seed in seeds:
            log = sim.fly(plan, seed=int(seed))
            flights.append(flight_record(score_flight(log, paper_cfd, s.dx, s.origin), log, int(seed)))
        length = float(np.linalg.norm(np.diff(plan.waypoints, axis=0), axis=1).sum())
        out[label] = {"length_m": length, "flights": flights}
    return out
