"""Scenario configs (plain data, e.g. a ``conf/scenario`` entry) to a :class:`~windplan.geometry.Scene`.

One place turns a scenario config into a scene and its flight corridor, so every task and the
flight study build the same geometry from the same config (``kind``: windtunnel, procedural,
osm or mesh).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from windplan.geometry.errors import GeometryError
from windplan.geometry.rotation import to_model_frame
from windplan.geometry.scene import Box, Scene


def corridor_of(spec: Mapping[str, Any]) -> Box | None:
    """The scenario's flight corridor as a :class:`Box`, or None when it has none."""
    box = spec.get("corridor")
    return None if box is None else Box(tuple(box["lo"]), tuple(box["hi"]))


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
