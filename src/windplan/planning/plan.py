"""A complete plan (path, waypoints, trajectory, Crazyflie pieces) and its JSON / CSV files.

The JSON plan is versioned: ``{"format": "windplan.plan", "version": 2, ...}``. It stores the
trajectory exactly (the quintic B-spline's knots and coefficients) as well as samples, so a
loaded plan evaluates identically without refitting, and its :class:`~windplan.planning.provenance.Provenance`
record (schema-versioned of its own). Version 1 files (a free ``source`` dict instead of the
record) still load when that dict says nothing the record cannot hold.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from windplan.challenge.vehicle import VehicleModel
from windplan.errors import plain
from windplan.files import atomic_path, read_json
from windplan.geometry.scene import Box
from windplan.planning.compensation import compensated_command
from windplan.planning.crazyflie import PieceTrajectory, Poly4DPiece, fit_poly4d
from windplan.planning.errors import PlanningError
from windplan.planning.provenance import Provenance
from windplan.planning.safety import ClearanceChecker
from windplan.planning.search import PathResult, find_path, path_cost, polyline_cost
from windplan.planning.shortcut import shortcut
from windplan.planning.trajectory import Trajectory, fit_trajectory

PLAN_FORMAT = "windplan.plan"
PLAN_VERSION = 2
#: Plan format versions :func:`load_plan` reads (1: before the typed provenance record).
READABLE_VERSIONS = (1, 2)


@dataclass(frozen=True)
class Plan:
    """Everything a flight needs, plus the numbers to judge it.

    Attributes
    ----------
    start, goal
        ``(3,)`` requested end points [m].
    dx, origin, shape
        The planning grid: spacing [m], lower corner [m], cells per axis.
    corridor
        The allowed box [m], or None for the whole grid.
    cells
        ``(n, 3)`` grid path (indices) of the optimal search.
    waypoints
        ``(m, 3)`` shortcut waypoints [m] the trajectory passes through.
    trajectory
        The smooth flight: the path the vehicle should fly and is judged against.
    costs
        ``grid_path`` (search cost), ``waypoints`` and ``trajectory`` (line integrals of the
        cost along those curves) [m x cost unit].
    poly4d
        Crazyflie pieces of the command, or an empty list.
    weights
        The weights of the cost (plain dict): the paper's challenge weights, or the vehicle-aware
        challenge's coefficients (``provenance.challenge`` says which), or None.
    provenance
        Where the plan came from and how to fly and score it: scene, source, wind case, scoring
        weights, CFD wind, checkpoint, vehicle, tile frame (:class:`~windplan.planning.provenance.Provenance`).
    limits
        ``v_max`` [m/s], ``a_max`` [m/s^2], ``clearance_m`` [m] and similar settings.
    command
        The wind-compensated curve the vehicle is commanded so that it flies ``trajectory``
        (:mod:`windplan.planning.compensation`), or None: it is commanded ``trajectory``.
    """

    start: np.ndarray
    goal: np.ndarray
    dx: float
    origin: np.ndarray
    shape: tuple[int, int, int]
    corridor: Box | None
    cells: np.ndarray
    waypoints: np.ndarray
    trajectory: Trajectory
    costs: dict[str, float]
    poly4d: list[Poly4DPiece] = field(default_factory=list)
    weights: dict[str, float] | None = None
    provenance: Provenance = field(default_factory=Provenance)
    limits: dict[str, float] = field(default_factory=dict)
    command: Trajectory | None = None

    @property
    def reference(self) -> Trajectory | PieceTrajectory:
        """What a vehicle is commanded to fly: the Poly4D pieces when the plan has them (a Crazyflie
        flies those), else the command or the trajectory. Every flight backend flies this."""
        if self.poly4d:
            return PieceTrajectory(tuple(self.poly4d))
        return self.trajectory if self.command is None else self.command

    @property
    def target(self) -> Trajectory | PieceTrajectory:
        """What a flight is judged against: the commanded curve when the plan has no wind
        compensation (so a flight's displacement is its tracking error), else the trajectory."""
        return self.reference if self.command is None else self.trajectory

    # --- files ---------------------------------------------------------------------------
    def to_dict(self, sample_dt: float = 0.1) -> dict[str, Any]:
        """Plain-data form of the JSON plan (trajectory samples every ``sample_dt`` [s])."""
        t, pos = self.trajectory.sample(sample_dt)
        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "provenance": self.provenance.to_dict(),
            "weights": self.weights,
            "limits": self.limits,
            "grid": {"dx": self.dx, "origin": self.origin.tolist(), "shape": list(self.shape)},
            "corridor": None if self.corridor is None else self.corridor.as_dict(),
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "costs": self.costs,
            "path_cells": self.cells.tolist(),
            "waypoints": self.waypoints.tolist(),
            "trajectory": {
                **_spline_dict(self.trajectory),
                "samples": {"dt": sample_dt, "t": t.tolist(), "position": pos.tolist()},
            },
            "command": None if self.command is None else {**_spline_dict(self.command),
                                                          "points": self.command.waypoints.tolist()},
            "poly4d": [
                {
                    "duration": p.duration,
                    "x": p.x.tolist(),
                    "y": p.y.tolist(),
                    "z": p.z.tolist(),
                    "yaw": p.yaw.tolist(),
                }
                for p in self.poly4d
            ],
        }

    def save_json(self, path: str | os.PathLike[str], sample_dt: float = 0.1) -> None:
        """Write the versioned JSON plan (atomically: :func:`windplan.files.atomic_path`)."""
        text = json.dumps(self.to_dict(sample_dt), indent=1)
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8")

    def save_csv(self, path: str | os.PathLike[str], dt: float = 0.05) -> None:
        """Write trajectory samples every ``dt`` [s] as CSV columns ``t, x, y, z`` [s, m]."""
        t, pos = self.trajectory.sample(dt)
        with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "x", "y", "z"])
            for ti, p in zip(t, pos):
                w.writerow([f"{ti:.6f}", f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}"])


def _spline_dict(curve: Trajectory) -> dict[str, Any]:
    sp = curve.spline
    return {"kind": "bspline", "degree": int(sp.k), "knots": sp.t.tolist(), "coefficients": np.asarray(sp.c).tolist(),
            "waypoint_times": curve.times.tolist(), "duration": curve.duration}


def _spline_from(spec: dict[str, Any], points: Any) -> Trajectory:
    spline = BSpline(np.asarray(spec["knots"], float), np.asarray(spec["coefficients"], float), int(spec["degree"]))
    return Trajectory(spline=spline, times=np.asarray(spec["waypoint_times"], float), waypoints=np.asarray(points, float))


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """Read a JSON plan written by :meth:`Plan.save_json` (this version or a version-1 file).

    Raises
    ------
    PlanningError
        When the file is missing, not JSON, not a ``windplan.plan``, of a version this windplan
        does not read, lacks a field or holds a provenance record that cannot be read (one line
        naming it).
    """
    name = os.fspath(path)
    data = read_json(name, "plan file", error=PlanningError)
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise PlanningError(f"{name!r} is not a {PLAN_FORMAT} file (format = {data.get('format') if isinstance(data, dict) else None!r})")
    version = data.get("version")
    if version not in READABLE_VERSIONS:
        raise PlanningError(f"{name!r} is plan format version {version!r}; this windplan reads versions "
                            f"{', '.join(map(str, READABLE_VERSIONS))}")
    try:
        provenance = (Provenance.from_legacy(data["source"], f"plan file {name!r}") if version == 1
                      else Provenance.from_dict(data["provenance"], f"plan file {name!r}"))
        traj = _spline_from(data["trajectory"], data["waypoints"])
        command = data.get("command")  # absent from plans written before wind compensation existed
        command = None if command is None else _spline_from(command, command["points"])
        grid = data["grid"]
        corridor = None if data["corridor"] is None else Box(tuple(data["corridor"]["lo"]), tuple(data["corridor"]["hi"]))
        pieces = [
            Poly4DPiece(
                duration=float(p["duration"]),
                x=np.asarray(p["x"], np.float32),
                y=np.asarray(p["y"], np.float32),
                z=np.asarray(p["z"], np.float32),
                yaw=np.asarray(p["yaw"], np.float32),
            )
            for p in data["poly4d"]
        ]
        return Plan(
            start=np.asarray(data["start"], float),
            goal=np.asarray(data["goal"], float),
            dx=float(grid["dx"]),
            origin=np.asarray(grid["origin"], float),
            shape=tuple(int(v) for v in grid["shape"]),  # type: ignore[arg-type]
            corridor=corridor,
            cells=np.asarray(data["path_cells"], np.int64).reshape(-1, 3),
            waypoints=np.asarray(data["waypoints"], float),
            trajectory=traj,
            costs={k: float(v) for k, v in data["costs"].items()},
            poly4d=pieces,
            weights=data["weights"],
            provenance=provenance,
            limits=data["limits"],
            command=command,
        )
    except PlanningError:
        raise
    except KeyError as exc:
        raise PlanningError(f"plan file {name!r} lacks the field {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise PlanningError(f"plan file {name!r} is corrupt: {exc}") from None


def plan_flight(
    cost: np.ndarray,
    occupancy: np.ndarray,
    start: tuple[float, float, float] | np.ndarray,
    goal: tuple[float, float, float] | np.ndarray,
    *,
    dx: float,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    corridor: Box | None = None,
    clearance_m: float = 0.0,
    v_max: float = 1.0,
    a_max: float = 1.0,
    shortcut_tol: float = 0.05,
    poly4d_error_m: float | None = 0.02,
    weights: dict[str, float] | None = None,
    provenance: Provenance | None = None,
    variation: np.ndarray | None = None,
    wind: np.ndarray | None = None,
    vehicle: VehicleModel | None = None,
) -> Plan:
    """Search, shortcut, fit a trajectory and Crazyflie pieces: the whole planning stage.

    Parameters
    ----------
    cost
        Cell costs ``(nx, ny, nz)`` (e.g. the flight challenge), ``+inf`` in buildings.
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings.
    start, goal
        End points [m].
    dx, origin
        Grid spacing [m] and lower corner [m].
    corridor
        Allowed box [m], or None.
    clearance_m
        Clearance radius [m] from buildings and the floor: the search avoids cells whose
        centre is closer than ``clearance_m + dx / 2``, and waypoints and trajectory samples
        keep ``clearance_m`` (see :class:`~windplan.planning.safety.ClearanceChecker`); the
        trajectory also stays inside the ``corridor`` (within ``dx / 8``: a geofence is built from it).
    v_max, a_max
        Speed [m/s] and acceleration [m/s^2] limits of the trajectory.
    shortcut_tol
        Largest relative cost increase allowed by shortcutting.
    poly4d_error_m
        Tolerance [m] of the Crazyflie pieces; None skips fitting them.
    weights, provenance
        The cost's weights and the plan's provenance, stored in the plan.
    variation
        Optional per-edge term ``(m, nx, ny, nz)`` of the cost: a step ``u -> v`` costs
        ``|V(v) - V(u)|`` more (:func:`~windplan.planning.search.find_path`). The search,
        the shortcutting and the recorded costs all use it.
    wind, vehicle
        The predicted wind ``(3, nx, ny, nz)`` [m/s] on the grid and the vehicle model: the plan
        then carries a wind-compensated ``command`` (:mod:`windplan.planning.compensation`) and
        its Poly4D pieces are the command's; ``provenance.wind_compensation`` is the mean weight of
        the compensation over the flight (1, less where it fades out near the corridor's faces or
        the clearance; 0 when no compensation is safe and the plan has no command).

    Returns
    -------
    Plan
    """
    checker = ClearanceChecker(np.asarray(occupancy, bool), dx, origin, clearance_m)
    search_cost = checker.inflate(cost) if clearance_m > 0 else np.asarray(cost, dtype=np.float64)
    p0 = np.asarray(start, dtype=float)
    p1 = np.asarray(goal, dtype=float)
    for name, p in (("start", p0), ("goal", p1)):
        if p.shape == (3,) and np.all(np.isfinite(p)) and not checker.safe(p[None])[0]:
            raise PlanningError(f"{name} {plain(p)} is inside a building or within {plain(clearance_m)} m of one or "
                                f"the floor")
    res: PathResult = find_path(search_cost, p0, p1, dx=dx, origin=origin, corridor=corridor, variation=variation)
    dense = np.vstack([p0, res.points[1:-1], p1]) if len(res.points) > 1 else np.vstack([p0, p1])
    waypoints = shortcut(dense, checker, cost, rel_tol=shortcut_tol, variation=variation)
    traj = fit_trajectory(waypoints, v_max=v_max, a_max=a_max, checker=checker, bounds=corridor)
    kw = {"dx": dx, "origin": origin, "variation": variation}
    _, pos = traj.sample(max(traj.duration / 4000, dx / (8 * v_max)))
    costs = {
        "grid_path": res.cost,
        "grid_path_on_cost": path_cost(cost, res.cells, dx=dx, variation=variation),
        "waypoints": polyline_cost(cost, waypoints, **kw),
        "trajectory": polyline_cost(cost, pos, **kw),
        "search_seconds": res.seconds,
    }
    command = None
    record = provenance or Provenance()
    if wind is not None:
        if vehicle is None:
            raise PlanningError("wind compensation needs the vehicle model (vehicle=...)")
        command, share = compensated_command(traj, wind, dx=dx, origin=np.asarray(origin, float), vehicle=vehicle,
                                             checker=checker, corridor=corridor)
        record = record.with_(wind_compensation=share)
    flown = traj if command is None else command
    pieces = fit_poly4d(flown, max_error_m=poly4d_error_m)[0] if poly4d_error_m is not None else []
    return Plan(
        start=p0,
        goal=p1,
        dx=float(dx),
        origin=np.asarray(origin, float),
        shape=tuple(int(v) for v in np.shape(cost)),  # type: ignore[arg-type]
        corridor=corridor,
        cells=res.cells,
        waypoints=traj.waypoints,
        trajectory=traj,
        costs=costs,
        poly4d=pieces,
        weights=weights,
        provenance=record,
        command=command,
        limits={"v_max": float(v_max), "a_max": float(a_max), "clearance_m": float(clearance_m), "shortcut_tol": float(shortcut_tol)},
    )
