"""Paired flight studies in the simulator, and the calibration of the vehicle-aware challenge on them.

A *study* draws random missions on scenes that have a CFD wind, plans every mission with each
of :data:`PLANS`, flies every plan once (or ``trials`` times) through the scene's CFD wind with
the compiled simulator and scores the flights (:func:`windplan.flight.score.score_flight`, the
accumulated challenge on the paper's CFD field). The plans of one mission and trial fly with
the same seed (common random numbers): their difference is the plans'. Every finished mission is
appended to ``missions.jsonl`` at once, so a study killed mid-way resumes where it stopped
(a torn last line is dropped and that mission flown again: none is lost or counted twice).

A *calibration* flies vehicle-aware CFD plans of missions on training scenes for every
candidate set of the challenge's coefficients and keeps the set whose flights are best (lowest
mean displacement relative to the naive plans, at most :data:`MAX_TIME_RATIO` their flight
time and no more contacts); it is written to ``data/calibration/<vehicle>.json`` with the
scenes, missions and the score of every candidate. Scenes used there must not be studied.

Missions: a start and a goal at fluid cell centres inside the scene's corridor, at least
``clearance + dx`` from buildings and the floor and at least ``min_distance_m`` apart, drawn
from ``numpy.random.default_rng((seed, crc32(scene)))`` in order (the same scene and seed give
the same missions whatever else is studied).
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import zlib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from windplan.challenge.vehicle import Calibration, VehicleCoefficients, VehicleModel, load_calibration
from windplan.flight.score import score_flight
from windplan.flight.sim import SimBackend
from windplan.geometry import Box, Scene
from windplan.geometry.sdf import signed_distance
from windplan.planning import PlanningError, plan_flight
from windplan.tasks.cli import TaskError
from windplan.tasks.plan import ChallengeSpec, PlanTaskError, surrogate_flow
from windplan.tasks.scenario import build_scene, corridor_of, read_flow

log = logging.getLogger(__name__)

#: The plans of every mission: (label, challenge, wind source, wind-compensated command). ``vehicle_cfd_path``
#: is the vehicle-aware path without the compensation: what the path alone gains.
PLANS = (("naive", "paper", None, False), ("paper_cfd", "paper", "cfd", False),
         ("vehicle_cfd_path", "vehicle", "cfd", False), ("vehicle_cfd", "vehicle", "cfd", True),
         ("vehicle_surrogate", "vehicle", "surrogate", True))
#: The scores kept per flight.
SCORES = ("mean_displacement_m", "mean_angular_velocity_rad_s", "accumulated_challenge", "contacts", "duration_s",
          "completed")
#: A calibration candidate may fly at most this much longer than the naive plans.
MAX_TIME_RATIO = 1.25
STUDY_FORMAT = "windplan.flight-study"
#: Paired mean displacements closer than this [m] are a tie (the same path flown with the same seed).
TIE_M = 1e-4


class StudyError(TaskError):
    """A study or calibration request that cannot be served (one line: what and how to fix it)."""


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
    default_mission: tuple[tuple[float, float, float], tuple[float, float, float]] | None
    checkpoint: str | None
    sigma_m: float  # [m] the paper challenge's proximity kernel of the scenario

    def paper(self, spec: ChallengeSpec) -> ChallengeSpec:
        """The paper's challenge with the informed weights of ``spec`` at this scene's proximity width."""
        return ChallengeSpec("paper", spec.informed.with_(sigma_m=self.sigma_m))


def scenario_spec(name: str, conf_dir: Path, data_dir: Path) -> dict[str, Any]:
    """The scenario config of a study scene: a ``conf/scenario`` name, or a procedural geometry id
    ``<family>-<scale>-s<seed>`` (:func:`windplan.geometry.procedural.parse_geometry_id`)."""
    from hydra import compose, initialize_config_dir

    from windplan.geometry.errors import GeometryError
    from windplan.geometry.procedural import parse_geometry_id

    if (conf_dir / "scenario" / f"{name}.yaml").exists():
        overrides = [f"scenario={name}"]
    else:
        try:
            family, seed, scale = parse_geometry_id(name)
        except GeometryError as exc:
            raise StudyError(f"unknown study scene {name!r}: neither a conf/scenario name nor {exc}") from None
        if scale != "tunnel":
            raise StudyError(f"study scene {name!r}: only tunnel-scale procedural scenes have a tunnel corridor")
        overrides = ["scenario=procedural", f"scenario.family={family}", f"scenario.seed={seed}"]
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
        cfg = compose("plan", [*overrides, f"paths.data_dir={data_dir}"])
    return {"scenario": OmegaConf.to_container(cfg.scenario, resolve=True),
            "planner": OmegaConf.to_container(cfg.planner, resolve=True), "checkpoint": cfg.checkpoint}


def flow_path(name: str, flows_dir: Path, data_dir: Path) -> Path:
    """Where a scene's CFD wind is read: ``data/flows/<name>.h5`` if shipped, else ``flows_dir/<name>.h5``."""
    shipped = data_dir / "flows" / f"{name}.h5"
    return shipped if shipped.exists() else flows_dir / f"{name}.h5"


def load_scene(name: str, flows_dir: Path, conf_dir: Path, data_dir: Path) -> StudyScene:
    """A study scene with its CFD wind; a scene without one is a one-line :class:`StudyError`."""
    spec = scenario_spec(name, conf_dir, data_dir)
    sc = spec["scenario"]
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
                      float(sc["wind_from_deg"]), spec["planner"], mission, spec["checkpoint"],
                      float(sc["proximity_sigma_m"]))


def draw_missions(scene: StudyScene, n: int, seed: int, min_distance_m: float = 1.5) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random (start, goal) pairs [m] of the scene (see the module docstring)."""
    s = scene.scene
    clearance = float(scene.planner["clearance_m"]) + s.dx
    centres = [s.origin[i] + (np.arange(s.shape[i]) + 0.5) * s.dx for i in range(3)]
    xyz = np.stack(np.meshgrid(*centres, indexing="ij"), axis=-1)
    ok = (signed_distance(s.occupancy, s.dx) >= clearance) & (xyz[..., 2] - s.origin[2] >= clearance)
    if scene.corridor is not None:
        ok &= np.all((xyz >= np.asarray(scene.corridor.lo)) & (xyz <= np.asarray(scene.corridor.hi)), axis=-1)
    points = xyz[ok]
    if len(points) < 2:
        raise StudyError(f"scene {scene.name} has no two fluid cells {clearance:g} m clear of buildings in its corridor")
    rng = np.random.default_rng((int(seed), zlib.crc32(scene.name.encode())))
    missions: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(1000 * n):
        if len(missions) == n:
            break
        a, b = points[rng.integers(len(points), size=2)]
        if np.linalg.norm(a - b) >= min_distance_m:
            missions.append((a, b))
    if len(missions) < n:
        raise StudyError(f"scene {scene.name}: no {n} missions with start and goal {min_distance_m:g} m apart")
    return missions


@dataclass
class Planner:
    """The cost fields of one scene for each plan of :data:`PLANS`, and a function planning a mission."""

    scene: StudyScene
    fields: dict[str, tuple[np.ndarray, np.ndarray | None, dict[str, float], dict[str, Any]]]

    @classmethod
    def build(cls, scene: StudyScene, spec: ChallengeSpec, labels: Sequence[str], surrogate: np.ndarray | None = None
              ) -> Planner:
        v = float(scene.planner["v_max"])
        fields = {}
        for label, challenge, source, compensate in PLANS:
            if label not in labels:
                continue
            flow = {"cfd": scene.cfd, "surrogate": surrogate, None: None}[source]
            if source == "surrogate" and surrogate is None:
                raise StudyError(f"plan {label} needs the surrogate's wind of {scene.name}")
            paper = scene.paper(spec)
            chosen = spec if challenge == "vehicle" else paper
            cost, variation = chosen.field(flow, scene.scene, v)
            weights = (spec.calibration.coefficients.as_dict() if variation is not None and spec.calibration
                       else (paper.informed if flow is not None else paper.informed.with_(w1=0.0, w4=0.0)).as_dict())
            compensation = replace(spec, compensate_wind=compensate).compensation(flow)  # tasks.plan's rule
            fields[label] = (cost, variation, weights, compensation)
        return cls(scene, fields)

    def plan(self, label: str, start: np.ndarray, goal: np.ndarray) -> Any:
        cost, variation, weights, compensation = self.fields[label]
        s = self.scene.scene
        return plan_flight(cost, s.occupancy, start, goal, dx=s.dx, origin=s.origin, corridor=self.scene.corridor,
                           weights=weights, variation=variation, source={"scenario": s.name, "plan": label},
                           **compensation, **self.scene.planner)


def fly_mission(planner: Planner, sim: SimBackend, paper_cfd: np.ndarray, start: np.ndarray, goal: np.ndarray,
                seeds: Sequence[int]) -> dict[str, Any]:
    """Plan the mission with every field of ``planner`` and fly each plan once per seed: scores per plan.

    A plan the planner refuses (e.g. an end point too close to a wall) is recorded with its
    error instead of scores.
    """
    s = planner.scene.scene
    out: dict[str, Any] = {}
    for label in planner.fields:
        try:
            plan = planner.plan(label, start, goal)
        except PlanningError as exc:
            out[label] = {"error": str(exc)}
            continue
        flights = []
        for seed in seeds:
            score = score_flight(sim.fly(plan, seed=int(seed)), paper_cfd, s.dx, s.origin)
            flights.append({k: score[k] for k in SCORES} | {"seed": int(seed)})
        length = float(np.linalg.norm(np.diff(plan.waypoints, axis=0), axis=1).sum())
        out[label] = {"length_m": length, "flights": flights}
    return out


# --- the resumable record ------------------------------------------------------------------------
def read_records(path: Path) -> list[dict[str, Any]]:
    """The finished missions of ``missions.jsonl``; a torn last line (a killed study) is dropped from the file."""
    if not path.exists():
        return []
    text = path.read_text()
    lines = text.split("\n")
    records, good = [], 0
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if any(rest.strip() for rest in lines[i + 1:]):
                raise StudyError(f"{path} line {i + 1} is corrupt (not the torn end of a killed study): "
                                 f"move the file away to start again") from None
            break
        good += len(line) + 1
    if good < len(text.rstrip("\n")) + 1 and len(text) > good:
        with open(path, "r+", encoding="utf-8") as fh:
            fh.truncate(good)
    return records


def append_record(path: Path, record: dict[str, Any]) -> None:
    """Append one finished mission as a line, flushed to disk before the next starts."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(record) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def check_header(out: Path, header: dict[str, Any]) -> None:
    """Write ``study.json`` for a new study; refuse to resume one made with other settings."""
    path = out / "study.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != header:
            differ = sorted(k for k in set(old) | set(header) if old.get(k) != header.get(k))
            raise StudyError(f"{out} holds a study with other settings (differs in {differ}): pass another --out "
                             f"or the same settings to resume it")
        return
    out.mkdir(parents=True, exist_ok=True)
    from windplan.files import atomic_path

    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(header, indent=1))


# --- the work of one scene, in a worker process ------------------------------------------------
_WORKER: dict[str, Any] = {}


def _init_worker(scene: StudyScene, spec: ChallengeSpec, labels: Sequence[str], surrogate: np.ndarray | None) -> None:
    s = scene.scene
    _WORKER["planner"] = Planner.build(scene, spec, labels, surrogate)
    _WORKER["sim"] = SimBackend(scene.cfd, s.occupancy, s.dx, s.origin, engine="compiled", wind_source=scene.name)
    _WORKER["paper_cfd"] = scene.paper(spec).field(scene.cfd, s, 1.0)[0]


def _work(job: dict[str, Any]) -> dict[str, Any]:
    w = _WORKER
    plans = fly_mission(w["planner"], w["sim"], w["paper_cfd"], np.asarray(job["start"]), np.asarray(job["goal"]),
                        job["seeds"])
    return job | {"plans": plans}


def run_jobs(scene: StudyScene, spec: ChallengeSpec, labels: Sequence[str], jobs: list[dict[str, Any]],
             workers: int, on_done: Callable[[dict[str, Any]], None], surrogate: np.ndarray | None = None) -> None:
    """Fly ``jobs`` (dicts with start, goal, seeds) of one scene on ``workers`` processes; ``on_done``
    gets each finished job with its ``plans`` in the order they finish."""
    if not jobs:
        return
    if workers <= 1:
        _init_worker(scene, spec, labels, surrogate)
        for job in jobs:
            on_done(_work(job))
        return
    with ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(scene, spec, labels, surrogate)) as pool:
        for result in pool.map(_work, jobs):
            on_done(result)


def mission_jobs(scene: StudyScene, n: int, seed: int, default_trials: int) -> list[dict[str, Any]]:
    """The jobs of a scene: its default mission (``default_trials`` seeds) if it has one, then ``n`` random ones."""
    jobs = []
    if scene.default_mission is not None and default_trials > 0:
        start, goal = scene.default_mission
        jobs.append({"scene": scene.name, "mission": "default", "start": list(start), "goal": list(goal),
                     "seeds": [seed + t for t in range(default_trials)]})
    for i, (start, goal) in enumerate(draw_missions(scene, n, seed)):
        jobs.append({"scene": scene.name, "mission": i, "start": start.tolist(), "goal": goal.tolist(),
                     "seeds": [seed + 1000 + i]})
    return jobs


def scene_surrogate(scene: StudyScene, checkpoint: str | None) -> np.ndarray:
    """The surrogate's wind of a study scene (PlanTaskError: no or a wrong checkpoint)."""
    cfg = OmegaConf.create({"checkpoint": checkpoint or scene.checkpoint, "scenario": {"name": scene.name}})
    try:
        return np.asarray(surrogate_flow(cfg, scene.scene, scene.speed, scene.wind_from_deg), np.float64)
    except PlanTaskError as exc:
        raise StudyError(str(exc)) from None


def run_study(scenes: Sequence[str], out: Path, *, spec: ChallengeSpec, missions: int, seed: int, workers: int,
              flows_dir: Path, conf_dir: Path, data_dir: Path, checkpoint: str | None = None, default_trials: int = 3,
              labels: Sequence[str] = tuple(p[0] for p in PLANS), progress: bool = True,
              stop_after: int | None = None) -> list[dict[str, Any]]:
    """Run (or resume) a paired study into ``out``; returns every finished mission record.

    ``stop_after`` stops after that many newly flown missions (for tests of resuming).
    """
    from tqdm.auto import tqdm

    loaded = [load_scene(name, flows_dir, conf_dir, data_dir) for name in scenes]  # every scene checked first
    header = {"format": STUDY_FORMAT, "scenes": list(scenes), "missions": int(missions), "seed": int(seed),
              "default_trials": int(default_trials), "plans": [list(p) for p in PLANS if p[0] in labels],
              "calibration": None if spec.calibration is None else {
                  "vehicle": spec.calibration.vehicle.as_dict(), "coefficients": spec.calibration.coefficients.as_dict()},
              "paper_weights": spec.informed.as_dict(), "checkpoint": checkpoint}
    check_header(out, header)
    path = out / "missions.jsonl"
    records = read_records(path)
    done = {(r["scene"], r["mission"]) for r in records}
    todo = {sc.name: [j for j in mission_jobs(sc, missions, seed, default_trials) if (j["scene"], j["mission"]) not in done]
            for sc in loaded}
    total = sum(len(j) for j in todo.values())
    log.info("study %s: %d missions done, %d to fly", out, len(records), total)
    bar = tqdm(total=total, desc="study", unit="mission", disable=not progress)
    flown = 0

    class Stop(Exception):
        pass

    def keep(result: dict[str, Any]) -> None:
        nonlocal flown
        append_record(path, result)
        records.append(result)
        bar.update()
        flown += 1
        if stop_after is not None and flown >= stop_after:
            raise Stop

    try:
        for sc in loaded:
            need_surrogate = "vehicle_surrogate" in labels and todo[sc.name]
            surrogate = scene_surrogate(sc, checkpoint) if need_surrogate else None
            run_jobs(sc, spec, labels, todo[sc.name], workers, keep, surrogate)
    except Stop:
        pass
    finally:
        bar.close()
    return records


# --- statistics ------------------------------------------------------------------------------
def bootstrap_mean_ci(values: np.ndarray, *, seed: int = 0, draws: int = 10_000) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean of ``values``."""
    v = np.asarray(values, float)
    rng = np.random.default_rng(seed)
    means = v[rng.integers(len(v), size=(draws, len(v)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def paired_rows(records: Iterable[dict[str, Any]], label: str, random_only: bool = True) -> np.ndarray:
    """``(n, 2, 4)``: per mission (naive, ``label``) x (displacement, |omega|, contacts, time), trial means,
    over the missions where both plans exist and every flight completed."""
    rows = []
    for r in records:
        if random_only and r["mission"] == "default":
            continue
        pair = [r["plans"].get("naive"), r["plans"].get(label)]
        if any(p is None or "error" in p or not all(f["completed"] for f in p["flights"]) for p in pair):
            continue
        rows.append([[np.mean([f[k] for f in p["flights"]]) for k in
                      ("mean_displacement_m", "mean_angular_velocity_rad_s", "contacts", "duration_s")] for p in pair])
    return np.asarray(rows, float).reshape(-1, 2, 4)


def _failed(plan: dict[str, Any] | None) -> bool:
    """A plan that was flown and did not complete every flight (a fail-safe: geofence, lost tracking)."""
    return plan is not None and "error" not in plan and not all(f["completed"] for f in plan["flights"])


def summarise_study(records: list[dict[str, Any]], groups: dict[str, Sequence[str]]) -> dict[str, Any]:
    """Per group of scenes and plan: means, win rate vs naive, paired difference with its 95 % interval.

    The paired statistics are over the missions where both plans completed every flight;
    ``failed`` and ``naive_failed`` count the missions where a fail-safe ended a flight (the
    geofence, the corridor grown by its margin) and ``refused`` those the planner refused.
    """
    out: dict[str, Any] = {}
    labels = [p[0] for p in PLANS if any(p[0] in r["plans"] for r in records)]
    for group, names in groups.items():
        rs = [r for r in records if r["scene"] in names]
        res: dict[str, Any] = {}
        for label in labels:
            if label == "naive":
                continue
            rows = paired_rows(rs, label)
            if len(rows) == 0:
                continue
            naive, plan = rows[:, 0], rows[:, 1]
            diff = plan[:, 0] - naive[:, 0]
            randoms = [r for r in rs if r["mission"] != "default"]
            refused = sum(1 for r in randoms if "error" in r["plans"].get(label, {}))
            res[label] = {
                "missions": len(rows), "refused": refused,
                "failed": sum(1 for r in randoms if _failed(r["plans"].get(label))),
                "naive_failed": sum(1 for r in randoms if _failed(r["plans"].get("naive"))),
                "naive_mean_displacement_m": float(naive[:, 0].mean()),
                "mean_displacement_m": float(plan[:, 0].mean()),
                "relative_change": float(plan[:, 0].mean() / naive[:, 0].mean() - 1.0),
                "mean_difference_m": float(diff.mean()), "difference_ci95_m": bootstrap_mean_ci(diff),
                "win_rate": float(np.mean(diff < -TIE_M)), "tie_rate": float(np.mean(np.abs(diff) <= TIE_M)),
                "naive_mean_angular_velocity_rad_s": float(naive[:, 1].mean()),
                "mean_angular_velocity_rad_s": float(plan[:, 1].mean()),
                "naive_contacts": int(naive[:, 2].sum()), "contacts": int(plan[:, 2].sum()),
                "naive_mean_flight_time_s": float(naive[:, 3].mean()), "mean_flight_time_s": float(plan[:, 3].mean()),
                "flight_time_ratio": float(plan[:, 3].mean() / naive[:, 3].mean()),
            }
        if "vehicle_cfd" in res and "vehicle_surrogate" in res:
            # only a CFD improvement whose interval excludes 0 has a share worth stating
            gain_cfd = -res["vehicle_cfd"]["mean_difference_m"]
            significant = res["vehicle_cfd"]["difference_ci95_m"][1] < 0
            res["surrogate_keeps"] = float(-res["vehicle_surrogate"]["mean_difference_m"] / gain_cfd) if significant else None
        out[group] = res
    out["default_missions"] = {
        r["scene"]: {label: {"mean_displacement_m": float(np.mean([f["mean_displacement_m"] for f in p["flights"]])),
                             "std_m": float(np.std([f["mean_displacement_m"] for f in p["flights"]], ddof=1))
                             if len(p["flights"]) > 1 else 0.0,
                             "trials": len(p["flights"]), "contacts": int(sum(f["contacts"] for f in p["flights"]))}
                     for label, p in r["plans"].items() if "error" not in p}
        for r in records if r["mission"] == "default"}
    return out


def markdown(summary: dict[str, Any]) -> str:
    """The study's tables: paired results per scene group, then the scenarios' default missions."""
    lines = [("| scenes | plan | missions | mean displacement [cm] (naive) | change | paired diff [cm] (95 % CI) "
             "| win rate (ties) | mean abs(omega) [rad/s] (naive) | contacts (naive) | flight time [s] (naive) "
              "| fail-safes (naive) |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for group, res in summary.items():
        if group == "default_missions":
            continue
        for label, s in res.items():
            if label == "surrogate_keeps":
                continue
            lo, hi = s["difference_ci95_m"]
            lines.append(
                f"| {group} | {label} | {s['missions']} | {100 * s['mean_displacement_m']:.2f} "
                f"({100 * s['naive_mean_displacement_m']:.2f}) | {100 * s['relative_change']:+.1f} % "
                f"| {100 * s['mean_difference_m']:+.2f} ({100 * lo:+.2f}, {100 * hi:+.2f}) | {100 * s['win_rate']:.0f} % ({100 * s['tie_rate']:.0f} %) "
                f"| {s['mean_angular_velocity_rad_s']:.3f} ({s['naive_mean_angular_velocity_rad_s']:.3f}) "
                f"| {s['contacts']} ({s['naive_contacts']}) | {s['mean_flight_time_s']:.1f} "
                f"({s['naive_mean_flight_time_s']:.1f}) | {s['failed']} ({s['naive_failed']}) |")
        if res.get("surrogate_keeps") is not None:
            lines.append(f"| {group} | surrogate keeps | | {100 * res['surrogate_keeps']:.0f} % of the vehicle CFD "
                         f"plans' improvement | | | | | | | |")
    if summary.get("default_missions"):
        lines += ["", "| scenario default mission | plan | mean displacement [cm] | trials | contacts | naive / plan |",
                  "|---|---|---|---|---|---|"]
        for scene, plans in summary["default_missions"].items():
            naive = plans.get("naive", {}).get("mean_displacement_m")
            for label, s in plans.items():
                ratio = f"{naive / s['mean_displacement_m']:.2f}" if naive else "-"
                lines.append(f"| {scene} | {label} | {100 * s['mean_displacement_m']:.2f} ± {100 * s['std_m']:.2f} "
                             f"| {s['trials']} | {s['contacts']} | {ratio} |")
    return "\n".join(lines)


def plot_study(records: list[dict[str, Any]], groups: dict[str, Sequence[str]], path: Path) -> None:
    """Paired scatter (naive vs each plan, per mission) and the CDF of the paired differences."""
    from windplan.plotting import pyplot

    plt = pyplot()
    labels = [p[0] for p in PLANS[1:] if any(p[0] in r["plans"] for r in records)]
    fig, axes = plt.subplots(len(groups), 2, figsize=(10, 4.2 * len(groups)), squeeze=False)
    for (group, names), (scatter, cdf) in zip(groups.items(), axes, strict=True):
        rs = [r for r in records if r["scene"] in names]
        top = 0.0
        for label in labels:
            rows = paired_rows(rs, label)
            if len(rows) == 0:
                continue
            scatter.scatter(100 * rows[:, 0, 0], 100 * rows[:, 1, 0], s=12, alpha=0.7, label=label)
            top = max(top, 100 * rows[:, :, 0].max())
            diff = np.sort(100 * (rows[:, 1, 0] - rows[:, 0, 0]))
            cdf.step(diff, np.arange(1, len(diff) + 1) / len(diff), where="post", label=label)
        scatter.plot([0, top], [0, top], "k--", lw=0.8)
        scatter.set(xlabel="naive: mean displacement [cm]", ylabel="plan: mean displacement [cm]", title=group)
        cdf.axvline(0.0, color="k", lw=0.8)
        cdf.set(xlabel="plan - naive: mean displacement [cm]", ylabel="fraction of missions", title=f"{group}: CDF")
        scatter.legend(fontsize=8)
        cdf.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- calibration -----------------------------------------------------------------------------
def coefficient_grid(grid: dict[str, Sequence[float]], base: VehicleCoefficients) -> list[VehicleCoefficients]:
    """Every combination of the candidate values in ``grid`` (other coefficients from ``base``)."""
    names = sorted(grid)
    return [base.with_(**dict(zip(names, values, strict=True))) for values in itertools.product(*(grid[n] for n in names))]


def calibrate(scenes: Sequence[str], out: Path, *, vehicle: VehicleModel, informed: Any, grid: dict[str, Sequence[float]],
              missions: int, seed: int, workers: int, flows_dir: Path, conf_dir: Path, data_dir: Path,
              base: VehicleCoefficients | None = None, progress: bool = True) -> tuple[Calibration, list[dict[str, Any]]]:
    """Fly every candidate of ``grid`` on the missions of the training ``scenes`` (each candidate a resumable
    study under ``out/<index>``) and return the best calibration with every candidate's score."""
    flown = VehicleModel()  # rotorpy's Crazyflie 2.1 Brushless with the simulator's loop: what backend=sim flies
    if vehicle != flown:
        differ = sorted(k for k, v in vehicle.as_dict().items() if flown.as_dict().get(k) != v)
        raise StudyError(f"vehicle {vehicle.name!r} is not what the simulator flies (differs in {differ}): its "
                         f"flights cannot calibrate it; the simulator flies {flown.name!r} only")
    base = base or VehicleCoefficients()
    candidates = coefficient_grid(grid, base)
    naive = run_study(scenes, out / "naive", spec=ChallengeSpec("paper", informed), missions=missions, seed=seed,
                      workers=workers, flows_dir=flows_dir, conf_dir=conf_dir, data_dir=data_dir, default_trials=0,
                      labels=("naive",), progress=progress)
    reference = {(r["scene"], r["mission"]): r["plans"]["naive"] for r in naive}
    table = []
    for i, coefficients in enumerate(candidates):
        spec = ChallengeSpec("vehicle", informed, Calibration(vehicle, coefficients))
        slug = "-".join(f"{name}={getattr(coefficients, name):g}" for name in sorted(grid))
        records = run_study(scenes, out / f"candidate-{slug}", spec=spec, missions=missions, seed=seed, workers=workers,
                            flows_dir=flows_dir, conf_dir=conf_dir, data_dir=data_dir, default_trials=0,
                            labels=("vehicle_cfd",), progress=progress)
        for r in records:
            r["plans"]["naive"] = reference[(r["scene"], r["mission"])]
        rows = paired_rows(records, "vehicle_cfd")
        ratio = rows[:, 1, 0].mean() / rows[:, 0, 0].mean()
        time_ratio = rows[:, 1, 3].mean() / rows[:, 0, 3].mean()
        table.append({"coefficients": coefficients.as_dict(), "missions": len(rows),
                      "displacement_ratio": float(ratio), "win_rate": float(np.mean(rows[:, 1, 0] < rows[:, 0, 0])),
                      "flight_time_ratio": float(time_ratio), "contacts": int(rows[:, 1, 2].sum()),
                      "naive_contacts": int(rows[:, 0, 2].sum())})
        log.info("candidate %d/%d %s: displacement x%.3f, time x%.2f, contacts %d (naive %d)", i + 1, len(candidates),
                 coefficients.as_dict(),
                 ratio, time_ratio, table[-1]["contacts"], table[-1]["naive_contacts"])
    admissible = [t for t in table if t["flight_time_ratio"] <= MAX_TIME_RATIO and t["contacts"] <= t["naive_contacts"]]
    if not admissible:
        raise StudyError(f"no candidate flies within {MAX_TIME_RATIO}x the naive flight time without more contacts; "
                         f"widen the grid")
    best = min(admissible, key=lambda t: t["displacement_ratio"])
    provenance = {"source": "calibrated on simulated flights (windplan.tasks.study.calibrate)",
                  "scenes": list(scenes), "missions_per_scene": int(missions), "seed": int(seed),
                  "rule": f"lowest mean displacement / naive with flight time <= {MAX_TIME_RATIO}x naive and no more "
                          f"contacts", "grid": {k: list(map(float, v)) for k, v in grid.items()}, "candidates": table}
    return Calibration(vehicle, VehicleCoefficients(**best["coefficients"]), provenance), table


def load_spec(vehicle: VehicleModel, informed: Any, calibration: Path) -> ChallengeSpec:
    """The vehicle-aware challenge of a calibration file (StudyError: missing, corrupt or for another vehicle)."""
    try:
        return ChallengeSpec("vehicle", informed, load_calibration(calibration, vehicle))
    except ValueError as exc:
        raise StudyError(str(exc)) from None
