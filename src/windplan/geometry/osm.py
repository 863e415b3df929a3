"""Buildings from OpenStreetMap: offline ``.osm.pbf`` / ``.osm`` files, or one Overpass query.

Everything is read with pyosmium. Closed building ways and ``type=multipolygon`` building
relations become polygons (courtyards, the inner rings of a relation, stay open), projected
to the local UTM zone in metres, with a height and a base height in metres above ground:

* ``height`` tag (units parsed: ``"12"``, ``"12 m"``, ``"12.5m"``, ``"40 ft"``, ``"40'"``),
  else ``building:levels`` x ``storey_height``, else ``default_height``;
* ``min_height``, else ``building:min_level`` x ``storey_height``, else 0.

Simple 3D Buildings: when a building outline contains ``building:part`` objects, the parts
describe its shape and the outline is dropped. ``building=roof`` canopies (open at the
sides) are skipped by default. Ways cut at the extract's edge (nodes missing from the
file) are skipped and counted, never a crash. Every count is in the :class:`LoadReport`.

The online path (:mod:`windplan.geometry.overpass`) sends exactly one query and saves the
response to a local ``.osm`` file that :func:`load_buildings` then reads, so every online
result can be reproduced offline. OSM data is (c) OpenStreetMap contributors, ODbL.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import osmium
import shapely
from pyproj import CRS, Transformer
from pyproj.aoi import AreaOfInterest
from pyproj.database import query_utm_crs_info
from pyproj.exceptions import CRSError
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from windplan.geometry.errors import GeometryError, check_positive

#: File names pyosmium reads here (the format follows the suffix).
SUPPORTED_SUFFIXES: tuple[str, ...] = (".osm.pbf", ".pbf", ".osm", ".osm.gz", ".osm.bz2")

#: Offline extracts shipped in ``data/osm`` (see its README), named in error messages.
OFFLINE_HINT = "data/osm/helsinki_centre.osm.pbf"

#: Where each building's height came from, in report order.
HEIGHT_SOURCES: tuple[str, str, str] = ("height", "levels", "default")

_FEET = 0.3048
_INCH = 0.0254
# A number with a dot or a single decimal comma ("12,5" occurs in Nordic data).
_NUMBER = r"[+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)"
_METRES = re.compile(rf"^\s*({_NUMBER})\s*(?:m|meters?|metres?)?\s*$", re.IGNORECASE)
_FEET_RE = re.compile(rf"^\s*({_NUMBER})\s*(?:ft|feet|foot|')\s*$", re.IGNORECASE)
_FEET_INCHES = re.compile(rf"^\s*({_NUMBER})\s*'\s*({_NUMBER})\s*(?:\"|'')\s*$")
# Taller than any building on Earth: a typo or a wrong unit, not a height.
_MAX_HEIGHT = 1000.0
_MAX_LEVELS = 300.0


@dataclass(frozen=True)
class Building:
    """One building (or building part) as a prism.

    Attributes
    ----------
    polygon
        Footprint in the local metric CRS of the :class:`LoadReport` [m]; a Polygon or a
        MultiPolygon, interior rings (courtyards) open.
    height
        Top of the building above ground [m].
    min_height
        Bottom of the building above ground [m] (0 unless it floats, e.g. a bridge part).
    osm_id
        ``"w<id>"`` for a way, ``"r<id>"`` for a relation.
    height_source
        ``"height"`` (tag), ``"levels"`` (``building:levels`` x storey) or ``"default"``.
    is_part
        True for a ``building:part`` (Simple 3D Buildings), False for an outline.
    """

    polygon: Polygon | MultiPolygon
    height: float
    min_height: float
    osm_id: str
    height_source: str
    is_part: bool


@dataclass(frozen=True)
class LoadReport:
    """What :func:`load_buildings` read, kept, repaired and skipped.

    Attributes
    ----------
    path
        The file that was read.
    crs
        The local metric CRS of every polygon, e.g. ``"EPSG:32635"`` (UTM zone 35N).
    extent
        ``(xmin, ymin, xmax, ymax)`` [m, in ``crs``]: the projected bounding box of the
        file's node locations, the area the data covers.
    bbox_lonlat
        ``(west, south, east, north)`` [deg] of the file's node locations.
    n_buildings
        Buildings returned (outlines + parts).
    n_parts
        Of those, ``building:part`` objects.
    height_sources
        How many returned heights came from each of :data:`HEIGHT_SOURCES`.
    n_height_unparseable
        ``height`` (or ``min_height``) tags that could not be read as a length; these
        buildings fell back to levels or the default.
    n_levels_unparseable
        ``building:levels`` / ``building:min_level`` tags that were not a number >= 0.
    n_min_height_adjusted
        Buildings whose base was not below their top (the base was dropped to 0, or the top
        raised one storey above a base from tags when the top itself was a guess).
    n_edge_cut
        Building ways and relations cut at the extract's edge (nodes or member ways
        missing from the file): skipped.
    n_not_closed
        Building ways that are not closed rings: skipped.
    n_repaired
        Invalid polygons repaired with :func:`shapely.make_valid` (polygonal parts kept).
    n_invalid_skipped
        Polygons with no usable area after repair, or that pyosmium could not assemble.
    n_roofs_skipped
        ``building=roof`` canopies skipped (``keep_roofs=False``).
    n_outlines_replaced
        Outlines dropped because ``building:part`` objects inside them describe the building.
    n_nodes_skipped
        Buildings mapped as a single node (no footprint): skipped.
    """

    path: str
    crs: str
    extent: tuple[float, float, float, float]
    bbox_lonlat: tuple[float, float, float, float]
    n_buildings: int = 0
    n_parts: int = 0
    height_sources: dict[str, int] = field(default_factory=lambda: {s: 0 for s in HEIGHT_SOURCES})
    n_height_unparseable: int = 0
    n_levels_unparseable: int = 0
    n_min_height_adjusted: int = 0
    n_edge_cut: int = 0
    n_not_closed: int = 0
    n_repaired: int = 0
    n_invalid_skipped: int = 0
    n_roofs_skipped: int = 0
    n_outlines_replaced: int = 0
    n_nodes_skipped: int = 0

    def as_dict(self) -> dict[str, Any]:
        """Plain data for logs, JSON and :attr:`windplan.geometry.scene.Scene.source`."""
        out = asdict(self)
        out["extent"] = list(self.extent)
        out["bbox_lonlat"] = list(self.bbox_lonlat)
        return out


# --- tags --------------------------------------------------------------------------------
def _to_float(text: str) -> float:
    return float(text.replace(",", "."))


def parse_length(value: str | None) -> float | None:
    """A length tag in metres, or None when it cannot be read.

    Accepts a plain number (metres), ``"12 m"``, ``"12.5m"``, ``"12,5"``, ``"40 ft"``,
    ``"40'"`` and ``"40'6\\""`` (feet and inches). Negative, non-finite and absurd values
    (over 1000 m) give None, as do ranges and lists (``"12-15"``, ``"12;15"``).
    """
    if value is None:
        return None
    text = str(value).strip()
    metres: float | None = None
    if m := _METRES.match(text):
        metres = _to_float(m.group(1))
    elif m := _FEET_RE.match(text):
        metres = _to_float(m.group(1)) * _FEET
    elif m := _FEET_INCHES.match(text):
        metres = _to_float(m.group(1)) * _FEET + _to_float(m.group(2)) * _INCH
    if metres is None or not math.isfinite(metres) or metres < 0.0 or metres > _MAX_HEIGHT:
        return None
    return metres


def parse_levels(value: str | None) -> float | None:
    """A ``building:levels``-style count (may be fractional), or None when it is not a number >= 0."""
    if value is None:
        return None
    text = str(value).strip()
    if not re.fullmatch(_NUMBER, text):
        return None
    levels = _to_float(text)
    if not math.isfinite(levels) or levels < 0.0 or levels > _MAX_LEVELS:
        return None
    return levels


def building_heights(
    tags: dict[str, str], storey_height: float = 3.0, default_height: float = 9.0
) -> tuple[float, float, str, dict[str, int]]:
    """Top and base height [m] of one building from its tags.

    Parameters
    ----------
    tags
        The OSM tags of the building or part.
    storey_height
        Height of one storey [m], for ``building:levels`` and ``building:min_level``.
    default_height
        Height [m] of a building with neither a usable ``height`` nor ``building:levels``.

    Returns
    -------
    ``(height, min_height, source, problems)``: ``source`` is one of
    :data:`HEIGHT_SOURCES`; ``problems`` counts ``height_unparseable``,
    ``levels_unparseable`` and ``min_height_adjusted`` (0 or 1 each).
    """
    problems = {"height_unparseable": 0, "levels_unparseable": 0, "min_height_adjusted": 0}
    height = parse_length(tags.get("height"))
    source = "height"
    if height is not None and height <= 0.0:
        height = None  # "height=0" says nothing about the building's size
    if height is None:
        if "height" in tags:
            problems["height_unparseable"] = 1
        levels = parse_levels(tags.get("building:levels"))
        if levels is not None and levels > 0.0:
            height, source = levels * storey_height, "levels"
        else:
            if "building:levels" in tags:
                problems["levels_unparseable"] = 1
            height, source = default_height, "default"

    base = parse_length(tags.get("min_height"))
    if base is None:
        if "min_height" in tags:
            problems["height_unparseable"] = 1
        min_level = parse_levels(tags.get("building:min_level"))
        if min_level is None and "building:min_level" in tags:
            problems["levels_unparseable"] = 1
        base = min_level * storey_height if min_level is not None else 0.0

    if base >= height:
        problems["min_height_adjusted"] = 1
        if source == "height":
            base = 0.0  # the top was measured: trust it over the base
        else:
            height = base + storey_height  # the top was a guess: one storey above the base
    return float(height), float(base), source, problems


def _is_on(value: str | None) -> bool:
    return value is not None and value.strip().lower() != "no"


# --- projection --------------------------------------------------------------------------
def utm_crs(lon: float, lat: float) -> str:
    """The WGS 84 UTM zone containing (``lon``, ``lat``) [deg], as ``"EPSG:326xx"`` / ``"EPSG:327xx"``."""
    if not (math.isfinite(lon) and math.isfinite(lat) and -180.0 <= lon <= 180.0 and -80.0 <= lat <= 84.0):
        raise GeometryError(f"no UTM zone for lon={lon!r}, lat={lat!r} (UTM covers 80 S to 84 N)")
    infos = query_utm_crs_info(datum_name="WGS 84", area_of_interest=AreaOfInterest(lon, lat, lon, lat))
    zone = min(int((lon + 180.0) // 6.0) + 1, 60)
    expected = str((32600 if lat >= 0.0 else 32700) + zone)
    codes = [i.code for i in infos if i.auth_name == "EPSG" and i.code[:3] in ("326", "327")]
    # On a zone boundary pyproj offers both neighbours; the arithmetic zone breaks the tie.
    code = expected if expected in codes or not codes else codes[0]
    return f"EPSG:{code}"


def _project(geoms: list[BaseGeometry], transformer: Transformer) -> np.ndarray:
    def fn(xy: np.ndarray) -> np.ndarray:
        x, y = transformer.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    if not geoms:
        return np.empty(0, dtype=object)
    # One vectorised call for all coordinates of all buildings.
    return shapely.transform(np.asarray(geoms, dtype=object), fn)


def _projected_extent(bbox: tuple[float, float, float, float], transformer: Transformer) -> tuple[float, float, float, float]:
    west, south, east, north = bbox
    # UTM bends meridians: sample the whole boundary, not just the corners.
    t = np.linspace(0.0, 1.0, 33)
    lon = np.concatenate([west + (east - west) * t, np.full_like(t, east), east - (east - west) * t, np.full_like(t, west)])
    lat = np.concatenate([np.full_like(t, south), south + (north - south) * t, np.full_like(t, north), north - (north - south) * t])
    x, y = transformer.transform(lon, lat)
    return float(np.min(x)), float(np.min(y)), float(np.max(x)), float(np.max(y))


# --- reading -----------------------------------------------------------------------------
def _check_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    name = p.name.lower()
    if not any(name.endswith(s) for s in SUPPORTED_SUFFIXES):
        raise GeometryError(
            f"unsupported OSM file {str(p)!r}: the name must end in one of {', '.join(SUPPORTED_SUFFIXES)}"
        )
    if not p.is_file():
        raise GeometryError(f"OSM file {str(p)!r} does not exist (offline extracts live in data/osm/, e.g. {OFFLINE_HINT})")
    return p


@dataclass
class _Raw:
    """A building as read, before projection: lon/lat geometry and tags."""

    osm_id: str
    geom: BaseGeometry
    tags: dict[str, str]


def _read(path: Path) -> tuple[list[_Raw], dict[str, int], tuple[float, float, float, float] | None]:
    """Read building areas and the counts of what could not become one."""
    wkb = osmium.geom.WKBFactory()
    counts: Counter[str] = Counter()
    raws: list[_Raw] = []
    # Ways: id -> all node locations valid (needed to tell cut relations from broken ones).
    way_complete: dict[int, bool] = {}
    building_ways: dict[int, tuple[list[tuple[float, float]], dict[str, str]]] = {}  # closed, complete
    building_rels: dict[int, list[int]] = {}  # id -> member way ids
    rel_areas: set[int] = set()
    cut: set[str] = set()  # ids, as a way can be seen both as a way and as a failed area
    lon_lo = lat_lo = math.inf
    lon_hi = lat_hi = -math.inf

    # First pass (relations) only assembles building multipolygons; the second pass yields
    # every node, way and area so the extent and the cut ways can be counted.
    first_pass = osmium.filter.KeyFilter("building", "building:part")
    processor = osmium.FileProcessor(str(path)).with_areas(first_pass)
    try:
        for obj in processor:
            if obj.is_node():
                loc = obj.location
                if loc.valid():
                    lon, lat = loc.lon, loc.lat
                    lon_lo, lon_hi = min(lon_lo, lon), max(lon_hi, lon)
                    lat_lo, lat_hi = min(lat_lo, lat), max(lat_hi, lat)
                if "building" in obj.tags or "building:part" in obj.tags:
                    counts["nodes_skipped"] += 1
            elif obj.is_way():
                complete = all(n.location.valid() for n in obj.nodes)
                way_complete[obj.id] = complete
                if _is_on(obj.tags.get("building")) or _is_on(obj.tags.get("building:part")):
                    if not complete:
                        cut.add(f"w{obj.id}")
                    elif not obj.is_closed():
                        counts["not_closed"] += 1
                    else:
                        # Kept in case the area assembler rejects the ring (a bow-tie):
                        # make_valid can still recover its footprint.
                        ring = [(n.location.lon, n.location.lat) for n in obj.nodes]
                        building_ways[obj.id] = (ring, dict(obj.tags))
            elif obj.is_relation():
                tags = obj.tags
                if tags.get("type") == "multipolygon" and (_is_on(tags.get("building")) or _is_on(tags.get("building:part"))):
                    building_rels[obj.id] = [m.ref for m in obj.members if m.type == "w"]
            elif obj.is_area():
                tags = obj.tags
                if not (_is_on(tags.get("building")) or _is_on(tags.get("building:part"))):
                    continue
                oid = ("w" if obj.from_way() else "r") + str(obj.orig_id())
                if not obj.from_way():
                    rel_areas.add(obj.orig_id())
                try:
                    geom = shapely.from_wkb(bytes.fromhex(wkb.create_multipolygon(obj)))
                except osmium.InvalidLocationError:
                    # A ring with a node outside the extract: pyosmium cannot build it.
                    cut.add(oid)
                    continue
                except RuntimeError:
                    # An invalid ring: a way is rebuilt from its nodes below and repaired;
                    # a relation is lost.
                    if not obj.from_way():
                        counts["invalid_skipped"] += 1
                    continue
                raws.append(_Raw(oid, geom, dict(tags)))
    except RuntimeError as err:
        raise GeometryError(f"cannot read OSM file {str(path)!r}: {err}") from None

    for rid, members in building_rels.items():
        if rid in rel_areas:
            continue
        if any(not way_complete.get(m, False) for m in members):
            cut.add(f"r{rid}")  # member ways or their nodes lie outside the extract
        else:
            counts["invalid_skipped"] += 1
    # Closed, complete building ways that gave no area have an invalid ring; make_valid
    # (in load_buildings, after projection) repairs or rejects them.
    way_areas = {r.osm_id for r in raws if r.osm_id.startswith("w")}
    for wid, (ring, tags) in building_ways.items():
        if f"w{wid}" in way_areas:
            continue
        if len(ring) < 4:
            counts["invalid_skipped"] += 1  # fewer than three distinct corners
            continue
        raws.append(_Raw(f"w{wid}", Polygon(ring), tags))

    counts["edge_cut"] = len(cut)
    bbox = (lon_lo, lat_lo, lon_hi, lat_hi) if math.isfinite(lon_lo) else None
    return raws, dict(counts), bbox


def _polygonal(geom: BaseGeometry) -> Polygon | MultiPolygon | None:
    """The polygonal part of ``geom`` (after make_valid), or None when it has no area."""
    if isinstance(geom, (Polygon, MultiPolygon)):
        return geom if not geom.is_empty and geom.area > 0.0 else None
    parts: list[Polygon] = []
    for g in getattr(geom, "geoms", []):
        if isinstance(g, Polygon):
            parts.append(g)
        elif isinstance(g, MultiPolygon):
            parts.extend(g.geoms)
    parts = [p for p in parts if not p.is_empty and p.area > 0.0]
    if not parts:
        return None
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def repair_polygon(geom: BaseGeometry) -> tuple[Polygon | MultiPolygon | None, bool]:
    """A valid polygonal version of ``geom`` and whether it had to be repaired.

    Invalid geometry (a bow-tie, a self-touching ring) goes through
    :func:`shapely.make_valid`; only its polygonal parts are kept (lines and points that
    the repair produces have no footprint). Returns ``(None, repaired)`` when nothing with
    an area is left.
    """
    if geom.is_valid:
        return _polygonal(_single(geom)), False
    return _polygonal(_single(shapely.make_valid(geom))), True


def _single(geom: BaseGeometry) -> BaseGeometry:
    # pyosmium always writes MultiPolygons; a single ring reads better as a Polygon.
    if isinstance(geom, MultiPolygon) and len(geom.geoms) == 1:
        return geom.geoms[0]
    return geom


def load_buildings(
    path: str | os.PathLike[str],
    *,
    storey_height: float = 3.0,
    default_height: float = 9.0,
    keep_roofs: bool = False,
    crs: str | None = None,
) -> tuple[list[Building], LoadReport]:
    """Read the buildings of an OSM file, offline, as prisms in a local metric CRS.

    Parameters
    ----------
    path
        A ``.osm.pbf`` / ``.pbf`` or ``.osm`` (XML, also ``.osm.gz`` / ``.osm.bz2``) file,
        e.g. ``data/osm/helsinki_centre.osm.pbf`` or a file saved by :func:`~windplan.geometry.overpass.fetch_overpass`.
    storey_height
        Height of one storey [m] for ``building:levels`` and ``building:min_level``.
    default_height
        Height [m] of buildings without a usable ``height`` or ``building:levels`` tag.
    keep_roofs
        Keep ``building=roof`` canopies (as solid prisms); skipped by default because the
        wind blows under them.
    crs
        Target CRS; by default the UTM zone of the data's centre (``"EPSG:326xx"``).

    Returns
    -------
    ``(buildings, report)``: the buildings, sorted by ``osm_id``, and a :class:`LoadReport`
    with the CRS, the data extent and the counts of everything kept, repaired or skipped.

    Raises
    ------
    GeometryError
        A missing, unreadable or corrupt file, an unsupported suffix, a file without nodes,
        or non-positive heights.
    """
    storey_height = check_positive("storey_height", storey_height)
    default_height = check_positive("default_height", default_height)
    p = _check_path(path)
    raws, counts, bbox = _read(p)
    if bbox is None:
        raise GeometryError(f"OSM file {str(p)!r} holds no nodes with a location: nothing to load")

    lon_c, lat_c = (bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2
    if crs is None:
        crs = utm_crs(lon_c, lat_c)
    try:
        crs_obj = CRS.from_user_input(crs)
    except CRSError as err:
        raise GeometryError(f"unknown CRS {crs!r}: {err}") from None
    if not crs_obj.is_projected:
        raise GeometryError(f"CRS {crs!r} is not a projected (metric) CRS")
    transformer = Transformer.from_crs("EPSG:4326", crs_obj, always_xy=True)
    extent = _projected_extent(bbox, transformer)

    stats: Counter[str] = Counter(counts)
    kept: list[_Raw] = []
    for raw in raws:
        roof = raw.tags.get("building", "").strip().lower() == "roof" and not _is_on(raw.tags.get("building:part"))
        if roof and not keep_roofs:
            stats["roofs_skipped"] += 1
            continue
        kept.append(raw)
    projected = _project([r.geom for r in kept], transformer)

    records: list[tuple[_Raw, Polygon | MultiPolygon]] = []
    for raw, geom in zip(kept, projected):
        poly, repaired = repair_polygon(geom)
        stats["repaired"] += int(repaired)
        if poly is None:
            stats["invalid_skipped"] += 1
            continue
        records.append((raw, poly))

    # Simple 3D Buildings: an outline with parts inside is described by those parts.
    is_part = [_is_on(raw.tags.get("building:part")) for raw, _ in records]
    outline_idx = [i for i, part in enumerate(is_part) if not part]
    part_idx = [i for i, part in enumerate(is_part) if part]
    dropped: set[int] = set()
    if outline_idx and part_idx:
        tree = shapely.STRtree([records[i][1] for i in outline_idx])
        points = shapely.point_on_surface([records[i][1] for i in part_idx])
        _, hit = tree.query(points, predicate="within")
        dropped = {outline_idx[int(h)] for h in np.unique(hit)}
    stats["outlines_replaced"] += len(dropped)

    buildings: list[Building] = []
    sources: Counter[str] = Counter()
    for i, (raw, poly) in enumerate(records):
        if i in dropped:
            continue
        height, base, source, problems = building_heights(raw.tags, storey_height, default_height)
        for key, n in problems.items():
            stats[key] += n
        sources[source] += 1
        buildings.append(Building(poly, height, base, raw.osm_id, source, is_part[i]))
    buildings.sort(key=lambda b: (b.osm_id[0], int(b.osm_id[1:])))

    report = LoadReport(
        path=str(p),
        crs=crs_obj.to_string(),
        extent=extent,
        bbox_lonlat=bbox,
        n_buildings=len(buildings),
        n_parts=sum(b.is_part for b in buildings),
        height_sources={s: int(sources[s]) for s in HEIGHT_SOURCES},
        n_height_unparseable=stats["height_unparseable"],
        n_levels_unparseable=stats["levels_unparseable"],
        n_min_height_adjusted=stats["min_height_adjusted"],
        n_edge_cut=stats["edge_cut"],
        n_not_closed=stats["not_closed"],
        n_repaired=stats["repaired"],
        n_invalid_skipped=stats["invalid_skipped"],
        n_roofs_skipped=stats["roofs_skipped"],
        n_outlines_replaced=stats["outlines_replaced"],
        n_nodes_skipped=stats["nodes_skipped"],
    )
    return buildings, report
