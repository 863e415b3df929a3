"""The ``scenario`` config group for every task: its scene, corridor and CFD flow.

One place turns a scenario config into a :class:`~windplan.geometry.Scene` (and reads the
flow shard computed for it), so every task (``scene.py``, ``simulate.py``, ``plan.py``,
``fly.py``) builds the same geometry from the same config.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from windplan.geometry import Box, GeometryError, Scene
from windplan.geometry.rotation import to_model_frame


def corridor_of(spec: Mapping[str, Any]) -> Box | None:
    """The scenario's flight corridor as a :class:`Box`, or None when it has none."""
    box = spec.get("corridor")
    return None if box is None else Box(tuple(box["lo"]), tuple(box["hi"]))


def scenario_option(cfg: Any) -> str:
    """What to write after ``scenario=`` to get the scenario of ``cfg`` back: Hydra's choice of the config
    group when running under Hydra (``helsinki``), else the scenario's name."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return str(HydraConfig.get().runtime.choices["scenario"])
    except (ValueError, KeyError):  # not under @hydra.main (e.g. a composed config), or no scenario group
        return str(cfg.scenario.name)


def osm_load_options(spec: Mapping[str, Any]) -> dict[str, Any]:
    """The :func:`~windplan.geometry.osm.load_buildings` options of an OSM scenario or campaign spec."""
    return {"storey_height": spec.get("storey_height", 3.0), "default_height": spec.get("default_height", 9.0),
            "keep_roofs": spec.get("keep_roofs", False)}


def build_scene(spec: Mapping[str, Any], wind_from_deg: float | None = None) -> Scene:
    """Build the scene a scenario config describes (``kind``: windtunnel, procedural, osm or mesh).

    With ``wind_from_deg`` None the scene is in the world frame; otherwise in the model frame
    of that wind: map tiles rotate their polygons before rasterising (exact), other scenes
    are resampled by :func:`~windplan.geometry.rotation.to_model_frame`.
    """
    kind = spec.get("kind")
    if kind == "osm":
        from windplan.geometry.tiles import load_tile

        return load_tile(spec["file"], centre=spec.get("centre"), centre_lonlat=spec.get("centre_lonlat"),
                         footprint=spec["footprint"], dx=spec["dx"], shape=spec["shape"],
                         wind_from_deg=270.0 if wind_from_deg is None else wind_from_deg, name=spec.get("name"),
                         clip=spec.get("clip", False), **osm_load_options(spec))
    if kind == "windtunnel":
        from windplan.geometry.windtunnel import named_scene

        scene = named_scene(spec["name"], dx=spec["dx"])
    elif kind == "procedural":
        from windplan.geometry.procedural import procedural_scene

        scene = procedural_scene(spec["family"], spec["seed"], spec.get("scale", "tunnel"), name=spec.get("name"))
    elif kind == "mesh":
        from windplan.geometry.mesh import scene_from_mesh

        scene = scene_from_mesh(spec["file"], dx=spec["dx"], scale=spec.get("scale", 1.0),
                                padding=spec.get("padding", 0.0), repair=spec.get("repair", True),
                                name=spec.get("name"))
    else:
        raise GeometryError(f"unknown scenario kind {kind!r}; use windtunnel, procedural, osm or mesh")
    return scene if wind_from_deg is None else to_model_frame(scene, wind_from_deg)


def read_flow(path: Path, *, against: str, grid: Sequence[int], dx: float, speed: float | None,
              wind_from_deg: float | None, origin: Sequence[float] | None = None,
              occupancy: np.ndarray | None = None) -> Any:
    """The one sample of the flow shard ``path`` (a :class:`~windplan.cfd.shards.Sample`), checked against
    what uses it (``against``, e.g. "the scene"): its grid and spacing, and when given its origin, its
    buildings and its wind case (speed [m/s], direction [deg]). A mismatch or an unreadable shard
    raises ValueError naming both sides.
    """
    from windplan.cfd.shards import ShardError, iter_samples

    try:
        (sample,) = list(iter_samples(path))[:1]
    except (ShardError, ValueError, OSError) as exc:
        raise ValueError(f"cannot read the CFD flow {path}: {exc}") from exc
    a = sample.attrs
    if (tuple(a["grid"]) != tuple(grid) or not np.isclose(a["dx"], dx)
            or (origin is not None and not np.allclose(a["origin"], origin))):
        where = f" from {list(a['origin'])}" if origin is not None else ""
        mine = f" from {list(origin)}" if origin is not None else ""
        raise ValueError(f"the CFD flow {path} is on a {tuple(a['grid'])} grid at dx={a['dx']} m{where}, "
                         f"{against} on {tuple(grid)} at dx={dx} m{mine}")
    if occupancy is not None and not np.array_equal(sample.occupancy, occupancy):
        raise ValueError(f"the CFD flow {path} was computed for other buildings than {against}")
    if speed is not None and not (np.isclose(a["speed"], speed, atol=1e-6) and np.isclose(
            a["wind_from_deg"] % 360, float(wind_from_deg) % 360, atol=1e-6)):
        raise ValueError(f"the CFD flow {path} is for {a['speed']} m/s from {a['wind_from_deg']} deg, "
                         f"{against} for {speed} m/s from {wind_from_deg} deg")
    return sample
