"""Flight logs: what a backend flew, sampled on one clock, and their ``.npz`` files.

Every backend returns a :class:`FlightLog`. Time ``t`` [s] runs from the start of the
plan's trajectory; ``target`` is the plan's position at the same ``t`` (the paper's
displacement is taken at the same time index). Positions are in the plan's world frame [m],
``attitude`` is a unit quaternion ``(x, y, z, w)`` (scipy order) from body to world,
``angular_velocity`` is the body-frame rate [rad/s] (the gyro's).

Events are dicts ``{"t": s, "kind": str, "detail": str, "position": [x, y, z]}`` with kinds
in :data:`EVENT_KINDS`. A contact is logged once when the vehicle's disc first touches a
building and again at every new touch (not at every sample in contact).

Files are plain ``.npz`` arrays plus one JSON string (``meta`` and ``events``), read with
``allow_pickle=False``: nothing in a log file is ever executed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from windplan.files import atomic_path
from windplan.flight.errors import FlightError

LOG_FORMAT = "windplan.flight_log"
LOG_VERSION = 1
EVENT_KINDS = ("contact", "tracking_lost", "geofence", "low_battery", "interrupted", "landing", "landed", "timeout")
_ARRAYS = {"t": 1, "position": 3, "velocity": 3, "attitude": 4, "angular_velocity": 3, "target": 3}


@dataclass
class FlightLog:
    """One flight (one trial of one plan), sampled at a fixed rate.

    Attributes
    ----------
    t
        ``(n,)`` time [s] since the trajectory started.
    position, velocity, target
        ``(n, 3)`` [m], [m/s], [m] in the world frame.
    attitude
        ``(n, 4)`` quaternion ``(x, y, z, w)``.
    angular_velocity
        ``(n, 3)`` body rates [rad/s].
    events
        Contacts, fail-safes and landings (see the module docstring).
    meta
        Backend, trial, seed, plan file, wind source, rates, ``completed`` (True when the whole
        trajectory was flown without a fail-safe).
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    angular_velocity: np.ndarray
    target: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = None
        for name, width in _ARRAYS.items():
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if width > 1 and (a.ndim != 2 or a.shape[1] != width):
                raise FlightError(f"flight log {name} must be (n, {width}), got {a.shape}")
            if width == 1 and a.ndim != 1:
                raise FlightError(f"flight log t must be (n,), got {a.shape}")
            if n is not None and len(a) != n:
                raise FlightError(f"flight log {name} has {len(a)} samples, t has {n}")
            n = len(a)
            setattr(self, name, a)
        for ev in self.events:
            if ev.get("kind") not in EVENT_KINDS:
                raise FlightError(f"unknown flight event kind {ev.get('kind')!r}; kinds are {EVENT_KINDS}")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def completed(self) -> bool:
        """True when the whole trajectory was flown without a fail-safe."""
        return bool(self.meta.get("completed", False))

    def events_of(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e["kind"] == kind]

    @property
    def contacts(self) -> int:
        """Number of separate touches of a building."""
        return len(self.events_of("contact"))

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the log (atomically: :func:`windplan.files.atomic_path`)."""
        header = json.dumps({"format": LOG_FORMAT, "version": LOG_VERSION, "meta": self.meta, "events": self.events})
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # a file, not a name: savez would append .npz
            np.savez_compressed(fh, header=np.array(header), **{k: getattr(self, k) for k in _ARRAYS})

    def save_csv(self, path: str | os.PathLike[str]) -> None:
        """Columns ``t, x, y, z, vx, vy, vz, qx, qy, qz, qw, wx, wy, wz, tx, ty, tz`` (SI units)."""
        cols = ["t", "x", "y", "z", "vx", "vy", "vz", "qx", "qy", "qz", "qw", "wx", "wy", "wz", "tx", "ty", "tz"]
        table = np.column_stack([self.t, self.position, self.velocity, self.attitude, self.angular_velocity, self.target])
        with atomic_path(path) as tmp:
            np.savetxt(tmp, table, delimiter=",", header=",".join(cols), comments="", fmt="%.6f")


def load_flight_log(path: str | os.PathLike[str]) -> FlightLog:
    """Read a log written by :meth:`FlightLog.save`; a missing, corrupt or foreign file raises FlightError."""
    name = os.fspath(path)
    try:
        with np.load(name, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in _ARRAYS}
    except FileNotFoundError:
        raise FlightError(f"flight log {name!r} does not exist") from None
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise FlightError(f"flight log {name!r} is not a readable windplan flight log: {exc}") from None
    if header.get("format") != LOG_FORMAT or header.get("version") != LOG_VERSION:
        raise FlightError(f"{name!r} is {header.get('format')!r} version {header.get('version')!r}; "
                          f"this windplan reads {LOG_FORMAT} version {LOG_VERSION}")
    return FlightLog(**arrays, events=header["events"], meta=header["meta"])
