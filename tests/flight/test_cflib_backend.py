"""The cflib backend driven through cflib's own classes, with a test double only at the radio link.

The double (``crazyflie_double.py``) is a cflib CRTP link driver answering like the firmware; the
motion capture is ``motioncapture``'s own ``"mock"`` backend (static poses), or a mock-paced one
that follows the double (tests of lost tracking and of a breach). Tests marked ``hardware`` need a
Crazyradio and a Crazyflie (``WINDPLAN_CF_URI``) and skip without them.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import zlib
from dataclasses import replace
from itertools import pairwise

import numpy as np
import pytest

from windplan.flight import FlightError, FlightLog, load_flight_log
from windplan.flight.cflib import CflibBackend, CflibOptions, FlightInterrupted, check_radio
from windplan.flight.cflib.sequence import log_blocks
from windplan.geometry import Box
from windplan.planning import pack_poly4d
from windplan.planning.crazyflie import fit_piece

pytest.importorskip("cflib")
motioncapture = pytest.importorskip("motioncapture")

from crazyflie_double import FollowingMocap, fake_crazyflie

OFFSET = np.array([0.5, -0.25, 0.1])  # world = mocap + OFFSET
RADIO_URI = "radio://0/80/2M/E7E7E7E7E7"


def _expected_upload(pieces) -> bytes:
    """pack_poly4d of the pieces moved into the mocap frame, computed here independently of the backend."""
    moved = []
    for p in pieces:
        axes = [np.array(c, np.float32) for c in (p.x, p.y, p.z)]
        for i in range(3):
            axes[i][0] = np.float32(float(axes[i][0]) - OFFSET[i])
        moved.append(replace(p, x=axes[0], y=axes[1], z=axes[2]))
    return pack_poly4d(moved)


def _spot(plan) -> tuple[float, float, float]:
    """Where the Crazyflie sits (mocap frame): 0.2 m from below the start, 2 cm above the world floor."""
    s = np.array([plan.poly4d[0].x[0], plan.poly4d[0].y[0]], float)
    return (float(s[0] - OFFSET[0] + 0.2), float(s[1] - OFFSET[1]), float(plan.origin[2] - OFFSET[2] + 0.02))


def _backend(uri: str, plan, **kw) -> CflibBackend:
    x, y, z = _spot(plan)
    options = {"mocap_type": "mock", "mocap_hostname": "localhost", "rigid_body": "cf",
               "mocap_options": {"rigid_bodies": f"cf({x},{y},{z},1,0,0,0)", "frequency": "100"},
               "frame_offset": tuple(OFFSET), "takeoff_height_m": float(plan.poly4d[0].z[0]) - 0.02,
               "takeoff_duration_s": 0.3, "land_duration_s": 0.3, "goto_speed_mps": 1.0, "arm_wait_s": 0.05,
               "tracking_timeout_s": 0.3, "mocap_timeout_s": 2.0, "connect_timeout_s": 5.0,
               "estimator_timeout_s": 5.0}
    options.update(kw)
    return CflibBackend(CflibOptions(uri=uri, **options))


def _follow(monkeypatch, fw, **kw) -> list[FollowingMocap]:
    """Replace motioncapture.connect by a FollowingMocap of the double; returns the motion captures made."""
    made: list[FollowingMocap] = []
    real = motioncapture.connect

    def connect(kind, config):
        made.append(FollowingMocap(fw, "cf", connect=real, **kw))
        return made[-1]

    monkeypatch.setattr(motioncapture, "connect", connect)
    return made


def _names(fw) -> list[str]:
    return [name for _, name, _ in fw.hl]


@pytest.fixture()
def multi_piece_plan(short_plan):
    """The short hop (1.6 s) as three Poly4D pieces."""
    edges = np.linspace(0.0, short_plan.trajectory.duration, 4)
    return replace(short_plan, poly4d=[fit_piece(short_plan.trajectory, a, b) for a, b in pairwise(edges)])


def test_dry_run_needs_no_radio_and_lists_what_would_be_sent(scenario1_plan):
    log = CflibBackend(CflibOptions(RADIO_URI, dry_run=True, frame_offset=tuple(OFFSET))).fly(scenario1_plan, trial=2,
                                                                                             seed=7)
    assert len(log) == 0 and log.meta["dry_run"] and not log.completed and log.events == []
    ops = [c["op"] for c in log.meta["commands"]]
    assert ops == ["param"] * 4 + ["extpose_stream", "param", "param", "wait_estimator", "upload_trajectory",
                                   "define_trajectory", "log_start", "log_start", "arm", "takeoff", "go_to",
                                   "start_trajectory", "land", "stop", "arm"]
    params = [(c["name"], c["value"]) for c in log.meta["commands"] if c["op"] == "param"]
    assert params[:2] == [("stabilizer.estimator", 2), ("stabilizer.controller", 2)]
    assert log.meta["commands"][2] == {"op": "param", "name": "commander.enHighLevel", "value": 1,
                                       "only_if_in_toc": True}
    blob = _expected_upload(scenario1_plan.poly4d)
    assert log.meta["upload"] == {"pieces": 2, "bytes": 264, "memory_bytes": 4096, "free_bytes": 4096 - 264,
                                  "crc32": zlib.crc32(blob)}
    start = next(c for c in log.meta["commands"] if c["op"] == "start_trajectory")
    assert start["relative"] is False and start["id"] == 1
    goto = next(c for c in log.meta["commands"] if c["op"] == "go_to")
    assert np.allclose([goto["x"], goto["y"], goto["z"]], scenario1_plan.start - OFFSET, atol=0.03)
    assert log.meta["trial"] == 2 and log.meta["seed"] == 7


def test_dry_run_checks_the_motion_capture_when_asked(short_plan, tmp_path):
    log = _backend(RADIO_URI, short_plan, dry_run=True, dry_run_mocap=True).fly(short_plan)
    assert log.meta["ground_source"] == "motion capture"
    assert np.allclose(log.meta["takeoff_spot"], _spot(short_plan), atol=1e-6)
    log.save(tmp_path / "dry.npz")
    assert load_flight_log(tmp_path / "dry.npz").meta["commands"] == log.meta["commands"]
    with pytest.raises(FlightError, match="no frame with rigid body 'nobody'"):
        _backend(RADIO_URI, short_plan, dry_run=True, dry_run_mocap=True, rigid_body="nobody",
                 mocap_timeout_s=0.3).fly(short_plan)
    outside = {"rigid_bodies": "cf(4.5,1.0,-0.08,1,0,0,0)", "frequency": "100"}  # world x = 5.0 m
    with pytest.raises(FlightError, match="outside the geofence"):
        _backend(RADIO_URI, short_plan, dry_run=True, dry_run_mocap=True, mocap_options=outside).fly(short_plan)


def test_a_full_flight_through_the_link_double(multi_piece_plan, tmp_path):
    plan = multi_piece_plan
    with fake_crazyflie("full", initial_position=_spot(plan), clock_start_ms=(1 << 24) - 4000) as (fw, uri):
        log = _backend(uri, plan).fly(plan, trial=1, seed=3)
    assert log.completed and log.meta["failsafe"] is None and not log.meta["interrupted"]
    assert [e["kind"] for e in log.events] == ["landing", "landed"]
    # the upload: cflib's TrajectoryMemory wrote exactly our firmware bytes, shifted into the mocap frame
    assert fw.uploaded() == _expected_upload(plan.poly4d)
    assert fw.trajectories[1] == (0, len(plan.poly4d), 0)
    assert _names(fw) == ["define_trajectory", "arm", "takeoff", "go_to", "start_trajectory", "land", "stop", "arm"]
    assert fw.rejected == []
    start = next(args for _, name, args in fw.hl if name == "start_trajectory")
    assert start == {"id": 1, "relative": False, "reversed": False, "time_scale": 1.0}
    takeoff = next(args for _, name, args in fw.hl if name == "takeoff")
    assert takeoff["height"] == pytest.approx(_spot(plan)[2] + float(plan.poly4d[0].z[0]) - 0.02, abs=1e-5)
    # parameters, each acknowledged
    writes = [(name, value) for _, name, value in fw.param_writes]
    assert writes[:4] == [("stabilizer.estimator", 2), ("stabilizer.controller", 2), ("commander.enHighLevel", 1),
                          ("locSrv.extQuatStdDev", pytest.approx(0.06))]
    assert writes[4:] == [("kalman.resetEstimation", 1), ("kalman.resetEstimation", 0)]
    # external pose: the mock's pose, in the mocap frame, streamed throughout
    poses = np.array([p for _, p, _ in fw.extpose])
    assert np.allclose(poses, _spot(plan), atol=1e-6)
    assert log.meta["mocap"]["extpose_sent"] == len(poses) > 0  # every pose sent reached the firmware
    # the log: the firmware's own samples (never more than it sent), on log_clock from the trajectory start
    for name, variables in log_blocks():
        assert 2 <= log.meta["samples"]["raw"][name] <= fw.log_sent["+".join(v for v, _ in variables)]
    duration = plan.trajectory.duration
    assert log.t[0] == 0.0 and log.t[-1] == pytest.approx(duration, abs=1e-6)
    assert np.allclose(np.diff(log.t)[:-1], 0.01)
    err = np.linalg.norm(log.position - log.target, axis=1)
    assert err.max() < 0.03, err.max()
    assert np.allclose(log.target, plan.trajectory.position(log.t))
    assert np.abs(log.velocity - plan.trajectory.velocity(log.t)).max() < 0.1
    assert np.allclose(np.linalg.norm(log.attitude, axis=1), 1.0)
    flown = [g for t, g in fw.gyro_sent if 0 <= t - fw.traj_started <= duration]
    gyro_deg = np.abs(flown).max()  # [deg/s] what the firmware logged during the trajectory
    assert gyro_deg > 1.0 and np.abs(log.angular_velocity).max() == pytest.approx(np.radians(gyro_deg), rel=0.25)
    ops = [c["op"] for c in log.meta["commands"]]
    assert ops.index("start_trajectory") < ops.index("land")
    assert _start_command_t(log) <= 0.0  # t = 0 is set once the command has gone out
    log.save(tmp_path / "flight.npz")
    assert isinstance(load_flight_log(tmp_path / "flight.npz"), FlightLog)


def _start_command_t(log: FlightLog) -> float:
    """When start_trajectory was sent, on the log's clock (<= 0: the clock starts once it has gone out)."""
    return next(c for c in log.meta["commands"] if c["op"] == "start_trajectory")["t"]


def _failsafe_flight(plan, monkeypatch=None, follow=None, **fw_options) -> tuple[FlightLog, object, list]:
    with fake_crazyflie("failsafe", initial_position=_spot(plan), **fw_options) as (fw, uri):
        mocaps = _follow(monkeypatch, fw, **follow) if follow is not None else []
        log = _backend(uri, plan).fly(plan)
    return log, fw, mocaps


def _assert_landed_early(log: FlightLog, fw, plan, kind: str, cause_at: float) -> None:
    """Landed by the fail-safe ``kind``, never before its cause (at ``cause_at`` s of the double's trajectory
    clock, which starts before the log's: no later than the start command went out), the log ending there."""
    assert not log.completed and log.meta["failsafe"] == kind
    assert [e["kind"] for e in log.events] == [kind, "landing", "landed"]
    assert _names(fw)[-3:] == ["land", "stop", "arm"] and fw.rejected == []
    fired = log.events[0]["t"]
    assert fired >= cause_at + _start_command_t(log), (fired, cause_at)
    assert 0.0 < log.t[-1] <= fired < plan.trajectory.duration
    assert np.linalg.norm(log.position - log.target, axis=1).max() < 0.03


def test_lost_tracking_lands_and_keeps_the_log(short_plan, monkeypatch):
    log, fw, (mocap,) = _failsafe_flight(short_plan, monkeypatch, follow={"drop_after": 0.4})
    _assert_landed_early(log, fw, short_plan, "tracking_lost", cause_at=0.4)
    detail = log.events[0]["detail"]
    assert detail.startswith("no motion-capture frame of 'cf' for ") and detail.endswith("s (timeout 0.3 s)")
    assert float(detail.split(" for ")[1].split(" s")[0]) >= 0.3  # printed to 0.01 s: 0.302 reads "0.30"
    land_sent = next(t for t, name, _ in fw.hl if name == "land")
    assert land_sent - mocap.last_body_at >= 0.3  # the landing waited the whole tracking timeout


def test_a_geofence_breach_lands_and_keeps_the_log(short_plan, monkeypatch):
    log, fw, _ = _failsafe_flight(short_plan, monkeypatch, follow={"shift_after": 0.4, "shift": (3.0, 0.0, 0.0)})
    _assert_landed_early(log, fw, short_plan, "geofence", cause_at=0.4)
    assert log.events[0]["detail"].startswith("motion-capture position")


def test_low_battery_lands_and_keeps_the_log(short_plan):
    log, fw, _ = _failsafe_flight(short_plan, vbat=lambda t: 3.0 if t is not None and t > 0.3 else 3.9)
    # a sag is not enough: the battery must read low for LOW_BATTERY_HOLD_S = 0.5 s first
    _assert_landed_early(log, fw, short_plan, "low_battery", cause_at=0.3 + 0.5)
    assert "below 3.2 V" in log.events[0]["detail"]


def test_ctrl_c_lands_then_raises_with_the_log(scenario1_plan):
    plan = scenario1_plan  # 2 pieces, 11 s: interrupted 0.5 s into the trajectory
    handler = signal.getsignal(signal.SIGINT)  # default_int_handler, or SIG_IGN under nohup / CI
    with fake_crazyflie("ctrlc", initial_position=_spot(plan)) as (fw, uri):
        def press() -> None:
            while fw.trajectory_time() is None or fw.trajectory_time() < 0.5:
                time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGINT)

        threading.Thread(target=press, daemon=True).start()
        with pytest.raises(FlightInterrupted) as info:
            _backend(uri, plan).fly(plan)
    assert isinstance(info.value, KeyboardInterrupt)
    log = info.value.log
    assert log.meta["interrupted"] and log.meta["failsafe"] == "interrupted" and not log.completed
    assert [e["kind"] for e in log.events] == ["interrupted", "landing", "landed"]
    assert fw.uploaded() == _expected_upload(plan.poly4d)
    assert _names(fw)[-3:] == ["land", "stop", "arm"]
    assert log.events[0]["t"] >= 0.5 + _start_command_t(log) and 0.0 < log.t[-1] <= log.events[0]["t"]
    assert signal.getsignal(signal.SIGINT) is handler  # the backend's Ctrl-C handler is gone again


def test_a_lost_radio_link_is_an_error_that_keeps_the_log(short_plan):
    with (fake_crazyflie("lost", initial_position=_spot(short_plan), lose_link_after=0.4) as (fw, uri),
          pytest.raises(FlightError, match="lost the radio link") as info):
        _backend(uri, short_plan).fly(short_plan)
    log = info.value.log
    assert [e["kind"] for e in log.events] == ["timeout"] and "Too many packets lost" in log.events[0]["detail"]
    assert not log.completed and log.events[0]["t"] >= 0.4 + _start_command_t(log)
    assert 0.0 < log.t[-1] <= log.events[0]["t"] < short_plan.trajectory.duration
    assert _names(fw)[-1] == "start_trajectory"  # nothing reached the Crazyflie after the loss


def test_probe_reports_the_firmware_without_writing(short_plan):
    with fake_crazyflie("probe", trajectory_memory_bytes=8192) as (fw, uri):
        info = _backend(uri, short_plan).probe()
    assert info["protocol_version"] == 12 and info["trajectory_memory_bytes"] == 8192
    assert info["trajectory_memory_pieces"] == 62 and all(info["params"].values())
    assert info["values"]["stabilizer.controller"] == "0"
    assert fw.param_writes == [] and fw.mem_writes == [] and fw.hl == []


def test_too_many_bytes_for_the_reported_memory_is_refused_before_anything_is_sent(scenario1_plan):
    refusal = (r"2 Poly4D pieces take 264 bytes, 64 bytes \(1 piece\) more than the 200-byte trajectory memory "
               r"this Crazyflie reports \(1 piece\)")
    with (fake_crazyflie("small", initial_position=_spot(scenario1_plan), trajectory_memory_bytes=200) as (fw, uri),
          pytest.raises(FlightError, match=refusal)):
        _backend(uri, scenario1_plan).fly(scenario1_plan)
    assert fw.connections == 1
    assert fw.mem_writes == [] and fw.param_writes == [] and fw.hl == [] and fw.extpose == []


def test_a_plan_leaving_the_geofence_is_refused_without_opening_the_radio(scenario1_plan):
    narrow = replace(scenario1_plan, corridor=Box((0.5, 0.5, 0.3), (1.5, 2.5, 2.6)))
    with fake_crazyflie("fence", initial_position=_spot(scenario1_plan)) as (fw, uri):
        with pytest.raises(FlightError, match="leaves the geofence"):
            _backend(uri, narrow).fly(narrow)
        with pytest.raises(FlightError, match="no Poly4D pieces"):
            _backend(uri, scenario1_plan).fly(replace(scenario1_plan, poly4d=[]))
    assert fw.connections == 0


def test_no_radio_on_this_machine_is_a_clear_error(short_plan):
    from cflib.drivers import crazyradio

    if crazyradio.get_serials():
        pytest.skip("a Crazyradio is plugged in")
    with pytest.raises(FlightError, match="no Crazyradio found"):
        CflibBackend(CflibOptions(RADIO_URI)).fly(short_plan)
    with pytest.raises(FlightError, match="no Crazyradio found"):
        check_radio("radio://0/80/2M")


def test_missing_cflib_or_motioncapture_says_how_to_install_them(short_plan, monkeypatch):
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "cflib", None)
        with pytest.raises(FlightError, match=r'needs cflib .*pip install -e "\.\[flight\]"'):
            CflibBackend(CflibOptions(RADIO_URI)).fly(short_plan)
    monkeypatch.setitem(sys.modules, "motioncapture", None)
    with pytest.raises(FlightError, match=r'needs motioncapture .*pip install -e "\.\[flight\]"'):
        CflibBackend(CflibOptions("fake://nowhere")).fly(short_plan)


@pytest.mark.parametrize("bad", [{"controller": "pd"}, {"log_rate_hz": 60.0}, {"frame_offset": (0, 0)},
                                 {"estimator": "complementary"}, {"tracking_timeout_s": 0}, {"uri": "E7E7"}])
def test_bad_options_are_refused(bad):
    with pytest.raises(FlightError):
        CflibOptions(**{"uri": RADIO_URI, **bad})


def _hardware_uri() -> str:
    from cflib.drivers import crazyradio

    if not crazyradio.get_serials():
        pytest.skip("no Crazyradio")
    return os.environ.get("WINDPLAN_CF_URI", RADIO_URI)


@pytest.mark.hardware
def test_hardware_probe_reports_the_trajectory_memory():
    info = CflibBackend(CflibOptions(_hardware_uri(), connect_timeout_s=20.0)).probe()
    assert info["trajectory_memory_bytes"] >= 4096 and info["params"]["stabilizer.controller"]


@pytest.mark.hardware
def test_hardware_flight(short_plan):
    """Flies for real: only with WINDPLAN_HW_FLY=1 and the motion capture in WINDPLAN_MOCAP=type,host,body."""
    uri = _hardware_uri()
    if os.environ.get("WINDPLAN_HW_FLY") != "1" or "WINDPLAN_MOCAP" not in os.environ:
        pytest.skip("set WINDPLAN_HW_FLY=1 and WINDPLAN_MOCAP=type,hostname,rigid_body to fly")
    kind, host, body = os.environ["WINDPLAN_MOCAP"].split(",")
    log = CflibBackend(CflibOptions(uri, mocap_type=kind, mocap_hostname=host, rigid_body=body)).fly(short_plan)
    assert log.completed and np.linalg.norm(log.position - log.target, axis=1).max() < 0.2
