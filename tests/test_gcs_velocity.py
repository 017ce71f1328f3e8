"""Velocity setpoints (issue 13): the commanded reference reaches a velocity and keeps it, continuous
through snap at every re-plan, stopping before the fence and on the stream's loss. Pure: no sockets."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from offboard.commanded import FENCE_MARGIN_M, MAX_YAW_RATE, OVERRUN_OK, Commanded, VelocityPlan
from offboard.geofence import Geofence

A_MAX = 1.0
V_MAX = 1.0
FENCE = Geofence((-2.5, -2.5, 0.0), (2.5, 2.5, 3.0))
START = (0.0, 0.0, 1.5, 0.3)


def _vec(r):
    return [r.p_w, r.v_w, r.a_w, r.j_w, r.s_w, np.array([r.psi, r.psi_dot, r.psi_ddot])]


def _jump(a, b) -> float:
    return max(float(np.max(np.abs(x - y))) for x, y in zip(_vec(a), _vec(b)))


def _fly(c: Commanded, t: float, v, yaw=None, rate=None, fence=FENCE):
    """Re-plan at ``t``, checking the reference does not jump there (position..snap, yaw..its acceleration)."""
    before = c.sample(t)
    why = c.plan_velocity(v, yaw, rate, t, A_MAX, fence=fence, max_speed=V_MAX)
    assert _jump(before, c.sample(t)) < 1e-9
    return why


def _piece_joints(c: Commanded) -> float:
    """The largest jump where one piece of the velocity plan hands over to the next."""
    plan = c.plan
    assert isinstance(plan, VelocityPlan)
    return max([_jump(p[1].sample(q[0]), q[1].sample(q[0])) for p, q in itertools.pairwise(plan.pieces)] + [0.0])


def _peaks(c: Commanded, t0: float, t1: float, dt: float = 0.005):
    ts = np.arange(t0, t1, dt)
    v = max(float(np.linalg.norm(c.sample(t).v_w)) for t in ts)
    a = max(float(np.linalg.norm(c.sample(t).a_w)) for t in ts)
    return v, a


def test_reaches_the_velocity_and_keeps_it_continuous_through_snap():
    c = Commanded(START)
    assert _fly(c, 1.0, (0.6, -0.3, 0.1)) is None
    assert _piece_joints(c) < 1e-9
    assert c.plan.pieces[0][1].limit_ratio <= 1.0 + 1e-6     # from rest: within the limits
    t_cruise = c.plan.pieces[1][0]
    for t in np.linspace(t_cruise, t_cruise + 1.0, 11):
        r = c.sample(float(t))
        assert np.max(np.abs(r.v_w - (0.6, -0.3, 0.1))) < 1e-9
        assert np.max(np.abs(r.a_w)) < 1e-9 and abs(r.psi - START[3]) < 1e-9
    # re-plans in the middle of the transitions: no jump; a reversal still accelerating the other way
    # exceeds the acceleration limit by its limit_ratio (at most OVERRUN_OK), never the speed limit
    t = 1.0
    for v in [(-0.5, 0.5, 0.0), (0.0, 0.0, -0.2), (0.7, 0.0, 0.0)]:
        t += 0.37
        assert _fly(c, t, v) is None
        assert _piece_joints(c) < 1e-9
        ratio = c.plan.pieces[0][1].limit_ratio
        assert ratio <= OVERRUN_OK
        end = c.plan.pieces[1][0]
        v_pk, a_pk = _peaks(c, t, end)
        assert a_pk <= A_MAX * max(1.0, ratio) * (1 + 1e-3) and v_pk <= V_MAX * (1 + 1e-6)
    assert np.max(np.abs(c.sample(end + 0.5).v_w - (0.7, 0.0, 0.0))) < 1e-9


def test_yaw_rate_is_integrated_and_yaw_is_held():
    c = Commanded(START)
    assert _fly(c, 0.0, (0.2, 0.0, 0.0), rate=0.5, fence=None) is None
    t1 = c.plan.pieces[1][0]
    r1, r2 = c.sample(t1), c.sample(t1 + 2.0)
    assert abs(r2.psi - r1.psi - 1.0) < 1e-9 and abs(r2.psi_dot - 0.5) < 1e-12
    assert _fly(c, t1 + 2.5, (0.2, 0.0, 0.0), yaw=-1.0, fence=None) is None   # a yaw: reached and held
    t2 = c.plan.pieces[1][0]
    assert abs(math.remainder(c.sample(t2 + 1.0).psi + 1.0, 2 * math.pi)) < 1e-9
    assert abs(c.sample(t2 + 1.0).psi_dot) < 1e-12
    ts = np.arange(0.0, t2 + 1.0, 0.005)
    assert max(abs(c.sample(float(t)).psi_dot) for t in ts) <= MAX_YAW_RATE * (1 + 1e-3)


@pytest.mark.parametrize("v", [(0.8, 0.0, 0.0), (-0.5, -0.6, 0.0), (0.3, 0.4, 0.5), (0.0, 0.0, -0.5)])
def test_stops_before_the_fence(v):
    c = Commanded(START)
    assert _fly(c, 0.0, v) is None
    assert _piece_joints(c) < 1e-9
    assert math.isfinite(c.plan.t_end)                     # it ends: a stop is planned
    ts = np.arange(0.0, c.plan.t_end + 5.0, 0.01)
    ps = np.array([c.sample(float(t)).p_w for t in ts])
    assert all(FENCE.contains(p) for p in ps)
    rest = c.sample(c.plan.t_end + 5.0)
    assert np.max(np.abs(rest.v_w)) < 1e-12
    # it stopped at the wall it was heading for, FENCE_MARGIN_M inside
    gap = FENCE.time_to_exit(rest.p_w, v) * float(np.linalg.norm(v))      # along the line it flew
    assert abs(gap - FENCE_MARGIN_M) < 1e-6


def test_a_velocity_too_late_to_stop_for_stops_now():
    c = Commanded((2.3, 0.0, 1.5, 0.0))
    why = _fly(c, 0.0, (1.0, 0.0, 0.0))
    assert why is not None and why.startswith("fence")
    ts = np.arange(0.0, 10.0, 0.01)
    assert all(FENCE.contains(c.sample(float(t)).p_w) for t in ts)
    assert np.max(np.abs(c.sample(10.0).v_w)) < 1e-12


def test_hold_after_loss_comes_to_rest_without_a_jump():
    c = Commanded(START)
    _fly(c, 0.0, (0.5, 0.0, 0.0), fence=None)
    t = c.plan.pieces[1][0] + 0.5                         # cruising
    before = c.sample(t)
    c.hold(t, A_MAX)
    assert _jump(before, c.sample(t)) < 1e-9
    assert _piece_joints(c) < 1e-9
    stop = c.plan.t_end
    assert math.isfinite(stop) and c.at_rest(stop + 0.01)
    ps = [c.sample(float(x)).p_w[0] for x in np.arange(t, stop + 1.0, 0.01)]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(ps))        # no overshoot and back
    _, a_pk = _peaks(c, t, stop)
    assert a_pk <= A_MAX * (1 + 1e-3)


def test_position_after_velocity_plans_from_the_moving_reference():
    c = Commanded(START)
    _fly(c, 0.0, (0.5, 0.0, 0.0))
    t = c.plan.pieces[1][0] + 0.2
    before = c.sample(t)
    assert c.plan_to((1.0, 1.0, 1.5), None, t, V_MAX, A_MAX, fence=FENCE) is None
    assert _jump(before, c.sample(t)) < 1e-9
    assert np.max(np.abs(c.sample(c.end_time() + 0.1).p_w - (1.0, 1.0, 1.5))) < 1e-9


def test_the_node_clips_a_speed_above_the_limit_and_says_so_once():
    """GcsFace._clip_speed alone (no socket): the direction kept, the norm at gcs.max_speed_m_s, one STATUSTEXT."""
    from offboard.gcs import GcsFace
    from offboard.setpoints import VELOCITY, Setpoint

    face = object.__new__(GcsFace)
    said = []
    face._say = lambda text, severity=0: said.append(text)
    face.max_speed, face.last_clip, face.counts = V_MAX, "", {"setpoints_clipped": 0}
    fast = Setpoint(VELOCITY, None, (3.0, 4.0, 0.0), None, None, 2.0, 0.0)
    for _ in range(3):
        sp = face._clip_speed(fast)
    assert np.allclose(sp.v_w, (0.6, 0.8, 0.0)) and sp.yaw_rate_w == MAX_YAW_RATE
    assert len(said) == 1 and "speed 5.00 m/s clipped to 1 m/s" in said[0] and "yaw rate" in said[0]
    assert face.counts["setpoints_clipped"] == 3
    slow = Setpoint(VELOCITY, None, (0.3, 0.0, 0.0), None, None, None, 0.0)
    assert face._clip_speed(slow) is slow and face.last_clip == ""
