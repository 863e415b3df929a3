"""A Crazyflie test double at the radio link: a cflib CRTP link driver that answers like the firmware.

cflib's own classes (Crazyflie, SyncCrazyflie, Param, Log, Memory, HighLevelCommander, Extpos,
Supervisor...) run unchanged on top of :class:`FakeLinkDriver`, which is registered in
``cflib.crtp.CLASSES`` (the list ``cflib.crtp.init_drivers`` fills) for ``fake://<name>`` URIs.
Behind it, :class:`FakeCrazyflie` emulates the firmware for what the windplan backend uses:

* link service (source / echo), platform protocol version;
* parameter TOC and log TOC, protocol v2 (16-bit ids, CRC-32 of the TOC, no cache), parameter
  reads and writes acknowledged by echoing the value;
* log blocks: create / append (v2) / start / stop / delete / reset, and periodic data at the
  block period, each packet stamped with a 24-bit millisecond clock (which can start near its wrap);
* memory subsystem: count, details, one trajectory memory of a configurable size, reads and writes
  (a write past the end fails with EIO as the firmware's does);
* high-level commander: takeoff, land, go_to, stop, define / start trajectory, integrated in time
  (7th-order moves; the uploaded Poly4D pieces evaluated from the memory bytes), so the logged
  state follows what was uploaded; commands a firmware would not execute (not flying, undefined
  trajectory, not armed when arming is required) are listed in ``rejected``;
* extpose packets (Kalman variances fall while poses arrive, are reset by ``kalman.resetEstimation``);
* supervisor bitfield and arming.

``lose_link_after`` [s after start_trajectory] drops the link the way the radio driver reports it.

Not emulated: radio acks, packet loss and resends, the console, the TOC cache, compressed
trajectories, relative/reversed trajectories, yaw, real dynamics (the vehicle is the setpoint,
perfectly tracked; its attitude is the differentially flat one), the commander watchdog.

:class:`FollowingMocap` is a motion capture (the ``motioncapture`` interface) paced by
``motioncapture``'s own ``"mock"`` backend that reports the double's true position, optionally
losing the body or moving it some time after the trajectory starts.
"""

from __future__ import annotations

import errno
import math
import queue
import struct
import threading
import time
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, ClassVar

import cflib.crtp
import numpy as np
from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket, CRTPPort
from cflib.crtp.exceptions import WrongUriType

from windplan.flight.backend import flat_attitude

LOG_TYPES = {"uint8_t": 1, "uint16_t": 2, "uint32_t": 3, "int8_t": 4, "int16_t": 5, "int32_t": 6, "float": 7,
             "FP16": 8}
LOG_PACK = {1: "<B", 2: "<H", 3: "<I", 4: "<b", 5: "<h", 6: "<i", 7: "<f", 8: "<e"}
PARAM_TYPES = {"int8_t": 0x00, "int16_t": 0x01, "int32_t": 0x02, "float": 0x06, "uint8_t": 0x08, "uint16_t": 0x09,
               "uint32_t": 0x0A}
PARAM_PACK = {0x00: "<b", 0x01: "<h", 0x02: "<i", 0x06: "<f", 0x08: "<B", 0x09: "<H", 0x0A: "<I"}
PARAM_RO = 0x40
MEM_TYPE_TRAJ = 0x12
TICK_S = 0.01


def _smooth(p0: np.ndarray, p1: np.ndarray, duration: float) -> np.ndarray:
    """(3, 8) ascending coefficients in local time of a rest-to-rest 7th-order move."""
    c = np.zeros((3, 8))
    c[:, 0] = p0
    d = np.asarray(p1, float) - np.asarray(p0, float)
    for k, a in ((4, 35.0), (5, -84.0), (6, 70.0), (7, -20.0)):
        c[:, k] = d * a / duration**k
    return c


@dataclass
class _Segment:
    kind: str
    t0: float
    pieces: list[tuple[float, np.ndarray]]  # (duration, (3, 8) coefficients)

    @property
    def duration(self) -> float:
        return sum(d for d, _ in self.pieces)

    def eval(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = min(max(t - self.t0, 0.0), self.duration)
        for i, (d, c) in enumerate(self.pieces):
            if tau <= d or i == len(self.pieces) - 1:
                tau = min(tau, d)
                k = np.arange(8)
                p = c @ tau ** k
                v = c[:, 1:] @ (k[1:] * tau ** (k[1:] - 1))
                a = c[:, 2:] @ (k[2:] * (k[2:] - 1) * tau ** (k[2:] - 2))
                return p, v, a
            tau -= d
        raise AssertionError("unreachable")


@dataclass
class FakeCrazyflie:
    """The firmware side of the double; every field below ``connections`` is a record for the tests.

    Positions are in the Crazyflie's (mocap) frame [m]; ``vbat`` maps the time since
    ``start_trajectory`` (None before) to volts.
    """

    trajectory_memory_bytes: int = 4096
    protocol_version: int = 12
    initial_position: tuple[float, float, float] = (1.0, 1.0, 0.02)
    vbat: Callable[[float | None], float] = lambda t: 3.95
    legacy_high_level_param: bool = True
    requires_arming: bool = True
    clock_start_ms: int = 0
    lose_link_after: float | None = None
    connections: int = 0
    param_writes: list[tuple[float, str, float]] = field(default_factory=list)
    hl: list[tuple[float, str, dict[str, Any]]] = field(default_factory=list)
    rejected: list[tuple[str, str]] = field(default_factory=list)
    extpose: list[tuple[float, tuple[float, ...], tuple[float, ...]]] = field(default_factory=list)
    mem_writes: list[tuple[int, bytes]] = field(default_factory=list)
    log_sent: dict[str, int] = field(default_factory=dict)
    gyro_sent: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)
    unhandled: list[tuple[int, int, bytes]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._lock = threading.RLock()
        self._boot = time.monotonic() - self.clock_start_ms / 1000.0
        params = [("stabilizer", "controller", "uint8_t", 0, False), ("stabilizer", "estimator", "uint8_t", 1, False),
                  ("stabilizer", "stop", "uint8_t", 0, False), ("kalman", "resetEstimation", "uint8_t", 0, False),
                  ("locSrv", "extPosStdDev", "float", 0.01, False), ("locSrv", "extQuatStdDev", "float", 0.01, False),
                  ("hlCommander", "vtoff", "float", 0.5, False), ("hlCommander", "vland", "float", 0.2, False),
                  ("firmware", "revision0", "uint32_t", 0xC0FFEE, True)]
        if self.legacy_high_level_param:
            params.insert(2, ("commander", "enHighLevel", "uint8_t", 0, False))
        self.params = [(g, n, PARAM_TYPES[t], ro) for g, n, t, _, ro in params]
        self.param_values = {f"{g}.{n}": v for g, n, _, v, _ in params}
        state = ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "roll", "pitch", "yaw", "qx", "qy", "qz", "qw"]
        logs = ([("stateEstimate", v, "float") for v in state] + [("gyro", v, "float") for v in "xyz"]
                + [("acc", v, "float") for v in "xyz"] + [("pm", "vbat", "float"), ("pm", "state", "int8_t")]
                + [("kalman", f"varP{a}", "float") for a in "XYZ"]
                + [("stabilizer", v, "float") for v in ("roll", "pitch", "yaw", "thrust")])
        self.logs = [(g, n, LOG_TYPES[t]) for g, n, t in logs]
        self.memory = bytearray(self.trajectory_memory_bytes)
        self.trajectories: dict[int, tuple[int, int, int]] = {}
        self.blocks: dict[int, dict[str, Any]] = {}
        self.armed = False
        self.flying = False
        self.segment: _Segment | None = None
        self.hold = np.asarray(self.initial_position, float)
        self.traj_started: float | None = None
        self.variance = 1.0
        self.last_extpose = -math.inf
        self._att_prev: tuple[float, Any] | None = None
        self._outbox: queue.Queue[CRTPPacket] | None = None

    # --- clock and state ------------------------------------------------------------------
    def timestamp_ms(self, now: float) -> int:
        return int((now - self._boot) * 1000.0) & 0xFFFFFF

    def trajectory_time(self) -> float | None:
        """Seconds since the (last) start_trajectory, None before."""
        return None if self.traj_started is None else time.monotonic() - self.traj_started

    def setpoint(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self._lock:
            if self.segment is None:
                return self.hold.copy(), np.zeros(3), np.zeros(3)
            return self.segment.eval(now)

    def true_position(self) -> np.ndarray:
        """Where the vehicle is (mocap frame): the setpoint in the air, the spot it sits on on the ground."""
        return self.setpoint(time.monotonic())[0]

    def _update(self, now: float) -> None:
        seg = self.segment
        if seg is not None and seg.kind == "land" and now >= seg.t0 + seg.duration:
            self.hold = seg.eval(now)[0]
            self.segment, self.flying = None, False  # the push-based commander stops the motors after landing

    def estimate(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, v, a = self.setpoint(now)
        if not self.flying and self.extpose and now - self.last_extpose < 0.5:
            p = np.asarray(self.extpose[-1][1], float)
        return p, v, a

    # --- packets --------------------------------------------------------------------------
    @staticmethod
    def _pk(port: int, channel: int, data: bytes) -> CRTPPacket:
        pk = CRTPPacket()
        pk.set_header(port, channel)
        pk.data = bytes(data)
        return pk

    def handle(self, pk: CRTPPacket) -> list[CRTPPacket]:
        with self._lock:
            now = time.monotonic()
            self._update(now)
            port, ch, data = pk.port, pk.channel, bytes(pk.data)
            handler = {CRTPPort.LINKCTRL: self._linkctrl, CRTPPort.PLATFORM: self._platform,
                       CRTPPort.PARAM: self._param, CRTPPort.LOGGING: self._log, CRTPPort.MEM: self._mem,
                       CRTPPort.SETPOINT_HL: self._hl, CRTPPort.LOCALIZATION: self._loc,
                       CRTPPort.SUPERVISOR: self._supervisor, CRTPPort.COMMANDER: self._commander}.get(port)
            if handler is None:
                self.unhandled.append((port, ch, data))
                return []
            return handler(now, ch, data)

    def _linkctrl(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        if ch == 0:
            return [self._pk(CRTPPort.LINKCTRL, 0, data)]  # echo (cflib's latency pings)
        if ch == 1:
            return [self._pk(CRTPPort.LINKCTRL, 1, b"Bitcraze Crazyflie")]
        return []

    def _platform(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        if ch == 1 and data[:1] == b"\x00":
            return [self._pk(CRTPPort.PLATFORM, 1, bytes([0, self.protocol_version]))]
        if ch == 0 and data[:1] == b"\x01":  # legacy arming request
            self.armed = bool(data[1])
        return []

    def _toc_entry(self, group: str, name: str) -> bytes:
        return group.encode() + b"\x00" + name.encode() + b"\x00"

    def _toc(self, port: int, entries: list[tuple[str, str, int]], data: bytes) -> list[CRTPPacket]:
        crc = zlib.crc32(b"".join(bytes([t]) + self._toc_entry(g, n) for g, n, t in entries))
        if data[0] == 3:  # CMD_TOC_INFO_V2
            return [self._pk(port, 0, struct.pack("<BHI", 3, len(entries), crc))]
        if data[0] == 2:  # CMD_TOC_ITEM_V2
            i = struct.unpack("<H", data[1:3])[0]
            if i < len(entries):
                g, n, t = entries[i]
                return [self._pk(port, 0, struct.pack("<BHB", 2, i, t) + self._toc_entry(g, n))]
        return []

    def _param(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        entries = [(g, n, t | (PARAM_RO if ro else 0)) for g, n, t, ro in self.params]
        if ch == 0:
            return self._toc(CRTPPort.PARAM, entries, data)
        i = struct.unpack("<H", data[:2])[0]
        if i >= len(self.params):
            return []
        g, n, t, ro = self.params[i]
        fmt = PARAM_PACK[t]
        if ch == 1:  # read: id, status, value
            return [self._pk(CRTPPort.PARAM, 1, data[:2] + b"\x00" + struct.pack(fmt, self.param_values[f"{g}.{n}"]))]
        if ch == 2 and not ro:  # write: the firmware echoes id and value
            value = struct.unpack(fmt, data[2:2 + struct.calcsize(fmt)])[0]
            self.param_values[f"{g}.{n}"] = value
            self.param_writes.append((now, f"{g}.{n}", value))
            if (g, n) == ("kalman", "resetEstimation") and value:
                self.variance = 1.0
            return [self._pk(CRTPPort.PARAM, 2, data[:2] + struct.pack(fmt, value))]
        return []

    def _log(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        if ch == 0:
            return self._toc(CRTPPort.LOGGING, self.logs, data)
        if ch != 1:
            return []
        cmd = data[0]
        if cmd == 5:  # reset
            self.blocks.clear()
            return [self._pk(CRTPPort.LOGGING, 1, bytes([5, 0, 0]))]
        bid = data[1]
        status = 0
        if cmd in (6, 7):  # create / append, v2 elements: (storage << 4 | fetch, id16)
            if cmd == 6 and bid in self.blocks:
                status = errno.EEXIST
            else:
                block = self.blocks.setdefault(bid, {"vars": [], "period": 0.1, "next": 0.0, "running": False})
                for j in range(2, len(data), 3):
                    fetch = data[j] & 0x0F
                    vid = struct.unpack("<H", data[j + 1:j + 3])[0]
                    g, n, _ = self.logs[vid]
                    block["vars"].append((f"{g}.{n}", fetch))
        elif cmd == 3:  # start, period in 10 ms
            if bid in self.blocks:
                self.blocks[bid].update(period=data[2] * 0.01, next=now, running=True)
            else:
                status = errno.ENOENT
        elif cmd == 4:
            if bid in self.blocks:
                self.blocks[bid]["running"] = False
        elif cmd == 2 and self.blocks.pop(bid, None) is None:
            status = errno.ENOENT
        return [self._pk(CRTPPort.LOGGING, 1, bytes([cmd, bid, status]))]

    def _mem(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        if ch == 0:
            if data[0] == 1:
                return [self._pk(CRTPPort.MEM, 0, bytes([1, 1]))]
            if data[0] == 2 and data[1] == 0:
                return [self._pk(CRTPPort.MEM, 0, struct.pack("<BBBI", 2, 0, MEM_TYPE_TRAJ,
                                                              len(self.memory)) + bytes(8))]
            return []
        mid, addr = struct.unpack("<BI", data[:5])
        if ch == 1:
            length = data[5]
            ok = mid == 0 and addr + length <= len(self.memory)
            chunk = bytes(self.memory[addr:addr + length]) if ok else b""
            return [self._pk(CRTPPort.MEM, 1, struct.pack("<BIB", mid, addr, 0 if ok else errno.EIO) + chunk)]
        if ch == 2:
            chunk = data[5:]
            ok = mid == 0 and addr + len(chunk) <= len(self.memory)
            if ok:
                self.memory[addr:addr + len(chunk)] = chunk
                self.mem_writes.append((addr, chunk))
            return [self._pk(CRTPPort.MEM, 2, struct.pack("<BIB", mid, addr, 0 if ok else errno.EIO))]
        return []

    def uploaded(self) -> bytes:
        """The bytes written to the trajectory memory, in address order."""
        out = bytearray()
        for addr, chunk in sorted(self.mem_writes):
            out[addr:addr + len(chunk)] = chunk
        return bytes(out)

    def _pieces(self, offset: int, n: int) -> list[tuple[float, np.ndarray]] | None:
        if offset + n * 132 > len(self.memory):
            return None
        pieces = []
        for i in range(n):
            values = struct.unpack("<32ff", self.memory[offset + 132 * i:offset + 132 * (i + 1)])
            pieces.append((values[32], np.array(values[:24], dtype=np.float64).reshape(3, 8)))
        return pieces

    def _hl(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        cmd = data[0]
        here = self.setpoint(now)[0]
        if cmd in (7, 8):  # takeoff_2 / land_2: group, height, yaw, use current yaw, duration
            _, _group, height, yaw, _, duration = struct.unpack("<BBff?f", data)
            name = "takeoff" if cmd == 7 else "land"
            self.hl.append((now, name, {"height": height, "yaw": yaw, "duration": duration}))
            if name == "takeoff" and self.requires_arming and not self.armed:
                self.rejected.append((name, "not armed"))
                return []
            if name == "land" and not self.flying:
                self.rejected.append((name, "not flying"))
                return []
            goal = np.array([here[0], here[1], height])
            self.segment = _Segment(name, now, [(duration, _smooth(here, goal, duration))])
            self.flying = True
        elif cmd == 12:  # go_to_2: group, relative, linear, x, y, z, yaw, duration
            _, _group, relative, _linear, x, y, z, yaw, duration = struct.unpack("<BBBBfffff", data)
            self.hl.append((now, "go_to", {"x": x, "y": y, "z": z, "yaw": yaw, "duration": duration,
                                           "relative": bool(relative)}))
            if not self.flying:
                self.rejected.append(("go_to", "not flying"))
                return []
            goal = here + np.array([x, y, z]) if relative else np.array([x, y, z])
            self.segment = _Segment("go_to", now, [(duration, _smooth(here, goal, duration))])
        elif cmd == 6:  # define: id, location, type, offset, n
            _, tid, location, kind, offset, n = struct.unpack("<BBBBIB", data)
            self.hl.append((now, "define_trajectory", {"id": tid, "location": location, "type": kind,
                                                       "offset": offset, "n_pieces": n}))
            self.trajectories[tid] = (offset, n, kind)
        elif cmd == 13:  # start_trajectory_2: group, relative, relative yaw, reversed, id, time scale
            _, _group, relative, _relyaw, reverse, tid, scale = struct.unpack("<BBBBBBf", data)
            self.hl.append((now, "start_trajectory", {"id": tid, "relative": bool(relative), "reversed": bool(reverse),
                                                      "time_scale": scale}))
            if not self.flying or tid not in self.trajectories or relative or reverse or self.trajectories[tid][2]:
                self.rejected.append(("start_trajectory", "not flying, undefined or unsupported"))
                return []
            offset, n, _ = self.trajectories[tid]
            pieces = self._pieces(offset, n)
            if pieces is None:
                self.rejected.append(("start_trajectory", "beyond the memory"))
                return []
            scaled = [(d * scale, c / scale ** np.arange(8)) for d, c in pieces]
            self.segment = _Segment("trajectory", now, scaled)
            self.traj_started = now
        elif cmd == 3:  # stop: motors off
            self.hl.append((now, "stop", {}))
            self.hold = here
            self.segment, self.flying = None, False
        else:
            self.hl.append((now, f"command {cmd}", {"data": data.hex()}))
        return []

    def _loc(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        if ch == 1 and data[0] == 8:  # EXT_POSE
            values = struct.unpack("<Bfffffff", data)
            self.extpose.append((now, values[1:4], values[4:8]))
            self.last_extpose = now
        else:
            self.unhandled.append((CRTPPort.LOCALIZATION, ch, data))
        return []

    def _supervisor(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        if ch == 0 and data[0] == 0x0C:
            bits = 1 | (self.armed << 1) | (1 << 3) | (self.flying << 4)
            return [self._pk(CRTPPort.SUPERVISOR, 0, struct.pack("<BH", 0x8C, bits))]
        if ch == 1 and data[0] == 0x01:
            self.armed = bool(data[1])
            self.hl.append((now, "arm", {"on": self.armed}))
            return [self._pk(CRTPPort.SUPERVISOR, 1, bytes([0x81, 1, self.armed]))]
        return []

    def _commander(self, now: float, ch: int, data: bytes) -> list[CRTPPacket]:
        self.unhandled.append((CRTPPort.COMMANDER, ch, data))  # cflib's close_link sends a zero setpoint
        return []

    # --- the firmware's periodic work -----------------------------------------------------
    def tick(self, now: float) -> list[CRTPPacket]:
        with self._lock:
            self._update(now)
            fresh = now - self.last_extpose < 0.1
            self.variance = max(self.variance * 0.7, 1e-4) if fresh else min(self.variance + 0.01, 100.0)
            out = []
            for bid, block in self.blocks.items():
                if not block["running"] or now < block["next"]:
                    continue
                block["next"] = max(block["next"] + block["period"], now + 0.5 * block["period"])
                values = self._values(now, [v for v, _ in block["vars"]])
                payload = struct.pack("<B", bid) + struct.pack("<I", self.timestamp_ms(now))[:3]
                for (_, fetch), value in zip(block["vars"], values):
                    payload += struct.pack(LOG_PACK[fetch], value if fetch in (7, 8) else round(value))
                out.append(self._pk(CRTPPort.LOGGING, 2, payload))
                key = "+".join(v for v, _ in block["vars"])
                self.log_sent[key] = self.log_sent.get(key, 0) + 1
            return out

    def _values(self, now: float, names: list[str]) -> list[float]:
        p, v, a = self.estimate(now)
        att = flat_attitude(a[None])[0]
        q = att.as_quat()
        if self._att_prev is None or now <= self._att_prev[0]:
            gyro = np.zeros(3)
        else:
            gyro = np.degrees((self._att_prev[1].inv() * att).as_rotvec() / (now - self._att_prev[0]))
        if any(n.startswith("gyro.") for n in names):
            self._att_prev = (now, att)
            self.gyro_sent.append((now, tuple(gyro)))
        t = self.trajectory_time()
        table = {"stateEstimate.x": p[0], "stateEstimate.y": p[1], "stateEstimate.z": p[2],
                 "stateEstimate.vx": v[0], "stateEstimate.vy": v[1], "stateEstimate.vz": v[2],
                 "stateEstimate.qx": q[0], "stateEstimate.qy": q[1], "stateEstimate.qz": q[2], "stateEstimate.qw": q[3],
                 "gyro.x": gyro[0], "gyro.y": gyro[1], "gyro.z": gyro[2], "pm.vbat": self.vbat(t),
                 "kalman.varPX": self.variance, "kalman.varPY": self.variance, "kalman.varPZ": self.variance}
        return [float(table.get(n, 0.0)) for n in names]


class FakeLinkDriver(CRTPDriver):
    """cflib link driver for ``fake://<name>``: packets go to, and come from, a registered FakeCrazyflie."""

    registry: ClassVar[dict[str, FakeCrazyflie]] = {}

    def __init__(self) -> None:
        super().__init__()
        self.needs_resending = True
        self._fw: FakeCrazyflie | None = None
        self._link_error: Any = None
        self._in: queue.Queue[CRTPPacket | None] = queue.Queue()
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None

    def connect(self, uri: str, radio_link_statistics_callback: Any, link_error_callback: Any) -> None:
        if not uri.startswith("fake://"):
            raise WrongUriType("Not a fake:// URI")
        fw = self.registry.get(uri[len("fake://"):])
        if fw is None:
            raise ConnectionError(f"no fake Crazyflie at {uri}")  # cflib reports it as a failed connection
        self._fw = fw
        self._link_error = link_error_callback
        fw.connections += 1
        self._thread = threading.Thread(target=self._run, name="fake-crazyflie", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_tick = time.monotonic()
        while not self._halt.is_set():
            fw = self._fw
            if fw is None:
                return
            t = fw.trajectory_time()
            if fw.lose_link_after is not None and t is not None and t >= fw.lose_link_after:
                self._fw = None  # out of range: nothing more goes through
                self._link_error("Too many packets lost!")  # what cflib's radio driver reports
                return
            for pk in fw.tick(time.monotonic()):
                self._in.put(pk)
            next_tick += TICK_S
            delay = next_tick - time.monotonic()
            if delay < -0.05:
                next_tick = time.monotonic()
            self._halt.wait(max(delay, 0.0))

    def send_packet(self, pk: CRTPPacket) -> None:
        if self._fw is not None:
            for reply in self._fw.handle(pk):
                self._in.put(reply)

    def receive_packet(self, wait: float = 0) -> CRTPPacket | None:
        try:
            if wait == 0:
                return self._in.get_nowait()
            return self._in.get(timeout=None if wait < 0 else wait)
        except queue.Empty:
            return None

    def get_status(self) -> str:
        return "fake Crazyflie link"

    def get_name(self) -> str:
        return "fake"

    def scan_interface(self, address: Any = None) -> list[list[str]]:
        return [[f"fake://{name}", ""] for name in self.registry]

    def close(self) -> None:
        self._halt.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._fw = None
        self._in.put(None)  # wake cflib's receiving thread at once (a radio returns within its poll period)


@contextmanager
def fake_crazyflie(name: str = "cf", **options: Any) -> Iterator[tuple[FakeCrazyflie, str]]:
    """A FakeCrazyflie reachable at ``fake://<name>`` through cflib's driver list, and its URI."""
    fw = FakeCrazyflie(**options)
    if FakeLinkDriver not in cflib.crtp.CLASSES:
        cflib.crtp.CLASSES.append(FakeLinkDriver)
    FakeLinkDriver.registry[name] = fw
    try:
        yield fw, f"fake://{name}"
    finally:
        FakeLinkDriver.registry.pop(name, None)


@dataclass
class _Quat:
    x: float
    y: float
    z: float
    w: float


@dataclass
class _Body:
    name: str
    position: np.ndarray
    rotation: _Quat


class FollowingMocap:
    """The ``motioncapture`` interface, paced by motioncapture's ``mock``, reporting where the double is.

    ``drop_after`` [s after start_trajectory]: the body is no longer reported; ``shift_after``
    and ``shift`` [m]: the reported position jumps by ``shift``. ``last_body_at``: when the
    body was last reported (host monotonic clock). ``connect``: motioncapture's own
    ``connect`` (pass it when that name is patched to return this class).
    """

    def __init__(self, fw: FakeCrazyflie, body: str, *, rate_hz: int = 100, drop_after: float | None = None,
                 shift_after: float | None = None, shift: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 connect: Callable[[str, dict[str, str]], Any] | None = None) -> None:
        if connect is None:
            import motioncapture

            connect = motioncapture.connect
        self._pacer = connect("mock", {"rigid_bodies": "pacer(0,0,0,1,0,0,0)", "frequency": str(rate_hz)})
        self.fw, self.body = fw, body
        self.drop_after, self.shift_after, self.shift = drop_after, shift_after, np.asarray(shift, float)
        self.last_body_at = -math.inf  # host monotonic time the body was last reported

    def waitForNextFrame(self) -> None:  # motioncapture's name
        self._pacer.waitForNextFrame()

    @property
    def rigidBodies(self) -> dict[str, _Body]:
        t = self.fw.trajectory_time()
        if self.drop_after is not None and t is not None and t >= self.drop_after:
            return {}
        pos = self.fw.true_position()
        if self.shift_after is not None and t is not None and t >= self.shift_after:
            pos = pos + self.shift
        self.last_body_at = time.monotonic()
        return {self.body: _Body(self.body, pos, _Quat(0.0, 0.0, 0.0, 1.0))}
