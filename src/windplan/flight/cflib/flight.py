"""One real flight on a Crazyflie: connection, checks, the sequence, the fail-safes, the log.

See :mod:`windplan.flight.cflib` for the sequence and the fail-safes as flown.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from windplan.errors import plain, plural
from windplan.flight.backend import log_clock, resample, resample_attitude
from windplan.flight.cflib.clock import Row, clock_offset, sample_series
from windplan.flight.cflib.link import Link
from windplan.flight.cflib.mocap import EXTPOSE_MAX_HZ, MocapThread
from windplan.flight.cflib.options import CflibOptions
from windplan.flight.cflib.sequence import (
    ESTIMATOR_PERIOD_MS,
    ESTIMATOR_SPAN,
    ESTIMATOR_WINDOW,
    SETTLE_S,
    Preflight,
    flight_meta,
    flight_sequence,
    ground_problem,
    log_blocks,
    parameters,
)
from windplan.flight.errors import FlightError
from windplan.flight.log import FlightLog
from windplan.planning import Plan
from windplan.planning.crazyflie import PIECE_BYTES

log = logging.getLogger(__name__)

LOW_BATTERY_HOLD_S = 0.5  # [s] vbat must stay low this long (motor start and gusts sag it briefly)
TICK_S = 0.01  # [s] fail-safe checks


class FlightInterrupted(KeyboardInterrupt):
    """Ctrl-C during a flight: raised after the Crazyflie has landed, with the flight in ``log``."""

    def __init__(self, log: FlightLog) -> None:
        super().__init__("flight interrupted by Ctrl-C; the Crazyflie landed")
        self.log = log


class FailSafe(Exception):
    """A fail-safe fired: land now."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(detail)
        self.kind, self.detail = kind, detail


class LinkLost(Exception):
    """The radio link is gone: nothing can be sent any more."""


class Flight:
    """One real flight: connection, checks, the sequence, fail-safes, the log."""

    def __init__(self, options: CflibOptions, cf_lib: Any, mocap: MocapThread, plan: Plan, pre: Preflight,
                 ground: np.ndarray, trial: int, seed: int) -> None:
        self.o, self.mocap, self.plan, self.pre = options, mocap, plan, pre
        self.offset = np.asarray(options.frame_offset, dtype=float)
        self.link = Link(options, cf_lib)
        self.seq = flight_sequence(options, pre, ground)
        self.meta = flight_meta(options, plan, pre, trial, seed)
        self.events: list[dict[str, Any]] = []
        self.samples: dict[str, list[Row]] = {}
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
        return np.asarray(p, float) + self.offset

    def _where(self) -> list[float]:
        pos = self.mocap.pose()[0]
        if pos is not None:
            return self._world(pos).round(4).tolist()
        return [] if self.latest_est is None else self._world(self.latest_est).round(4).tolist()

    def _event(self, kind: str, detail: str) -> None:
        self.events.append({"time": time.monotonic(), "kind": kind, "detail": detail, "position": self._where()})

    def _check(self) -> None:
        """Raise FailSafe (or LinkLost) if a fail-safe fires now."""
        now = time.monotonic()
        if self.link.lost:
            raise LinkLost(self.link.lost)
        if self.sigints:
            raise FailSafe("interrupted", "Ctrl-C")
        pos, _, seen = self.mocap.pose()
        if now - seen > self.o.tracking_timeout_s:
            why = f"; motion capture: {self.mocap.error}" if self.mocap.error else ""
            raise FailSafe("tracking_lost", f"no motion-capture frame of {self.o.rigid_body!r} for {now - seen:.2f} s "
                                             f"(timeout {self.o.tracking_timeout_s} s){why}")
        fence = self.pre.fence if self.phase == "trajectory" else self.pre.ground_fence
        for what, p in (("motion-capture position", pos), ("state estimate", self.latest_est)):
            if p is None:
                continue
            w = self._world(p)
            out = float(fence.excess(w[None])[0])
            if out > 0:
                raise FailSafe("geofence", f"{what} {plain(np.round(w, 3))} is {out:.3f} m outside the geofence "
                                            f"{fence.box}")
        v = self.vbat
        if v is not None and v < self.o.low_battery_v:
            self._low_since = now if self._low_since is None else self._low_since
            if now - self._low_since >= LOW_BATTERY_HOLD_S:
                raise FailSafe("low_battery", f"battery {v:.2f} V below {self.o.low_battery_v} V for "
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
        link, o, pre = self.link, self.o, self.pre
        blocks: list[Any] = []
        previous_handler: Any = None
        try:
            link.connect()
            mem = link.trajectory_memory()
            if pre.nbytes > mem.size:
                fits = int(mem.size) // PIECE_BYTES
                raise FlightError(f"the plan's {plural(len(pre.pieces_mocap), 'Poly4D piece')} take {pre.nbytes} "
                                  f"bytes, {pre.nbytes - int(mem.size)} bytes "
                                  f"({plural(len(pre.pieces_mocap) - fits, 'piece')}) more than the {mem.size}-byte "
                                  f"trajectory memory this Crazyflie reports ({plural(fits, 'piece')}); nothing was "
                                  f"uploaded; re-plan with a looser poly4d_error_m")
            self.meta["firmware"] = {"protocol_version": link.cf.platform.get_protocol_version(),
                                     "trajectory_memory_bytes": int(mem.size)}
            for name, value, optional in parameters(o):
                link.set_param(name, value, optional)
            cf = link.cf
            self.mocap.sender = lambda p, q: cf.extpos.send_extpose(p[0], p[1], p[2], q[0], q[1], q[2], q[3])
            link.record("extpose_stream", rigid_body=o.rigid_body, max_rate_hz=EXTPOSE_MAX_HZ)
            self._reset_estimator()
            link.upload(pre.pieces_mocap, timeout=5.0 + 0.05 * pre.nbytes / 24)
            hl = cf.high_level_commander
            link.record("define_trajectory", id=o.trajectory_id, offset=0, n_pieces=len(pre.pieces_mocap),
                        type="poly4d")
            hl.define_trajectory(o.trajectory_id, 0, len(pre.pieces_mocap), hl.TRAJECTORY_TYPE_POLY4D)
            period = 1000.0 / o.log_rate_hz
            blocks = [link.log_block(name, variables, period, self._sink(name)) for name, variables in log_blocks()]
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
            err = FlightError(f"lost the radio link to {o.uri} in flight ({self.meta['link_lost']}); the Crazyflie "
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
        end = time.monotonic() + self.o.estimator_timeout_s
        try:
            while True:
                with lock:
                    window = np.array(rows)
                if len(window) == ESTIMATOR_WINDOW and np.all(np.ptp(window, axis=0) < ESTIMATOR_SPAN):
                    self.meta["estimator_variance"] = window[-1].tolist()
                    return
                if time.monotonic() > end:
                    last = window[-1].tolist() if len(window) else None
                    raise FlightError(f"the Kalman estimate did not converge within {self.o.estimator_timeout_s} s "
                                      f"(last variances {last}); is the motion capture streaming "
                                      f"({self.mocap.sent} poses sent)?")
                if link.lost:
                    raise FlightError(f"lost the link to {self.o.uri}: {link.lost}")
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
        if self.vbat < self.o.low_battery_v:
            raise FlightError(f"the battery is at {self.vbat:.2f} V, below low_battery_v={self.o.low_battery_v} V; "
                              f"charge it before flying")
        here = self.mocap.pose()[0]
        if here is not None:  # where it sits now, not when the motion capture connected
            self.seq = flight_sequence(self.o, self.pre, here)
        problem = ground_problem(self.o, self.pre, self.seq)
        if problem:
            raise FlightError(problem)
        cf = self.link.cf
        if cf.platform.get_protocol_version() >= 12:
            bits = cf.supervisor.read_bitfield()
            bad = [s for s in cf.supervisor.decode_bitfield(bits) if s in ("Is tumbled", "Is locked", "Is crashed")]
            if bad:
                raise FlightError(f"the Crazyflie's supervisor reports {bad}; restart it before flying")

    def _airborne(self, hl: Any) -> None:
        o, seq, link = self.o, self.seq, self.link
        cf = link.cf
        self.phase = "takeoff"
        try:
            try:
                link.record("arm", on=True)
                cf.supervisor.send_arming_request(True)
                self._wait(o.arm_wait_s)
                link.record("takeoff", height=float(seq["takeoff"][2]), yaw=0.0, duration=o.takeoff_duration_s)
                hl.takeoff(float(seq["takeoff"][2]), o.takeoff_duration_s, yaw=0.0)
                self.t0_due = time.monotonic() + o.takeoff_duration_s + seq["goto_s"] + SETTLE_S
                self._wait(o.takeoff_duration_s)
                s = self.pre.start_mocap
                link.record("go_to", x=float(s[0]), y=float(s[1]), z=float(s[2]), yaw=0.0, duration=seq["goto_s"],
                            relative=False)
                hl.go_to(float(s[0]), float(s[1]), float(s[2]), 0.0, seq["goto_s"], relative=False)
                self._wait(seq["goto_s"] + SETTLE_S)
                link.record("start_trajectory", id=o.trajectory_id, time_scale=1.0, relative=False, reversed=False)
                hl.start_trajectory(o.trajectory_id, time_scale=1.0, relative_position=False)
                self.t0 = time.monotonic()
                self.phase = "trajectory"
                self._wait(self.pre.duration)
                self.t_end = time.monotonic()
                self.meta["completed"] = True
            except (FailSafe, KeyboardInterrupt) as exc:  # KeyboardInterrupt: no SIGINT handler installed
                fs = exc if isinstance(exc, FailSafe) else FailSafe("interrupted", "Ctrl-C")
                self.t_end = time.monotonic()
                self._event(fs.kind, fs.detail)
                self.meta["failsafe"] = fs.kind
                self.meta["interrupted"] = fs.kind == "interrupted"
            self._land(hl)
        except LinkLost as exc:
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
        o, link = self.o, self.link
        self.phase = "landing"
        sigints = self.sigints
        link.record("land", height=self.seq["land_z"], yaw=0.0, duration=o.land_duration_s)
        hl.land(self.seq["land_z"], o.land_duration_s, yaw=0.0)
        self._event("landing", f"landing to z={self.seq['land_z']:.2f} m (mocap frame) in {o.land_duration_s} s")
        end = time.monotonic() + o.land_duration_s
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
                raise LinkLost(link.lost)
        link.record("stop")
        hl.stop()
        link.record("arm", on=False)
        link.cf.supervisor.send_arming_request(False)
        self._event("landed", detail)

    # --- the log -------------------------------------------------------------------------
    def _build_log(self) -> FlightLog:
        o = self.o
        t0 = self.t0 if self.t0 is not None else (self.t0_due if self.t0_due is not None else time.monotonic())
        for e in self.events:
            e["t"] = float(e.pop("time") - t0)
        for c in self.link.commands:
            c["t"] = round(float(c.pop("time") - t0), 4)
        with self._lock:
            raw = {k: list(v) for k, v in self.samples.items()}
        offset = clock_offset(raw)
        t_end = 0.0 if self.t0 is None or self.t_end is None else min(self.t_end - self.t0, self.pre.duration)
        t = log_clock(t_end, o.log_rate_hz) if self.t0 is not None and t_end > 0 else np.zeros(0)
        series = {k: sample_series(rows, offset, t0) for k, rows in raw.items() if rows}
        series = {k: s for k, s in series.items() if len(s[0]) >= 2}
        if len(t) and len(series) == 2:
            lo = max(s[0][0] for s in series.values())
            hi = min(s[0][-1] for s in series.values())
            tol = 1.5 / o.log_rate_hz
            t = t[(t >= lo - tol) & (t <= hi + tol)]
        else:
            t = np.zeros(0)
        pos, vel, w, quat = (np.zeros((len(t), 3)), np.zeros((len(t), 3)), np.zeros((len(t), 3)),
                             np.zeros((len(t), 4)))
        if len(t):
            ts, v = series["windplan_position"]
            pos = resample(t, ts, v[:, :3]) + self.offset
            vel = resample(t, ts, v[:, 3:6])
            ts, v = series["windplan_attitude"]
            q = v[:, :4] / np.linalg.norm(v[:, :4], axis=1, keepdims=True)
            quat = resample_attitude(t, ts, q)
            w = np.radians(resample(t, ts, v[:, 4:7]))
        target = self.plan.target.position(t) if len(t) else np.zeros((0, 3))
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
