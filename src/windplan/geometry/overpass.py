"""Buildings of an area from the Overpass API, in one query saved as a local ``.osm`` file.

:func:`fetch_overpass` downloads; :func:`~windplan.geometry.osm.load_buildings` reads the
saved file, now or later offline, so every online result can be reproduced without network.
OSM data is (c) OpenStreetMap contributors, ODbL.
"""

from __future__ import annotations

import os
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any

from windplan.checks import check_vector
from windplan.files import atomic_path
from windplan.geometry.errors import GeometryError, check_positive
from windplan.geometry.osm import OFFLINE_HINT, Building, LoadReport, load_buildings

#: The public Overpass endpoint; any compatible server can be passed instead.
OVERPASS_URL = "https://overpass-api.de/api/interpreter"


def _check_bbox(bbox: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    south, west, north, east = check_vector(bbox, "a bounding box (south, west, north, east)", length=4, unit="deg",
                                            error=GeometryError)
    if not (-90.0 <= south < north <= 90.0 and -180.0 <= west < east <= 180.0):
        raise GeometryError(
            f"bounding box must be (south, west, north, east) in degrees with south < north and west < east, got {bbox!r}"
        )
    return south, west, north, east


def overpass_query(
    bbox: tuple[float, float, float, float] | None = None,
    point: tuple[float, float] | None = None,
    radius: float | None = None,
    timeout_s: int = 60,
) -> str:
    """Overpass QL for every building and building part in an area, with their nodes.

    Parameters
    ----------
    bbox
        ``(south, west, north, east)`` [deg], Overpass's order.
    point, radius
        Instead of ``bbox``: ``(lat, lon)`` [deg] and a radius [m] around it.
    timeout_s
        Server-side time limit written into the query [s].

    Returns
    -------
    The query text: ways and multipolygon relations tagged ``building`` or
    ``building:part``, recursed down to member ways and nodes, XML output sorted by id
    (nodes first, as pyosmium needs for node locations).
    """
    if (bbox is None) == (point is None):
        raise GeometryError("give exactly one of bbox=(south, west, north, east) or point=(lat, lon) with radius")
    if bbox is not None:
        if radius is not None:
            raise GeometryError("radius only goes with point=(lat, lon), not with bbox")
        s, w, n, e = _check_bbox(bbox)
        area = f"({s:.7f},{w:.7f},{n:.7f},{e:.7f})"
    else:
        lat, lon = check_vector(point, "point (lat, lon)", length=2, unit="deg", error=GeometryError)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise GeometryError(f"point must be (lat, lon) in degrees, got {point!r}")
        if radius is None:
            raise GeometryError("a point query needs radius [m]")
        r = check_positive("radius", radius)
        area = f"(around:{r:.1f},{lat:.7f},{lon:.7f})"
    return (
        f"[out:xml][timeout:{int(timeout_s)}];\n"
        "(\n"
        f'  way["building"]{area};\n'
        f'  way["building:part"]{area};\n'
        f'  relation["building"]["type"="multipolygon"]{area};\n'
        f'  relation["building:part"]["type"="multipolygon"]{area};\n'
        ");\n"
        "(._;>;);\n"
        "out body;\n"
    )


def fetch_overpass(
    out_path: str | os.PathLike[str],
    bbox: tuple[float, float, float, float] | None = None,
    point: tuple[float, float] | None = None,
    radius: float | None = None,
    url: str = OVERPASS_URL,
    timeout: float = 10.0,
) -> Path:
    """Download the buildings of an area with one Overpass query and save them as ``.osm`` XML.

    Parameters
    ----------
    out_path
        Where to save the response; must end in ``.osm``. Written atomically (a temporary
        file in the same folder, then a rename), so a failed download leaves nothing.
    bbox, point, radius
        The area, see :func:`overpass_query`.
    url
        The Overpass interpreter endpoint.
    timeout
        Network timeout [s]; short by default so a machine without network fails fast.

    Returns
    -------
    ``out_path``: read it with :func:`load_buildings`, now or later, offline.

    Raises
    ------
    GeometryError
        No network, an HTTP or server error, or a response that is not OSM XML; the message
        names the offline alternative.
    """
    out = Path(out_path)
    if not out.name.lower().endswith(".osm"):
        raise GeometryError(f"the Overpass response is OSM XML: out_path must end in .osm, got {str(out)!r}")
    timeout = check_positive("timeout", timeout)
    query = overpass_query(bbox=bbox, point=point, radius=radius)
    offline = f"use an offline extract such as {OFFLINE_HINT} with load_buildings(path)"
    request = urllib.request.Request(
        url,
        data=urllib.parse.urlencode({"data": query}).encode(),
        headers={"User-Agent": "windplan (research; offline cache of OSM buildings)"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            body = response.read()
    except urllib.error.HTTPError as err:
        raise GeometryError(f"Overpass server {url} answered HTTP {err.code} ({err.reason}); {offline}") from None
    except (urllib.error.URLError, OSError, ValueError) as err:
        # URLError wraps refused connections and DNS failures; timeouts are OSErrors.
        reason = getattr(err, "reason", err)
        raise GeometryError(f"cannot reach the Overpass API at {url} ({reason}); {offline}") from None

    head = body[:2000].decode("utf-8", errors="replace")
    if "<osm" not in head:
        raise GeometryError(f"Overpass at {url} did not return OSM XML (starts {head[:120]!r}); {offline}")
    if b"<remark>" in body and b"runtime error" in body:
        # Overpass reports a server-side timeout or memory limit inside a 200 response.
        raise GeometryError(f"Overpass at {url} reported an error instead of data; {offline}")

    with atomic_path(out) as tmp:
        tmp.write_bytes(body)
    return out


def load_buildings_online(
    out_path: str | os.PathLike[str],
    bbox: tuple[float, float, float, float] | None = None,
    point: tuple[float, float] | None = None,
    radius: float | None = None,
    url: str = OVERPASS_URL,
    timeout: float = 10.0,
    **load_options: Any,
) -> tuple[list[Building], LoadReport]:
    """:func:`fetch_overpass` then :func:`load_buildings` on the saved file (same result offline later)."""
    saved = fetch_overpass(out_path, bbox=bbox, point=point, radius=radius, url=url, timeout=timeout)
    return load_buildings(saved, **load_options)
