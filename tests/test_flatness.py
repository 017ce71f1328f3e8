"""The flat map (offboard/flatness.py), against formulations that share no code
with it:

- each output against a central finite difference of the one below it, along
  a minimum-snap plan (with yaw, and with a known disturbance) and the R3
  weave, for both heading constructions: ``u -> u_dot -> u_ddot``,
  ``z -> z_dot -> z_ddot``, ``R -> R [omega]x`` (eq. ``sys``: ``R_dot = R
  [omega]x``, so ``omega`` is checked on ``R(t)`` itself), ``omega -> alpha``;
  the tolerance is derived as in tests/test_minsnap.py (``fd_excess``);
- the model's own forms: ``u z + g + f_e = a`` (eq. ``acc``), the law's
  world-frame eqs. ``accxy`` and ``uddot`` with zero gains
  (``vehicle_sil.law.world_frame_law``), the law's yaw channel
  (``alpha_z_yaw``, NOTES 7) for the ``zyx`` heading, the cascade's
  ``attitude_target`` for the ``zxy`` one;
- closed forms: hover, a steady circle (tilt ``atan(v^2 / (r g))``, a rigid
  rotation about world z when the heading turns with it);
- the inverse: ``(u, alpha_b)`` fed open loop into the ideal plant (eq.
  ``sys2``) flies the reference, with a residue that falls as ``dt^2``.
"""
import math

import numpy as np
import pytest

from configs.schema import load_config
from offboard import flatness
from offboard.cascade import attitude_target, rotmat_to_quat
from offboard.flatness import CONVENTIONS, flat_state
from offboard.minsnap import MinSnap
from offboard.kinds import make_trajectory
from offboard.trajectory import Reference
from vehicle_sil.dynamics import IdealPlant
from vehicle_sil.law import alpha_z_yaw, world_frame_law

G = 9.81
EPS = np.finfo(float).eps
H_FD = 1e-4                  # s, central-difference step
H_BOUND = 2e-3               # s, step of the third difference that bounds the truncation


def plan():
    """Four legs with yaw turning both ways, tilts up to about 35 deg."""
    W = [(1.0, 0.5, 1.5, 0.8), (2.0, -0.5, 1.0, -1.5), (0.0, -1.0, 1.8, 2.5), (0.5, 0.5, 1.2, 0.0)]
    return MinSnap((0.0, 0.0, 1.0, 0.0), W, times=[1.2, 2.6, 3.9, 5.0])


def disturbance(t):
    """A smooth known f_e (m/s^2) and its two derivatives, exact."""
    w = np.array([1.3, 0.7, 2.1])
    A = np.array([0.8, -0.5, 0.3])
    return A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)


def weave():
    return make_trajectory(load_config("r3_weave").trajectory)


def along(traj, ts, convention, with_fe=False):
    refs = [traj.sample(float(t)) for t in ts]
    if not with_fe:
        return flat_state(refs, G, convention=convention)
    fe = [np.array([disturbance(float(t))[k] for t in ts]) for k in range(3)]
    return flat_state(refs, G, *fe, convention=convention)


def hat(w):
    """``[w]x`` for (n, 3) -> (n, 3, 3)."""
    z = np.zeros(len(w))
    return np.stack([np.stack([z, -w[:, 2], w[:, 1]], -1),
                     np.stack([w[:, 2], z, -w[:, 0]], -1),
                     np.stack([-w[:, 1], w[:, 0], z], -1)], axis=1)


def fd_excess(f, df, ts, h=H_FD, H=H_BOUND):
    """``max |df - FD_h f| / tol`` over ``ts`` (vectorised ``f(ts)``): at most 1
    when ``df`` is the derivative of ``f``. As tests/test_minsnap.py: the
    central difference errs by at most ``h^2/6 max|f'''|`` plus rounding, and
    ``max|f'''|`` is bounded by twice the largest third difference at ``H``::

        tol = h^2/6 * 2 max|D3_H f| + 8 eps (max|f| + max|t| max|f'|) / h.
    """
    F, D = f(ts), df(ts)
    fd = (f(ts + h) - f(ts - h)) / (2 * h)
    d3 = (f(ts + 2 * H) - 2 * f(ts + H) + 2 * f(ts - H) - f(ts - 2 * H)) / (2 * H ** 3)
    tol = (h * h / 6 * 2 * np.abs(d3).max()
           + 8 * EPS * (np.abs(F).max() + np.abs(ts).max() * np.abs(D).max()) / h)
    return np.abs(D - fd).max() / tol


CHAINS = [("u", "u_dot"), ("u_dot", "u_ddot"), ("z_w", "z_dot_w"), ("z_dot_w", "z_ddot_w"),
          ("omega_b", "alpha_b")]


def fd_times_plan(p):
    """Inside every segment, clear of its knots (the derivative above snap jumps there)."""
    return np.concatenate([s.t_start + (s.t_end - s.t_start) * np.linspace(0.05, 0.95, 40)
                           for s in p.segments])


# the weave's entry ramp ends at 3 s (its derivative above snap jumps there)
CASES = {"minsnap": (plan, lambda: fd_times_plan(plan()), False),
         "minsnap+f_e": (plan, lambda: fd_times_plan(plan()), True),
         "weave": (weave, lambda: np.concatenate([np.linspace(1.05, 2.95, 40), np.linspace(3.05, 9.0, 120)]),
                   False)}


@pytest.mark.parametrize("convention", CONVENTIONS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_each_output_is_the_finite_difference_of_the_one_below(case, convention):
    make, times, with_fe = CASES[case]
    traj, ts = make(), times()
    get = lambda name: (lambda t: getattr(along(traj, t, convention, with_fe), name))  # noqa: E731
    for lo, hi in CHAINS:
        ex = fd_excess(get(lo), get(hi), ts)
        assert ex <= 1.0, f"{hi} is not d/dt {lo} ({ex:.3g} x the bound)"
    # eq. sys: R_dot = R [omega]x, omega checked on R(t) itself
    def R_dot(t):
        F = along(traj, t, convention, with_fe)
        return F.R_wb @ hat(F.omega_b)
    ex = fd_excess(get("R_wb"), R_dot, ts)
    assert ex <= 1.0, f"R_dot is not R [omega]x ({ex:.3g} x the bound)"
    F = along(traj, ts, convention, with_fe)              # not vacuous: every axis moves
    assert (np.abs(F.alpha_b).max(axis=0) > 0.5).all()
    assert (np.abs(F.omega_b).max(axis=0) > 0.05).all() and np.ptp(F.u_dot) > 0.5


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_acc_and_the_rotation_are_consistent(convention):
    """eq. acc read forwards: ``u z + g + f_e = a``; R a rotation with z its third column."""
    p = plan()
    ts = np.linspace(0.0, 5.0, 300)
    F = along(p, ts, convention, with_fe=True)
    a = np.array([p.sample(t).a_w for t in ts])
    fe = np.array([disturbance(t)[0] for t in ts])
    assert np.abs(F.u[:, None] * F.z_w + np.array([0, 0, -G]) + fe - a).max() < 1e-12
    assert np.abs(np.einsum("nji,njk->nik", F.R_wb, F.R_wb) - np.eye(3)).max() < 1e-13
    assert np.abs(np.linalg.det(F.R_wb) - 1.0).max() < 1e-13
    assert np.abs(F.R_wb[:, :, 2] - F.z_w).max() == 0.0


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_hover(convention):
    """u = g, level, no rates, R the heading's rotation about world z."""
    psi = 0.7
    F = flat_state(Reference(np.array([1.0, 2.0, 3.0]), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
                             psi, 0.0, 0.0), G, convention=convention)
    assert F.u == G and F.u_dot == 0.0 and F.u_ddot == 0.0
    assert F.tilt_deg == 0.0
    assert np.all(F.omega_b == 0.0) and np.all(F.alpha_b == 0.0)
    c, s = math.cos(psi), math.sin(psi)
    assert np.allclose(F.R_wb, [[c, -s, 0], [s, c, 0], [0, 0, 1]], rtol=0, atol=1e-15)


def circle(r, w, t, psi0=None):
    """``p = r (cos wt, sin wt, 0)``; the heading turns with it (``psi0 + w t``) or holds 0."""
    c, s = math.cos(w * t), math.sin(w * t)
    e = np.array([c, s, 0.0])
    f = np.array([-s, c, 0.0])
    psi, psi_dot = (0.0, 0.0) if psi0 is None else (psi0 + w * t, w)
    return Reference(r * e, r * w * f, -r * w ** 2 * e, -r * w ** 3 * f, r * w ** 4 * e, psi, psi_dot, 0.0)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_steady_circle(convention):
    """Speed v on radius r: tilt = atan(v^2 / (r g)), u = sqrt(g^2 + (v^2/r)^2),
    |omega_xy| = |z_dot| = w sin(tilt) (body z turns about world z at w). With
    the heading turning with the circle the body turns rigidly about world z:
    ``omega_w = w e3``, so ``omega_b = R^T (0, 0, w)``, constant, ``alpha = 0``."""
    r, v = 1.5, 3.0
    w = v / r
    tilt = math.atan(v * v / (r * G))
    ts = np.linspace(0.0, 3.0, 7)
    for psi0 in (None, 2.0):
        F = flat_state([circle(r, w, t, psi0) for t in ts], G, convention=convention)
        assert np.allclose(F.tilt_deg, math.degrees(tilt), rtol=1e-13)
        assert np.allclose(F.u, math.hypot(G, v * v / r), rtol=1e-14)
        assert np.abs(F.u_dot).max() < 1e-13
        assert np.allclose(np.linalg.norm(F.omega_b[:, :2], axis=1), w * math.sin(tilt), rtol=1e-13)
        if psi0 is not None:
            w_b = np.einsum("nji,j->ni", F.R_wb, [0.0, 0.0, w])
            assert np.abs(F.omega_b - w_b).max() < 1e-13
            assert np.abs(F.omega_b[:, 2] - w * math.cos(tilt)).max() < 1e-13
            assert np.abs(F.alpha_b).max() < 1e-12


def test_the_law_commands_the_flat_alpha_and_u_ddot():
    """eqs. accxy and uddot as the law writes them (world frame, zero gains, so
    s_ff is the snap itself less f_e_ddot) give the flat map's alpha_xy and
    u_ddot; the law's yaw channel (NOTES 7, psi = atan2(R10, R00), zero gains)
    gives the ``zyx`` heading's alpha_z."""
    p = plan()
    ts = np.linspace(0.05, 4.95, 60)
    F = along(p, ts, "zyx", with_fe=True)
    for i, t in enumerate(ts):
        ref = p.sample(t)
        s_ff = ref.s_w - disturbance(t)[2]
        a_xy, u_dd = world_frame_law(F.R_wb[i], F.omega_b[i], F.u[i], F.u_dot[i], s_ff, (0, 0, -G),
                                     np.zeros(3), np.zeros(3))
        assert np.abs(a_xy[:2] - F.alpha_b[i, :2]).max() < 1e-9 * (1 + np.abs(F.alpha_b[i]).max())
        assert abs(u_dd - F.u_ddot[i]) < 1e-10 * (1 + abs(u_dd))
        a_z = alpha_z_yaw(tuple(F.R_wb[i].ravel()), tuple(F.omega_b[i]), F.alpha_b[i, 0], F.alpha_b[i, 1],
                          ref.psi, ref.psi_dot, ref.psi_ddot, 0.0, 0.0)
        assert abs(a_z - F.alpha_b[i, 2]) < 1e-9 * (1 + abs(a_z))


def test_zxy_is_the_cascades_attitude_and_zyx_the_laws_heading():
    """At zero tracking error the cascade's ``attitude_target`` gives the
    ``zxy`` attitude, thrust and body x, y rates; its ``omega_z = psi_dot (e3 .
    z)`` is the exact one only level: with ``|n| = |z x x_c| >= cos(tilt)``
    and ``|x_c . z| <= sin(tilt)`` the exact one is ``psi_dot z_z / |n|^2 +
    (x_c . z) omega_x / |n|``, off by at most ``|psi_dot| tan^2(tilt) +
    |omega_x| tan(tilt)``. The ``zyx``
    attitude's ``atan2(R10, R00)`` is the reference heading, the ``zxy`` one's
    is not (tilted both ways)."""
    p = plan()
    ts = np.linspace(0.05, 4.95, 80)
    F = along(p, ts, "zxy")
    off = 0.0
    for i, t in enumerate(ts):
        ref = p.sample(t)
        q, w, u = attitude_target(ref.p_w, ref.v_w, ref, np.zeros(3), np.zeros(3), G)
        assert abs(u - F.u[i]) < 1e-12 * u
        assert np.allclose(q, rotmat_to_quat(F.R_wb[i]), rtol=0, atol=1e-12)
        assert np.allclose(w[:2], F.omega_b[i, :2], rtol=0, atol=1e-12)
        tn = math.tan(math.radians(F.tilt_deg[i]))
        assert abs(w[2] - F.omega_b[i, 2]) <= abs(ref.psi_dot) * tn * tn + abs(F.omega_b[i, 0]) * tn + 1e-12
        off = max(off, abs(w[2] - F.omega_b[i, 2]))
    assert off > 0.05                                     # the approximation is not exact
    psi = np.array([p.sample(t).psi for t in ts])
    wrap = lambda a: np.angle(np.exp(1j * a))  # noqa: E731
    Z = along(p, ts, "zyx")
    assert np.abs(wrap(np.arctan2(Z.R_wb[:, 1, 0], Z.R_wb[:, 0, 0]) - psi)).max() < 1e-12
    assert np.abs(wrap(np.arctan2(F.R_wb[:, 1, 0], F.R_wb[:, 0, 0]) - psi)).max() > 0.05
    # the conventions agree on what does not depend on the heading
    assert np.allclose(Z.tilt_deg, F.tilt_deg, rtol=0, atol=1e-12)
    assert np.allclose(np.linalg.norm(Z.omega_b[:, :2], axis=1), np.linalg.norm(F.omega_b[:, :2], axis=1),
                       rtol=0, atol=1e-12)


def fly_open_loop(traj, t0, T, dt, convention, tau=None, lead=True):
    """The ideal plant, hovering where ``traj`` rests at ``t0``, driven for ``T``
    seconds by the flat ``u`` (as ``u_des = u + u_dot / tau`` through a thrust
    lag, eq. thrustdelaymodel inverted) and ``alpha_b``, each held over its
    step at the step's midpoint value (``lead=False``: ``u`` itself, the lag
    ignored). Returns the largest position error (m)
    and attitude error (rad) against the reference."""
    cfg = load_config("hover")
    n = int(round(T / dt))
    ref0 = traj.sample(t0)
    ideal = load_config("hover", {"ideal": {"tau": tau}}).ideal
    plant = IdealPlant(ideal, cfg.vehicle, G, ref0.p_w, ref0.psi)
    mid = t0 + (np.arange(n) + 0.5) * dt
    F = along(traj, mid, convention)
    u_cmd = F.u if tau is None or not lead else F.u + F.u_dot / tau
    ends = t0 + (np.arange(n) + 1) * dt
    R_ref = along(traj, ends, convention).R_wb
    e_p = e_R = 0.0
    for k in range(n):
        plant.step(dt, u_cmd[k], F.alpha_b[k])
        e_p = max(e_p, float(np.abs(np.array(plant.p_w) - traj.sample(ends[k]).p_w).max()))
        R = np.array(plant.R_wb).reshape(3, 3)
        e_R = max(e_R, float(np.abs(R - R_ref[k]).max()))
    return e_p, e_R


@pytest.mark.parametrize("convention", CONVENTIONS)
@pytest.mark.parametrize("case", ["minsnap", "weave"])
def test_the_flat_inputs_fly_the_reference_open_loop(case, convention):
    """The flat map is the model's inverse: over about 1 s (a minimum-snap
    plan from rest, with yaw; the weave's entry from hover), open loop, the
    ideal plant stays within 20 um and 20 urad of the reference, and the
    residue is the zero-order hold's, falling as dt^2 (a quarter for half
    the step)."""
    traj, t0 = (plan(), 0.0) if case == "minsnap" else (weave(), 1.0)
    T = 1.2
    e1 = fly_open_loop(traj, t0, T, 2e-3, convention)
    e2 = fly_open_loop(traj, t0, T, 1e-3, convention)
    assert e2[0] < 2e-5 and e2[1] < 2e-5, e2
    assert 3.0 < e1[0] / e2[0] < 5.0 and 3.0 < e1[1] / e2[1] < 5.0, (e1, e2)


def test_the_flat_thrust_rate_drives_a_lagged_plant():
    """Through the thrust lag of eq. thrustdelaymodel (tau = 10 1/s), the
    command ``u_des = u + u_dot / tau`` built from the flat u_dot flies the
    plan as well (u_dot is the model's too), where ``u`` itself, lagged, would
    leave the path by millimetres."""
    e_p, e_R = fly_open_loop(plan(), 0.0, 1.2, 1e-3, "zyx", tau=10.0)
    assert e_p < 2e-5 and e_R < 2e-5, (e_p, e_R)
    e_lag, _ = fly_open_loop(plan(), 0.0, 1.2, 1e-3, "zyx", tau=10.0, lead=False)
    assert e_lag > 1e-3, e_lag


def test_singular_points_are_nan_not_exceptions():
    """Free fall (a = g, u = 0) and a horizontal body z along the heading give
    NaN or inf where the map is undefined, and a clean u."""
    z3, o3 = np.zeros(3), np.ones(3)
    free = Reference(z3, z3, np.array([0.0, 0.0, -G]), o3, o3, 0.0, 0.0, 0.0)
    side = Reference(z3, z3, np.array([5.0, 0.0, -G]), o3, o3, 0.0, 1.0, 0.0)
    F = flat_state([free, side], G, convention="zxy")
    assert F.u[0] == 0.0 and not np.isfinite(F.omega_b[0]).all()
    assert F.u[1] == 5.0 and F.tilt_deg[1] == 90.0 and not np.isfinite(F.omega_b[1]).all()


def test_bad_convention_is_refused():
    with pytest.raises(ValueError, match="convention"):
        flat_state(plan().sample(1.0), G, convention="xyz")
    with pytest.raises(ValueError, match="convention"):
        flatness.attitude(np.array([[0.0, 0.0, 1.0]]), np.zeros(1), "ZYX")
