"""The envelope check of a planned reference (tools/envelope.py): a gentle
plan passes, an aggressive one is refused with one line naming the quantity,
the peak, the limit, the time and the segment; a discontinuous reference is
exempt when the caller says so; the rotor check uses the mixer's own
allocation and catches what the planning limits miss (yaw torque is costly:
``k_m / k_f`` is 2.4 cm of lever arm against 12 cm for roll and pitch)."""
import math
import re

import numpy as np
import pytest

from configs.schema import load_config
from offboard.flatness import flat_state
from offboard.minsnap import MinSnap
from offboard.kinds import make_trajectory
from offboard.trajectory import Reference
from tools.envelope import EXEMPT, check, interval, rotor_thrusts
from vehicle_sil.dynamics import Mixer

SQUARE = [(1.0, 0.0, 1.5, 0.0), (1.0, 1.0, 1.5, 0.5), (0.0, 1.0, 1.8, 1.0), (0.0, 0.0, 1.5, 0.0)]


def gentle():
    return MinSnap((0.0, 0.0, 1.5, 0.0), SQUARE, max_speed=1.0, max_accel=1.5)


def aggressive():
    """Four waypoints 3 m apart, 0.5 s apart."""
    W = [(3.0, 0.0, 1.5, 0.0), (3.0, 3.0, 1.5, 0.0), (0.0, 3.0, 1.5, 0.0), (0.0, 0.0, 1.5, 0.0)]
    return MinSnap((0.0, 0.0, 1.5, 0.0), W, times=[0.5, 1.0, 1.5, 2.0])


def leg_of(plan, t):
    return next(s.name for s in plan.segments if s.t_start <= t <= s.t_end)


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_a_gentle_plan_is_within_every_limit(plant):
    env = check(gentle(), load_config("hover", {"plant": plant}))
    assert env.ok and env.violations() == [] and env.error_line() is None
    assert env.table().endswith("within every limit")
    names = [p.quantity for p in env.peaks]
    assert names[:9] == ["speed", "acceleration", "jerk", "snap", "thrust max", "thrust min", "tilt",
                         "body rate", "angular acceleration"]
    assert ("rotor thrust max" in names) == (plant == "rotors")
    peak = {p.quantity: p for p in env.peaks}
    # max_speed of the planner, met within its tolerance (sampled, so not above)
    assert 0.99 < peak["speed"].value <= 1.0 + 1e-6
    assert 9.0 < peak["thrust min"].value < 9.81 < peak["thrust max"].value < 11.0
    for p in env.peaks:
        assert p.segment == leg_of(gentle(), p.t)


def test_an_aggressive_plan_is_refused_naming_its_segment():
    plan = aggressive()
    env = check(plan, load_config("hover"))
    bad = env.violations()
    assert {p.quantity for p in bad} >= {"thrust max", "tilt", "angular acceleration"}
    line = env.error_line()
    first = bad[0]
    assert first.t == min(p.t for p in bad)
    assert line == first.line() and "\n" not in line
    assert first.segment == leg_of(plan, first.t) and line.endswith(f"({first.segment})")
    assert f"at t = {first.t:.2f} s" in line and first.limit_key in line
    assert "OVER" in env.table() and env.table().splitlines()[-1] == f"{len(bad)} over: {line}"


def test_the_error_line_reads_as_specified():
    """A plan at 52 deg of tilt in leg 2 against a 45 deg planning limit."""
    plan = MinSnap((0.0, 0.0, 1.5, 0.0), [(3, 0, 1.5, 0), (3, 3, 1.5, 0), (0, 3, 1.5, 0), (0, 0, 1.5, 0)],
                   times=[3.0, 6.0, 6.3, 9.3])
    env = check(plan, load_config("hover", {"planning": {"tilt_max_deg": 45.0}}))
    assert [p.quantity for p in env.violations()] == ["tilt"]
    line = env.error_line()
    m = re.fullmatch(r"tilt (\d+\.\d) deg > planning\.tilt_max_deg 45 at t = (\d+\.\d\d) s "
                     r"\((leg \d)\)", line)
    assert m, line
    tilt, t, leg = float(m[1]), float(m[2]), m[3]
    assert 50.0 < tilt < 55.0 and leg == "leg 2" == leg_of(plan, t)
    # the peak is the flat map's, at the time it names
    assert abs(flat_state(plan.sample(t)).tilt_deg - tilt) < 0.1


@pytest.mark.parametrize("scenario", ["r1_step", "r2_side_steps"])
def test_discontinuous_references_are_exempt_when_the_caller_says_so(scenario):
    cfg = load_config(scenario)
    env = check(make_trajectory(cfg.trajectory), cfg, exempt=True)
    assert env.exempt and env.ok and env.peaks == () and env.error_line() is None
    assert EXEMPT in env.table() and env.table() == "envelope: exempt (discontinuous by design)"


def yaw_turn(T):
    """3 rad of yaw in place in T seconds."""
    return MinSnap((0.0, 0.0, 1.5, 0.0), [(0.0, 0.0, 1.5, 3.0)], times=[T])


def test_the_rotor_check_catches_what_the_planning_limits_miss():
    """A 3 rad yaw turn in 0.8 s asks 44 rad/s^2 of yaw acceleration, well inside
    planning.alpha_max, but its yaw torque needs more than the hover thrust's
    difference between the rotor pairs: one pair would have to pull down."""
    cfg = load_config("hover", {"plant": "rotors"})
    env = check(yaw_turn(0.8), cfg)
    bad = env.violations()
    assert [p.quantity for p in bad] == ["rotor thrust min"]
    assert bad[0].value < 0.0 and bad[0].detail.startswith("rotor ")
    assert re.fullmatch(r"rotor thrust min \(rotor \d\) -\d\.\d\d N < mixer f_min 0 "
                        r"at t = \d\.\d\d s \(leg 1\)", env.error_line())
    peak = {p.quantity: p for p in env.peaks}
    assert 30.0 < peak["angular acceleration"].value < cfg.planning.alpha_max
    assert peak["angular acceleration"].detail == "body z"
    # the ideal plant has no rotors to run out of, and a slower turn fits them
    assert check(yaw_turn(0.8), load_config("hover")).ok
    assert check(yaw_turn(2.0), cfg).ok


def test_the_rotor_check_catches_thrust_beyond_the_rotor_range():
    """Weaker rotors (w_max 650 rad/s: 2.35 N a rotor, thrust to weight 1.5)
    and a 1 m climb in 1.2 s (6.5 m/s^2 up at most: 2.65 N a rotor)."""
    cfg = load_config("hover", {"plant": "rotors", "vehicle": {"rotor_speed_max": 650.0}})
    climb = MinSnap((0.0, 0.0, 1.0, 0.0), [(0.0, 0.0, 2.0, 0.0)], times=[1.2])
    env = check(climb, cfg)
    assert [p.quantity for p in env.violations()] == ["rotor thrust max"]
    p = env.violations()[0]
    f_max = cfg.vehicle.thrust_coefficient * cfg.vehicle.rotor_speed_max ** 2
    assert p.limit == f_max and p.value > f_max
    assert p.value == pytest.approx(cfg.vehicle.mass * flat_state(climb.sample(p.t)).u / 4, rel=1e-9)
    assert env.error_line().startswith("rotor thrust max (rotor ") and " N > mixer f_max 2.353 at t = " \
        in env.error_line()


def test_rotor_thrusts_are_the_mixers_own_allocation():
    """Where the mixer does not saturate, ``rotor_thrusts`` is what it commands;
    where the plan's demand is out of range, the mixer reports saturation."""
    cfg = load_config("hover", {"plant": "rotors"})
    mixer = Mixer(cfg.vehicle)
    for plan in (gentle(), yaw_turn(0.8)):
        ts = np.linspace(plan.t0, plan.t_end, 97)
        F = flat_state([plan.sample(t) for t in ts], cfg.control.gravity, convention="zyx")
        f = rotor_thrusts(mixer, F.u, F.alpha_b, F.omega_b)
        for k in range(len(ts)):
            got, sat = mixer.thrusts(F.u[k], *F.alpha_b[k], *F.omega_b[k])
            inside = bool(((f[k] >= 0.0) & (f[k] <= mixer.f_max)).all())
            assert sat != inside
            if inside:
                assert np.allclose(got, f[k], rtol=1e-12, atol=1e-12)


def test_the_span_checked():
    cfg = load_config("r3_weave")
    assert interval(make_trajectory(cfg.trajectory), cfg) == (0.0, cfg.duration)
    p = MinSnap((0, 0, 1, 0), SQUARE, at=2.0, times=[3.0, 4.0, 5.0, 6.0])
    env = check(p, load_config("hover"), dt=0.01)
    assert (env.t_start, env.t_end) == (2.0, 6.0)
    assert "over t = 2.00 .. 6.00 s, sampled every 10 ms (401 samples)" in env.table()
    env = check(p, load_config("hover"), dt=0.01, t_start=3.0, t_end=4.0)
    assert (env.t_start, env.t_end) == (3.0, 4.0) and all(3.0 <= q.t <= 4.0 for q in env.peaks)
    # the weave: its segments are its circuits; within the limits on the rotor plant it flies
    env = check(make_trajectory(cfg.trajectory), cfg, dt=0.01)
    assert env.ok and all(q.segment == "hover" or q.segment.startswith("circuit ") for q in env.peaks)
    assert 30.0 < {q.quantity: q for q in env.peaks}["tilt"].value < 40.0


class _FreeFall:
    """A reference with a moment of free fall at t = 1 s (not a plan anyone
    should fly): the flat map is singular there."""

    duration = 2.0

    def sample(self, t):
        a = np.array([0.0, 0.0, -9.81 * math.exp(-((t - 1.0) / 0.2) ** 2)])
        return Reference(np.zeros(3), np.zeros(3), a, np.array([0.1, 0.0, 0.0]), np.zeros(3), 0.0, 0.0, 0.0)


def test_a_singular_sample_is_a_violation_not_an_exception():
    env = check(_FreeFall(), load_config("hover"), dt=0.01)
    bad = {p.quantity: p for p in env.violations()}
    assert bad["thrust min"].value < 1e-9 and abs(bad["thrust min"].t - 1.0) < 1e-9
    assert bad["body rate"].value == math.inf and abs(bad["body rate"].t - 1.0) < 1e-9
    assert bad["tilt"].value == math.inf
    assert env.error_line() == "thrust min 0.00 m/s^2 < planning.u_min 3 at t = 1.00 s"
    assert bad["body rate"].detail == "singular" and "body rate (singular)" in env.table()


@pytest.mark.parametrize("dt", [0.0, -1.0, float("nan"), "0.01"])
def test_a_bad_step_is_refused(dt):
    with pytest.raises(ValueError, match="dt"):
        check(gentle(), load_config("hover"), dt=dt)
