"""``python simulate.py``: Lattice-Boltzmann wind over one scene, or a resumable dataset campaign."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from windplan.cfd.campaign import plan_samples, run_campaign, sample_from_result
from windplan.cfd.engines import make_solver
from windplan.cfd.errors import CfdError
from windplan.cfd.inflow import Inflow
from windplan.cfd.schedule import Schedule, flow_through_steps
from windplan.cfd.shards import write_shard
from windplan.cfd.solver import Solver
from windplan.geometry import Scene
from windplan.geometry.scenario import build_scene, osm_load_options

log = logging.getLogger(__name__)


def make_schedule(spec: Mapping[str, Any], scene: Scene, inflow: Inflow) -> Schedule:
    """A named preset, or ``flow_throughs = [total, average_start, average_every]`` for this scene and wind;
    with ``converge`` set, ``flow_throughs`` is ``[cap, shortest start-up, sample interval]``."""
    throughs = spec.get("flow_throughs")
    converge = spec.get("converge")
    if throughs is None:
        if converge is not None:
            raise CfdError("schedule.converge needs schedule.flow_throughs=[cap, shortest start-up, sample interval] "
                           "in flow-through times")
        return Schedule.preset(spec.get("preset", "cpu"))
    units = inflow.lattice_units(scene.dx, scene.extent[2])
    per = flow_through_steps(scene.extent[0], inflow.speed, units)
    return Schedule.from_flow_throughs(*throughs, steps_per_flow_through=per, converge=converge)


def engine_version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def solver_from(cfg: DictConfig) -> Solver:
    engine = cfg.cfd.engine
    return make_solver(engine.name, **OmegaConf.to_container(engine.options, resolve=True))


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run one sample (``scenario``, ``speed``, ``wind_from_deg``) or, with ``campaign`` set, a campaign."""
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    solver = solver_from(cfg)
    if cfg.get("campaign") is not None:
        return _campaign(cfg, solver)
    spec = OmegaConf.to_container(cfg.scenario, resolve=True, throw_on_missing=True)
    scene = build_scene(spec)
    inflow = Inflow(speed=cfg.speed, wind_from_deg=cfg.wind_from_deg, **spec.get("inflow", {}))
    schedule = make_schedule(cfg.schedule, scene, inflow)
    log.info("simulating %s: %s cells, %.2f m/s from %.0f deg, %d steps (%s)", scene.name,
             "x".join(map(str, scene.shape)), inflow.speed, inflow.wind_from_deg, schedule.total_steps,
             solver.name)
    with _step_progress(schedule.total_steps, cfg.progress) as progress:
        result = solver.solve(scene, inflow, schedule, seed=int(cfg.seed), progress=progress)
    diag = result.diagnostics.as_dict()
    (out / "diagnostics.json").write_text(json.dumps(diag, indent=2, default=str))
    if not result.stable:
        raise CfdError(f"the run went unstable ({result.diagnostics.reason}); nothing was written but "
                       f"{out / 'diagnostics.json'}")
    averaging = result.averaging
    if averaging is not None and averaging.converged is False:
        if schedule.converge.on_unconverged == "reject":
            raise CfdError(f"{averaging.reason}; nothing was written but {out / 'diagnostics.json'} "
                           f"(schedule.converge.on_unconverged=reject)")
        log.warning("kept unconverged (flagged in flow.h5): %s", averaging.reason)
    sample = sample_from_result(scene.name, scene.name, result, int(cfg.seed), engine_version(solver.name))
    write_shard(out / "flow.h5", [sample], flow_dtype=cfg.flow_dtype)
    from windplan.cfd.figures import plot_flow_slices

    plot_flow_slices(result.fields, scene, out / "flow.png",
                     title=f"{scene.name}: {inflow.speed:g} m/s from {inflow.wind_from_deg:g}°, {solver.name}")
    errors = ", ".join(f"{c} {e:.1%}" for c, e in averaging.relative_error.items())
    log.info("%s: %d steps at %.1f MLUPS, density drift %.4f; start-up %.1f and averages over %.1f flow-throughs, "
             "sampling errors %s; wrote %s", diag["verdict"], diag["steps"], diag["mlups"], diag["density_drift"],
             averaging.startup_flow_throughs, averaging.averaging_flow_throughs, errors, out / "flow.h5")
    return diag


@dataclass
class CampaignGeometries:
    """A campaign's geometries: id -> scene builder, and per id its inflow options, sample count and (for
    geometries whose wind cannot turn) fixed wind direction [deg]."""

    builders: dict[str, Callable[[], Scene]] = field(default_factory=dict)
    inflows: dict[str, dict] = field(default_factory=dict)
    per_geometry: dict[str, int] = field(default_factory=dict)
    fixed: dict[str, float] = field(default_factory=dict)
    schedules: dict[str, dict] = field(default_factory=dict)  # a section's own schedule keys, over the run's

    def add(self, gid: str, builder: Callable[[], Scene], section: Mapping[str, Any], count: int,
            fixed_direction: float | None = None) -> None:
        if gid in self.builders:
            raise CfdError(f"the campaign names geometry {gid!r} twice")
        self.builders[gid], self.per_geometry[gid] = builder, int(count)
        self.inflows[gid] = dict(section.get("inflow") or {})
        self.schedules[gid] = dict(section.get("schedule") or {})
        if fixed_direction is not None:
            self.fixed[gid] = float(fixed_direction)


@contextmanager
def _step_progress(total: int, enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A tqdm bar over the time steps of one simulation (steps and MLUPS-like rate), or None."""
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc="simulate", unit="step", unit_scale=True) as bar:
        yield lambda step, _: bar.update(step - bar.n)


def campaign_geometries(campaign: Mapping[str, Any]) -> CampaignGeometries:
    """The geometries a campaign config names (sections ``windtunnel``, ``osm``, ``procedural``).

    ``per_geometry`` of the campaign is the default sample count; a section may set its own, and its
    own ``inflow`` and ``schedule`` (keys over the run's ``schedule``, e.g. a converge target per scale).
    """
    geos = CampaignGeometries()
    default_count = campaign.get("per_geometry", 1)
    tunnel = campaign.get("windtunnel")
    if tunnel:
        from windplan.geometry.windtunnel import variant

        for name in tunnel["scenes"]:
            for seed in range(tunnel["variants"]):
                geos.add(f"{name}-v{seed}", lambda n=name, s=seed: variant(n, s, tunnel["dx"], tuple(tunnel["extent"])),
                         tunnel, tunnel.get("per_geometry", default_count),
                         fixed_direction=270.0)  # the fans blow along +x
    osm = campaign.get("osm")
    if osm:
        from windplan.geometry.osm import load_buildings
        from windplan.geometry.tiles import cut_tile, list_tiles

        for file in osm["files"]:
            buildings, report = load_buildings(file, **osm_load_options(osm))
            # step = footprint: tiles that share no building, so a split by tile holds out whole areas
            tiles = list_tiles(buildings, osm["footprint"], step=osm.get("tile_step"),
                               extent=report.extent)[: osm["tiles_per_file"]]
            for (x, y), _, _ in tiles:
                gid = f"{Path(file).name.split('.')[0]}@{x:.0f},{y:.0f}"
                geos.add(gid, lambda b=buildings, r=report, c=(x, y), g=gid:
                         cut_tile(b, r.crs, c, osm["footprint"], osm["dx"], osm["shape"], name=g, report=r, clip=True),
                         osm, osm.get("per_geometry", default_count))
    for group in campaign.get("procedural") or []:
        from windplan.geometry.procedural import parse_geometry_id, procedural_geometry_ids, procedural_scene

        first = int(group.get("first_seed", 0))
        for gid in procedural_geometry_ids(group["families"], range(first, first + group["seeds"]), group["scale"]):
            family, seed, scale = parse_geometry_id(gid)
            geos.add(gid, lambda f=family, k=seed, s=scale: procedural_scene(f, k, s),
                     group, group.get("per_geometry", default_count),
                     fixed_direction=group.get("fixed_direction"))
    if not geos.builders:
        raise CfdError("the campaign names no geometries (give windtunnel, osm and/or procedural)")
    return geos


def _campaign(cfg: DictConfig, solver: Solver) -> dict[str, Any]:
    campaign = OmegaConf.to_container(cfg.campaign, resolve=True)
    geos = campaign_geometries(campaign)
    builders, inflows = geos.builders, geos.inflows
    samples = plan_samples(list(builders), geos.per_geometry, campaign["seed"],
                           tuple(campaign["speed_range"]), fixed_direction=geos.fixed)
    out_dir = Path(campaign["out_dir"])
    schedule_spec = OmegaConf.to_container(cfg.schedule, resolve=True)
    version = engine_version(solver.name)
    total = {"accepted": 0, "rejected": 0, "already_done": 0, "already_rejected": 0, "planned": 0, "shards": []}
    # Inflow options and schedules depend on the geometry: run one geometry kind at a time.
    for kind_ids in _group_by_inflow(builders, inflows, geos.schedules):
        group = [s for s in samples if s.geometry_id in kind_ids]
        first = builders[group[0].geometry_id]()
        inflow = inflows[group[0].geometry_id]
        spec = {**schedule_spec, **geos.schedules[group[0].geometry_id]}
        schedule = make_schedule(spec, first, Inflow(speed=campaign["speed_range"][1], **inflow))
        summary = run_campaign(group, lambda gid: builders[gid](), solver, schedule, out_dir, inflow_options=inflow,
                               shard_size=campaign["shard_size"], flow_dtype=cfg.flow_dtype,
                               part=campaign["part"], parts=campaign["parts"], progress=cfg.progress,
                               engine_version=version)
        for key in ("accepted", "rejected", "already_done", "already_rejected", "planned"):
            total[key] += getattr(summary, key)
        total["shards"] += summary.shards
    log.info("campaign %s part %d/%d: %d accepted, %d rejected now; %d done and %d rejected before; shards in %s",
             campaign["name"], campaign["part"], campaign["parts"], total["accepted"], total["rejected"],
             total["already_done"], total["already_rejected"], out_dir)
    (Path(cfg.paths.output_dir) / "campaign_summary.json").write_text(json.dumps(total, indent=2))
    return total


def _group_by_inflow(builders: Mapping[str, Any], inflows: Mapping[str, dict],
                     schedules: Mapping[str, dict]) -> list[set[str]]:
    """Geometry ids grouped by (inflow options, section schedule), in the campaign's order."""
    groups: dict[str, set[str]] = {}
    for gid in builders:
        key = json.dumps([inflows[gid], schedules[gid]], sort_keys=True)
        groups.setdefault(key, set()).add(gid)
    return list(groups.values())
