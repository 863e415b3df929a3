"""The flight study's task: the protocol and scene configs composed from ``conf/``, then :mod:`windplan.study` runs it.

``bench/flight_study.py`` hands its command line over as a :class:`~windplan.study.StudyRequest`
and calls :func:`run`:

* ``study``: the paired study (:func:`windplan.study.run_study`) of a scene set of the protocol
  (``conf/study.yaml``; ``development`` by default) or of given scenes, its summary
  (``summary.json``), tables (``study.md``) and figure (``study.png``);
* ``calibrate``: the calibration of the vehicle-aware challenge on a calibration set
  (:func:`windplan.study.calibrate`, its grid from the protocol), their CFD made first where
  missing, written to ``data/calibration/<vehicle>.json``;
* ``flows``: ``simulate.py``'s converged CFD wind of every scene of the sets (or of given scenes)
  that has none yet.

A study scene is a ``conf/scenario`` name, a procedural geometry id ``<family>-tunnel-s<seed>`` or
a map tile ``<extract>@<x>,<y>@<wind from>``; its config is what ``plan.py`` would compose for it
(scenario, planner, checkpoint, the paper's weights at its proximity width), a tile's with the
default city corridor in world metres. The protocol's rules (:func:`windplan.study.check_protocol`)
are checked before anything runs.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from windplan.challenge.spec import ChallengeSpec
from windplan.challenge.vehicle import Calibration, VehicleCoefficients, VehicleModel, load_calibration
from windplan.challenge.weights import ChallengeWeights
from windplan.geometry.errors import GeometryError
from windplan.geometry.frame import tile_frame
from windplan.geometry.procedural import parse_geometry_id
from windplan.geometry.scenario import build_scene
from windplan.study import (
    LABELS,
    MISSION_LABELS,
    SceneConfig,
    SceneSet,
    StudyError,
    StudyRequest,
    StudyScene,
    calibrate,
    check_protocol,
    flow_path,
    markdown,
    plot_study,
    run_study,
    scene_groups,
    summarise_study,
)
from windplan.tasks import city, compose, conf_dir
from windplan.tasks.plan import challenge_spec
from windplan.tasks.winds import PlanTaskError, surrogate_flow

log = logging.getLogger(__name__)

#: The vehicle of a study or calibration whose set names none.
DEFAULT_VEHICLE = "crazyflie_brushless"


# --- the protocol ----------------------------------------------------------------------------
def protocol() -> tuple[dict[str, SceneSet], dict[str, Any]]:
    """The scene sets of ``conf/study.yaml`` and the rest of it (perturbations, flows, tiles) as plain data."""
    cfg = OmegaConf.to_container(compose("study"), resolve=True)
    sets = {}
    for name, spec in cfg.pop("sets").items():
        sets[name] = SceneSet(name, spec["role"], tuple(spec["scenes"]), int(spec["missions"]), int(spec["seed"]),
                              spec.get("vehicle"), spec.get("grid"), spec.get("base"),
                              None if spec.get("plans") is None else tuple(spec["plans"]))
    return sets, cfg


def parse_tile_id(name: str) -> tuple[str, float, float, float] | None:
    """``(extract, x, y, wind_from_deg)`` of a map-tile scene id ``<extract>@<x>,<y>@<wind from>``, None for another name."""
    parts = name.split("@")
    if len(parts) != 3:
        return None
    try:
        x, y = (float(v) for v in parts[1].split(","))
        return parts[0], x, y, float(parts[2])
    except ValueError:
        raise StudyError(f"map-tile scene {name!r}: write <extract>@<x>,<y>@<wind from [deg]>, e.g. "
                         f"helsinki_centre@386124,6672001@270") from None


def _overrides(name: str, tiles: dict[str, Any]) -> list[str]:
    """The ``plan`` overrides that select a study scene (StudyError: no scenario, tunnel layout or map tile)."""
    if (conf_dir() / "scenario" / f"{name}.yaml").exists():
        return [f"scenario={name}"]
    tile = parse_tile_id(name)
    if tile is not None:
        extract, x, y, wind_from = tile
        if extract not in tiles["extracts"]:
            raise StudyError(f"map-tile scene {name!r}: unknown extract {extract!r}; known: {sorted(tiles['extracts'])}")
        shape = ",".join(str(int(v)) for v in tiles["shape"])
        return [f"scenario={tiles['extracts'][extract]}", f"scenario.centre=[{x:.0f},{y:.0f}]",
                f"scenario.footprint={tiles['footprint']}", f"scenario.shape=[{shape}]", f"scenario.name='{name}'",
                f"scenario.wind_from_deg={wind_from:g}", f"scenario.speed={tiles['speed']}"]
    try:
        family, seed, scale = parse_geometry_id(name)
    except GeometryError as exc:
        raise StudyError(f"unknown study scene {name!r}: neither a conf/scenario name, a map tile "
                         f"<extract>@<x>,<y>@<wind from> nor {exc}") from None
    if scale != "tunnel":
        raise StudyError(f"study scene {name!r}: only tunnel-scale procedural scenes have a tunnel corridor")
    return ["scenario=procedural", f"scenario.family={family}", f"scenario.seed={seed}"]


def scene_config(name: str, data_dir: Path) -> SceneConfig:
    """The config of a study scene, composed as ``plan.py`` would compose it (a map tile's corridor in world metres)."""
    _, rest = protocol()
    cfg = compose("plan", [*_overrides(name, rest["tiles"]), f"paths.data_dir={data_dir}"])
    scenario = OmegaConf.to_container(cfg.scenario, resolve=True)
    if parse_tile_id(name) is not None:
        scene = build_scene(scenario)
        try:
            box = city.corridor(scenario, scene, tile_frame(scene))
        except city.CityRequestError as exc:
            raise StudyError(f"scene {name}: {exc}") from None
        scenario = scenario | {"corridor": {"lo": list(box.lo), "hi": list(box.hi)}, "start": None, "goal": None}
    return SceneConfig(name, scenario, OmegaConf.to_container(cfg.planner, resolve=True), cfg.checkpoint)


def paper_weights() -> ChallengeWeights:
    """The paper's informed weights of ``conf/challenge/paper.yaml`` (each scene applies its own proximity width)."""
    return challenge_spec(compose("plan")).informed


def vehicle_model(name: str) -> VehicleModel:
    """The vehicle of ``conf/vehicle/<name>.yaml`` (StudyError: no such vehicle or a bad one)."""
    if not (conf_dir() / "vehicle" / f"{name}.yaml").exists():
        raise StudyError(f"unknown vehicle {name!r}: no {conf_dir() / 'vehicle' / f'{name}.yaml'}")
    try:
        return VehicleModel.from_dict(OmegaConf.to_container(compose("plan", [f"vehicle={name}"]).vehicle,
                                                             resolve=True))
    except ValueError as exc:
        raise StudyError(str(exc)) from None


def surrogate_of(checkpoint: str | None) -> Callable[[StudyScene], np.ndarray]:
    """The surrogate's wind of a study scene from ``checkpoint`` (None: the scene's own checkpoint)."""

    def wind(scene: StudyScene) -> np.ndarray:
        try:
            return np.asarray(surrogate_flow(checkpoint or scene.checkpoint, scene.scene, scene.speed,
                                             scene.wind_from_deg, scenario=scene.name), np.float64)
        except PlanTaskError as exc:
            raise StudyError(str(exc)) from None

    return wind


def make_flows(names: Sequence[str], flows: Path, data_dir: Path) -> None:
    """Converged CFD wind (``conf/study.yaml`` ``flows``) of every procedural scene and map tile of ``names`` without one."""
    from windplan.tasks.simulate import run as simulate

    _, rest = protocol()
    flows.mkdir(parents=True, exist_ok=True)
    for name in names:
        target = flow_path(name, flows, data_dir)
        if target.exists() or (conf_dir() / "scenario" / f"{name}.yaml").exists():
            print(f"{name}: {target if target.exists() else 'a scenario'} exists")
            continue
        scale = "city" if parse_tile_id(name) is not None else "tunnel"
        run_dir = flows / (".run-" + name.replace("@", "_").replace(",", "_"))
        cfg = compose("simulate", [*_overrides(name, rest["tiles"]), *rest["flows"][scale],
                                   "cfd.engine.options.threads=1", f"paths.output_dir={run_dir}", "progress=false"])
        t0 = time.perf_counter()
        simulate(cfg)
        os.replace(run_dir / "flow.h5", target)
        shutil.rmtree(run_dir)
        print(f"{name}: {target} in {time.perf_counter() - t0:.0f} s")


def _data_dir() -> Path:
    return conf_dir().parent / "data"


def _calibration_file(request: StudyRequest, vehicle: str) -> Path:
    return request.calibration or _data_dir() / "calibration" / f"{vehicle}.json"


def resolve(request: StudyRequest, default_set: str) -> tuple[SceneSet | None, tuple[str, ...], int, int, str,
                                                              dict[str, Any]]:
    """The set, scenes, missions, seed and vehicle a request asks for, the protocol checked (StudyError)."""
    sets, rest = protocol()
    if request.scene_set is not None and request.scene_set not in sets:
        raise StudyError(f"unknown scene set {request.scene_set!r}; conf/study.yaml has {sorted(sets)}")
    chosen = sets[request.scene_set] if request.scene_set else (None if request.scenes else sets[default_set])
    scenes = tuple(request.scenes) if request.scenes else chosen.scenes
    missions = request.missions if request.missions is not None else (chosen.missions if chosen else 40)
    seed = request.seed if request.seed is not None else (chosen.seed if chosen else 0)
    vehicle = request.vehicle or (chosen.vehicle if chosen else None) or DEFAULT_VEHICLE
    check_protocol(request.command, scenes, sets, chosen, missions, seed)
    return chosen, scenes, missions, seed, vehicle, rest


def study(request: StudyRequest) -> dict[str, Any]:
    """The paired study of ``request`` (module docstring); returns its summary."""
    chosen, names, missions, seed, vehicle, rest = resolve(request, "development")
    data = _data_dir()
    configs = [scene_config(n, data) for n in names]
    try:
        calibration = load_calibration(_calibration_file(request, vehicle), vehicle_model(vehicle))
        for config in configs:
            calibration.check_scale(float(config.scenario["dx"]))
    except ValueError as exc:
        raise StudyError(str(exc)) from None
    spec = ChallengeSpec("vehicle", paper_weights(), calibration)
    labels = tuple(request.plans or (chosen.plans if chosen and chosen.plans else ())) or tuple(
        label for label in LABELS if label not in MISSION_LABELS)
    unknown = sorted(set(labels) - set(LABELS))
    if unknown:
        raise StudyError(f"unknown plans {unknown}; choose from {list(LABELS)}")
    perturbations = tuple(rest["perturbations"]) if request.perturbations == ("protocol",) else request.perturbations
    t0 = time.perf_counter()
    records = run_study(configs, request.out, spec=spec, missions=missions, seed=seed, workers=request.workers,
                        flows_dir=request.flows, data_dir=data, surrogate=surrogate_of(request.checkpoint),
                        checkpoint=request.checkpoint, default_trials=request.default_trials,
                        labels=("naive", *[label for label in labels if label != "naive"]),
                        perturbations=perturbations,
                        scene_set=None if chosen is None else {"name": chosen.name, "role": chosen.role})
    groups = scene_groups(list(names))
    summary = summarise_study(records, groups)
    (request.out / "summary.json").write_text(json.dumps({"summary": summary, "calibration": calibration.provenance,
                                                          "scene_set": None if chosen is None else chosen.name,
                                                          "role": None if chosen is None else chosen.role},
                                                         indent=1))
    title = (f"Scene set {chosen.name!r} ({chosen.role}), " if chosen else "Scenes ") + \
        f"{missions} missions each, mission seed {seed}, vehicle {vehicle}\n\n"
    table = title + markdown(summary)
    (request.out / "study.md").write_text(table + "\n")
    shown = {k: v for k, v in groups.items() if k not in names or len(groups) <= 3}
    plot_study(records, shown or groups, request.out / "study.png")
    print(table)
    print(f"\n{len(records)} missions in {request.out} ({time.perf_counter() - t0:.0f} s this run)")
    return summary


def calibration(request: StudyRequest) -> dict[str, Any]:
    """The calibration of ``request`` (module docstring), written to the calibration file; returns its provenance."""
    chosen, names, missions, seed, vehicle_name, _ = resolve(request, "calibration")
    if chosen is None or chosen.grid is None:
        raise StudyError("a calibration needs a calibration set of conf/study.yaml (its grid): give --set <name>")
    vehicle = vehicle_model(vehicle_name)
    t0 = time.perf_counter()
    data = _data_dir()
    make_flows(names, request.flows, data)  # the fit's data: the training scenes' CFD, made where missing
    base = VehicleCoefficients(**(chosen.base or {}))
    fitted, table = calibrate([scene_config(n, data) for n in names], request.out, vehicle=vehicle,
                              informed=paper_weights(), grid=chosen.grid, missions=missions, seed=seed,
                              workers=request.workers, flows_dir=request.flows, data_dir=data, base=base)
    fitted = Calibration(fitted.vehicle, fitted.coefficients, fitted.provenance | {"scene_set": chosen.name})
    target = _calibration_file(request, vehicle_name)
    fitted.save(target)
    for row in sorted(table, key=lambda t: t["displacement_ratio"]):
        print(f"{row['coefficients']}: displacement x{row['displacement_ratio']:.3f}, win {100 * row['win_rate']:.0f} %, "
              f"time x{row['flight_time_ratio']:.2f}, |omega| x{row['angular_velocity_ratio']:.2f}, contacts "
              f"{row['contacts']} (naive {row['naive_contacts']}), fail-safes {row['failed']} ({row['naive_failed']})")
    print(f"best: {fitted.coefficients.as_dict()} -> {target} ({time.perf_counter() - t0:.0f} s)")
    return fitted.provenance


def run(request: StudyRequest) -> Any:
    """Serve ``request.command`` (``study``, ``calibrate`` or ``flows``)."""
    if request.command == "flows":
        sets, _ = protocol()
        if request.scenes:
            names = list(request.scenes)
        elif request.scene_set:
            if request.scene_set not in sets:
                raise StudyError(f"unknown scene set {request.scene_set!r}; conf/study.yaml has {sorted(sets)}")
            names = list(sets[request.scene_set].scenes)
        else:
            names = list(dict.fromkeys(n for s in sets.values() for n in s.scenes))
        return make_flows(names, request.flows, _data_dir())
    return {"study": study, "calibrate": calibration}[request.command](request)
