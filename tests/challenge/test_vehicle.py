"""The vehicle-aware challenge: its vehicle model against rotorpy, its loop physics, its fields and its files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import signal

from windplan.challenge.turbulence import ESCUDIER_CAP, KAPPA
from windplan.challenge.vehicle import (
    Calibration,
    VehicleCoefficients,
    VehicleModel,
    check_challenge_name,
    load_calibration,
    vehicle_challenge,
)
from windplan.conventions import GRAVITY
from windplan.planning import path_cost

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.mark.parametrize("name, module", [("crazyflie_brushless", "crazyfliebrushless_params"),
                                          ("crazyflie_2", "crazyflie_params"),
                                          ("px4_sihsim_quadx", "px4_sihsim_quadx_params")])
def test_every_conf_vehicle_is_its_rotorpy_airframe_with_rotorpy_s_position_gains(name, module):
    pytest.importorskip("rotorpy")
    import importlib

    from rotorpy.controllers.quadrotor_control import SE3Control

    params = dict(importlib.import_module(f"rotorpy.vehicles.{module}").quad_params)
    control = SE3Control(params)
    conf = VehicleModel.from_dict(yaml.safe_load((CONF / "vehicle" / f"{name}.yaml").read_text()))
    if name == "px4_sihsim_quadx":  # PX4 SIH's first-order drag SIH_KDV = 1 N/(m/s), as rotor drag at hover
        hover = math.sqrt(params["mass"] * GRAVITY / (params["num_rotors"] * params["k_eta"]))
        params["k_d"] = params["k_z"] = 1.0 / (params["num_rotors"] * hover)
    expected = VehicleModel.from_rotorpy(params, name, kp=tuple(control.kp_pos), kd=tuple(control.kd_pos),
                                         radius_m=conf.radius_m, foot_m=conf.foot_m,
                                         integral_limit_m_s2=conf.integral_limit_m_s2, max_tilt_deg=conf.max_tilt_deg)
    got, want = conf.as_dict(), expected.as_dict()
    assert got.keys() == want.keys() and got.pop("name") == want.pop("name")
    assert got.pop("max_tilt_deg") == want.pop("max_tilt_deg") == (45.0 if name == "px4_sihsim_quadx" else None)
    differ = [k for k in got if not np.allclose(np.asarray(got[k], float), np.asarray(want[k], float), rtol=1e-12, atol=0)]
    assert differ == []
    assert (control.kp_att, control.kd_att) == (conf.kp_att, conf.kd_att)
    params_back = conf.multirotor_params()
    if name == "px4_sihsim_quadx":
        np.testing.assert_allclose(conf.drag_rate, 1.0, rtol=1e-12)  # SIH_KDV / SIH_MASS on every axis
    for key in ("mass", "k_eta", "k_d", "k_z", "k_h", "c_Dx", "tau_m", "rotor_speed_max", "Ixx", "Izz"):
        assert params_back[key] == pytest.approx(params[key], rel=1e-12)
    np.testing.assert_allclose(np.stack(list(params_back["rotor_pos"].values())),
                               np.stack(list(params["rotor_pos"].values())), rtol=1e-12)


def test_the_default_vehicle_is_the_brushless_conf_entry():
    assert VehicleModel() == VehicleModel.from_dict(yaml.safe_load((CONF / "vehicle" / "crazyflie_brushless.yaml")
                                                                   .read_text()))


def test_a_perturbed_vehicle_scales_mass_inertia_and_every_drag_and_refuses_the_unphysical():
    px4 = VehicleModel.from_dict(yaml.safe_load((CONF / "vehicle" / "px4_sihsim_quadx.yaml").read_text()))
    heavy = px4.perturbed(mass=1.1, drag=0.7)
    assert heavy.mass_kg == pytest.approx(1.1) and heavy.inertia_kg_m2 == pytest.approx((0.0275, 0.0275, 0.033))
    assert heavy.parasitic_drag == pytest.approx((0.007,) * 3) and heavy.thrust_coefficient == px4.thrust_coefficient
    assert heavy.rotor_drag == pytest.approx(0.7 * px4.rotor_drag)
    cf = VehicleModel().perturbed(drag=1.3)
    assert (cf.rotor_drag, cf.inflow_drag) == pytest.approx((1.3 * 5.09e-06, 1.3 * 1.19e-05))
    assert VehicleModel().perturbed() is not None and VehicleModel().perturbed() == VehicleModel()
    for kwargs, message in (({"mass": 0.0}, "mass perturbation .* must be > 0"),
                            ({"mass": float("nan")}, "mass perturbation .* must be finite"),
                            ({"drag": -0.3}, "drag perturbation .* must be >= 0"),
                            ({"mass": 4.0}, "cannot fly: its rotors at full speed lift")):
        with pytest.raises(ValueError, match=message):
            VehicleModel().perturbed(**kwargs)


def test_drag_and_lift_rates_are_rotorpy_s_wrench_at_hover():
    pytest.importorskip("rotorpy")
    from rotorpy.vehicles.crazyfliebrushless_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    m = VehicleModel()
    vehicle = Multirotor(quad_params, aero=True)
    omega = np.full(4, m.hover_rotor_speed)
    thrust = m.mass_kg * GRAVITY
    for airspeed, expected in (((-1.0, 0.0, 0.0), (m.drag_rate[0], 0.0, m.lift_rate)),
                               ((0.0, 0.0, -1.0), (0.0, 0.0, m.drag_rate[2])),
                               ((-3.0, -4.0, 0.0), (3 * m.drag_rate[0], 4 * m.drag_rate[1], 25 * m.lift_rate))):
        force, _ = vehicle.compute_body_wrench(np.zeros(3), omega, np.asarray(airspeed))  # wind = -airspeed at rest
        np.testing.assert_allclose((force - [0, 0, thrust]) / m.mass_kg, expected, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m.disturbance(-np.asarray(airspeed)), expected, rtol=1e-9, atol=1e-12)


def test_a_disturbance_step_costs_its_size_over_ki_and_the_kernel_spread_is_its_std():
    m = VehicleModel()
    t = np.linspace(0.0, 40.0, 40001)
    for axis, poly in enumerate(m.loop_polynomials()):
        closed = signal.lti([1.0, 0.0], poly)  # e = s a / P(s)
        _, e, _ = signal.lsim(closed, np.where(t > 1.0, 2.0, 0.0), t)  # a step of 2 m/s^2
        assert np.trapezoid(e, t) == pytest.approx(2.0 * m.error_per_change()[axis], rel=1e-3)
        _, k = signal.impulse(signal.lti([1.0], poly), T=t)
        mean = np.trapezoid(t * k, t) / np.trapezoid(k, t)
        var = np.trapezoid((t - mean) ** 2 * k, t) / np.trapezoid(k, t)
        assert math.sqrt(var) == pytest.approx(m.loop_spread_s()[axis], rel=1e-3)


def test_the_gust_gain_is_the_rms_error_of_simulated_ou_gusts():
    m = VehicleModel()
    rng = np.random.default_rng(5)
    dt, n, tau = 0.002, 400_000, 0.2
    a = math.exp(-dt / tau)
    noise = rng.standard_normal(n) * math.sqrt(1 - a * a)
    z = signal.lfilter([1.0], [1.0, -a], noise)  # unit-variance OU gusts [m/s]
    t = np.arange(n) * dt
    poly = m.loop_polynomials()[0]
    _, e, _ = signal.lsim(signal.lti([m.drag_rate[0], 0.0], poly), z, t)
    assert np.std(e[n // 10:]) == pytest.approx(float(m.gust_response(np.array(tau))[0] * m.drag_rate[0]), rel=0.05)


def test_the_gust_rate_is_the_derivative_of_the_disturbance():
    px4 = VehicleModel.from_dict(yaml.safe_load((CONF / "vehicle" / "px4_sihsim_quadx.yaml").read_text()))
    for m in (VehicleModel(), px4):
        u = np.array([3.0, -4.0, 0.5])
        numeric = [(m.disturbance(u + h)[i] - m.disturbance(u - h)[i]) / 2e-6 for i, h in enumerate(np.eye(3) * 1e-6)]
        rate = m.gust_rate(u)
        np.testing.assert_allclose(rate[:2], numeric[:2], rtol=1e-6)  # z adds the lift's cross terms, not along z
        assert rate[2] == pytest.approx(numeric[2], rel=1e-6)


def _uniform_case(shape=(20, 8, 8), wind=(4.0, 0.0, 0.0)):
    occ = np.zeros(shape, bool)
    occ[8:11, :3, :4] = True
    u = np.zeros((3, *shape))
    u[:, ~occ] = np.asarray(wind)[:, None]
    return u, np.zeros(shape), occ


def test_a_uniform_wind_costs_nothing_but_time_and_walls_do_not_leak_into_the_air():
    u, k, occ = _uniform_case()
    m = VehicleModel()
    vc = vehicle_challenge(u, k, occ, 0.125, m, VehicleCoefficients(time_weight_m=0.1), 0.5)
    fluid = ~occ
    assert np.isinf(vc.cost[occ]).all() and np.allclose(vc.cost[fluid], 0.1 / 0.5)  # no gusts, no contact weight
    # normalised smoothing: the disturbance beside the block is the free stream's, not pulled to the block's zero
    expected = np.broadcast_to(m.disturbance(np.array([4.0, 0, 0])), (int(fluid.sum()), 3))
    np.testing.assert_allclose(vc.terms["disturbance"][:, fluid].T, expected, atol=1e-9)
    assert np.ptp(vc.variation[:, fluid], axis=1).max() < 1e-9


def test_a_wind_step_costs_beta_times_the_disturbance_change_over_ki_along_a_path():
    shape = (40, 4, 4)
    occ = np.zeros(shape, bool)
    u = np.zeros((3, *shape))
    u[0, 20:] = 3.0  # a 3 m/s step along x half-way: drag D_h 3 m/s along x, lift L (3 m/s)^2 up
    m = VehicleModel()
    jump_x, jump_z = m.drag_rate[0] * 3.0 / m.ki[0], m.lift_rate * 9.0 / m.ki[2]
    cells = np.array([[i, 2, 2] for i in range(40)])
    for beta in (1.0, 0.4):
        for smoothing in (0.0, 1.0):
            c = VehicleCoefficients(wind_change=beta, smoothing=smoothing, time_weight_m=0.05)
            vc = vehicle_challenge(u, np.zeros(shape), occ, 0.125, m, c, 0.5)
            jump = path_cost(vc.cost, cells, dx=0.125, variation=vc.variation) - path_cost(vc.cost, cells, dx=0.125)
            if smoothing == 0:  # one step between two cells
                assert jump == pytest.approx(beta * math.hypot(jump_x, jump_z), rel=1e-9)
            else:  # spread over a few cells, the two components on their own loop time scales
                assert beta * math.hypot(jump_x, jump_z) - 1e-9 <= jump <= beta * (jump_x + jump_z)
                assert np.count_nonzero(np.abs(np.diff(vc.variation[0, :, 2, 2])) > 1e-6) > 4


def test_gust_and_contact_terms_are_their_closed_forms_beside_a_wall():
    # A wall filling x < 3 dx, a uniform 4 m/s wind and uniform TKE in the air: the distance to the wall is
    # (i - 2.5) dx, the height (k + 0.5) dx, so both terms are known cell by cell (module docstring).
    dx, shape, k0, v = 0.125, (24, 6, 16), 0.5, 0.5
    occ = np.zeros(shape, bool)
    occ[:3] = True
    u = np.zeros((3, *shape))
    u[0, ~occ] = 4.0
    k = np.where(occ, 0.0, k0)
    m = VehicleModel()
    c = VehicleCoefficients(time_weight_m=0.1, gust=0.7, contact_weight_m_s=2.0, contact_width_m=0.1)
    vc = vehicle_challenge(u, k, occ, dx, m, c, v)
    i, kz = np.meshgrid(np.arange(3, shape[0]), np.arange(shape[2]), indexing="ij")
    wall, height = (i - 2.5) * dx, (kz + 0.5) * dx
    clearance = np.maximum(np.minimum(wall - m.radius_m, height - m.foot_m), 0.0)
    contact = c.contact_weight_m_s * np.exp(-0.5 * (clearance / c.contact_width_m) ** 2) / v
    length = np.minimum(KAPPA * np.maximum(np.minimum(height, wall), dx / 2), ESCUDIER_CAP * shape[2] * dx)
    tau = length / math.sqrt(4.0**2 + 2 * k0)  # Taylor: the eddy passes at the rms advection speed
    gust = c.gust * np.linalg.norm(m.gust_response(tau) * m.drag_rate[:, None, None], axis=0) * math.sqrt(2 * k0 / 3) / v
    for j in range(shape[1]):  # nothing varies across the wind
        np.testing.assert_allclose(vc.terms["contact"][3:, j, :], contact, rtol=1e-6, atol=1e-15)
        np.testing.assert_allclose(vc.terms["gust"][3:, j, :], gust, rtol=1e-6)
    assert contact[0, 0] == pytest.approx(2.0 / v) and contact.min() < 1e-10  # at the wall's foot / far above
    np.testing.assert_allclose(vc.cost[~occ], (0.1 / v + vc.terms["gust"] + vc.terms["contact"])[~occ], rtol=1e-12)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"mass_kg": 0.0}, "mass_kg must be > 0, got 0.0"),
        ({"mass_kg": -0.03}, "mass_kg must be > 0, got -0.03"),
        ({"rotor_drag": -1e-6}, "rotor_drag must be >= 0, got -1e-06"),
        ({"rotor_speed_max": 1000.0}, "cannot fly: its rotors at full speed lift 0.162 N"),
        ({"rotor_directions": (1, 1, 0, -1)}, r"rotor_directions must be 4 signs \+1 or -1"),
        ({"num_rotors": 6}, "4 rotor positions for num_rotors = 6"),
        ({"inflow_drag": -1e-6}, "inflow_drag must be >= 0, got -1e-06"),
        ({"ki": (4.0, 0.0, 8.0)}, r"ki \(the position loop's bandwidth, x, y, z\) must be a finite number > 0 or three of them, got \(4.0, 0.0"),
        ({"kp": -1.0}, r"kp \(the position loop's bandwidth"),
        ({"ki": (40.0, 40.0, 8.0)}, "position loop is unstable on x"),
        ({"num_rotors": 0}, "num_rotors must be >= 1, got 0"),
        ({"inertia_kg_m2": (1e-5, 0.0, 1e-5)}, r"inertia_kg_m2 \(x, y, z\) must be"),
    ],
)
def test_a_bad_vehicle_is_a_clear_one_line_error(change, message):
    with pytest.raises(ValueError, match=message) as info:
        VehicleModel(**change)
    assert "\n" not in str(info.value)


def test_bad_coefficients_names_and_unknown_vehicle_keys():
    with pytest.raises(ValueError, match="time_weight_m must be > 0, got 0.0"):
        VehicleCoefficients(time_weight_m=0.0)
    with pytest.raises(ValueError, match="wind_change must be >= 0, got -1.0"):
        VehicleCoefficients(wind_change=-1.0)
    with pytest.raises(ValueError, match=r"unknown challenge 'tke'; choose one of \['paper', 'vehicle', 'auto'\]"):
        check_challenge_name("tke")
    with pytest.raises(ValueError, match=r"unknown vehicle parameters \['wingspan'\]"):
        VehicleModel.from_dict({"wingspan": 1.0})
    u, k, occ = _uniform_case()
    with pytest.raises(ValueError, match="speed must be > 0, got 0.0"):
        vehicle_challenge(u, k, occ, 0.125, VehicleModel(), VehicleCoefficients(), 0.0)


def test_calibration_files_round_trip_and_refuse_another_vehicle(tmp_path):
    cal = Calibration(VehicleModel(), VehicleCoefficients(wind_change=0.6, time_weight_m=0.08), {"scenes": ["a"]})
    cal.save(tmp_path / "c.json")
    back = load_calibration(tmp_path / "c.json", VehicleModel())
    assert back == cal and [p.name for p in tmp_path.iterdir()] == ["c.json"]
    with pytest.raises(ValueError, match=r"fitted for another vehicle \(differs in \['mass_kg'\]\)"):
        load_calibration(tmp_path / "c.json", VehicleModel(mass_kg=0.05))
    with pytest.raises(ValueError, match="no vehicle calibration at .*flight_study.py calibrate"):
        load_calibration(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="not readable JSON"):
        load_calibration(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"format": "windplan.plan", "version": 1}')
    with pytest.raises(ValueError, match="is not a windplan.vehicle-calibration version 1 file"):
        load_calibration(tmp_path / "other.json")


def test_the_shipped_calibration_is_for_the_default_vehicle():
    root = Path(__file__).resolve().parents[2]
    cal = load_calibration(root / "data" / "calibration" / "crazyflie_brushless.json", VehicleModel())
    assert cal.provenance
