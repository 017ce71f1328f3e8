"""The mission protocol as a state machine (offboard/mission.py): uploads whole or not at all."""
import math

import pytest
from pymavlink.dialects.v20 import common

from configs.schema import load_config
from offboard import mav_common as mc
from offboard.geodesy import Origin, enu_to_geodetic
from offboard.mission import MissionLimits, MissionServer, item_from_fields

GCS = (245, 190)
LIM = MissionLimits.from_config(load_config("hover").gcs)
ORIGIN = Origin(47.397742, 8.545594, 488.0)
NAN = math.nan


def wp(seq, x_w, y_w, z_w, speed=None, frame=mc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd=mc.MAV_CMD_NAV_WAYPOINT):
    """A MAVSDK-like item at world ENU (x_w, y_w, z_w) above the origin."""
    lat, lon, _ = enu_to_geodetic((x_w, y_w, z_w), ORIGIN)
    return item_from_fields(seq, frame, cmd, 0, 1, 0.0, 0.0, 0.0, NAN, round(lat * 1e7), round(lon * 1e7), z_w)


def upload(server, items, t0=0.0):
    out = server.on_count(len(items), 0, *GCS, t0)
    for k, it in enumerate(items):
        out += server.on_item(it, 0, *GCS, t0 + 0.01 * (k + 1))
    return out


def names(msgs):
    return [m.name for m in msgs]


def test_a_three_waypoint_upload_is_requested_item_by_item_and_acked():
    s = MissionServer(LIM)
    out = s.on_count(3, 0, *GCS, 0.0)
    assert names(out) == ["MISSION_REQUEST_INT"] and out[0]["seq"] == 0 and out[0]["target_system"] == 245
    out = s.on_item(wp(0, 1.0, 0.0, 1.5), 0, *GCS, 0.1)
    assert out[0]["seq"] == 1
    s.on_item(wp(1, 1.0, 1.0, 1.5), 0, *GCS, 0.2)
    out = s.on_item(wp(2, 0.0, 1.0, 1.5), 0, *GCS, 0.3)
    assert out[0].name == "MISSION_ACK" and out[0]["type"] == mc.MAV_MISSION_ACCEPTED
    assert out[-1].name == "MISSION_CURRENT" and out[-1]["total"] == 3
    legs = s.mission.legs
    assert [leg.kind for leg in legs] == ["waypoint"] * 3 and s.changed
    assert legs[1].p_w == pytest.approx((1.0, 1.0, 1.5), abs=2e-2)       # degE7 is ~1 cm
    assert legs[0].acceptance_radius_m == 0.1 and legs[0].speed_m_s == 1.0 and legs[0].yaw_w is None


def test_local_ned_takeoff_and_land_items_and_change_speed():
    s = MissionServer(LIM)
    f = mc.MAV_FRAME_LOCAL_NED
    items = [item_from_fields(0, f, mc.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, NAN, 0, 0, -1.5),
             item_from_fields(1, mc.MAV_FRAME_MISSION, mc.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 0.5, -1, 0, 0, 0, 0),
             item_from_fields(2, f, mc.MAV_CMD_NAV_WAYPOINT, 0, 1, 2.0, 0.3, 0, 90.0, 10000, 20000, -1.0),
             item_from_fields(3, mc.MAV_FRAME_MISSION, 2000, 0, 1, 0, 0, 0, 0, 0, 0, 0),     # a camera item
             item_from_fields(4, f, mc.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, NAN, 0, 0, 0.0)]
    out = upload(s, items)
    assert out[-1].name == "MISSION_CURRENT"
    ack = next(m for m in out if m.name == "MISSION_ACK")
    assert ack["type"] == mc.MAV_MISSION_ACCEPTED
    assert any(m.name == "STATUSTEXT" and b"2000" in m["text"] for m in out)     # accepted, reported
    tko, way, land = s.mission.legs
    assert tko.kind == "takeoff" and tko.p_w[2] == 1.5 and math.isnan(tko.p_w[0])
    assert way.p_w == pytest.approx((2.0, 1.0, 1.0)) and way.speed_m_s == 0.5   # x 1 m N, y 2 m E (1e-4 m)
    assert way.hold_s == 2.0 and way.acceptance_radius_m == 0.3 and way.yaw_w == pytest.approx(0.0)
    assert land.kind == "land" and land.p_w[2] == 0.0 and land.speed_m_s == 0.5
    assert len(s.mission.items) == 5                                           # all kept for download


def test_speed_above_the_limit_is_capped_and_said():
    s = MissionServer(LIM)
    items = [item_from_fields(0, 2, mc.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 5.0, -1, 0, 0, 0, 0), wp(1, 0, 0, 1)]
    out = upload(s, items)
    assert s.mission.legs[0].speed_m_s == 1.0 and any(b"capped" in m["text"] for m in out if m.name == "STATUSTEXT")


@pytest.mark.parametrize("bad, result", [
    (wp(1, 3.0, 0.0, 1.5), mc.MAV_MISSION_INVALID_PARAM6_Y),     # east beyond the fence: param6 (lon)
    (wp(1, 0.0, -3.0, 1.5), mc.MAV_MISSION_INVALID_PARAM5_X),    # south: param5 (lat)
    (wp(1, 0.0, 0.0, 4.0), mc.MAV_MISSION_INVALID_PARAM7),
    (item_from_fields(1, 1, 16, 0, 1, 0, 0, 0, NAN, 0, 0, NAN), mc.MAV_MISSION_INVALID_PARAM7),
    (wp(1, 0.0, 0.0, 1.0, frame=mc.MAV_FRAME_BODY_FRD), mc.MAV_MISSION_UNSUPPORTED_FRAME),
])
def test_an_unfollowable_item_refuses_the_upload_and_keeps_the_old_mission(bad, result):
    s = MissionServer(LIM)
    upload(s, [wp(0, 1.0, 0.0, 1.0)])
    old = s.mission
    s.changed = False
    out = upload(s, [wp(0, 0.5, 0.5, 1.0), bad, wp(2, 0.0, 0.0, 1.0)])
    ack = next(m for m in out if m.name == "MISSION_ACK")
    assert ack["type"] == result and s.mission is old and not s.changed
    assert any(m.name == "STATUSTEXT" for m in out)


def test_an_interrupted_upload_leaves_the_old_mission_and_is_asked_again_then_dropped():
    s = MissionServer(LIM)
    upload(s, [wp(0, 1.0, 0.0, 1.0), wp(1, 0.0, 1.0, 1.0)])
    old = s.mission
    s.on_count(3, 0, *GCS, 10.0)
    s.on_item(wp(0, 0.1, 0.1, 1.0), 0, *GCS, 10.1)
    assert s.uploading and s.tick(10.2) == []
    again = s.tick(10.36)                              # 0.25 s: ask for item 1 again
    assert names(again) == ["MISSION_REQUEST_INT"] and again[0]["seq"] == 1
    out = s.tick(15.2)                                 # 5 s without progress
    assert names(out) == ["STATUSTEXT"] and not s.uploading and s.mission is old
    assert s.on_item(wp(1, 0, 0, 1), 0, *GCS, 15.3) == []          # late items are not taken


def test_cancel_restart_other_sender_gaps_and_duplicates():
    s = MissionServer(LIM)
    s.on_count(2, 0, *GCS, 0.0)
    assert s.on_item(wp(0, 0, 0, 1), 0, 255, 190, 0.1) == []         # QGC is not the uploader
    assert s.on_item(wp(1, 0, 0, 1), 0, *GCS, 0.1)[0]["seq"] == 0    # a gap: ask for 0 again
    s.on_item(wp(0, 0, 0, 1), 0, *GCS, 0.2)
    assert s.on_item(wp(0, 0, 0, 1), 0, *GCS, 0.3) == []             # a duplicate
    assert names(s.on_ack(mc.MAV_MISSION_OPERATION_CANCELLED, *GCS)) == ["STATUSTEXT"]
    assert not s.uploading and s.mission.items == ()
    assert s.on_count(600, 0, *GCS, 1.0)[0]["type"] == mc.MAV_MISSION_NO_SPACE
    assert s.on_count(2, mc.MAV_MISSION_TYPE_FENCE, *GCS, 1.0)[0]["type"] == mc.MAV_MISSION_UNSUPPORTED


def test_download_clear_set_current_and_progress():
    s = MissionServer(LIM)
    upload(s, [wp(0, 1, 0, 1), wp(1, 1, 1, 1), wp(2, 0, 1, 1)])
    assert s.on_request_list(0, *GCS)[0]["count"] == 3
    assert s.on_request_list(mc.MAV_MISSION_TYPE_FENCE, *GCS)[0]["count"] == 0
    item = s.on_request(1, 0, *GCS)[0]
    assert item.name == "MISSION_ITEM_INT" and item["seq"] == 1 and item["command"] == 16
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    back = common.MAVLink(None).parse_char(mav.mission_item_int_encode(**item.fields).pack(mav))
    assert back.x == s.mission.items[1].x
    assert s.on_request(7, 0, *GCS)[0]["type"] == mc.MAV_MISSION_INVALID_SEQUENCE
    assert s.next_leg().seq == 0
    out = s.reached(0)
    assert names(out) == ["MISSION_ITEM_REACHED", "MISSION_CURRENT"] and out[1]["seq"] == 1
    assert s.next_leg().seq == 1 and s.on_set_current(2)[0]["seq"] == 2
    assert s.reached(2, done=True)[1]["mission_state"] == mc.MISSION_STATE_COMPLETE
    for m in (out[0], out[1]):
        common.MAVLink(None).parse_char(getattr(mav, m.name.lower() + "_encode")(**m.fields).pack(mav))
    out = s.on_clear_all(0, *GCS)
    assert out[0]["type"] == mc.MAV_MISSION_ACCEPTED and s.mission.items == () and s.changed
    assert s.current_msg()["mission_state"] == mc.MISSION_STATE_NO_MISSION


def test_a_mission_flown_to_its_end_stays_complete_until_started_again():
    """MISSION_CURRENT after the last item: COMPLETE in every later report (PX4's
    behaviour; MAVSDK's is_mission_finished reads it), until the mission is
    started again, set to another item or replaced."""
    s = MissionServer(LIM)
    upload(s, [wp(0, 1.0, 0.0, 1.5), wp(1, 0.0, 0.0, 1.5)])
    state = lambda **kw: s.current_msg(**kw)["mission_state"]     # noqa: E731
    assert state() == mc.MISSION_STATE_NOT_STARTED
    s.start(0)
    assert state(active=True) == mc.MISSION_STATE_ACTIVE
    s.reached(0)
    assert state(active=True) == mc.MISSION_STATE_ACTIVE
    out = s.reached(1, done=True)
    assert names(out) == ["MISSION_ITEM_REACHED", "MISSION_CURRENT"]
    assert out[1]["mission_state"] == mc.MISSION_STATE_COMPLETE
    for _ in range(3):                                             # the node's periodic stream, now loitering
        assert state(active=False) == mc.MISSION_STATE_COMPLETE
    s.start(0)
    assert state(active=True) == mc.MISSION_STATE_ACTIVE and state() == mc.MISSION_STATE_NOT_STARTED
    s.reached(1, done=True)
    s.on_set_current(0)
    assert state() == mc.MISSION_STATE_NOT_STARTED
    s.reached(1, done=True)
    upload(s, [wp(0, 0.5, 0.0, 1.5)])
    assert state() == mc.MISSION_STATE_NOT_STARTED
