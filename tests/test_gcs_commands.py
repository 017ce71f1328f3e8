"""Each command's preconditions (offboard/commands.py): the decision table, row by row."""
import math

import pytest
from pymavlink.dialects.v20 import common

from configs.schema import load_config
from offboard import commands as cm
from offboard import mav_common as mc
from offboard.px4_modes import Mode

NAN = math.nan
LIM = cm.Limits.from_config(load_config("hover").gcs)     # take-off 1.5 m, origin 488 m, fence z (0, 3]
FLOOR = cm.VehicleStatus(armed=False, landed=True, mode=Mode.POSCTL, link_healthy=True)
READY = cm.VehicleStatus(armed=True, landed=True, mode=Mode.POSCTL, link_healthy=True)
FLYING = cm.VehicleStatus(armed=True, landed=False, mode=Mode.LOITER, link_healthy=True)


def cmd(c, *p, frame=None):
    p = list(p) + [0.0] * (7 - len(p))
    return cm.Command(c, tuple(float(x) for x in p), frame)


def decide(c, st):
    return cm.decide(c, st, LIM)


ARM, DISARM = cmd(400, 1), cmd(400, 0)


@pytest.mark.parametrize("status, result, action", [
    (FLOOR, mc.MAV_RESULT_ACCEPTED, cm.Arm()),
    (READY, mc.MAV_RESULT_ACCEPTED, None),                                   # already armed
    (cm.VehicleStatus(False, False, Mode.LOITER, True), mc.MAV_RESULT_DENIED, None),   # in the air
    (cm.VehicleStatus(False, True, Mode.POSCTL, False), mc.MAV_RESULT_TEMPORARILY_REJECTED, None),
    (cm.VehicleStatus(False, True, Mode.POSCTL, True, failsafe=True), mc.MAV_RESULT_DENIED, None),
])
def test_arm_only_on_the_floor_with_a_healthy_link(status, result, action):
    d = decide(ARM, status)
    assert (d.result, d.action) == (result, action)
    assert (d.reason is None) == (result == mc.MAV_RESULT_ACCEPTED)


def test_disarm_refused_in_the_air_unless_forced_with_px4s_magic():
    assert decide(DISARM, READY).action == cm.Disarm()
    d = decide(DISARM, FLYING)
    assert d.result == mc.MAV_RESULT_DENIED and "in the air" in d.reason
    d = decide(cmd(400, 0, 21196), FLYING)
    assert d.result == mc.MAV_RESULT_ACCEPTED and d.action == cm.Disarm(forced=True)
    assert decide(cmd(400, 0, 21195), FLYING).result == mc.MAV_RESULT_DENIED
    assert decide(cmd(400, 0.5), FLOOR).result == mc.MAV_RESULT_DENIED
    assert decide(cmd(400, NAN), FLOOR).result == mc.MAV_RESULT_DENIED


def test_takeoff_only_when_armed_on_the_floor_to_a_height_in_the_fence():
    # MAVSDK's PX4 path: every param NaN, the height from MIS_TAKEOFF_ALT
    d = decide(cmd(22, *[NAN] * 7), READY)
    assert d.result == mc.MAV_RESULT_ACCEPTED and d.action == cm.Takeoff(1.5, None)
    assert decide(cmd(22, *[NAN] * 7), FLOOR).reason == "Takeoff denied: not armed"
    assert decide(cmd(22, *[NAN] * 7), FLYING).result == mc.MAV_RESULT_DENIED
    # COMMAND_LONG param7 is AMSL (PX4): 490 m is 2 m above the origin
    assert decide(cmd(22, 0, 0, 0, NAN, NAN, NAN, 490.0), READY).action.z_w == pytest.approx(2.0)
    assert "fence" in decide(cmd(22, 0, 0, 0, NAN, NAN, NAN, 495.0), READY).reason
    # COMMAND_INT in a relative frame: z above the origin; yaw 90 deg NED (east) is ENU 0
    d = decide(cmd(22, 0, 0, 0, 90.0, 0, 0, 2.5, frame=mc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), READY)
    assert d.action.z_w == 2.5 and d.action.yaw_w == pytest.approx(0.0)
    assert decide(cmd(22, *[NAN] * 6, 1.0, frame=mc.MAV_FRAME_BODY_FRD), READY).result == mc.MAV_RESULT_DENIED
    lost = cm.VehicleStatus(True, True, Mode.POSCTL, link_healthy=False)
    assert decide(cmd(22, *[NAN] * 7), lost).result == mc.MAV_RESULT_TEMPORARILY_REJECTED


def test_set_mode_rows():
    sm = lambda main, sub: cmd(176, 1, main, sub)
    assert decide(sm(4, 3), FLYING).result == mc.MAV_RESULT_ACCEPTED          # already in hold: nothing
    assert decide(sm(4, 3), FLYING).action is None
    d = decide(sm(6, 0), FLYING)
    assert d.result == mc.MAV_RESULT_TEMPORARILY_REJECTED and "setpoint" in d.reason
    streaming = cm.VehicleStatus(True, False, Mode.LOITER, True, setpoint_stream=True)
    assert decide(sm(6, 0), streaming).action == cm.SetMode(Mode.OFFBOARD)
    assert decide(sm(4, 4), FLYING).result == mc.MAV_RESULT_DENIED             # no mission
    with_mission = cm.VehicleStatus(True, False, Mode.LOITER, True, mission_count=3)
    assert decide(sm(4, 4), with_mission).action == cm.SetMode(Mode.MISSION)
    assert decide(sm(4, 6), FLYING).action == cm.SetMode(Mode.LAND)            # MAVProxy "mode LAND"
    assert decide(sm(4, 2), READY).action == cm.Takeoff(1.5, None)             # AUTO.TAKEOFF = NAV_TAKEOFF
    d = decide(sm(4, 5), FLYING)
    assert d.result == mc.MAV_RESULT_DENIED and "AUTO.RTL" in d.reason
    assert decide(cmd(176, 0, 6, 0), streaming).result == mc.MAV_RESULT_DENIED   # no custom-mode flag
    assert decide(sm(4, 6), cm.VehicleStatus(True, False, Mode.LOITER, False)).action == cm.SetMode(Mode.LAND)


def test_land_and_mission_start():
    assert decide(cmd(21, 0, 0, 0, NAN, NAN, NAN, NAN), FLYING).action == cm.Land(None)
    d = decide(cmd(21, 0, 0, 0, NAN, 47.4, 8.5, 0), FLYING)
    assert d.action == cm.Land(None) and "ignored" in d.reason
    assert decide(cmd(21), READY).action is None
    st = cm.VehicleStatus(True, False, Mode.LOITER, True, mission_count=3)
    assert decide(cmd(300, 0, 2), st).action == cm.StartMission(0)
    assert decide(cmd(300, 3, 3), st).result == mc.MAV_RESULT_DENIED
    assert decide(cmd(300, 0, 2), FLYING).result == mc.MAV_RESULT_DENIED
    assert decide(cmd(300, 0, 2), cm.VehicleStatus(False, True, Mode.POSCTL, True, mission_count=3)).result \
        == mc.MAV_RESULT_DENIED


def test_what_mavsdk_asks_on_connect_is_answered():
    # SystemImpl::set_connected: MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES param1 1 (512 as fallback);
    # Action::enable: SET_MESSAGE_INTERVAL EXTENDED_SYS_STATE 1 Hz; Telemetry: REQUEST_MESSAGE HOME_POSITION
    assert decide(cmd(520, 1), FLOOR).action == cm.SendMessage(148)
    assert decide(cmd(512, 148), FLOOR).action == cm.SendMessage(148)
    assert decide(cmd(512, 242), FLOOR).action == cm.SendMessage(242)
    assert decide(cmd(410), FLOOR).action == cm.SendMessage(242)
    assert decide(cmd(511, 245, 1e6), FLOOR).action == cm.SetInterval(245, 1e6)
    assert decide(cmd(511, 245, -1), FLOOR).result == mc.MAV_RESULT_ACCEPTED
    assert decide(cmd(511, 245, -5), FLOOR).result == mc.MAV_RESULT_DENIED
    assert decide(cmd(511, 9999, 1e6), FLOOR).result == mc.MAV_RESULT_DENIED
    assert decide(cmd(512, 9999), FLOOR).result == mc.MAV_RESULT_DENIED
    for c in (519, 246, 2000, 31000):
        assert decide(cmd(c), FLOOR).result == mc.MAV_RESULT_UNSUPPORTED


def test_a_decision_packs_as_ack_and_statustext():
    msgs = decide(ARM, cm.VehicleStatus(False, False, Mode.LOITER, True)).messages(400, 245, 190)
    assert [m.name for m in msgs] == ["COMMAND_ACK", "STATUSTEXT"]
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    ack = common.MAVLink(None).parse_char(mav.command_ack_encode(**msgs[0].fields).pack(mav))
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (400, 2, 245, 190)


def test_who_may_command_and_a_flood():
    peers = cm.GcsPeers(timeout_s=5.0, our_system=1)
    assert "not a ground station" in peers.allowed(245, 190, 0.0)
    peers.on_heartbeat(245, 190, cm.MAV_TYPE_GCS, 0.0)
    peers.on_heartbeat(7, 1, 2, 0.0)                    # a quadrotor is not a ground station
    assert peers.allowed(245, 190, 1.0) is None and peers.allowed(7, 1, 1.0) is not None
    assert "silent" in peers.allowed(245, 190, 10.0)
    assert cm.addressed_to(1, 1, 1) and cm.addressed_to(0, 0, 1) and not cm.addressed_to(2, 1, 1)
    lim = cm.CommandRateLimit(rate_hz=10.0, burst=5)
    took = [lim.take(0.0) for _ in range(8)]
    assert took == [True] * 5 + [False] * 3 and lim.refused == 3
    assert lim.take(0.1) and not lim.take(0.1)          # 0.1 s refills one
    assert cm.CommandRateLimit.flood_decision().result == mc.MAV_RESULT_TEMPORARILY_REJECTED
