"""Tiles of a city: cut building footprints out of an OSM extract and rasterise them to a :class:`Scene`.

The paper's tiles: the buildings of a 500 m x 500 m footprint in a 256 x 256 x 80 volume at
4 m spacing. A building is kept whole when its centroid lies in the footprint square; the
domain is centred on the footprint, its ground at z = 0. Footprints are rasterised at cell
centres with :func:`shapely.contains_xy` (courtyards stay open) and extruded from
``min_height`` to ``height`` with :func:`windplan.geometry.scene.extrude`.

For a wind that does not come from the west the polygons are rotated into the model frame
*before* rasterising (exact, no resampling), with the frame of
:mod:`windplan.geometry.rotation`: ``p_model = c + R(-phi) (p_world - c)``, ``c`` the
domain's horizontal centre, ``phi = flow_angle_deg(wind_from_deg)``.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj import Transformer
from shapely import affinity
from shapely.geometry import box
from shapely.geometry.base import BaseGeometry

from windplan.checks import check_vector
from windplan.conventions import cell_centres
from windplan.geometry.errors import GeometryError, GeometryWarning, check_positive
from windplan.geometry.osm import HEIGHT_SOURCES, Building, LoadReport, load_buildings
from windplan.geometry.rotation import flow_angle_deg
from windplan.geometry.scene import Scene, check_shape, extrude

Extent = tuple[float, float, float, float]

#: The paper's tile: footprint side [m], grid spacing [m] and grid shape (nx, ny, nz).
PAPER_FOOTPRINT = 500.0
PAPER_DX = 4.0
PAPER_SHAPE = (256, 256, 80)


# --- coordinates -------------------------------------------------------------------------
def lonlat_to_xy(lon: float, lat: float, crs: str) -> tuple[float, float]:
    """Project a point (``lon``, ``lat``) [deg, WGS 84] to (x, y) [m] in ``crs``."""
    if not (math.isfinite(lon) and math.isfinite(lat) and -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
        raise GeometryError(f"a centre needs lon in [-180, 180] and lat in [-90, 90] degrees, got ({lon!r}, {lat!r})")
    x, y = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
    return float(x), float(y)


def xy_to_lonlat(x: float, y: float, crs: str) -> tuple[float, float]:
    """(lon, lat) [deg, WGS 84] of the point (``x``, ``y``) [m] in ``crs``."""
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(x, y)
    return float(lon), float(lat)


def _check_centre(centre_xy: Sequence[float]) -> tuple[float, float]:
    cx, cy = check_vector(centre_xy, "centre_xy (x, y)", length=2, unit="m", error=GeometryError)
    return cx, cy


def buildings_extent(buildings: Sequence[Building]) -> Extent:
    """``(xmin, ymin, xmax, ymax)`` [m] of all footprints; the fallback when the file's extent is not known."""
    if not buildings:
        raise GeometryError("no buildings and no extent: cannot tell where the data lies")
    b = shapely.bounds(np.asarray([x.polygon for x in buildings], dtype=object))
    return float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max())


def _centroids(buildings: Sequence[Building]) -> np.ndarray:
    if not buildings:
        return np.empty((0, 2))
    return shapely.get_coordinates(shapely.centroid(np.asarray([b.polygon for b in buildings], dtype=object)))


def _in_square(xy: np.ndarray, centre: tuple[float, float], side: float) -> np.ndarray:
    # Half-open [c - s/2, c + s/2): neighbouring tiles of a grid never share a building.
    half = side / 2
    return (
        (xy[:, 0] >= centre[0] - half) & (xy[:, 0] < centre[0] + half)
        & (xy[:, 1] >= centre[1] - half) & (xy[:, 1] < centre[1] + half)
    )


# --- rasterising -------------------------------------------------------------------------
def _window(lo: float, hi: float, origin: float, dx: float, n: int) -> slice:
    """Indices of the cells whose centre lies in [lo, hi] along one axis."""
    i0 = max(0, math.ceil((lo - origin) / dx - 0.5))
    i1 = min(n - 1, math.floor((hi - origin) / dx - 0.5))
    return slice(i0, i1 + 1) if i1 >= i0 else slice(0, 0)


def rasterise(
    polygons: Sequence[BaseGeometry],
    heights: Sequence[tuple[float, float]],
    dx: float,
    origin: tuple[float, float, float],
    shape: tuple[int, int, int],
    names: Sequence[str] | None = None,
) -> tuple[np.ndarray, int]:
    """Occupancy of prisms over footprints, sampled at cell centres.

    Parameters
    ----------
    polygons
        Footprints [m] in the grid's own frame (already rotated if need be).
    heights
        ``(min_height, height)`` [m above ground] per polygon.
    dx
        Grid spacing [m].
    origin
        Lower corner of cell (0, 0, 0) [m].
    shape
        ``(nx, ny, nz)``.
    names
        Labels for the clip warnings, one per polygon.

    Returns
    -------
    ``(occupancy, n_clipped)``: boolean ``(nx, ny, nz)``, True where a cell centre lies
    strictly inside a footprint (interior rings excluded) between base and top; and how
    many buildings were taller than the domain (each also warned about by ``extrude``).
    """
    nx, ny, nz = shape
    occ = np.zeros(shape, dtype=bool)
    # Heights are above ground, and the ground is z = origin[2]: compare in those terms.
    z_centres = cell_centres(nz, dx)
    xs = cell_centres(nx, dx, origin[0])
    ys = cell_centres(ny, dx, origin[1])
    n_clipped = 0
    for k, (poly, (base, top)) in enumerate(zip(polygons, heights)):
        xmin, ymin, xmax, ymax = poly.bounds
        wx = _window(xmin, xmax, origin[0], dx, nx)
        wy = _window(ymin, ymax, origin[1], dx, ny)
        if wx.stop <= wx.start or wy.stop <= wy.start:
            continue  # smaller than a cell between centres, or outside the domain
        # Preparing builds the polygon's spatial index once for all the window's points.
        shapely.prepare(poly)
        X, Y = np.meshgrid(xs[wx], ys[wy], indexing="ij")
        mask = shapely.contains_xy(poly, X, Y)
        name = names[k] if names is not None else f"building {k}"
        n_clipped += extrude(occ, (wx, wy), mask, z_centres, dx, base, top, name=name)
    return occ, n_clipped


# --- tiles -------------------------------------------------------------------------------
def cut_tile(
    buildings: Sequence[Building],
    crs: str,
    centre_xy: Sequence[float],
    footprint: float = PAPER_FOOTPRINT,
    dx: float = PAPER_DX,
    shape: Sequence[int] = PAPER_SHAPE,
    wind_from_deg: float = 270.0,
    name: str | None = None,
    *,
    extent: Extent | None = None,
    report: LoadReport | None = None,
    clip: bool = False,
) -> Scene:
    """Rasterise the buildings of one footprint square into a :class:`Scene`.

    Parameters
    ----------
    buildings
        From :func:`windplan.geometry.osm.load_buildings`, in ``crs`` metres.
    crs
        Their CRS (``report.crs``), stored on the scene.
    centre_xy
        Centre (x, y) [m, ``crs``] of the footprint square and of the domain; see
        :func:`lonlat_to_xy` for a centre given in degrees.
    footprint
        Side of the square [m] whose buildings (by centroid) are kept, whole.
    dx
        Grid spacing [m].
    shape
        ``(nx, ny, nz)``; the domain is ``shape * dx``, centred on ``centre_xy``, ground at z = 0.
    wind_from_deg
        Meteorological wind direction [deg]; other than 270 the polygons are rotated into
        the model frame and the scene gets ``rotation_deg = flow_angle_deg(wind_from_deg)``.
    name
        Scene name; default ``"<file stem>@<x>,<y>"``.
    extent
        ``(xmin, ymin, xmax, ymax)`` [m] the data covers; default ``report.extent``, else
        the bounds of all ``buildings``.
    report
        The load report, for provenance (file, CRS) and the extent.
    clip
        Cut the kept buildings at the footprint square instead of keeping them whole, so
        that the free margin around the footprint is guaranteed (CFD datasets need clear
        inlet and outlet planes at every wind direction).

    Returns
    -------
    The scene, in the model frame for ``wind_from_deg``. ``source`` records the file,
    centre (metres and degrees), footprint, the data's extent, wind, the number of
    buildings and where their heights came from.

    Raises
    ------
    GeometryError
        Bad ``dx``, ``footprint``, ``shape``, centre or wind; a footprint wider than the
        domain; a footprint square that does not overlap the data's extent.

    Warns
    -----
    GeometryWarning
        No building in the tile (an empty scene is returned); a building taller than the
        domain (clipped); the footprint reaching past the data's extent; buildings cut by
        the domain's side.
    """
    dx = check_positive("dx", dx)
    footprint = check_positive("footprint", footprint)
    nx, ny, nz = check_shape(shape)
    cx, cy = _check_centre(centre_xy)
    phi = flow_angle_deg(wind_from_deg)
    size_x, size_y = nx * dx, ny * dx
    if footprint > min(size_x, size_y) + 1e-9:
        raise GeometryError(
            f"a {footprint:g} m footprint does not fit the {size_x:g} m x {size_y:g} m domain "
            f"(shape {nx}x{ny} at dx={dx:g} m): enlarge shape or shrink footprint"
        )
    if extent is None:
        extent = report.extent if report is not None else buildings_extent(buildings)
    square = box(cx - footprint / 2, cy - footprint / 2, cx + footprint / 2, cy + footprint / 2)
    data = box(*extent)
    if not square.intersects(data) or square.intersection(data).area <= 0.0:
        raise GeometryError(
            f"tile centred at ({cx:.1f}, {cy:.1f}) m with a {footprint:g} m footprint lies outside the data, "
            f"which covers x {extent[0]:.1f}..{extent[2]:.1f}, y {extent[1]:.1f}..{extent[3]:.1f} m in {crs}"
        )
    if not data.covers(square):
        warnings.warn(
            f"tile centred at ({cx:.1f}, {cy:.1f}) m reaches past the data's extent: buildings there are missing",
            GeometryWarning,
            stacklevel=2,
        )

    keep = [b for b, k in zip(buildings, _in_square(_centroids(buildings), (cx, cy), footprint)) if k]
    origin = (cx - size_x / 2, cy - size_y / 2, 0.0)
    polygons = [b.polygon for b in keep]
    if clip:
        polygons = [p.intersection(square) for p in polygons]
    if phi != 0.0 and polygons:
        # Model frame of rotation.py, applied to the exact polygons: rotate by -phi about c.
        polygons = [affinity.rotate(p, -phi, origin=(cx, cy), use_radians=False) for p in polygons]
    if polygons:
        b = shapely.bounds(np.asarray(polygons, dtype=object))
        n_outside = int(np.sum((b[:, 0] < origin[0]) | (b[:, 1] < origin[1])
                               | (b[:, 2] > origin[0] + size_x) | (b[:, 3] > origin[1] + size_y)))
        if n_outside:
            warnings.warn(
                f"{n_outside} building(s) reach past the domain's side and are cut there", GeometryWarning, stacklevel=2
            )
    occ, n_clipped = rasterise(
        polygons, [(b.min_height, b.height) for b in keep], dx, origin, (nx, ny, nz), names=[f"building {b.osm_id}" for b in keep]
    )
    if not keep:
        warnings.warn(
            f"no building has its centroid in the {footprint:g} m footprint at ({cx:.1f}, {cy:.1f}) m: the scene is empty",
            GeometryWarning,
            stacklevel=2,
        )

    sources = Counter(b.height_source for b in keep)
    lon, lat = xy_to_lonlat(cx, cy, crs)
    file = report.path if report is not None else None
    if name is None:
        stem = Path(file).name.split(".")[0] if file else "osm"
        name = f"{stem}@{cx:.0f},{cy:.0f}"
    source: dict[str, Any] = {
        "kind": "osm",
        "file": file,
        "crs": crs,
        "centre_xy": [cx, cy],
        "centre_lonlat": [lon, lat],
        "footprint": footprint,
        "data_extent_xy": [float(v) for v in extent],
        "clipped_to_footprint": bool(clip),
        "wind_from_deg": float(wind_from_deg),
        "n_buildings": len(keep),
        "n_parts": sum(b.is_part for b in keep),
        "height_sources": {s: int(sources[s]) for s in HEIGHT_SOURCES},
        "n_clipped": int(n_clipped),
        "attribution": "© OpenStreetMap contributors (ODbL)",
    }
    return Scene(occ, dx, origin, name=name, source=source, crs=crs, rotation_deg=phi)


def list_tiles(
    buildings: Sequence[Building],
    footprint: float = PAPER_FOOTPRINT,
    step: float | None = None,
    *,
    extent: Extent | None = None,
) -> list[tuple[tuple[float, float], float, int]]:
    """Candidate tile centres over the data, densest first.

    Parameters
    ----------
    buildings
        Buildings in a metric CRS [m].
    footprint
        Side of the tile square [m].
    step
        Spacing of candidate centres [m]; default ``footprint / 2``.
    extent
        ``(xmin, ymin, xmax, ymax)`` [m] the data covers (``LoadReport.extent``); default
        the bounds of all buildings. Only centres whose whole square lies inside are listed.

    Returns
    -------
    ``[(centre_xy, plan_area_fraction, n_buildings), ...]`` sorted by plan-area fraction
    (area of the union of footprints within the square / square area, in [0, 1]),
    highest first; ``n_buildings`` counts centroids in the square as :func:`cut_tile` does.
    Empty when the extent is smaller than one footprint.
    """
    footprint = check_positive("footprint", footprint)
    step = footprint / 2 if step is None else check_positive("step", step)
    if extent is None:
        extent = buildings_extent(buildings)
    xmin, ymin, xmax, ymax = extent
    half = footprint / 2
    if xmax - xmin < footprint or ymax - ymin < footprint:
        return []

    def centres(lo: float, hi: float) -> np.ndarray:
        n = math.floor((hi - lo - footprint) / step + 1e-9) + 1
        used = (n - 1) * step + footprint
        # Centre the grid of candidates so the unused margin is shared by both sides.
        return lo + (hi - lo - used) / 2 + half + step * np.arange(n)

    xs, ys = centres(xmin, xmax), centres(ymin, ymax)
    polygons = np.asarray([b.polygon for b in buildings], dtype=object)
    union = shapely.union_all(polygons) if len(polygons) else shapely.Polygon()
    shapely.prepare(union)
    centroids = _centroids(buildings)
    area = footprint * footprint
    out: list[tuple[tuple[float, float], float, int]] = []
    for x in xs:
        for y in ys:
            square = box(x - half, y - half, x + half, y + half)
            fraction = float(shapely.intersection(union, square).area) / area
            n = int(_in_square(centroids, (x, y), footprint).sum())
            out.append(((float(x), float(y)), min(max(fraction, 0.0), 1.0), n))
    out.sort(key=lambda t: (-t[1], -t[2], t[0][0], t[0][1]))
    return out


def densest_centre(
    buildings: Sequence[Building], footprint: float = PAPER_FOOTPRINT, *, extent: Extent | None = None
) -> tuple[float, float]:
    """Centre (x, y) [m] of the tile with the highest plan-area fraction (see :func:`list_tiles`)."""
    tiles = list_tiles(buildings, footprint, extent=extent)
    if not tiles:
        raise GeometryError(f"the data is smaller than one {footprint:g} m footprint: no tile fits inside it")
    return tiles[0][0]


def load_tile(
    path: str | os.PathLike[str],
    centre: Sequence[float] | None = None,
    centre_lonlat: Sequence[float] | None = None,
    footprint: float = PAPER_FOOTPRINT,
    dx: float = PAPER_DX,
    shape: Sequence[int] = PAPER_SHAPE,
    wind_from_deg: float = 270.0,
    name: str | None = None,
    *,
    clip: bool = False,
    **load_options: Any,
) -> Scene:
    """Load an OSM file and cut one tile: ``centre`` (x, y) [m], or ``centre_lonlat`` (lon, lat) [deg], or the densest tile.

    ``clip`` cuts the buildings at the footprint square (see :func:`cut_tile`);
    ``load_options`` go to :func:`windplan.geometry.osm.load_buildings`
    (``storey_height``, ``default_height``, ``keep_roofs``, ``crs``).
    """
    if centre is not None and centre_lonlat is not None:
        raise GeometryError("give centre (x, y) [m] or centre_lonlat (lon, lat) [deg], not both")
    buildings, report = load_buildings(path, **load_options)
    if centre_lonlat is not None:
        lon, lat = (float(v) for v in centre_lonlat)
        centre = lonlat_to_xy(lon, lat, report.crs)
    if centre is None:
        centre = densest_centre(buildings, footprint, extent=report.extent)
    return cut_tile(buildings, report.crs, centre, footprint, dx, shape, wind_from_deg, name, report=report, clip=clip)
