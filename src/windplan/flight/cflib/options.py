"""The cflib backend's options, validated once, and the firmware constants they refer to."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from windplan.checks import check_number, check_vector
from windplan.flight.errors import FlightError
from windplan.flight.geofence import DEFAULT_MARGIN_M

INSTALL_HINT = 'pip install -e ".[flight]"'
#: ``stabilizer.controller`` values of the Crazyflie firmware.
CONTROLLERS: dict[str, int] = {"pid": 1, "mellinger": 2, "indi": 3, "brescianini": 4, "lee": 5}
#: ``stabilizer.estimator`` values this backend can wait on (it reads the Kalman variances).
ESTIMATORS: dict[str, int] = {"kalman": 2}
#: Log rates [Hz] the firmware's 10 ms log period allows at >= 50 Hz.
LOG_RATES_HZ: tuple[float, float] = (50.0, 100.0)

_POSITIVE = ("tracking_timeout_s", "low_battery_v", "takeoff_height_m", "takeoff_duration_s", "land_duration_s",
             "goto_speed_mps", "mocap_timeout_s", "connect_timeout_s", "estimator_timeout_s")
_NON_NEGATIVE = ("geofence_margin_m", "arm_wait_s")


@dataclass(frozen=True)
class CflibOptions:
    """How to reach, track and fly one Crazyflie; every value is checked when the options are made.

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
        [m] see :meth:`~windplan.flight.geofence.Geofence.for_plan`.
    mocap_timeout_s, connect_timeout_s, estimator_timeout_s
        [s] to get the first motion-capture frame, the TOCs and parameters, a converged estimate.
    arm_wait_s
        [s] after the arming request (a Crazyflie 2.1 Brushless arms its ESCs).
    trajectory_id
        High-level commander trajectory id, 0..255.
    dry_run, dry_run_mocap
        Check and list everything without opening the radio; also check the motion capture.

    Raises
    ------
    FlightError
        Naming the first bad value and what it must be.
    """

    uri: str = "radio://0/80/2M/E7E7E7E7E7"
    mocap_type: str = "optitrack"
    mocap_hostname: str = "localhost"
    rigid_body: str = "cf"
    mocap_options: Mapping[str, str] = field(default_factory=dict)
    frame_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    controller: str = "mellinger"
    estimator: str = "kalman"
    log_rate_hz: float = 100.0
    tracking_timeout_s: float = 0.3
    low_battery_v: float = 3.2
    takeoff_height_m: float = 0.5
    takeoff_duration_s: float = 2.0
    land_duration_s: float = 2.0
    goto_speed_mps: float = 0.3
    geofence_margin_m: float = DEFAULT_MARGIN_M
    mocap_timeout_s: float = 5.0
    connect_timeout_s: float = 10.0
    estimator_timeout_s: float = 10.0
    arm_wait_s: float = 1.0
    trajectory_id: int = 1
    dry_run: bool = False
    dry_run_mocap: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.uri, str) or "://" not in self.uri:
            raise FlightError(f"uri must be a cflib link URI such as radio://0/80/2M/E7E7E7E7E7, got {self.uri!r}")
        if self.controller not in CONTROLLERS:
            raise FlightError(f"unknown controller {self.controller!r}; choose one of {sorted(CONTROLLERS)}")
        if self.estimator not in ESTIMATORS:
            raise FlightError(f"unknown estimator {self.estimator!r}; this backend waits on the Kalman filter: "
                              f"{sorted(ESTIMATORS)}")
        for name in _POSITIVE + _NON_NEGATIVE + ("log_rate_hz",):
            bound = {"minimum": 0, "strict": name in _POSITIVE} if name != "log_rate_hz" else {}
            object.__setattr__(self, name, check_number(getattr(self, name), name, error=FlightError, **bound))
        if self.log_rate_hz not in LOG_RATES_HZ:
            raise FlightError(f"log_rate_hz must be one of {LOG_RATES_HZ} (>= 50 Hz in the firmware's 10 ms "
                              f"steps), got {self.log_rate_hz!r}")
        offset = check_vector(self.frame_offset, "frame_offset", unit="m", error=FlightError)
        tid = self.trajectory_id
        if isinstance(tid, bool) or not isinstance(tid, int) or not 0 <= tid <= 255:
            raise FlightError(f"trajectory_id must be an integer 0..255, got {tid!r}")
        object.__setattr__(self, "frame_offset", offset)
        object.__setattr__(self, "mocap_options", {str(k): str(v) for k, v in dict(self.mocap_options or {}).items()})
        for name in ("mocap_type", "mocap_hostname", "rigid_body"):
            object.__setattr__(self, name, str(getattr(self, name)))
        object.__setattr__(self, "dry_run", bool(self.dry_run))
        object.__setattr__(self, "dry_run_mocap", bool(self.dry_run_mocap))

    def as_dict(self) -> dict[str, Any]:
        """Plain values (for metadata and metrics)."""
        return {f.name: (dict(v) if isinstance(v := getattr(self, f.name), Mapping) else
                         list(v) if isinstance(v, tuple) else v) for f in fields(self)}
