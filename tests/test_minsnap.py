"""The minimum-snap planner (offboard/minsnap.py), mostly against formulations
of its own problem that share no code with it:

- the constrained QP written out in full (minimise the integral of snap^2 over
  every segment's coefficients subject to the waypoints, the end states and
  continuity through snap), its cost matrix by Gauss-Legendre quadrature and
  its constraint rows by numpy's polynomial derivatives, solved through its
  KKT system: the closed form must give the same polynomials, and no step in
  the null space of the constraints may lower its cost;
- each derivative against a central finite difference of the one below it
  (the tolerance is derived in ``fd_excess``, as in tests/test_trajectory.py);
- continuity at every knot from the black box (``sample`` just before and at
  the knot), the waypoints at their times, the start state matched, time
  scaling against densely sampled peaks, yaw the short way round, and each
  bad input's one-line error.
"""
import ast
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial import legendre
from numpy.polynomial import polynomial as npoly
from scipy.linalg import null_space

from mavlink_dialect.frames import wrap_pi
from offboard.minsnap import MinSnap, Segment
from offboard.trajectory import Reference

POS = ("p_w", "v_w", "a_w", "j_w", "s_w")     # each the derivative of the one before
YAW = ("psi", "psi_dot", "psi_ddot")
EPS = np.finfo(float).eps
NC = 10                                      # coefficients per segment (degree 9)


def random_waypoints(rng, n, step=1.5):
    """``n`` waypoints of a random walk (x, y, z, yaw), no two alike."""
    W = np.cumsum(rng.uniform(-step, step, size=(n, 4)), axis=0)
    W[:, 2] += 2.0
    W[:, 3] = [wrap_pi(a) for a in W[:, 3]]
    return W


def moving_state(rng, p=(0.0, 0.0, 1.0), psi=0.3, scale=1.0):
    """A start state with every derivative nonzero."""
    return Reference(np.array(p, float), scale * rng.uniform(-0.5, 0.5, 3), scale * rng.uniform(-1, 1, 3),
                     scale * rng.uniform(-3, 3, 3), scale * rng.uniform(-10, 10, 3),
                     psi, scale * 0.4, scale * -0.7)


def plan_cases():
    """Plans of each kind the tests share: (id, plan, waypoints)."""
    rng = np.random.default_rng(20240611)
    W5 = random_waypoints(rng, 5)
    t5 = 2.0 + np.cumsum(rng.uniform(0.5, 3, 5))
    out = [("5 wp, given times", MinSnap((0, 0, 1, 0), W5, at=2.0, times=t5), W5)]
    W20 = random_waypoints(rng, 20)
    out.append(("20 wp, allocated", MinSnap((0, 0, 1, 0.2), W20, max_speed=2.0, max_accel=3.0), W20))
    W100 = random_waypoints(rng, 100)
    out.append(("100 wp, allocated", MinSnap((0, 0, 1, 0), W100, at=-3.0, max_speed=3.0, max_accel=6.0,
                                             max_yaw_rate=2.0, max_yaw_accel=4.0), W100))
    W4 = random_waypoints(rng, 4)
    end = Reference(W4[-1, :3], np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.1, -0.4]), np.array([1., 2, 3]),
                    np.array([-4., 5, 6]), W4[-1, 3], -0.2, 0.5)
    out.append(("4 wp, moving start and end", MinSnap(MOVING_START, W4, at=1.0, times=[2.0, 2.7, 4.5, 5.0],
                                                      end=end), W4))
    return out, end


MOVING_START = moving_state(np.random.default_rng(99))


CASES, MOVING_END = plan_cases()
IDS = [c[0] for c in CASES]


def as_vec(x):
    return np.atleast_1d(np.asarray(x, float))


# ------------------------------------------------------------ continuity ---

@pytest.mark.parametrize("name,plan,W", CASES, ids=IDS)
def test_position_through_snap_and_yaw_are_continuous_at_every_knot(name, plan, W):
    """Just before a knot (the previous segment at tau = 1 - 1 ulp) and at it
    (the next at tau = 0): every field agrees to 1e-9 of its largest value
    over the plan."""
    tk = plan.knot_times
    ts = np.concatenate([tk] + [tk[:-1] + q * np.diff(tk) for q in (0.2, 0.5, 0.8)])
    scale = {f: max(np.abs(as_vec(getattr(plan.sample(t), f))).max() for t in ts[:-1]) for f in POS + YAW}
    worst = {f: 0.0 for f in scale}
    for t in tk[1:-1]:
        left, right = plan.sample(np.nextafter(t, -np.inf)), plan.sample(t)
        for f in scale:
            jump = np.abs(as_vec(getattr(left, f)) - as_vec(getattr(right, f))).max()
            worst[f] = max(worst[f], jump / scale[f])
    assert max(worst.values()) < 1e-9, worst
    assert scale["s_w"] > 0.1                       # the snap is not trivially zero


@pytest.mark.parametrize("name,plan,W", CASES, ids=IDS)
def test_passes_through_every_waypoint_at_its_time(name, plan, W):
    assert len(plan.times) == len(W)
    span = np.abs(W[:, :3]).max()
    for k, (t, w) in enumerate(zip(plan.times, W)):
        r = plan.sample(t)
        assert np.abs(r.p_w - w[:3]).max() < 1e-12 * span, k
        assert abs(wrap_pi(r.psi - w[3])) < 1e-11, k
    r0 = plan.sample(plan.t0)
    assert np.allclose(r0.p_w, plan.start_pose[:3], rtol=0, atol=1e-14 * span)
    assert r0.psi == pytest.approx(plan.start_pose[3], abs=1e-14)


def test_given_times_are_kept_exactly():
    times = [1.25, 2.5, 4.0]
    plan = MinSnap((0, 0, 1, 0), [(1, 0, 1, 0), (1, 1, 1, 0), (0, 1, 2, 1)], at=0.5, times=times)
    assert plan.times == tuple(times)
    assert plan.t0 == 0.5 and plan.t_end == 4.0 and plan.duration == 3.5


def test_sample_holds_the_start_before_and_the_last_waypoint_at_rest_after():
    rng = np.random.default_rng(3)
    start = moving_state(rng)
    plan = MinSnap(start, [(2, 1, 1.5, 1.0)], at=5.0, times=[7.0])
    for t, pose in ((4.0, plan.start_pose), (-1e9, plan.start_pose), (7.001, (2, 1, 1.5, 1.0)),
                    (1e9, (2, 1, 1.5, 1.0))):
        r = plan.sample(t)
        assert np.array_equal(r.p_w, pose[:3]) and r.psi == pytest.approx(pose[3], abs=1e-15), t
        for f in POS[1:]:
            assert not np.any(getattr(r, f)), (t, f)
        assert r.psi_dot == 0.0 and r.psi_ddot == 0.0
    at_end = plan.sample(7.0)                          # the polynomial's end: the end state, at rest
    assert np.abs(at_end.p_w - (2, 1, 1.5)).max() < 1e-12 and np.abs(at_end.v_w).max() < 1e-11
    assert plan.start_pose == (0.0, 0.0, 1.0, 0.3)
    assert np.all(np.isnan(plan.sample(math.nan).p_w))   # a NaN time is not a time: no value made up


def test_segments_name_the_legs_and_tile_the_plan():
    plan = CASES[1][1]
    segs = plan.segments
    assert [s.name for s in segs] == [f"leg {i}" for i in range(1, 21)]
    assert all(isinstance(s, Segment) for s in segs)
    assert segs[0].t_start == plan.t0 and segs[-1].t_end == plan.t_end
    assert all(a.t_end == b.t_start for a, b in zip(segs, segs[1:]))
    assert [s.t_end for s in segs] == list(plan.times)
    assert plan.duration == pytest.approx(sum(s.t_end - s.t_start for s in segs))


# -------------------------------------------- the QP, written out in full ---

def basis_derivative(r: int, tau: np.ndarray) -> np.ndarray:
    """``[d^r tau^k / dtau^r]_k`` at ``tau`` (rows), by numpy's polynomial algebra."""
    tau = np.atleast_1d(tau)
    return np.array([[npoly.polyval(x, npoly.polyder(np.eye(NC)[k], r)) if r <= k else 0.0 for k in range(NC)]
                     for x in tau])


def snap_cost_matrix(T: np.ndarray) -> np.ndarray:
    """Block-diagonal ``H`` with ``x^T H x = sum_i int_0^T_i |d^4 p / dt^4|^2 dt`` for
    tau coefficients ``x`` (segment-major): ``T_i^-7 int_0^1 B4^T B4 dtau`` by
    Gauss-Legendre quadrature (8 nodes: exact for the degree-10 integrand)."""
    xg, wg = legendre.leggauss(8)
    tau, w = (xg + 1) / 2, wg / 2
    B4 = basis_derivative(4, tau)
    Hu = B4.T @ (w[:, None] * B4)
    m = len(T)
    H = np.zeros((NC * m, NC * m))
    for i, Ti in enumerate(T):
        H[NC * i:NC * (i + 1), NC * i:NC * (i + 1)] = Hu / Ti ** 7
    return H


def constraints(T, d_start, d_end, interior):
    """``A x = b``: the start's and the end's derivatives 0..4, each interior
    knot's value at both segments' ends, derivatives 1..4 continuous there
    (rows in physical units, scaled by ``T^r`` to balance them)."""
    m = len(T)
    rows, rhs = [], []

    def row(i, tau, r):
        a = np.zeros(NC * m)
        a[NC * i:NC * (i + 1)] = basis_derivative(r, tau)[0] / T[i] ** r
        return a

    for r in range(5):
        rows.append(row(0, 0.0, r) * T[0] ** r)
        rhs.append(d_start[r] * T[0] ** r)
        rows.append(row(m - 1, 1.0, r) * T[-1] ** r)
        rhs.append(d_end[r] * T[-1] ** r)
    for j in range(1, m):
        rows += [row(j - 1, 1.0, 0), row(j, 0.0, 0)]
        rhs += [interior[j - 1], interior[j - 1]]
        for r in range(1, 5):
            h = min(T[j - 1], T[j])
            rows.append((row(j - 1, 1.0, r) - row(j, 0.0, r)) * h ** r)
            rhs.append(np.zeros_like(interior[0]))
    return np.array(rows), np.array(rhs)


def kkt_solve(H, A, b):
    """``min x^T H x  s.t.  A x = b`` by its KKT system ``[2H A^T; A 0][x; lam] = [0; b]``."""
    n, k = H.shape[0], A.shape[0]
    K = np.block([[2 * H, A.T], [A, np.zeros((k, k))]])
    sol = np.linalg.solve(K, np.vstack([np.zeros((n, b.shape[1])), b]))
    return sol[:n]


def qp_of(plan, W, start, end=None):
    """The planner's problem as the full QP: H, A, b (columns x, y, z, yaw), and the
    planner's own coefficients as the QP's variables."""
    T = np.asarray(plan.durations)
    d_start, d_end = np.zeros((5, 4)), np.zeros((5, 4))
    if isinstance(start, Reference):
        for r, f in enumerate(POS):
            d_start[r, :3] = getattr(start, f)
        d_start[:3, 3] = start.psi, start.psi_dot, start.psi_ddot
    else:
        d_start[0] = start
    d_end[0, :3] = W[-1, :3]
    d_end[0, 3] = plan.end_pose[3]
    if end is not None:
        for r, f in enumerate(POS[1:], 1):
            d_end[r, :3] = getattr(end, f)
        d_end[1:3, 3] = end.psi_dot, end.psi_ddot
    # the unwrapped yaw the planner flies through (checked against W mod 2 pi elsewhere)
    psi = np.array([plan.sample(t).psi for t in plan.times[:-1]])
    interior = np.column_stack([W[:-1, :3], psi])
    A, b = constraints(T, d_start, d_end, interior)
    x_plan = np.asarray(plan.coeffs).reshape(len(T) * NC, 4)
    return snap_cost_matrix(T), A, b, x_plan


def kkt_case(n, rng, allocated):
    W = random_waypoints(rng, n)
    start = moving_state(rng, psi=0.1, scale=0.3)
    if allocated:
        plan = MinSnap(start, W, max_speed=2.5, max_accel=4.0, max_yaw_rate=1.5, max_yaw_accel=3.0)
    else:
        plan = MinSnap(start, W, times=np.cumsum(rng.uniform(0.6, 2.5, n)))
    return plan, W, start


@pytest.mark.parametrize("n,allocated", [(1, False), (4, False), (12, True), (100, True)])
def test_closed_form_equals_the_kkt_solution_of_the_full_qp(n, allocated):
    """Same polynomials (every derivative 0..4 on a grid of each segment, to 1e-8
    of its largest value) and the same snap cost (to 1e-9)."""
    plan, W, start = kkt_case(n, np.random.default_rng(100 + n), allocated)
    H, A, b, x_plan = qp_of(plan, W, start)
    x = kkt_solve(H, A, b)
    assert np.abs(A @ x_plan - b).max() < 1e-9 * np.abs(b).max()
    taus = np.linspace(0, 1, 11)
    m = len(plan.durations)
    for r in range(5):
        B = basis_derivative(r, taus)
        Xk = np.einsum("gk,mkc->mgc", B, x.reshape(m, NC, 4)) / plan.durations[:, None, None] ** r
        Xp = np.einsum("gk,mkc->mgc", B, x_plan.reshape(m, NC, 4)) / plan.durations[:, None, None] ** r
        for c in range(4):
            if r == 0:   # positions about each segment's start: differences, not the offset
                Xk[:, :, c] -= Xk[:, :1, c]
                Xp[:, :, c] -= Xp[:, :1, c]
            sc = np.abs(Xk[:, :, c]).max()
            assert np.abs(Xp[:, :, c] - Xk[:, :, c]).max() < 1e-8 * sc, (r, c)
    J_plan = np.einsum("nc,nk,kc->c", x_plan, H, x_plan)
    J_kkt = np.einsum("nc,nk,kc->c", x, H, x)
    assert np.allclose(J_plan, J_kkt, rtol=1e-9, atol=0), (J_plan, J_kkt)


@pytest.mark.parametrize("n", [3, 6])
def test_no_step_that_keeps_the_constraints_lowers_the_snap_cost(n):
    """At the planner's coefficients the cost's gradient has no component in
    the null space of the constraints, and random null-space steps (both
    signs, three sizes) never lower the cost."""
    rng = np.random.default_rng(7 + n)
    plan, W, start = kkt_case(n, rng, allocated=False)
    H, A, b, x_plan = qp_of(plan, W, start)
    N = null_space(A)
    assert N.shape[1] == NC * n - A.shape[0] > 0
    for c in range(4):
        x = x_plan[:, c]
        J = x @ H @ x
        g = 2 * H @ x
        assert np.abs(N.T @ g).max() < 1e-7 * np.abs(g).max(), c
        for _ in range(10):
            z = N @ rng.normal(size=N.shape[1])
            for size in (1e-6, 1e-3, 1.0):
                for sign in (1, -1):
                    d = sign * size * np.abs(x).max() * z / np.abs(z).max()
                    assert (x + d) @ H @ (x + d) >= J * (1 - 1e-12), (c, size, sign)
    # the check has teeth: moved off the optimum by a null-space step, the step back lowers the cost
    d = N @ rng.normal(size=N.shape[1])
    x = x_plan[:, 0] + 0.1 * np.abs(x_plan[:, 0]).max() * d / np.abs(d).max()
    assert x @ H @ x > x_plan[:, 0] @ H @ x_plan[:, 0] * (1 + 1e-6)


# ----------------------------------------------------------- start state ---

def test_a_moving_start_and_end_are_matched():
    """At ``at`` the plan has the start state's p..s and yaw, yaw rate and yaw
    acceleration; at its end the end state's; before ``at`` the start's
    position, at rest."""
    name, plan, W = CASES[3]
    for t, state in ((plan.t0, MOVING_START), (plan.t_end, MOVING_END)):
        got = plan.sample(t)
        for f in POS + YAW:
            a, b = as_vec(getattr(got, f)), as_vec(getattr(state, f))
            if f == "psi":
                a, b = np.array([wrap_pi(a[0] - b[0])]), np.zeros(1)
            assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(b).max()), (t, f)
    before = plan.sample(plan.t0 - 0.5)
    assert np.array_equal(before.p_w, MOVING_START.p_w) and before.psi == MOVING_START.psi
    assert not np.any(before.v_w) and before.psi_dot == 0.0


@pytest.mark.parametrize("allocated", [False, True])
def test_replanning_from_the_current_reference_continues_it(allocated):
    """A plan, sampled mid-flight, starts a new plan to a new goal: at the
    hand-over the new plan has the old one's p..s, yaw, yaw rate and yaw
    acceleration (to 1e-9 of each field's size)."""
    rng = np.random.default_rng(11)
    old = MinSnap((0, 0, 1, 0), random_waypoints(rng, 4), max_speed=2.0, max_accel=3.0)
    t_r = old.t0 + 0.37 * old.duration
    now = old.sample(t_r)
    goal = [(3.0, -2.0, 1.5, 2.5), (0.0, 0.0, 1.0, -3.0)]
    kw = dict(max_speed=3.0, max_accel=6.0, max_yaw_rate=2.0, max_yaw_accel=5.0) if allocated else \
        dict(times=[t_r + 3.0, t_r + 6.0])
    new = MinSnap(now, goal, at=t_r, **kw)
    got = new.sample(t_r)
    for f in POS + YAW:
        a, b = as_vec(getattr(got, f)), as_vec(getattr(now, f))
        assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(b).max()), f
    assert new.start_pose == (*now.p_w.tolist(), now.psi)
    assert np.array_equal(new.sample(t_r - 1.0).p_w, now.p_w)


# ---------------------------------------------------------- time scaling ---

def dense_peaks(plan, per_segment=300):
    """Peak |v|, |a|, |psi_dot|, |psi_ddot| over ``per_segment`` samples of every segment."""
    ts = np.concatenate([np.linspace(s.t_start, s.t_end, per_segment) for s in plan.segments])
    rs = [plan.sample(t) for t in ts]
    return (max(np.linalg.norm(r.v_w) for r in rs), max(np.linalg.norm(r.a_w) for r in rs),
            max(abs(r.psi_dot) for r in rs), max(abs(r.psi_ddot) for r in rs))


SCALING = [
    ("rest, 5 wp", dict(max_speed=2.0, max_accel=3.0), 5, False),
    ("rest, 20 wp, slow accel", dict(max_speed=3.0, max_accel=1.0), 20, False),
    ("rest, 8 wp, yaw limits", dict(max_speed=3.0, max_accel=5.0, max_yaw_rate=0.5, max_yaw_accel=0.5), 8,
     False),
    ("moving start, 6 wp", dict(max_speed=2.0, max_accel=4.0), 6, True),
]


@pytest.mark.parametrize("name,lim,n,moving", SCALING, ids=[s[0] for s in SCALING])
def test_time_scaling_meets_the_limits_tightly(name, lim, n, moving):
    rng = np.random.default_rng(len(name))
    start = moving_state(rng, scale=0.4) if moving else (0, 0, 1, 0)
    plan = MinSnap(start, random_waypoints(rng, n), **lim)
    v, a, yr, ya = dense_peaks(plan)
    caps = [lim["max_speed"], lim["max_accel"], lim.get("max_yaw_rate"), lim.get("max_yaw_accel")]
    ratios = [x / c for x, c in zip((v, a, yr, ya), caps) if c is not None]
    assert max(ratios) <= 1 + 1e-6, ratios
    assert max(ratios) >= 0.97, ratios                  # tight: one limit is reached
    assert plan.peak(1) == pytest.approx(v, rel=1e-4) and plan.peak(2) == pytest.approx(a, rel=1e-4)
    assert plan.peak(1) >= v and plan.peak(2) >= a      # the refined peak is not below any sample


def test_a_plan_stretched_in_time_scales_its_kth_derivative_by_alpha_to_the_minus_k():
    """At rest at both ends, the plan for times ``alpha T`` is the plan for ``T``
    slowed by ``alpha``: the property one scaling step relies on, and a check
    of the per-segment time normalisation."""
    rng = np.random.default_rng(5)
    W = random_waypoints(rng, 6)
    tw = np.cumsum(rng.uniform(0.5, 2.0, 6))
    alpha = 2.7
    p1, p2 = MinSnap((0, 0, 1, 0), W, times=tw), MinSnap((0, 0, 1, 0), W, times=alpha * tw)
    for t in np.linspace(0, tw[-1], 37):
        r1, r2 = p1.sample(t), p2.sample(alpha * t)
        for k, f in enumerate(POS):
            a, b = getattr(r2, f), getattr(r1, f) / alpha ** k
            assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(getattr(r1, f)).max()), (t, f)
        assert r2.psi_ddot == pytest.approx(r1.psi_ddot / alpha ** 2, rel=1e-9, abs=1e-10)


def test_allocation_needs_no_scaling_guess_from_the_caller():
    """The allocated and scaled plan is as fast as the limits allow: halving
    ``max_speed`` (with acceleration not binding) doubles the duration."""
    W = [(4, 0, 1, 0), (4, 4, 1, 0)]
    fast = MinSnap((0, 0, 1, 0), W, max_speed=1.0, max_accel=100.0)
    slow = MinSnap((0, 0, 1, 0), W, max_speed=0.5, max_accel=100.0)
    assert slow.duration == pytest.approx(2 * fast.duration, rel=2e-3)
    assert fast.peak(1) == pytest.approx(1.0, rel=1e-3)


# ------------------------------------------------------------------- yaw ---

def test_yaw_turns_the_short_way_across_pi():
    plan = MinSnap((0, 0, 1, math.radians(170)), [(1, 0, 1, math.radians(-170))], times=[2.0])
    psis = [plan.sample(t).psi for t in np.linspace(0, 2, 201)]
    assert psis[-1] == pytest.approx(math.radians(190), abs=1e-12)   # +20 deg, unwrapped
    assert np.all(np.diff(psis) >= -1e-12)                            # monotone: no swing back
    assert max(psis) - min(psis) == pytest.approx(math.radians(20), abs=1e-9)


def test_yaw_short_way_accumulates_over_many_waypoints():
    """Waypoint yaws given wrapped, each 2.5 rad on from the one before: the
    unwrapped yaw keeps turning (no jump back at pi), each yaw met mod 2 pi."""
    yaws = [wrap_pi(2.5 * k) for k in range(1, 6)]
    plan = MinSnap((0, 0, 1, 0), [(0.5 * k, 0, 1, y) for k, y in enumerate(yaws, 1)], times=[1, 2, 3, 4, 5])
    knots = [plan.sample(t).psi for t in plan.times]
    assert np.allclose(knots, [2.5 * k for k in range(1, 6)], rtol=0, atol=1e-12)
    assert all(abs(wrap_pi(p - y)) < 1e-12 for p, y in zip(knots, yaws))


def test_absolute_yaw_is_taken_as_given():
    plan = MinSnap((0, 0, 1, math.radians(170)), [(1, 0, 1, math.radians(-170))], times=[2.0], yaw="absolute")
    assert plan.sample(2.0).psi == pytest.approx(math.radians(-170), abs=1e-12)    # the long way, -340 deg
    two_turns = MinSnap((0, 0, 1, 0), [(0, 0, 1, 4 * math.pi)], times=[6.0], yaw="absolute")
    assert two_turns.end_pose[3] == pytest.approx(4 * math.pi)


def test_without_a_yaw_column_yaw_holds_the_start():
    plan = MinSnap((0, 0, 1, 0.7), [(1, 0, 1), (1, 1, 1)], max_speed=1.0, max_accel=2.0)
    for t in np.linspace(0, plan.t_end, 31):
        r = plan.sample(t)
        assert r.psi == pytest.approx(0.7, abs=1e-12) and abs(r.psi_dot) < 1e-12


def test_a_yaw_only_leg_is_timed_by_the_yaw_limits():
    plan = MinSnap((0, 0, 1, 0), [(0, 0, 1, 1.5)], max_speed=1.0, max_accel=1.0, max_yaw_rate=1.0,
                   max_yaw_accel=2.0)
    _, _, yr, ya = dense_peaks(plan)
    assert max(yr / 1.0, ya / 2.0) == pytest.approx(1.0, rel=1e-3)
    assert np.abs(plan.sample(plan.t0 + 0.5 * plan.duration).p_w - (0, 0, 1)).max() < 1e-12


# ---------------------------------------------------- finite differences ---

H_FD = 1e-4          # s, central-difference step
H_BOUND = 1e-2       # s, step of the third difference that bounds the truncation error


def fd_excess(f, df, ts, h=H_FD, H=H_BOUND):
    """``max |df - FD_h f| / tol`` over ``ts``: at most 1 when ``df`` is the derivative of ``f``.

    The central difference errs by at most ``h^2/6 max|f'''|`` (Taylor) plus
    rounding, at most about ``eps (|f| + |t| |f'|) / h``; ``max|f'''|`` is
    bounded by twice the largest four-point third difference of ``f`` at
    ``H`` (an estimate from the lower quantity, not from the one under test):

        tol = h^2/6 * 2 max|D3_H f| + 8 eps (max|f| + max|t| max|f'|) / h.
    """
    F = np.array([f(t) for t in ts])
    D = np.array([df(t) for t in ts])
    fd = np.array([(f(t + h) - f(t - h)) / (2 * h) for t in ts])
    d3 = np.array([(f(t + 2 * H) - 2 * f(t + H) + 2 * f(t - H) - f(t - 2 * H)) / (2 * H ** 3) for t in ts])
    tol = (h * h / 6 * 2 * np.abs(d3).max()
           + 8 * EPS * (np.abs(F).max() + np.abs(ts).max() * np.abs(D).max()) / h)
    return np.abs(D - fd).max() / tol


def fd_times(plan):
    """Inside every segment, ``3 H`` clear of its knots (the derivative above snap jumps there)."""
    return np.concatenate([s.t_start + (s.t_end - s.t_start) * np.array([0.1, 0.37, 0.5, 0.81, 0.9])
                           for s in plan.segments if s.t_end - s.t_start > 10 * H_BOUND])


@pytest.mark.parametrize("name,plan,W", CASES[:2] + CASES[3:], ids=IDS[:2] + IDS[3:])
def test_each_derivative_is_the_finite_difference_of_the_one_below(name, plan, W):
    ts = fd_times(plan)
    for chain in (POS, YAW):
        for lo, hi in zip(chain, chain[1:]):
            ex = fd_excess(lambda t: as_vec(getattr(plan.sample(t), lo)),
                           lambda t: as_vec(getattr(plan.sample(t), hi)), ts)
            assert ex <= 1.0, (lo, hi, ex)


def test_the_finite_difference_check_has_teeth():
    name, plan, W = CASES[0]
    ts = fd_times(plan)
    for lo, hi in zip(POS, POS[1:]):
        ex = fd_excess(lambda t: as_vec(getattr(plan.sample(t), lo)),
                       lambda t: 1.001 * as_vec(getattr(plan.sample(t), hi)), ts)
        assert ex > 1.0, (lo, hi, ex)


# ------------------------------------------------------------ bad input ---

W2 = [(1, 0, 1, 0), (2, 0, 1, 0)]
LIM = dict(max_speed=1.0, max_accel=1.0)
NAN_V = Reference(np.zeros(3), np.array([0, math.nan, 0]), np.zeros(3), np.zeros(3), np.zeros(3), 0, 0, 0)
FAST = Reference(np.zeros(3), np.array([1.5, 0, 0]), np.zeros(3), np.zeros(3), np.zeros(3), 0, 0, 0)
Z3 = np.zeros(3)
END_ELSEWHERE = Reference(np.array([2.0, 0.1, 1]), Z3, Z3, Z3, Z3, 0, 0, 0)
BAD = [
    ("no waypoint", ((0, 0, 1, 0), np.zeros((0, 4))), LIM, "at least two points"),
    ("NaN waypoint", ((0, 0, 1, 0), [(1, 0, 1, 0), (math.nan, 0, 1, 0)]), LIM, "waypoints[1] is not finite"),
    ("Inf waypoint yaw", ((0, 0, 1, 0), [(1, 0, 1, math.inf)]), LIM, "waypoints[0] is not finite"),
    ("NaN start", ((0, math.nan, 1, 0), W2), LIM, "start (x, y, z, yaw) is not finite"),
    ("NaN start velocity", (NAN_V, W2), LIM, "start.v_w is not finite"),
    ("short start", ((0, 0, 1), W2), LIM, "start (x, y, z, yaw) must have 4 numbers"),
    ("bad waypoint shape", ((0, 0, 1, 0), np.zeros((2, 5))), LIM, "waypoints must be rows"),
    ("times not increasing", ((0, 0, 1, 0), W2 + [(3, 0, 1, 0)]), dict(times=[1.0, 2.0, 2.0]),
     "times[2] = 2 s does not increase on times[1] = 2 s"),
    ("time before the start", ((0, 0, 1, 0), W2), dict(times=[0.5, 2.0], at=1.0),
     "times[0] = 0.5 s does not increase on the start time at 1 s"),
    ("Inf time", ((0, 0, 1, 0), W2), dict(times=[1.0, math.inf]), "times[1] is not finite"),
    ("NaN time", ((0, 0, 1, 0), W2), dict(times=[math.nan, 1.0]), "times[0] is not finite"),
    ("times count", ((0, 0, 1, 0), W2), dict(times=[1.0]), "one entry per waypoint (2), got 1"),
    ("NaN at", ((0, 0, 1, 0), W2), dict(times=[1.0, 2.0], at=math.nan), "at must be finite"),
    ("repeated waypoint", ((0, 0, 1, 0), [(1, 0, 1, 0), (1, 0, 1, 0), (2, 0, 1, 0)]), LIM,
     "waypoints[1] repeats waypoints[0] with no time between them"),
    ("waypoint at the start", ((1, 0, 1, 0), W2), LIM, "waypoints[0] repeats the start"),
    ("yaw-only turn without yaw limits", ((0, 0, 1, 0), [(0, 0, 1, 1.0)]), LIM,
     "waypoints[0] repeats the start with no time between them (a yaw-only turn needs max_yaw_rate)"),
    ("times and limits", ((0, 0, 1, 0), W2), dict(times=[1.0, 2.0], max_speed=1.0), "not both"),
    ("neither", ((0, 0, 1, 0), W2), {}, "give times, or max_speed and max_accel"),
    ("zero speed", ((0, 0, 1, 0), W2), dict(max_speed=0.0, max_accel=1.0), "max_speed must be a positive"),
    ("NaN accel", ((0, 0, 1, 0), W2), dict(max_speed=1.0, max_accel=math.nan),
     "max_accel must be a positive"),
    ("yaw rate alone", ((0, 0, 1, 0), W2), dict(LIM, max_yaw_rate=1.0),
     "max_yaw_rate and max_yaw_accel together"),
    ("yaw mode", ((0, 0, 1, 0), W2), dict(LIM, yaw="long"), "yaw must be 'short' or 'absolute'"),
    ("start too fast", (FAST, W2), LIM, "the start state's speed |v| = 1.5 exceeds its limit 1"),
    ("end elsewhere", ((0, 0, 1, 0), W2), dict(LIM, end=END_ELSEWHERE),
     "end.p_w [2.0, 0.1, 1.0] is not the last waypoint waypoints[1]"),
]


@pytest.mark.parametrize("name,args,kw,msg", BAD, ids=[b[0] for b in BAD])
def test_bad_input_gets_its_one_line_error(name, args, kw, msg):
    with pytest.raises(ValueError) as e:
        MinSnap(*args, **kw)
    text = str(e.value)
    assert msg in text
    assert "\n" not in text


def test_limits_that_scaling_cannot_meet_from_a_moving_start_are_refused():
    """Moving at 1.4 m/s and accelerating away from the new goal, with the
    limits the old plan flew at: no uniform scaling of the times meets them
    (a fixed start jerk and snap held over long legs drive the path away, so
    slowing down stops helping; the best is about 10 % over)."""
    rng = np.random.default_rng(11)
    old = MinSnap((0, 0, 1, 0), random_waypoints(rng, 4), max_speed=2.0, max_accel=3.0)
    now = old.sample(old.t0 + 0.37 * old.duration)
    with pytest.raises(ValueError, match="the limits cannot be met by scaling the times") as e:
        MinSnap(now, [(3.0, -2.0, 1.5, 2.5), (0.0, 0.0, 1.0, -3.0)], max_speed=2.0, max_accel=3.0)
    assert "\n" not in str(e.value)


def test_peak_order_is_checked():
    with pytest.raises(ValueError, match="order must be 1..4"):
        CASES[0][1].peak(5)


# ---------------------------------------------------------------- purity ---

def test_the_planner_imports_only_numpy_scipy_and_two_of_ours():
    """Pure: no socket, clock or file, and of ours only ``Reference`` and ``wrap_pi``
    (tests/test_layout.py checks the listed pure modules transitively; this
    one is not listed there yet)."""
    tree = ast.parse((Path(__file__).resolve().parents[1] / "offboard" / "minsnap.py").read_text())
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module)
    assert mods <= {"__future__", "bisect", "math", "dataclasses", "fractions", "typing", "numpy",
                    "scipy.linalg", "offboard.trajectory", "mavlink_dialect.frames"}, mods
