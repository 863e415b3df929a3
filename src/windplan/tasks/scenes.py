"""Scene specifications (the ``scenario`` config group) to :class:`~windplan.geometry.Scene`.

One place turns a scenario config into a scene, so every task (pictures, CFD, planning,
flight) builds the same geometry from the same config.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from windplan.geometry import Box, GeometryError, Scene


def corridor_of(spec: Mapping[str, Any]) -> Box | None:
    """The scenario's flight corridor as a :class:`Box`, or None when it has none."""
    box = spec.get("corridor")
    return None if box is None else Box(tuple(box["lo"]), tuple(box["hi"]))


def build_scene(spec: Mapping[str, Any]) -> Scene:
    """Build the world-frame scene a scenario config describes (``kind``: windtunnel, osm or mesh)."""
    kind = spec.get("kind")
    if kind == "windtunnel":
        from windplan.geometry.windtunnel import named_scene

        return named_scene(spec["name"], dx=spec["dx"])
    if kind == "mesh":
        from windplan.geometry.mesh import scene_from_mesh

        return scene_from_mesh(spec["file"], dx=spec["dx"], scale=spec.get("scale", 1.0),
                               padding=spec.get("padding", 0.0), repair=spec.get("repair", True),
                               name=spec.get("name"))
    raise GeometryError(f"unknown scenario kind {kind!r}; use windtunnel, osm or mesh")
