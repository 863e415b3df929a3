"""``python plan.py``: wind-aware plans for a scenario from surrogate, CFD or flow-naive costs.

``challenge=paper`` (the default) plans on the paper's challenge (Eq. 1); ``challenge=vehicle``
on the vehicle-aware challenge of ``conf/vehicle`` (:mod:`windplan.challenge.vehicle`, a cell
cost and a per-edge term, with the calibration it names). The flow-naive plan is the paper's
(``w1 = w4 = 0``: obstacles known, wind ignored) under either.

Every plan is also judged on the **CFD** field of the selected challenge when one is available: its path
cost there and its regret against the CFD-optimal path,
``regret = C_cfd(plan) / C_cfd(optimum) - 1``, the optimum being the exact search on the CFD
challenge field with the same clearance (0 for the CFD plan; no plan can beat it).

Everything is computed before anything is written, so a bad input (an end point in a
building or outside the corridor, an unreachable goal, NaN in a field, negative weights, a
checkpoint that does not fit the scene) stops with a clear error and leaves no plan files.
"""

from __future__ import annotations

import csv
import io
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from windplan.challenge import ChallengeWeights, flight_challenge, no_fly_zone
from windplan.challenge.vehicle import (
    Calibration,
    VehicleModel,
    check_challenge_name,
    load_calibration,
    vehicle_challenge,
)
from windplan.geometry import Box, Scene
from windplan.planning import (
    ClearanceChecker,
    Plan,
    PlanningError,
    check_endpoint,
    find_path,
    pack_poly4d,
    path_cost,
    plan_flight,
    polyline_cost,
)
from windplan.tasks import city
from windplan.tasks.cli import TaskError, config_number
from windplan.tasks.scenario import build_scene, corridor_of, read_flow, scenario_option

log = logging.getLogger(__name__)

SOURCES = ("surrogate", "cfd", "naive")


class PlanTaskError(TaskError):
    """A plan request that cannot be served (names what is wrong and how to fix it)."""


@dataclass
class Case:
    """One planning source: its wind field (None for naive), paper weights, the cost it plans on
    (``challenge`` per cell, ``variation`` per edge or None) and its plan. ``paper`` is its paper
    challenge field, for the no-fly map (the same under either challenge)."""

    source: str
    flow: np.ndarray | None
    weights: ChallengeWeights
    challenge: np.ndarray
    plan: Plan | None = None
    variation: np.ndarray | None = None
    paper: np.ndarray | None = None


@dataclass(frozen=True)
class ChallengeSpec:
    """The selected challenge: ``name``, the paper's informed weights, and for ``vehicle`` the calibration."""

    name: str
    informed: ChallengeWeights
    calibration: Calibration | None = None
    compensate_wind: bool = False  # vehicle plans command the wind-compensated curve (planning.compensation)

    def compensation(self, flow: np.ndarray | None) -> dict[str, Any]:
        """``plan_flight``'s wind-compensation arguments for a plan on ``flow`` (none without wind or when off)."""
        if not self.compensate_wind or flow is None or self.calibration is None:
            return {}
        return {"wind": flow[:3], "vehicle": self.calibration.vehicle}

    def field(self, flow: np.ndarray | None, scene: Scene, speed: float) -> tuple[np.ndarray, np.ndarray | None]:
        """Cell cost and per-edge variation (None for the paper's) of a wind ``flow`` (None: the naive plan)."""
        if self.name == "paper" or flow is None:
            weights = self.informed if flow is not None else self.informed.with_(w1=0.0, w4=0.0)
            return challenge_field(flow, scene, weights), None
        assert self.calibration is not None
        vc = vehicle_challenge(flow[:3], flow[3], scene.occupancy, scene.dx, self.calibration.vehicle,
                               self.calibration.coefficients, speed)
        return vc.cost, vc.variation


def challenge_spec(cfg: DictConfig) -> ChallengeSpec:
    """The ``challenge`` config group as a :class:`ChallengeSpec`; PlanTaskError names a bad entry."""
    spec = OmegaConf.to_container(cfg.challenge, resolve=True)
    try:
        name = check_challenge_name(spec.pop("name", "paper"))
    except ValueError as exc:
        raise PlanTaskError(str(exc)) from None
    spec.pop("no_fly_quantile", None)
    compensate = spec.pop("compensate_wind", False)
    if not isinstance(compensate, bool):
        raise PlanTaskError(f"challenge.compensate_wind must be true or false, got {compensate!r}")
    paper = spec.pop("paper", None) if name == "vehicle" else spec
    try:
        informed = ChallengeWeights(**paper)
    except (TypeError, ValueError) as exc:
        raise PlanTaskError(f"bad challenge weights {paper}: {exc}") from exc
    if name == "paper":
        return ChallengeSpec(name, informed)
    try:
        vehicle = VehicleModel.from_dict(OmegaConf.to_container(cfg.vehicle, resolve=True))
        calibration = load_calibration(spec["calibration"], vehicle)
        coefficients = calibration.coefficients.with_(**spec.get("coefficients", {}))
    except (TypeError, ValueError) as exc:
        raise PlanTaskError(str(exc)) from None
    return ChallengeSpec(name, informed, Calibration(vehicle, coefficients, calibration.provenance), compensate)


def selected_sources(cfg: DictConfig) -> list[str]:
    """``compare=true``: all three; ``source=X``: X; neither: the shipped default, surrogate and naive."""
    if cfg.compare:
        return list(SOURCES)
    if cfg.source is None:
        return ["surrogate", "naive"]
    if cfg.source not in SOURCES:
        raise PlanTaskError(f"unknown source {cfg.source!r}; choose one of {SOURCES} or compare=true")
    return [cfg.source]


def cfd_flow(cfg: DictConfig, scene: Scene, speed: float, wind_from_deg: float) -> np.ndarray:
    """The CFD wind of the scene: the cached flow shard ``cfd_flow``, checked against the scene and wind."""
    path = Path(cfg.cfd_flow)
    if not path.exists():
        raise PlanTaskError(
            f"no CFD flow for {scene.name} at {path}; compute it with `python simulate.py "
            f"scenario={scenario_option(cfg)} speed={speed:g} wind_from_deg={wind_from_deg:g}` and pass "
            f"cfd_flow=<run dir>/flow.h5")
    try:
        return read_flow(path, against=f"scene {scene.name}", grid=scene.shape, dx=scene.dx, speed=speed,
                         wind_from_deg=wind_from_deg, occupancy=scene.occupancy).fields
    except ValueError as exc:
        raise PlanTaskError(str(exc)) from exc


def surrogate_flow(cfg: DictConfig, scene: Scene, speed: float, wind_from_deg: float) -> np.ndarray:
    """The surrogate's prediction of the scene's wind, from the checkpoint ``checkpoint``."""
    from windplan.model.inference import SurrogateError, load_surrogate

    if cfg.checkpoint is None:
        raise PlanTaskError(f"scenario {cfg.scenario.name} names no surrogate checkpoint: pass checkpoint=<file> "
                            f"(trained at {scene.dx:g} m cells) or plan without wind with source=naive")
    path = Path(cfg.checkpoint)
    if not path.exists():
        recipe = cfg.scenario.get("checkpoint_train") or f"python train.py data.data_dir=<shards> data.dx={scene.dx:g}"
        raise PlanTaskError(f"no surrogate checkpoint at {path}: train one at {scene.dx:g} m cells with `{recipe}` and "
                            f"pass checkpoint=<run dir>/surrogate.pt, or plan without wind with source=naive")
    try:
        surrogate = load_surrogate(path)
        if not np.isclose(surrogate.dx, scene.dx, rtol=1e-6):
            raise PlanTaskError(f"the surrogate {path} was trained at {surrogate.dx:g} m cells but scene {scene.name} has "
                                f"{scene.dx:g} m cells: use a checkpoint trained at {scene.dx:g} m or source=naive")
        return surrogate.predict(scene, speed, wind_from_deg)
    except SurrogateError as exc:
        raise PlanTaskError(f"the surrogate {path} cannot serve scene {scene.name}: {exc}") from exc


def challenge_field(flow: np.ndarray | None, scene: Scene, weights: ChallengeWeights) -> np.ndarray:
    """Flight challenge on the scene; a flow-naive case (``flow`` None) sees still air."""
    if flow is None:
        flow = np.zeros((4, *scene.shape), dtype=np.float32)
    return flight_challenge(flow[:3], flow[3], scene.occupancy, scene.dx, weights)


def _endpoint(value: Any, name: str, scene: Scene, corridor: Box | None) -> tuple[float, float, float]:
    """Check a start or goal before any field is computed, with the planner's own checks."""
    if value is None:
        raise PlanTaskError(f"{name} is not set: give {name}=[x,y,z] in metres")
    try:
        p, _ = check_endpoint(name, list(value), scene.occupancy, dx=scene.dx, origin=scene.origin, corridor=corridor)
    except PlanningError as exc:
        raise PlanTaskError(str(exc)) from None
    return (float(p[0]), float(p[1]), float(p[2]))


def _city_setup(cfg: DictConfig, spec: dict[str, Any], scene: Scene) -> tuple[Box, tuple[float, float, float],
                                                                              tuple[float, float, float]]:
    """Corridor, start and goal of a map tile (given in tile-local metres or lon/lat, or the defaults)."""
    try:
        frame = city.TileFrame.of(scene)
        corridor = city.corridor(spec, scene, frame)
        given = {k: cfg.get(k) for k in ("start", "goal", "start_lonlat", "goal_lonlat")}
        start, goal, _ = city.endpoints(spec, scene, corridor, float(cfg.planner.clearance_m), given)
    except city.CityRequestError as exc:
        raise PlanTaskError(str(exc)) from None
    return corridor, start, goal


def compute(cfg: DictConfig) -> tuple[Scene, Box | None, list[Case], list[dict[str, Any]], Any]:
    """Plan every selected source and judge it on the CFD field; writes nothing."""
    speed = config_number(cfg.speed, "speed", minimum=0, unit="m/s", error=PlanTaskError)
    wind_from = config_number(cfg.wind_from_deg, "wind_from_deg", unit="deg", error=PlanTaskError)
    spec = OmegaConf.to_container(cfg.scenario, resolve=True, throw_on_missing=True)
    scene = build_scene(spec)
    if city.is_city(spec):
        corridor, start, goal = _city_setup(cfg, spec, scene)
    else:
        for name in ("start_lonlat", "goal_lonlat"):
            if cfg.get(name) is not None:
                raise PlanTaskError(f"{name} needs a map tile; scene {scene.name} has no CRS: give start / goal in metres")
        corridor = corridor_of(spec)
        start, goal = _endpoint(cfg.start, "start", scene, corridor), _endpoint(cfg.goal, "goal", scene, corridor)
    chosen = challenge_spec(cfg)
    informed = chosen.informed
    planner = OmegaConf.to_container(cfg.planner, resolve=True)
    sources = selected_sources(cfg)
    cfd = None
    if "cfd" in sources or cfg.judge_on_cfd:
        try:
            cfd = cfd_flow(cfg, scene, speed, wind_from)
        except PlanTaskError as exc:
            if "cfd" in sources:
                raise
            log.warning("plans are not judged on the CFD field: %s", exc)
    cases: list[Case] = []
    for source in sources:
        flow = {"cfd": cfd, "naive": None}.get(source) if source != "surrogate" else surrogate_flow(cfg, scene, speed, wind_from)
        weights = informed.with_(w1=0.0, w4=0.0) if source == "naive" else informed
        try:
            paper = challenge_field(flow, scene, weights)
            cost, variation = (paper, None) if chosen.name == "paper" else chosen.field(flow, scene, planner["v_max"])
            cases.append(Case(source, flow, weights, cost, variation=variation, paper=paper))
        except ValueError as exc:
            raise PlanTaskError(f"the {source} field cannot make a challenge field: {exc}") from exc
    # fly.py scores every plan on the CFD field with the informed weights and reads the wind from cfd_flow.
    provenance = {"scenario": scene.name, "scenario_option": scenario_option(cfg), "speed": speed,
                  "wind_from_deg": wind_from, "challenge": chosen.name,
                  "informed_weights": informed.as_dict(), "cfd_flow": str(Path(cfg.cfd_flow).resolve())}
    if chosen.calibration is not None:
        provenance.update(vehicle=chosen.calibration.vehicle.as_dict(),
                          calibration=str(Path(cfg.challenge.calibration).resolve()))
    if city.is_city(spec):
        provenance |= city.TileFrame.of(scene).as_dict()
    for case in cases:
        vehicle_case = case.variation is not None
        weights = chosen.calibration.coefficients.as_dict() if vehicle_case else case.weights.as_dict()
        compensation = chosen.compensation(case.flow) if vehicle_case else {}
        try:
            case.plan = plan_flight(case.challenge, scene.occupancy, start, goal, dx=scene.dx, origin=scene.origin,
                                    corridor=corridor, weights=weights, variation=case.variation, **compensation,
                                    source=dict(provenance, source=case.source,
                                                challenge=chosen.name if vehicle_case else "paper",
                                                checkpoint=str(cfg.checkpoint) if case.source == "surrogate" else None),
                                    **planner)
        except PlanningError as exc:
            raise PlanTaskError(f"{case.source} plan: {exc}") from exc
    judge = chosen.field(cfd, scene, planner["v_max"]) if cfd is not None else None
    rows = comparison(cases, scene, judge, start, goal, corridor, planner["clearance_m"])
    conservative = np.maximum.reduce([c.paper for c in cases])
    nofly = no_fly_zone(conservative, scene.occupancy, dx=scene.dx, origin=scene.origin,
                        quantile=cfg.challenge.no_fly_quantile,
                        meta={"scenario": scene.name, "sources": [c.source for c in cases],
                              "rule": "max over sources of the challenge, above the quantile over fluid cells"})
    return scene, corridor, cases, rows, nofly


def comparison(cases: list[Case], scene: Scene, judge: tuple[np.ndarray, np.ndarray | None] | None,
               start: tuple[float, float, float], goal: tuple[float, float, float], corridor: Box | None,
               clearance_m: float) -> list[dict[str, Any]]:
    """One row per plan: length, flight time, own cost, and cost and regret on the CFD challenge field.

    ``judge`` is the selected challenge on the CFD wind (cell cost, per-edge variation or None),
    None without a CFD wind. The regret's reference is the CFD-optimal path: the exact search on
    that field with the planner's clearance, whether or not a CFD plan was asked for.
    """
    f_cfd, v_cfd = judge if judge is not None else (None, None)
    rows = []
    for case in cases:
        plan = case.plan
        assert plan is not None
        _, pos = plan.trajectory.sample(0.02)
        row: dict[str, Any] = {
            "source": case.source,
            "path_length_m": float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()),
            "flight_time_s": float(plan.trajectory.duration),
            "cost_own_field": float(plan.costs["grid_path"]),
            "poly4d_pieces": len(plan.poly4d),
        }
        if f_cfd is not None:
            row["cost_on_cfd"] = path_cost(f_cfd, plan.cells, dx=scene.dx, variation=v_cfd)
            row["trajectory_cost_on_cfd"] = polyline_cost(f_cfd, pos, dx=scene.dx, origin=scene.origin, variation=v_cfd)
        rows.append(row)
    if f_cfd is not None:
        checker = ClearanceChecker(scene.occupancy, scene.dx, scene.origin, clearance_m)
        searched = checker.inflate(f_cfd) if clearance_m > 0 else f_cfd
        optimum = find_path(searched, start, goal, dx=scene.dx, origin=scene.origin, corridor=corridor,
                            variation=v_cfd).cost
        for row in rows:
            row["cfd_optimal_cost"] = optimum
            row["regret"] = row["cost_on_cfd"] / optimum - 1.0
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The comparison as an aligned text table."""
    columns = [("source", "source", "{}"), ("path_length_m", "length [m]", "{:.2f}"),
               ("flight_time_s", "time [s]", "{:.1f}"), ("cost_own_field", "own cost", "{:.2f}"),
               ("cost_on_cfd", "CFD cost", "{:.2f}"), ("regret", "regret", "{:+.1%}")]
    present = [c for c in columns if any(c[0] in r for r in rows)]
    lines = ["  ".join(f"{title:>12}" for _, title, _ in present)]
    for row in rows:
        lines.append("  ".join(f"{fmt.format(row[key]) if key in row else '-':>12}" for key, _, fmt in present))
    return "\n".join(lines)


def write_outputs(out: Path, scene: Scene, corridor: Box | None, cases: list[Case], rows: list[dict[str, Any]],
                  nofly: Any, export: dict[str, Any] | None = None) -> None:
    """Plan files per source, the comparison, the no-fly map, the figures, and for map tiles the
    GeoJSON and ground-station missions (``export``: firmware, land, ground_altitude_m)."""
    from windplan.flight.crazyswarm import save_crazyswarm_csv
    from windplan.planning.figures import plot_plans

    out.mkdir(parents=True, exist_ok=True)
    for case in cases:
        assert case.plan is not None
        case.plan.save_json(out / f"plan_{case.source}.json")
        case.plan.save_csv(out / f"plan_{case.source}.csv")
        if case.plan.poly4d:  # Crazyflie trajectory memory, ready to upload; the same pieces for Crazyswarm2
            (out / f"plan_{case.source}.poly4d").write_bytes(pack_poly4d(case.plan.poly4d))
            save_crazyswarm_csv(case.plan, out / f"plan_{case.source}_crazyswarm.csv")
    (out / "comparison.json").write_text(json.dumps(rows, indent=2))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=sorted({k for r in rows for k in r}))
    writer.writeheader()
    writer.writerows(rows)
    (out / "comparison.csv").write_text(buf.getvalue())
    nofly.save(out / "nofly.npz")
    # The background is an informed challenge field when one was planned (the paper's figure).
    shown = next((c for c in cases if c.source != "naive"), cases[0])
    # the vehicle challenge's cells are nearly uniform (its wind term lives on the edges): show the paper's field
    field, title = (shown.challenge, "challenge") if shown.variation is None else (shown.paper, "paper challenge")
    plans = [(c.source, c.plan) for c in cases]
    frame = city.TileFrame.of(scene) if scene.crs is not None and "centre_xy" in scene.source else None
    plot_plans(scene, corridor, plans, field, f"{shown.source} {title}", nofly.mask, out,
               local_origin=None if frame is None else frame.centre_xy, place=None if frame is None else frame.label())
    city.export_maps(out, scene, corridor, plans, export or {})


def run(cfg: DictConfig) -> list[dict[str, Any]]:
    """Plan, compare, then write everything into ``cfg.paths.output_dir``; returns the comparison rows."""
    scene, corridor, cases, rows, nofly = compute(cfg)
    out = Path(cfg.paths.output_dir)
    write_outputs(out, scene, corridor, cases, rows, nofly, OmegaConf.to_container(cfg.export, resolve=True))
    table = format_table(rows)
    print(table)
    (out / "comparison.txt").write_text(table + "\n")
    log.info("plans for %s (%s) written to %s", scene.name, ", ".join(c.source for c in cases), out)
    return rows
