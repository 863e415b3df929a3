"""Tiles: cutting footprints out of the real extracts, rasterising, rotating, listing dense tiles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import MultiPolygon, Polygon, box

from windplan.geometry.errors import GeometryError, GeometryWarning
from windplan.geometry.osm import Building, LoadReport, load_buildings
from windplan.geometry.rotation import to_model_frame
from windplan.geometry.scene import Scene
from windplan.geometry.tiles import (
    cut_tile,
    densest_centre,
    list_tiles,
    load_tile,
    lonlat_to_xy,
    rasterise,
    xy_to_lonlat,
)

DATA = Path(__file__).resolve().parents[2] / "data" / "osm"
HELSINKI = DATA / "helsinki_centre.osm.pbf"
KOTKA = DATA / "kotka.osm.pbf"
CRS = "EPSG:32635"


@pytest.fixture(scope="module")
def helsinki() -> tuple[list[Building], LoadReport]:
    return load_buildings(HELSINKI)


@pytest.fixture(scope="module")
def kotka() -> tuple[list[Building], LoadReport]:
    return load_buildings(KOTKA)


@pytest.fixture(scope="module")
def helsinki_tiles(helsinki: tuple[list[Building], LoadReport]) -> list[tuple[tuple[float, float], float, int]]:
    return list_tiles(helsinki[0], extent=helsinki[1].extent)


@pytest.fixture(scope="module")
def helsinki_tile(helsinki: tuple[list[Building], LoadReport], helsinki_tiles: list) -> Scene:
    buildings, report = helsinki
    return cut_tile(buildings, report.crs, helsinki_tiles[0][0], report=report)


def building(poly: Polygon | MultiPolygon, height: float = 20.0, min_height: float = 0.0, osm_id: str = "w1") -> Building:
    return Building(poly, height, min_height, osm_id, "height", False)


# Synthetic buildings near a UTM point in Helsinki (metres in EPSG:32635).
X0, Y0 = 385_000.0, 6_672_000.0
EXTENT = (X0 - 1000.0, Y0 - 1000.0, X0 + 1000.0, Y0 + 1000.0)


# --- the real Helsinki tile -----------------------------------------------------------------
def test_tile_grid_origin_crs(helsinki_tile: Scene, helsinki_tiles: list) -> None:
    s = helsinki_tile
    centre = helsinki_tiles[0][0]
    assert s.shape == (256, 256, 80) and s.dx == 4.0
    assert s.crs == CRS and s.rotation_deg == 0.0
    assert s.origin == pytest.approx((centre[0] - 512.0, centre[1] - 512.0, 0.0))
    assert s.name.startswith("helsinki_centre@")
    src = s.source
    assert src["file"].endswith("helsinki_centre.osm.pbf") and src["footprint"] == 500.0
    assert src["centre_xy"] == pytest.approx(list(centre))
    assert src["n_buildings"] == helsinki_tiles[0][2] > 50
    assert sum(src["height_sources"].values()) == src["n_buildings"]
    lon, lat = src["centre_lonlat"]
    assert 24.93 < lon < 24.96 and 60.16 < lat < 60.18


def test_tile_is_dense_and_solid_sits_on_heights(helsinki_tile: Scene) -> None:
    occ = helsinki_tile.occupancy
    assert occ.any() and not occ[:, :, -1].any()  # nothing reaches 320 m
    # Buildings sit in the footprint square (kept whole, so a little beyond it), not at the domain's sides.
    cols = np.argwhere(occ.any(axis=2))
    assert cols.min() >= 128 - 62 - 15 and cols.max() <= 128 + 62 + 15
    assert 0.05 < helsinki_tile.plan_area_fraction() < 0.25
    assert helsinki_tile.heightmap().max() >= 30.0  # the tallest tagged buildings


@pytest.mark.parametrize("wind_from_deg", [180.0, 90.0, 0.0])
def test_rotation_matches_model_frame(helsinki: tuple[list[Building], LoadReport], helsinki_tile: Scene, wind_from_deg: float) -> None:
    buildings, report = helsinki
    centre = helsinki_tile.source["centre_xy"]
    rotated = cut_tile(buildings, report.crs, centre, wind_from_deg=wind_from_deg, report=report)
    reference = to_model_frame(helsinki_tile, wind_from_deg)
    assert rotated.rotation_deg == reference.rotation_deg == (270.0 - wind_from_deg) % 360.0
    assert rotated.origin == helsinki_tile.origin
    # Polygons rotated by a multiple of 90 deg about the domain centre land on the same cell centres.
    np.testing.assert_array_equal(rotated.occupancy, reference.occupancy)
    assert rotated.source["wind_from_deg"] == wind_from_deg


def test_rotation_45_close_to_resampled(helsinki: tuple[list[Building], LoadReport], helsinki_tile: Scene) -> None:
    buildings, report = helsinki
    rotated = cut_tile(buildings, report.crs, helsinki_tile.source["centre_xy"], wind_from_deg=225.0, report=report)
    reference = to_model_frame(helsinki_tile, 225.0)
    assert rotated.rotation_deg == 45.0
    # Exact polygons versus nearest-cell resampling: the same solid, edges differ by a cell.
    assert rotated.occupancy.sum() == pytest.approx(reference.occupancy.sum(), rel=0.03)
    assert (rotated.occupancy != reference.occupancy).sum() < 0.15 * reference.occupancy.sum()


def test_real_courtyard_open_in_raster(helsinki: tuple[list[Building], LoadReport], helsinki_tile: Scene) -> None:
    buildings, _ = helsinki
    centre = helsinki_tile.source["centre_xy"]
    square = box(centre[0] - 250, centre[1] - 250, centre[0] + 250, centre[1] + 250)
    others = [b.polygon for b in buildings]
    checked = 0
    for b in buildings:
        polys = getattr(b.polygon, "geoms", [b.polygon])
        for p in polys:
            for ring in p.interiors:
                hole = Polygon(ring)
                # A courtyard at least a few cells wide, inside the tile, with no other building in it.
                inner = hole.buffer(-6.0)
                if inner.is_empty or not square.contains(hole) or any(o.intersects(inner) for o in others if o is not b.polygon):
                    continue
                pt = inner.representative_point()
                i, j, _ = helsinki_tile.index_of((pt.x, pt.y, 1.0))
                assert not helsinki_tile.occupancy[i, j].any(), f"courtyard of {b.osm_id} filled"
                checked += 1
    assert checked >= 3


def test_kotka_tile_default_heights(kotka: tuple[list[Building], LoadReport]) -> None:
    buildings, report = kotka
    centre = densest_centre(buildings, extent=report.extent)
    s = cut_tile(buildings, report.crs, centre, report=report)
    assert s.source["n_buildings"] > 50
    assert s.source["height_sources"]["default"] >= 0.95 * s.source["n_buildings"]
    assert s.heightmap().max() == 8.0  # 9 m default: cell centres at 2 and 6 m are solid


# --- synthetic buildings: exact raster, heights, warnings ------------------------------------
def test_raster_exact_cells_and_layers() -> None:
    # A 40 m square on cell faces (the domain's origin is the centre minus 512 m).
    x0, y0 = X0 - 512.0 + 40.0 * 10, Y0 - 512.0 + 40.0 * 10
    b = building(box(x0, y0, x0 + 40, y0 + 40), height=20.0, min_height=8.0)
    s = cut_tile([b], CRS, (X0, Y0), footprint=1000.0, extent=EXTENT)
    cols = s.occupancy.any(axis=2)
    assert cols.sum() == 100
    assert cols[100:110, 100:110].all()
    # Layers whose centre lies in [8, 20): 10, 14 and 18 m.
    assert np.flatnonzero(s.occupancy[105, 105]).tolist() == [2, 3, 4]


def test_raster_courtyard_open() -> None:
    outer = box(X0 - 60, Y0 - 60, X0 + 60, Y0 + 60)
    yard = box(X0 - 20, Y0 - 20, X0 + 20, Y0 + 20)
    b = building(outer.difference(yard))
    occ, n_clipped = rasterise([b.polygon], [(0.0, 20.0)], 4.0, (X0 - 128.0, Y0 - 128.0, 0.0), (64, 64, 10))
    cols = occ.any(axis=2)
    assert n_clipped == 0
    assert not cols[32, 32] and cols[32, 32 - 10 - 3]  # yard open, wall solid
    assert cols.sum() == (30 * 30) - (10 * 10)


def test_empty_tile_warns() -> None:
    b = building(box(X0, Y0, X0 + 10, Y0 + 10))
    with pytest.warns(GeometryWarning, match="empty"):
        s = cut_tile([b], CRS, (X0 + 600.0, Y0 + 600.0), footprint=200.0, shape=(64, 64, 16), extent=EXTENT)
    assert isinstance(s, Scene) and not s.occupancy.any() and s.source["n_buildings"] == 0


def test_tile_off_extent_raises(helsinki: tuple[list[Building], LoadReport]) -> None:
    buildings, report = helsinki
    with pytest.raises(GeometryError, match="outside the data"):
        cut_tile(buildings, report.crs, (report.extent[2] + 5000.0, report.extent[3]), report=report)


def test_tile_partly_off_extent_warns(helsinki: tuple[list[Building], LoadReport]) -> None:
    buildings, report = helsinki
    with pytest.warns(GeometryWarning, match="past the data's extent"):
        cut_tile(buildings, report.crs, (report.extent[0], report.extent[1]), report=report)


def test_tall_building_clipped_warns() -> None:
    b = building(box(X0 - 10, Y0 - 10, X0 + 10, Y0 + 10), height=500.0, osm_id="w42")
    with pytest.warns(GeometryWarning, match="w42.*clipped"):
        s = cut_tile([b], CRS, (X0, Y0), extent=EXTENT)
    assert s.occupancy[128, 128].all() and s.source["n_clipped"] == 1


def test_building_kept_whole_by_centroid() -> None:
    # Centroid inside the 100 m square (x = 45 m), body reaching 30 m past it: kept whole.
    inside = building(box(X0 + 10, Y0 - 10, X0 + 80, Y0 + 10), osm_id="w1")
    # Centroid outside: dropped even though it overlaps the square.
    outside = building(box(X0 + 45, Y0 + 40, X0 + 65, Y0 + 70), osm_id="w2")
    s = cut_tile([inside, outside], CRS, (X0, Y0), footprint=100.0, shape=(64, 64, 16), extent=EXTENT)
    assert s.source["n_buildings"] == 1
    cols = s.occupancy.any(axis=2)
    # Cell centres at 2 + 4 k - 128 m from the centre: 17 in x (10..80 m), 4 in y (-10..10 m).
    assert cols.sum() == 17 * 4


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dx": 0.0},
        {"dx": -4.0},
        {"dx": float("nan")},
        {"footprint": 0.0},
        {"footprint": float("nan")},
        {"shape": (256, 256)},
        {"shape": (256, 0, 80)},
        {"shape": (256, 256.5, 80)},
        {"footprint": 2000.0},  # wider than the 1024 m domain
        {"wind_from_deg": float("inf")},
        {"centre_xy": (float("nan"), Y0)},
    ],
)
def test_bad_tile_arguments(kwargs: dict) -> None:
    args = {"buildings": [building(box(X0, Y0, X0 + 10, Y0 + 10))], "crs": CRS, "centre_xy": (X0, Y0), "extent": EXTENT}
    args.update(kwargs)
    with pytest.raises(GeometryError):
        cut_tile(**args)


# --- listing and loading tiles ----------------------------------------------------------------
def test_list_tiles_sorted_in_extent(helsinki: tuple[list[Building], LoadReport], helsinki_tiles: list) -> None:
    xmin, ymin, xmax, ymax = helsinki[1].extent
    assert len(helsinki_tiles) >= 6  # 1.0 x 1.66 km at a 250 m step
    fractions = [f for _, f, _ in helsinki_tiles]
    assert fractions == sorted(fractions, reverse=True)
    assert all(0.0 <= f <= 1.0 for f in fractions)
    for (x, y), _, n in helsinki_tiles:
        assert xmin <= x - 250 and x + 250 <= xmax and ymin <= y - 250 and y + 250 <= ymax
        assert n >= 0
    # The centre of Helsinki is built up: the densest tile covers about 40-50 % of its ground.
    assert 0.3 < fractions[0] < 0.7 and fractions[0] > fractions[-1]


def test_list_tiles_fraction_matches_raster(helsinki_tile: Scene, helsinki_tiles: list) -> None:
    # The raster's columns inside the footprint square versus the exact union area.
    cols = helsinki_tile.occupancy.any(axis=2)
    inner = cols[128 - 62 : 128 + 63, 128 - 62 : 128 + 63]  # 125 cells = 500 m
    assert inner.mean() == pytest.approx(helsinki_tiles[0][1], abs=0.05)


def test_list_tiles_options(kotka: tuple[list[Building], LoadReport]) -> None:
    buildings, report = kotka
    coarse = list_tiles(buildings, footprint=1000.0, step=500.0, extent=report.extent)
    assert 1 <= len(coarse) <= 9
    assert list_tiles(buildings, footprint=5000.0, extent=report.extent) == []
    with pytest.raises(GeometryError):
        list_tiles(buildings, step=0.0, extent=report.extent)
    with pytest.raises(GeometryError, match="no tile fits"):
        densest_centre(buildings, footprint=5000.0, extent=report.extent)


def test_load_tile_densest_and_lonlat(helsinki_tile: Scene) -> None:
    s = load_tile(HELSINKI, shape=(128, 128, 40), dx=8.0)
    assert s.shape == (128, 128, 40) and s.source["centre_xy"] == helsinki_tile.source["centre_xy"]
    lon, lat = helsinki_tile.source["centre_lonlat"]
    t = load_tile(HELSINKI, centre_lonlat=(lon, lat), shape=(128, 128, 40), dx=8.0)
    assert t.source["centre_xy"] == pytest.approx(helsinki_tile.source["centre_xy"], abs=1e-3)
    with pytest.raises(GeometryError):
        load_tile(HELSINKI, centre=(0.0, 0.0), centre_lonlat=(lon, lat))


def test_lonlat_round_trip() -> None:
    x, y = lonlat_to_xy(24.94, 60.17, CRS)
    assert 380_000 < x < 390_000 and 6_670_000 < y < 6_675_000
    assert xy_to_lonlat(x, y, CRS) == pytest.approx((24.94, 60.17))
    with pytest.raises(GeometryError):
        lonlat_to_xy(200.0, 60.0, CRS)


def test_clip_keeps_every_solid_inside_the_footprint(helsinki: tuple[list[Building], LoadReport]) -> None:
    buildings, report = helsinki
    centre = list_tiles(buildings, 120.0, extent=report.extent)[0][0]
    whole = cut_tile(buildings, report.crs, centre, 120.0, 4.0, (64, 64, 24), report=report)
    clipped = cut_tile(buildings, report.crs, centre, 120.0, 4.0, (64, 64, 24), report=report, clip=True)
    cols = np.argwhere(clipped.occupancy.any(axis=2))
    assert cols.min() >= 32 - 15 and cols.max() <= 32 + 15  # within 60 m of the centre, in cells
    assert (clipped.occupancy <= whole.occupancy).all() and clipped.occupancy.sum() < whole.occupancy.sum()
    assert clipped.source["clipped_to_footprint"] is True
