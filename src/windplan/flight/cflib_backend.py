"""The ``cflib`` backend: a real Crazyflie over a Crazyradio, tracked by a motion-capture system.

::

    backend = CflibBackend("radio://0/80/2M/E7E7E7E7E7", mocap_type="optitrack",
                           mocap_hostname="192.168.1.10", rigid_body="cf1", frame_offset=(0.0, 0.0, 0.0))
    log = backend.fly(load_plan("plan_cfd.json"), trial=0, seed=0)

Frames
    The plan is in the world frame; the motion capture (and so the Crazyflie, which flies on
    the poses it is sent) in the *mocap frame*, a pure translation away:
    ``world = mocap + frame_offset`` [m]. The pieces uploaded are the plan's shifted into the
    mocap frame (:func:`to_mocap_frame`: only the constant coefficients change); the log is
    shifted back, so a :class:`FlightLog` is always in the world frame.

Flight sequence (:meth:`CflibBackend.fly`), as implemented
    1. Refuse, before any I/O, a plan without Poly4D pieces, one whose trajectory or pieces
       leave the geofence (:class:`Geofence` ``for_plan(plan, geofence_margin_m)``), or whose
       pieces do not fit the nominal 4,096-byte trajectory memory.
    2. For a ``radio://`` URI, look for the Crazyradio with cflib's own USB scan
       (``cflib.drivers.crazyradio.get_serials``); none (or not the one the URI names): FlightError.
    3. Connect to the motion capture (``motioncapture.connect(type, {"hostname": ..., **options})``)
       in a thread and wait for a frame with the rigid body (``mocap_timeout_s``).
    4. Connect (``SyncCrazyflie`` on a cacheless ``Crazyflie``; TOCs and parameter values, within
       ``connect_timeout_s``). Refuse a plan whose pieces do not fit the trajectory memory the
       firmware reports (``cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0].size``), saying by how many
       bytes and pieces; nothing is written then.
    5. Parameters, each acknowledged by the firmware's echo: ``stabilizer.estimator`` (2, Kalman),
       ``stabilizer.controller`` (2, Mellinger by default), ``commander.enHighLevel = 1`` only if the
       firmware still has it (deprecated since 2023.02), ``locSrv.extQuatStdDev`` (0.06 rad).
    6. Stream every motion-capture pose (mocap frame, at most 100 Hz) as external pose
       (``cf.extpos.send_extpose``) from the motion-capture thread, until the link closes.
    7. ``kalman.resetEstimation`` 1 then 0, and wait until the last 10 values (100 ms apart) of
       ``kalman.varPX/varPY/varPZ`` each span less than 0.001 (``estimator_timeout_s``).
    8. Upload the shifted pieces to the trajectory memory at address 0 (cflib's ``TrajectoryMemory``
       with ``Poly4D`` elements, ``write_data`` with a time-out), read them back and compare, then
       ``define_trajectory(trajectory_id, 0, n_pieces, POLY4D)``.
    9. Start two log blocks at ``log_rate_hz``: ``stateEstimate.{x,y,z,vx,vy,vz}`` (float) and
       ``stateEstimate.{qx,qy,qz,qw}`` (float) + ``gyro.{x,y,z}`` + ``pm.vbat`` (FP16).
    10. Refuse to take off if the battery is below ``low_battery_v``, the vehicle is outside the
        fence (with its floor lowered to the ground), the supervisor reports it tumbled, crashed
        or locked (protocol >= 12), or the take-off height is above the fence.
    11. Fail-safes armed. Arming request, wait ``arm_wait_s``; ``takeoff(ground + takeoff_height_m,
        takeoff_duration_s)`` above the spot where it sits; ``go_to(start)`` at ``goto_speed_mps``
        (at least 0.5 s); settle 0.3 s; ``start_trajectory(trajectory_id, relative=False)``: the
        log's ``t = 0``; wait the trajectory's duration.
    12. ``land(ground + 0.03 m, land_duration_s)``, wait, ``stop()`` (motors off), disarm, stop the
        log blocks, close the link and the motion capture.

Fail-safes (from take-off until the landing starts; each logs its event, then ``landing`` and
``landed``, and lands as in step 12)
    ``tracking_lost``: no frame with the rigid body for longer than ``tracking_timeout_s``;
    ``geofence``: the motion-capture position or the state estimate (world frame) outside the
    fence (the floor lowered to the ground until the trajectory starts); ``low_battery``:
    ``pm.vbat`` below ``low_battery_v`` for 0.5 s in a row (not a single sag);
    ``interrupted``: Ctrl-C. A fail-safe ends the flight early and ``fly`` returns the log
    (``meta["completed"] = False``, ``meta["failsafe"]`` = the kind), except Ctrl-C: after the
    landing :class:`FlightInterrupted` (a ``KeyboardInterrupt``) is raised with the log in its
    ``log`` attribute, so a campaign stops instead of flying its next trial. Ctrl-C during a
    landing (a second one after a Ctrl-C) stops the motors at once. Ctrl-C is taken by a SIGINT handler (when
    ``fly`` runs in the main thread) so that it never lands inside cflib's locks. A lost radio
    link cannot be landed from: FlightError, with the log in its ``log`` attribute. Any other
    error while airborne lands first, then propagates.

The log
    ``t`` is ``log_clock(t_end, log_rate_hz)`` from the ``start_trajectory`` command, ``t_end`` the
    plan's duration, or the time the fail-safe fired (no samples if it fired before the start).
    Logged samples carry the firmware's millisecond clock, mapped onto the host clock by the
    smallest (host receive - firmware) difference; they are resampled onto ``t`` (linear, slerp
    for the attitude). ``position`` and ``velocity`` are the state estimate (world frame),
    ``attitude`` its quaternion ``(x, y, z, w)``, ``angular_velocity`` the gyro [deg/s -> rad/s],
    ``target`` the plan's trajectory at ``t``. Events' ``t`` are on the same clock (negative
    before the start; if the trajectory never started, relative to when it was due).
    ``meta["commands"]`` lists every parameter set and command sent, in order, with times
    (``param_skipped`` for ``commander.enHighLevel`` on a firmware without it).

Dry run (``dry_run=True``)
    Never opens the radio: step 1, the pieces packed with :func:`~windplan.planning.pack_poly4d`
    against the nominal 4,096-byte memory, and, if ``dry_run_mocap``, step 3 (whose ground
    position then places the take-off, refused as in step 10 if outside the fence). Returns a log
    with **no samples** (nothing flew), ``meta["dry_run"] = True``, ``completed = False``,
    ``meta["commands"]``: the parameter sets and commands steps 5-12 would send, in order
    (``commander.enHighLevel`` marked ``only_if_in_toc``), ``meta["upload"]`` (pieces, bytes,
    memory, free bytes, the packed bytes' CRC-32), ``meta["timeline"]`` and ``takeoff_spot``.

cflib and motioncapture are imported only inside this module's functions; without them
FlightError says ``pip install -e ".[flight]"``.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
import zlib
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any
from urllib.parse import urlparse

import numpy as np

from windplan.flight.backend import log_clock, resample, resample_attitude
from windplan.flight.errors import FlightError
from windplan.flight.geofence import Geofence
from windplan.flight.log import FlightLog
from windplan.geometry.scene import Box
from windplan.planning import Plan
from windplan.planning.crazyflie import (
    MAX_PIECES,
    PIECE_BYTES,
    TRAJECTORY_MEMORY_BYTES,
    Poly4DPiece,
    pack_poly4d,
)
from windplan.planning.errors import PlanningError

log = logging.getLogger(__name__)

INSTALL_HINT = 'pip install -e ".[flight]"'
#: ``stabilizer.controller`` values of the Crazyflie firmware.
CONTROLLERS: dict[str, int] = {"pid": 1, "mellinger": 2, "indi": 3, "brescianini": 4, "lee": 5}
#: ``stabilizer.estimator`` values this backend can wait on (it reads the Kalman variances).
ESTIMATORS: dict[str, int] = {"kalman": 2}
#: Log rates [Hz] the firmware's 10 ms log period allows at >= 50 Hz.
LOG_RATES_HZ: tuple[float, float] = (50.0, 100.0)
EXT_QUAT_STD_DEV = 0.06  # [rad] locSrv.extQuatStdDev: the firmware default trusts mocap attitude too much
LAND_HEIGHT_M = 0.03  # [m] above the take-off spot: the controller must not push into the floor
SETTLE_S = 0.3  # [s] hover at the start before the trajectory
GOTO_MIN_S = 0.5  # [s]
LOW_BATTERY_HOLD_S = 0.5  # [s] vbat must stay low this long (motor start and gusts sag it briefly)
GROUND_CLEARANCE_M = 0.1  # [m] the fence's floor, until the trajectory starts, lies this far below the ground
EXTPOSE_MAX_HZ = 100.0
ESTIMATOR_PERIOD_MS = 100
ESTIMATOR_WINDOW = 10
ESTIMATOR_SPAN = 0.001
TICK_S = 0.01  # [s] fail-safe checks


class FlightInterrupted(KeyboardInterrupt):
    """Ctrl-C during a flight: raised after the Crazyflie has landed, with the flight in ``log``."""

    def __init__(self, log: FlightLog) -> None:
        super().__init__("flight interrupted by Ctrl-C; the Crazyflie landed")
        self.log = log


class _FailSafe(Exception):
    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(detail)
        self.kind, self.detail = kind, detail


class _LinkLost(Exception):
    pass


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


def _cflib() -> Any:
    """cflib's classes, imported here only."""
    try:
        import cflib.crtp
        from cflib.crazyflie import Crazyflie
        from cflib.crazyflie.log import LogConfig
        from cflib.crazyflie.mem import MemoryElement, Poly4D
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
        from cflib.crtp.radiodriver import RadioDriver
    except ImportError as exc:
        raise FlightError(f"the cflib backend needs cflib ({exc}); install the flight extra: {INSTALL_HINT}") from None

    class _Ns:
        pass

    ns = _Ns()
    ns.crtp, ns.Crazyflie, ns.LogConfig = cflib.crtp, Crazyflie, LogConfig
    ns.MemoryElement, ns.Poly4D, ns.SyncCrazyflie, ns.RadioDriver = MemoryElement, Poly4D, SyncCrazyflie, RadioDriver
    return ns


def _motioncapture() -> Any:
    try:
        import motioncapture
    except ImportError as exc:
        raise FlightError(f"the cflib backend needs motioncapture ({exc}); install the flight extra: "
                          f"{INSTALL_HINT}") from None
    return motioncapture


def check_radio(uri: str) -> list[str]:
    """Serial numbers of the Crazyradios cflib finds; FlightError if the one ``uri`` needs is not there.

    Only ``radio://`` URIs need one (``radio://<index or serial>/<channel>/<rate>/<address>``).
    """
    if not uri.startswith("radio://"):
        return []
    _cflib()
    from cflib.drivers import crazyradio

    try:
        serials = [str(s) for s in crazyradio.get_serials()]
    except Exception as exc:  # noqa: BLE001 (pyusb without a libusb backend, no USB access...)
        raise FlightError(f"cannot look for a Crazyradio ({type(exc).__name__}: {exc}); cflib scans USB with "
                          f"pyusb and libusb") from None
    dongle = urlparse(uri).netloc
    if not serials:
        raise FlightError(f"no Crazyradio found: cflib's USB scan (VID 0x1915, PID 0x7777) sees none, so {uri} "
                          f"cannot be reached; plug in a Crazyradio (on Linux also install Bitcraze's udev rules)")
    if dongle.isdigit() and len(dongle) < 10:
        if int(dongle) >= len(serials):
            raise FlightError(f"{uri} asks for Crazyradio #{dongle}, cflib finds {len(serials)}: {serials}")
    elif dongle.upper() not in [s.upper() for s in serials]:
        raise FlightError(f"{uri} asks for the Crazyradio with serial {dongle}; cflib finds {serials}")
    return serials


class _Mocap(threading.Thread):
    """Reads the motion capture; keeps the latest pose of one rigid body; forwards it as external pose."""

    def __init__(self, kind: str, config: dict[str, str], body: str) -> None:
        super().__init__(name="windplan-mocap", daemon=True)
        self.kind, self.config, self.body = kind, config, body
        self._mc_module = _motioncapture()
        self._lock = threading.Lock()
        self._seen = threading.Event()
        self._halt = threading.Event()
        self.error: str | None = None
        self.position: np.ndarray | None = None  # mocap frame [m]
        self.quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
        self.last_seen = -math.inf  # monotonic [s]
        self.frames = self.tracked = self.sent = 0
        self.first_frame = self.last_frame = math.nan
        self.bodies_seen: set[str] = set()
        self.sender: Any = None  # callable(pos, quat) or None
        self._last_sent = -math.inf

    def run(self) -> None:
        try:
            mc = self._mc_module.connect(self.kind, self.config)
        except Exception as exc:  # noqa: BLE001 (reported by wait_tracked, in the caller's thread)
            self.error = f"{type(exc).__name__}: {exc}"
            self._seen.set()
            return
        while not self._halt.is_set():
            try:
                mc.waitForNextFrame()
                bodies = mc.rigidBodies
            except Exception as exc:  # noqa: BLE001 (the flight loop reports it as lost tracking)
                self.error = f"{type(exc).__name__}: {exc}"
                return
            now = time.monotonic()
            self.frames += 1
            if self.frames == 1:
                self.first_frame = now
            self.last_frame = now
            self.bodies_seen.update(bodies)
            rb = bodies.get(self.body)
            if rb is None:
                continue
            pos = np.asarray(rb.position, dtype=np.float64).reshape(3)
            q = rb.rotation
            quat = (float(q.x), float(q.y), float(q.z), float(q.w))
            if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
                continue
            with self._lock:
                self.position, self.quat, self.last_seen = pos, quat, now
                self.tracked += 1
            self._seen.set()
            sender = self.sender
            if sender is not None and now - self._last_sent >= 0.8 / EXTPOSE_MAX_HZ:  # 0.8: frame-time jitter
                try:
                    sender(pos, quat)
                    self._last_sent = now
                    self.sent += 1
                except Exception as exc:  # noqa: BLE001 (the link closing under us; the flight loop sees it)
                    log.debug("extpose not sent: %s", exc)

    def wait_tracked(self, timeout: float) -> np.ndarray:
        """The first position of the body (mocap frame); FlightError on no frame or a failed connection."""
        where = f"the {self.kind!r} motion capture at {self.config.get('hostname', '?')!r}"
        if not self._seen.wait(timeout) or self.position is None:
            if self.error:
                raise FlightError(f"{where} failed: {self.error}")
            seen = sorted(self.bodies_seen)
            raise FlightError(f"no frame with rigid body {self.body!r} from {where} within {timeout} s "
                              f"({self.frames} frames, rigid bodies seen: {seen})")
        return self.pose()[0]  # type: ignore[return-value]

    def pose(self) -> tuple[np.ndarray | None, tuple[float, float, float, float], float]:
        with self._lock:
            pos = None if self.position is None else self.position.copy()
            return pos, self.quat, self.last_seen

    def stop(self) -> None:
        self.sender = None
        self._halt.set()
        self.join(timeout=1.0)  # waitForNextFrame cannot be interrupted; the thread is a daemon

    def rate_hz(self) -> float:
        span = self.last_frame - self.first_frame
        return float((self.frames - 1) / span) if self.frames > 1 and span > 0 else 0.0


@dataclass(frozen=True)
class _Preflight:
    pieces_world: list[Poly4DPiece]
    pieces_mocap: list[Poly4DPiece]
    nbytes: int
    duration: float  # [s] of the pieces
    fence: Geofence
    ground_fence: Geofence
    start_mocap: np.ndarray


class CflibBackend:
    """Flies plans on a Crazyflie with the firmware's high-level commander (see the module docstring).

    Parameters
    ----------
    uri
        cflib link URI, ``radio://<dongle>/<channel>/<rate>/<address>``.
    mocap_type, mocap_hostname, rigid_body, mocap_options
        ``motioncapture.connect(mocap_type, {"hostname": mocap_hostname, **mocap_options})``
        (``"vicon"``, ``"optitrack"``, ``"qualisys"``, ``"vrpn"``, ``"mock"``...), and the name of
        the Crazyflie's rigid body in it.
    frame_offset
        ``(3,)`` [m]: ``world = mocap + frame_offset``.
    controller, estimator
        ``stabilizer.controller`` by name (:data:`CONTROLLERS`, default Mellinger) and
        ``stabilizer.estimator`` (``"kalman"``).
    log_rate_hz
        50 or 100 [Hz] (the firmware logs in 10 ms steps).
    tracking_timeout_s
        [s] longest gap between motion-capture frames of the body before landing.
    low_battery_v
        [V] ``pm.vbat`` threshold, before take-off and (held 0.5 s) in flight.
    takeoff_height_m, takeoff_duration_s, land_duration_s
        [m] above the spot it sits on, [s], [s].
    goto_speed_mps
        [m/s] speed of the move from the take-off point to the plan's start.
    geofence_margin_m
        [m] see :meth:`Geofence.for_plan`.
    mocap_timeout_s, connect_timeout_s, estimator_timeout_s
        [s] to get the first motion-capture frame, the TOCs and parameters, a converged estimate.
    arm_wait_s
        [s] after the arming request (a Crazyflie 2.1 Brushless arms its ESCs).
    trajectory_id
        High-level commander trajectory id.
    dry_run, dry_run_mocap
        Check and list everything without opening the radio; also check the motion capture.
    """

    name = "cflib"

    def __init__(
        self,
        uri: str = "radio://0/80/2M/E7E7E7E7E7",
        *,
        mocap_type: str = "optitrack",
        mocap_hostname: str = "localhost",
        rigid_body: str = "cf",
        mocap_options: Mapping[str, Any] | None = None,
        frame_offset: Sequence[float] = (0.0, 0.0, 0.0),
        controller: str = "mellinger",
        estimator: str = "kalman",
        log_rate_hz: float = 100.0,
        tracking_timeout_s: float = 0.3,
        low_battery_v: float = 3.2,
        takeoff_height_m: float = 0.5,
        takeoff_duration_s: float = 2.0,
        land_duration_s: float = 2.0,
        goto_speed_mps: float = 0.3,
        geofence_margin_m: float = 0.3,
        mocap_timeout_s: float = 5.0,
        connect_timeout_s: float = 10.0,
        estimator_timeout_s: float = 10.0,
        arm_wait_s: float = 1.0,
        trajectory_id: int = 1,
        dry_run: bool = False,
        dry_run_mocap: bool = False,
    ) -> None:
        if not isinstance(uri, str) or "://" not in uri:
            raise FlightError(f"uri must be a cflib link URI such as radio://0/80/2M/E7E7E7E7E7, got {uri!r}")
        if controller not in CONTROLLERS:
            raise FlightError(f"unknown controller {controller!r}; choose one of {sorted(CONTROLLERS)}")
        if estimator not in ESTIMATORS:
            raise FlightError(f"unknown estimator {estimator!r}; this backend waits on the Kalman filter: "
                              f"{sorted(ESTIMATORS)}")
        if float(log_rate_hz) not in LOG_RATES_HZ:
            raise FlightError(f"log_rate_hz must be one of {LOG_RATES_HZ} (>= 50 Hz in the firmware's 10 ms "
                              f"steps), got {log_rate_hz!r}")
        offset = np.asarray(frame_offset, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise FlightError(f"frame_offset must be 3 finite numbers [m], got {frame_offset!r}")
        positive = {"tracking_timeout_s": tracking_timeout_s, "takeoff_height_m": takeoff_height_m,
                    "takeoff_duration_s": takeoff_duration_s, "land_duration_s": land_duration_s,
                    "goto_speed_mps": goto_speed_mps, "mocap_timeout_s": mocap_timeout_s,
                    "connect_timeout_s": connect_timeout_s, "estimator_timeout_s": estimator_timeout_s,
                    "low_battery_v": low_battery_v}
        for key, value in positive.items():
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise FlightError(f"{key} must be a finite number > 0, got {value!r}")
        if not (np.isfinite(arm_wait_s) and arm_wait_s >= 0):
            raise FlightError(f"arm_wait_s must be >= 0, got {arm_wait_s!r}")
        if not (isinstance(trajectory_id, int) and 0 <= trajectory_id <= 255):
            raise FlightError(f"trajectory_id must be an integer 0..255, got {trajectory_id!r}")
        if not (np.isfinite(geofence_margin_m) and geofence_margin_m >= 0):
            raise FlightError(f"geofence margin must be a finite number >= 0 m, got {geofence_margin_m!r}")
        self.uri = uri
        self.mocap_type, self.mocap_hostname, self.rigid_body = str(mocap_type), str(mocap_hostname), str(rigid_body)
        self.mocap_options = {str(k): str(v) for k, v in (mocap_options or {}).items()}
        self.frame_offset = offset
        self.controller, self.estimator = controller, estimator
        self.log_rate_hz = float(log_rate_hz)
        self.tracking_timeout_s = float(tracking_timeout_s)
        self.low_battery_v = float(low_battery_v)
        self.takeoff_height_m, self.takeoff_duration_s = float(takeoff_height_m), float(takeoff_duration_s)
        self.land_duration_s, self.goto_speed_mps = float(land_duration_s), float(goto_speed_mps)
        self.geofence_margin_m = float(geofence_margin_m)
        self.mocap_timeout_s, self.connect_timeout_s = float(mocap_timeout_s), float(connect_timeout_s)
        self.estimator_timeout_s, self.arm_wait_s = float(estimator_timeout_s), float(arm_wait_s)
        self.trajectory_id = int(trajectory_id)
        self.dry_run, self.dry_run_mocap = bool(dry_run), bool(dry_run_mocap)

    # --- checks without I/O ------------------------------------------------------------
    def preflight(self, plan: Plan) -> _Preflight:
        """Refuse a plan without pieces, leaving the fence, or overflowing the nominal memory (FlightError)."""
        pieces = list(plan.poly4d)
        if not pieces:
            raise FlightError("the plan has no Poly4D pieces for the Crazyflie; re-plan with poly4d_error_m set "
                              "(plan_flight fits them by default)")
        nbytes = len(pieces) * PIECE_BYTES
        if nbytes > TRAJECTORY_MEMORY_BYTES:
            raise FlightError(f"the plan's {len(pieces)} Poly4D pieces take {nbytes} bytes, "
                              f"{nbytes - TRAJECTORY_MEMORY_BYTES} bytes ({len(pieces) - MAX_PIECES} pieces) more "
                              f"than the Crazyflie's {TRAJECTORY_MEMORY_BYTES}-byte trajectory memory "
                              f"({MAX_PIECES} pieces); re-plan with a looser poly4d_error_m")
        fence = Geofence.for_plan(plan, self.geofence_margin_m)
        fence.check_plan(plan)  # the trajectory and the pieces, as every backend checks them
        duration = float(sum(np.float32(p.duration) for p in pieces))
        lo = np.array(fence.box.lo, dtype=float)
        lo[2] = min(lo[2], float(plan.origin[2]) - GROUND_CLEARANCE_M)
        ground_fence = Geofence(Box(tuple(lo.tolist()), tuple(fence.box.hi)))
        mocap = to_mocap_frame(pieces, self.frame_offset)
        start = np.array([mocap[0].x[0], mocap[0].y[0], mocap[0].z[0]], dtype=np.float64)
        return _Preflight(pieces, mocap, nbytes, duration, fence, ground_fence, start)

    # --- flying ------------------------------------------------------------------------
    def fly(self, plan: Plan, *, trial: int = 0, seed: int = 0) -> FlightLog:
        """Fly ``plan`` once (``seed`` is recorded; nothing here is random). See the module docstring."""
        pre = self.preflight(plan)
        if self.dry_run:
            return self._dry_run(plan, pre, trial, seed)
        cf_lib = _cflib()
        check_radio(self.uri)
        mocap = self._start_mocap()
        try:
            ground = mocap.wait_tracked(self.mocap_timeout_s)
            return _Flight(self, cf_lib, mocap, plan, pre, ground, trial, seed).run()
        finally:
            mocap.stop()

    def probe(self) -> dict[str, Any]:
        """Connect (no motors, no writes) and report protocol, trajectory memory, parameters and battery."""
        cf_lib = _cflib()
        check_radio(self.uri)
        link = _Link(self, cf_lib)
        try:
            link.connect()
            mem = link.trajectory_memory()
            names = ("stabilizer.controller", "stabilizer.estimator", "kalman.resetEstimation",
                     "locSrv.extQuatStdDev", "commander.enHighLevel")
            return {"uri": self.uri, "protocol_version": link.cf.platform.get_protocol_version(),
                    "trajectory_memory_bytes": int(mem.size), "trajectory_memory_pieces": int(mem.size) // PIECE_BYTES,
                    "params": {n: link.has_param(n) for n in names},
                    "values": {n: link.cf.param.get_value(n) for n in names if link.has_param(n)}}
        finally:
            link.close()

    def _start_mocap(self) -> _Mocap:
        config = {"hostname": self.mocap_hostname, **self.mocap_options}
        mocap = _Mocap(self.mocap_type, config, self.rigid_body)
        mocap.start()
        return mocap

    def _sequence(self, pre: _Preflight, ground: np.ndarray) -> dict[str, Any]:
        """Heights, go-to and timeline of the flight from the take-off spot ``ground`` (mocap frame)."""
        takeoff = np.array([ground[0], ground[1], ground[2] + self.takeoff_height_m])
        dist = float(np.linalg.norm(pre.start_mocap - takeoff))
        goto_s = max(dist / self.goto_speed_mps, GOTO_MIN_S)
        return {"ground": ground, "takeoff": takeoff, "land_z": float(ground[2] + LAND_HEIGHT_M), "goto_s": goto_s,
                "timeline": {"arm_wait_s": self.arm_wait_s, "takeoff_s": self.takeoff_duration_s, "goto_s": goto_s,
                             "settle_s": SETTLE_S, "trajectory_s": pre.duration, "land_s": self.land_duration_s}}

    def _params(self) -> list[tuple[str, float, bool]]:
        """(name, value, optional) in the order they are set."""
        return [("stabilizer.estimator", ESTIMATORS[self.estimator], False),
                ("stabilizer.controller", CONTROLLERS[self.controller], False),
                ("commander.enHighLevel", 1, True),
                ("locSrv.extQuatStdDev", EXT_QUAT_STD_DEV, False)]

    def _log_blocks(self) -> list[tuple[str, list[tuple[str, str]]]]:
        pos = [(f"stateEstimate.{v}", "float") for v in ("x", "y", "z", "vx", "vy", "vz")]
        att = ([(f"stateEstimate.{v}", "float") for v in ("qx", "qy", "qz", "qw")]
               + [(f"gyro.{v}", "FP16") for v in "xyz"] + [("pm.vbat", "FP16")])
        return [("windplan_position", pos), ("windplan_attitude", att)]

    def _meta(self, plan: Plan, pre: _Preflight, trial: int, seed: int) -> dict[str, Any]:
        return {"backend": self.name, "trial": int(trial), "seed": int(seed), "uri": self.uri,
                "log_rate_hz": self.log_rate_hz, "controller": self.controller, "estimator": self.estimator,
                "frame_offset": self.frame_offset.tolist(),
                "mocap": {"type": self.mocap_type, "hostname": self.mocap_hostname, "rigid_body": self.rigid_body},
                "geofence": {"lo": list(pre.fence.box.lo), "hi": list(pre.fence.box.hi),
                             "margin_m": self.geofence_margin_m},
                "plan_source": dict(plan.source), "completed": False, "interrupted": False, "failsafe": None}

    def _dry_run(self, plan: Plan, pre: _Preflight, trial: int, seed: int) -> FlightLog:
        try:
            blob = pack_poly4d(pre.pieces_mocap)
        except PlanningError as exc:
            raise FlightError(str(exc)) from None
        meta = self._meta(plan, pre, trial, seed)
        ground_source = "nominal: the plan's start above the floor"
        ground = np.array([pre.start_mocap[0], pre.start_mocap[1], plan.origin[2] - self.frame_offset[2]])
        if self.dry_run_mocap:
            mocap = self._start_mocap()
            try:
                ground = mocap.wait_tracked(self.mocap_timeout_s)
                meta["mocap"].update(frames=mocap.frames, rate_hz=mocap.rate_hz())
                ground_source = "motion capture"
            finally:
                mocap.stop()
        seq = self._sequence(pre, ground)
        problem = _ground_problem(self, pre, seq)
        if problem:
            raise FlightError(problem)
        commands: list[dict[str, Any]] = []
        for name, value, optional in self._params():
            commands.append({"op": "param", "name": name, "value": value,
                             **({"only_if_in_toc": True} if optional else {})})
        commands.append({"op": "extpose_stream", "rigid_body": self.rigid_body, "max_rate_hz": EXTPOSE_MAX_HZ})
        commands += [{"op": "param", "name": "kalman.resetEstimation", "value": 1},
                     {"op": "param", "name": "kalman.resetEstimation", "value": 0},
                     {"op": "wait_estimator", "variables": ["kalman.varPX", "kalman.varPY", "kalman.varPZ"],
                      "period_ms": ESTIMATOR_PERIOD_MS, "window": ESTIMATOR_WINDOW, "span": ESTIMATOR_SPAN}]
        commands += _upload_commands(self, pre)
        commands += [{"op": "log_start", "name": name, "period_ms": 1000.0 / self.log_rate_hz,
                      "variables": [f"{v}:{t}" for v, t in variables]} for name, variables in self._log_blocks()]
        commands += _flight_commands(self, pre, seq)
        meta.update(dry_run=True, commands=commands, ground_source=ground_source, takeoff_spot=seq["ground"].tolist(), timeline=seq["timeline"],
                    upload={"pieces": len(pre.pieces_mocap), "bytes": len(blob), "memory_bytes": TRAJECTORY_MEMORY_BYTES,
                            "free_bytes": TRAJECTORY_MEMORY_BYTES - len(blob), "crc32": zlib.crc32(blob)})
        empty3 = np.zeros((0, 3))
        return FlightLog(t=np.zeros(0), position=empty3, velocity=empty3, attitude=np.zeros((0, 4)),
                         angular_velocity=empty3, target=empty3, events=[], meta=meta)


def _upload_commands(b: CflibBackend, pre: _Preflight) -> list[dict[str, Any]]:
    return [{"op": "upload_trajectory", "address": 0, "pieces": len(pre.pieces_mocap), "bytes": pre.nbytes,
             "verify": "read back"},
            {"op": "define_trajectory", "id": b.trajectory_id, "offset": 0, "n_pieces": len(pre.pieces_mocap),
             "type": "poly4d"}]


def _flight_commands(b: CflibBackend, pre: _Preflight, seq: dict[str, Any]) -> list[dict[str, Any]]:
    start = pre.start_mocap
    return [{"op": "arm", "on": True},
            {"op": "takeoff", "height": float(seq["takeoff"][2]), "yaw": 0.0, "duration": b.takeoff_duration_s},
            {"op": "go_to", "x": float(start[0]), "y": float(start[1]), "z": float(start[2]), "yaw": 0.0,
             "duration": seq["goto_s"], "relative": False},
            {"op": "start_trajectory", "id": b.trajectory_id, "time_scale": 1.0, "relative": False,
             "reversed": False},
            {"op": "land", "height": seq["land_z"], "yaw": 0.0, "duration": b.land_duration_s},
            {"op": "stop"},
            {"op": "arm", "on": False}]


def _ground_problem(b: CflibBackend, pre: _Preflight, seq: dict[str, Any]) -> str | None:
    """Why the vehicle must not take off from where it sits, or None."""
    spot = seq["ground"] + b.frame_offset
    if pre.ground_fence.excess(spot[None])[0] > 0:
        return (f"the Crazyflie sits at {tuple(np.round(spot, 3))} (world), outside the geofence "
                f"lo={pre.ground_fence.box.lo} hi={pre.ground_fence.box.hi}; move it under the corridor")
    top = seq["takeoff"][2] + b.frame_offset[2]
    if top > pre.fence.box.hi[2]:
        return f"the take-off height {top:.2f} m (world) is above the geofence ceiling {pre.fence.box.hi[2]:.2f} m"
    return None


class _Link:
    """One cflib connection: parameters with acknowledgements, the trajectory memory, log blocks."""

    def __init__(self, backend: CflibBackend, cf_lib: Any) -> None:
        self.b, self.lib = backend, cf_lib
        self.cf = None
        self.scf = None
        self.lost: str | None = None
        self.commands: list[dict[str, Any]] = []

    def record(self, op: str, **kw: Any) -> None:
        self.commands.append({"op": op, "time": time.monotonic(), **kw})

    def connect(self) -> None:
        lib = self.lib
        if lib.RadioDriver not in lib.crtp.CLASSES:
            lib.crtp.init_drivers()
        self.cf = lib.Crazyflie(ro_cache=None, rw_cache=None)
        self.cf.connection_lost.add_callback(self._on_lost)
        self.scf = lib.SyncCrazyflie(self.b.uri, cf=self.cf)
        try:
            self.scf.open_link()
        except Exception as exc:  # noqa: BLE001 (SyncCrazyflie raises a bare Exception with cflib's reason)
            self.scf = None
            raise FlightError(f"could not connect to the Crazyflie at {self.b.uri}: {exc}") from None
        end = time.monotonic() + self.b.connect_timeout_s
        while not self.cf.param.is_updated:
            if time.monotonic() > end:
                raise FlightError(f"the Crazyflie at {self.b.uri} sent its TOCs but not all parameter values "
                                  f"within {self.b.connect_timeout_s} s")
            if self.lost:
                raise FlightError(f"lost the link to {self.b.uri} while connecting: {self.lost}")
            time.sleep(0.01)

    def _on_lost(self, uri: str, msg: str) -> None:
        self.lost = str(msg) or "link lost"

    def close(self) -> None:
        if self.scf is not None:
            try:
                self.scf.close_link()
            finally:
                self.scf = None

    def has_param(self, name: str) -> bool:
        return self.cf.param.toc.get_element_by_complete_name(name) is not None

    def set_param(self, name: str, value: float, optional: bool = False, timeout: float = 2.0) -> None:
        """Set and wait for the firmware's echo of the new value."""
        if not self.has_param(name):
            if optional:
                self.record("param_skipped", name=name, value=value, reason="not in the firmware's param TOC")
                return
            raise FlightError(f"the Crazyflie firmware has no parameter {name!r}; update the firmware")
        group, pname = name.split(".")
        got: dict[str, str] = {}
        done = threading.Event()

        def echo(complete: str, value_s: str) -> None:
            got["value"] = value_s
            done.set()

        self.cf.param.add_update_callback(group=group, name=pname, cb=echo)
        try:
            self.record("param", name=name, value=value)
            self.cf.param.set_value(name, value)
            if not done.wait(timeout):
                raise FlightError(f"no acknowledgement from the Crazyflie for {name} = {value} within {timeout} s")
        finally:
            self.cf.param.remove_update_callback(group=group, name=pname, cb=echo)
        if not math.isclose(float(got["value"]), float(value), rel_tol=1e-6, abs_tol=1e-6):
            raise FlightError(f"the Crazyflie set {name} to {got['value']}, not {value}")

    def trajectory_memory(self) -> Any:
        mems = self.cf.mem.get_mems(self.lib.MemoryElement.TYPE_TRAJ)
        if not mems:
            raise FlightError("the Crazyflie reports no trajectory memory (a firmware without the high-level "
                              "commander?)")
        return mems[0]

    def upload(self, pieces: list[Poly4DPiece], timeout: float) -> bytes:
        """Write the pieces at address 0 with cflib's TrajectoryMemory, read them back, compare."""
        mem = self.trajectory_memory()
        P = self.lib.Poly4D
        mem.trajectory = [P(float(p.duration), P.Poly([float(v) for v in p.x]), P.Poly([float(v) for v in p.y]),
                            P.Poly([float(v) for v in p.z]), P.Poly([float(v) for v in p.yaw])) for p in pieces]
        blob = b"".join(bytes(e.pack()) for e in mem.trajectory)
        result: dict[str, bool] = {}
        done = threading.Event()

        def ok(*_: Any) -> None:
            result["ok"] = True
            done.set()

        def failed(*_: Any) -> None:
            result["ok"] = False
            done.set()

        self.record("upload_trajectory", address=0, pieces=len(pieces), bytes=len(blob), crc32=zlib.crc32(blob))
        mem.write_data(ok, write_failed_cb=failed)
        if not done.wait(timeout) or not result.get("ok"):
            raise FlightError(f"uploading the trajectory ({len(blob)} bytes) to the Crazyflie "
                              f"{'failed' if done.is_set() else f'did not finish within {timeout:.0f} s'}")
        back = self._read(mem, 0, len(blob), timeout)
        if back != blob:
            first = next(i for i in range(len(blob)) if i >= len(back) or back[i] != blob[i])
            raise FlightError(f"the trajectory read back from the Crazyflie differs from the upload at byte {first}")
        return blob

    def _read(self, mem: Any, addr: int, length: int, timeout: float) -> bytes:
        got: dict[str, bytes] = {}
        done = threading.Event()

        def read_cb(m: Any, a: int, data: bytearray) -> None:
            if m.id == mem.id:
                got["data"] = bytes(data)
                done.set()

        def fail_cb(m: Any, a: int, data: bytearray) -> None:
            if m.id == mem.id:
                done.set()

        self.cf.mem.mem_read_cb.add_callback(read_cb)
        self.cf.mem.mem_read_failed_cb.add_callback(fail_cb)
        try:
            self.cf.mem.read(mem, addr, length)
            if not done.wait(timeout) or "data" not in got:
                raise FlightError("reading the trajectory back from the Crazyflie failed")
        finally:
            self.cf.mem.mem_read_cb.remove_callback(read_cb)
            self.cf.mem.mem_read_failed_cb.remove_callback(fail_cb)
        return got["data"]

    def log_block(self, name: str, variables: list[tuple[str, str]], period_ms: float, sink: Any) -> Any:
        lc = self.lib.LogConfig(name=name, period_in_ms=period_ms)
        for var, fetch in variables:
            if self.cf.log.toc.get_element_by_complete_name(var) is None:
                raise FlightError(f"the Crazyflie firmware cannot log {var!r}; update the firmware")
            lc.add_variable(var, fetch)
        try:
            self.cf.log.add_config(lc)
        except (KeyError, AttributeError) as exc:
            raise FlightError(f"the Crazyflie refused log block {name}: {exc}") from None
        lc.data_received_cb.add_callback(sink)
        self.record("log_start", name=name, period_ms=period_ms, variables=[f"{v}:{t}" for v, t in variables])
        lc.start()
        return lc

    def stop_block(self, lc: Any) -> None:
        if self.cf is not None and self.cf.link is not None:
            lc.stop()
            lc.delete()


class _Flight:
    """One real flight: connection, checks, the sequence, fail-safes, the log."""

    def __init__(self, b: CflibBackend, cf_lib: Any, mocap: _Mocap, plan: Plan, pre: _Preflight,
                 ground: np.ndarray, trial: int, seed: int) -> None:
        self.b, self.mocap, self.plan, self.pre = b, mocap, plan, pre
        self.link = _Link(b, cf_lib)
        self.seq = b._sequence(pre, ground)
        self.meta = b._meta(plan, pre, trial, seed)
        self.events: list[dict[str, Any]] = []
        self.samples: dict[str, list[tuple[float, int, tuple[float, ...]]]] = {}
        self._lock = threading.Lock()
        self.latest_est: np.ndarray | None = None
        self.vbat: float | None = None
        self._low_since: float | None = None
        self.t0: float | None = None  # host monotonic time of start_trajectory
        self.t0_due: float | None = None
        self.t_end: float | None = None  # host time the trajectory phase ended
        self.sigints = 0
        self.phase = "ground"

    # --- sinks and checks ----------------------------------------------------------------
    def _sink(self, name: str) -> Any:
        self.samples[name] = []
        rows = self.samples[name]

        def cb(timestamp: int, data: dict[str, float], logconf: Any) -> None:
            now = time.monotonic()
            values = tuple(float(v) for v in data.values())
            with self._lock:
                rows.append((now, int(timestamp), values))
                if name == "windplan_position":
                    self.latest_est = np.array(values[:3])
                else:
                    self.vbat = values[-1]

        return cb

    def _world(self, p: np.ndarray) -> np.ndarray:
        return np.asarray(p, float) + self.b.frame_offset

    def _where(self) -> list[float]:
        pos = self.mocap.pose()[0]
        if pos is not None:
            return self._world(pos).round(4).tolist()
        return [] if self.latest_est is None else self._world(self.latest_est).round(4).tolist()

    def _event(self, kind: str, detail: str) -> None:
        self.events.append({"time": time.monotonic(), "kind": kind, "detail": detail, "position": self._where()})

    def _check(self) -> None:
        """Raise _FailSafe (or _LinkLost) if a fail-safe fires now."""
        now = time.monotonic()
        if self.link.lost:
            raise _LinkLost(self.link.lost)
        if self.sigints:
            raise _FailSafe("interrupted", "Ctrl-C")
        pos, _, seen = self.mocap.pose()
        if now - seen > self.b.tracking_timeout_s:
            why = f"; motion capture: {self.mocap.error}" if self.mocap.error else ""
            raise _FailSafe("tracking_lost", f"no motion-capture frame of {self.b.rigid_body!r} for {now - seen:.2f} s "
                                             f"(timeout {self.b.tracking_timeout_s} s){why}")
        fence = self.pre.fence if self.phase == "trajectory" else self.pre.ground_fence
        for what, p in (("motion-capture position", pos), ("state estimate", self.latest_est)):
            if p is None:
                continue
            w = self._world(p)
            out = float(fence.excess(w[None])[0])
            if out > 0:
                raise _FailSafe("geofence", f"{what} {tuple(np.round(w, 3))} is {out:.3f} m outside the geofence "
                                            f"lo={fence.box.lo} hi={fence.box.hi}")
        v = self.vbat
        if v is not None and v < self.b.low_battery_v:
            self._low_since = now if self._low_since is None else self._low_since
            if now - self._low_since >= LOW_BATTERY_HOLD_S:
                raise _FailSafe("low_battery", f"battery {v:.2f} V below {self.b.low_battery_v} V for "
                                               f"{now - self._low_since:.1f} s")
        else:
            self._low_since = None

    def _wait(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            try:
                self._check()
                left = end - time.monotonic()
                if left <= 0:
                    return
                time.sleep(min(TICK_S, left))
            except KeyboardInterrupt:  # no SIGINT handler (not the main thread): still land
                self.sigints += 1

    def _on_sigint(self, signum: int, frame: Any) -> None:
        self.sigints += 1

    # --- the flight ----------------------------------------------------------------------
    def run(self) -> FlightLog:
        link, b, pre = self.link, self.b, self.pre
        blocks: list[Any] = []
        previous_handler: Any = None
        try:
            link.connect()
            mem = link.trajectory_memory()
            if pre.nbytes > mem.size:
                fits = int(mem.size) // PIECE_BYTES
                raise FlightError(f"the plan's {len(pre.pieces_mocap)} Poly4D pieces take {pre.nbytes} bytes, "
                                  f"{pre.nbytes - int(mem.size)} bytes ({len(pre.pieces_mocap) - fits} pieces) more "
                                  f"than the {mem.size}-byte trajectory memory this Crazyflie reports ({fits} "
                                  f"pieces); nothing was uploaded; re-plan with a looser poly4d_error_m")
            self.meta["firmware"] = {"protocol_version": link.cf.platform.get_protocol_version(),
                                     "trajectory_memory_bytes": int(mem.size)}
            for name, value, optional in b._params():
                link.set_param(name, value, optional)
            cf = link.cf
            self.mocap.sender = lambda p, q: cf.extpos.send_extpose(p[0], p[1], p[2], q[0], q[1], q[2], q[3])
            link.record("extpose_stream", rigid_body=b.rigid_body, max_rate_hz=EXTPOSE_MAX_HZ)
            self._reset_estimator()
            link.upload(pre.pieces_mocap, timeout=5.0 + 0.05 * pre.nbytes / 24)
            hl = cf.high_level_commander
            link.record("define_trajectory", id=b.trajectory_id, offset=0, n_pieces=len(pre.pieces_mocap),
                        type="poly4d")
            hl.define_trajectory(b.trajectory_id, 0, len(pre.pieces_mocap), hl.TRAJECTORY_TYPE_POLY4D)
            period = 1000.0 / b.log_rate_hz
            blocks = [link.log_block(name, variables, period, self._sink(name)) for name, variables in b._log_blocks()]
            self._ready_checks()
            if threading.current_thread() is threading.main_thread():
                previous_handler = signal.getsignal(signal.SIGINT) or signal.default_int_handler
                signal.signal(signal.SIGINT, self._on_sigint)
            self._airborne(hl)
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGINT, previous_handler)
            for lc in blocks:
                try:
                    link.stop_block(lc)
                except Exception as exc:  # noqa: BLE001 (closing anyway)
                    log.debug("log block %s not stopped: %s", lc.name, exc)
            self.mocap.sender = None
            link.close()
        flight = self._build_log()
        if self.meta["interrupted"]:
            raise FlightInterrupted(flight)
        if self.meta.get("link_lost"):
            err = FlightError(f"lost the radio link to {b.uri} in flight ({self.meta['link_lost']}); the Crazyflie "
                              f"could not be landed from here")
            err.log = flight  # type: ignore[attr-defined]
            raise err
        return flight

    def _reset_estimator(self) -> None:
        link = self.link
        link.set_param("kalman.resetEstimation", 1)
        time.sleep(0.1)
        link.set_param("kalman.resetEstimation", 0)
        rows: deque[tuple[float, float, float]] = deque(maxlen=ESTIMATOR_WINDOW)
        changed = threading.Event()
        lock = threading.Lock()

        def sink(timestamp: int, data: dict[str, float], logconf: Any) -> None:
            with lock:
                rows.append((data["kalman.varPX"], data["kalman.varPY"], data["kalman.varPZ"]))
            changed.set()

        lc = link.log_block("windplan_kalman", [(f"kalman.varP{a}", "float") for a in "XYZ"], ESTIMATOR_PERIOD_MS,
                            sink)
        link.record("wait_estimator", variables=["kalman.varPX", "kalman.varPY", "kalman.varPZ"],
                    period_ms=ESTIMATOR_PERIOD_MS, window=ESTIMATOR_WINDOW, span=ESTIMATOR_SPAN)
        end = time.monotonic() + self.b.estimator_timeout_s
        try:
            while True:
                with lock:
                    window = np.array(rows)
                if len(window) == ESTIMATOR_WINDOW and np.all(np.ptp(window, axis=0) < ESTIMATOR_SPAN):
                    self.meta["estimator_variance"] = window[-1].tolist()
                    return
                if time.monotonic() > end:
                    last = window[-1].tolist() if len(window) else None
                    raise FlightError(f"the Kalman estimate did not converge within {self.b.estimator_timeout_s} s "
                                      f"(last variances {last}); is the motion capture streaming "
                                      f"({self.mocap.sent} poses sent)?")
                if link.lost:
                    raise FlightError(f"lost the link to {self.b.uri}: {link.lost}")
                changed.wait(0.2)
                changed.clear()
        finally:
            link.stop_block(lc)

    def _ready_checks(self) -> None:
        end = time.monotonic() + 2.0
        while self.vbat is None or self.latest_est is None:
            if time.monotonic() > end:
                raise FlightError("no log data from the Crazyflie within 2 s of starting the log blocks")
            time.sleep(0.01)
        if self.vbat < self.b.low_battery_v:
            raise FlightError(f"the battery is at {self.vbat:.2f} V, below low_battery_v={self.b.low_battery_v} V; "
                              f"charge it before flying")
        here = self.mocap.pose()[0]
        if here is not None:  # where it sits now, not when the motion capture connected
            self.seq = self.b._sequence(self.pre, here)
        problem = _ground_problem(self.b, self.pre, self.seq)
        if problem:
            raise FlightError(problem)
        cf = self.link.cf
        if cf.platform.get_protocol_version() >= 12:
            bits = cf.supervisor.read_bitfield()
            bad = [s for s in cf.supervisor.decode_bitfield(bits) if s in ("Is tumbled", "Is locked", "Is crashed")]
            if bad:
                raise FlightError(f"the Crazyflie's supervisor reports {bad}; restart it before flying")

    def _airborne(self, hl: Any) -> None:
        b, seq, link = self.b, self.seq, self.link
        cf = link.cf
        self.phase = "takeoff"
        try:
            try:
                link.record("arm", on=True)
                cf.supervisor.send_arming_request(True)
                self._wait(b.arm_wait_s)
                link.record("takeoff", height=float(seq["takeoff"][2]), yaw=0.0, duration=b.takeoff_duration_s)
                hl.takeoff(float(seq["takeoff"][2]), b.takeoff_duration_s, yaw=0.0)
                self.t0_due = time.monotonic() + b.takeoff_duration_s + seq["goto_s"] + SETTLE_S
                self._wait(b.takeoff_duration_s)
                s = self.pre.start_mocap
                link.record("go_to", x=float(s[0]), y=float(s[1]), z=float(s[2]), yaw=0.0, duration=seq["goto_s"],
                            relative=False)
                hl.go_to(float(s[0]), float(s[1]), float(s[2]), 0.0, seq["goto_s"], relative=False)
                self._wait(seq["goto_s"] + SETTLE_S)
                link.record("start_trajectory", id=b.trajectory_id, time_scale=1.0, relative=False, reversed=False)
                hl.start_trajectory(b.trajectory_id, time_scale=1.0, relative_position=False)
                self.t0 = time.monotonic()
                self.phase = "trajectory"
                self._wait(self.pre.duration)
                self.t_end = time.monotonic()
                self.meta["completed"] = True
            except (_FailSafe, KeyboardInterrupt) as exc:  # KeyboardInterrupt: no SIGINT handler installed
                fs = exc if isinstance(exc, _FailSafe) else _FailSafe("interrupted", "Ctrl-C")
                self.t_end = time.monotonic()
                self._event(fs.kind, fs.detail)
                self.meta["failsafe"] = fs.kind
                self.meta["interrupted"] = fs.kind == "interrupted"
            self._land(hl)
        except _LinkLost as exc:
            self.t_end = self.t_end or time.monotonic()
            self._event("timeout", f"radio link lost: {exc}")
            self.meta["link_lost"] = str(exc)
        except BaseException:
            if not link.lost:  # our own error while airborne: land first, then let it propagate
                try:
                    self._land(hl)
                except BaseException as exc:  # noqa: BLE001 (the first error is the one to report)
                    log.error("emergency landing failed: %s", exc)
            raise

    def _land(self, hl: Any) -> None:
        b, link = self.b, self.link
        self.phase = "landing"
        sigints = self.sigints
        link.record("land", height=self.seq["land_z"], yaw=0.0, duration=b.land_duration_s)
        hl.land(self.seq["land_z"], b.land_duration_s, yaw=0.0)
        self._event("landing", f"landing to z={self.seq['land_z']:.2f} m (mocap frame) in {b.land_duration_s} s")
        end = time.monotonic() + b.land_duration_s
        detail = "landed; motors stopped"
        while time.monotonic() < end:
            try:
                time.sleep(TICK_S)
            except KeyboardInterrupt:
                self.sigints += 1
            if self.sigints > sigints:  # Ctrl-C while landing: motors off now
                detail = "Ctrl-C during the landing: motors stopped at once"
                self.meta["interrupted"] = True
                break
            if link.lost:
                raise _LinkLost(link.lost)
        link.record("stop")
        hl.stop()
        link.record("arm", on=False)
        link.cf.supervisor.send_arming_request(False)
        self._event("landed", detail)

    # --- the log -------------------------------------------------------------------------
    def _build_log(self) -> FlightLog:
        b = self.b
        t0 = self.t0 if self.t0 is not None else (self.t0_due if self.t0_due is not None else time.monotonic())
        for e in self.events:
            e["t"] = float(e.pop("time") - t0)
        for c in self.link.commands:
            c["t"] = round(float(c.pop("time") - t0), 4)
        with self._lock:
            raw = {k: list(v) for k, v in self.samples.items()}
        offset = _clock_offset(raw)
        t_end = 0.0 if self.t0 is None or self.t_end is None else min(self.t_end - self.t0, self.pre.duration)
        t = log_clock(t_end, b.log_rate_hz) if self.t0 is not None and t_end > 0 else np.zeros(0)
        series = {k: _series(rows, offset, t0) for k, rows in raw.items() if rows}
        series = {k: s for k, s in series.items() if len(s[0]) >= 2}
        if len(t) and len(series) == 2:
            lo = max(s[0][0] for s in series.values())
            hi = min(s[0][-1] for s in series.values())
            tol = 1.5 / b.log_rate_hz
            t = t[(t >= lo - tol) & (t <= hi + tol)]
        else:
            t = np.zeros(0)
        pos, vel, w, quat = (np.zeros((len(t), 3)), np.zeros((len(t), 3)), np.zeros((len(t), 3)),
                             np.zeros((len(t), 4)))
        if len(t):
            ts, v = series["windplan_position"]
            pos = resample(t, ts, v[:, :3]) + b.frame_offset
            vel = resample(t, ts, v[:, 3:6])
            ts, v = series["windplan_attitude"]
            q = v[:, :4] / np.linalg.norm(v[:, :4], axis=1, keepdims=True)
            quat = resample_attitude(t, ts, q)
            w = np.radians(resample(t, ts, v[:, 4:7]))
        target = self.plan.reference.position(t) if len(t) else np.zeros((0, 3))
        counts = {k: len(v) for k, v in raw.items()}
        rates = {k: float((len(s[0]) - 1) / (s[0][-1] - s[0][0])) if len(s[0]) > 1 and s[0][-1] > s[0][0] else 0.0
                 for k, s in series.items()}
        self.meta.update(dry_run=False, commands=self.link.commands, events_clock="s since start_trajectory",
                         takeoff_spot=self.seq["ground"].tolist(), timeline=self.seq["timeline"],
                         trajectory_started=self.t0 is not None,
                         samples={"raw": counts, "measured_rate_hz": rates},
                         mocap={**self.meta["mocap"], "frames": self.mocap.frames, "tracked": self.mocap.tracked,
                                "rate_hz": self.mocap.rate_hz(), "extpose_sent": self.mocap.sent},
                         upload={"pieces": len(self.pre.pieces_mocap), "bytes": self.pre.nbytes})
        if not self.meta["completed"] and self.meta["failsafe"] is None and not self.meta.get("link_lost"):
            self.meta["failsafe"] = "error"
        return FlightLog(t=t, position=pos, velocity=vel, attitude=quat, angular_velocity=w, target=target,
                         events=self.events, meta=self.meta)


def _clock_offset(raw: dict[str, list[tuple[float, int, tuple[float, ...]]]]) -> float:
    """Host monotonic minus firmware seconds, the smallest seen (the least-delayed packet)."""
    best = math.inf
    for rows in raw.values():
        if rows:
            host = np.array([r[0] for r in rows])
            fw = _unwrap_ms(np.array([r[1] for r in rows])) / 1000.0
            best = min(best, float(np.min(host - fw)))
    return 0.0 if not math.isfinite(best) else best


def _unwrap_ms(ts: np.ndarray) -> np.ndarray:
    """The firmware's 24-bit millisecond timestamps made monotonic."""
    ts = ts.astype(np.int64)
    steps = np.diff(ts)
    wraps = np.concatenate([[0], np.cumsum(steps < -(1 << 23))])
    return ts + wraps * (1 << 24)


def _series(rows: list[tuple[float, int, tuple[float, ...]]], offset: float, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] on the trajectory clock and values, strictly increasing."""
    ts = _unwrap_ms(np.array([r[1] for r in rows])) / 1000.0 + offset - t0
    values = np.array([r[2] for r in rows], dtype=np.float64)
    order = np.argsort(ts, kind="stable")
    ts, values = ts[order], values[order]
    keep = np.concatenate([[True], np.diff(ts) > 0])
    return ts[keep], values[keep]

