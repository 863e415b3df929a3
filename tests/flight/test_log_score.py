"""Flight logs, the geofence, the null backend and the paper's scores, on real plans of scenario 1."""

import json
from dataclasses import replace

import numpy as np
import pytest

from windplan.flight import FlightError, FlightLog, Geofence, NullBackend, load_flight_log
from windplan.flight.cflib import CflibBackend, CflibOptions
from windplan.flight.score import cumulative, score_flight, summarise
from windplan.geometry import Box
from windplan.planning import evaluate_poly4d


def shifted_piece(plan, index: int, dx_m: float):
    """The plan with one Poly4D piece moved ``dx_m`` along x (its spline unchanged)."""
    pieces = list(plan.poly4d)
    p = pieces[index]
    x = p.x.copy()
    x[0] += np.float32(dx_m)
    pieces[index] = replace(p, x=x)
    return replace(plan, poly4d=pieces)


def test_null_backend_tracks_perfectly_with_the_attitude_flatness_implies(scenario1_plan):
    log = NullBackend(log_rate_hz=50).fly(scenario1_plan, trial=2, seed=7)
    assert log.t[0] == 0 and log.t[-1] == pytest.approx(scenario1_plan.trajectory.duration)
    assert np.allclose(np.diff(log.t)[:-1], 0.02)
    assert np.array_equal(log.position, log.target) and log.completed and log.contacts == 0
    assert log.meta["trial"] == 2 and log.meta["seed"] == 7
    # Turning around the tower banks the vehicle: rates are small but not zero, attitude unit quaternions.
    assert np.allclose(np.linalg.norm(log.attitude, axis=1), 1.0)
    assert 1e-3 < np.abs(log.angular_velocity).max() < 0.5


def test_log_round_trips_through_npz_and_csv(scenario1_plan, tmp_path):
    log = NullBackend().fly(scenario1_plan, trial=0, seed=0)
    log.events.append({"t": 1.0, "kind": "contact", "detail": "building", "position": [1.0, 2.0, 0.8]})
    log.save(tmp_path / "f.npz")
    back = load_flight_log(tmp_path / "f.npz")
    for name in ("t", "position", "velocity", "attitude", "angular_velocity", "target"):
        assert np.array_equal(getattr(back, name), getattr(log, name)), name
    assert back.events == log.events and back.meta == log.meta and back.contacts == 1
    log.save_csv(tmp_path / "f.csv")
    table = np.loadtxt(tmp_path / "f.csv", delimiter=",", skiprows=1)
    assert table.shape == (len(log), 17) and np.allclose(table[:, 1:4], log.position, atol=1e-6)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary left


def test_bad_logs_are_refused(tmp_path):
    n = 4
    good = {"t": np.arange(n), "position": np.zeros((n, 3)), "velocity": np.zeros((n, 3)),
            "attitude": np.tile([0, 0, 0, 1.0], (n, 1)), "angular_velocity": np.zeros((n, 3)), "target": np.zeros((n, 3))}
    with pytest.raises(FlightError, match="position must be"):
        FlightLog(**dict(good, position=np.zeros((n, 2))))
    with pytest.raises(FlightError, match="samples"):
        FlightLog(**dict(good, target=np.zeros((n + 1, 3))))
    with pytest.raises(FlightError, match="event kind"):
        FlightLog(**good, events=[{"t": 0, "kind": "explosion"}])
    with pytest.raises(FlightError, match="does not exist"):
        load_flight_log(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(FlightError, match="not a readable"):
        load_flight_log(tmp_path / "junk.npz")
    FlightLog(**good, meta={"x": 1}).save(tmp_path / "v.npz")
    with np.load(tmp_path / "v.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["header"] = np.array(json.dumps({"format": "windplan.flight_log", "version": 99, "meta": {}, "events": []}))
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(FlightError, match="version 99"):
        load_flight_log(tmp_path / "v99.npz")


def test_geofence_is_the_corridor_grown_and_clipped_to_the_scene(scenario1_plan):
    fence = Geofence.for_plan(scenario1_plan, 0.3)
    assert fence.box.lo == pytest.approx((0.2, 0.2, 0.0)) and fence.box.hi == pytest.approx((3.8, 2.8, 2.9))
    fence.check_plan(scenario1_plan)
    assert Geofence.for_plan(replace(scenario1_plan, corridor=None), 0.3).box.hi == pytest.approx((5.0, 3.0, 3.0))
    with pytest.raises(FlightError, match="margin"):
        Geofence.for_plan(scenario1_plan, -1)


def test_a_plan_leaving_the_geofence_is_refused_before_flying(scenario1_plan):
    narrow = replace(scenario1_plan, corridor=Box((0.5, 0.5, 0.3), (3.5, 1.8, 2.6)))  # the path bends to y = 2.33
    with pytest.raises(FlightError, match=r"leaves the geofence .* by 0\.2\d\d m .*refusing to fly"):
        NullBackend(geofence_margin_m=0.3).fly(narrow, trial=0, seed=0)


def test_the_null_backend_flies_the_pieces_when_the_plan_has_them(scenario1_plan):
    log = NullBackend().fly(scenario1_plan)
    assert log.t[-1] == pytest.approx(sum(p.duration for p in scenario1_plan.poly4d))
    assert np.array_equal(log.target, evaluate_poly4d(scenario1_plan.poly4d, log.t))
    gap = np.linalg.norm(log.target - scenario1_plan.trajectory.position(log.t), axis=1)
    assert 0 < gap.max() < 0.02  # the pieces, not the spline (within the plan's 2 cm tolerance)
    spline = NullBackend().fly(replace(scenario1_plan, poly4d=[]))
    assert np.array_equal(spline.target, scenario1_plan.trajectory.position(spline.t))


@pytest.mark.parametrize("backend", ["null", "sim", "cflib"])
def test_every_backend_refuses_pieces_that_leave_the_geofence(backend, scenario1_plan, scenario1_flow, monkeypatch):
    """Pieces moved 17.7 m away, the spline inside the fence: the same check refuses them in every backend."""
    bad = shifted_piece(scenario1_plan, len(scenario1_plan.poly4d) // 2, 17.7)
    Geofence.for_plan(bad, 0.3).check_plan(replace(bad, poly4d=[]))  # the spline alone passes
    if backend == "null":
        fly = NullBackend(geofence_margin_m=0.3).fly
    elif backend == "sim":
        pytest.importorskip("rotorpy")
        from windplan.flight.sim import SimBackend

        sim = SimBackend(scenario1_flow.fields, scenario1_flow.occupancy, scenario1_flow.dx, scenario1_flow.origin)

        def no_vehicle(*args, **kwargs):
            raise AssertionError("a vehicle was built for a refused plan")

        monkeypatch.setattr(SimBackend, "_vehicle", no_vehicle)
        fly = sim.fly
    else:
        fly = CflibBackend(CflibOptions("radio://0/80/2M/E7E7E7E7E7", dry_run=True)).fly
    with pytest.raises(FlightError, match=r"Poly4D pieces \(what the vehicle flies\) leave the geofence .* by 1[67]\.\d{3} m"):
        fly(bad, trial=0, seed=0)


def test_scores_of_a_perfect_flight_and_of_a_displaced_one(scenario1_plan, scenario1_flow):
    challenge = scenario1_flow.challenge()
    perfect = NullBackend().fly(scenario1_plan, trial=0, seed=0)
    s = score_flight(perfect, challenge, scenario1_flow.dx, scenario1_flow.origin)
    assert s["mean_displacement_m"] == 0 and s["contacts"] == 0 and s["completed"]
    # The accumulated challenge is the line integral of F along the path: between min F x length and max F x length.
    length = np.linalg.norm(np.diff(perfect.position, axis=0), axis=1).sum()
    finite = challenge[np.isfinite(challenge)]
    assert finite.min() * length < s["accumulated_challenge"] < finite.max() * length
    assert s["accumulated_challenge"] == pytest.approx(scenario1_plan.costs["trajectory"], rel=0.05)
    shifted = FlightLog(perfect.t, perfect.position + [0.0, 0.05, 0.0], perfect.velocity, perfect.attitude,
                        perfect.angular_velocity * 2, perfect.target, meta={"trial": 1, "completed": True})
    d = score_flight(shifted, challenge, scenario1_flow.dx, scenario1_flow.origin)
    assert d["mean_displacement_m"] == pytest.approx(0.05)
    assert d["mean_angular_velocity_rad_s"] == pytest.approx(2 * s["mean_angular_velocity_rad_s"])
    curves = cumulative(shifted, challenge, scenario1_flow.dx, scenario1_flow.origin)
    assert curves["displacement"][-1] == pytest.approx(0.05 * perfect.t[-1])
    assert np.all(np.diff(curves["challenge"]) >= 0) and curves["challenge"][-1] == pytest.approx(d["accumulated_challenge"])
    summary = summarise([s, d])
    assert summary["mean_displacement_m"] == pytest.approx(0.025) and summary["trials"] == 2 == summary["completed"]
    assert summary["mean_displacement_m_std"] == pytest.approx(np.std([0, 0.05], ddof=1))


def test_a_sample_inside_a_building_counts_as_the_worst_fluid_cell(scenario1_plan, scenario1_flow):
    challenge = scenario1_flow.challenge()
    log = NullBackend().fly(scenario1_plan, trial=0, seed=0)
    tower = np.array([1.4, 1.8, 0.5])  # inside the tower's base block
    log.position[100:110] = tower
    s = score_flight(log, challenge, scenario1_flow.dx, scenario1_flow.origin)
    assert s["samples_in_buildings"] == 10 and np.isfinite(s["accumulated_challenge"])
    with pytest.raises(FlightError, match="at least two"):
        score_flight(FlightLog(log.t[:1], log.position[:1], log.velocity[:1], log.attitude[:1],
                               log.angular_velocity[:1], log.target[:1]), challenge, 0.125, np.zeros(3))
