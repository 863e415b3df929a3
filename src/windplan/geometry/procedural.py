"""Procedural urban geometry: seeded families of building layouts at wind-tunnel and at city scale.

A surrogate that has seen only a few scenes learns those scenes. These families cover the
shapes cities are made of, so that a dataset can hold many geometries and whole families can
be held out to test generalisation:

``blocks``
    A street grid of rectangular blocks of random heights, some lots left empty (squares).
``staggered``
    Irregular layouts: rows of blocks shifted by half a pitch, or buildings of random size
    and orientation scattered without overlap.
``towers``
    A few towers with setbacks (two to four tiers, each narrower than the one below),
    some on a low podium.
``canyons``
    Parallel slabs forming street canyons of height-to-width ratio 0.5, 1, 2 or 3, at a
    random orientation to the wind, some broken into segments.
``courtyards``
    Courtyard blocks (a ring around an open yard), L- and U-shaped buildings.
``cylinders``
    Round towers: scattered, or on an aligned or staggered grid.
``mixed``
    The site cut into two or three strips, each filled by one of ``blocks``, ``towers``,
    ``canyons``, ``cylinders`` (never from ``staggered`` or ``courtyards``, so that those
    two can be held out of a training set whole).

A family draws prisms (a footprint polygon [m] extruded between a base and a top height) on
the *site* of a :class:`ProceduralScale`, the part of the domain where buildings may stand:
it leaves approach flow upstream of it and room for the CFD outlet's sponge downstream, and
at city scale it is a square centred in the domain so that any wind direction keeps both
clear. Footprints are rasterised at cell centres (:func:`windplan.geometry.tiles.rasterise`,
as map tiles are). The same ``(family, seed, scale)`` always gives the same scene; the
scene's ``source`` names the family, seed, scale and what was drawn.

Two scales ship (:data:`SCALES`), similar in cells so that one design serves both:

* ``tunnel``: the 5 m x 3 m x 3 m wind-tunnel domain at 0.125 m (40 x 24 x 24, the planning
  grid of the paper's two scenes), buildings 0.25-1.5 m wide and 0.4-2.2 m tall on
  x 0.9-3.4 m, y 0.3-2.7 m;
* ``city``: 256 m x 256 m x 128 m at 4 m (64 x 64 x 32), buildings 8-60 m wide and 6-60 m
  tall on a 120 m square in the centre (its diagonal, 170 m, keeps 43 m of approach flow
  and clears the outlet sponge at any wind direction).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from itertools import pairwise
from typing import Any

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Point, Polygon, box
from shapely.geometry.base import BaseGeometry

from windplan.geometry.errors import GeometryError, check_positive
from windplan.geometry.scene import Scene, check_shape

Site = tuple[float, float, float, float]
"""``(xmin, ymin, xmax, ymax)`` [m] of the area where buildings may stand."""


@dataclass(frozen=True)
class Prism:
    """A building: footprint ``polygon`` [m] extruded from ``base`` to ``top`` [m above ground]."""

    polygon: BaseGeometry
    base: float
    top: float


@dataclass(frozen=True)
class ProceduralScale:
    """Where and how large the buildings of a procedural scene are.

    Attributes
    ----------
    name
        ``tunnel`` or ``city`` for the shipped scales.
    dx
        Grid spacing [m].
    shape
        ``(nx, ny, nz)`` cells.
    site
        ``(xmin, ymin, xmax, ymax)`` [m] where buildings stand.
    unit
        Typical building width [m]; the families size everything in units of it.
    height
        ``(lowest, tallest)`` building top [m].
    min_gap
        Narrowest street [m]: at least two cells, so the flow resolves it.
    """

    name: str
    dx: float
    shape: tuple[int, int, int]
    site: Site
    unit: float
    height: tuple[float, float]
    min_gap: float

    def __post_init__(self) -> None:
        check_positive("dx", self.dx)
        object.__setattr__(self, "shape", check_shape(self.shape))
        for what, value in (("unit", self.unit), ("min_gap", self.min_gap), *zip(("lowest height", "tallest height"), self.height)):
            check_positive(what, value)
        x0, y0, x1, y1 = (float(v) for v in self.site)
        nx, ny, nz = self.shape
        if not (0 <= x0 < x1 <= nx * self.dx and 0 <= y0 < y1 <= ny * self.dx):
            raise GeometryError(f"site {self.site} does not lie inside the {nx * self.dx:g} m x {ny * self.dx:g} m domain")
        if not self.height[0] <= self.height[1] < nz * self.dx:
            raise GeometryError(f"heights {self.height} must be ordered and below the domain top {nz * self.dx:g} m")


SCALES: dict[str, ProceduralScale] = {
    "tunnel": ProceduralScale("tunnel", 0.125, (40, 24, 24), (0.9, 0.3, 3.4, 2.7), unit=0.5, height=(0.4, 2.2),
                              min_gap=0.25),
    "city": ProceduralScale("city", 4.0, (64, 64, 32), (68.0, 68.0, 188.0, 188.0), unit=20.0, height=(6.0, 60.0),
                            min_gap=8.0),
}
"""The shipped scales (see the module docstring)."""


# --- shapes ------------------------------------------------------------------------------
def _rect(cx: float, cy: float, w: float, length: float, angle_deg: float = 0.0) -> Polygon:
    """A ``w`` x ``length`` [m] rectangle centred at (cx, cy), turned ``angle_deg`` counter-clockwise."""
    r = box(cx - w / 2, cy - length / 2, cx + w / 2, cy + length / 2)
    return affinity.rotate(r, angle_deg, origin=(cx, cy)) if angle_deg else r


def _height(rng: np.random.Generator, s: ProceduralScale, lo: float = 0.0, hi: float = 1.0) -> float:
    """A top height between fractions ``lo`` and ``hi`` of the scale's height range."""
    h0, h1 = s.height
    return float(h0 + (h1 - h0) * rng.uniform(lo, hi))


class _Placer:
    """Places footprints on a site without overlap: each keeps ``gap`` [m] from the others."""

    def __init__(self, site: Site, gap: float) -> None:
        self.site = box(*site)
        self.gap = gap
        self.taken: list[BaseGeometry] = []

    def fits(self, poly: BaseGeometry) -> bool:
        if not self.site.covers(poly):
            return False
        grown = poly.buffer(self.gap, join_style="mitre")
        return not any(grown.intersects(t) for t in self.taken)

    def add(self, poly: BaseGeometry) -> bool:
        if self.fits(poly):
            self.taken.append(poly)
            return True
        return False


def _uniform_point(rng: np.random.Generator, site: Site) -> tuple[float, float]:
    return float(rng.uniform(site[0], site[2])), float(rng.uniform(site[1], site[3]))


# --- families ----------------------------------------------------------------------------
def _blocks(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    street = rng.uniform(s.min_gap, 1.0 * s.unit)
    bw, bl = (rng.uniform(0.6, 1.8) * s.unit for _ in range(2))
    x0, y0, x1, y1 = site
    prisms = []
    xs = np.arange(x0 + rng.uniform(0, street), x1 - bw + 1e-9, bw + street)
    ys = np.arange(y0 + rng.uniform(0, street), y1 - bl + 1e-9, bl + street)
    tall = rng.uniform(0.3, 1.0)  # some grids are low-rise, some reach the tallest heights
    for x in xs:
        for y in ys:
            if rng.random() < 0.12:  # an empty lot: a square
                continue
            prisms.append(Prism(box(x, y, x + bw, y + bl), 0.0, _height(rng, s, 0.0, tall)))
    return prisms


def _staggered(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    x0, y0, x1, y1 = site
    prisms = []
    if rng.random() < 0.5:  # rows shifted by half a pitch
        street = rng.uniform(s.min_gap, 1.2 * s.unit)
        bw, bl = (rng.uniform(0.7, 1.6) * s.unit for _ in range(2))
        pitch_y = bl + street
        for i, x in enumerate(np.arange(x0 + rng.uniform(0, street), x1 - bw + 1e-9, bw + street)):
            shift = 0.5 * pitch_y * (i % 2)
            for y in np.arange(y0 + shift, y1 - bl + 1e-9, pitch_y):
                prisms.append(Prism(box(x, y, x + bw, y + bl), 0.0, _height(rng, s)))
        return prisms
    placer = _Placer(site, s.min_gap)  # buildings of random size and orientation
    for _ in range(400):
        w, length = rng.uniform(0.5, 2.0) * s.unit, rng.uniform(0.5, 2.5) * s.unit
        poly = _rect(*_uniform_point(rng, site), w, length, float(rng.uniform(0, 180)))
        if placer.add(poly):
            prisms.append(Prism(poly, 0.0, _height(rng, s)))
        if len(prisms) >= 14:
            break
    return prisms


def _towers(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    placer = _Placer(site, 1.5 * s.min_gap)
    prisms = []
    n_towers = int(rng.integers(1, 5))
    for _ in range(200):
        if n_towers == 0:
            break
        w, length = rng.uniform(0.8, 1.6) * s.unit, rng.uniform(0.8, 1.6) * s.unit
        angle = float(rng.choice([0.0, rng.uniform(0, 90)]))
        podium = rng.random() < 0.4
        cx, cy = _uniform_point(rng, site)
        outer = _rect(cx, cy, w * (1.6 if podium else 1.0), length * (1.6 if podium else 1.0), angle)
        if not placer.add(outer):
            continue
        n_towers -= 1
        top = _height(rng, s, 0.5, 1.0)
        base = 0.0
        if podium:
            podium_top = min(_height(rng, s, 0.0, 0.15), 0.3 * top)
            prisms.append(Prism(outer, 0.0, podium_top))
            base = podium_top
        tiers = int(rng.integers(2, 5))
        levels = np.sort(rng.uniform(0.25, 0.9, tiers - 1))  # tier tops as fractions of the tower
        shrink = 1.0
        for k, frac in enumerate([*levels, 1.0]):
            tier_top = base + (top - base) * float(frac)
            prisms.append(Prism(_rect(cx, cy, w * shrink, length * shrink, angle), base, tier_top))
            base = tier_top
            shrink *= float(rng.uniform(0.6, 0.85))
            if min(w, length) * shrink < 2 * s.dx:  # a tier thinner than two cells would vanish
                break
    return prisms


def _canyons(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    x0, y0, x1, y1 = site
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    height = _height(rng, s, 0.2, 0.9)
    aspect = float(rng.choice([0.5, 1.0, 2.0, 3.0]))  # canyon height / street width
    street = max(height / aspect, s.min_gap)
    width = rng.uniform(0.5, 1.2) * s.unit
    angle = float(rng.uniform(0, 180))
    span = math.hypot(x1 - x0, y1 - y0)
    region = box(*site)
    prisms = []
    # Slabs across the whole rotated site, cut to it; some broken into segments by side streets.
    n_slabs = int(span // (width + street)) + 1
    for i in range(n_slabs):
        offset = -span / 2 + i * (width + street) + rng.uniform(0, 0.2) * street
        slab = _rect(cx + offset, cy, width, 2 * span)
        pieces = [slab]
        if rng.random() < 0.4:
            cut = _rect(cx + offset, cy + rng.uniform(-0.3, 0.3) * span, 2 * width, max(street, s.min_gap))
            pieces = list(getattr(slab.difference(cut), "geoms", [slab.difference(cut)]))
        for piece in pieces:
            clipped = affinity.rotate(piece, angle, origin=(cx, cy)).intersection(region)
            if clipped.area > (2 * s.dx) ** 2:
                h = height * float(rng.uniform(0.85, 1.15))
                prisms.append(Prism(clipped, 0.0, min(h, s.height[1])))
    return prisms


def _courtyard_shape(rng: np.random.Generator, s: ProceduralScale, cx: float, cy: float) -> BaseGeometry:
    size = rng.uniform(2.0, 3.0) * s.unit
    # wings at least two cells thick, and a yard at least four cells wide, so the grid resolves both
    wing = float(np.clip(rng.uniform(0.22, 0.35) * size, 2 * s.dx, (size - 4 * s.dx) / 2))
    outer = _rect(cx, cy, size, size * rng.uniform(0.8, 1.3))
    x0, y0, x1, y1 = outer.bounds
    kind = rng.choice(["courtyard", "L", "U"])
    if kind == "courtyard":  # a ring around an open yard (an interior ring: the yard stays open)
        shape = outer.difference(box(x0 + wing, y0 + wing, x1 - wing, y1 - wing))
    elif kind == "L":
        shape = outer.difference(box(x0 + wing, y0 + wing, x1 + 1, y1 + 1))
    else:
        shape = outer.difference(box(x0 + wing, y0 + wing, x1 - wing, y1 + 1))
    return affinity.rotate(shape, float(rng.uniform(0, 360)), origin=(cx, cy))


def _courtyards(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    placer = _Placer(site, s.min_gap)
    prisms = []
    want = int(rng.integers(2, 6))
    for _ in range(300):
        shape = _courtyard_shape(rng, s, *_uniform_point(rng, site))
        if placer.add(shape):
            prisms.append(Prism(shape, 0.0, _height(rng, s, 0.0, 0.7)))
        if len(prisms) >= want:
            break
    return prisms


def _cylinders(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    x0, y0, x1, y1 = site
    radius = rng.uniform(0.25, 0.8) * s.unit
    same_height = rng.random() < 0.5
    h = _height(rng, s, 0.3, 1.0)
    arrangement = rng.choice(["aligned", "staggered", "scattered"])
    centres: list[tuple[float, float]] = []
    if arrangement == "scattered":
        placer = _Placer(site, s.min_gap)
        for _ in range(300):
            c = _uniform_point(rng, site)
            if placer.add(Point(c).buffer(radius)):
                centres.append(c)
            if len(centres) >= 12:
                break
    else:
        pitch = 2 * radius + rng.uniform(s.min_gap, 2.0 * radius + s.min_gap)
        for i, x in enumerate(np.arange(x0 + radius, x1 - radius + 1e-9, pitch)):
            shift = pitch / 2 * (i % 2) if arrangement == "staggered" else 0.0
            for y in np.arange(y0 + radius + shift, y1 - radius + 1e-9, pitch):
                centres.append((float(x), float(y)))
    return [Prism(Point(c).buffer(radius, quad_segs=16), 0.0, h if same_height else _height(rng, s, 0.3, 1.0))
            for c in centres]


#: The families :func:`_mixed` combines (see the module docstring for why not all of them).
MIXED_FROM = ("blocks", "towers", "canyons", "cylinders")


def _mixed(rng: np.random.Generator, s: ProceduralScale, site: Site) -> list[Prism]:
    x0, y0, x1, y1 = site
    n = int(rng.integers(2, 4))
    along_x = rng.random() < 0.5
    edges = np.linspace(x0 if along_x else y0, x1 if along_x else y1, n + 1)
    # Narrower strips than a whole site: buildings a little smaller, so that each strip holds several.
    smaller = replace(s, unit=s.unit * 0.7)
    prisms = []
    for a, b in pairwise(edges):
        strip = (a, y0, b - s.min_gap / 2, y1) if along_x else (x0, a, x1, b - s.min_gap / 2)
        prisms += _FAMILY_BUILDERS[str(rng.choice(MIXED_FROM))](rng, smaller, strip)
    return prisms


_FAMILY_BUILDERS: dict[str, Callable[[np.random.Generator, ProceduralScale, Site], list[Prism]]] = {
    "blocks": _blocks, "staggered": _staggered, "towers": _towers, "canyons": _canyons,
    "courtyards": _courtyards, "cylinders": _cylinders, "mixed": _mixed,
}

FAMILIES: tuple[str, ...] = tuple(_FAMILY_BUILDERS)
"""The procedural families, in a fixed order."""


# --- scenes ------------------------------------------------------------------------------
def check_family(family: str) -> str:
    """``family`` if it is a known procedural family, else :class:`GeometryError` naming the choices."""
    if family not in _FAMILY_BUILDERS:
        raise GeometryError(f"unknown procedural family {family!r}; choose one of {', '.join(FAMILIES)}")
    return family


def scale_of(scale: str | ProceduralScale) -> ProceduralScale:
    """A scale by name (``tunnel``, ``city``) or as given."""
    if isinstance(scale, ProceduralScale):
        return scale
    if scale not in SCALES:
        raise GeometryError(f"unknown procedural scale {scale!r}; choose one of {', '.join(SCALES)}")
    return SCALES[scale]


def procedural_prisms(family: str, seed: int, scale: str | ProceduralScale = "tunnel") -> list[Prism]:
    """The prisms of one procedural layout (the same arguments give the same prisms)."""
    check_family(family)
    s = scale_of(scale)
    if isinstance(seed, bool) or not float(seed).is_integer() or int(seed) < 0:
        raise GeometryError(f"a procedural seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng([int(seed), zlib.crc32(family.encode()), zlib.crc32(s.name.encode())])
    for _ in range(20):  # a draw can leave the site empty (e.g. nothing fitted): draw again
        prisms = [p for p in _FAMILY_BUILDERS[family](rng, s, s.site) if not p.polygon.is_empty and p.top > p.base]
        if prisms:
            return prisms
    raise GeometryError(f"procedural family {family!r} placed no building on the {s.name} site for seed {seed}")


def procedural_scene(family: str, seed: int, scale: str | ProceduralScale = "tunnel", name: str | None = None) -> Scene:
    """A seeded scene of one procedural family, in the world frame (wind along +x from x = 0).

    Parameters
    ----------
    family
        One of :data:`FAMILIES`.
    seed
        Integer >= 0; the same ``(family, seed, scale)`` gives the same scene.
    scale
        ``"tunnel"``, ``"city"`` (see :data:`SCALES`) or a :class:`ProceduralScale`.
    name
        Scene name; default ``"<family>-<scale>-s<seed>"`` (a valid dataset geometry id).

    Raises
    ------
    GeometryError
        An unknown family or scale, a negative or non-integer seed.
    """
    from windplan.geometry.tiles import rasterise

    s = scale_of(scale)
    prisms = procedural_prisms(family, seed, s)
    occ, _ = rasterise([p.polygon for p in prisms], [(p.base, p.top) for p in prisms], s.dx, (0.0, 0.0, 0.0), s.shape)
    union = shapely.union_all([p.polygon for p in prisms])
    site_area = (s.site[2] - s.site[0]) * (s.site[3] - s.site[1])
    source = {
        "kind": "procedural",
        "family": family,
        "seed": int(seed),
        "scale": s.name,
        "scale_params": {k: v for k, v in asdict(s).items() if k != "name"},
        "n_buildings": len(prisms),
        "site_area_fraction": round(float(union.area) / site_area, 4),
        "max_height_m": round(max(p.top for p in prisms), 3),
        "mean_height_m": round(float(np.mean([p.top for p in prisms])), 3),
    }
    return Scene(occ, s.dx, (0.0, 0.0, 0.0), name=name or f"{family}-{s.name}-s{int(seed)}", source=source)


def procedural_geometry_ids(families: Sequence[str], seeds: Sequence[int], scale: str) -> list[str]:
    """Dataset geometry ids ``"<family>-<scale>-s<seed>"`` for every family and seed."""
    return [f"{check_family(f)}-{scale_of(scale).name}-s{int(k)}" for f in families for k in seeds]


def parse_geometry_id(geometry_id: str) -> tuple[str, int, str]:
    """``(family, seed, scale)`` of a procedural geometry id, or :class:`GeometryError`."""
    try:
        family, scale, seed = geometry_id.rsplit("-", 2)
        if not seed.startswith("s"):
            raise ValueError
        return check_family(family), int(seed[1:]), scale_of(scale).name
    except (ValueError, GeometryError):
        raise GeometryError(f"{geometry_id!r} is not a procedural geometry id <family>-<scale>-s<seed>") from None


def family_of(source: Mapping[str, Any]) -> str:
    """The geometry family a scene's (or a shard sample's) ``source`` belongs to, for splitting datasets.

    Procedural scenes name theirs; OpenStreetMap tiles are ``osm``; random variants of a
    built-in tunnel scene are ``<scene>-variant``; other sources are their ``kind``.
    """
    kind = source.get("kind", "unknown")
    if kind == "procedural":
        return str(source["family"])
    if kind == "windtunnel" and "variant_of" in source:
        return f"{source['variant_of']}-variant"
    return str(kind)
