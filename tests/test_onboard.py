"""The onboard stack without a socket (vehicle_sil/onboard.py): every mode
transition, every command-validity rule, the failsafe's level-and-descend law
and the cascade's thrust projection."""
import math
from types import SimpleNamespace

import pytest

import mavlink_dialect as md
from configs.schema import load_config
from vehicle_sil.attitude import ATTITUDE_LAWS
from vehicle_sil.dynamics import quat_from_yaw, rotation_from_quat
from vehicle_sil.law import failsafe_s_ff, fl_step, hover_state, law_params
from vehicle_sil.onboard import (ACCEPTED, FAILSAFE, FLY, FUTURE, HOLD, STALE, TOO_OLD, CommandGate,
                                 FailsafeGains, Onboard, cascade_thrust, failsafe_accel, vertical_accel_w)

HOLD_US = 200_000
LEVEL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
ZERO = (0.0, 0.0, 0.0)


def _cfg(**over):
    return load_config(None, over or None)


def _onboard(controller="fl", yaw0=0.3):
    cfg = _cfg(controller=controller)
    vp = cfg.vehicle_process
    P = law_params(cfg.control, 0.002)
    gains = FailsafeGains(vp.failsafe_speed_gain, vp.failsafe_accel_max, vp.failsafe_descent_rate)
    return Onboard(P, HOLD_US, gains, yaw0, quat_from_yaw(yaw0), ATTITUDE_LAWS.get(controller),
                   cfg.control.k_theta, cfg.control.k_omega), P


def _imu(fz=9.81):
    return SimpleNamespace(specific_force_b=(0.0, 0.0, fz))


def test_mode_numbers_are_the_dialects():
    m = md.dialect()
    assert (HOLD, FLY, FAILSAFE) == (m.FL_MODE_HOLD, m.FL_MODE_FLY, m.FL_MODE_FAILSAFE)


# ------------------------------------------------------------ command gate --
def test_gate_newest_by_pose_time_wins():
    g = CommandGate(HOLD_US)
    assert g.offer(10_000, 30_000) == ACCEPTED
    assert g.offer(20_000, 32_000) == ACCEPTED
    assert g.newest_us == 20_000 and g.accepted_at_us == 32_000


def test_gate_refuses_older_and_duplicate():
    g = CommandGate(HOLD_US)
    assert g.offer(20_000, 30_000) == ACCEPTED
    assert g.offer(20_000, 31_000) == STALE       # a duplicate
    assert g.offer(10_000, 32_000) == STALE       # reordered: older than the newest
    assert (g.newest_us, g.accepted_at_us) == (20_000, 30_000)


def test_gate_refuses_past_the_hold_age_but_not_at_it():
    g = CommandGate(HOLD_US)
    assert g.offer(100_000, 100_000 + HOLD_US + 1) == TOO_OLD
    assert g.newest_us == -1
    assert g.offer(100_000, 100_000 + HOLD_US) == ACCEPTED


def test_gate_refuses_a_command_from_the_future():
    g = CommandGate(HOLD_US)
    assert g.offer(50_002, 50_000) == FUTURE
    assert g.newest_us == -1                      # it does not lock out the real commands
    assert g.offer(49_000, 50_000) == ACCEPTED


def test_gate_expiry():
    g = CommandGate(HOLD_US)
    assert not g.expired(10**9)                   # never before the first command
    g.offer(0, 4_000)
    assert not g.expired(4_000 + HOLD_US)
    assert g.expired(4_000 + HOLD_US + 1)


# ------------------------------------------------------------------ modes ---
def test_hold_until_the_first_valid_command_then_fly():
    ob, _ = _onboard()
    assert ob.mode == HOLD
    ob.control(0, LEVEL, ZERO, None, _imu(), None)
    assert ob.mode == HOLD
    assert ob.offer_snap(10_000, 5_000, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == FUTURE
    assert ob.mode == HOLD                        # a refused command changes nothing
    assert ob.offer_snap(10_000, 30_000, (1.0, 2.0, 3.0), (0.5, 0.1, 0.0)) == ACCEPTED
    assert ob.mode == FLY and ob.why == "commands from the ground"
    assert ob.s_ff_w == (1.0, 2.0, 3.0) and ob.yaw_ref == (0.5, 0.1, 0.0)


def test_hold_never_times_out():
    ob, _ = _onboard()
    for t in range(0, 2_000_000, 100_000):
        ob.control(t, LEVEL, ZERO, None, _imu(), None)
    assert ob.mode == HOLD


def test_fly_to_failsafe_after_the_hold_time_and_back():
    ob, _ = _onboard()
    ob.offer_snap(10_000, 30_000, ZERO, (0.0, 0.0, 0.0))
    ob.control(30_000 + HOLD_US, LEVEL, ZERO, None, _imu(), None)
    assert ob.mode == FLY
    ob.control(30_000 + HOLD_US + 2_000, LEVEL, ZERO, None, _imu(), None)
    assert ob.mode == FAILSAFE and ob.why == "no command for 0.2 s"
    assert ob.fs_entry == 30_000 + HOLD_US + 2_000
    assert ob.offer_snap(240_000, 250_000, ZERO, (0.0, 0.0, 0.0)) == ACCEPTED
    assert ob.mode == FLY
    ob.control(252_000, LEVEL, ZERO, None, _imu(), None)
    assert ob.fs_entry is None                    # the failsafe's memory is cleared on leaving


def test_ground_lost_is_failsafe_from_any_mode():
    for first in (None, 10_000):
        ob, _ = _onboard()
        if first is not None:
            ob.offer_snap(first, first, ZERO, (0.0, 0.0, 0.0))
        ob.ground_lost("watchdog")
        assert ob.mode == FAILSAFE and ob.why == "watchdog"


def test_stale_command_in_failsafe_does_not_recover():
    ob, _ = _onboard()
    ob.offer_snap(10_000, 20_000, ZERO, (0.0, 0.0, 0.0))
    ob.ground_lost("watchdog")
    assert ob.offer_snap(10_000, 30_000, ZERO, (0.0, 0.0, 0.0)) == STALE
    assert ob.mode == FAILSAFE


# ----------------------------------------------------------- the failsafe ---
def test_failsafe_accel_law():
    g = FailsafeGains(k_vz=2.0, a_max=2.0, descent_rate=0.5)
    assert failsafe_accel(-0.5, g) == 0.0          # descending at the set rate: no command
    assert failsafe_accel(0.0, g) == pytest.approx(-1.0)   # hovering: push down
    assert failsafe_accel(-1.0, g) == pytest.approx(1.0)   # too fast: brake
    assert failsafe_accel(3.0, g) == -2.0          # bounded
    assert failsafe_accel(-5.0, g) == 2.0
    assert failsafe_accel(0.0, FailsafeGains(4.0, 10.0, 0.5)) == pytest.approx(-2.0)  # the gain is read


def test_vertical_accel_from_the_imu():
    assert vertical_accel_w(LEVEL, (0.0, 0.0, 9.81), 9.81) == 0.0
    R = rotation_from_quat(math.cos(0.2), math.sin(0.2), 0.0, 0.0)   # rolled 0.4 rad
    f_b = (0.0, 0.0, 10.0)
    assert vertical_accel_w(R, f_b, 9.81) == pytest.approx(10.0 * math.cos(0.4) - 9.81)


def test_failsafe_levels_and_holds_the_entry_heading():
    """In failsafe the law gets s_ff of the level-and-descend law and holds the
    heading it had on entry: exactly what fl_step gives with those inputs."""
    ob, P = _onboard(yaw0=0.0)
    yaw = 0.7
    R = rotation_from_quat(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    ob.ground_lost("test")
    state0 = ob.thrust
    u, alpha = ob.control(100_000, R, (0.01, -0.02, 0.0), None, _imu(9.81), None)
    assert ob.fs_yaw[0] == pytest.approx(yaw)
    a_cmd = failsafe_accel(0.0, ob.failsafe)      # the IMU saw no vertical acceleration
    u_ref, alpha_ref, _ = fl_step(state0, (0.01, -0.02, 0.0), R, failsafe_s_ff(a_cmd, P.k3),
                                  (yaw, 0.0, 0.0), P, None)
    assert (u, alpha) == (u_ref, alpha_ref)


def test_failsafe_integrates_the_imu_since_entry():
    ob, P = _onboard()
    ob.ground_lost("test")
    for k in range(10):
        ob.control(k * 2000, LEVEL, ZERO, None, _imu(9.81 - 1.0), None)   # sinking at 1 m/s^2
    assert ob.fs_vz == pytest.approx(-1.0 * 10 * P.dt)


# ------------------------------------------------------------- the cascade --
def test_cascade_thrust_projection():
    q_level = (1.0, 0.0, 0.0, 0.0)
    assert cascade_thrust(9.81, q_level, LEVEL, 30.0) == pytest.approx(9.81)
    q_tilt = (math.cos(0.25), math.sin(0.25), 0.0, 0.0)                   # 0.5 rad about x
    assert cascade_thrust(9.81, q_tilt, LEVEL, 30.0) == pytest.approx(9.81 * math.cos(0.5))
    R_tilt = rotation_from_quat(*q_tilt)
    assert cascade_thrust(9.81, q_tilt, R_tilt, 30.0) == pytest.approx(9.81)   # aligned: all of it
    assert cascade_thrust(50.0, q_level, LEVEL, 30.0) == 30.0                 # bounded above
    q_flip = (0.0, 1.0, 0.0, 0.0)
    assert cascade_thrust(9.81, q_flip, LEVEL, 30.0) == 0.0                   # never negative


def test_cascade_holds_level_then_flies_its_target():
    ob, P = _onboard(controller="so3", yaw0=0.0)
    u, _ = ob.control(0, LEVEL, ZERO, (1.0, 0.0, 0.0, 0.0), _imu(), None)
    assert u == pytest.approx(P.gravity) and ob.thrust.u == u
    q_t = (math.cos(0.1), 0.0, math.sin(0.1), 0.0)
    assert ob.offer_attitude(1000, 2000, q_t, ZERO, 12.0) == ACCEPTED and ob.mode == FLY
    u, alpha = ob.control(2000, LEVEL, ZERO, (1.0, 0.0, 0.0, 0.0), _imu(), None)
    assert u == pytest.approx(12.0 * math.cos(0.2))
    assert alpha[1] > 0.0                          # pitching toward the target
    assert all(abs(a) <= P.alpha_max for a in alpha)


def test_fl_fly_uses_the_command():
    ob, P = _onboard(yaw0=0.0)
    ob.offer_snap(0, 0, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))
    state0 = ob.thrust
    u, alpha = ob.control(2000, LEVEL, ZERO, None, _imu(), None)
    u_ref, alpha_ref, _ = fl_step(state0, ZERO, LEVEL, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0), P, None)
    assert (u, alpha) == (u_ref, alpha_ref)
    assert hover_state(P.gravity) == state0


# ---------------------------------------------------------- guard counters --
def _tilted(deg):
    """A body z tilted ``deg`` about body x (row-major R_wb)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


def test_the_tilt_guard_is_counted_as_the_law_takes_it():
    """Entries count the periods it took over in, ticks every period it acted;
    the law's own levelling law is what ran in them."""
    ob, P = _onboard()
    tilt_max = math.degrees(math.acos(P.cos_tilt_max))
    seq = [10, tilt_max + 5, tilt_max + 10, 10, tilt_max + 1, 10]
    for k, deg in enumerate(seq):
        R = _tilted(deg)
        state = ob.thrust
        _, alpha, _ = fl_step(state, ZERO, R, ZERO, ob.yaw_ref, P)
        _, got = ob.control(k * 2000, R, ZERO, None, _imu(), None)
        assert got == alpha
        if deg > tilt_max:        # the levelling override: k3 times the tilt axis, here about body x
            assert alpha[0] == pytest.approx(-P.k3 * R[7])
    assert (ob.tilt_guard_entries, ob.tilt_guard_ticks) == (2, 3)
    assert (ob.low_thrust_entries, ob.low_thrust_ticks) == (0, 0)


def test_the_low_thrust_guard_and_the_failsafe_are_counted():
    ob, P = _onboard()
    ob.thrust = ob.thrust._replace(u=P.u_min, u_des=P.u_min)      # at u_min: the guard takes 1/u_min
    ob.control(0, LEVEL, ZERO, None, _imu(), None)
    assert (ob.low_thrust_entries, ob.low_thrust_ticks) == (1, 1)
    ob.ground_lost("test")
    for k in range(1, 4):
        ob.control(k * 2000, LEVEL, ZERO, None, _imu(), None)
    assert (ob.failsafe_entries, ob.failsafe_ticks) == (1, 3)
    assert ob.counters()["failsafe_ticks"] == 3
    assert set(ob.counters()) >= {"tilt_guard_entries", "low_thrust_ticks"}
