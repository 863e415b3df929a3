"""The sim backend: rotorpy's Crazyflie 2.1 Brushless through the shipped CFD wind of scenario 1."""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys

import numpy as np
import pytest

from windplan.flight import FlightError, load_flight_log, log_clock
from windplan.flight.sim import CONTACT_RELEASE_M, ContactMonitor, SimBackend
from windplan.geometry import Box

pytest.importorskip("rotorpy")


def _backend(flow, still=False, **options):
    fields = np.zeros_like(flow.fields) if still else flow.fields
    return SimBackend(fields, flow.occupancy, flow.dx, flow.origin, **options)


def _displacement(log):
    return np.linalg.norm(log.position - log.target, axis=1)


@pytest.fixture(scope="module")
def still_log(scenario1_flow, short_plan):
    return _backend(scenario1_flow, still=True, settle_s=0.5).fly(short_plan, trial=2, seed=3)


@pytest.fixture(scope="module")
def wind_logs(scenario1_flow, short_plan):
    """The 5 m/s mean wind with the position integral and without (settled for 2 s: the offset builds up)."""
    on = _backend(scenario1_flow, turbulence=False, settle_s=2.0).fly(short_plan, seed=0)
    off = _backend(scenario1_flow, turbulence=False, settle_s=2.0, position_ki=0.0).fly(short_plan, seed=0)
    return on, off


def test_still_air_tracks_the_plan(still_log, short_plan):
    log = still_log
    traj = short_plan.reference  # the Poly4D pieces, as a Crazyflie flies them
    np.testing.assert_allclose(log.t, log_clock(traj.duration, 100.0))
    np.testing.assert_allclose(log.target, traj.position(log.t))
    d = _displacement(log)
    # measured 0.017 m mean, 0.030 m max (0.06 m on the 11 s plan without the integral)
    assert d.mean() < 0.04 and d.max() < 0.06
    assert d[0] < 1e-3  # hovering at rest at the start
    np.testing.assert_allclose(np.linalg.norm(log.attitude, axis=1), 1.0, atol=1e-9)
    assert log.completed and log.events == []
    m = log.meta
    assert (m["backend"], m["trial"], m["seed"], m["sim_rate_hz"], m["log_rate_hz"]) == ("sim", 2, 3, 500.0, 100.0)
    assert m["vehicle_radius_m"] == 0.08 and m["failsafe_t"] is None and m["wall_s"] > 0
    assert m["gains"]["ki_pos"] == [4.0, 4.0, 8.0] and m["gains"]["kp_pos"] == [6.5, 6.5, 15.0]
    assert m["wind"]["kind"] == "cfd" and m["wind"]["turbulence"] is True


def test_the_sim_flies_the_pieces_not_the_spline(scenario1_flow, short_plan):
    """Pieces lifted 5 cm (the spline unchanged): the simulated vehicle follows them, as a Crazyflie would."""
    assert short_plan.poly4d
    pieces = [dataclasses.replace(p, z=p.z + np.float32(np.eye(8)[0] * 0.05)) for p in short_plan.poly4d]
    lifted = dataclasses.replace(short_plan, poly4d=pieces)
    sim = _backend(scenario1_flow, still=True, settle_s=0.5)
    base, up = sim.fly(short_plan, seed=0), sim.fly(lifted, seed=0)
    assert base.meta["reference"] == "poly4d" and up.t[-1] == pytest.approx(sum(p.duration for p in pieces))
    assert np.allclose(up.target - base.target, [0.0, 0.0, 0.05], atol=1e-6)
    assert np.mean(up.position[:, 2] - base.position[:, 2]) == pytest.approx(0.05, abs=0.005)
    spline = sim.fly(dataclasses.replace(short_plan, poly4d=[]), seed=0)
    assert spline.meta["reference"] == "spline"
    assert np.allclose(spline.target, short_plan.trajectory.position(spline.t))


def test_the_integral_removes_the_steady_drag_offset(wind_logs):
    on, off = wind_logs
    d_on, d_off = _displacement(on), _displacement(off)
    # measured: 0.031 m mean (0.12 m max) with the integral, 0.69 m (0.81 m) without
    assert d_off.mean() > 0.4 and d_off.max() < 1.2  # bounded: drag / kp, downwind
    assert (off.position - off.target)[:, 0].mean() > 0.4
    assert d_on.max() < 0.25
    assert d_on.mean() < 0.2 * d_off.mean()
    assert on.completed and off.completed
    assert on.meta["gains"]["ki_pos"] == [4.0, 4.0, 8.0] and off.meta["gains"]["ki_pos"] == [0.0, 0.0, 0.0]


def test_same_seed_same_flight_other_seed_other_gusts(scenario1_flow, short_plan):
    sim = _backend(scenario1_flow, settle_s=0.2)
    a, b, c = sim.fly(short_plan, seed=7), sim.fly(short_plan, trial=1, seed=7), sim.fly(short_plan, seed=8)
    for name in ("t", "position", "velocity", "attitude", "angular_velocity"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.events == b.events
    assert np.abs(a.position - c.position).max() > 1e-6


@pytest.mark.parametrize("engine", ["rotorpy", "compiled"])
def test_a_touch_of_the_tower_is_one_contact(scenario1_flow, short_plan, engine):
    # the hop's centre passes 0.33-0.43 m from the tower: a 0.41 m disc starts clear and touches from t ~ 0.4 s
    # to the end (500 Hz steps in contact, one touch)
    log = _backend(scenario1_flow, still=True, settle_s=0.2, vehicle_radius_m=0.41, engine=engine).fly(short_plan, seed=0)
    assert log.contacts == 1
    (event,) = log.events_of("contact")
    assert event["detail"] == "building" and 0.2 < event["t"] < 0.7
    assert len(event["position"]) == 3
    assert log.completed  # the flight goes on
    assert _backend(scenario1_flow, still=True, settle_s=0.2).fly(short_plan, seed=0).contacts == 0


def test_contact_monitor_counts_each_new_touch_once(scenario1_flow):
    mon = ContactMonitor(scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin, 0.08, 0.03)
    face = 9 * scenario1_flow.dx  # the tower's lower upstream face, x = 1.125 m, y 1.5..2.0 m, z 0..1.0 m
    level = np.eye(3)
    xs = np.concatenate([np.linspace(0.8, face - 0.05, 20),  # approach: the guard (0.08 m) touches at face - 0.08
                         face - 0.08 + 0.002 * np.sin(np.arange(40)),  # grazing within the hysteresis: one touch
                         np.linspace(face - 0.05, 0.8, 20),  # back off
                         np.linspace(0.8, face - 0.05, 20)])  # a second touch
    events = []
    for i, x in enumerate(xs):
        events += mon.update(0.01 * i, np.array([x, 1.75, 0.5]), level)
    assert [e["detail"] for e in events] == ["building", "building"]
    assert CONTACT_RELEASE_M > 0.002
    # the floor: the foot 3 cm below the centre, and a tilted disc's rim
    mon = ContactMonitor(scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin, 0.08, 0.03)
    assert mon.update(0.0, np.array([0.5, 0.5, 0.04]), level) == []
    assert [e["detail"] for e in mon.update(0.1, np.array([0.5, 0.5, 0.02]), level)] == ["floor"]
    mon = ContactMonitor(scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin, 0.08, 0.03)
    tilt = np.array([[np.cos(0.6), 0, np.sin(0.6)], [0, 1, 0], [-np.sin(0.6), 0, np.cos(0.6)]])
    assert [e["detail"] for e in mon.update(0.0, np.array([0.5, 0.5, 0.04]), tilt)] == ["floor"]


def test_tracking_lost_lands_on_the_floor_and_keeps_the_log(scenario1_flow, short_plan, tmp_path):
    sim = _backend(scenario1_flow, still=True, settle_s=0.2, tracking_lost_at_s=0.4, landing_speed_m_s=1.0)
    log = sim.fly(short_plan, seed=1)
    assert [e["kind"] for e in log.events] == ["tracking_lost", "landing", "landed"]
    assert log.events[0]["t"] == pytest.approx(0.4)
    assert not log.completed and log.meta["failsafe_t"] == pytest.approx(0.4)
    assert log.meta["failsafe"] == "tracking_lost"
    # vertical descent from where tracking was lost, down to the feet on the floor (z = 0)
    start = log.position[np.searchsorted(log.t, 0.4)]
    np.testing.assert_allclose(log.position[-1, :2], start[:2], atol=0.02)
    assert log.position[-1, 2] < 0.035
    assert log.t[-1] == pytest.approx(log.events[-1]["t"]) and log.t[-1] > 0.4 + 0.5 + 0.75
    np.testing.assert_allclose(log.target, short_plan.reference.position(log.t))
    log.save(tmp_path / "lost.npz")
    back = load_flight_log(tmp_path / "lost.npz")
    np.testing.assert_array_equal(back.position, log.position)
    assert back.events == log.events and back.meta["failsafe_t"] == log.meta["failsafe_t"]


def test_leaving_the_geofence_in_flight_lands(scenario1_flow, short_plan):
    _, pos = short_plan.trajectory.sample(0.005)
    tight = dataclasses.replace(short_plan, corridor=Box(tuple(pos.min(0) - 0.005), tuple(pos.max(0) + 0.005)))
    # in the wind the vehicle strays up to ~0.1 m (the integral starts settled: it leaves after t = 0)
    log = _backend(scenario1_flow, turbulence=False, settle_s=0.2, geofence_margin_m=0.0,
                   landing_speed_m_s=1.0).fly(tight, seed=0)
    kinds = [e["kind"] for e in log.events]
    assert kinds == ["geofence", "landing", "landed"]
    assert "left the geofence" in log.events[0]["detail"]
    assert not log.completed and log.meta["failsafe"] == "geofence" and log.meta["failsafe_t"] > 0
    assert log.position[-1, 2] < 0.035


def test_a_plan_leaving_the_geofence_is_refused_before_anything_flies(scenario1_flow, short_plan, monkeypatch):
    sim = _backend(scenario1_flow, geofence_margin_m=0.0)

    def no_flight(*args, **kwargs):
        raise AssertionError("a vehicle was built for a refused plan")

    monkeypatch.setattr(SimBackend, "_vehicle", no_flight)
    outside = dataclasses.replace(short_plan, corridor=Box((0.5, 0.5, 0.3), (0.9, 2.5, 2.6)))  # the hop ends at x = 1.0
    with pytest.raises(FlightError, match="leaves the geofence.*refusing to fly"):
        sim.fly(outside, seed=0)


def test_a_missing_rotorpy_says_how_to_install_it(scenario1_flow, monkeypatch):
    for name in ("rotorpy", "rotorpy.vehicles", "rotorpy.vehicles.multirotor"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(FlightError, match=r'pip install -e "\.\[flight\]"'):
        _backend(scenario1_flow)


def test_importing_the_flight_stage_does_not_import_rotorpy():
    code = "import sys, windplan.flight; assert 'rotorpy' not in sys.modules, 'rotorpy imported'"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_the_backend_pickles_for_worker_processes(scenario1_flow):
    sim = _backend(scenario1_flow, settle_s=0.3)
    assert pickle.loads(pickle.dumps(sim)).settle_s == 0.3


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"sim_rate_hz": -500.0}, "sim_rate_hz must be > 0, got -500.0"),
        ({"sim_rate_hz": float("nan")}, "sim_rate_hz"),
        ({"log_rate_hz": 0.0}, "log_rate_hz must be > 0, got 0.0"),
        ({"log_rate_hz": 1000.0}, "must not exceed sim_rate_hz"),
        ({"vehicle_radius_m": 0.0}, "vehicle_radius_m"),
        ({"foot_m": -0.01}, "foot_m"),
        ({"position_ki": -1.0}, "position_ki"),
        ({"position_ki": (1.0, 2.0)}, "position_ki"),
        ({"integral_limit_m_s2": float("inf")}, "integral_limit_m_s2"),
        ({"settle_s": -1.0}, "settle_s"),
        ({"geofence_margin_m": float("nan")}, "geofence_margin_m"),
        ({"landing_speed_m_s": 0.0}, "landing_speed_m_s"),
        ({"tracking_lost_at_s": -0.5}, "tracking_lost_at_s"),
        ({"length_scale_m": -1.0}, "length_scale_m"),
    ],
)
def test_bad_options_are_refused(scenario1_flow, options, message):
    with pytest.raises(FlightError, match=message):
        _backend(scenario1_flow, **options)


def test_bad_grids_and_seeds_are_refused(scenario1_flow, short_plan):
    f, occ, dx, o = scenario1_flow.fields, scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin
    bad = f.copy()
    bad[0, 3, 3, 3] = np.nan
    with pytest.raises(FlightError, match="u has 1 non-finite"):
        SimBackend(bad, occ, dx, o)
    with pytest.raises(FlightError, match=r"\(4, nx, ny, nz\)"):
        SimBackend(f[:3], occ, dx, o)
    with pytest.raises(FlightError, match="occupancy must be a boolean"):
        SimBackend(f, occ[:-1], dx, o)
    with pytest.raises(FlightError, match="dx must be"):
        SimBackend(f, occ, -dx, o)
    with pytest.raises(FlightError, match="origin must be"):
        SimBackend(f, occ, dx, (0.0, np.nan, 0.0))
    with pytest.raises(FlightError, match="seed must be an integer >= 0"):
        SimBackend(f, occ, dx, o).fly(short_plan, seed=-1)
