"""The flight study's task: scene configs composed from ``conf/``, then :mod:`windplan.study` runs it.

``bench/flight_study.py`` hands its command line over as a :class:`~windplan.study.StudyRequest`
and calls :func:`run`:

* ``study``: the paired study (:func:`windplan.study.run_study`) on the held-out scenes, its
  summary (``summary.json``), tables (``study.md``) and figure (``study.png``);
* ``calibrate``: the calibration of the vehicle-aware challenge on the training scenes
  (:func:`windplan.study.calibrate`), their CFD made first where missing, written to
  ``data/calibration/<vehicle>.json``;
* ``flows``: ``simulate.py``'s CFD wind of every procedural scene of both sets that has none yet.

A study scene is a ``conf/scenario`` name or a procedural geometry id ``<family>-tunnel-s<seed>``;
its config is what ``plan.py`` would compose for it (scenario, planner, checkpoint, the paper's
weights at its proximity width).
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
from windplan.challenge.vehicle import VehicleModel, load_calibration
from windplan.challenge.weights import ChallengeWeights
from windplan.geometry.errors import GeometryError
from windplan.geometry.procedural import parse_geometry_id
from windplan.study import (
    GRID,
    SCENE_SETS,
    SceneConfig,
    StudyError,
    StudyRequest,
    StudyScene,
    calibrate,
    flow_path,
    markdown,
    plot_study,
    run_study,
    scene_groups,
    summarise_study,
)
from windplan.tasks import compose, conf_dir
from windplan.tasks.plan import challenge_spec
from windplan.tasks.winds import PlanTaskError, surrogate_flow

log = logging.getLogger(__name__)

def _overrides(name: str) -> list[str]:
    """The ``plan`` overrides that select a study scene (StudyError: neither a scenario nor a tunnel layout)."""
    if (conf_dir() / "scenario" / f"{name}.yaml").exists():
        return [f"scenario={name}"]
    try:
        family, seed, scale = parse_geometry_id(name)
    except GeometryError as exc:
        raise StudyError(f"unknown study scene {name!r}: neither a conf/scenario name nor {exc}") from None
    if scale != "tunnel":
        raise StudyError(f"study scene {name!r}: only tunnel-scale procedural scenes have a tunnel corridor")
    return ["scenario=procedural", f"scenario.family={family}", f"scenario.seed={seed}"]


def scene_config(name: str, data_dir: Path) -> SceneConfig:
    """The config of a study scene, composed as ``plan.py`` would compose it."""
    cfg = compose("plan", [*_overrides(name), f"paths.data_dir={data_dir}"])
    return SceneConfig(name, OmegaConf.to_container(cfg.scenario, resolve=True),
                       OmegaConf.to_container(cfg.planner, resolve=True), cfg.checkpoint)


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
    """CFD wind of every procedural scene of ``names`` without one (simulate.py's default schedule)."""
    from windplan.tasks.simulate import run as simulate

    flows.mkdir(parents=True, exist_ok=True)
    for name in names:
        target = flow_path(name, flows, data_dir)
        if target.exists():
            print(f"{name}: {target} exists")
            continue
        family, seed, _ = parse_geometry_id(name)
        run_dir = flows / f".run-{name}"
        cfg = compose("simulate", ["scenario=procedural", f"scenario.family={family}", f"scenario.seed={seed}",
                                   "cfd.engine.options.threads=1", f"paths.output_dir={run_dir}", "progress=false"])
        t0 = time.perf_counter()
        simulate(cfg)
        os.replace(run_dir / "flow.h5", target)
        shutil.rmtree(run_dir)
        print(f"{name}: {target} in {time.perf_counter() - t0:.0f} s")


def _data_dir() -> Path:
    return conf_dir().parent / "data"


def _calibration_file(request: StudyRequest) -> Path:
    return request.calibration or _data_dir() / "calibration" / f"{request.vehicle}.json"


def study(request: StudyRequest) -> dict[str, Any]:
    """The paired study of ``request`` (module docstring); returns its summary."""
    try:
        spec = ChallengeSpec("vehicle", paper_weights(), load_calibration(_calibration_file(request),
                                                                          vehicle_model(request.vehicle)))
    except ValueError as exc:
        raise StudyError(str(exc)) from None
    names = list(request.scenes or SCENE_SETS["study"])
    data = _data_dir()
    t0 = time.perf_counter()
    records = run_study([scene_config(n, data) for n in names], request.out, spec=spec, missions=request.missions,
                        seed=request.seed, workers=request.workers, flows_dir=request.flows, data_dir=data,
                        surrogate=surrogate_of(request.checkpoint), checkpoint=request.checkpoint,
                        default_trials=request.default_trials)
    groups = scene_groups(names)
    summary = summarise_study(records, groups)
    calibration = spec.calibration.provenance if spec.calibration else None
    (request.out / "summary.json").write_text(json.dumps({"summary": summary, "calibration": calibration}, indent=1))
    table = markdown(summary)
    (request.out / "study.md").write_text(table + "\n")
    plot_study(records, {k: v for k, v in groups.items() if k in ("held-out procedural", "scenario1", "scenario2")}
               or groups, request.out / "study.png")
    print(table)
    print(f"\n{len(records)} missions in {request.out} ({time.perf_counter() - t0:.0f} s this run)")
    return summary


def calibration(request: StudyRequest) -> dict[str, Any]:
    """The calibration of ``request`` (module docstring), written to the calibration file; returns its provenance."""
    vehicle = vehicle_model(request.vehicle)
    t0 = time.perf_counter()
    names = list(request.scenes or SCENE_SETS["calibration"])
    data = _data_dir()
    # the fit's data: the training scenes' CFD, made where missing
    make_flows([n for n in names if not (conf_dir() / "scenario" / f"{n}.yaml").exists()], request.flows, data)
    fitted, table = calibrate([scene_config(n, data) for n in names], request.out, vehicle=vehicle,
                              informed=paper_weights(), grid=GRID, missions=request.missions, seed=request.seed,
                              workers=request.workers, flows_dir=request.flows, data_dir=data)
    target = _calibration_file(request)
    fitted.save(target)
    for row in sorted(table, key=lambda t: t["displacement_ratio"]):
        print(f"{row['coefficients']}: displacement x{row['displacement_ratio']:.3f}, win {100 * row['win_rate']:.0f} %, "
              f"time x{row['flight_time_ratio']:.2f}, contacts {row['contacts']} (naive {row['naive_contacts']})")
    print(f"best: {fitted.coefficients.as_dict()} -> {target} ({time.perf_counter() - t0:.0f} s)")
    return fitted.provenance


def run(request: StudyRequest) -> Any:
    """Serve ``request.command`` (``study``, ``calibrate`` or ``flows``)."""
    if request.command == "flows":
        names = request.scenes or [*SCENE_SETS["study"], *SCENE_SETS["calibration"]]
        return make_flows(list(names), request.flows, _data_dir())
    return {"study": study, "calibrate": calibration}[request.command](request)
