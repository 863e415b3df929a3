"""Geometry stage: buildings (OpenStreetMap, meshes, wind-tunnel scenes) to a :class:`Scene`.

A scene is boolean occupancy on a regular grid with its spacing, origin, provenance and CRS;
its signed distance field (ground excluded) is the surrogate's input.
"""

from windplan.geometry.errors import GeometryError, GeometryWarning
from windplan.geometry.scene import Box, Scene, grid_shape

__all__ = ["Box", "GeometryError", "GeometryWarning", "Scene", "grid_shape"]
