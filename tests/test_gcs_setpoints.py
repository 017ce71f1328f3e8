"""Offboard setpoints with PX4's semantics, the stream's timeout and the geofence
(offboard/setpoints.py, offboard/geofence.py)."""
import math

import pytest

from configs.schema import load_config
from offboard.geofence import Geofence
from offboard.setpoints import Refusal, Setpoint, SetpointStream, fence_check, parse_local_ned

MAVSDK_POSITION = 0x09F8          # OffboardImpl::send_position_ned: ignore v, a (bits 3-8), yaw rate (11)
NAN = math.nan
FENCE = Geofence.from_config(load_config("hover").gcs)      # [-2.5, 2.5]^2 x [0, 3]


def sp(frame=1, mask=MAVSDK_POSITION, x=0.0, y=0.0, z=0.0, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), yaw=0.0,
       yaw_rate=0.0, t=0.0, p_ref=(0.0, 0.0, 0.0), yaw_ref=0.0):
    return parse_local_ned(frame, mask, x, y, z, *v, *a, yaw, yaw_rate, t, p_ref, yaw_ref)


def test_mavsdks_position_setpoint_lands_in_world_enu():
    s = sp(x=1.0, y=2.0, z=-1.5, yaw=0.0)        # 1 m north, 2 m east, 1.5 m up; facing north
    assert isinstance(s, Setpoint) and s.kind == "position"
    assert s.p_w == (2.0, 1.0, 1.5)
    assert s.yaw_w == pytest.approx(math.pi / 2)     # north is ENU yaw +90 deg
    assert s.v_w is None and s.a_w is None and s.yaw_rate_w is None


def test_velocity_and_acceleration_kinds_and_feed_forward():
    s = sp(mask=0b110111000111, v=(1.0, 0.0, -0.5))        # velocity + yaw only
    assert s.kind == "velocity" and s.p_w is None and s.v_w == (0.0, 1.0, 0.5)
    s = sp(mask=0, x=1, y=1, z=-1, v=(1, 0, 0), a=(0, 0, 1), yaw_rate=0.5)
    assert s.kind == "position" and s.v_w == (0.0, 1.0, 0.0) and s.a_w == (0.0, 0.0, -1.0)
    assert s.yaw_rate_w == -0.5                             # about down -> about up
    assert sp(mask=0b110000111111, a=(0, 1, 0)).kind == "acceleration"


def test_offset_and_body_frames_count_from_the_reference():
    # LOCAL_OFFSET_NED: 1 m north of the reference
    assert sp(frame=7, x=1.0, p_ref=(0.5, 0.5, 1.0)).p_w == pytest.approx((0.5, 1.5, 1.0))
    # BODY_OFFSET_NED facing east (ENU yaw 0): 1 m forward is 1 m east
    assert sp(frame=9, x=1.0, p_ref=(0.0, 0.0, 1.0), yaw_ref=0.0).p_w == pytest.approx((1.0, 0.0, 1.0))
    # BODY_NED: position absolute, velocity forward-right-down turned by the heading (facing north)
    s = sp(frame=8, mask=0, x=1.0, v=(1.0, 0.0, 0.0), yaw_ref=math.pi / 2)
    assert s.p_w == pytest.approx((0.0, 1.0, 0.0)) and s.v_w == pytest.approx((0.0, 1.0, 0.0))
    s = sp(frame=8, mask=0, v=(0.0, 1.0, 0.0), yaw_ref=0.0)       # facing east, 1 m/s right is south
    assert s.v_w == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("kw, words", [
    ({"frame": 4}, ["frame 4"]),                           # LOCAL_ENU
    ({"frame": 6}, ["frame 6"]),                           # a global frame
    ({"x": NAN}, ["x", "not a number"]),
    ({"z": 1e6}, ["z", "absurd"]),
    ({"yaw": math.inf}, ["yaw", "not a number"]),
    ({"mask": MAVSDK_POSITION | 0b001}, ["position partly"]),
    ({"mask": 0x1FF}, ["ignores position"]),
    ({"mask": MAVSDK_POSITION | 512}, ["force"]),
    ({"mask": MAVSDK_POSITION | 0x8000}, ["unknown type_mask"]),
    ({"p_ref": (NAN, 0, 0), "frame": 7}, ["reference"]),
])
def test_bad_setpoints_are_refused_with_a_reason(kw, words):
    r = sp(**kw)
    assert isinstance(r, Refusal)
    for w in words:
        assert w in r.reason


def test_nan_in_an_ignored_field_is_not_read():
    assert isinstance(sp(v=(NAN, NAN, NAN), a=(NAN, NAN, NAN), yaw_rate=NAN), Setpoint)


def test_geofence_refuses_not_clips():
    assert fence_check(sp(x=1.0, y=1.0, z=-1.0), FENCE) is None
    r = fence_check(sp(x=0.0, y=3.0, z=-1.0), FENCE)          # 3 m east
    assert isinstance(r, Refusal) and "x = 3.00 m above fence 2.5" in r.reason
    assert "below fence 0" in FENCE.check((0.0, 0.0, -0.1))
    assert not FENCE.contains((0.0, NAN, 1.0)) and FENCE.contains((2.5, -2.5, 3.0))
    assert FENCE.time_to_exit((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)) == pytest.approx(2.5)
    assert FENCE.time_to_exit((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)) == math.inf
    assert FENCE.time_to_exit((9.0, 0.0, 1.0), (0.0, 0.0, 0.0)) == 0.0


def test_stream_goes_live_follows_and_falls_back_to_hold_after_the_timeout():
    st = SetpointStream(0.5)
    assert not st.live(0.0) and st.target(0.0) is None
    for k in range(10):                                       # 20 Hz, as MAVSDK streams
        st.on_setpoint(sp(x=1.0, z=-1.0, t=0.05 * k))
    assert st.live(0.45) and st.target(0.6).p_w == (0.0, 1.0, 1.0)
    assert st.check_loss(0.9) is None                         # 0.45 s since the last: still live
    why = st.check_loss(0.96)
    assert why is not None and "holding" in why and st.target(0.96) is None
    assert st.check_loss(1.5) is None                         # reported once
    st.on_setpoint(Refusal("bad"))                            # a refused setpoint keeps nothing alive
    assert not st.live(1.5) and st.refused == 1 and st.accepted == 10
    st.on_setpoint(sp(t=2.0))
    assert st.live(2.0) and st.check_loss(2.6) is not None    # a new stream, a new loss


def test_stream_timeout_comes_from_the_config():
    cfg = load_config("hover", {"gcs": {"offboard_loss_timeout_s": 1.0}})
    st = SetpointStream(cfg.gcs.offboard_loss_timeout_s)
    st.on_setpoint(sp(t=0.0))
    assert st.live(0.9) and not st.live(1.1)
    with pytest.raises(ValueError):
        SetpointStream(0.0)
