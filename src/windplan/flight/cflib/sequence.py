"""The flight sequence, worked out without any I/O: checks of the plan, heights, timeline, commands.

Both a real flight (:mod:`windplan.flight.cflib.flight`) and a dry run use these, so a dry
run lists exactly what a flight would send.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from windplan.errors import plain, plural
from windplan.flight.cflib.mocap import EXTPOSE_MAX_HZ
from windplan.flight.cflib.options import CONTROLLERS, ESTIMATORS, CflibOptions
from windplan.flight.errors import FlightError
from windplan.flight.geofence import Geofence
from windplan.geometry.scene import Box
from windplan.planning import Plan
from windplan.planning.crazyflie import (
    MAX_PIECES,
    PIECE_BYTES,
    TRAJECTORY_MEMORY_BYTES,
    Poly4DPiece,
)

EXT_QUAT_STD_DEV = 0.06  # [rad] locSrv.extQuatStdDev: the firmware default trusts mocap attitude too much
LAND_HEIGHT_M = 0.03  # [m] above the take-off spot: the controller must not push into the floor
SETTLE_S = 0.3  # [s] hover at the start before the trajectory
GOTO_MIN_S = 0.5  # [s]
GROUND_CLEARANCE_M = 0.1  # [m] the fence's floor, until the trajectory starts, lies this far below the ground
ESTIMATOR_PERIOD_MS = 100
ESTIMATOR_WINDOW = 10
ESTIMATOR_SPAN = 0.001


def to_mocap_frame(pieces: Sequence[Poly4DPiece], frame_offset: Sequence[float]) -> list[Poly4DPiece]:
    """The pieces shifted from the world frame into the mocap frame (``mocap = world - frame_offset``).

    Only the constant coefficients change (float64 difference, rounded to float32).
    """
    off = np.asarray(frame_offset, dtype=np.float64)
    out = []
    for p in pieces:
        axes = []
        for i, c in enumerate((p.x, p.y, p.z)):
            c = np.array(c, dtype=np.float32)
            c[0] = np.float32(np.float64(c[0]) - off[i])
            axes.append(c)
        out.append(replace(p, x=axes[0], y=axes[1], z=axes[2], yaw=np.array(p.yaw, dtype=np.float32)))
    return out


@dataclass(frozen=True)
class Preflight:
    """A plan checked for flight: its pieces (world and mocap frame), their size and duration, the fences."""

    pieces_world: list[Poly4DPiece]
    pieces_mocap: list[Poly4DPiece]
    nbytes: int
    duration: float  # [s] of the pieces
    fence: Geofence
    ground_fence: Geofence  # the fence with its floor lowered to the ground, until the trajectory starts
    start_mocap: np.ndarray  # (3,) [m] the pieces' start, mocap frame


def preflight(plan: Plan, options: CflibOptions) -> Preflight:
    """Refuse a plan without pieces, leaving the fence, or overflowing the nominal memory (FlightError)."""
    pieces = list(plan.poly4d)
    if not pieces:
        raise FlightError("the plan has no Poly4D pieces for the Crazyflie; re-plan with poly4d_error_m set "
                          "(plan_flight fits them by default)")
    nbytes = len(pieces) * PIECE_BYTES
    if nbytes > TRAJECTORY_MEMORY_BYTES:
        raise FlightError(f"the plan's {len(pieces)} Poly4D pieces take {nbytes} bytes, "
                          f"{nbytes - TRAJECTORY_MEMORY_BYTES} bytes ({plural(len(pieces) - MAX_PIECES, 'piece')}) "
                          f"more than the Crazyflie's {TRAJECTORY_MEMORY_BYTES}-byte trajectory memory "
                          f"({MAX_PIECES} pieces); re-plan with a looser poly4d_error_m")
    fence = Geofence.for_plan(plan, options.geofence_margin_m)
    fence.check_plan(plan)  # the trajectory and the pieces, as every backend checks them
    duration = float(sum(np.float32(p.duration) for p in pieces))
    lo = np.array(fence.box.lo, dtype=float)
    lo[2] = min(lo[2], float(plan.origin[2]) - GROUND_CLEARANCE_M)
    ground_fence = Geofence(Box(tuple(lo.tolist()), tuple(fence.box.hi)))
    mocap = to_mocap_frame(pieces, options.frame_offset)
    start = np.array([mocap[0].x[0], mocap[0].y[0], mocap[0].z[0]], dtype=np.float64)
    return Preflight(pieces, mocap, nbytes, duration, fence, ground_fence, start)


def flight_sequence(options: CflibOptions, pre: Preflight, ground: np.ndarray) -> dict[str, Any]:
    """Heights, go-to and timeline of the flight from the take-off spot ``ground`` (mocap frame)."""
    takeoff = np.array([ground[0], ground[1], ground[2] + options.takeoff_height_m])
    dist = float(np.linalg.norm(pre.start_mocap - takeoff))
    goto_s = max(dist / options.goto_speed_mps, GOTO_MIN_S)
    return {"ground": ground, "takeoff": takeoff, "land_z": float(ground[2] + LAND_HEIGHT_M), "goto_s": goto_s,
            "timeline": {"arm_wait_s": options.arm_wait_s, "takeoff_s": options.takeoff_duration_s,
                         "goto_s": goto_s, "settle_s": SETTLE_S, "trajectory_s": pre.duration,
                         "land_s": options.land_duration_s}}


def ground_problem(options: CflibOptions, pre: Preflight, seq: dict[str, Any]) -> str | None:
    """Why the vehicle must not take off from where it sits, or None."""
    offset = np.asarray(options.frame_offset)
    spot = seq["ground"] + offset
    if pre.ground_fence.excess(spot[None])[0] > 0:
        return (f"the Crazyflie sits at {plain(np.round(spot, 3))} (world), outside the geofence "
                f"{pre.ground_fence.box}; move it under the corridor")
    top = seq["takeoff"][2] + offset[2]
    if top > pre.fence.box.hi[2]:
        return f"the take-off height {top:.2f} m (world) is above the geofence ceiling {pre.fence.box.hi[2]:.2f} m"
    return None


def parameters(options: CflibOptions) -> list[tuple[str, float, bool]]:
    """(name, value, optional) of the parameters set before the flight, in the order they are set."""
    return [("stabilizer.estimator", ESTIMATORS[options.estimator], False),
            ("stabilizer.controller", CONTROLLERS[options.controller], False),
            ("commander.enHighLevel", 1, True),
            ("locSrv.extQuatStdDev", EXT_QUAT_STD_DEV, False)]


def log_blocks() -> list[tuple[str, list[tuple[str, str]]]]:
    """The two log blocks (name, [(variable, fetch type)]): position and velocity; attitude, gyro, battery."""
    pos = [(f"stateEstimate.{v}", "float") for v in ("x", "y", "z", "vx", "vy", "vz")]
    att = ([(f"stateEstimate.{v}", "float") for v in ("qx", "qy", "qz", "qw")]
           + [(f"gyro.{v}", "FP16") for v in "xyz"] + [("pm.vbat", "FP16")])
    return [("windplan_position", pos), ("windplan_attitude", att)]


def planned_commands(options: CflibOptions, pre: Preflight, seq: dict[str, Any]) -> list[dict[str, Any]]:
    """Every parameter set and command a flight sends, in order (what a dry run lists)."""
    commands: list[dict[str, Any]] = []
    for name, value, optional in parameters(options):
        commands.append({"op": "param", "name": name, "value": value, **({"only_if_in_toc": True} if optional else {})})
    commands.append({"op": "extpose_stream", "rigid_body": options.rigid_body, "max_rate_hz": EXTPOSE_MAX_HZ})
    commands += [{"op": "param", "name": "kalman.resetEstimation", "value": 1},
                 {"op": "param", "name": "kalman.resetEstimation", "value": 0},
                 {"op": "wait_estimator", "variables": ["kalman.varPX", "kalman.varPY", "kalman.varPZ"],
                  "period_ms": ESTIMATOR_PERIOD_MS, "window": ESTIMATOR_WINDOW, "span": ESTIMATOR_SPAN}]
    n = len(pre.pieces_mocap)
    commands += [{"op": "upload_trajectory", "address": 0, "pieces": n, "bytes": pre.nbytes, "verify": "read back"},
                 {"op": "define_trajectory", "id": options.trajectory_id, "offset": 0, "n_pieces": n,
                  "type": "poly4d"}]
    commands += [{"op": "log_start", "name": name, "period_ms": 1000.0 / options.log_rate_hz,
                  "variables": [f"{v}:{t}" for v, t in variables]} for name, variables in log_blocks()]
    start = pre.start_mocap
    commands += [{"op": "arm", "on": True},
                 {"op": "takeoff", "height": float(seq["takeoff"][2]), "yaw": 0.0,
                  "duration": options.takeoff_duration_s},
                 {"op": "go_to", "x": float(start[0]), "y": float(start[1]), "z": float(start[2]), "yaw": 0.0,
                  "duration": seq["goto_s"], "relative": False},
                 {"op": "start_trajectory", "id": options.trajectory_id, "time_scale": 1.0, "relative": False,
                  "reversed": False},
                 {"op": "land", "height": seq["land_z"], "yaw": 0.0, "duration": options.land_duration_s},
                 {"op": "stop"},
                 {"op": "arm", "on": False}]
    return commands


def flight_meta(options: CflibOptions, plan: Plan, pre: Preflight, trial: int, seed: int) -> dict[str, Any]:
    """The metadata every cflib log starts with."""
    return {"backend": "cflib", "trial": int(trial), "seed": int(seed), "uri": options.uri,
            "log_rate_hz": options.log_rate_hz, "controller": options.controller, "estimator": options.estimator,
            "frame_offset": list(options.frame_offset),
            "mocap": {"type": options.mocap_type, "hostname": options.mocap_hostname, "rigid_body": options.rigid_body},
            "geofence": {"lo": list(pre.fence.box.lo), "hi": list(pre.fence.box.hi),
                         "margin_m": options.geofence_margin_m},
            "plan_source": plan.provenance.to_dict(), "completed": False, "interrupted": False, "failsafe": None}
