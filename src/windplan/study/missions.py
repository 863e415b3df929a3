"""Random missions of a study scene: a start and a goal in safe air inside its corridor, drawn reproducibly.

A start and a goal lie at fluid cell centres inside the scene's corridor, at least
``clearance + dx`` from buildings and the floor and at least ``min_distance_m`` apart, drawn
from ``numpy.random.default_rng((seed, crc32(scene)))`` in order: the same scene and seed give
the same missions whatever else is studied.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from windplan.conventions import cell_centres
from windplan.geometry.sdf import signed_distance
from windplan.study.errors import StudyError
from windplan.study.scenes import StudyScene

#: [m] the least distance between a mission's start and goal.
MIN_DISTANCE_M = 1.5
#: Seeds of the random missions start here (mission ``i`` flies with ``seed + RANDOM_SEED_OFFSET + i``),
#: apart from the seeds of a scenario's own mission (``seed + trial``).
RANDOM_SEED_OFFSET = 1000


def draw_missions(scene: StudyScene, n: int, seed: int, min_distance_m: float = MIN_DISTANCE_M
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random (start, goal) pairs [m] of the scene (see the module docstring)."""
    s = scene.scene
    clearance = float(scene.planner["clearance_m"]) + s.dx
    centres = [cell_centres(s.shape[i], s.dx, s.origin[i]) for i in range(3)]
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


def mission_jobs(scene: StudyScene, n: int, seed: int, default_trials: int) -> list[dict[str, Any]]:
    """The jobs of a scene: its default mission (``default_trials`` seeds) if it has one, then ``n`` random ones."""
    jobs = []
    if scene.default_mission is not None and default_trials > 0:
        start, goal = scene.default_mission
        jobs.append({"scene": scene.name, "mission": "default", "start": list(start), "goal": list(goal),
                     "seeds": [seed + t for t in range(default_trials)]})
    for i, (start, goal) in enumerate(draw_missions(scene, n, seed)):
        jobs.append({"scene": scene.name, "mission": i, "start": start.tolist(), "goal": goal.tolist(),
                     "seeds": [seed + RANDOM_SEED_OFFSET + i]})
    return jobs
