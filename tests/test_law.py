"""The onboard law (vehicle_sil/law.py) against the model it linearizes.

Each check uses an independent formulation: the model of eq. ``sys2`` fed with
the law's outputs (eq. ``snap``), the world-frame form before the isotropic
simplification (NOTES 3), finite differences of an integrated trajectory.
"""
import math

import numpy as np
import pytest

from configs.schema import load_config
from vehicle_sil.dynamics import IdealPlant, rotation_from_quat
from vehicle_sil.law import (ThrustState, alpha_xy_body, alpha_z_yaw, fl_step, hover_state,
                             law_params, u_ddot_body, world_frame_law, wrap_pi)

G = 9.81
G_W = np.array([0.0, 0.0, -G])
K3, K4 = 190.0, 25.0


def random_R(rng, min_up=0.3):
    while True:
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = np.array(rotation_from_quat(*q)).reshape(3, 3)
        if R[2, 2] > min_up:
            return R


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def model_snap(R, omega_b, alpha_b, u, u_dot, u_ddot, f_e_ddot=np.zeros(3)):
    """eq. snap: s = u_ddot z + 2 u_dot z_dot + u z_ddot + f_e_ddot, with
    z_dot = w_W x z and z_ddot = a_W x z + w_W x z_dot (section III.B)."""
    z = R[:, 2]
    w_w = R @ omega_b
    z_dot = np.cross(w_w, z)
    z_ddot = np.cross(R @ alpha_b, z) + np.cross(w_w, z_dot)
    return u_ddot * z + 2 * u_dot * z_dot + u * z_ddot + f_e_ddot


def commanded_snap(R, omega_b, u, u_dot, s_ff_w, f_e_ddot=np.zeros(3)):
    """eq. swff: s = s_ff - k3 (u z + g) - k4 (u_dot z + u z_dot) + f_e_ddot."""
    z = R[:, 2]
    z_dot = np.cross(R @ omega_b, z)
    return s_ff_w - K3 * (u * z + G_W) - K4 * (u_dot * z + u * z_dot) + f_e_ddot


@pytest.mark.parametrize("seed", range(5))
def test_body_law_gives_commanded_snap_through_the_model(seed):
    """200 random states with a nonzero disturbance: exact to round-off."""
    rng = np.random.default_rng(seed)
    for _ in range(40):
        R = random_R(rng)
        w = rng.normal(size=3) * 2.0
        u = rng.uniform(2.0, 30.0)
        ud = rng.normal() * 5.0
        s_ff = rng.normal(size=3) * 200.0
        fdd = rng.normal(size=3) * 20.0        # the learned disturbance's snap, felt by the plant
        gb = R.T @ G_W
        sb = R.T @ s_ff
        ax, ay = alpha_xy_body(tuple(w), tuple(gb), tuple(sb), u, ud, K3, K4)
        udd = u_ddot_body(tuple(w), tuple(gb), tuple(sb), u, ud, K3, K4)
        az = rng.normal() * 3.0                # alpha_z does not enter the position snap
        s_model = model_snap(R, w, np.array([ax, ay, az]), u, ud, udd, fdd)
        s_cmd = commanded_snap(R, w, u, ud, s_ff, fdd)
        np.testing.assert_allclose(s_model, s_cmd, rtol=0, atol=1e-9 * np.abs(s_cmd).max())


def test_delay_model_thrust_rate_gives_the_snap():
    """With a delay model the law's u_dot_des, through eq. dthrustdelaymodel,
    gives the u_ddot of eq. uddot: fl_step's u_des and u move accordingly."""
    cfg = load_config("hover", {"control": {"tau_u": 10.0}})
    dt = 1e-6
    P = law_params(cfg.control, dt)
    rng = np.random.default_rng(3)
    for _ in range(20):
        R = random_R(rng, 0.8)
        w = rng.normal(size=3)
        u_des = rng.uniform(8, 12)
        u = u_des + rng.normal() * 0.5
        ud = -10.0 * (u - u_des)
        s_ff = rng.normal(size=3) * 50
        st = ThrustState(u, ud, u_des)
        _, _, nxt = fl_step(st, tuple(w), tuple(R.ravel()), tuple(s_ff), (0.0, 0.0, 0.0), P)
        udd_expected = u_ddot_body(tuple(w), tuple(R.T @ G_W), tuple(R.T @ s_ff), u, ud, K3, K4)
        udd_law = (nxt.u_dot - ud) / dt
        assert udd_law == pytest.approx(udd_expected, rel=1e-3, abs=1e-2)


def test_world_and_body_forms_agree():
    rng = np.random.default_rng(7)
    for _ in range(200):
        R = random_R(rng)
        w = rng.normal(size=3) * 3
        u = rng.uniform(1, 30)
        ud = rng.normal() * 10
        s_ff = rng.normal(size=3) * 300
        ax, ay = alpha_xy_body(tuple(w), tuple(R.T @ G_W), tuple(R.T @ s_ff), u, ud, K3, K4)
        udd = u_ddot_body(tuple(w), tuple(R.T @ G_W), tuple(R.T @ s_ff), u, ud, K3, K4)
        a_w, udd_w = world_frame_law(R.ravel(), w, u, ud, s_ff, G_W, [K3] * 3, [K4] * 3)
        np.testing.assert_allclose(a_w[:2], [ax, ay], rtol=1e-10, atol=1e-9)
        assert abs(a_w[2]) < 1e-9                  # alpha_xy has no body z part
        assert udd_w == pytest.approx(udd, rel=1e-12, abs=1e-9)


def test_body_law_fails_with_the_paper_typo():
    """NOTES 2/5: the sign of the omega_z term matters; flipping it breaks the snap."""
    rng = np.random.default_rng(11)
    R = random_R(rng)
    w = np.array([0.7, -0.4, 2.0])
    u, ud = 12.0, 3.0
    s_ff = rng.normal(size=3) * 100
    ax, ay = alpha_xy_body(tuple(w), tuple(R.T @ G_W), tuple(R.T @ s_ff), u, ud, K3, K4)
    udd = u_ddot_body(tuple(w), tuple(R.T @ G_W), tuple(R.T @ s_ff), u, ud, K3, K4)
    wrong = np.array([ax - 2 * w[2] * w[1], ay + 2 * w[2] * w[0], 0.0])   # + omega_z e3 x omega
    s_cmd = commanded_snap(R, w, u, ud, s_ff)
    assert np.abs(model_snap(R, w, np.array([ax, ay, 0.0]), u, ud, udd) - s_cmd).max() < 1e-8
    assert np.abs(model_snap(R, w, wrong, u, ud, udd) - s_cmd).max() > 1.0


def test_snap_by_finite_differences_of_an_integrated_flight():
    """Fly the law on the model of eq. sys2 with a fine step; the fourth finite
    difference of the position matches the commanded snap of eq. swff."""
    cfg = load_config("hover")
    dt = 2e-5
    P = law_params(cfg.control, dt)
    plant = IdealPlant(cfg.ideal, cfg.vehicle, G, (0.0, 0.0, 0.0), 0.3)
    st = hover_state(G)
    s_ff = (40.0, -25.0, 30.0)                  # a constant snap feedforward
    n = 6000
    ps, s_cmds = [], []
    for _ in range(n):
        R = np.array(plant.R_wb).reshape(3, 3)
        w = plant.omega_b
        s_cmds.append(commanded_snap(R, np.array(w), st.u, st.u_dot, np.array(s_ff)))
        ps.append(plant.p_w)
        u_cmd, alpha, st = fl_step(st, w, plant.R_wb, s_ff, (0.3, 0.0, 0.0), P)
        plant.step(dt, u_cmd, alpha, (0.0, 0.0, 0.0))
    p = np.array(ps)
    h = 50                                       # finite-difference spacing in steps (1 ms)
    i = np.arange(2 * h, n - 2 * h, 97)
    d4 = (p[i + 2 * h] - 4 * p[i + h] + 6 * p[i] - 4 * p[i - h] + p[i - 2 * h]) / (h * dt) ** 4
    s = np.array(s_cmds)[i]
    err = np.abs(d4 - s).max()
    assert np.abs(s).max() > 20.0                # the flight is not trivial
    assert err < 0.02 * np.abs(s).max(), err


def _yaw_of_R(R):
    return math.atan2(R[1, 0], R[0, 0])


def test_yaw_part_gives_the_commanded_yaw_acceleration():
    """Integrate the attitude over a short time with the law's alpha: the
    heading's second derivative is the linear yaw error law (NOTES 7)."""
    rng = np.random.default_rng(5)
    k_yaw, k_rate = 30.0, 10.0
    for _ in range(30):
        R0 = random_R(rng, 0.4)
        w0 = rng.normal(size=3)
        ax, ay = rng.normal(size=2) * 5
        psi_ref, psi_dot_ref, psi_ddot_ref = rng.uniform(-3, 3), rng.normal(), rng.normal()
        az = alpha_z_yaw(tuple(R0.ravel()), tuple(w0), ax, ay, psi_ref, psi_dot_ref, psi_ddot_ref,
                         k_yaw, k_rate)
        alpha = np.array([ax, ay, az])
        # fine Euler-exponential integration of R_dot = R [w], w_dot = alpha
        h = 1e-5
        R, w = R0.copy(), w0.copy()
        psis = [_yaw_of_R(R)]
        for _ in range(2):
            for _ in range(10):
                dt = h / 10
                wm = w + 0.5 * alpha * dt
                R = R @ _expm_so3(wm * dt)
                w = w + alpha * dt
            psis.append(_yaw_of_R(R))
        psi_dot = (np.unwrap(psis)[1] - np.unwrap(psis)[0]) / h
        psi_dd_num = (np.unwrap(psis)[2] - 2 * np.unwrap(psis)[1] + np.unwrap(psis)[0]) / h ** 2
        psi0 = _yaw_of_R(R0)
        # psi_dot at t=0 from the model (not the one-sided difference)
        a, b = R0[0, 0], R0[1, 0]
        xd = R0 @ np.cross(w0, [1.0, 0, 0])
        psi_dot0 = (a * xd[1] - b * xd[0]) / (a * a + b * b)
        expected = psi_ddot_ref - k_rate * (psi_dot0 - psi_dot_ref) - k_yaw * wrap_pi(psi0 - psi_ref)
        assert psi_dot == pytest.approx(psi_dot0, abs=1e-3 * (1 + abs(psi_dot0)) + 1e-2)
        assert psi_dd_num == pytest.approx(expected, rel=2e-3, abs=0.05)


def _expm_so3(phi):
    th = np.linalg.norm(phi)
    K = skew(phi)
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th ** 2 * K @ K


# ------------------------------------------------------------ limit cases ---

def _params(**kw):
    cfg = load_config("hover", {"control": kw} if kw else None)
    return law_params(cfg.control, 0.002)


def test_hover_gives_zero_output():
    P = _params()
    R = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    u_cmd, alpha, nxt = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), P)
    assert u_cmd == pytest.approx(G, abs=1e-12)
    assert alpha == (0.0, 0.0, 0.0)
    assert nxt == hover_state(G)


def test_lateral_snap_tilts_the_right_way():
    """A snap feedforward toward +y (world, body aligned) must roll the body
    about -x (so that body z leans toward +y): alpha_x < 0; toward +x, alpha_y > 0."""
    P = _params()
    R = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    _, a, _ = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (0.0, 100.0, 0.0), (0.0, 0.0, 0.0), P)
    assert a[0] < 0 and abs(a[1]) < 1e-12
    _, a, _ = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (100.0, 0.0, 0.0), (0.0, 0.0, 0.0), P)
    assert a[1] > 0 and abs(a[0]) < 1e-12
    # upward snap raises the thrust
    _, _, nxt = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (0.0, 0.0, 100.0), (0.0, 0.0, 0.0), P)
    assert nxt.u > G and nxt.u_dot > 0


def test_yaw_error_sign():
    """Heading behind the reference (psi < psi_ref) yaws positively; wraps the short way."""
    P = _params()
    R = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    _, a, _ = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0), P)
    assert a[2] == pytest.approx(30.0 * 0.5)
    _, a, _ = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (0.0, 0.0, 0.0), (math.pi - 0.01, 0.0, 0.0), P)
    assert a[2] > 0
    _, a, _ = fl_step(hover_state(G), (0.0, 0.0, 0.0), R, (0.0, 0.0, 0.0), (math.pi + 0.01, 0.0, 0.0), P)
    assert a[2] < 0                              # the short way round is negative


def test_low_thrust_guard_keeps_output_finite():
    P = _params()
    R = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    u_cmd, a, nxt = fl_step(ThrustState(0.0, 0.0, 0.0), (1.0, -1.0, 0.5), R, (300.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), P)
    assert all(math.isfinite(x) for x in (u_cmd, *a, *nxt))
    assert all(abs(x) <= P.alpha_max for x in a)


def test_thrust_limits_and_no_windup():
    """A huge upward snap cannot drive u past u_max, nor u_dot upward while at
    the limit; the actuators' achieved thrust caps the state too."""
    P = _params()
    R = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    st = hover_state(G)
    for _ in range(500):
        u_cmd, _, st = fl_step(st, (0.0, 0.0, 0.0), R, (0.0, 0.0, 1e5), (0.0, 0.0, 0.0), P)
        assert 0.0 <= u_cmd <= P.u_max and st.u <= P.u_max
    assert st.u == P.u_max and st.u_dot <= 0.0
    st = hover_state(G)
    for _ in range(50):
        _, _, st = fl_step(st, (0.0, 0.0, 0.0), R, (0.0, 0.0, 1e5), (0.0, 0.0, 0.0), P, u_sat=15.0)
    assert st.u <= 15.0 and st.u_dot <= 0.0
    Pd = _params(tau_u=10.0)
    st = hover_state(G)
    for _ in range(500):
        u_cmd, _, st = fl_step(st, (0.0, 0.0, 0.0), R, (0.0, 0.0, 1e5), (0.0, 0.0, 0.0), Pd, u_sat=20.0)
    assert st.u_des <= 20.0 and u_cmd <= 20.0


def test_tilt_guard_levels_the_vehicle():
    """Beyond tilt_max the law rotates body z back toward world up."""
    P = _params()
    ang = math.radians(80)
    # body rolled +80 deg about x: body z points toward -y world
    R = np.array([[1, 0, 0], [0, math.cos(ang), -math.sin(ang)], [0, math.sin(ang), math.cos(ang)]])
    _, a, _ = fl_step(hover_state(G), (0.0, 0.0, 0.0), tuple(R.ravel()), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), P)
    assert a[0] < 0                              # roll back


def test_wrap_pi():
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


# --------------------------------------------------------- closed loop ---

def _fly_r1_in_process(dt=0.002, tau_u=None):
    """The law on the ideal plant with exact state feedback, no link."""
    from offboard.feedforward import snap_ff
    from offboard.trajectory import Step
    cfg = load_config("r1_step", {"control": {"tau_u": tau_u}})
    c = cfg.control
    P = law_params(c, dt)
    plant = IdealPlant(cfg.ideal, cfg.vehicle, G, (0.0, 0.0, 0.0), 0.0)
    traj = Step(cfg.trajectory.start, cfg.trajectory.target, cfg.trajectory.at)
    st = hover_state(G)
    z3 = np.zeros(3)
    out = []
    for k in range(int(cfg.duration / dt)):
        t = k * dt
        ref = traj.sample(t)
        s = snap_ff(np.array(plant.p_w), np.array(plant.v_w), ref, np.array(c.k1), np.array(c.k2),
                    c.k3, c.k4, z3, z3, z3)
        out.append((*plant.p_w, _yaw_of_R(np.array(plant.R_wb).reshape(3, 3))))
        u_cmd, alpha, st = fl_step(st, plant.omega_b, plant.R_wb, tuple(s), (ref.psi, 0.0, 0.0), P)
        plant.step(dt, u_cmd, alpha, (0.0, 0.0, 0.0))
    return np.array(out)


def test_r1_straight_line_without_link():
    """NOTES: exact state feedback at 500 Hz stays within about 2 mm of the line."""
    tr = _fly_r1_in_process()
    assert np.abs(tr[:, 0]).max() < 0.003
    assert np.abs(tr[:, 2]).max() < 0.003
    assert tr[-1, 1] == pytest.approx(3.0, abs=0.005)
    assert abs(wrap_pi(tr[-1, 3] - 3.1316)) < 0.01
    assert tr[:, 1].max() > 3.05                 # the linear response overshoots (it is not a filter)
