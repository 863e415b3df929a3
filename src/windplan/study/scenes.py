"""The scenes a study flies in: each with its CFD wind and its scenario's planner settings, and the scene sets.

A scene is named by a ``conf/scenario`` name (``scenario1``) or a procedural geometry id
``<family>-tunnel-s<seed>`` (:func:`windplan.geometry.procedural.parse_geometry_id`); the task
layer turns the name into a :class:`SceneConfig` (the scenario's config as plain data) and this
module builds the scene and reads its CFD wind (:func:`load_scene`).

Scene sets (:data:`SCENE_SETS`) name the scenes a protocol uses. A set used to calibrate must
never be studied: the study's held-out scenes are the paper's two scenarios and procedural
scenes of families the surrogate never trained on; the calibration's are procedural scenes of
its training families with seeds no study uses.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windplan.cfd.flows import inflow_length, read_flow
from windplan.geometry import Box, Scene
from windplan.geometry.scenario import build_scene, corridor_of
from windplan.study.errors import StudyError

#: Named scene sets: ``study`` (held out from the surrogate and the calibration) and ``calibration``.
SCENE_SETS: dict[str, tuple[str, ...]] = {
    "study": ("scenario1", "scenario2", "courtyards-tunnel-s1000", "staggered-tunnel-s1000"),
    "calibration": ("blocks-tunnel-s2000", "towers-tunnel-s2000", "canyons-tunnel-s2000", "cylinders-tunnel-s2000",
                    "mixed-tunnel-s2000"),
}

Mission = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class SceneConfig:
    """A study scene's configuration as plain data (what ``plan.py`` would compose for it).

    Attributes
    ----------
    name
        The study's name of the scene (a ``conf/scenario`` name or a procedural geometry id).
    scenario
        The scenario config (``kind``, geometry, ``corridor``, ``speed``, ``wind_from_deg``,
        ``start`` / ``goal``, ``proximity_sigma_m``, ...).
    planner
        :func:`~windplan.planning.plan_flight`'s settings for the scene (``conf/planner``).
    checkpoint
        The scenario's surrogate checkpoint, or None.
    """

    name: str
    scenario: Mapping[str, Any]
    planner: Mapping[str, Any]
    checkpoint: str | None = None


@dataclass(frozen=True)
class StudyScene:
    """A scene with its CFD wind and the planner settings of its scenario."""

    name: str
    scene: Scene
    corridor: Box | None
    cfd: np.ndarray  # (4, nx, ny, nz) u, v, w [m/s], k [m^2/s^2]
    speed: float
    wind_from_deg: float
    planner: dict[str, Any]
    default_mission: Mission | None
    checkpoint: str | None
    sigma_m: float  # [m] the paper challenge's proximity kernel of the scenario
    inflow_length_m: np.ndarray | None = None  # (nz,) the CFD inlet's turbulence length [m] (gusts); None: laminar


def flow_path(name: str, flows_dir: Path, data_dir: Path) -> Path:
    """Where a scene's CFD wind is read: ``data/flows/<name>.h5`` if shipped, else ``flows_dir/<name>.h5``."""
    shipped = data_dir / "flows" / f"{name}.h5"
    return shipped if shipped.exists() else flows_dir / f"{name}.h5"


def load_scene(config: SceneConfig, flows_dir: Path, data_dir: Path) -> StudyScene:
    """A study scene with its CFD wind; a scene without one is a one-line :class:`StudyError`."""
    name, sc = config.name, config.scenario
    scene = build_scene(sc)
    path = flow_path(name, flows_dir, data_dir)
    if not path.exists():
        raise StudyError(f"scene {name} has no CFD wind at {path}: make it with `python bench/flight_study.py flows "
                         f"--scenes {name} --flows {flows_dir}`")
    try:
        flow = read_flow(path, against=f"scene {name}", grid=scene.shape, dx=scene.dx, speed=sc["speed"],
                         wind_from_deg=sc["wind_from_deg"], occupancy=scene.occupancy)
    except ValueError as exc:
        raise StudyError(str(exc)) from None
    mission = None
    if sc.get("start") is not None and sc.get("goal") is not None:
        mission = (tuple(map(float, sc["start"])), tuple(map(float, sc["goal"])))
    return StudyScene(name, scene, corridor_of(sc), np.asarray(flow.fields, np.float64), float(sc["speed"]),
                      float(sc["wind_from_deg"]), dict(config.planner), mission, config.checkpoint,
                      float(sc["proximity_sigma_m"]), inflow_length(flow))


@dataclass(frozen=True)
class StudyRequest:
    """What ``bench/flight_study.py`` asks for (its command line as plain data).

    ``command`` is ``study``, ``calibrate`` or ``flows``; ``scenes`` None means the command's
    scene set (:data:`SCENE_SETS`); ``missions`` random missions per scene; ``default_trials``
    flights of a scenario's own mission; ``vehicle`` a ``conf/vehicle`` name; ``calibration``
    the calibration file (None: ``data/calibration/<vehicle>.json``); ``checkpoint`` the
    surrogate of the ``vehicle_surrogate`` plans (None: each scenario's); ``flows`` the folder
    of the procedural scenes' CFD winds; ``out`` the output folder.
    """

    command: str
    out: Path
    flows: Path
    scenes: tuple[str, ...] | None = None
    missions: int = 40
    seed: int = 0
    workers: int = 2
    default_trials: int = 3
    vehicle: str = "crazyflie_brushless"
    calibration: Path | None = None
    checkpoint: str | None = None
