"""Running a paired study: every scene's missions flown on worker processes, each finished one journalled.

A *study* draws random missions on scenes that have a CFD wind, plans every mission with each
of :data:`~windplan.study.plans.PLANS`, flies every plan once (a scenario's own mission
``default_trials`` times) through the scene's CFD wind with the compiled simulator and scores
the flights (:func:`windplan.flight.score.score_flight`: the accumulated challenge on the
paper's CFD field). Every finished mission goes to the journal at once
(:mod:`windplan.study.journal`), so a killed study resumes where it stopped.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from windplan.challenge.spec import ChallengeSpec, paper_field
from windplan.flight.sim import SimBackend
from windplan.study.errors import StudyError
from windplan.study.journal import STUDY_FORMAT, append_record, check_header, read_records
from windplan.study.missions import mission_jobs
from windplan.study.plans import LABELS, PLANS, SceneCosts, fly_mission, scene_spec
from windplan.study.scenes import SceneConfig, StudyScene, load_scene

log = logging.getLogger(__name__)

#: The surrogate's wind ``(4, nx, ny, nz)`` of a study scene (given by the task layer, which knows the checkpoints).
SurrogateWind = Callable[[StudyScene], np.ndarray]

# --- the work of one scene, in a worker process ------------------------------------------------
_WORKER: dict[str, Any] = {}


def _init_worker(scene: StudyScene, spec: ChallengeSpec, labels: Sequence[str], surrogate: np.ndarray | None) -> None:
    s = scene.scene
    _WORKER["costs"] = SceneCosts.build(scene, spec, labels, surrogate)
    _WORKER["sim"] = SimBackend(scene.cfd, s.occupancy, s.dx, s.origin, engine="compiled", wind_source=scene.name,
                                inflow_length_m=scene.inflow_length_m)
    _WORKER["paper_cfd"] = paper_field(scene.cfd, s, scene_spec(spec, scene).informed)


def _work(job: dict[str, Any]) -> dict[str, Any]:
    w = _WORKER
    plans = fly_mission(w["costs"], w["sim"], w["paper_cfd"], np.asarray(job["start"]), np.asarray(job["goal"]),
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


class _Stop(Exception):
    pass


def run_study(scenes: Sequence[SceneConfig], out: Path, *, spec: ChallengeSpec, missions: int, seed: int,
              workers: int, flows_dir: Path, data_dir: Path, surrogate: SurrogateWind | None = None,
              checkpoint: str | None = None, default_trials: int = 3, labels: Sequence[str] = LABELS,
              progress: bool = True, stop_after: int | None = None) -> list[dict[str, Any]]:
    """Run (or resume) a paired study of ``scenes`` into ``out``; returns every finished mission record.

    ``surrogate`` gives the surrogate's wind of a scene for the ``vehicle_surrogate`` plans
    (``checkpoint`` names it in ``study.json``); ``stop_after`` stops after that many newly
    flown missions (for tests of resuming).
    """
    from tqdm.auto import tqdm

    loaded = [load_scene(config, flows_dir, data_dir) for config in scenes]  # every scene checked first
    header = {"format": STUDY_FORMAT, "scenes": [c.name for c in scenes], "missions": int(missions), "seed": int(seed),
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

    def keep(result: dict[str, Any]) -> None:
        nonlocal flown
        append_record(path, result)
        records.append(result)
        bar.update()
        flown += 1
        if stop_after is not None and flown >= stop_after:
            raise _Stop

    try:
        for sc in loaded:
            need_surrogate = "vehicle_surrogate" in labels and todo[sc.name]
            if need_surrogate and surrogate is None:
                raise StudyError("the vehicle_surrogate plans need the surrogate's wind: give a checkpoint")
            run_jobs(sc, spec, labels, todo[sc.name], workers, keep, surrogate(sc) if need_surrogate else None)
    except _Stop:
        pass
    finally:
        bar.close()
    return records
