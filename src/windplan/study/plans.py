"""The plans a study compares and one mission flown with all of them.

Every mission is planned with each of :data:`PLANS` (a label, its challenge, its wind source,
how it commands the wind-compensated curve); the costs of one scene are built once
(:class:`SceneCosts`, by :meth:`~windplan.challenge.spec.ChallengeSpec.source_cost`, the rule
``plan.py`` uses) and every plan is made by :func:`~windplan.planning.sources.plan_source`.
The plans of one mission and trial fly with the same seed (common random numbers): their
difference is the plans'. With perturbed vehicles (:func:`fly_mission`'s ``variants``) the plans of
:data:`VARIANT_LABELS` fly once more per variant, the same plans: the planner knows only its
nominal vehicle.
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
from windplan.planning.export import gap_to_trajectory, mission_plan
from windplan.planning.sources import plan_source
from windplan.study.errors import StudyError
from windplan.study.journal import flight_record
from windplan.study.scenes import StudyScene

#: The plans of every mission: (label, challenge, wind source, compensation model or None). ``naive_compensated``
#: is the naive path compensated for still air (the vehicle's own drag and lag: what the model gains without any
#: wind); ``vehicle_cfd_path`` the vehicle-aware path without compensation (what the path alone gains);
#: ``vehicle_cfd_linear`` the previous, linear compensation (the measured comparison of the two models).
PLANS = (("naive", "paper", None, None), ("naive_compensated", "paper", None, "rollout"),
         ("paper_cfd", "paper", "cfd", None), ("vehicle_cfd_path", "vehicle", "cfd", None),
         ("vehicle_cfd_linear", "vehicle", "cfd", "linear"), ("vehicle_cfd", "vehicle", "cfd", "rollout"),
         ("vehicle_surrogate", "vehicle", "surrogate", "rollout"), ("vehicle_cfd_mission", "vehicle", "cfd", None))
LABELS = tuple(p[0] for p in PLANS)
#: Plans flown as their exported ground-station mission (planning.export.mission_plan: straight segments between the
#: waypoints, rest to rest, no compensation): ``vehicle_cfd_mission`` is the QGC / WPL export of ``vehicle_cfd_path``.
MISSION_LABELS = ("vehicle_cfd_mission",)
#: The plans that also fly with perturbed vehicles.
VARIANT_LABELS = ("naive", "vehicle_cfd", "vehicle_surrogate")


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
        for label, challenge, source, model in PLANS:
            if label not in labels:
                continue
            if source == "surrogate" and surrogate is None:
                raise StudyError(f"plan {label} needs the surrogate's wind of {scene.name}")
            flow = {"cfd": scene.cfd, "surrogate": surrogate, None: None}[source]
            chosen = (replace(here, compensate_wind=model is not None, compensation_model=model or "rollout")
                      if challenge == "vehicle" else paper)
            cost = chosen.source_cost(label, flow, scene.scene, v, scene.inflow_length_m)
            if challenge == "paper" and model is not None:  # the naive path, compensated for still air
                if spec.calibration is None:
                    raise StudyError(f"plan {label} needs the vehicle model of a vehicle-aware spec")
                still = np.zeros((3, *scene.scene.shape))
                cost = replace(cost, compensation={"wind": still, "vehicle": spec.calibration.vehicle,
                                                   "compensation_model": model})
            costs[label] = cost
        return cls(scene, costs)

    def plan(self, label: str, start: np.ndarray, goal: np.ndarray) -> Any:
        """The plan of ``label`` for a mission [m]; PlanningError when the planner refuses it."""
        s = self.scene
        return plan_source(self.costs[label], s.scene, start, goal, corridor=s.corridor, planner=s.planner,
                           provenance=Provenance(scenario=s.scene.name)).plan


def fly_mission(costs: SceneCosts, sim: SimBackend, paper_cfd: np.ndarray, start: np.ndarray, goal: np.ndarray,
                seeds: Sequence[int], variants: dict[str, SimBackend] | None = None) -> dict[str, Any]:
    """Plan the mission with every cost of ``costs`` and fly each plan once per seed: the records per plan.

    A plan the planner refuses (e.g. an end point too close to a wall) is recorded with its
    error instead of flights. ``variants`` (name -> a simulator of a perturbed vehicle) fly the
    plans of :data:`VARIANT_LABELS` again, with the same seeds, under ``plan["variants"][name]``.
    """
    s = costs.scene.scene

    def flown(backend: SimBackend, plan: Any) -> list[dict[str, Any]]:
        out = []
        for seed in seeds:
            log = backend.fly(plan, seed=int(seed))
            out.append(flight_record(score_flight(log, paper_cfd, s.dx, s.origin), log, int(seed)))
        return out

    out: dict[str, Any] = {}
    for label in costs.costs:
        try:
            plan = costs.plan(label, start, goal)
        except PlanningError as exc:
            out[label] = {"error": str(exc)}
            continue
        length = float(np.linalg.norm(np.diff(plan.waypoints, axis=0), axis=1).sum())
        extra = {}
        if label in MISSION_LABELS:  # what the exported mission flies, and how far its segments lie from the path
            extra = {"gap_m": gap_to_trajectory(plan), "planned_duration_s": plan.trajectory.duration}
            plan = mission_plan(plan)
        out[label] = {"length_m": length, "flights": flown(sim, plan),
                      "wind_compensation": plan.provenance.wind_compensation, **extra}
        if variants and label in VARIANT_LABELS:
            out[label]["variants"] = {name: flown(backend, plan) for name, backend in variants.items()}
    return out
