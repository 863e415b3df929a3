"""The selected challenge and the one rule for what each planning source plans on under it.

A :class:`ChallengeSpec` is what ``challenge=paper`` or ``challenge=vehicle`` asks for: the
paper's informed weights (Eq. 1) and, for the vehicle-aware challenge, the vehicle's calibration
and whether its plans command the wind-compensated curve. :meth:`ChallengeSpec.source_cost`
decides, once for every caller (``plan.py``, the flight study, the regret bench), what a source
plans on:

* a source without wind (the flow-naive plan, ``flow`` None) plans on the paper's challenge
  with the flow-naive weights (:meth:`~windplan.challenge.ChallengeWeights.flow_naive`) under
  either challenge;
* under ``paper`` a source with wind plans on the paper's challenge of its wind with the
  informed weights;
* under ``vehicle`` it plans on the vehicle-aware challenge of its wind
  (:func:`~windplan.challenge.vehicle.vehicle_challenge`, a cell cost and a per-edge term) and,
  when ``compensate_wind``, commands the wind-compensated curve.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from windplan.challenge.metric import flight_challenge
from windplan.challenge.vehicle import (
    Calibration,
    VehicleModel,
    check_challenge_name,
    load_calibration,
    vehicle_challenge,
)
from windplan.challenge.weights import ChallengeWeights
from windplan.geometry.scene import Scene

#: How a vehicle plan's command is made (windplan.planning.compensation): the rollout of the nominal vehicle in the
#: predicted wind, or the linear loop (the previous method, kept for the measured comparison).
COMPENSATION_MODELS = ("rollout", "linear")


def _no_calibration_here(path: str | None, vehicle: Mapping[str, Any] | None, dx: float | None) -> str | None:
    """Why ``challenge=auto`` plans on the paper's challenge (None: it plans vehicle-aware): the vehicle has no
    calibration file, or its calibration was fitted at another scale. Every other problem of the file or the
    vehicle is an error of the vehicle-aware challenge, not a reason to fall back."""
    if path is None or not Path(path).is_file():
        return f"no vehicle calibration at {path!r} for vehicle {(vehicle or {}).get('name')!r}"
    if dx is None:
        return None
    try:
        calibration = load_calibration(path)
    except ValueError:
        return None  # a broken or foreign file: the vehicle-aware challenge refuses it, naming it
    try:
        calibration.check_scale(dx)
    except ValueError as exc:  # its one line names the calibrate command
        return str(exc)
    return None


def paper_field(flow: np.ndarray | None, scene: Scene, weights: ChallengeWeights) -> np.ndarray:
    """The paper's challenge ``(nx, ny, nz)`` of ``flow`` ``(4, nx, ny, nz)`` on the scene; None is still air."""
    if flow is None:
        flow = np.zeros((4, *scene.shape), dtype=np.float32)
    return flight_challenge(flow[:3], flow[3], scene.occupancy, scene.dx, weights)


@dataclass(frozen=True)
class SourceCost:
    """What one planning source plans on under a :class:`ChallengeSpec`.

    Attributes
    ----------
    source
        The source's label (``surrogate``, ``cfd``, ``naive``, or a study plan's label).
    challenge
        The challenge of ``cost``: ``"paper"`` or ``"vehicle"``.
    flow
        The source's wind ``(4, nx, ny, nz)`` (u, v, w [m/s], k [m^2/s^2]), None without wind.
    cost
        Cell cost ``(nx, ny, nz)``, ``+inf`` in buildings.
    variation
        Per-edge term ``(3, nx, ny, nz)`` [m s] of the vehicle-aware challenge, else None.
    weights
        What the plan records as its weights: the paper's weights, or the vehicle's coefficients.
    paper
        The paper's challenge of this source (the no-fly map and the figures use it under either challenge).
    compensation
        :func:`~windplan.planning.plan_flight`'s wind-compensation arguments (``wind``, ``vehicle``), or empty.
    """

    source: str
    challenge: str
    flow: np.ndarray | None
    cost: np.ndarray
    variation: np.ndarray | None
    weights: dict[str, float]
    paper: np.ndarray
    compensation: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ChallengeSpec:
    """The selected challenge: ``name``, the paper's informed weights, and for ``vehicle`` the calibration."""

    name: str
    informed: ChallengeWeights
    calibration: Calibration | None = None
    compensate_wind: bool = False  # vehicle plans command the wind-compensated curve (planning.compensation)
    compensation_model: str = "rollout"  # how: the nominal vehicle's rollout, or "linear" (planning.compensation)
    note: str | None = None  # why ``challenge=auto`` fell back to the paper's challenge

    def __post_init__(self) -> None:
        if check_challenge_name(self.name) == "auto":
            raise ValueError("challenge 'auto' is resolved by ChallengeSpec.from_config into 'paper' or 'vehicle'")
        if self.compensation_model not in COMPENSATION_MODELS:
            raise ValueError(f"unknown compensation model {self.compensation_model!r}; choose one of "
                             f"{list(COMPENSATION_MODELS)}")
        if self.name == "vehicle" and self.calibration is None:
            raise ValueError("the vehicle-aware challenge needs the vehicle's calibration")

    @classmethod
    def from_config(cls, challenge: Mapping[str, Any], vehicle: Mapping[str, Any] | None = None,
                    dx: float | None = None) -> ChallengeSpec:
        """From a ``conf/challenge`` entry (and for ``vehicle`` or ``auto`` a ``conf/vehicle`` one) as plain dicts,
        for a scenario of grid spacing ``dx`` [m] (None: not checked).

        ``vehicle`` needs the vehicle's calibration at the scenario's scale
        (:meth:`~windplan.challenge.vehicle.Calibration.check_scale`); ``auto`` is ``vehicle`` where
        that calibration exists and holds, else the paper's challenge with :attr:`note` saying why.

        Raises
        ------
        ValueError
            A bad name, weight, switch, vehicle or calibration (one line naming it).
        """
        spec = dict(challenge)
        name = check_challenge_name(spec.get("name", "paper"))
        if name == "auto":
            reason = _no_calibration_here(spec.get("calibration"), vehicle, dx)
            if reason is None:
                return cls.from_config(spec | {"name": "vehicle"}, vehicle, dx)
            return replace(cls.from_config({"name": "paper", **spec.get("paper", {})}), note=reason)
        spec.pop("name", None)
        spec.pop("no_fly_quantile", None)
        compensate = spec.pop("compensate_wind", False)
        if type(compensate) is not bool:  # a YAML true/false, not 1 or "yes"
            raise ValueError(f"challenge.compensate_wind must be true or false, got {compensate!r}")
        model = spec.pop("compensation_model", "rollout")
        paper = spec.pop("paper", None) if name == "vehicle" else spec
        try:
            informed = ChallengeWeights(**paper)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bad challenge weights {paper}: {exc}") from None
        if name == "paper":
            return cls(name, informed)
        try:
            vehicle_model = VehicleModel.from_dict(dict(vehicle or {}))
            calibration = load_calibration(spec["calibration"], vehicle_model)
            if dx is not None:
                calibration.check_scale(dx)
            coefficients = calibration.coefficients.with_(**spec.get("coefficients", {}))
        except TypeError as exc:
            raise ValueError(str(exc)) from None
        return cls(name, informed, Calibration(vehicle_model, coefficients, calibration.provenance), compensate, model)

    def paper_weights(self, flow: np.ndarray | None) -> ChallengeWeights:
        """The paper's weights of a source: the informed ones with wind, the flow-naive ones without."""
        return self.informed if flow is not None else self.informed.flow_naive()

    def compensation(self, flow: np.ndarray | None) -> dict[str, Any]:
        """``plan_flight``'s wind-compensation arguments for a plan on ``flow`` (none without wind or when off)."""
        if not self.compensate_wind or flow is None or self.calibration is None:
            return {}
        return {"wind": flow[:3], "vehicle": self.calibration.vehicle, "compensation_model": self.compensation_model}

    def field(self, flow: np.ndarray | None, scene: Scene, speed: float,
              inflow_length_m: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Cell cost and per-edge variation (None for the paper's) of the selected challenge on ``flow``
        (None: the flow-naive plan's), for plans at ``speed`` [m/s] (the planner's ``v_max``);
        ``inflow_length_m`` is the inlet turbulence's length per cell height (the gusts' scale), None if laminar."""
        if self.name == "paper" or flow is None:
            return paper_field(flow, scene, self.paper_weights(flow)), None
        assert self.calibration is not None
        vc = vehicle_challenge(flow[:3], flow[3], scene.occupancy, scene.dx, self.calibration.vehicle,
                               self.calibration.coefficients, speed, inflow_length_m)
        return vc.cost, vc.variation

    def source_cost(self, source: str, flow: np.ndarray | None, scene: Scene, speed: float,
                    inflow_length_m: np.ndarray | None = None) -> SourceCost:
        """What ``source`` with the wind ``flow`` (None: none) plans on, by the rule of the module docstring
        (``inflow_length_m``: see :meth:`field`)."""
        weights = self.paper_weights(flow)
        paper = paper_field(flow, scene, weights)
        if self.name == "paper" or flow is None:
            return SourceCost(source, "paper", flow, paper, None, weights.as_dict(), paper)
        cost, variation = self.field(flow, scene, speed, inflow_length_m)
        assert self.calibration is not None
        return SourceCost(source, "vehicle", flow, cost, variation, self.calibration.coefficients.as_dict(), paper,
                          self.compensation(flow))
