"""The onboard life cycle (vehicle_sil/onboard.py, issue 13): each command's
preconditions, the link-loss failsafe in every mode, the mode numbers on the
wire, and today's stack untouched without the floor."""
from types import SimpleNamespace

import pytest

from configs.schema import load_config
from vehicle_sil.law import law_params
from vehicle_sil.onboard import (ARMED, DISARMED, FAILSAFE, FLY, HOLD, LAND, MODE_NAMES, SYSTEM_STATE, TAKEOFF,
                                 FailsafeGains, Onboard, is_armed, life_params, smoothstep_thrust)

TICK = 2000
LEVEL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
STILL = (0.0, 0.0, 0.0)


def _onboard(start="landed", z0=1.0):
    cfg = load_config("hover", {"floor": {"enabled": True}, "lifecycle": {"start": start},
                                "trajectory": {"start": [0.0, 0.0, z0, 0.0]}})
    c = cfg.control
    ob = Onboard(law_params(c, 0.002), 200_000, FailsafeGains(2.0, 2.0, 0.5), 0.0, (1.0, 0.0, 0.0, 0.0),
                 life=life_params(cfg))
    return ob


def _imu(contact=True, vz=0.0):
    return SimpleNamespace(in_contact=contact, v_w=(0.0, 0.0, vz), specific_force_b=(0.0, 0.0, 9.81))


def _tick(ob, t_us, imu, cmd=True):
    if cmd:
        ob.offer_snap(t_us, t_us, STILL, STILL)
    return ob.control(t_us, LEVEL, STILL, None, imu, None)


def _armed(ob, t=0):
    _tick(ob, t, _imu())
    assert ob.arm(t) == (True, "armed")
    return t


def test_mode_numbers_on_the_wire_keep_their_meaning():
    assert (HOLD, FLY, FAILSAFE) == (0, 1, 2)                     # the dialect's FL_MODE, unchanged
    assert (DISARMED, ARMED, TAKEOFF, LAND) == (3, 4, 5, 6)
    assert set(MODE_NAMES) == set(SYSTEM_STATE) == set(range(7))
    assert not is_armed(DISARMED) and all(is_armed(m) for m in (HOLD, FLY, FAILSAFE, ARMED, TAKEOFF, LAND))


def test_without_the_floor_the_stack_is_todays():
    cfg = load_config("hover")
    assert life_params(cfg) is None
    ob = Onboard(law_params(cfg.control, 0.002), 200_000, FailsafeGains(2.0, 2.0, 0.5), 0.0, (1.0, 0.0, 0.0, 0.0))
    assert ob.mode == HOLD and set(ob.counters()) == {
        "tilt_guard_entries", "tilt_guard_ticks", "low_thrust_entries", "low_thrust_ticks",
        "failsafe_entries", "failsafe_ticks"}
    assert ob.arm(0)[0] is False and ob.takeoff(0)[0] is False
    ob.ground_lost("lost")
    assert ob.mode == FAILSAFE


def test_a_landed_start_is_disarmed_with_the_rotors_stopped_and_commands_do_not_fly_it():
    ob = _onboard()
    assert ob.mode == DISARMED
    for k in range(50):
        assert _tick(ob, k * TICK, _imu()) == (0.0, STILL)
    assert ob.mode == DISARMED


def test_arm_only_disarmed_on_the_floor_with_a_healthy_link():
    ob = _onboard()
    assert ob.arm(0) == (False, "link not healthy: no valid command from the ground")   # no command yet
    _tick(ob, 0, _imu(contact=False))
    assert ob.arm(0) == (False, "not on the floor")
    _tick(ob, TICK, _imu())
    assert ob.arm(300_000 + TICK) == (False, "link not healthy: no valid command from the ground")  # expired
    assert ob.arm(TICK) == (True, "armed") and ob.mode == ARMED
    assert ob.arm(TICK) == (False, "already armed")
    ob2 = _onboard()
    _tick(ob2, 0, _imu())
    ob2.ground_lost("ground lost")
    assert ob2.mode == DISARMED and ob2.arm(0)[0] is False            # link lost on the floor: stays disarmed
    assert ob.counters()["refusals"] == 4 and ob2.counters()["link_loss_on_floor"] == 1


def test_the_spool_up_is_smooth_and_ends_at_idle_with_zero_rate():
    u, ud = smoothstep_thrust(0, 0, 0.0, 3.0, 1_000_000)
    assert (u, ud) == (0.0, 0.0)
    u, ud = smoothstep_thrust(500_000, 0, 0.0, 3.0, 1_000_000)
    assert u == pytest.approx(1.5) and ud == pytest.approx(4.5)
    assert smoothstep_thrust(1_000_000, 0, 0.0, 3.0, 1_000_000) == (3.0, 0.0)
    ob = _onboard()
    _armed(ob)
    us = [_tick(ob, k * TICK, _imu())[0] for k in range(1, 600)]
    assert us[0] < 1e-4 and us[-1] == 3.0 and all(b >= a for a, b in zip(us, us[1:]))
    assert max(b - a for a, b in zip(us, us[1:])) < 3.0 * 1.5 * 0.002 + 1e-9


def test_take_off_only_when_armed_and_the_law_starts_from_idle():
    ob = _onboard()
    assert ob.takeoff(0) == (False, "not armed")
    _armed(ob)
    assert ob.takeoff(TICK) == (True, "taking off") and ob.mode == TAKEOFF
    assert ob.takeoff(TICK) == (False, "already flying")
    assert ob.fly(TICK) == (False, "still spooling up")
    for k in range(1, 502):
        u, a = _tick(ob, k * TICK, _imu())
    assert ob.ramp is None                                            # the law has taken over
    assert 3.0 <= u < 3.2                                             # from (u_idle, 0), rising smoothly
    assert ob.fly(502 * TICK) == (True, "take-off done") and ob.mode == FLY


def test_disarm_refused_in_the_air_unless_forced():
    ob = _onboard()
    _armed(ob)
    ob.takeoff(0)
    for k in range(1, 520):
        _tick(ob, k * TICK, _imu())
    _tick(ob, 520 * TICK, _imu(contact=False))                        # lifted off
    assert ob.disarm(520 * TICK) == (False, "in the air: disarm refused (force it to stop the rotors)")
    assert ob.mode == TAKEOFF
    assert ob.disarm(520 * TICK, force=True) == (True, "disarmed in the air (forced)") and ob.mode == DISARMED
    assert ob.disarm(521 * TICK) == (True, "already disarmed")


def test_disarm_on_the_floor_and_the_preflight_auto_disarm():
    ob = _onboard()
    _armed(ob)
    assert ob.disarm(TICK) == (True, "disarmed") and ob.mode == DISARMED
    _armed(ob, 2 * TICK)
    for k in range(3, 5_002):                                         # 10 s armed, no take-off
        _tick(ob, k * TICK, _imu())
    assert ob.mode == ARMED
    _tick(ob, 5_002 * TICK, _imu())
    assert ob.mode == DISARMED and ob.why == "no take-off after arming: disarmed"
    assert ob.counters()["auto_disarms"] == 1


def test_land_and_fly_preconditions():
    ob = _onboard()
    assert ob.land(0) == (False, "on the floor") and ob.fly(0) == (False, "on the floor: take off first")
    air = _onboard("air")
    assert air.mode == HOLD
    assert air.fly(0) == (False, "flies on the ground's next valid command")
    _tick(air, 0, _imu(contact=False))
    assert air.mode == FLY
    assert air.land(TICK) == (True, "landing") and air.mode == LAND
    assert air.land(TICK) == (True, "already landing")
    assert air.fly(TICK) == (True, "landing aborted") and air.mode == FLY
    assert air.request_mode(HOLD, TICK)[0] is False and air.request_mode(LAND, TICK)[0] is True


@pytest.mark.parametrize("mode", [ARMED, TAKEOFF, FLY, LAND, HOLD, DISARMED])
def test_link_loss_in_every_mode(mode):
    """Lost on the floor: disarmed (or stays so); lost in the air: failsafe."""
    ob = _onboard("landed" if mode in (ARMED, TAKEOFF, DISARMED) else "air")
    t = 0
    if mode in (ARMED, TAKEOFF):
        _armed(ob)
        if mode == TAKEOFF:
            ob.takeoff(0)
    elif mode in (FLY, LAND):
        _tick(ob, 0, _imu(contact=False))
        if mode == LAND:
            ob.land(0)
    assert ob.mode == mode
    ob.ground_lost("ground lost")
    on_floor = mode in (ARMED, TAKEOFF, DISARMED)
    assert ob.mode == (DISARMED if on_floor else FAILSAFE)
    # and the commands' expiry (no command for the hold time) does the same
    ob = _onboard("landed" if on_floor else "air")
    if mode in (ARMED, TAKEOFF):
        _armed(ob)
        if mode == TAKEOFF:
            ob.takeoff(0)
    elif mode in (FLY, LAND):
        _tick(ob, 0, _imu(contact=False))
        if mode == LAND:
            ob.land(0)
    elif mode == HOLD:
        return                                                        # before the first command nothing expires
    for k in range(1, 110):
        _tick(ob, k * TICK, _imu(contact=on_floor), cmd=False)
    assert ob.mode == (DISARMED if on_floor else FAILSAFE)
