"""City planning for ``plan.py``: the default corridor, start and goal of a map tile, and map exports.

A city scene (a ``kind: osm`` scenario) lives in its file's UTM metres; users meet it in
**tile-local metres** (:class:`~windplan.geometry.frame.TileFrame`: x east and y north of the
tile centre, z above the ground), the frame of ``start`` / ``goal`` / ``corridor`` in city
scenario configs, or as ``start_lonlat`` / ``goal_lonlat`` = ``[lon, lat, alt]`` (WGS 84
degrees, altitude above the ground). The planner itself works in the scene's UTM metres, so
plans, flows and fly.py need no conversion; the map exports turn them into lon / lat.

Defaults (each from the scenario's ``auto`` block, the reasons are in the scenario configs):

* **corridor**: the footprint square from ``floor_m`` to ``ceiling_m`` above the ground;
* **start / goal**: the points ``endpoint_inset_m`` inside the corridor's south-west and
  north-east corners at ``endpoint_altitude_m``, each moved to the centre of the nearest
  column (horizontal distance, ties to the lower cell index) inside the corridor whose
  cells from the ground up to that altitude all keep the planner's clearance (plus half a
  cell, the search's own margin) from every building: a vehicle can take off and land
  vertically there, and the search can start and end there.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from windplan.checks import check_vector
from windplan.conventions import cell_centre
from windplan.geometry import Box, GeometryError, Scene
from windplan.geometry.frame import TileFrame
from windplan.geometry.tiles import lonlat_to_xy, xy_to_lonlat
from windplan.tasks.cli import TaskError

log = logging.getLogger(__name__)


class CityRequestError(TaskError):
    """A city start, goal or corridor that cannot be served (the message says why, in tile-local terms)."""


def _fmt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(v):.1f}" for v in p) + ")"


def corridor(spec: Mapping[str, Any], scene: Scene, frame: TileFrame) -> Box:
    """The flight corridor in the scene's CRS metres: ``spec["corridor"]`` (tile-local) or the default."""
    box = spec.get("corridor")
    hx, hy, hz = frame.half_extent
    if box is not None:
        try:
            local = Box(tuple(box["lo"]), tuple(box["hi"]))
        except (GeometryError, KeyError, TypeError) as exc:
            raise CityRequestError(f"scenario.corridor must be {{lo: [x, y, z], hi: [x, y, z]}} in tile-local "
                                   f"metres: {exc}") from None
    else:
        auto = spec["auto"]
        half = float(spec["footprint"]) / 2
        floor, ceiling = float(auto["floor_m"]), float(auto["ceiling_m"])
        if not (0.0 <= floor < ceiling <= hz):
            raise CityRequestError(f"the corridor needs 0 <= auto.floor_m < auto.ceiling_m <= the domain top ({hz:g} m), "
                                   f"got floor {floor:g} m and ceiling {ceiling:g} m")
        local = Box((-half, -half, floor), (half, half, ceiling))
    if any(lo < -h - 1e-9 or hi > h + 1e-9 for lo, hi, h in zip(local.lo[:2], local.hi[:2], (hx, hy))) \
            or local.lo[2] < 0 or local.hi[2] > hz + 1e-9:
        raise CityRequestError(f"the corridor {_fmt(local.lo)} -> {_fmt(local.hi)} m (tile-local) leaves the tile: "
                               f"{frame.describe_tile()}")
    return Box(tuple(frame.to_world(local.lo)), tuple(frame.to_world(local.hi)))


def clear_columns(scene: Scene, sdf: np.ndarray, top: float, clearance_m: float) -> np.ndarray:
    """Boolean ``(nx, ny)``: columns whose cells from the ground up to the one containing height ``top`` [m]
    all lie at least ``clearance_m + dx / 2`` from every building (``sdf`` the scene's signed distance [m])."""
    k = min(math.floor(top / scene.dx), scene.shape[2] - 1)
    return sdf[:, :, : k + 1].min(axis=2) >= clearance_m + scene.dx / 2


def default_endpoints(spec: Mapping[str, Any], scene: Scene, box: Box, clearance_m: float,
                      sdf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The default start and goal [m, scene CRS] by the rule in the module docstring."""
    auto = spec["auto"]
    alt, inset = float(auto["endpoint_altitude_m"]), float(auto["endpoint_inset_m"])
    if not (box.lo[2] <= alt <= box.hi[2]):
        raise CityRequestError(f"auto.endpoint_altitude_m = {alt:g} m lies outside the corridor's "
                               f"{box.lo[2]:g}-{box.hi[2]:g} m")
    if not (0 <= 2 * inset < min(box.hi[0] - box.lo[0], box.hi[1] - box.lo[1])):
        raise CityRequestError(f"auto.endpoint_inset_m = {inset:g} m does not fit twice into the corridor's width")
    xs, ys = scene.axis_centres(0), scene.axis_centres(1)
    ok = clear_columns(scene, sdf, alt, clearance_m)
    ok &= ((xs >= box.lo[0]) & (xs <= box.hi[0]))[:, None] & ((ys >= box.lo[1]) & (ys <= box.hi[1]))[None, :]
    if not ok.any():
        raise CityRequestError(f"no column of the corridor is clear of buildings by {clearance_m:g} m up to "
                               f"{alt:g} m: give start and goal (tile-local [x, y, z] or start_lonlat / goal_lonlat)")
    ii, jj = np.nonzero(ok)  # row-major order: argmin's first minimum is the lowest index
    out = []
    for want in ((box.lo[0] + inset, box.lo[1] + inset), (box.hi[0] - inset, box.hi[1] - inset)):
        n = int(np.argmin((xs[ii] - want[0]) ** 2 + (ys[jj] - want[1]) ** 2))
        out.append(np.array([xs[ii[n]], ys[jj[n]], alt]))
    return out[0], out[1]


def _lonlat_point(name: str, value: Any, frame: TileFrame) -> np.ndarray:
    """``[lon, lat, alt]`` to the scene's CRS metres, refused outside the extract or outside the tile."""
    lon, lat, alt = check_vector(value, f"{name}_lonlat", unit="lon, lat [deg], alt [m above the ground]",
                                 error=CityRequestError)
    try:
        x, y = lonlat_to_xy(lon, lat, frame.crs)
    except GeometryError as exc:
        raise CityRequestError(f"{name}_lonlat: {exc}") from None
    ext = frame.data_extent_xy
    if ext is not None and not (ext[0] <= x <= ext[2] and ext[1] <= y <= ext[3]):
        lo, hi = xy_to_lonlat(ext[0], ext[1], frame.crs), xy_to_lonlat(ext[2], ext[3], frame.crs)
        raise CityRequestError(f"{name}_lonlat ({lon:.6f}, {lat:.6f}) lies outside the extract {frame.file}, which "
                               f"covers lon {lo[0]:.5f} to {hi[0]:.5f} and lat {lo[1]:.5f} to {hi[1]:.5f}")
    local = frame.to_local([x, y, alt])
    hx, hy, _ = frame.half_extent
    if abs(local[0]) > hx or abs(local[1]) > hy:
        raise CityRequestError(f"{name}_lonlat ({lon:.6f}, {lat:.6f}) is {_fmt(local[:2])} m from the tile centre, "
                               f"outside this tile ({frame.describe_tile()}); pick a tile around it with "
                               f"scenario.centre_lonlat=[{lon:.5f},{lat:.5f}]")
    return np.array([x, y, alt])


def _checked(name: str, world: np.ndarray, scene: Scene, frame: TileFrame, box: Box, sdf: np.ndarray,
             clearance_m: float) -> np.ndarray:
    """A given end point [m, scene CRS], checked against the tile, the corridor and the buildings, in local terms."""
    local = frame.to_local(world)
    if not scene.bounds.contains(world):
        raise CityRequestError(f"{name} {_fmt(local)} m (tile-local) lies outside the tile: {frame.describe_tile()}")
    if not box.contains(world):
        raise CityRequestError(f"{name} {_fmt(local)} m (tile-local) lies outside the corridor "
                               f"{_fmt(frame.to_local(box.lo))} -> {_fmt(frame.to_local(box.hi))} m")
    i, j, k = scene.index_of(tuple(world))
    if scene.occupancy[i, j, k]:
        raise CityRequestError(f"{name} {_fmt(local)} m (tile-local) lies inside a building")
    # The search's own test (ClearanceChecker.inflate): the cell keeps the clearance plus half a cell.
    if sdf[i, j, k] < clearance_m + scene.dx / 2 or cell_centre(k, 0.0, scene.dx) < clearance_m:
        raise CityRequestError(f"{name} {_fmt(local)} m (tile-local) lies in a cell closer than "
                               f"{clearance_m + scene.dx / 2:g} m to a building (the clearance {clearance_m:g} m plus "
                               f"half a cell) or {clearance_m:g} m to the ground")
    return world


def endpoints(spec: Mapping[str, Any], scene: Scene, box: Box, clearance_m: float,
              given: Mapping[str, Any]) -> tuple[tuple[float, float, float], tuple[float, float, float], dict[str, str]]:
    """Start and goal [m, scene CRS] of a city plan, and how each was chosen.

    ``given`` holds ``start``, ``goal`` (tile-local ``[x, y, z]`` or None) and
    ``start_lonlat``, ``goal_lonlat`` (``[lon, lat, alt]`` or None). When both of a pair are
    None the default rule picks the point.
    """
    frame = TileFrame.of(scene)
    sdf = scene.sdf()
    chosen: dict[str, np.ndarray] = {}
    how: dict[str, str] = {}
    for name in ("start", "goal"):
        local, lonlat = given.get(name), given.get(f"{name}_lonlat")
        if local is not None and lonlat is not None:
            raise CityRequestError(f"give {name}=[x,y,z] (tile-local metres) or {name}_lonlat=[lon,lat,alt], not both")
        if lonlat is not None:
            chosen[name] = _checked(name, _lonlat_point(name, lonlat, frame), scene, frame, box, sdf, clearance_m)
            how[name] = "lonlat"
        elif local is not None:
            p = np.array(check_vector(local, name, unit="tile-local x, y, z in m", error=CityRequestError))
            chosen[name] = _checked(name, frame.to_world(p), scene, frame, box, sdf, clearance_m)
            how[name] = "tile-local"
    if len(chosen) < 2:
        auto_start, auto_goal = default_endpoints(spec, scene, box, clearance_m, sdf)
        for name, p in (("start", auto_start), ("goal", auto_goal)):
            if name not in chosen:
                chosen[name], how[name] = p, "default"
                log.info("default %s: %s m tile-local (%.6f, %.6f)", name, _fmt(frame.to_local(p)),
                         *xy_to_lonlat(p[0], p[1], frame.crs))
    start, goal = (tuple(float(v) for v in chosen[n]) for n in ("start", "goal"))
    return start, goal, how  # type: ignore[return-value]


def export_maps(out: Path, scene: Scene, box: Box | None, plans: Sequence[tuple[str, Any]],
                export: Mapping[str, Any]) -> list[Path]:
    """Write ``plan_<source>.geojson``, ``.plan`` (QGroundControl) and ``.waypoints`` (QGC WPL 110) per plan.

    ``export``: ``firmware`` (px4 | ardupilot), ``land`` (end with a landing at the goal),
    ``ground_altitude_m`` (the ground's height [m]: ellipsoidal in the GeoJSON, AMSL for the
    home position; None: GeoJSON altitudes above the ground, home at 0). A scene without a
    CRS (a wind-tunnel or mesh scene) has no place on a map: nothing is written and an info
    line says so.
    """
    from windplan.planning.export import save_geojson, save_qgc_plan, save_wpl

    if scene.crs is None:
        log.info("scene %s has no map CRS: no GeoJSON or ground-station mission is written", scene.name)
        return []
    ground = export.get("ground_altitude_m")
    fence = None
    if box is not None:
        fence = [(box.lo[0], box.lo[1]), (box.hi[0], box.lo[1]), (box.hi[0], box.hi[1]), (box.lo[0], box.hi[1])]
    written = []
    for source, plan in plans:
        src = plan.provenance
        props = {"source": source, "scenario": src.scenario or scene.name, "wind_speed_m_s": src.speed,
                 "wind_from_deg": src.wind_from_deg, "checkpoint": src.checkpoint,
                 "tile_centre_lonlat": None if src.tile_centre_lonlat is None else list(src.tile_centre_lonlat),
                 "clearance_m": plan.limits.get("clearance_m")}
        written.append(save_geojson(plan, out / f"plan_{source}.geojson", scene.crs, ground_altitude_m=ground,
                                    properties=props))
        mission = {"ground_altitude_m": 0.0 if ground is None else ground, "land": bool(export.get("land", False))}
        written.append(save_qgc_plan(plan, out / f"plan_{source}.plan", scene.crs, firmware=export.get("firmware", "px4"),
                                     fence_xy=fence, **mission))
        written.append(save_wpl(plan, out / f"plan_{source}.waypoints", scene.crs, **mission))
    return written
