"""The motion capture, read in its own thread: the latest pose of one rigid body, forwarded as external pose.

``motioncapture`` is imported only when a :class:`MocapThread` is made; without it
FlightError says how to install the flight extra.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

import numpy as np

from windplan.flight.cflib.options import INSTALL_HINT, CflibOptions
from windplan.flight.errors import FlightError

log = logging.getLogger(__name__)

EXTPOSE_MAX_HZ = 100.0  # [Hz] external poses sent to the Crazyflie at most this often


def motioncapture_module() -> Any:
    """The ``motioncapture`` module, imported here only."""
    try:
        import motioncapture
    except ImportError as exc:
        raise FlightError(f"the cflib backend needs motioncapture ({exc}); install the flight extra: "
                          f"{INSTALL_HINT}") from None
    return motioncapture


class MocapThread(threading.Thread):
    """Reads the motion capture; keeps the latest pose of one rigid body; forwards it as external pose."""

    def __init__(self, kind: str, config: dict[str, str], body: str) -> None:
        super().__init__(name="windplan-mocap", daemon=True)
        self.kind, self.config, self.body = kind, config, body
        self._mc_module = motioncapture_module()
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


def start_mocap(options: CflibOptions) -> MocapThread:
    """Connect to the motion capture of ``options`` in a new thread (check it with ``wait_tracked``)."""
    mocap = MocapThread(options.mocap_type, {"hostname": options.mocap_hostname, **options.mocap_options},
                        options.rigid_body)
    mocap.start()
    return mocap
