"""The motion-capture pose path's pure parts (issue 12): its configuration keys,
the clock mapping, the ground's pose source (differencing what a bridge leaves
out), the learner trained when the state arrives after its pose, and the SIL's
motion-capture schedule. No sockets."""
import math

import numpy as np
import pytest

import mavlink_dialect as md
from configs.schema import ConfigError, load_config
from mavlink_dialect.differencing import DifferencedVelocity, body_rates_from_attitudes
from offboard.controller import GroundController, nearest_state
from offboard.pose_source import (MAV_ESTIMATOR_TYPE_MOCAP, MocapPoseSource, OdometryPoseSource, Pose,
                                  mocap_offset_us, mocap_to_vehicle_usec)
from vehicle_sil.mocap import MocapSchedule, mocap_odometry_fields

NAN = float("nan")


# ------------------------------------------------------------------ config --
def test_defaults_keep_todays_pose_path():
    s = load_config("r1_step").sensors
    assert s.pose_path == "downlink"
    assert s.mocap_rate_hz == 100.0 and 0.001 <= s.mocap_latency_s <= 0.01


@pytest.mark.parametrize("over, words", [
    ({"pose_path": "radio"}, "'sensors.pose_path' = 'radio' is not one of: downlink, mocap"),
    ({"mocap_rate_hz": 120.0}, "'sensors.mocap_rate_hz' = 120 must divide control.law_rate_hz = 500"),
    ({"mocap_latency_s": -0.001}, "'sensors.mocap_latency_s' = -0.001 is out of range"),
])
def test_bad_mocap_keys_are_one_line(over, words):
    with pytest.raises(ConfigError) as e:
        load_config("r1_step", {"sensors": over})
    assert words in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------- the clocks --
def test_clock_mapping():
    # vehicle clock 2.5 s ahead of the host; the bridge stamps on the host's clock
    off = mocap_offset_us(2_500_000_499)
    assert off == 2_500_000
    assert mocap_offset_us(2_500_000_500) == 2_500_001           # to the nearest us
    assert mocap_offset_us(-1_000_400) == -1_000                  # a vehicle clock behind the host
    assert mocap_offset_us(0, mocap_minus_host_us=300) == -300    # a bridge whose clock leads the host's
    assert mocap_to_vehicle_usec(10_000_000, off) == 12_500_000
    assert mocap_to_vehicle_usec(10_000_000, -1_000) == 9_999_000


# ------------------------------------------------------ ground pose source --
_TX = md.new_mavlink(md.MOCAP_SYSID, md.MOCAP_COMPID)
_TX_VEHICLE = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
_RX = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)


def odometry(t_us, p_w, q_wb, v_w=None, omega_b=None, tx=_TX, estimator=None):
    m = md.dialect()
    p, q, v, w = mocap_odometry_fields(p_w, v_w, q_wb, omega_b)
    msg = m.MAVLink_odometry_message(t_us, m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_LOCAL_NED, *p, list(q), *v, *w,
                                     [NAN] * 21, [NAN] * 21, 0,
                                     m.MAV_ESTIMATOR_TYPE_MOCAP if estimator is None else estimator, 100)
    return _RX.decode(bytearray(md.pack(msg, tx)))


def q_yaw(psi):
    return (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))


def test_estimator_constant_is_the_dialects():
    assert MAV_ESTIMATOR_TYPE_MOCAP == md.dialect().MAV_ESTIMATOR_TYPE_MOCAP


def test_mocap_source_takes_only_the_bridge_and_maps_its_clock():
    src = MocapPoseSource(md.MOCAP_SYSID, 20.0, 0.01)
    msg = odometry(1_000_000, (1.0, 2.0, 3.0), q_yaw(0.3), (0.1, 0.2, 0.3), (0.0, 0.0, 0.5))
    assert src.accept(msg) is None and src.unmapped == 1          # no offset yet
    src.offset_us = -400_000
    pose = src.accept(msg)
    assert pose.t_usec == 600_000
    np.testing.assert_allclose(pose.p_w, (1.0, 2.0, 3.0), rtol=1e-6)
    np.testing.assert_allclose(pose.v_w, (0.1, 0.2, 0.3), rtol=1e-6)
    np.testing.assert_allclose(pose.omega_b, (0.0, 0.0, 0.5), atol=1e-7)
    np.testing.assert_allclose(pose.q_wb, q_yaw(0.3), atol=1e-7)
    # the vehicle's own ODOMETRY, or another estimator's, is not the motion-capture system's
    assert src.accept(odometry(1_010_000, (1, 2, 3), q_yaw(0.3), tx=_TX_VEHICLE)) is None
    assert src.accept(odometry(1_010_000, (1, 2, 3), q_yaw(0.3), estimator=1)) is None
    assert src.foreign == 2
    # a NaN position is refused; so is a frame that does not advance the clock
    assert src.accept(odometry(1_020_000, (NAN, 2, 3), q_yaw(0.3))) is None
    assert src.accept(odometry(1_000_000, (1, 2, 3), q_yaw(0.3))) is None
    assert src.rejected == 2
    # and the downlink's source refuses what a bridge without velocity sends (today's behaviour)
    assert OdometryPoseSource().accept(odometry(1_030_000, (1, 2, 3), q_yaw(0.3))) is None


def test_missing_velocity_is_the_r3_pose_paths_differencing():
    """NaN velocity: the ground runs the very filter the SIL runs for R3
    (velocity_source: differentiated), over the bridge's own intervals."""
    T, fc = 0.01, 20.0
    src = MocapPoseSource(md.MOCAP_SYSID, fc, T, p0_w=(0.0, 0.0, 1.0), offset_us=0)
    ref = DifferencedVelocity(fc, T, (0.0, 0.0, 1.0))
    rng = np.random.default_rng(3)
    t_us = 0
    for k in range(60):
        t_us += 10_000 if k != 30 else 30_000                     # a 20 ms hole: two frames missed
        p = (0.5 * math.sin(t_us * 1e-6), 0.3 * t_us * 1e-6, 1.0 + 1e-3 * rng.standard_normal())
        pose = src.accept(odometry(t_us, p, q_yaw(0.0)))
        p32 = tuple(pose.p_w)                                     # what the wire carried (float32)
        want = ref.update(p32, None if k == 0 else (10_000 if k != 30 else 30_000) * 1e-6)
        np.testing.assert_allclose(pose.v_w, want, rtol=0, atol=1e-12)
    assert src.differenced_v == 60
    # the filter tracks the true velocity (0.5 cos t, 0.3, 0) with its lag
    assert abs(pose.v_w[1] - 0.3) < 0.01


def test_missing_rates_come_from_successive_attitudes():
    src = MocapPoseSource(md.MOCAP_SYSID, 20.0, 0.01, offset_us=0)
    w = np.array([0.4, -0.7, 1.3])                                # rad/s, body FLU, constant
    ang = np.linalg.norm(w)
    n = w / ang
    for k in range(5):
        th = ang * 0.01 * k
        q = (math.cos(th / 2), *(math.sin(th / 2) * n))
        pose = src.accept(odometry(10_000 * k + 10_000, (0, 0, 1), q))
    np.testing.assert_allclose(pose.omega_b, w, rtol=1e-5)        # float32 quaternions on the wire
    assert src.differenced_w == 5


def test_body_rates_take_the_short_way():
    w = body_rates_from_attitudes((1, 0, 0, 0), (-math.cos(0.05), 0, 0, -math.sin(0.05)), 0.1)
    np.testing.assert_allclose(w, (0, 0, 1.0), rtol=1e-12)
    assert body_rates_from_attitudes((1, 0, 0, 0), (1, 0, 0, 0), 0.01) == (0.0, 0.0, 0.0)


# ---------------------------------------------- the state after its pose --
def _poses(n=120, T_us=10_000):
    """A yawing, climbing, weaving flight's poses and the thrust of each."""
    out = []
    for k in range(n):
        t = (k + 1) * T_us * 1e-6
        p = np.array([0.8 * math.sin(1.3 * t), 0.5 * math.sin(2.1 * t), 1.0 + 0.2 * t])
        v = np.array([1.04 * math.cos(1.3 * t), 1.05 * math.cos(2.1 * t), 0.2])
        psi, phi = 0.4 * t, 0.1 * math.sin(3 * t)
        q = np.array([math.cos(psi / 2) * math.cos(phi / 2), math.cos(psi / 2) * math.sin(phi / 2),
                      math.sin(psi / 2) * math.sin(phi / 2), math.sin(psi / 2) * math.cos(phi / 2)])
        pose = Pose((k + 1) * T_us, p, v, q, np.array([0.3 * math.cos(3 * t), 0.0, 0.4]))
        out.append((pose, (9.81 + 0.5 * math.sin(4 * t), 2.0 * math.cos(4 * t), 9.9)))
    return out


def _fly(comp, order, lag=0, drop=()):
    """Replies of a ground fed poses and states in an order: ``downlink``: state
    then pose (today), on the downlink path; ``mocap``: the same order on the
    motion-capture path; ``late``: each state ``lag`` poses after its pose."""
    path = "downlink" if order == "downlink" else "mocap"
    cfg = load_config("r1_step", {"compensation": comp, "sensors": {"pose_path": path}})
    ctl = GroundController(cfg)
    pairs = []
    if comp == "issgpr":
        # the training pairs as the learner forms them (LearnedDisturbance._pair: both paths, and
        # observe hands its pair to the model in the same call as the prediction, not by update)
        make = ctl.disturbance._pair

        def pair(*args):
            out = make(*args)
            if out is not None:
                pairs.append((np.array(out[0]), np.array(out[1])))
            return out
        ctl.disturbance._pair = pair
    else:
        obs = ctl.disturbance.est.observe
        ctl.disturbance.est.observe = lambda *a, **k: (pairs.append((a[0], a[4])), obs(*a, **k))[1]
    seq = _poses()
    replies = []
    for i, (pose, st) in enumerate(seq):
        if order != "late" and i not in drop:
            ctl.on_vehicle_state(pose.t_usec, *st)
        replies.append(ctl.on_pose(pose, fresh=i != 70))
        j = i - lag
        if order == "late" and j >= 0 and j not in drop:
            ctl.on_vehicle_state(seq[j][0].t_usec, *seq[j][1])
    return ctl, replies, pairs


@pytest.mark.parametrize("comp", ["issgpr", "l1"])
def test_state_with_the_pose_is_bit_identical_to_the_downlink_path(comp):
    _, a, pa = _fly(comp, "downlink")
    _, b, pb = _fly(comp, "mocap")
    for ra, rb in zip(a, b):
        for x, y in ((ra.f_e, rb.f_e), (ra.f_e_dot, rb.f_e_dot), (ra.f_e_ddot, rb.f_e_ddot), (ra.s_ff_w, rb.s_ff_w)):
            assert np.array_equal(x, y)
    assert len(a) == len(b) == 120 and np.abs(a[-1].f_e).max() > 0.01
    assert len(pa) == len(pb) > 50
    assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(pa, pb))
    # a lost state: the same pairs (none across it); the reply to that pose uses the
    # latest u on the mocap path where the downlink path had none
    _, a, pa = _fly(comp, "downlink", drop=(40,))
    _, b, pb = _fly(comp, "mocap", drop=(40,))
    assert len(pa) == len(pb) and all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
                                      for x, y in zip(pa, pb))
    assert all(np.array_equal(ra.f_e, rb.f_e) for ra, rb in zip(a, b))


@pytest.mark.parametrize("comp", ["issgpr", "l1"])
@pytest.mark.parametrize("lag", [1, 3])
def test_states_k_poses_late_train_on_the_same_pairs(comp, lag):
    _, a, pa = _fly(comp, "mocap", drop=(40,))
    ctl, b, pb = _fly(comp, "late", lag=lag, drop=(40,))
    # every pair trained on, in the same order, except the last lag poses' (their states never came)
    n = len(pb)
    assert n >= len(pa) - lag - 1 and n > 50
    for (xa, ya), (xb, yb) in zip(pa[:n], pb):
        if comp == "issgpr":
            assert np.array_equal(xa, xb) and np.array_equal(ya, yb)
        else:
            assert xa == xb and ya == yb                              # t and u of each L1 sample
    assert ctl.untrained == 1 and len(ctl.pending) == lag           # pose 40's state was lost
    # answered at once with the latest u: not the same replies, but close to them
    fa = np.array([r.f_e for r in a])
    fb = np.array([r.f_e for r in b])
    assert not np.array_equal(fa, fb)
    assert np.abs(fa - fb).max() < 0.2 * max(np.abs(fa).max(), 1e-3)


def test_nearest_state_within_tolerance():
    sts = [(10_000, 1.0), (20_000, 2.0), (30_000, 3.0)]
    assert nearest_state(sts, 20_400, 2_500) == (20_000, 2.0)
    assert nearest_state(sts, 24_900, 2_500) is None
    assert nearest_state(sts, 27_600, 2_500) == (30_000, 3.0)


# ------------------------------------------------ the SIL's motion capture --
def test_mocap_schedule():
    s = MocapSchedule(500.0, 100.0, 0.006)
    assert [k for k in range(12) if s.due(k)] == [0, 5, 10]
    assert s.arrival_us(20_000) == 26_000
    assert s.answer_due_us(20_000, 10_000) == 36_000               # t + L_mocap + L_up
    assert s.stamp_us(20_000) == 20_000
    assert MocapSchedule(500.0, 250.0, 0.0, clock_origin_us=7).stamp_us(4_000) == 4_007
    with pytest.raises(ValueError, match="must divide the law rate"):
        MocapSchedule(500.0, 120.0, 0.006)


def test_mocap_fields_leave_out_what_is_not_measured():
    p, q, v, w = mocap_odometry_fields((1.0, 2.0, 3.0), None, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3))
    assert p == (2.0, 1.0, -3.0) and all(math.isnan(x) for x in v) and w == (0.1, -0.2, -0.3)


def test_mocap_source_checks_values_as_the_wire_does_but_lets_nan_twist_through():
    src = MocapPoseSource(md.MOCAP_SYSID, 20.0, 0.01, offset_us=0)
    assert src.accept(odometry(10_000, (1, 2, 3), q_yaw(0.1))) is not None          # NaN v, w: differenced
    assert src.accept(odometry(20_000, (2e6, 2, 3), q_yaw(0.1))) is None            # absurd position
    assert src.accept(odometry(30_000, (1, 2, 3), q_yaw(0.1), v_w=(2e4, 0, 0))) is None
    assert src.accept(odometry(40_000, (1, 2, 3), q_yaw(0.1), omega_b=(0, 0, math.inf))) is not None
    assert src.rejected == 2
