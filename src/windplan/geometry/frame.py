"""The tile-local frame of a map tile (:class:`TileFrame`), and the one answer to "is this scene a map tile".

A map tile (:func:`windplan.geometry.tiles.cut_tile`) lives in its file's projected CRS metres
(UTM). Users meet it in **tile-local metres** instead: x east and y north of the tile centre,
z above the ground, the frame of the figures and of city scenario configs; the planner works
in the scene's CRS metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from windplan.geometry.errors import GeometryError
from windplan.geometry.scene import Scene


def is_tile(scene: Scene) -> bool:
    """Whether ``scene`` is a map tile: it has a CRS and a tile centre (:meth:`TileFrame.of` serves it)."""
    return scene.crs is not None and "centre_xy" in scene.source


def tile_frame(scene: Scene) -> TileFrame | None:
    """The tile-local frame of a map tile, None for any other scene (a wind tunnel, a mesh, a layout)."""
    return TileFrame.of(scene) if is_tile(scene) else None


@dataclass(frozen=True)
class TileFrame:
    """The tile-local frame of a map tile: origin at the tile centre on the ground, x east, y north [m].

    Attributes
    ----------
    crs
        The tile's projected CRS (UTM), e.g. ``"EPSG:32635"``.
    centre_xy
        The tile centre in ``crs`` [m]: the local origin.
    centre_lonlat
        The same point in WGS 84 [deg].
    half_extent
        Half the domain's size along x, y [m] and its height [m].
    data_extent_xy
        ``(xmin, ymin, xmax, ymax)`` [m, ``crs``] that the OSM file covers, or None.
    file
        The OSM file, for messages.
    """

    crs: str
    centre_xy: tuple[float, float]
    centre_lonlat: tuple[float, float]
    half_extent: tuple[float, float, float]
    data_extent_xy: tuple[float, float, float, float] | None
    file: str | None

    @classmethod
    def of(cls, scene: Scene) -> TileFrame:
        """The frame of a world-frame tile scene from :func:`windplan.geometry.tiles.cut_tile`."""
        src = scene.source
        if not is_tile(scene):
            raise GeometryError(f"scene {scene.name} is not a map tile (no CRS or tile centre)")
        ex, ey, ez = scene.extent
        extent = src.get("data_extent_xy")
        return cls(crs=scene.crs, centre_xy=(float(src["centre_xy"][0]), float(src["centre_xy"][1])),
                   centre_lonlat=(float(src["centre_lonlat"][0]), float(src["centre_lonlat"][1])),
                   half_extent=(ex / 2, ey / 2, ez), data_extent_xy=None if extent is None else tuple(extent),
                   file=src.get("file"))

    def to_world(self, local: Sequence[float] | np.ndarray) -> np.ndarray:
        """Tile-local ``(..., 3)`` [m] to the scene's CRS metres (z unchanged)."""
        p = np.array(local, dtype=float)
        p[..., 0] += self.centre_xy[0]
        p[..., 1] += self.centre_xy[1]
        return p

    def to_local(self, world: Sequence[float] | np.ndarray) -> np.ndarray:
        """The scene's CRS metres ``(..., 3)`` to tile-local [m]."""
        p = np.array(world, dtype=float)
        p[..., 0] -= self.centre_xy[0]
        p[..., 1] -= self.centre_xy[1]
        return p

    def label(self) -> str:
        """Where the tile is, for figure titles and logs."""
        lon, lat = self.centre_lonlat
        return (f"tile centre {abs(lat):.5f}°{'N' if lat >= 0 else 'S'} {abs(lon):.5f}°{'E' if lon >= 0 else 'W'} "
                f"({self.crs} {self.centre_xy[0]:.0f}, {self.centre_xy[1]:.0f})")

    def describe_tile(self) -> str:
        hx, hy, hz = self.half_extent
        return f"the tile spans x in [{-hx:g}, {hx:g}], y in [{-hy:g}, {hy:g}], z in [0, {hz:g}] m around its {self.label()}"
