"""The learned disturbance's chain rule (offboard/disturbance.py,
``LearnedDisturbance``): ``f_e_dot`` and ``f_e_ddot``, the time derivatives
of the learned ``f_e(xi)`` along the flown trajectory, formed from the model's
analytic derivatives (eqs. ``eq:modd1``, ``eq:modd2``) and ``xi_dot``,
``xi_ddot`` from the thrust state (eqs. ``eq:acc``, ``eq:jerk``), checked
against central differences of ``f_e(t)`` along a flown trajectory.

The flown trajectory: an ISSGPR trained on a smooth synthetic acceleration
error field ``f(p, v, psi)``, a path ``p(t)`` (the R3 weave of
offboard/trajectory.py, or the yaw experiment's hover) and a yaw ``psi(t)``;
the vehicle state that flies it exactly under eq. ``eq:acc`` is then
``u z = a - g - f_e(xi(t))``, its rate ``u_dot z + u z_dot = j - f_e_dot``
(eq. ``eq:jerk``), an attitude ``R = Rz(psi) Ry(theta) Rx(phi)`` with that body z
axis and heading ``psi``, and the body rates of that attitude (the rotation
whose heading follows ``psi(t)``). The module sees what the ground sees:
``p, v, q, omega_b, u, u_dot`` and the reference's ``psi_ddot``.

The module forms the exact heading rate ``psi_dot`` from the attitude and
the body rates (``disturbance.heading_rate``). With the pv features yaw does
not enter; with pv_yaw the chain-rule check flies the rigid body's own rates,
and two more tests show what the world z rate ``(R omega_b)_z``, which the
module took before, would cost there: its error is exactly ``-sin(theta)
phi_dot``, visible far above the tolerance along the yaw experiment, and in
a steady yaw about the thrust axis at the yaw experiment's tilt its relative
size is ``sin^2(theta) <= sin^2(tilt)`` = 0.48; the module's rate is exact.

Finite-difference tolerances (central differences of ``f(t)``, steps
``h1 = 1e-4 s`` for ``f_dot`` and ``h2 = 5e-4 s`` for the second difference
giving ``f_ddot``): truncation ``h1^2/6 max|f'''|`` and ``h2^2/12 max|f''''|``,
with the third and fourth derivatives bounded by twice the largest
five-point differences of ``f`` itself at ``H = 1e-2 s`` over the sample
times; rounding ``8 eps (max|f| + max|t| max|f'|) / h1`` and
``16 eps (max|f| + max|t| max|f'|) / h2^2``.
"""
import math

import numpy as np
import pytest

from configs.schema import load_config
from offboard.disturbance import LearnedDisturbance, _rot, heading_rate
from offboard.issgpr import features_pv, features_pv_yaw
from offboard.kinds import make_trajectory

EPS = np.finfo(float).eps
H1, H2, H = 1e-4, 5e-4, 1e-2

# The yaw experiment's largest tilt, measured: `quadfl fly r3_yaw --out /tmp/ty`
# (seed 1), SIM_TRUTH of vehicle.tlog by tools.report.load_truth, tilt =
# acos(R[2, 2]): 43.85 deg during the full-rate yaw (2-13 s), 17.7 deg on
# average; seeds 2 and 3 give 41.5 and 40.0 deg (47.9 and 42.2 over the whole
# flight, before the yaw starts).
R3_YAW_MAX_TILT_DEG = 43.85


# ------------------------------------------------------------ kinematics ---

def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def attitude(z, psi):
    """ZYX Euler angles ``(phi, theta)`` and ``R = Rz(psi) Ry(theta) Rx(phi)``,
    ``q`` of the attitude whose body z axis is ``z`` and heading is ``psi``
    (``atan2(R[1,0], R[0,0]) = psi``): in the yaw-rotated frame
    ``Rz(-psi) z = (cos phi sin theta, -sin phi, cos phi cos theta)``."""
    zc = rz(-psi) @ z
    phi = math.asin(-zc[1])
    theta = math.atan2(zc[0], zc[2])
    R = rz(psi) @ ry(theta) @ rx(phi)
    qz = [math.cos(psi / 2), 0, 0, math.sin(psi / 2)]
    qy = [math.cos(theta / 2), 0, math.sin(theta / 2), 0]
    qx = [math.cos(phi / 2), math.sin(phi / 2), 0, 0]
    q = qmul(qmul(qz, qy), qx)
    return phi, theta, R, q


def heading_rate_functional(R):
    """``L`` with ``d/dt atan2(R10, R00) = L(omega_w)`` for ``R_dot = [omega_w]x R``:
    ``L(w) = w_z - R20 (w_x R00 + w_y R10) / (R00^2 + R10^2)``."""
    n = R[0, 0] ** 2 + R[1, 0] ** 2
    return lambda w: w[2] - R[2, 0] * (w[0] * R[0, 0] + w[1] * R[1, 0]) / n


def exact_yaw_rate(phi, theta, omega_b):
    """ZYX Euler: ``psi_dot = (q sin phi + r cos phi) / cos theta``."""
    return (omega_b[1] * math.sin(phi) + omega_b[2] * math.cos(phi)) / math.cos(theta)


# --------------------------------------------------------- the flown state ---

def weave_motion(yaw_profile=True):
    traj = make_trajectory(load_config("r3_weave").trajectory)

    def motion(t):
        r = traj.sample(t)
        if yaw_profile:      # psi = 0.3 + 0.8 t + 0.5 sin 1.3 t: rate up to 1.45 rad/s, psi_ddot up to 0.85
            psi = 0.3 + 0.8 * t + 0.5 * math.sin(1.3 * t)
            return r.p_w, r.v_w, r.a_w, r.j_w, psi, 0.8 + 0.65 * math.cos(1.3 * t), -0.845 * math.sin(1.3 * t)
        return r.p_w, r.v_w, r.a_w, r.j_w, r.psi, r.psi_dot, r.psi_ddot
    return motion, traj, 19.0


def yaw_experiment_motion():
    traj = make_trajectory(load_config("r3_yaw").trajectory)

    def motion(t):
        r = traj.sample(t)
        return r.p_w, r.v_w, r.a_w, r.j_w, r.psi, r.psi_dot, r.psi_ddot
    return motion, traj, 15.0


def weave_field(p, v, psi):
    """A smooth acceleration error [m/s^2]: position and velocity terms, and
    for yaw features a heading-dependent push (a plate's drag)."""
    f = np.array([0.6 * np.sin(p[..., 1]) + 0.3 * v[..., 0], 0.4 * np.cos(p[..., 0]) - 0.2 * v[..., 1],
                  -0.3 + 0.25 * np.sin(p[..., 2] - 1.5) + 0.1 * v[..., 2]])
    if psi is not None:
        f = f + np.array([1.2 * np.cos(psi), 0.8 * np.sin(psi), 0.2 * np.cos(psi)])
    return np.moveaxis(f, 0, -1)


def wind_field(p, v, psi):
    """The yaw experiment's kind of error: a push along +x (the fans) that the
    plate makes heading dependent, 3 to 9 m/s^2, so the hover tilts by 17 to
    43 deg (the tilts measured in the r3_yaw flights)."""
    f = np.array([6.0 + 3.0 * np.cos(psi) + 0.2 * v[..., 0], 1.5 * np.sin(psi) + 0.1 * p[..., 1],
                  -0.3 + 0.3 * np.cos(psi)])
    return np.moveaxis(f, 0, -1)


def trained_learner(scenario, motion, t_end, field, seed=0):
    """``LearnedDisturbance`` with the scenario's learner settings (features,
    length scales, N = 50), its ISSGPR trained on ``field`` at 600 inputs
    around the path (the path's inputs plus noise)."""
    cfg = load_config(scenario)
    ld = LearnedDisturbance(cfg.learner, cfg.control.gravity)
    rng = np.random.default_rng(seed)
    ts = rng.uniform(0.0, t_end, 600)
    P = np.array([motion(t)[0] for t in ts]) + rng.normal(0, 0.3, (600, 3))
    V = np.array([motion(t)[1] for t in ts]) + rng.normal(0, 0.3, (600, 3))
    psi = np.array([motion(t)[4] for t in ts]) + rng.normal(0, 0.3, 600)
    if ld.yaw:
        X = np.column_stack((P, V, np.sin(psi), np.cos(psi)))
    else:
        X = np.column_stack((P, V))
    assert ld.model.update(X, field(P, V, psi if ld.yaw else None)).all()
    return ld, cfg


def xi_of(ld, p, v, psi):
    return features_pv_yaw(p, v, psi) if ld.yaw else features_pv(p, v)


def flown_state(ld, motion, t, g, rates="rigid"):
    """The state that flies ``motion`` exactly (module docstring), with
    ``rates = "rigid"``: the attitude's own body rates (its heading follows
    psi(t)); ``"exact_yaw_rate"``: the same tilt rate, the rotation about the
    body z axis chosen so that the world z rate is the exact psi_dot."""
    p, v, a, j, psi, psi_d, psi_dd = motion(t)
    xi = xi_of(ld, p, v, psi)
    f = ld.model.predict(xi)[0]
    xi_dot = np.concatenate((v, a, [math.cos(psi) * psi_d, -math.sin(psi) * psi_d])) if ld.yaw \
        else np.concatenate((v, a))
    f_dot = ld.model.jacobian(xi) @ xi_dot               # eq. modd1 (checked in test_issgpr)
    thrust = a - g - f                                   # eq. acc: u z = a - g - f_e
    u = float(np.linalg.norm(thrust))
    z = thrust / u
    thrust_dot = j - f_dot                               # eq. jerk: u_dot z + u z_dot = j - f_e_dot
    u_dot = float(z @ thrust_dot)
    z_dot = (thrust_dot - u_dot * z) / u
    phi, theta, R, q = attitude(z, psi)
    w_tilt = np.cross(z, z_dot)                          # w x z = z_dot for w = z x z_dot + lam z
    if rates == "rigid":
        L = heading_rate_functional(R)
        lam = (psi_d - L(w_tilt)) / L(z)
    else:
        lam = (psi_d - w_tilt[2]) / z[2]
    omega_w = w_tilt + lam * z
    return dict(t=t, p=p, v=v, a=a, j=j, psi=psi, psi_dot=psi_d, psi_ddot=psi_dd, f=f, u=u, u_dot=u_dot,
                z=z, R=R, q=q, phi=phi, theta=theta, omega_w=omega_w, omega_b=R.T @ omega_w)


def module_output(ld, st, **change):
    """``(f_e, f_e_dot, f_e_ddot)`` of the module at the flown state, told
    ``fresh=False`` (a pose after a gap) so it forms no training pair and the
    model stays the one being differenced."""
    s = dict(st, **change)
    n = ld.model.n_samples_
    ld.observe(s["t"], s["p"], s["v"], s["q"], s["u"], s["u_dot"], fresh=False, omega_b=s["omega_b"],
               psi_ddot=s["psi_ddot"])
    assert ld.model.n_samples_ == n
    return ld.predict()


def f_along(ld, motion):
    def F(t):
        p, v, _, _, psi, _, _ = motion(t)
        return ld.model.predict(xi_of(ld, p, v, psi))[0]
    return F


def fd_rates(F, ts):
    """Central differences of ``F`` at ``ts`` with their tolerances (module
    docstring): ``(fd1, tol1, fd2, tol2)``."""
    F0 = np.array([F(t) for t in ts])
    fd1 = np.array([(F(t + H1) - F(t - H1)) / (2 * H1) for t in ts])
    fd2 = np.array([(F(t + H2) - 2 * F(t) + F(t - H2)) / H2 ** 2 for t in ts])
    Fs = np.array([[F(t + k * H) for k in (-2, -1, 0, 1, 2)] for t in ts])      # (n, 5, 3)
    d3 = (Fs[:, 4] - 2 * Fs[:, 3] + 2 * Fs[:, 1] - Fs[:, 0]) / (2 * H ** 3)
    d4 = (Fs[:, 4] - 4 * Fs[:, 3] + 6 * Fs[:, 2] - 4 * Fs[:, 1] + Fs[:, 0]) / H ** 4
    big = np.abs(F0).max() + np.abs(ts).max() * np.abs(fd1).max()
    tol1 = H1 ** 2 / 6 * 2 * np.abs(d3).max() + 8 * EPS * big / H1
    tol2 = H2 ** 2 / 12 * 2 * np.abs(d4).max() + 16 * EPS * big / H2 ** 2
    return fd1, tol1, fd2, tol2


def sample_times(traj, t_end, n, seed=1):
    """``n`` times over the flight, ``3 H`` away from the ends of the ramps
    (where the derivative above snap jumps by design)."""
    edges = [traj.at, traj.at + traj.ramp]
    if hasattr(traj, "stop"):
        edges += [traj.stop, traj.stop + traj.ramp]
    ts = np.sort(np.random.default_rng(seed).uniform(0.0, t_end, 3 * n))
    ts = ts[np.all(np.abs(ts[:, None] - np.array(edges)[None, :]) > 3 * H, axis=1)]
    return ts[:n]


# ------------------------------------------------------------ the tests ---

def test_the_flown_state_is_a_rigid_body_motion_under_eq_acc():
    """The helper's state is the one its docstring claims, so the chain-rule
    tests test the module and not the helper: ``u z + g + f_e = a`` (eq.
    ``eq:acc``), ``u_dot`` the rate of ``u``, ``R_dot = [omega_w]x R`` and the
    heading ``atan2(R10, R00) = psi`` (central differences, h = 1e-5 s:
    errors ~1e-9 on rates of ~1), the module's ``_rot(q) = R``; and the
    ``exact_yaw_rate`` variant has the same tilt rate and world z rate psi_dot."""
    for scenario, (motion, traj, t_end), field in (("r3_weave", weave_motion(), weave_field),
                                                   ("r3_yaw", weave_motion(), weave_field),
                                                   ("r3_yaw", yaw_experiment_motion(), wind_field)):
        ld, cfg = trained_learner(scenario, motion, t_end, field)
        g = np.array([0.0, 0.0, -cfg.control.gravity])
        h = 1e-5
        for t in sample_times(traj, t_end, 8):
            st, lo, hi = (flown_state(ld, motion, s, g) for s in (t, t - h, t + h))
            np.testing.assert_allclose(st["u"] * st["z"] + g + st["f"], st["a"], rtol=0, atol=1e-12)
            assert st["u_dot"] == pytest.approx((hi["u"] - lo["u"]) / (2 * h), abs=1e-6)
            R_dot = (hi["R"] - lo["R"]) / (2 * h)
            W = st["omega_w"]
            np.testing.assert_allclose(R_dot, np.cross(W[None, :], st["R"].T).T, rtol=0, atol=1e-6)
            np.testing.assert_allclose(_rot(st["q"]), st["R"], rtol=0, atol=1e-14)
            heading = math.atan2(st["R"][1, 0], st["R"][0, 0])
            assert heading == pytest.approx(math.remainder(st["psi"], 2 * math.pi), abs=1e-12)
            ex = flown_state(ld, motion, t, g, rates="exact_yaw_rate")
            np.testing.assert_allclose(np.cross(ex["omega_w"], ex["z"]), np.cross(W, st["z"]),
                                       rtol=0, atol=1e-12)
            assert ex["omega_w"][2] == pytest.approx(st["psi_dot"], abs=1e-12)


@pytest.mark.parametrize("case", ["pv weave", "pv_yaw weave", "pv_yaw yaw experiment"])
def test_chain_rule_matches_finite_differences_along_the_flown_trajectory(case):
    """``f_e_dot``, ``f_e_ddot`` from the module against central differences of
    ``f_e(xi(t))`` at 60 times of the flight (hover, entry ramp, weave; or the
    yaw ramps and the 120 deg/s yaw), within the tolerances of the module
    docstring.

    The attitude's own body rates. pv (the weave's features): yaw does not
    enter the features. pv_yaw (the yaw experiment's features, length scales
    5 and 0.5): the module's exact heading rate makes the chain rule exact
    (the next test shows the world z rate would not)."""
    motion, traj, t_end = yaw_experiment_motion() if case.endswith("yaw experiment") else weave_motion()
    scenario = "r3_weave" if case.startswith("pv ") else "r3_yaw"
    field = wind_field if case.endswith("yaw experiment") else weave_field
    rates = "rigid"
    ld, cfg = trained_learner(scenario, motion, t_end, field)
    assert ld.yaw == (scenario == "r3_yaw")
    g = np.array([0.0, 0.0, -cfg.control.gravity])
    ts = sample_times(traj, t_end, 60)
    out = np.array([module_output(ld, flown_state(ld, motion, t, g, rates)) for t in ts])   # (n, 3, 3)
    fd1, tol1, fd2, tol2 = fd_rates(f_along(ld, motion), ts)
    np.testing.assert_allclose(out[:, 0], [f_along(ld, motion)(t) for t in ts], rtol=0, atol=1e-12)
    err1, err2 = np.abs(out[:, 1] - fd1).max(), np.abs(out[:, 2] - fd2).max()
    assert err1 <= tol1, f"f_e_dot: error {err1:.3g} > tolerance {tol1:.3g}"
    assert err2 <= tol2, f"f_e_ddot: error {err2:.3g} > tolerance {tol2:.3g}"
    # a non-trivial check: the derivatives are far above their tolerances
    assert np.abs(fd1).max() > 1e4 * tol1 and np.abs(fd2).max() > 1e3 * tol2


def test_the_world_z_rate_would_err_visibly_where_the_exact_heading_rate_does_not():
    """pv_yaw on the yaw experiment's trajectory (r3_yaw: hover, 120 deg/s,
    four turns) in a wind-like field that tilts the hover by 17-43 deg (as
    measured in flight), with the attitude's own body rates. The world z rate
    ``(R omega_b)_z`` is ``psi_dot - sin(theta) phi_dot`` (ZYX Euler angles), so
    a module taking it would be off by ``(d f_e / d psi) (-sin(theta)
    phi_dot)`` (``d f_e / d psi`` and ``phi_dot`` by central differences, h =
    1e-4 s): that correction is far above the finite-difference tolerance
    here, and the module's ``f_e_dot``, with the exact heading rate, is within
    it."""
    motion, traj, t_end = yaw_experiment_motion()
    ld, cfg = trained_learner("r3_yaw", motion, t_end, wind_field)
    g = np.array([0.0, 0.0, -cfg.control.gravity])
    ts = sample_times(traj, t_end, 60)
    F = f_along(ld, motion)
    fd1, tol1, _, _ = fd_rates(F, ts)
    corr, out, tilt, rel = [], [], [], []
    for t in ts:
        st = flown_state(ld, motion, t, g)
        lo, hi = flown_state(ld, motion, t - H1, g), flown_state(ld, motion, t + H1, g)
        phi_dot = (hi["phi"] - lo["phi"]) / (2 * H1)
        xi = lambda psi: xi_of(ld, st["p"], st["v"], psi)                          # noqa: E731
        f_hi, f_lo = ld.model.predict(xi(st["psi"] + H1))[0], ld.model.predict(xi(st["psi"] - H1))[0]
        df_dpsi = (f_hi - f_lo) / (2 * H1)
        corr.append(df_dpsi * (-math.sin(st["theta"]) * phi_dot))
        out.append(module_output(ld, st)[1])
        tilt.append(math.degrees(math.acos(st["z"][2])))
        if abs(st["psi_dot"]) > 1.0:
            rel.append(abs(st["omega_w"][2] - st["psi_dot"]) / abs(st["psi_dot"]))
    corr, out = np.array(corr), np.array(out)
    err = np.abs(out - fd1).max()
    assert err <= tol1, f"error {err:.3g} > tolerance {tol1:.3g}"
    assert np.abs(corr).max() > 1e3 * tol1                  # the world z rate's error would be visible
    assert 40.0 < max(tilt) < 45.0 and min(tilt) < 20.0     # the flight's range of tilt
    assert max(rel) > 0.2       # the world z rate is off by up to 38 % of psi_dot here


def test_world_z_rate_error_at_the_yaw_experiments_tilt():
    """Why the module forms the exact heading rate, at the largest tilt
    measured in the yaw experiment (43.85 deg): in a steady yaw about the
    thrust axis (body rates (0, 0, r), the thrust direction held while the
    body turns: hover in a steady wind) the world z rate is
    ``psi_dot cos^2(theta)``, relative error ``sin^2(theta) <= sin^2(tilt)``
    = 0.480, reached when the vehicle leans along its own x axis; over a
    revolution it integrates to ``cos(tilt)`` of the heading's 2 pi. The
    module's own rate is the exact one.

    The module's yaw rate is read off its own output: with pv_yaw features
    ``f_e_dot = J_pv (v, a) + J_yaw (cos psi, -sin psi) psi_dot``, so
    ``psi_dot = lstsq(J_yaw (cos psi, -sin psi), f_e_dot - J_pv (v, a))`` with
    ``J`` the model's Jacobian (eq. ``eq:modd1``) and ``a = u z + g + f_e``."""
    motion, traj, t_end = yaw_experiment_motion()
    ld, cfg = trained_learner("r3_yaw", motion, t_end, wind_field)
    g = np.array([0.0, 0.0, -cfg.control.gravity])
    alpha = math.radians(R3_YAW_MAX_TILT_DEG)
    beta = 0.3                                              # the tilt's world direction (any)
    z = np.array([math.sin(alpha) * math.cos(beta), math.sin(alpha) * math.sin(beta), math.cos(alpha)])
    r = math.radians(120.0)
    p, v = np.array([0.0, 0.0, 1.5]), np.zeros(3)
    headings = np.linspace(-math.pi, math.pi, 721)[:-1]
    rel, module_rate, exact_rate = [], [], []
    for psi in headings:
        phi, theta, R, q = attitude(z, psi)
        omega_b = np.array([0.0, 0.0, r])
        u = cfg.control.gravity / z[2]
        f, f_dot, _ = module_output(ld, dict(t=5.0, p=p, v=v, q=q, u=u, u_dot=0.0, omega_b=omega_b,
                                             psi_ddot=0.0))
        xi = xi_of(ld, p, v, psi)
        J = ld.model.jacobian(xi)
        a = u * z + g + f
        col = J[:, 6:] @ np.array([math.cos(psi), -math.sin(psi)])
        rest = f_dot - J[:, :6] @ np.concatenate((v, a))
        rate = float(np.linalg.lstsq(col[:, None], rest, rcond=None)[0][0])
        exact = exact_yaw_rate(phi, theta, omega_b)
        assert np.linalg.norm(col) > 0.5                       # the yaw rate is visible in f_e_dot
        assert rate == pytest.approx(exact, rel=1e-9)          # the module's rate is exact
        world_z = float((R @ omega_b)[2])
        assert world_z == pytest.approx(exact * math.cos(theta) ** 2, rel=1e-9)
        rel.append(abs(world_z - exact) / abs(exact))
        module_rate.append(world_z)
        exact_rate.append(exact)
    bound = math.sin(alpha) ** 2
    assert max(rel) <= bound + 1e-12
    assert max(rel) == pytest.approx(bound, abs=1e-4)          # the bound is reached, not loose
    assert bound == pytest.approx(0.480, abs=1e-3)
    # over a revolution at constant r: time per heading step d psi / psi_dot, so
    # int wz dt / int psi_dot dt = sum(rate / exact * d psi) / 2 pi = cos(tilt)
    ratio = np.mean(np.array(module_rate) / np.array(exact_rate))
    assert ratio == pytest.approx(math.cos(alpha), abs=1e-6)


def test_exact_yaw_rate_and_the_world_z_rate_identity():
    """The kinematics the docstring's bound rests on, for random attitudes and
    body rates (p, q, r): along ``R(t) = R0 exp(t [omega_b]x)`` the heading
    ``atan2(R10, R00)`` has rate ``(q sin phi + r cos phi) / cos theta`` (central
    difference, h = 1e-5: error < 1e-8), and the world z rate ``(R omega_b)_z``
    is exactly ``psi_dot - sin(theta) phi_dot`` with ``phi_dot = p + tan(theta)
    (q sin phi + r cos phi)`` (ZYX Euler kinematics)."""
    rng = np.random.default_rng(4)

    def expm_hat(w, t):
        n = np.linalg.norm(w)
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / n
        return np.eye(3) + math.sin(n * t) * K + (1 - math.cos(n * t)) * K @ K

    for _ in range(50):
        psi, theta, phi = rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2)
        R0 = rz(psi) @ ry(theta) @ rx(phi)
        w = rng.normal(0, 2, 3)
        h = 1e-5
        heading = [math.atan2(R[1, 0], R[0, 0]) for R in (R0 @ expm_hat(w, -h), R0 @ expm_hat(w, h))]
        fd = math.remainder(heading[1] - heading[0], 2 * math.pi) / (2 * h)
        psi_dot = exact_yaw_rate(phi, theta, w)
        assert psi_dot == pytest.approx(fd, abs=1e-8 * max(1.0, abs(fd)))
        phi_dot = w[0] + math.tan(theta) * (w[1] * math.sin(phi) + w[2] * math.cos(phi))
        tol = 1e-12 * max(1.0, abs(psi_dot))
        assert (R0 @ w)[2] == pytest.approx(psi_dot - math.sin(theta) * phi_dot, abs=tol)
        assert heading_rate_functional(R0)(R0 @ w) == pytest.approx(psi_dot, abs=tol)
        assert heading_rate(R0, w) == pytest.approx(psi_dot, abs=tol)          # the module's


def test_the_chain_rule_check_has_teeth():
    """The finite-difference check fails for the slips it must catch: body
    rates of the wrong sign (``z_dot`` flipped in the jerk), the thrust rate
    dropped (``u_dot = 0``), and with pv_yaw the yaw acceleration dropped
    (``psi_ddot = 0`` on a yaw profile with psi_ddot up to 0.85 rad/s^2):
    each puts ``f_e_ddot`` far outside its tolerance. And the ablation
    (``dynamics=False``) sends zero derivatives."""
    motion, traj, t_end = weave_motion()
    g = np.array([0.0, 0.0, -9.81])
    ts = sample_times(traj, t_end, 30)
    for scenario, changes in (("r3_weave", ({"omega_b": -1.0}, {"u_dot": 0.0})),
                              ("r3_yaw", ({"psi_ddot": 0.0},))):
        ld, _ = trained_learner(scenario, motion, t_end, weave_field)
        rates = "rigid" if scenario == "r3_weave" else "exact_yaw_rate"
        fd1, tol1, fd2, tol2 = fd_rates(f_along(ld, motion), ts)
        for change in changes:
            out = []
            for t in ts:
                st = flown_state(ld, motion, t, g, rates)
                kw = {k: (st[k] * val if k == "omega_b" else val) for k, val in change.items()}
                out.append(module_output(ld, st, **kw))
            out = np.array(out)
            assert np.abs(out[:, 2] - fd2).max() > 100 * tol2, change
    cfg = load_config("r3_weave")
    ld = LearnedDisturbance(cfg.learner, cfg.control.gravity, dynamics=False)
    ld.model.update(np.ones(6), np.ones(3))
    st = flown_state(ld, motion, 5.0, g)
    f, f_dot, f_ddot = module_output(ld, st)
    assert np.abs(f).max() > 0 and not f_dot.any() and not f_ddot.any()


@pytest.mark.parametrize("scenario", ["r3_weave", "r3_yaw"])
@pytest.mark.parametrize("compiled", [True, False])
def test_observe_is_train_then_predict_at_bit_for_bit(scenario, compiled, monkeypatch):
    """``observe`` hands the pair and the prediction to the model in one call
    (``ISSGPR.train_chain_pv``); ``train`` then ``predict_at`` make them as two
    (``update``, ``chain_pv``): the same numbers and the same model, pose by
    pose, over poses with gaps, an unknown thrust and a non-finite velocity."""
    from offboard import issgpr
    monkeypatch.setattr(issgpr, "USE_NUMBA", None if compiled else False)
    monkeypatch.setattr(issgpr, "_ENV_NO_NUMBA", False)
    cfg = load_config(scenario)
    a, b = (LearnedDisturbance(cfg.learner, cfg.control.gravity) for _ in range(2))
    rng = np.random.default_rng(4)
    p, v = np.zeros(3), np.zeros(3)
    for k in range(400):
        t = 0.01 * k
        v = v + rng.normal(0, 0.05, 3)
        p = p + 0.01 * v
        q = rng.normal(0, 1, 4)
        q /= np.linalg.norm(q)
        omega = rng.normal(0, 1, 3)
        u = None if k in (30, 31) else 9.8 + rng.normal(0, 0.5)
        u_dot = None if u is None else rng.normal(0, 2)
        fresh = k % 97 != 0
        vk = np.array([np.nan, 0.0, 0.0]) if k == 200 else v
        a.observe(t, p, vk, q, u, u_dot, fresh, omega_b=omega, psi_ddot=0.3)
        b.train(t, p, vk, q, u, fresh)
        b.predict_at(t, p, vk, q, u, u_dot, omega_b=omega, psi_ddot=0.3)
        for x, y in zip(a.predict(), b.predict()):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), k
        assert (a.trained, a.model.n_samples_, a.model.n_rejected_) == (b.trained, b.model.n_samples_,
                                                                       b.model.n_rejected_)
    for key in ("R_", "b_", "W_"):
        assert getattr(a.model, key).tobytes() == getattr(b.model, key).tobytes()
    assert a.last_y.tobytes() == b.last_y.tobytes()
    assert a.trained > 300 and a.model.n_rejected_ > 0
