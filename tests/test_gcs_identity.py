"""PX4's identity on the ground-station link (offboard/px4_modes.py, offboard/mav_common.py)."""
import pytest
from pymavlink.dialects.v20 import common

from offboard import mav_common as mc
from offboard import px4_modes as px4
from offboard.px4_modes import Mode


def test_every_number_matches_pymavlinks_common_dialect():
    names = [n for n in dir(mc) if n.isupper() and isinstance(getattr(mc, n), int) and n != "STATUSTEXT_LEN"]
    assert len(names) > 80
    for n in names:
        assert getattr(mc, n) == getattr(common, n), n


# PX4's values (px4_custom_mode.h): custom_mode = main << 16 | sub << 24
@pytest.mark.parametrize("mode, custom", [
    (Mode.OFFBOARD, 6 << 16), (Mode.POSCTL, 3 << 16), (Mode.TAKEOFF, 4 << 16 | 2 << 24),
    (Mode.LOITER, 4 << 16 | 3 << 24), (Mode.MISSION, 4 << 16 | 4 << 24), (Mode.LAND, 4 << 16 | 6 << 24)])
def test_custom_mode_encoding_is_px4s(mode, custom):
    assert px4.mode_custom_mode(mode) == custom
    assert px4.decode_custom_mode(custom) == mode.value
    assert px4.mode_from_pair(*px4.decode_custom_mode(custom)) is mode


def test_decode_ignores_the_reserved_half_and_sub_mode_outside_auto():
    assert px4.decode_custom_mode(0x0406FFFF) == (6, 4)
    assert px4.mode_from_pair(6, 4) is Mode.OFFBOARD       # PX4 ignores the sub mode unless AUTO
    assert px4.mode_from_pair(4, 5) is None                # AUTO.RTL: not served
    assert px4.mode_from_pair(1, 0) is None                # MANUAL
    assert px4.pair_name(4, 5) == "AUTO.RTL"


def test_set_mode_params_as_mavsdk_sends_them():
    # MAVSDK make_command_px4_mode: param1 CUSTOM_MODE_ENABLED (| SAFETY_ARMED), param2 main, param3 sub
    req = px4.parse_set_mode(1 | 128, 4, 3)
    assert req.custom and req.mode is Mode.LOITER
    assert px4.parse_set_mode(0, 6, 0).mode is None        # no custom flag: no custom mode
    assert "param2" in px4.parse_set_mode(1, float("nan"), 0)
    assert "param3" in px4.parse_set_mode(1, 4, 2.5)


@pytest.mark.parametrize("armed", [False, True])
def test_heartbeat_is_a_px4_quadrotor_and_packs(armed):
    hb = px4.heartbeat(Mode.OFFBOARD, armed)
    assert (hb.type, hb.autopilot) == (common.MAV_TYPE_QUADROTOR, common.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert bool(hb.base_mode & common.MAV_MODE_FLAG_SAFETY_ARMED) == armed
    assert hb.system_status == (common.MAV_STATE_ACTIVE if armed else common.MAV_STATE_STANDBY)
    assert px4.heartbeat(Mode.LOITER, True, failsafe=True).system_status == common.MAV_STATE_CRITICAL
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = mav.heartbeat_encode(**hb.msg().fields).pack(mav)
    back = common.MAVLink(None).parse_char(buf)
    assert back.custom_mode == 6 << 16 and back.autopilot == 12


def test_autopilot_version_says_mission_int_and_bytewise_params_and_packs():
    m = px4.autopilot_version()
    caps = m["capabilities"]
    assert caps & common.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & common.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert caps & common.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    back = common.MAVLink(None).parse_char(mav.autopilot_version_encode(**m.fields).pack(mav))
    assert back.capabilities == caps and back.flight_sw_version >> 24 == 1


def test_statustext_fits_and_chunks():
    assert len(mc.statustext("x" * 80)["text"]) == 50
    chunks = mc.statustexts("y" * 100, text_id=7)
    assert [c["chunk_seq"] for c in chunks] == [0, 1, 2] and chunks[2]["text"] == b""
    assert b"".join(c["text"] for c in chunks) == b"y" * 100
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    for c in chunks:
        common.MAVLink(None).parse_char(mav.statustext_encode(**c.fields).pack(mav))
