"""Loading OSM buildings: the real Helsinki and Kotka extracts, small XML files, Overpass offline."""

from __future__ import annotations

import bz2
import gzip
import math
import socket
import threading
import urllib.parse
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon

from windplan.geometry.errors import GeometryError
from windplan.geometry.osm import (
    HEIGHT_SOURCES,
    Building,
    LoadReport,
    building_heights,
    load_buildings,
    parse_length,
    parse_levels,
    repair_polygon,
    utm_crs,
)
from windplan.geometry.overpass import fetch_overpass, load_buildings_online, overpass_query

DATA = Path(__file__).resolve().parents[2] / "data" / "osm"
HELSINKI = DATA / "helsinki_centre.osm.pbf"
KOTKA = DATA / "kotka.osm.pbf"

# A point in central Helsinki for the synthetic files, and metres -> degrees there.
LAT0, LON0 = 60.17, 24.94
M_LAT = 1.0 / 111_320.0
M_LON = 1.0 / (111_320.0 * math.cos(math.radians(LAT0)))


@pytest.fixture(scope="module")
def helsinki() -> tuple[list[Building], LoadReport]:
    return load_buildings(HELSINKI)


@pytest.fixture(scope="module")
def kotka() -> tuple[list[Building], LoadReport]:
    return load_buildings(KOTKA)


# --- a tiny OSM XML writer, in the Overpass API's output format --------------------------
class OsmXml:
    """Build an ``.osm`` file from squares given in metres around (LAT0, LON0)."""

    def __init__(self) -> None:
        self.nodes: list[tuple[int, float, float]] = []
        self.ways: list[tuple[int, list[int], dict[str, str]]] = []
        self.relations: list[tuple[int, list[tuple[int, str]], dict[str, str]]] = []
        self._next = 1

    def node(self, x: float, y: float) -> int:
        nid = self._next
        self._next += 1
        self.nodes.append((nid, LAT0 + y * M_LAT, LON0 + x * M_LON))
        return nid

    def ring(self, corners: list[tuple[float, float]], way_id: int, tags: dict[str, str] | None = None) -> int:
        ids = [self.node(x, y) for x, y in corners]
        self.ways.append((way_id, ids + [ids[0]], tags or {}))
        return way_id

    def square(self, x0: float, y0: float, side: float, way_id: int, tags: dict[str, str] | None = None) -> int:
        return self.ring([(x0, y0), (x0 + side, y0), (x0 + side, y0 + side), (x0, y0 + side)], way_id, tags)

    def relation(self, rel_id: int, members: list[tuple[int, str]], tags: dict[str, str]) -> None:
        self.relations.append((rel_id, members, tags))

    def write(self, path: Path) -> Path:
        def tag_xml(tags: dict[str, str]) -> str:
            return "".join(f'\n    <tag k="{k}" v="{v}"/>' for k, v in tags.items())

        lines = [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<osm version="0.6" generator="Overpass API 0.7.62 (test)">',
            ("<note>The data included in this document is from www.openstreetmap.org. "
             "The data is made available under ODbL.</note>"),
            '<meta osm_base="2024-01-01T00:00:00Z"/>',
        ]
        lines += [f'  <node id="{i}" lat="{lat:.7f}" lon="{lon:.7f}"/>' for i, lat, lon in self.nodes]
        for wid, refs, tags in self.ways:
            nds = "".join(f'\n    <nd ref="{r}"/>' for r in refs)
            lines.append(f'  <way id="{wid}">{nds}{tag_xml(tags)}\n  </way>')
        for rid, members, tags in self.relations:
            mem = "".join(f'\n    <member type="way" ref="{r}" role="{role}"/>' for r, role in members)
            lines.append(f'  <relation id="{rid}">{mem}{tag_xml(tags)}\n  </relation>')
        lines.append("</osm>")
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return path


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Building], LoadReport]:
    """One file with every case: a plain way, a courtyard, a roof, parts, a bow-tie, a cut way."""
    osm = OsmXml()
    osm.square(0, 0, 20, 1, {"building": "yes", "height": "12 m"})
    # Courtyard block: untagged rings, tags on the multipolygon relation.
    osm.square(100, 0, 60, 2)
    osm.square(120, 20, 20, 3)
    osm.relation(10, [(2, "outer"), (3, "inner")], {"type": "multipolygon", "building": "apartments", "building:levels": "4"})
    osm.square(0, 100, 20, 4, {"building": "roof"})
    # Simple 3D Buildings: an outline with two parts inside it.
    osm.square(200, 100, 40, 5, {"building": "yes", "building:levels": "5"})
    osm.ring([(200, 100), (220, 100), (220, 140), (200, 140)], 6, {"building:part": "yes", "height": "30"})
    osm.ring([(220, 100), (240, 100), (240, 140), (220, 140)], 7, {"building:part": "yes", "building:levels": "2", "min_height": "3"})
    # A bow-tie (self-crossing ring): pyosmium rejects it, make_valid keeps its two triangles.
    osm.ring([(300, 0), (320, 20), (320, 0), (300, 20)], 8, {"building": "yes", "height": "40 ft"})
    # Cut at the extract's edge: one node is not in the file.
    osm.square(400, 0, 20, 9, {"building": "yes"})
    osm.ways[-1][1][2] = 999_999
    osm.square(0, 200, 10, 11, {"building": "yes", "height": "tall", "building:levels": "3"})
    osm.square(50, 200, 10, 12, {"building": "yes"})
    path = osm.write(tmp_path_factory.mktemp("osm") / "synthetic.osm")
    return load_buildings(path)


def by_id(buildings: list[Building]) -> dict[str, Building]:
    return {b.osm_id: b for b in buildings}


# --- heights -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "metres"),
    [
        ("12", 12.0),
        ("12 m", 12.0),
        ("12.5m", 12.5),
        ("12,5", 12.5),
        (" 7.25 metres ", 7.25),
        ("40 ft", 40 * 0.3048),
        ("40'", 40 * 0.3048),
        ("40'6\"", 40 * 0.3048 + 6 * 0.0254),
        ("0", 0.0),
    ],
)
def test_parse_length_units(text: str, metres: float) -> None:
    assert parse_length(text) == pytest.approx(metres)


@pytest.mark.parametrize("text", ["", "tall", "12-15", "12;15", "-3", "nan", "inf", "1e9", "12 km", None])
def test_parse_length_rejects(text: str | None) -> None:
    assert parse_length(text) is None


def test_parse_levels() -> None:
    assert parse_levels("5") == 5.0
    assert parse_levels("2.5") == 2.5
    assert parse_levels("3-4") is None
    assert parse_levels("-1") is None


def test_height_sources_and_fallbacks() -> None:
    assert building_heights({"height": "20"})[:3] == (20.0, 0.0, "height")
    assert building_heights({"building:levels": "4"}, storey_height=3.5)[:3] == (14.0, 0.0, "levels")
    assert building_heights({}, default_height=7.0)[:3] == (7.0, 0.0, "default")
    # Unparseable height: fall back to levels, and say so.
    height, base, source, problems = building_heights({"height": "about 10", "building:levels": "2"})
    assert (height, source, problems["height_unparseable"]) == (6.0, "levels", 1)
    # A base from min_height or from building:min_level.
    assert building_heights({"height": "30", "min_height": "12 m"})[:2] == (30.0, 12.0)
    assert building_heights({"building:levels": "6", "building:min_level": "2"})[:2] == (18.0, 6.0)
    # A floating part with only a base: one storey above it, counted.
    height, base, source, problems = building_heights({"min_height": "18"}, default_height=9.0)
    assert (height, base, source, problems["min_height_adjusted"]) == (21.0, 18.0, "default", 1)


def test_utm_zone() -> None:
    assert utm_crs(24.94, 60.17) == "EPSG:32635"
    assert utm_crs(-70.6, -33.4) == "EPSG:32719"
    with pytest.raises(GeometryError):
        utm_crs(0.0, 89.0)


def test_make_valid_bow_tie() -> None:
    bow_tie = Polygon([(0, 0), (10, 10), (10, 0), (0, 10)])
    assert not bow_tie.is_valid
    fixed, repaired = repair_polygon(bow_tie)
    assert repaired and fixed is not None and fixed.is_valid
    assert isinstance(fixed, MultiPolygon) and len(fixed.geoms) == 2
    assert fixed.area == pytest.approx(50.0)
    square, repaired = repair_polygon(Polygon([(0, 0), (1, 0), (1, 1), (0, 1)]))
    assert not repaired and square.area == 1.0
    # A ring folded onto itself repairs to nothing with an area.
    line_like, repaired = repair_polygon(Polygon([(0, 0), (1, 1), (2, 2), (1, 1)]))
    assert line_like is None and repaired


# --- the synthetic file -------------------------------------------------------------------
def test_synthetic_file_counts(synthetic: tuple[list[Building], LoadReport]) -> None:
    buildings, report = synthetic
    ids = set(by_id(buildings))
    assert ids == {"w1", "r10", "w6", "w7", "w8", "w11", "w12"}
    assert report.crs == "EPSG:32635"
    assert report.n_roofs_skipped == 1  # w4
    assert report.n_outlines_replaced == 1  # w5, described by w6 and w7
    assert report.n_edge_cut == 1  # w9
    assert report.n_repaired == 1  # w8
    assert report.n_parts == 2
    assert report.n_height_unparseable == 1  # w11 "tall"
    assert report.height_sources == {"height": 3, "levels": 3, "default": 1}
    assert sum(report.height_sources.values()) == report.n_buildings == len(buildings)
    assert all(b.polygon.is_valid and b.polygon.area > 0 for b in buildings)


def test_synthetic_heights(synthetic: tuple[list[Building], LoadReport]) -> None:
    b = by_id(synthetic[0])
    assert (b["w1"].height, b["w1"].height_source, b["w1"].is_part) == (12.0, "height", False)
    assert (b["r10"].height, b["r10"].height_source) == (12.0, "levels")
    assert (b["w6"].height, b["w6"].is_part) == (30.0, True)
    assert (b["w7"].height, b["w7"].min_height) == (6.0, 3.0)
    assert b["w8"].height == pytest.approx(12.192)
    assert (b["w11"].height, b["w11"].height_source) == (9.0, "levels")
    assert (b["w12"].height, b["w12"].height_source) == (9.0, "default")


def test_courtyard_stays_open(synthetic: tuple[list[Building], LoadReport]) -> None:
    block = by_id(synthetic[0])["r10"].polygon
    assert isinstance(block, Polygon) and len(block.interiors) == 1
    # 60 m square minus a 20 m courtyard, within the projection's scale error.
    assert block.area == pytest.approx(60 * 60 - 20 * 20, rel=0.01)
    centre = shapely.centroid(Polygon(block.interiors[0]))
    assert not block.contains(centre)


def test_synthetic_geometry_in_metres(synthetic: tuple[list[Building], LoadReport]) -> None:
    w1 = by_id(synthetic[0])["w1"].polygon
    assert w1.area == pytest.approx(400.0, rel=0.01)
    # Sides, not bounds: UTM grid north differs from true north (about 1.8 deg here).
    x, y = w1.exterior.xy
    sides = [math.hypot(x[i + 1] - x[i], y[i + 1] - y[i]) for i in range(4)]
    assert sides == pytest.approx([20.0] * 4, rel=0.01)


def test_keep_roofs_option(synthetic: tuple[list[Building], LoadReport]) -> None:
    buildings, report = load_buildings(report_path(synthetic), keep_roofs=True)
    assert "w4" in by_id(buildings) and report.n_roofs_skipped == 0


def report_path(loaded: tuple[list[Building], LoadReport]) -> str:
    return loaded[1].path


def test_storey_and_default_options(synthetic: tuple[list[Building], LoadReport]) -> None:
    buildings, _ = load_buildings(report_path(synthetic), storey_height=4.0, default_height=5.0)
    b = by_id(buildings)
    assert b["r10"].height == 16.0 and b["w12"].height == 5.0
    with pytest.raises(GeometryError, match="storey_height"):
        load_buildings(report_path(synthetic), storey_height=0.0)
    with pytest.raises(GeometryError, match="default_height"):
        load_buildings(report_path(synthetic), default_height=float("nan"))


# --- the real extracts --------------------------------------------------------------------
def test_helsinki_counts(helsinki: tuple[list[Building], LoadReport]) -> None:
    buildings, r = helsinki
    assert r.crs == "EPSG:32635"
    assert 400 <= r.n_buildings <= 650 and r.n_buildings == len(buildings)
    # Verified facts of this extract: tagged heights, levels, parts replacing outlines.
    assert 15 <= r.height_sources["height"] <= 60
    assert 150 <= r.height_sources["levels"] <= 300
    assert sum(r.height_sources.values()) == r.n_buildings
    assert r.n_parts > 100 and r.n_outlines_replaced > 20
    assert r.n_roofs_skipped >= 5
    assert 30 <= r.n_edge_cut <= 100  # cut at the bounding box, skipped without a crash
    assert all(b.polygon.is_valid and b.polygon.area > 0 for b in buildings)
    assert all(b.height > b.min_height >= 0 for b in buildings)
    assert len({b.osm_id for b in buildings}) == len(buildings)


def test_helsinki_extent_and_crs(helsinki: tuple[list[Building], LoadReport]) -> None:
    buildings, r = helsinki
    west, south, east, north = r.bbox_lonlat
    assert 24.93 < west < east < 24.96 and 60.16 < south < north < 60.18
    xmin, ymin, xmax, ymax = r.extent
    assert 900 < xmax - xmin < 1200 and 1500 < ymax - ymin < 1800  # about 1.0 x 1.66 km
    for b in buildings:
        bx0, by0, bx1, by1 = b.polygon.bounds
        assert xmin - 1 <= bx0 and bx1 <= xmax + 1 and ymin - 1 <= by0 and by1 <= ymax + 1


def test_helsinki_real_courtyards(helsinki: tuple[list[Building], LoadReport]) -> None:
    relations = [b for b in helsinki[0] if b.osm_id.startswith("r")]
    assert len(relations) >= 30  # multipolygon buildings, almost all with a courtyard
    with_holes = [b for b in relations if any(len(p.interiors) for p in getattr(b.polygon, "geoms", [b.polygon]))]
    assert len(with_holes) >= 30
    poly = with_holes[0].polygon
    ring = (poly.geoms[0] if isinstance(poly, MultiPolygon) else poly).interiors[0]
    assert not poly.contains(Polygon(ring).representative_point())


def test_kotka_counts(kotka: tuple[list[Building], LoadReport]) -> None:
    buildings, r = kotka
    assert r.crs == "EPSG:32635"
    assert 2000 <= r.n_buildings <= 2400
    # Kotka is almost untagged: nearly every height is the default.
    assert r.height_sources["height"] <= 5
    assert r.height_sources["default"] / r.n_buildings > 0.98
    assert r.n_parts == 0 and r.n_outlines_replaced == 0
    assert 20 <= r.n_edge_cut <= 100
    assert {b.height for b in buildings if b.height_source == "default"} == {9.0}


def test_report_as_dict(kotka: tuple[list[Building], LoadReport]) -> None:
    d = kotka[1].as_dict()
    assert d["crs"] == "EPSG:32635" and set(d["height_sources"]) == set(HEIGHT_SOURCES)
    assert len(d["extent"]) == 4


# --- bad input ----------------------------------------------------------------------------
def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(GeometryError, match="does not exist"):
        load_buildings(tmp_path / "nowhere.osm.pbf")


@pytest.mark.parametrize("name", ["garbage.osm.pbf", "garbage.pbf", "garbage.osm"])
def test_corrupt_file(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(bytes(range(256)) * 20)
    with pytest.raises(GeometryError, match="cannot read OSM file"):
        load_buildings(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_truncated_xml(tmp_path: Path) -> None:
    path = tmp_path / "cut.osm"
    path.write_text('<?xml version="1.0"?>\n<osm version="0.6"><node id="1" lat="60" lon="24"/><way id="2">')
    with pytest.raises(GeometryError, match="cannot read OSM file"):
        load_buildings(path)


def test_empty_osm_has_no_data(tmp_path: Path) -> None:
    path = tmp_path / "empty.osm"
    path.write_text('<?xml version="1.0"?>\n<osm version="0.6"></osm>\n')
    with pytest.raises(GeometryError, match="no nodes"):
        load_buildings(path)


def test_unsupported_suffix(tmp_path: Path) -> None:
    path = tmp_path / "buildings.geojson"
    path.write_text("{}")
    with pytest.raises(GeometryError, match="unsupported OSM file"):
        load_buildings(path)


def test_bad_crs(synthetic: tuple[list[Building], LoadReport]) -> None:
    with pytest.raises(GeometryError, match="not a projected"):
        load_buildings(report_path(synthetic), crs="EPSG:4326")
    buildings, report = load_buildings(report_path(synthetic), crs="EPSG:3067")  # ETRS-TM35FIN
    assert report.crs == "EPSG:3067" and len(buildings) == len(synthetic[0])


# --- Overpass, without the network --------------------------------------------------------
def test_overpass_query_bbox() -> None:
    q = overpass_query(bbox=(60.164, 24.935, 60.179, 24.953))
    assert q.startswith("[out:xml]")
    assert 'way["building"](60.1640000,24.9350000,60.1790000,24.9530000);' in q
    assert 'relation["building"]["type"="multipolygon"]' in q and 'way["building:part"]' in q
    assert "(._;>;);" in q and q.rstrip().endswith("out body;")


def test_overpass_query_point_radius() -> None:
    q = overpass_query(point=(60.17, 24.94), radius=300)
    assert "(around:300.0,60.1700000,24.9400000)" in q
    for bad in (
        {},
        {"bbox": (60.1, 24.9, 60.2, 25.0), "point": (60.1, 24.9)},
        {"point": (60.17, 24.94)},
        {"point": (60.17, 24.94), "radius": -1},
        {"bbox": (60.2, 24.9, 60.1, 25.0)},
        {"bbox": (60.1, 24.9, 60.2, float("nan"))},
    ):
        with pytest.raises(GeometryError):
            overpass_query(**bad)


def closed_port() -> int:
    """A localhost port nothing listens on (bound, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_overpass_offline_fails_fast_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "cache" / "helsinki.osm"
    url = f"http://127.0.0.1:{closed_port()}/api/interpreter"
    with pytest.raises(GeometryError, match=r"data/osm/helsinki_centre\.osm\.pbf.*load_buildings\(path\)"):
        fetch_overpass(out, bbox=(60.164, 24.935, 60.179, 24.953), url=url, timeout=2.0)
    assert not out.exists()
    assert not out.parent.exists() or not any(out.parent.iterdir())
    with pytest.raises(GeometryError, match="cannot reach"):
        load_buildings_online(out, point=(60.17, 24.94), radius=200, url=url, timeout=2.0)
    with pytest.raises(GeometryError, match=r"must end in \.osm"):
        fetch_overpass(tmp_path / "x.pbf", point=(60.17, 24.94), radius=200, url=url)


def test_overpass_format_file_loads_offline(synthetic: tuple[list[Building], LoadReport]) -> None:
    """The file fetch_overpass would save (Overpass XML: note, meta, nodes, ways, relation) loads offline."""
    text = Path(report_path(synthetic)).read_text()
    assert "Overpass API" in text and "<relation" in text
    assert "r10" in by_id(synthetic[0])


class FakeOverpass:
    """A localhost stand-in for the Overpass API (no network): answers every POST with ``body``."""

    def __init__(self, body: bytes, status: int = 200) -> None:
        self.queries: list[str] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", 0))
                form = urllib.parse.parse_qs(self.rfile.read(length).decode())
                outer.queries.append(form["data"][0])
                self.send_response(status)
                self.send_header("Content-Type", "application/osm3s+xml")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/api/interpreter"
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)


@pytest.fixture
def fake_overpass(synthetic: tuple[list[Building], LoadReport]) -> Iterator[FakeOverpass]:
    fake = FakeOverpass(Path(report_path(synthetic)).read_bytes())
    fake.thread.start()
    yield fake
    fake.server.shutdown()
    fake.server.server_close()


def test_overpass_one_query_saved_and_reproducible(
    tmp_path: Path, fake_overpass: FakeOverpass, synthetic: tuple[list[Building], LoadReport]
) -> None:
    out = tmp_path / "area.osm"
    buildings, report = load_buildings_online(out, bbox=(60.169, 24.939, 60.173, 24.950), url=fake_overpass.url)
    assert len(fake_overpass.queries) == 1  # exactly one request
    assert fake_overpass.queries[0] == overpass_query(bbox=(60.169, 24.939, 60.173, 24.950))
    assert [p.name for p in tmp_path.iterdir()] == ["area.osm"]  # no temporary file left
    again, _ = load_buildings(out)  # offline, later: the same buildings
    assert [b.osm_id for b in again] == [b.osm_id for b in buildings] == [b.osm_id for b in synthetic[0]]
    assert report.n_buildings == synthetic[1].n_buildings


def test_overpass_error_page_writes_nothing(tmp_path: Path) -> None:
    for body, status, match in (
        (b"<html><body>rate limited</body></html>", 200, "did not return OSM XML"),
        (b"busy", 429, "HTTP 429"),
        (b'<?xml version="1.0"?><osm><remark> runtime error: Query timed out </remark></osm>', 200, "reported an error"),
    ):
        fake = FakeOverpass(body, status)
        fake.thread.start()
        try:
            with pytest.raises(GeometryError, match=match):
                fetch_overpass(tmp_path / "x.osm", point=(60.17, 24.94), radius=100, url=fake.url)
        finally:
            fake.server.shutdown()
            fake.server.server_close()
        assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".osm.gz", ".osm.bz2"])
def test_compressed_xml(tmp_path: Path, synthetic: tuple[list[Building], LoadReport], suffix: str) -> None:
    data = Path(report_path(synthetic)).read_bytes()
    path = tmp_path / f"synthetic{suffix}"
    path.write_bytes(gzip.compress(data) if suffix == ".osm.gz" else bz2.compress(data))
    assert load_buildings(path)[1].n_buildings == synthetic[1].n_buildings
