"""The winds a task plans on: the CFD shard of a scenario and the surrogate's prediction, checked against the scene.

Both refuse with one :class:`PlanTaskError` line saying what is missing and how to make it
(the flight study turns it into its own error).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from windplan.cfd.flows import read_flow
from windplan.geometry import Scene
from windplan.tasks.cli import TaskError


class PlanTaskError(TaskError):
    """A plan request that cannot be served (names what is wrong and how to fix it), e.g. a missing wind."""


def cfd_flow(path: str | Path, scene: Scene, speed: float, wind_from_deg: float, *, scenario_option: str) -> np.ndarray:
    """The CFD wind ``(4, nx, ny, nz)`` of the scene: the flow shard ``path``, checked against the scene and wind."""
    path = Path(path)
    if not path.exists():
        raise PlanTaskError(
            f"no CFD flow for {scene.name} at {path}; compute it with `python simulate.py "
            f"scenario={scenario_option} speed={speed:g} wind_from_deg={wind_from_deg:g}` and pass "
            f"cfd_flow=<run dir>/flow.h5")
    try:
        return read_flow(path, against=f"scene {scene.name}", grid=scene.shape, dx=scene.dx, speed=speed,
                         wind_from_deg=wind_from_deg, occupancy=scene.occupancy).fields
    except ValueError as exc:
        raise PlanTaskError(str(exc)) from exc


def surrogate_flow(checkpoint: str | Path | None, scene: Scene, speed: float, wind_from_deg: float, *,
                   scenario: str, train_recipe: str | None = None) -> np.ndarray:
    """The surrogate's prediction ``(4, nx, ny, nz)`` of the scene's wind, from the checkpoint file.

    ``scenario`` names the scenario in messages; ``train_recipe`` is the command that trains a
    fitting checkpoint (the scenario's ``checkpoint_train``), if it has one.
    """
    from windplan.model.inference import SurrogateError, load_surrogate

    if checkpoint is None:
        raise PlanTaskError(f"scenario {scenario} names no surrogate checkpoint: pass checkpoint=<file> "
                        f"(trained at {scene.dx:g} m cells) or plan without wind with source=naive")
    path = Path(checkpoint)
    if not path.exists():
        recipe = train_recipe or f"python train.py data.data_dir=<shards> data.dx={scene.dx:g}"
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
