"""``python plan.py``: wind-aware plans for a scenario from surrogate, CFD or flow-naive costs.

``challenge=paper`` (the default) plans on the paper's challenge (Eq. 1); ``challenge=vehicle``
on the vehicle-aware challenge of ``conf/vehicle`` (:mod:`windplan.challenge.vehicle`, a cell
cost and a per-edge term, with the calibration it names). What each source plans on is
:meth:`windplan.challenge.spec.ChallengeSpec.source_cost`'s rule (the flow-naive plan is the
paper's, ``w1 = w4 = 0``, under either); every source is planned and judged by
:func:`windplan.planning.sources.plan_source`: on the **CFD** field of the selected challenge
when one is available, its path cost there and its regret against the CFD-optimal path.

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

from windplan.cfd.inflow import Inflow
from windplan.challenge import NoFlyZone, no_fly_zone
from windplan.challenge.spec import ChallengeSpec
from windplan.conventions import cell_centres
from windplan.geometry import Box, Scene
from windplan.geometry.frame import TileFrame, tile_frame
from windplan.geometry.scenario import build_scene, corridor_of
from windplan.planning import PlanningError, Provenance, check_endpoint, pack_poly4d
from windplan.planning.sources import Judge, SourcePlan, plan_source
from windplan.tasks import city
from windplan.tasks.cli import config_number
from windplan.tasks.scenario import scenario_option
from windplan.tasks.winds import PlanTaskError, cfd_flow, surrogate_flow

log = logging.getLogger(__name__)

SOURCES = ("surrogate", "cfd", "naive")
__all__ = ["SOURCES", "PlanResult", "PlanTaskError", "challenge_spec", "compute", "run"]


@dataclass(frozen=True)
class PlanResult:
    """Everything ``plan.py`` writes: the scene, its corridor and tile frame (or None), one planned and
    judged source each (:class:`~windplan.planning.sources.SourcePlan`) and the no-fly map."""

    scene: Scene
    corridor: Box | None
    frame: TileFrame | None
    plans: list[SourcePlan]
    nofly: NoFlyZone

    @property
    def rows(self) -> list[dict[str, Any]]:
        return [p.row for p in self.plans]


def challenge_spec(cfg: DictConfig) -> ChallengeSpec:
    """The ``challenge`` config group (with ``vehicle``) as a :class:`ChallengeSpec`; PlanTaskError names a bad entry."""
    challenge = OmegaConf.to_container(cfg.challenge, resolve=True)
    vehicle = OmegaConf.to_container(cfg.vehicle, resolve=True) if challenge.get("name") == "vehicle" else None
    try:
        return ChallengeSpec.from_config(challenge, vehicle)
    except ValueError as exc:
        raise PlanTaskError(str(exc)) from None


def selected_sources(cfg: DictConfig) -> list[str]:
    """``compare=true``: all three; ``source=X``: X; neither: the shipped default, surrogate and naive."""
    if cfg.compare:
        return list(SOURCES)
    if cfg.source is None:
        return ["surrogate", "naive"]
    if cfg.source not in SOURCES:
        raise PlanTaskError(f"unknown source {cfg.source!r}; choose one of {SOURCES} or compare=true")
    return [cfg.source]


def _endpoint(value: Any, name: str, scene: Scene, corridor: Box | None) -> tuple[float, float, float]:
    """Check a start or goal before any field is computed, with the planner's own checks."""
    if value is None:
        raise PlanTaskError(f"{name} is not set: give {name}=[x,y,z] in metres")
    try:
        p, _ = check_endpoint(name, list(value), scene.occupancy, dx=scene.dx, origin=scene.origin, corridor=corridor)
    except PlanningError as exc:
        raise PlanTaskError(str(exc)) from None
    return (float(p[0]), float(p[1]), float(p[2]))


def _mission(cfg: DictConfig, spec: dict[str, Any], scene: Scene, frame: TileFrame | None
             ) -> tuple[Box | None, tuple[float, float, float], tuple[float, float, float]]:
    """Corridor, start and goal: of a map tile in tile-local metres or lon/lat (or its defaults), else in metres."""
    if frame is None:
        for name in ("start_lonlat", "goal_lonlat"):
            if cfg.get(name) is not None:
                raise PlanTaskError(f"{name} needs a map tile; scene {scene.name} has no CRS: give start / goal in metres")
        corridor = corridor_of(spec)
        return corridor, _endpoint(cfg.start, "start", scene, corridor), _endpoint(cfg.goal, "goal", scene, corridor)
    try:
        corridor = city.corridor(spec, scene, frame)
        given = {k: cfg.get(k) for k in ("start", "goal", "start_lonlat", "goal_lonlat")}
        start, goal, _ = city.endpoints(spec, scene, corridor, float(cfg.planner.clearance_m), given)
    except city.CityRequestError as exc:
        raise PlanTaskError(str(exc)) from None
    return corridor, start, goal


def _winds(cfg: DictConfig, sources: list[str], scene: Scene, speed: float, wind_from: float
           ) -> tuple[dict[str, np.ndarray | None], np.ndarray | None]:
    """The wind of every selected source, and the CFD wind the plans are judged on (None: not judged)."""
    cfd = None
    if "cfd" in sources or cfg.judge_on_cfd:
        try:
            cfd = cfd_flow(cfg.cfd_flow, scene, speed, wind_from, scenario_option=scenario_option(cfg))
        except PlanTaskError as exc:
            if "cfd" in sources:
                raise
            log.warning("plans are not judged on the CFD field: %s", exc)
    flows: dict[str, np.ndarray | None] = {"cfd": cfd, "naive": None}
    if "surrogate" in sources:
        flows["surrogate"] = surrogate_flow(cfg.checkpoint, scene, speed, wind_from, scenario=cfg.scenario.name,
                                            train_recipe=cfg.scenario.get("checkpoint_train"))
    return {s: flows[s] for s in sources}, cfd


def compute(cfg: DictConfig) -> PlanResult:
    """Plan every selected source and judge it on the CFD field; writes nothing."""
    speed = config_number(cfg.speed, "speed", minimum=0, unit="m/s", error=PlanTaskError)
    wind_from = config_number(cfg.wind_from_deg, "wind_from_deg", unit="deg", error=PlanTaskError)
    spec = OmegaConf.to_container(cfg.scenario, resolve=True, throw_on_missing=True)
    scene = build_scene(spec)
    frame = tile_frame(scene)
    corridor, start, goal = _mission(cfg, spec, scene, frame)
    chosen = challenge_spec(cfg)
    planner = OmegaConf.to_container(cfg.planner, resolve=True)
    flows, cfd = _winds(cfg, selected_sources(cfg), scene, speed, wind_from)
    # The gusts' length scale comes from the scenario's inlet turbulence (the CFD is made with it).
    gusts = Inflow(speed, **spec.get("inflow", {})).turbulence_length(cell_centres(scene.shape[2], scene.dx))
    costs = []
    for source, flow in flows.items():
        try:
            costs.append(chosen.source_cost(source, flow, scene, planner["v_max"], gusts))
        except ValueError as exc:
            raise PlanTaskError(f"the {source} field cannot make a challenge field: {exc}") from exc
    judge = None if cfd is None else Judge(*chosen.field(cfd, scene, planner["v_max"], gusts), scene,
                                           planner["clearance_m"])
    # fly.py scores every plan on the CFD field with the informed weights and reads the wind from cfd_flow.
    record = Provenance(
        scenario=scene.name, scenario_option=scenario_option(cfg), speed=speed, wind_from_deg=wind_from,
        informed_weights=chosen.informed, cfd_flow=str(Path(cfg.cfd_flow).resolve()),
        vehicle=None if chosen.calibration is None else chosen.calibration.vehicle,
        calibration=None if chosen.calibration is None else str(Path(cfg.challenge.calibration).resolve()),
        crs=None if frame is None else frame.crs, tile_centre_xy=None if frame is None else frame.centre_xy,
        tile_centre_lonlat=None if frame is None else frame.centre_lonlat)
    plans = []
    for cost in costs:
        checkpoint = str(cfg.checkpoint) if cost.source == "surrogate" else None
        try:
            plans.append(plan_source(cost, scene, start, goal, corridor=corridor, planner=planner,
                                     provenance=record.with_(checkpoint=checkpoint), judge=judge))
        except PlanningError as exc:
            raise PlanTaskError(f"{cost.source} plan: {exc}") from exc
    nofly = no_fly_zone(np.maximum.reduce([c.paper for c in costs]), scene.occupancy, dx=scene.dx, origin=scene.origin,
                        quantile=cfg.challenge.no_fly_quantile,
                        meta={"scenario": scene.name, "sources": [c.source for c in costs],
                              "rule": "max over sources of the challenge, above the quantile over fluid cells"})
    return PlanResult(scene, corridor, frame, plans, nofly)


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


def write_outputs(out: Path, result: PlanResult, export: dict[str, Any] | None = None) -> None:
    """Plan files per source, the comparison, the no-fly map, the figures, and for map tiles the
    GeoJSON and ground-station missions (``export``: firmware, land, ground_altitude_m)."""
    from windplan.flight.crazyswarm import save_crazyswarm_csv
    from windplan.planning.figures import plot_plans

    out.mkdir(parents=True, exist_ok=True)
    for p in result.plans:
        name = p.cost.source
        p.plan.save_json(out / f"plan_{name}.json")
        p.plan.save_csv(out / f"plan_{name}.csv")
        if p.plan.poly4d:  # Crazyflie trajectory memory, ready to upload; the same pieces for Crazyswarm2
            (out / f"plan_{name}.poly4d").write_bytes(pack_poly4d(p.plan.poly4d))
            save_crazyswarm_csv(p.plan, out / f"plan_{name}_crazyswarm.csv")
    rows = result.rows
    (out / "comparison.json").write_text(json.dumps(rows, indent=2))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=sorted({k for r in rows for k in r}))
    writer.writeheader()
    writer.writerows(rows)
    (out / "comparison.csv").write_text(buf.getvalue())
    result.nofly.save(out / "nofly.npz")
    # The background is an informed challenge field when one was planned (the paper's figure).
    shown = next((p.cost for p in result.plans if p.cost.source != "naive"), result.plans[0].cost)
    # the vehicle challenge's cells are nearly uniform (its wind term lives on the edges): show the paper's field
    field, title = (shown.cost, "challenge") if shown.variation is None else (shown.paper, "paper challenge")
    plans = [(p.cost.source, p.plan) for p in result.plans]
    frame = result.frame
    plot_plans(result.scene, result.corridor, plans, field, f"{shown.source} {title}", result.nofly.mask, out,
               local_origin=None if frame is None else frame.centre_xy, place=None if frame is None else frame.label())
    city.export_maps(out, result.scene, result.corridor, plans, export or {})


def run(cfg: DictConfig) -> list[dict[str, Any]]:
    """Plan, compare, then write everything into ``cfg.paths.output_dir``; returns the comparison rows."""
    result = compute(cfg)
    out = Path(cfg.paths.output_dir)
    write_outputs(out, result, OmegaConf.to_container(cfg.export, resolve=True))
    table = format_table(result.rows)
    print(table)
    (out / "comparison.txt").write_text(table + "\n")
    log.info("plans for %s (%s) written to %s", result.scene.name, ", ".join(p.cost.source for p in result.plans), out)
    return result.rows
