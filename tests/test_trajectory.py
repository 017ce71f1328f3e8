"""Reference trajectories (offboard/trajectory.py), built as the ground builds
them (``make_trajectory(cfg.trajectory)``) from the shipped scenarios: each
derivative against a central finite difference of the one below it
(p -> v -> a -> j -> s, psi -> psi_dot -> psi_ddot), the steps' deliberate
discontinuities held piecewise constant, and the smooth entries (the weave's
ramp from hover, the yaw ramps) continuous through snap.

Finite-difference tolerance, used by every derivative check here: the central
difference ``(f(t+h) - f(t-h)) / 2h`` of a function ``f`` with derivative
``f'`` errs by at most ``h^2/6 max|f'''|`` (Taylor, the remainder over
``[t-h, t+h]``) plus rounding, at most about ``eps (|f| + |t| |f'|) / h`` (the
two values and the two sample times each carry a relative error ``eps``). We
take ``h = 1e-4 s`` and bound ``max|f'''|`` by twice the largest four-point
third difference of ``f`` itself at ``H = 1e-2 s`` over the sample times (an
estimate from the lower quantity, not from the derivative under test), so

    tol = h^2/6 * 2 max|D3_H f| + 8 eps (max|f| + max|t| max|f'|) / h.

For the weave's snap that is 7e-6 m/s^4 on a snap of up to 58 m/s^4 (the
error found is half of it: the bound is twice the truncation term); a wrong
sign or a dropped term in any derivative errs by orders of magnitude more
(``test_the_checks_have_teeth``). Sample times keep ``3H`` away from the
ends of the ramps, where the derivative above snap jumps by design.
"""
import math

import numpy as np
import pytest

from configs.schema import load_config
from mavlink_dialect.frames import wrap_pi
from offboard.kinds import make_trajectory
from offboard.trajectory import Hover, Reference, SideSteps, Step, Weave, YawInPlace, _ramp

H_FD = 1e-4          # s, central-difference step
H_BOUND = 1e-2       # s, step of the third difference that bounds the truncation error
EPS = np.finfo(float).eps


def quintic(t, t0, T):
    """A planted slip for the smooth-entry tests: a quintic smoothstep ramp,
    whose rate's derivatives do not vanish at the ends (snap jumps there)."""
    if t <= t0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    if t >= t0 + T:
        return t - t0 - T / 2.0, 1.0, 0.0, 0.0, 0.0
    x = (t - t0) / T
    return (T * x ** 4 * (2.5 - 3 * x + x * x), x ** 3 * (10 - 15 * x + 6 * x * x),
            x * x * (30 - 60 * x + 30 * x * x) / T, x * (60 - 180 * x + 120 * x * x) / T ** 2,
            (60 - 360 * x + 360 * x * x) / T ** 3)


POS = ("p_w", "v_w", "a_w", "j_w", "s_w")     # each the derivative of the one before
YAW = ("psi", "psi_dot", "psi_ddot")


def traj_of(scenario):
    cfg = load_config(scenario)
    return make_trajectory(cfg.trajectory), cfg


def field(traj_sample, name):
    return lambda t: np.atleast_1d(np.asarray(getattr(traj_sample(t), name), float))


def fd_excess(f, df, ts, h=H_FD, H=H_BOUND):
    """``max |df - FD_h f| / tol`` over ``ts`` (module docstring for ``tol``):
    at most 1 when ``df`` is the derivative of ``f``."""
    ts = np.asarray(ts, float)
    F = np.array([f(t) for t in ts])
    D = np.array([df(t) for t in ts])
    fd = np.array([(f(t + h) - f(t - h)) / (2 * h) for t in ts])
    d3 = np.array([(f(t + 2 * H) - 2 * f(t + H) + 2 * f(t - H) - f(t - 2 * H)) / (2 * H ** 3) for t in ts])
    tol = (h * h / 6 * 2 * np.abs(d3).max()
           + 8 * EPS * (np.abs(F).max() + np.abs(ts).max() * np.abs(fd).max()) / h)
    tol = max(tol, 1e-12)
    return float(np.abs(D - fd).max() / tol)


def times_away_from(t_end, boundaries, margin, n=400, seed=0):
    """``n`` sample times in ``[0, t_end]``: a grid and random times, at least
    ``margin`` from each boundary."""
    rng = np.random.default_rng(seed)
    ts = np.concatenate((np.linspace(0.0, t_end, n // 2), rng.uniform(0.0, t_end, n - n // 2)))
    keep = np.all(np.abs(ts[:, None] - np.asarray(boundaries, float)[None, :]) > margin, axis=1) \
        if len(boundaries) else np.ones(ts.size, bool)
    return ts[keep]


def check_all_derivatives(sample, ts):
    for lo, hi in zip(POS, POS[1:]):
        r = fd_excess(field(sample, lo), field(sample, hi), ts)
        assert r <= 1.0, f"{hi} is not d/dt {lo}: error {r:.3g} x tolerance"
    for lo, hi in zip(YAW, YAW[1:]):
        r = fd_excess(field(sample, lo), field(sample, hi), ts)
        assert r <= 1.0, f"{hi} is not d/dt {lo}: error {r:.3g} x tolerance"


def boundaries_of(traj):
    if isinstance(traj, Weave):
        return [traj.at, traj.at + traj.ramp]
    if isinstance(traj, YawInPlace):
        return [traj.at, traj.at + traj.ramp, traj.stop, traj.stop + traj.ramp]
    if isinstance(traj, Step):
        return [traj.at]
    if isinstance(traj, SideSteps):
        return [traj.at + k * traj.period for k in range(traj.count)]
    return []


# ---------------------------------------------------- the shipped scenarios ---

@pytest.mark.parametrize("scenario, kind", [("hover", Hover), ("r1_step", Step), ("r2_side_steps", SideSteps),
                                            ("r3_weave", Weave), ("r3_yaw", YawInPlace),
                                            ("wind_hover", Hover), (None, Hover)])
def test_make_trajectory_builds_each_kind_from_the_config(scenario, kind):
    """``make_trajectory`` maps each ``trajectory.kind`` of the config (the
    defaults and every shipped scenario) to its class and starts the reference
    at ``trajectory.start``: the pose the vehicle starts hovering at."""
    traj, cfg = traj_of(scenario)
    assert type(traj) is kind
    ref = traj.sample(0.0)
    assert isinstance(ref, Reference)
    np.testing.assert_array_equal(ref.p_w, cfg.trajectory.start[:3])
    assert ref.psi == cfg.trajectory.start[3]


@pytest.mark.parametrize("scenario", ["hover", "r1_step", "r2_side_steps", "r3_weave", "r3_yaw"])
def test_each_derivative_is_the_rate_of_the_one_below(scenario):
    """v, a, j, s and psi_dot, psi_ddot against central differences of p, v, a,
    j and psi, psi_dot at ~400 times over the whole flight (the tolerance of
    the module docstring), away from the ramp ends and the steps. For the
    steps this says the reference is constant between steps and its
    derivatives are zero there, as the class docstring promises."""
    traj, cfg = traj_of(scenario)
    ts = times_away_from(cfg.duration, boundaries_of(traj), 3 * H_BOUND)
    assert ts.size > 300
    check_all_derivatives(traj.sample, ts)


def test_yaw_in_place_with_a_negative_rate_and_fractional_turns():
    """The same derivative checks for a clockwise yaw of 2.5 turns at
    -90 deg/s with a 0.7 s ramp (the sign of the rate must reach every
    derivative), and the total turn: psi ends ``turns`` revolutions from the
    start, the rate at full speed is the commanded one."""
    traj = YawInPlace((1.0, -2.0, 1.5, 0.3), at=0.5, rate=math.radians(-90.0), turns=2.5, ramp=0.7)
    t_end = traj.stop + traj.ramp + 1.0
    check_all_derivatives(traj.sample, times_away_from(t_end, boundaries_of(traj), 3 * H_BOUND))
    assert traj.sample(t_end).psi == pytest.approx(0.3 - 2.5 * 2 * math.pi, abs=1e-12)
    assert traj.sample(0.5 * (traj.at + traj.ramp + traj.stop)).psi_dot == pytest.approx(math.radians(-90.0),
                                                                                          abs=1e-15)
    np.testing.assert_array_equal(traj.sample(3.0).p_w, (1.0, -2.0, 1.5))


# ----------------------------------------------------------- the weave ---

def test_weave_starts_at_the_start_pose_at_rest():
    """Before and at ``at`` the weave is the hover at ``start``: p = start,
    v = a = j = s = 0, yaw the start yaw with zero rates (the vehicle starts
    hovering there, so anything else is a jolt at take-over)."""
    traj, cfg = traj_of("r3_weave")
    start = cfg.trajectory.start
    for t in (0.0, 0.5 * traj.at, traj.at):
        r = traj.sample(t)
        np.testing.assert_array_equal(r.p_w, start[:3])
        for name in POS[1:]:
            np.testing.assert_array_equal(getattr(r, name), np.zeros(3), err_msg=f"{name} at t={t}")
        assert (r.psi, r.psi_dot, r.psi_ddot) == (start[3], 0.0, 0.0)


def jumps(sample, b, delta=1e-8):
    """Per field of POS, the largest difference between the reference at
    ``b - delta`` and at ``b + delta`` or ``b`` itself."""
    lo, at, hi = sample(b - delta), sample(b), sample(b + delta)
    return {name: max(np.abs(np.asarray(getattr(hi, name)) - getattr(lo, name)).max(),
                      np.abs(np.asarray(getattr(at, name)) - getattr(lo, name)).max()) for name in POS}


@pytest.mark.parametrize("which", ["entry start", "entry end"])
def test_weave_entry_is_continuous_through_snap(which):
    """At both ends of the entry ramp (``at`` and ``at + ramp``) p, v, a, j, s
    agree on both sides of the boundary, ``delta = 1e-8 s`` away: the
    difference is at most ``2 delta`` times the next derivative (crackle is
    below ~300 m/s^5 here), so 1e-5 bounds it; a ramp continuous only to jerk
    would jump in snap by ~10 m/s^4."""
    traj, _ = traj_of("r3_weave")
    b = traj.at if which == "entry start" else traj.at + traj.ramp
    for name, jump in jumps(traj.sample, b).items():
        assert jump <= 1e-5, f"{name} jumps by {jump:.3g} at the {which}"


def test_weave_after_the_entry_is_the_papers_weave():
    """After the ramp, time is shifted by half the ramp (the warp's integral):
    ``p = c + (1.4 sin 1.2 tau, 0.8 sin 2.4 tau, 0.25 sin 3.6 tau)`` with
    ``tau = t - at - ramp/2``, and v, a, j, s its exact derivatives; the class
    docstring's peak speed (2.7 m/s) and peak acceleration (5.5 m/s^2) hold."""
    traj, cfg = traj_of("r3_weave")
    A, w = np.array([1.4, 0.8, 0.25]), np.array([1.2, 2.4, 3.6])
    c = np.array(cfg.trajectory.start[:3])
    ts = np.linspace(traj.at + traj.ramp, traj.at + traj.ramp + Weave.CIRCUIT_S, 1001)
    refs = [traj.sample(t) for t in ts]
    ph = w * (ts[:, None] - traj.at - traj.ramp / 2)
    want = {"p_w": c + A * np.sin(ph), "v_w": A * w * np.cos(ph), "a_w": -A * w ** 2 * np.sin(ph),
            "j_w": -A * w ** 3 * np.cos(ph), "s_w": A * w ** 4 * np.sin(ph)}
    for name, x in want.items():
        np.testing.assert_allclose([getattr(r, name) for r in refs], x, rtol=0, atol=1e-11, err_msg=name)
    speed = np.linalg.norm([r.v_w for r in refs], axis=1)
    acc = np.linalg.norm([r.a_w for r in refs], axis=1)
    assert max(speed) == pytest.approx(2.7, abs=0.05)
    assert max(acc) == pytest.approx(5.5, abs=0.05)


def test_weave_position_is_sample_s_bit_for_bit():
    """``Weave.position`` (the reports' error series) gives ``sample``'s
    position and yaw to the last bit: before, inside and after the entry ramp,
    at the 500 Hz ticks a log holds and at odd times."""
    traj, _ = traj_of("r3_weave")
    rng = np.random.default_rng(7)
    ts = np.concatenate((np.arange(0, 9501) * 0.002, rng.uniform(0.0, 60.0, 2000),
                         [traj.at, traj.at + traj.ramp, np.nextafter(traj.at, 0.0)]))
    for t in ts:
        p, psi = traj.position(float(t))
        r = traj.sample(float(t))
        assert p.tobytes() == r.p_w.tobytes() and psi == r.psi, t


def test_weave_sample_per_axis_is_its_vector_form_bit_for_bit():
    """``Weave.sample`` (per axis in floats, the ground's per-pose path) gives
    the vector form's p, v, a, j and s to the last bit, before, inside and after
    the entry ramp: the R3 flights fly the same reference."""
    traj, _ = traj_of("r3_weave")
    rng = np.random.default_rng(11)
    ts = np.concatenate((np.arange(0, 9501) * 0.002, rng.uniform(0.0, 60.0, 5000),
                         [traj.at, traj.at + traj.ramp, np.nextafter(traj.at, 0.0)]))
    for t in ts:
        a, b = traj.sample(float(t)), traj.sample_vector(float(t))
        for f in ("p_w", "v_w", "a_w", "j_w", "s_w"):
            assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), (t, f)
        assert (a.psi, a.psi_dot, a.psi_ddot) == (b.psi, b.psi_dot, b.psi_ddot)
        # the floats it hands over (Reference.floats) are its arrays' values, those b makes from them
        got, want = a.floats(), b.floats()
        assert all(type(x) is float for v in got for x in v)
        assert np.array(got).tobytes() == np.array(want).tobytes() and [list(v) for v in got] == list(want), t


def test_reference_floats_are_its_arrays_values_made_once():
    """``Reference.floats()`` of a reference made from arrays: their ``tolist``,
    made at the first call and kept (the same object after)."""
    ref = Reference(np.array([1.0, 2.0, 3.0]), np.zeros(3), np.ones(3), np.arange(3.0), -np.ones(3),
                    0.5, 0.0, 0.0)
    f = ref.floats()
    assert f == ([1.0, 2.0, 3.0], [0.0] * 3, [1.0] * 3, [0.0, 1.0, 2.0], [-1.0] * 3)
    assert ref.floats() is f


def test_ramp_warp_is_a_smooth_start():
    """``_ramp``: s, s', s'', s''', s'''' by central differences inside the
    ramp (same tolerance), ``s' = 0`` before and 1 after, every higher
    derivative zero at both ends (the septic smoothstep's promise: snap
    continuous), and ``s = t - t0 - T/2`` after the ramp."""
    t0, T = 0.3, 1.7
    comp = [lambda t, k=k: np.array([_ramp(t, t0, T)[k]]) for k in range(5)]
    ts = times_away_from(t0 + T + 0.5, [t0, t0 + T], 3 * H_BOUND)
    for k in range(4):
        r = fd_excess(comp[k], comp[k + 1], ts)
        assert r <= 1.0, f"derivative {k + 1} of the warp: error {r:.3g} x tolerance"
    for edge in (t0, t0 + T):
        for k in range(2, 5):
            assert abs(_ramp(edge - 1e-9, t0, T)[k]) < 1e-6 and abs(_ramp(edge + 1e-9, t0, T)[k]) < 1e-6
    assert _ramp(t0, t0, T) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert _ramp(t0 + T, t0, T) == (T / 2, 1.0, 0.0, 0.0, 0.0)
    assert _ramp(t0 + T - 1e-12, t0, T)[0] == pytest.approx(T / 2, abs=1e-10)
    assert _ramp(5.0, t0, T)[:2] == (5.0 - t0 - T / 2, 1.0)


# ------------------------------------------------------- yaw in place ---

def test_yaw_in_place_is_smooth_at_its_four_ramp_ends_and_turns_four_times():
    """r3_yaw: hover at ``start`` (p fixed, zero derivatives) while psi, psi_dot,
    psi_ddot are continuous at the ends of both ramps (``delta = 1e-8``, the
    next derivative is below ~30 rad/s^3, so 1e-6), the rate at full speed is
    120 deg/s, and psi ends exactly four turns on (in 15 s: the slow-down
    begins at ``at + 4 turns / rate = 13 s``)."""
    traj, cfg = traj_of("r3_yaw")
    rate = math.radians(120.0)
    assert traj.stop == pytest.approx(traj.at + 4 * 2 * math.pi / rate, abs=1e-12)
    assert traj.stop + traj.ramp <= cfg.duration
    for b in boundaries_of(traj):
        lo, hi = traj.sample(b - 1e-8), traj.sample(b + 1e-8)
        for name in YAW:
            assert getattr(hi, name) == pytest.approx(getattr(lo, name), abs=1e-6), f"{name} at {b}"
    for t in np.linspace(0.0, cfg.duration, 151):
        r = traj.sample(t)
        np.testing.assert_array_equal(r.p_w, cfg.trajectory.start[:3])
        for name in POS[1:]:
            np.testing.assert_array_equal(getattr(r, name), np.zeros(3))
    assert traj.sample(0.5 * (traj.at + traj.ramp + traj.stop)).psi_dot == pytest.approx(rate, abs=1e-15)
    assert traj.sample(cfg.duration).psi == pytest.approx(cfg.trajectory.start[3] + 8 * math.pi, abs=1e-12)
    assert traj.sample(cfg.duration).psi_dot == 0.0
    assert traj.sample(traj.at).psi == cfg.trajectory.start[3]


# ---------------------------------------------------------------- steps ---

def test_step_holds_start_then_target_with_zero_derivatives():
    """r1_step: the deliberate discontinuity. Before ``at`` the start pose,
    from ``at`` on (inclusive) the target, constant on each side, every
    derivative zero (the paper's Fig. 2 step is felt through the errors
    alone); the yaw target is reached the short way round."""
    traj, cfg = traj_of("r1_step")
    start, target = cfg.trajectory.start, cfg.trajectory.target
    for t in (0.0, 0.5, traj.at - 1e-9):
        r = traj.sample(t)
        np.testing.assert_array_equal(r.p_w, start[:3])
        assert r.psi == start[3]
    for t in (traj.at, traj.at + 1e-9, 3.0, cfg.duration, 1e6):
        r = traj.sample(t)
        np.testing.assert_array_equal(r.p_w, target[:3])
        assert r.psi == pytest.approx(start[3] + wrap_pi(target[3] - start[3]), abs=0)
    for t in np.linspace(0.0, cfg.duration, 71):
        r = traj.sample(t)
        for name in POS[1:]:
            np.testing.assert_array_equal(getattr(r, name), np.zeros(3))
        assert (r.psi_dot, r.psi_ddot) == (0.0, 0.0)


@pytest.mark.parametrize("psi0, psi1, expect", [(3.0, -3.0, 3.0 + (2 * math.pi - 6.0)),
                                                (-3.0, 3.0, -3.0 - (2 * math.pi - 6.0)),
                                                (0.0, 3.1316, 3.1316), (0.2, 0.2 + 4 * math.pi, 0.2)])
def test_step_yaw_goes_the_short_way(psi0, psi1, expect):
    """The yaw step ``start_yaw + wrap(target_yaw - start_yaw)``: across the
    +-pi seam it goes the short way (0.28 rad, not 6 rad), and a target whole
    turns away is no step at all."""
    r = Step((0, 0, 0, psi0), (0, 0, 0, psi1), at=1.0).sample(2.0)
    assert r.psi == pytest.approx(expect, abs=1e-12)


def test_side_steps_alternate_and_hold():
    """r2_side_steps: ten steps alternating start -> target -> start, the first
    at ``at``, one every ``period``: on each of the 11 pieces the reference is
    constant (checked at its start, middle and just before its end), with zero
    derivatives; after the tenth (an even count) it holds the start."""
    traj, cfg = traj_of("r2_side_steps")
    start, target = np.array(cfg.trajectory.start[:3]), np.array(cfg.trajectory.target[:3])
    assert (traj.count, traj.period, traj.at) == (10, 4.0, 1.0)
    edges = [0.0] + [traj.at + k * traj.period for k in range(traj.count)] + [cfg.duration + 100.0]
    for k, (a, b) in enumerate(zip(edges, edges[1:])):
        want = target if k % 2 == 1 else start
        assert traj.steps_before(a) == k
        for t in (a, 0.5 * (a + b), b - 1e-9):
            r = traj.sample(t)
            np.testing.assert_array_equal(r.p_w, want, err_msg=f"piece {k} at t={t}")
            for name in POS[1:]:
                np.testing.assert_array_equal(getattr(r, name), np.zeros(3))
            assert (r.psi, r.psi_dot, r.psi_ddot) == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(traj.sample(cfg.duration).p_w, start)


def test_hover_holds_everything():
    """Hover: the start pose at any time, all derivatives zero."""
    r = Hover((1.0, 2.0, 3.0, -0.5)).sample(123.4)
    np.testing.assert_array_equal(r.p_w, (1.0, 2.0, 3.0))
    for name in POS[1:]:
        np.testing.assert_array_equal(getattr(r, name), np.zeros(3))
    assert (r.psi, r.psi_dot, r.psi_ddot) == (-0.5, 0.0, 0.0)


# ----------------------------------------------------------------- teeth ---

def test_the_checks_have_teeth():
    """The derivative check rejects plausible slips in the weave and the yaw:
    a velocity 0.1 % too large, a flipped sign on the ``d1 s''`` term of the
    acceleration, a dropped ``3 d2 s' s''`` in the jerk, ``6 -> 3`` in the snap's
    ``d3 s'^2 s''`` term (the last three live only inside the entry ramp), and
    a yaw rate 0.1 % off; and the continuity check rejects a ramp that ends
    without zero third rate derivative (a quintic warp's snap jump)."""
    traj, cfg = traj_of("r3_weave")
    A, w = Weave.AMP, Weave.FREQ
    ts = times_away_from(cfg.duration, boundaries_of(traj), 3 * H_BOUND)
    ramp_ts = ts[(ts > traj.at) & (ts < traj.at + traj.ramp)]

    def parts(t):
        s, s1, s2, s3, s4 = _ramp(t, traj.at, traj.ramp)
        ph = w * s
        return s1, s2, s3, A * w * np.cos(ph), -A * w ** 2 * np.sin(ph), -A * w ** 3 * np.cos(ph)

    def mutated_a(t):
        s1, s2, s3, d1, d2, d3 = parts(t)
        return d2 * s1 ** 2 - d1 * s2

    def mutated_j(t):
        s1, s2, s3, d1, d2, d3 = parts(t)
        return d3 * s1 ** 3 + d1 * s3

    def mutated_s(t):
        s1, s2, s3, d1, d2, d3 = parts(t)
        return traj.sample(t).s_w - 3 * d3 * s1 ** 2 * s2

    p, v, a, j = (field(traj.sample, n) for n in POS[:4])
    assert fd_excess(p, lambda t: 1.001 * traj.sample(t).v_w, ts) > 100
    assert fd_excess(v, mutated_a, ramp_ts) > 100
    assert fd_excess(a, mutated_j, ramp_ts) > 100
    assert fd_excess(j, mutated_s, ramp_ts) > 100
    assert fd_excess(v, lambda t: traj.sample(t).a_w, ramp_ts) <= 1.0    # and the real ones pass there
    assert fd_excess(j, lambda t: traj.sample(t).s_w, ramp_ts) <= 1.0
    yaw, _ = traj_of("r3_yaw")
    yts = times_away_from(15.0, boundaries_of(yaw), 3 * H_BOUND)
    assert fd_excess(field(yaw.sample, "psi"), lambda t: 1.001 * np.array([yaw.sample(t).psi_dot]), yts) > 100


def test_the_continuity_check_has_teeth(monkeypatch):
    """A warp whose rate is the quintic smoothstep (``r = 10x^3 - 15x^4 + 6x^5``:
    zero rate derivatives only to the second at the ends) leaves p through j
    continuous but makes snap jump at both ends of the entry, by
    ``d1 (60 / T^3)`` with ``d1 = A w cos(w s)`` the weave's d/dtau (14.4 m/s^4
    at the entry's start, 10.6 at its end): the continuity check of the weave
    entry catches it."""
    import offboard.trajectory as trajectory

    monkeypatch.setattr(trajectory, "_ramp", quintic)
    traj, _ = traj_of("r3_weave")
    A, w = Weave.AMP, Weave.FREQ
    for b, tau in ((traj.at, 0.0), (traj.at + traj.ramp, traj.ramp / 2)):
        jump = jumps(traj.sample, b)
        assert all(jump[n] <= 1e-5 for n in POS[:4]), jump
        want = np.abs(A * w * np.cos(w * tau) * 60 / traj.ramp ** 3).max()
        assert jump["s_w"] == pytest.approx(want, rel=1e-4)
        assert jump["s_w"] > 10.0


@pytest.mark.parametrize("scenario", ["hover", "r1_step", "r2_side_steps", "r3_weave", "r3_yaw"])
def test_every_kind_has_the_one_interface(scenario):
    """Each shipped kind, built through the registry: its start pose is the
    config's, its segments tile [0, t_end) in order without gaps, the
    discontinuous kinds say so, and duration is where its motion ends."""
    from offboard.kinds import KINDS
    cfg = load_config(scenario)
    tr = make_trajectory(cfg.trajectory)
    assert type(tr) is KINDS[cfg.trajectory.kind]
    assert tr.start_pose == tuple(cfg.trajectory.start)
    segs = tr.segments(cfg.duration)
    assert segs[0].t_start == 0.0 and segs[-1].t_end == cfg.duration
    assert all(a.t_end == b.t_start for a, b in zip(segs, segs[1:])), segs
    assert len({s.name for s in segs}) == len(segs)
    assert tr.continuous == (cfg.trajectory.kind not in ("step", "side_steps"))
    if math.isfinite(tr.duration):
        t = tr.duration + 0.5                     # after the motion: at rest where it ended
        r = tr.sample(t)
        assert np.allclose(np.concatenate([r.v_w, r.a_w, r.j_w, r.s_w]), 0.0) and r.psi_dot == 0.0


def test_the_weave_segments_are_its_circuits():
    cfg = load_config("r3_weave")
    tr = make_trajectory(cfg.trajectory)
    segs = tr.segments(cfg.duration)
    # 19 s: 1 s hover, then circuits of the warped time (the first holds the entry ramp),
    # three whole ones (R3's metric) and 0.29 s of a fourth when the flight ends
    assert [s.name for s in segs] == ["hover", "circuit 1", "circuit 2", "circuit 3", "circuit 4"]
    for k, s in enumerate(segs[1:-1], start=1):     # circuit k ends where tau reaches k circuits
        assert tr.tau(s.t_end) == pytest.approx(k * tr.CIRCUIT_S, abs=1e-12)
    assert segs[-1].t_end - segs[-1].t_start == pytest.approx(19.0 - 2.0 - 3 * tr.CIRCUIT_S, abs=1e-12)


def test_the_hand_written_inits_of_the_per_pose_dataclasses_are_the_generated_ones():
    """``Reference``, ``Pose`` and ``Reply`` write their fields straight into
    the instance's dict (cheaper than a frozen dataclass's generated
    ``__init__``): their parameters are the fields, in order, with the same
    defaults, each stored under its name; and the instances stay frozen."""
    import dataclasses
    import inspect

    from offboard.controller import Reply
    from offboard.pose_source import Pose

    for cls in (Reference, Pose, Reply):
        fields = dataclasses.fields(cls)
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        assert [p.name for p in params] == [f.name for f in fields], cls
        assert [p.default for p in params] == [inspect.Parameter.empty if f.default is dataclasses.MISSING
                                               else f.default for f in fields], cls
        values = [object() for _ in fields]
        x = cls(*values)
        assert [getattr(x, f.name) for f in fields] == values
        assert vars(x) == {f.name: v for f, v in zip(fields, values)}
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(x, fields[0].name, 1)


def test_a_reference_of_floats_makes_its_arrays_when_read():
    """``Reference.of_floats`` (Weave.sample's): its floats are those given,
    each array field is ``np.array`` of them, made at the first read and kept;
    it reads, copies, pickles, replaces and compares as a reference made from
    arrays, and an unknown attribute is still an AttributeError."""
    import copy
    import dataclasses
    import pickle

    vec = [(1.0, 2.0, 3.0), (0.5, -0.0, 1e-300), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0), (-1.0, -2.0, -3.0)]
    ref = Reference.of_floats(*vec, 0.25, 0.5, -0.5)
    assert ref.floats() == tuple(vec)
    assert "p_w" not in vars(ref)
    first = ref.v_w
    assert first.tobytes() == np.array(vec[1]).tobytes() and ref.v_w is first
    plain = Reference(*(np.array(v) for v in vec), 0.25, 0.5, -0.5)
    for r in (ref, copy.copy(ref), copy.deepcopy(ref), pickle.loads(pickle.dumps(ref)),
              dataclasses.replace(ref, psi=0.25)):
        for f in ("p_w", "v_w", "a_w", "j_w", "s_w"):
            assert getattr(r, f).tobytes() == getattr(plain, f).tobytes(), f
        assert (r.psi, r.psi_dot, r.psi_ddot) == (0.25, 0.5, -0.5)
    assert repr(ref) == repr(plain)
    assert dataclasses.astuple(ref)[5:] == (0.25, 0.5, -0.5)
    assert not hasattr(ref, "nope") and not hasattr(plain, "nope")
    with pytest.raises(dataclasses.FrozenInstanceError):
        ref.p_w = np.zeros(3)
