"""Procedural urban geometry: every family at both scales, determinism, what each family promises, bad input."""

import numpy as np
import pytest
from shapely.geometry import Polygon

from windplan.geometry import GeometryError
from windplan.geometry.procedural import (
    FAMILIES,
    MIXED_FROM,
    SCALES,
    parse_geometry_id,
    procedural_geometry_ids,
    procedural_prisms,
    procedural_scene,
)

SEEDS = range(6)


@pytest.mark.parametrize("scale", sorted(SCALES))
@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_builds_buildings_on_the_site_of_its_scale(family, scale):
    s = SCALES[scale]
    for seed in SEEDS:
        scene = procedural_scene(family, seed, scale)
        assert scene.shape == s.shape and scene.dx == s.dx and scene.origin == (0.0, 0.0, 0.0)
        assert scene.source["family"] == family and scene.source["scale"] == scale and scene.source["seed"] == seed
        assert scene.name == f"{family}-{scale}-s{seed}"
        occ = scene.occupancy
        assert occ.any(), f"{scene.name} is empty"
        # Buildings stand on the site only: the approach flow and the outlet stay clear.
        xs, ys = scene.axis_centres(0), scene.axis_centres(1)
        cols = np.argwhere(occ.any(axis=2))
        x0, y0, x1, y1 = s.site
        assert xs[cols[:, 0]].min() >= x0 - 1e-9 and xs[cols[:, 0]].max() <= x1 + 1e-9
        assert ys[cols[:, 1]].min() >= y0 - 1e-9 and ys[cols[:, 1]].max() <= y1 + 1e-9
        assert scene.heightmap().max() <= s.height[1] + s.dx  # never above the tallest height of the scale
        assert not occ[:, :, -1].any()  # free air below the lid


def test_the_same_arguments_give_the_same_scene_and_seeds_differ():
    for family in FAMILIES:
        a, b = procedural_scene(family, 3), procedural_scene(family, 3)
        assert np.array_equal(a.occupancy, b.occupancy) and a.source == b.source
        others = [procedural_scene(family, k).occupancy for k in (4, 5, 6)]
        assert any(not np.array_equal(a.occupancy, o) for o in others)
    # families differ from each other for the same seed
    grids = {f: procedural_scene(f, 1).occupancy for f in FAMILIES}
    assert len({g.tobytes() for g in grids.values()}) == len(FAMILIES)


def test_towers_have_setbacks_and_courtyards_have_open_yards_or_wings():
    for seed in SEEDS:
        prisms = procedural_prisms("towers", seed)
        stacked = [(a, b) for a in prisms for b in prisms if abs(b.base - a.top) < 1e-9 and b.base > 0]
        assert stacked, "a tower with no tier on top of another"
        setbacks = [(a, b) for a, b in stacked if a.polygon.covers(b.polygon)]
        assert setbacks, "no tier stands on the one below it"  # else the next line would hold for nothing
        assert all(b.polygon.area < a.polygon.area for a, b in setbacks)
    shapes = [p.polygon for seed in SEEDS for p in procedural_prisms("courtyards", seed)]
    non_convex = [p for p in shapes if p.convex_hull.area > 1.03 * p.area]  # rings, L and U shapes
    assert len(non_convex) == len(shapes)
    assert any(isinstance(p, Polygon) and len(p.interiors) == 1 for p in shapes)  # a closed courtyard


def _long_axis_deg(polygon) -> float:
    xy = np.asarray(polygon.minimum_rotated_rectangle.exterior.coords)[:3]
    edges = np.diff(xy, axis=0)
    e = edges[np.argmax(np.linalg.norm(edges, axis=1))]
    return float(np.degrees(np.arctan2(e[1], e[0]))) % 180.0


def test_canyons_are_parallel_slabs():
    for seed in SEEDS:
        slabs = [p.polygon for p in procedural_prisms("canyons", seed)]
        biggest = max(p.area for p in slabs)
        whole = [p for p in slabs if p.area > 0.3 * biggest]  # not the corners the site's edge cut off
        angles = np.array([_long_axis_deg(p) for p in whole])
        ref = angles[0]
        off = np.minimum(np.abs(angles - ref), 180.0 - np.abs(angles - ref))
        assert (off < 3.0).mean() >= 0.8, (seed, angles)


def test_mixed_never_draws_from_the_families_a_training_set_may_hold_out():
    assert set(MIXED_FROM) <= set(FAMILIES) and not {"staggered", "courtyards", "mixed"} & set(MIXED_FROM)


def test_cylinders_are_round():
    for seed in SEEDS:
        for p in procedural_prisms("cylinders", seed):
            r = np.sqrt(p.polygon.area / np.pi)
            assert p.polygon.minimum_rotated_rectangle.area == pytest.approx(4 * r * r, rel=0.02)


def test_every_source_has_a_family():
    from windplan.geometry.procedural import family_of
    from windplan.geometry.windtunnel import scenario1, variant

    assert family_of(procedural_scene("canyons", 2, "city").source) == "canyons"
    assert family_of(variant("scenario2", 4).source) == "scenario2-variant"
    assert family_of(scenario1().source) == "windtunnel"
    assert family_of({"kind": "osm", "file": "x.osm.pbf"}) == "osm"


def test_geometry_ids_round_trip():
    ids = procedural_geometry_ids(["blocks", "mixed"], [0, 12], "city")
    assert ids == ["blocks-city-s0", "blocks-city-s12", "mixed-city-s0", "mixed-city-s12"]
    assert parse_geometry_id("mixed-city-s12") == ("mixed", 12, "city")


def test_bad_input_is_refused_with_a_clear_message():
    with pytest.raises(GeometryError, match="unknown procedural family 'pyramids'; choose one of blocks, staggered"):
        procedural_scene("pyramids", 0)
    with pytest.raises(GeometryError, match="unknown procedural scale 'moon'"):
        procedural_scene("blocks", 0, "moon")
    for seed in (-1, 1.5, True):
        with pytest.raises(GeometryError, match="seed must be an integer >= 0"):
            procedural_scene("blocks", seed)
    with pytest.raises(GeometryError, match="not a procedural geometry id"):
        parse_geometry_id("scenario1-v3")
    with pytest.raises(GeometryError, match="unknown procedural family"):
        procedural_geometry_ids(["blocks", "domes"], [0], "tunnel")
