"""Tests of the plants in vehicle_sil.dynamics (ideal eq. sys2, and rotors)."""
from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest

from configs.schema import load_config
from vehicle_sil.dynamics import (IdealPlant, Mixer, RotorPlant, allocation_inverse,
                                  allocation_matrix, ideal_derivative, make_plant,
                                  rk4_step, rotation_from_quat, rotor_derivative)

DT = 0.002


@pytest.fixture(scope="module")
def cfg():
    return load_config()


def ideal(cfg, tau=None, p0=(0.0, 0.0, 0.0), yaw0=0.0):
    return IdealPlant(replace(cfg.ideal, tau=tau), cfg.vehicle, cfg.control.gravity, p0, yaw0)


def rotors(cfg, p0=(0.0, 0.0, 0.0), yaw0=0.0, **vehicle):
    return RotorPlant(replace(cfg.vehicle, **vehicle), cfg.control.gravity, p0, yaw0)


def run(plant, n, u_cmd, alpha=(0.0, 0.0, 0.0), f_ext=(0.0, 0.0, 0.0)):
    for _ in range(n):
        plant.step(DT, u_cmd, alpha, f_ext)


def forward(f, vehicle):
    """(T, tau_x, tau_y, tau_z) of rotor thrusts f, by the allocation matrix."""
    A = np.array(allocation_matrix(vehicle.arm_length, vehicle.thrust_coefficient,
                                   vehicle.drag_torque_coefficient))
    return A @ np.array(f)


# ------------------------------------------------------------ both plants ---

@pytest.mark.parametrize("kind", ["ideal", "ideal_lag", "rotors"])
def test_hover_is_equilibrium(cfg, kind):
    p0 = (1.0, -2.0, 3.0)
    plant = {"ideal": lambda: ideal(cfg, None, p0, 0.7),
             "ideal_lag": lambda: ideal(cfg, 10.0, p0, 0.7),
             "rotors": lambda: rotors(cfg, p0, 0.7)}[kind]()
    g = cfg.control.gravity
    assert plant.u == pytest.approx(g, rel=1e-12)
    run(plant, 1000, g)                                   # 2 s
    drift = max(abs(a - b) for a, b in zip(plant.p_w, p0))
    assert drift < 1e-9
    assert max(abs(w) for w in plant.omega_b) < 1e-9
    assert not plant.saturated
    assert plant.achieved_u == pytest.approx(g, rel=1e-12)
    # accelerometer in hover reads +g along body z
    assert plant.specific_force_b == pytest.approx((0.0, 0.0, g), abs=1e-9)


@pytest.mark.parametrize("plant_name", ["ideal", "rotors"])
def test_yaw0_sets_heading_and_factory(cfg, plant_name):
    c = replace(cfg, plant=plant_name, trajectory=replace(cfg.trajectory, start=(1.0, 2.0, 3.0, 2.0)))
    plant = make_plant(c)
    assert isinstance(plant, IdealPlant if plant_name == "ideal" else RotorPlant)
    R = plant.R_wb
    assert (R[0], R[3], R[6]) == pytest.approx((math.cos(2.0), math.sin(2.0), 0.0), abs=1e-15)
    assert (R[2], R[5], R[8]) == pytest.approx((0.0, 0.0, 1.0), abs=1e-15)
    assert plant.p_w == (1.0, 2.0, 3.0)
    assert plant.v_w == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("make", [lambda c: ideal(c, 5.0), lambda c: rotors(c)])
def test_quaternion_unit_and_deterministic(cfg, make):
    plants = [make(cfg), make(cfg)]
    for p in plants:
        for k in range(600):
            p.step(DT, 9.0 + math.sin(0.01 * k), (3.0 * math.cos(0.02 * k), 2.0, -1.5),
                   (0.1, -0.2, 0.05))
            q = p.q_wb
            assert abs(math.fsum(c * c for c in q) - 1.0) < 1e-14
    assert plants[0].state_tuple() == plants[1].state_tuple()
    assert all(type(v) is float for v in plants[0].state_tuple())
    R = np.array(plants[0].R_wb).reshape(3, 3)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)


def test_rotation_matches_quaternion_product(cfg):
    """R_wb from q_wb agrees with q (x) v (x) q* (body -> world)."""
    p = ideal(cfg)
    run(p, 200, 9.81, (2.0, -1.0, 3.0))
    qw, qx, qy, qz = p.q_wb
    v = np.array([0.3, -0.7, 1.1])
    qv = np.array([qx, qy, qz])
    rot = v + 2.0 * qw * np.cross(qv, v) + 2.0 * np.cross(qv, np.cross(qv, v))
    assert np.allclose(np.array(p.R_wb).reshape(3, 3) @ v, rot, atol=1e-14)


# ----------------------------------------------------------- ideal plant ---

def test_free_fall(cfg):
    p = ideal(cfg, None, (0.0, 0.0, 10.0))
    g = cfg.control.gravity
    run(p, 500, 0.0)
    t = 500 * DT
    assert p.p_w[2] == pytest.approx(10.0 - 0.5 * g * t * t, abs=1e-10)
    assert p.v_w[2] == pytest.approx(-g * t, abs=1e-10)
    assert p.specific_force_b == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


def test_constant_alpha_gives_linear_rate(cfg):
    p = ideal(cfg)
    alpha = 3.0
    for k in range(1, 401):
        p.step(DT, cfg.control.gravity, (alpha, 0.0, 0.0))
        assert p.omega_b[0] == pytest.approx(alpha * k * DT, rel=1e-13, abs=1e-15)
    assert p.omega_b[1:] == (0.0, 0.0)
    # rolled about body x by alpha t^2 / 2: body z tilts toward -y world
    phi = 0.5 * alpha * (400 * DT) ** 2
    R = p.R_wb
    assert (R[2], R[5], R[8]) == pytest.approx((0.0, -math.sin(phi), math.cos(phi)), abs=1e-9)


def test_thrust_lag_first_order(cfg):
    tau = 10.0
    g = cfg.control.gravity
    p = ideal(cfg, tau)
    for k in range(1, 201):
        p.step(DT, g + 1.0, (0.0, 0.0, 0.0))
        assert p.u == pytest.approx(g + 1.0 - math.exp(-tau * k * DT), abs=1e-9)
    # and without lag, u is the command at once
    q = ideal(cfg, None)
    q.step(DT, g + 1.0, (0.0, 0.0, 0.0))
    assert q.u == g + 1.0


def test_external_force_uses_nominal_mass(cfg):
    p = ideal(cfg)
    f = (0.65, 0.0, 0.0)
    run(p, 100, cfg.control.gravity, f_ext=f)
    a = f[0] / cfg.vehicle.mass
    t = 100 * DT
    assert p.p_w[0] == pytest.approx(0.5 * a * t * t, rel=1e-12)
    assert p.specific_force_b == pytest.approx((a, 0.0, cfg.control.gravity), rel=1e-12)


def test_rk4_fourth_order():
    """A rotating, accelerating trajectory with thrust lag: halving dt cuts the error ~16x."""
    x0 = (0.1, 0.2, 0.3, 1.0, -0.5, 0.2, 1.0, 0.0, 0.0, 0.0, 1.5, -1.0, 2.0, 8.0)
    cmd = (12.0, 2.0, -3.0, 1.0, 0.3, -0.1, 0.2)
    params = (9.81, 5.0)

    def integrate(h, T=1.0):
        x = x0
        for _ in range(round(T / h)):
            x = rk4_step(ideal_derivative, x, cmd, params, h)
        return np.array(x)

    ref = integrate(1.0 / 1600)
    e1 = np.max(np.abs(integrate(1.0 / 25) - ref))
    e2 = np.max(np.abs(integrate(1.0 / 50) - ref))
    assert e1 > 1e-9                                   # the test has something to measure
    assert 12.0 < e1 / e2 < 20.0


def test_rk4_fourth_order_rotor_plant(cfg):
    v = cfg.vehicle
    p = RotorPlant(v, cfg.control.gravity)
    params = p.params
    x0 = list(p.state_tuple())
    x0[10:13] = (2.0, -1.0, 3.0)
    x0 = tuple(x0)
    cmd = (900.0, 500.0, 800.0, 600.0, 0.1, 0.0, -0.2)

    def integrate(h, T=0.2):
        x = x0
        for _ in range(round(T / h)):
            x = rk4_step(rotor_derivative, x, cmd, params, h)
        return np.array(x)

    ref = integrate(0.2 / 3200)
    e1 = np.max(np.abs(integrate(0.2 / 40) - ref))
    e2 = np.max(np.abs(integrate(0.2 / 80) - ref))
    assert e1 > 1e-9
    assert 12.0 < e1 / e2 < 20.0


# ----------------------------------------------------------- rotor plant ---

def test_thrust_to_weight_about_5(cfg):
    p = rotors(cfg)
    tw = p.thrust_max / (cfg.vehicle.mass * cfg.control.gravity)
    assert 4.8 < tw < 5.2


def test_allocation_inverse_exact(cfg):
    v = cfg.vehicle
    A = np.array(allocation_matrix(v.arm_length, v.thrust_coefficient, v.drag_torque_coefficient))
    M = np.array(allocation_inverse(v.arm_length, v.thrust_coefficient, v.drag_torque_coefficient))
    assert np.allclose(A @ M, np.eye(4), atol=1e-12)
    assert np.allclose(M, np.linalg.inv(A), rtol=1e-12)


def test_mixer_reproduces_thrust_and_torque_unsaturated(cfg):
    """Unsaturated, the rotor plant's own physics with the rotors settled at
    the mixer's commands yields exactly the commanded u and alpha."""
    v = cfg.vehicle
    p = rotors(cfg)
    rng = random.Random(3)
    for _ in range(200):
        u_cmd = rng.uniform(8.0, 20.0)
        alpha = (rng.uniform(-20.0, 20.0), rng.uniform(-20.0, 20.0), rng.uniform(-3.0, 3.0))
        omega = tuple(rng.uniform(-3.0, 3.0) for _ in range(3))
        f, sat = p.mixer.thrusts(u_cmd, *alpha, *omega)
        assert not sat
        w = p.mixer.speeds(f)
        x = (0.0,) * 6 + (1.0, 0.0, 0.0, 0.0) + omega + w
        xd = rotor_derivative(x, w + (0.0, 0.0, 0.0), p.params)
        assert xd[5] + cfg.control.gravity == pytest.approx(u_cmd, rel=1e-12)
        assert xd[10:13] == pytest.approx(alpha, rel=1e-9, abs=1e-9)
        T, tx, ty, tz = forward(f, v)
        assert T == pytest.approx(v.mass * u_cmd, rel=1e-12)
        assert xd[13:17] == (0.0, 0.0, 0.0, 0.0)


def test_drag_torques_cancel_and_spin_sign(cfg):
    """Equal rotor speeds: no torque. Speeding up the CW rotors (1, 3) yaws
    the body positively (reaction torque of the CCW-dominant drag)."""
    p = rotors(cfg)
    x = list(p.state_tuple())
    xd = rotor_derivative(x, tuple(x[13:17]) + (0.0, 0.0, 0.0), p.params)
    assert xd[10:13] == (0.0, 0.0, 0.0)
    x[14] += 50.0
    x[16] += 50.0
    xd = rotor_derivative(x, tuple(x[13:17]) + (0.0, 0.0, 0.0), p.params)
    assert xd[12] > 0.0 and xd[10] == 0.0 and xd[11] == 0.0
    # rotor 0 (front-left) faster alone: roll right-side-down (+x torque), pitch nose down (-y)
    x = list(p.state_tuple())
    x[13] += 50.0
    xd = rotor_derivative(x, tuple(x[13:17]) + (0.0, 0.0, 0.0), p.params)
    assert xd[10] > 0.0 and xd[11] < 0.0


@pytest.mark.parametrize("yaw_first", [True, False])
def test_rotor_thrusts_bounded_under_extreme_commands(cfg, yaw_first):
    m = Mixer(replace(cfg.vehicle, yaw_first_desaturation=yaw_first))
    rng = random.Random(7)
    for _ in range(2000):
        u_cmd = rng.uniform(-100.0, 300.0)
        alpha = tuple(rng.uniform(-1e4, 1e4) for _ in range(3))
        omega = tuple(rng.uniform(-50.0, 50.0) for _ in range(3))
        f, sat = m.thrusts(u_cmd, *alpha, *omega)
        assert all(0.0 <= fi <= m.f_max for fi in f)
        w = m.speeds(f)
        assert all(0.0 <= wi <= m.w_max for wi in w)
        if u_cmd < 0.0 or u_cmd * m.mass > 4.0 * m.f_max:
            assert sat
    p = rotors(cfg, yaw_first_desaturation=yaw_first)
    for k in range(300):
        p.step(DT, 300.0 * (-1) ** (k // 50), (1e4 * (-1) ** k, -1e4, 1e4), (0.0, 0.0, 0.0))
        assert all(0.0 <= w <= cfg.vehicle.rotor_speed_max * (1 + 1e-12) for w in p.rotor_speeds)
        assert 0.0 <= p.achieved_u <= p.thrust_max / cfg.vehicle.mass * (1 + 1e-12)
        assert p.saturated


def test_yaw_first_desaturation_keeps_roll_and_thrust(cfg):
    v = cfg.vehicle
    g = cfg.control.gravity
    alpha = (40.0, 0.0, 5000.0)          # extreme yaw, moderate roll
    m = Mixer(v)
    f, sat = m.thrusts(g, *alpha, 0.0, 0.0, 0.0)
    assert sat
    T, tx, ty, tz = forward(f, v)
    jx, jy, jz = v.inertia
    assert T == pytest.approx(v.mass * g, rel=1e-12)
    assert tx == pytest.approx(jx * alpha[0], rel=1e-9)
    assert ty == pytest.approx(0.0, abs=1e-12)
    assert 0.0 < tz < jz * alpha[2]                    # yaw reduced, same sign
    assert max(f) == pytest.approx(m.f_max, rel=1e-12) or min(f) == pytest.approx(0.0, abs=1e-12)
    # the plant reports the thrust it commanded and flags the saturation
    p = rotors(cfg)
    p.step(DT, g, alpha)
    assert p.saturated and p.achieved_u == pytest.approx(g, rel=1e-12)
    assert p.achieved_alpha_b[0] == pytest.approx(alpha[0], rel=1e-9)
    # plain clipping instead loses the roll torque
    m2 = Mixer(replace(v, yaw_first_desaturation=False))
    f2, sat2 = m2.thrusts(g, *alpha, 0.0, 0.0, 0.0)
    assert sat2
    assert abs(forward(f2, v)[1] - jx * alpha[0]) > 1e-3 * jx * alpha[0]


def test_saturation_reports_achieved_thrust(cfg):
    p = rotors(cfg)
    u_big = 2.0 * p.thrust_max / cfg.vehicle.mass
    p.step(DT, u_big, (0.0, 0.0, 0.0))
    assert p.saturated
    assert p.achieved_u == pytest.approx(p.thrust_max / cfg.vehicle.mass, rel=1e-12)
    assert p.rotor_speed_cmd == pytest.approx((cfg.vehicle.rotor_speed_max,) * 4, rel=1e-12)


def test_rotor_speed_lag_time_constant(cfg):
    v = cfg.vehicle
    g = cfg.control.gravity
    p = rotors(cfg)
    w0 = p.rotor_speeds[0]
    n = round(v.rotor_time_constant / DT)
    for _ in range(n):
        p.step(DT, 2.0 * g, (0.0, 0.0, 0.0))
    w_cmd = p.rotor_speed_cmd[0]
    assert w_cmd == pytest.approx(math.sqrt(2.0) * w0, rel=1e-12)
    frac = (p.rotor_speeds[0] - w0) / (w_cmd - w0)
    assert frac == pytest.approx(1.0 - math.exp(-1.0), abs=1e-6)
    assert not p.saturated and p.achieved_u == pytest.approx(2.0 * g, rel=1e-12)
    assert g < p.u < 2.0 * g


def test_rotor_alpha_step_approaches_command(cfg):
    g = cfg.control.gravity
    alpha = (20.0, 0.0, 0.0)
    p = rotors(cfg)
    n = round(5 * cfg.vehicle.rotor_time_constant / DT)
    rates = []
    for _ in range(n + 1):
        w_before = p.omega_b[0]
        p.step(DT, g, alpha)
        rates.append((p.omega_b[0] - w_before) / DT)
    assert rates[0] < 0.2 * alpha[0]                   # the rotor lag shows at first
    assert rates[-1] == pytest.approx(alpha[0], rel=0.02)
    assert abs(p.omega_b[1]) < 1e-9 and abs(p.omega_b[2]) < 1e-9


def test_specific_force_rotor_plant(cfg):
    p = rotors(cfg, yaw0=0.4)
    f = (0.2, -0.1, 0.3)
    p.step(DT, 12.0, (5.0, -3.0, 1.0), f)
    R = np.array(p.R_wb).reshape(3, 3)
    expect = np.array([0.0, 0.0, p.u]) + R.T @ np.array(f) / cfg.vehicle.mass
    assert np.allclose(p.specific_force_b, expect, atol=1e-14)
    # and the world acceleration is R (specific force) + g
    xd = rotor_derivative(p.state_tuple(), p.rotor_speed_cmd + tuple(np.array(f) / cfg.vehicle.mass),
                          p.params)
    assert np.allclose(xd[3:6], R @ expect + np.array([0.0, 0.0, -cfg.control.gravity]), atol=1e-12)


def test_step_rejects_bad_dt(cfg):
    for p in (ideal(cfg), rotors(cfg)):
        with pytest.raises(ValueError):
            p.step(0.0, 9.81, (0.0, 0.0, 0.0))


def test_torque_free_rotation_conserves_momentum(cfg):
    """Equal rotor speeds give no torque: the gyroscopic term must keep the
    world angular momentum R J omega and the rotational energy constant."""
    p = rotors(cfg)
    J = np.array(cfg.vehicle.inertia)
    x = list(p.state_tuple())
    x[10:13] = (2.0, -1.0, 3.0)
    x = tuple(x)
    cmd = tuple(x[13:17]) + (0.0, 0.0, 0.0)

    def momentum(x):
        R = np.array(rotation_from_quat(*x[6:10])).reshape(3, 3)
        w = np.array(x[10:13])
        return R @ (J * w), 0.5 * w @ (J * w)

    L0, E0 = momentum(x)
    for _ in range(500):
        x = rk4_step(rotor_derivative, x, cmd, p.params, DT)
    L1, E1 = momentum(x)
    assert np.allclose(L1, L0, rtol=1e-8, atol=1e-12)
    assert E1 == pytest.approx(E0, rel=1e-8)
    assert np.max(np.abs(np.array(x[10:13]) - (2.0, -1.0, 3.0))) > 0.1   # it does precess


def test_thrust_along_body_z_in_world(cfg):
    """v_dot = u R e3 + g + a_ext in both derivatives, for random attitudes; and
    a positive pitch (about body y) accelerates toward world +x."""
    rng = np.random.default_rng(5)
    g = cfg.control.gravity
    p = rotors(cfg)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = np.array(rotation_from_quat(*q)).reshape(3, 3)
        a_ext = rng.normal(size=3)
        u = 11.0
        x = (0.0,) * 6 + tuple(q) + tuple(rng.normal(size=3)) + (u,)
        xd = ideal_derivative(x, (u, 0.0, 0.0, 0.0) + tuple(a_ext), (g, 0.0))
        assert np.allclose(xd[3:6], u * R[:, 2] + (0.0, 0.0, -g) + a_ext, atol=1e-12)
        w = p.rotor_speeds
        xr = x[:13] + w
        xd = rotor_derivative(xr, w + tuple(a_ext), p.params)
        assert np.allclose(xd[3:6], g * R[:, 2] + (0.0, 0.0, -g) + a_ext, atol=1e-12)
    tilted = ideal(cfg)
    run(tilted, 100, g, (1.0, 0.0, 0.0))
    run(tilted, 100, g, (0.0, 1.0, 0.0))              # pitch up about body y
    assert tilted.v_w[0] > 0.0
