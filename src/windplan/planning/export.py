"""Plans on a map: GeoJSON (WGS 84 lon/lat + altitude) and missions for PX4 / ArduPilot ground stations.

A plan's points are metres in a projected CRS (a map tile's UTM zone) with z above the
ground; ``origin_xy`` says where the plan frame's (0, 0) lies in that CRS (0, 0 when the plan
is in the CRS itself, as plans over OSM tiles are). Three files:

* **GeoJSON** (RFC 7946): a FeatureCollection of the trajectory samples and the mission
  polyline (LineString Z) and the start and goal (Point Z), coordinates ``[lon, lat, alt]``.
  RFC 7946 makes the third coordinate a height above the WGS 84 ellipsoid; the tile has no
  terrain model, so without ``ground_altitude_m`` the altitudes are metres above the tile's
  ground plane, and every feature's ``altitude_reference`` property says which.
* **QGroundControl ``.plan``** (JSON, mission version 2): ``MAV_CMD_NAV_TAKEOFF`` at the
  start, ``MAV_CMD_DO_CHANGE_SPEED`` to the plan's speed limit, then one
  ``MAV_CMD_NAV_WAYPOINT`` per plan waypoint, all in ``MAV_FRAME_GLOBAL_RELATIVE_ALT``
  (altitude above the home position, which is the ground below the start), an optional
  ``MAV_CMD_NAV_LAND`` at the goal; ``plannedHomePosition`` on the ground below the start;
  the corridor's horizontal square as an inclusion geofence when one is given.
* **``QGC WPL 110``** (tab-separated, the format ArduPilot's Mission Planner and
  QGroundControl read): the same items after the home line.

The missions fly the straight segments between the plan's waypoints, not the smooth
trajectory: those segments are the shortcut polyline the planner checked against the
buildings with its clearance (:func:`~windplan.planning.shortcut.shortcut`), and the spline
passes through their ends. A ground station's own turn smoothing (acceptance radius) is
left at its default. :class:`MissionCurve` is that mission as a timed curve (each segment from
rest to rest at the plan's speed and acceleration limits, without wind compensation), so the
simulator can fly what the exported file asks for (:func:`mission_plan`).
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import Transformer

from windplan.files import atomic_path
from windplan.planning.errors import PlanningError
from windplan.planning.plan import Plan
from windplan.planning.trajectory import TimedCurve

# MAVLink enums (common.xml) used here.
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_TYPE_QUADROTOR = 2
#: ``MAV_AUTOPILOT`` values for the ``.plan`` file's ``firmwareType``.
FIRMWARE = {"px4": 12, "ardupilot": 3}
#: QGroundControl's altitude mode "relative to launch" for ``AltitudeMode`` / ``globalPlanAltitudeMode``.
QGC_ALTITUDE_RELATIVE = 1

WPL_HEADER = "QGC WPL 110"


@dataclass(frozen=True)
class MissionCurve(TimedCurve):
    """A waypoint mission as a ground station flies it: straight segments between ``waypoints`` ``(m, 3)`` [m], each
    from rest to rest with a trapezoidal speed profile (``v_max`` [m/s], ``a_max`` [m/s^2]): position, velocity and
    acceleration are continuous within a segment, jerk and snap zero."""

    waypoints: np.ndarray
    v_max: float
    a_max: float
    max_order = 4

    def _segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        step = np.diff(self.waypoints, axis=0)
        length = np.linalg.norm(step, axis=1)
        peak = np.minimum(self.v_max, np.sqrt(self.a_max * length))
        duration = np.where(length > 0, 2 * peak / self.a_max + (length - peak**2 / self.a_max) / np.maximum(peak, 1e-12),
                            0.0)
        return step, length, peak, np.concatenate([[0.0], np.cumsum(duration)])

    @property
    def duration(self) -> float:
        """Flight time [s]: every segment flown from rest to rest."""
        return float(self._segments()[3][-1])

    def _raw(self, t: np.ndarray, order: int) -> np.ndarray:
        step, length, peak, start = self._segments()
        tt = np.asarray(t, float)
        i = np.clip(np.searchsorted(start, tt, side="right") - 1, 0, len(length) - 1)
        tau = tt - start[i]
        a, vp, total = self.a_max, peak[i], start[i + 1] - start[i]
        ramp = vp / a
        up, down = tau < ramp, tau > total - ramp
        s = np.where(up, 0.5 * a * tau**2, np.where(down, length[i] - 0.5 * a * (total - tau) ** 2,
                                                    0.5 * a * ramp**2 + vp * (tau - ramp)))
        v = np.where(up, a * tau, np.where(down, a * (total - tau), vp))
        acc = np.where(up, a, np.where(down, -a, 0.0))
        unit = np.divide(step[i], length[i][..., None], out=np.zeros_like(step[i]), where=length[i][..., None] > 0)
        if order == 0:
            return self.waypoints[i] + s[..., None] * unit
        value = {1: v, 2: acc}.get(order, np.zeros_like(tau))
        return value[..., None] * unit


def mission_plan(plan: Plan) -> Plan:
    """The plan as its exported mission flies it (:class:`MissionCurve` through its waypoints at its speed and
    acceleration limits, no compensation, no Poly4D pieces), judged against that mission."""
    curve = MissionCurve(np.asarray(plan.waypoints, float), float(plan.limits["v_max"]), float(plan.limits["a_max"]))
    return replace(plan, trajectory=curve, command=None, poly4d=[])  # type: ignore[arg-type]


def gap_to_trajectory(plan: Plan, step_m: float | None = None) -> float:
    """Mean distance [m] of the mission's straight segments from the plan's smooth trajectory (samples ``step_m``
    apart along both, default ``dx / 4``): how far the exported mission's path lies from the planned one."""
    h = plan.dx / 4 if step_m is None else float(step_m)
    wp = np.asarray(plan.waypoints, float)
    pts = np.concatenate([a + np.linspace(0.0, 1.0, max(2, math.ceil(np.linalg.norm(b - a) / h)))[:, None] * (b - a)
                          for a, b in itertools.pairwise(wp)])
    _, traj = plan.trajectory.sample(max(plan.trajectory.duration / 4000, h / max(plan.limits["v_max"], 1e-9)))
    nearest = np.min(np.linalg.norm(pts[:, None, :] - traj[None, ::4, :], axis=2), axis=1)
    return float(nearest.mean())


def to_lonlat(points: np.ndarray, crs: str, origin_xy: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """``(n, 3)`` plan points [m] to ``(n, 3)`` ``lon, lat`` [deg, WGS 84] and the unchanged z [m].

    Parameters
    ----------
    points
        ``(n, 3)`` x, y [m] in the plan frame, z [m] above the ground.
    crs
        The projected CRS of the plan frame (e.g. ``"EPSG:32635"``).
    origin_xy
        Where the plan frame's (0, 0) lies in ``crs`` [m].
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
        raise PlanningError(f"points must be a finite (n, 3) array, got shape {p.shape}")
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(p[:, 0] + origin_xy[0],
                                                                               p[:, 1] + origin_xy[1])
    return np.column_stack([lon, lat, p[:, 2]])


def from_lonlat(lonlat: np.ndarray, crs: str, origin_xy: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Inverse of :func:`to_lonlat`: ``(n, 3)`` lon, lat [deg], z [m] to plan-frame points [m]."""
    q = np.atleast_2d(np.asarray(lonlat, dtype=float))
    x, y = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(q[:, 0], q[:, 1])
    return np.column_stack([np.asarray(x) - origin_xy[0], np.asarray(y) - origin_xy[1], q[:, 2]])


def _altitude_reference(ground_altitude_m: float | None) -> str:
    if ground_altitude_m is None:
        return "metres above the tile's ground plane (no terrain model: not ellipsoidal heights)"
    return f"metres above the WGS 84 ellipsoid (the ground plane given as {ground_altitude_m:g} m)"


def geojson_of(
    plan: Plan,
    crs: str,
    *,
    origin_xy: Sequence[float] = (0.0, 0.0),
    ground_altitude_m: float | None = None,
    sample_dt: float = 0.5,
    properties: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The plan as a GeoJSON FeatureCollection (see the module docstring).

    Parameters
    ----------
    plan
        The plan, in metres of ``crs`` (shifted by ``origin_xy``), z above the ground.
    crs, origin_xy
        See :func:`to_lonlat`.
    ground_altitude_m
        Ellipsoidal height [m] of the ground plane; None writes heights above the ground.
    sample_dt
        Time between trajectory samples [s].
    properties
        Extra properties for every feature (source, scenario, wind...), JSON-serialisable.
    """
    shift = 0.0 if ground_altitude_m is None else float(ground_altitude_m)
    _, pos = plan.trajectory.sample(sample_dt)
    common = {**dict(properties or {}), "crs": crs, "altitude_reference": _altitude_reference(ground_altitude_m),
              "v_max_m_s": plan.limits.get("v_max"), "clearance_m": plan.limits.get("clearance_m")}

    def coords(points: np.ndarray) -> list[list[float]]:
        q = to_lonlat(points, crs, origin_xy)
        q[:, 2] += shift
        return q.tolist()

    length = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
    features = [
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords(pos)},
         "properties": {**common, "role": "trajectory", "sample_dt_s": sample_dt, "duration_s": plan.trajectory.duration,
                        "length_m": length}},
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords(plan.waypoints)},
         "properties": {**common, "role": "mission", "n_waypoints": len(plan.waypoints)}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": coords(plan.start[None])[0]},
         "properties": {**common, "role": "start"}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": coords(plan.goal[None])[0]},
         "properties": {**common, "role": "goal"}},
    ]
    return {"type": "FeatureCollection", "features": features}


def _item(seq: int, command: int, frame: int, params: Sequence[float | None]) -> dict[str, Any]:
    item = {"autoContinue": True, "command": command, "doJumpId": seq, "frame": frame, "params": list(params),
            "type": "SimpleItem"}
    if frame == MAV_FRAME_GLOBAL_RELATIVE_ALT:
        item |= {"Altitude": params[6], "AltitudeMode": QGC_ALTITUDE_RELATIVE, "AMSLAltAboveTerrain": None}
    return item


def mission_items(plan: Plan, crs: str, *, origin_xy: Sequence[float] = (0.0, 0.0),
                  land: bool = False) -> list[tuple[int, int, list[float | None]]]:
    """The mission as ``(command, frame, params[7])`` rows (NaN yaw as None: "keep the vehicle's yaw mode").

    Takeoff to the start's height at the start, the speed set to the plan's ``v_max``, one
    waypoint per plan waypoint after the start, and a landing at the goal when ``land``.
    """
    geo = to_lonlat(plan.waypoints, crs, origin_xy)
    lon0, lat0, z0 = geo[0]
    rows: list[tuple[int, int, list[float | None]]] = [
        (MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0.0, 0.0, 0.0, None, lat0, lon0, z0]),
        # speed type 1 = ground speed; throttle -1 = unchanged.
        (MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, [1.0, float(plan.limits["v_max"]), -1.0, 0.0, 0.0, 0.0, 0.0]),
    ]
    rows += [(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0.0, 0.0, 0.0, None, lat, lon, z])
             for lon, lat, z in geo[1:]]
    if land:
        lon, lat, _ = geo[-1]
        rows.append((MAV_CMD_NAV_LAND, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0.0, 0.0, 0.0, None, lat, lon, 0.0]))
    return rows


def qgc_plan_of(
    plan: Plan,
    crs: str,
    *,
    origin_xy: Sequence[float] = (0.0, 0.0),
    firmware: str = "px4",
    ground_altitude_m: float = 0.0,
    fence_xy: Sequence[Sequence[float]] | None = None,
    land: bool = False,
) -> dict[str, Any]:
    """The plan as a QGroundControl ``.plan`` document (see the module docstring).

    Parameters
    ----------
    plan, crs, origin_xy
        See :func:`geojson_of`.
    firmware
        ``"px4"`` or ``"ardupilot"`` (the file's ``firmwareType``).
    ground_altitude_m
        Altitude [m AMSL] of the home position (the ground below the start); it only places
        the home marker: every mission altitude is relative to home.
    fence_xy
        Optional inclusion-fence polygon, ``(m, 2)`` plan-frame x, y [m] (e.g. the corridor's square).
    land
        End with a landing at the goal instead of hovering there.
    """
    if firmware not in FIRMWARE:
        raise PlanningError(f"unknown firmware {firmware!r}; choose one of {sorted(FIRMWARE)}")
    items = [_item(seq, command, frame, params)
             for seq, (command, frame, params) in enumerate(mission_items(plan, crs, origin_xy=origin_xy, land=land), 1)]
    lon0, lat0, _ = to_lonlat(plan.start[None], crs, origin_xy)[0]
    polygons = []
    if fence_xy is not None:
        ring = to_lonlat(np.column_stack([np.asarray(fence_xy, float), np.zeros(len(fence_xy))]), crs, origin_xy)
        polygons.append({"inclusion": True, "polygon": [[lat, lon] for lon, lat, _ in ring], "version": 1})
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE[firmware],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "cruiseSpeed": float(plan.limits["v_max"]),
            "hoverSpeed": float(plan.limits["v_max"]),
            "globalPlanAltitudeMode": QGC_ALTITUDE_RELATIVE,
            "plannedHomePosition": [lat0, lon0, float(ground_altitude_m)],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": polygons},
        "rallyPoints": {"version": 2, "points": []},
    }


def wpl_of(plan: Plan, crs: str, *, origin_xy: Sequence[float] = (0.0, 0.0), ground_altitude_m: float = 0.0,
           land: bool = False) -> str:
    """The plan as a ``QGC WPL 110`` waypoint file: line 0 the home on the ground below the start
    (``MAV_FRAME_GLOBAL``, ``ground_altitude_m`` AMSL), then the items of :func:`mission_items`.
    An unset yaw is written 0 (ArduPilot ignores a waypoint's yaw; its ``WP_YAW_BEHAVIOR`` rules)."""
    lon0, lat0, _ = to_lonlat(plan.start[None], crs, origin_xy)[0]
    rows = [(0, 1, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, [0.0, 0.0, 0.0, 0.0, lat0, lon0, float(ground_altitude_m)])]
    rows += [(seq, 0, frame, command, [0.0 if v is None else v for v in params])
             for seq, (command, frame, params) in enumerate(mission_items(plan, crs, origin_xy=origin_xy, land=land), 1)]
    lines = [WPL_HEADER]
    for seq, current, frame, command, params in rows:
        # 10 decimals of a degree are ~0.01 mm: the file does not limit the round trip.
        fields = [str(seq), str(current), str(frame), str(command), *(f"{v:.10f}" for v in params), "1"]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def _write_text(path: str | os.PathLike[str], text: str) -> Path:
    with atomic_path(path) as tmp:  # never a half-written mission under the final name
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _json_text(doc: dict[str, Any], indent: int | None) -> str:
    try:
        return json.dumps(doc, indent=indent, allow_nan=False) + "\n"
    except ValueError as exc:  # NaN or infinity: not JSON, and not a place
        raise PlanningError(f"cannot write a map file: {exc}") from None


def save_geojson(plan: Plan, path: str | os.PathLike[str], crs: str, **kw: Any) -> Path:
    """Write :func:`geojson_of` to ``path`` (atomically)."""
    return _write_text(path, _json_text(geojson_of(plan, crs, **kw), indent=None))


def save_qgc_plan(plan: Plan, path: str | os.PathLike[str], crs: str, **kw: Any) -> Path:
    """Write :func:`qgc_plan_of` to ``path`` (atomically)."""
    return _write_text(path, _json_text(qgc_plan_of(plan, crs, **kw), indent=1))


def save_wpl(plan: Plan, path: str | os.PathLike[str], crs: str, **kw: Any) -> Path:
    """Write :func:`wpl_of` to ``path`` (atomically)."""
    return _write_text(path, wpl_of(plan, crs, **kw))
