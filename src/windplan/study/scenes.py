"""The scenes a study flies in: each with its CFD wind and its scenario's planner settings, and the scene sets.

A scene is named by a ``conf/scenario`` name (``scenario1``), a procedural geometry id
``<family>-tunnel-s<seed>`` (:func:`windplan.geometry.procedural.parse_geometry_id`) or a map
tile ``<extract>@<x>,<y>@<wind from>``; the task layer turns the name into a :class:`SceneConfig`
(the scenario's config as plain data) and this module builds the scene and reads its CFD wind
(:func:`load_scene`).

The protocol (``conf/study.yaml``, :class:`SceneSet`) names the scenes and seeds each part of the
work may use: calibration sets fit the coefficients, development sets choose the method, and
a test set is drawn once and measured once (:func:`check_protocol`: a calibration on a test
scene is refused, and a test scene is studied only as its whole set, with its own missions and
seed).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windplan.cfd.flows import inflow_length, read_flow
from windplan.flight.geofence import DEFAULT_MARGIN_M
from windplan.geometry import Box, Scene
from windplan.geometry.scenario import build_scene, corridor_of
from windplan.study.errors import StudyError

#: The roles of a scene set (``conf/study.yaml``).
ROLES = ("calibration", "development", "test")


@dataclass(frozen=True)
class SceneSet:
    """A named set of the protocol: its ``role``, scenes, random missions per scene, mission seed, vehicle and, for a
    calibration set, its candidate grid and base coefficients."""

    name: str
    role: str
    scenes: tuple[str, ...]
    missions: int
    seed: int
    vehicle: str | None = None
    grid: dict[str, list[float]] | None = None  # a calibration set's candidate coefficients
    base: dict[str, float] | None = None  # and the coefficients they start from
    plans: tuple[str, ...] | None = None  # the plans a study of the set flies (None: every plan but the missions)

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise StudyError(f"scene set {self.name!r}: unknown role {self.role!r}; choose one of {list(ROLES)}")
        if not self.scenes:
            raise StudyError(f"scene set {self.name!r} names no scenes")


def check_protocol(command: str, scenes: tuple[str, ...], sets: dict[str, SceneSet], chosen: SceneSet | None,
                   missions: int, seed: int) -> None:
    """Refuse what the protocol forbids (one line): a calibration on a test scene, or a study of test scenes
    other than their whole set with its own missions and seed."""
    tests = {name: s for s in sets.values() if s.role == "test" for name in s.scenes}
    touched = [n for n in scenes if n in tests]
    if not touched:
        return
    owner = tests[touched[0]]
    if command == "calibrate":
        raise StudyError(f"scene {touched[0]} belongs to the test set {owner.name!r}: a calibration on the test set "
                         f"is refused (calibrate on a calibration set, e.g. --set calibration)")
    if chosen is None or chosen.name != owner.name or tuple(scenes) != owner.scenes \
            or (missions, seed) != (owner.missions, owner.seed):
        raise StudyError(f"scene {touched[0]} belongs to the test set {owner.name!r}, which is measured only whole, "
                         f"with its own missions and seed: run `python bench/flight_study.py study --set {owner.name}`")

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
    geofence_margin_m: float = DEFAULT_MARGIN_M  # [m] the flights' fence: the corridor grown by this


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
                      float(sc["proximity_sigma_m"]), inflow_length(flow),
                      float(sc.get("geofence_margin_m", DEFAULT_MARGIN_M)))


@dataclass(frozen=True)
class StudyRequest:
    """What ``bench/flight_study.py`` asks for (its command line as plain data).

    ``command`` is ``study``, ``calibrate`` or ``flows``; ``scene_set`` a set of ``conf/study.yaml``
    (None: ``development`` for a study, ``calibration`` for a calibration, unless ``scenes`` are
    given); ``scenes`` the scenes instead of a set; ``missions`` and ``seed`` the random missions
    per scene and their seed (None: the set's); ``default_trials`` flights of a scenario's own
    mission; ``vehicle`` a ``conf/vehicle`` name (None: the set's, else the Crazyflie 2.1
    Brushless); ``calibration`` the calibration file (None: ``data/calibration/<vehicle>.json``);
    ``checkpoint`` the surrogate of the ``vehicle_surrogate`` plans (None: each scenario's);
    ``plans`` the plan labels to fly (None: all); ``perturbations`` the perturbed vehicles to fly
    each plan with too (``mass=1.1``, ``drag=0.7``, ...; ``("protocol",)``: those of
    ``conf/study.yaml``); ``flows`` the folder of the scenes' CFD winds; ``out`` the output folder.
    """

    command: str
    out: Path
    flows: Path
    scenes: tuple[str, ...] | None = None
    missions: int | None = None
    seed: int | None = None
    workers: int = 2
    default_trials: int = 3
    vehicle: str | None = None
    calibration: Path | None = None
    checkpoint: str | None = None
    scene_set: str | None = None
    plans: tuple[str, ...] | None = None
    perturbations: tuple[str, ...] = ()
