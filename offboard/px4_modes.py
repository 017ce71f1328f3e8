"""PX4's identity on the ground-station link: its custom-mode encoding and the HEARTBEAT it sends.

MAVSDK and QGroundControl choose how to command a vehicle from
``HEARTBEAT.autopilot`` (MAVSDK ``SystemImpl::process_heartbeat``): with
``MAV_AUTOPILOT_PX4`` take-off is ``MAV_CMD_NAV_TAKEOFF`` (height from the
parameter ``MIS_TAKEOFF_ALT``), and offboard, hold, land and mission are
``MAV_CMD_DO_SET_MODE`` with PX4's custom mode. The ground presents that
identity (issue 13's recommended choice), so every client's PX4 path works.

The encoding (PX4-Autopilot ``src/modules/commander/px4_custom_mode.h``)::

    union px4_custom_mode {
        struct { uint16_t reserved; uint8_t main_mode; uint8_t sub_mode; };
        uint32_t data;
    };

so on a little-endian wire ``custom_mode = main_mode << 16 | sub_mode << 24``.
Main modes: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6,
STABILIZED 7; AUTO's sub modes: READY 1, TAKEOFF 2, LOITER 3 (hold),
MISSION 4, RTL 5, LAND 6, FOLLOW_TARGET 8, PRECLAND 9. ``MAV_CMD_DO_SET_MODE``
carries the same pair unpacked: param1 the base mode with
``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``, param2 the main mode, param3 the sub
mode (MAVSDK ``SystemImpl::make_command_px4_mode``; PX4 Commander's
``VEHICLE_CMD_DO_SET_MODE``). MAVSDK sends main mode AUTO with sub mode 0 for
none of our modes; POSCTL and OFFBOARD go with sub mode 0.

What clients read from the HEARTBEAT: ``autopilot`` (the command path),
``type`` (QUADROTOR: multicopter take-off, no VTOL transitions),
``base_mode & MAV_MODE_FLAG_SAFETY_ARMED`` (armed, MAVSDK only from
component 1), ``custom_mode`` decoded as above when
``base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` (the flight mode), and
``system_status`` (QGC shows STANDBY / ACTIVE / CRITICAL).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from offboard import mav_common as mc

# PX4_CUSTOM_MAIN_MODE and PX4_CUSTOM_SUB_MODE_AUTO (px4_custom_mode.h)
MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7
SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6


class Mode(Enum):
    """The flight modes the ground serves, valued ``(main_mode, sub_mode)``.

    POSCTL is reported while the vehicle sits on the floor, as PX4 reports
    its default mode there; flying, it is served as hold (no stick input
    exists on this link to move it)."""

    POSCTL = (MAIN_POSCTL, 0)
    OFFBOARD = (MAIN_OFFBOARD, 0)
    TAKEOFF = (MAIN_AUTO, SUB_AUTO_TAKEOFF)
    LOITER = (MAIN_AUTO, SUB_AUTO_LOITER)
    MISSION = (MAIN_AUTO, SUB_AUTO_MISSION)
    LAND = (MAIN_AUTO, SUB_AUTO_LAND)

    @property
    def px4_name(self) -> str:
        """PX4's name of the mode (QGC's and MAVProxy's), e.g. ``AUTO.LOITER``."""
        return _NAMES[self]


_NAMES = {Mode.POSCTL: "POSCTL", Mode.OFFBOARD: "OFFBOARD", Mode.TAKEOFF: "AUTO.TAKEOFF",
          Mode.LOITER: "AUTO.LOITER", Mode.MISSION: "AUTO.MISSION", Mode.LAND: "AUTO.LAND"}


def encode_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """``HEARTBEAT.custom_mode`` of a PX4 (main, sub) mode pair: ``main << 16 | sub << 24``."""
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """``(main_mode, sub_mode)`` of a ``HEARTBEAT.custom_mode`` (bytes 2 and 3; the low 16 bits are reserved)."""
    c = int(custom_mode) & 0xFFFFFFFF
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def mode_custom_mode(mode: Mode) -> int:
    """``custom_mode`` of one of our modes."""
    return encode_custom_mode(*mode.value)


def mode_from_pair(main_mode: int, sub_mode: int) -> Mode | None:
    """Our mode for a PX4 (main, sub) pair, or None when we do not serve it.
    The sub mode counts only under AUTO (PX4 ignores it otherwise)."""
    if main_mode != MAIN_AUTO:
        sub_mode = 0
    for m in Mode:
        if m.value == (main_mode, sub_mode):
            return m
    return None


def pair_name(main_mode: int, sub_mode: int) -> str:
    """A readable name of any PX4 (main, sub) pair, for a refusal's STATUSTEXT."""
    mains = {MAIN_MANUAL: "MANUAL", MAIN_ALTCTL: "ALTCTL", MAIN_POSCTL: "POSCTL", MAIN_AUTO: "AUTO",
             MAIN_ACRO: "ACRO", MAIN_OFFBOARD: "OFFBOARD", MAIN_STABILIZED: "STABILIZED"}
    subs = {SUB_AUTO_READY: "READY", SUB_AUTO_TAKEOFF: "TAKEOFF", SUB_AUTO_LOITER: "LOITER",
            SUB_AUTO_MISSION: "MISSION", SUB_AUTO_RTL: "RTL", SUB_AUTO_LAND: "LAND"}
    name = mains.get(main_mode, f"main {main_mode}")
    if main_mode == MAIN_AUTO:
        name += "." + subs.get(sub_mode, f"sub {sub_mode}")
    return name


@dataclass(frozen=True)
class SetModeRequest:
    """``MAV_CMD_DO_SET_MODE``'s parameters read as PX4 reads them."""

    custom: bool          # param1 has MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    main_mode: int        # param2
    sub_mode: int         # param3

    @property
    def mode(self) -> Mode | None:
        return mode_from_pair(self.main_mode, self.sub_mode) if self.custom else None


def parse_set_mode(param1: float, param2: float, param3: float) -> SetModeRequest | str:
    """The request of a ``MAV_CMD_DO_SET_MODE``, or the reason it cannot be read
    (NaN, negative, fractional or out-of-byte parameters)."""
    vals = []
    for name, p in (("param1", param1), ("param2", param2), ("param3", param3)):
        try:
            f = float(p)
        except (TypeError, ValueError):
            return f"set mode: {name} is not a number"
        if not math.isfinite(f) or f < 0 or f > 255 or f != int(f):
            return f"set mode: {name} = {f} is not a mode byte"
        vals.append(int(f))
    return SetModeRequest(bool(vals[0] & mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), vals[1], vals[2])


@dataclass(frozen=True)
class Heartbeat:
    """The fields of the HEARTBEAT the ground sends for the vehicle
    (``heartbeat_encode(type, autopilot, base_mode, custom_mode, system_status)``)."""

    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    def msg(self) -> mc.Msg:
        return mc.Msg("HEARTBEAT", {"type": self.type, "autopilot": self.autopilot, "base_mode": self.base_mode,
                                    "custom_mode": self.custom_mode, "system_status": self.system_status})


def heartbeat(mode: Mode, armed: bool, failsafe: bool = False) -> Heartbeat:
    """The HEARTBEAT a PX4 quadrotor sends in ``mode``.

    ``base_mode``: CUSTOM_MODE_ENABLED always (the custom mode is the mode);
    SAFETY_ARMED when armed; STABILIZE_ENABLED, plus GUIDED_ENABLED for the
    position-controlled modes and AUTO_ENABLED for the AUTO ones, as PX4's
    ``get_px4_custom_mode``/mavlink heartbeat sets them (QGC reads none of these
    three for PX4, MAVSDK none: they are for generic ground stations).
    ``system_status``: STANDBY disarmed, ACTIVE armed, CRITICAL in failsafe.
    """
    base = mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mc.MAV_MODE_FLAG_STABILIZE_ENABLED
    if mode is not Mode.POSCTL:
        base |= mc.MAV_MODE_FLAG_GUIDED_ENABLED
    else:
        base |= mc.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if mode.value[0] == MAIN_AUTO:
        base |= mc.MAV_MODE_FLAG_AUTO_ENABLED
    if armed:
        base |= mc.MAV_MODE_FLAG_SAFETY_ARMED
    status = mc.MAV_STATE_CRITICAL if failsafe else mc.MAV_STATE_ACTIVE if armed else mc.MAV_STATE_STANDBY
    return Heartbeat(mc.MAV_TYPE_QUADROTOR, mc.MAV_AUTOPILOT_PX4, base, mode_custom_mode(mode), status)


# AUTOPILOT_VERSION.capabilities: what we serve. MISSION_INT makes MAVSDK upload with
# MISSION_ITEM_INT (SystemImpl::process_autopilot_version); PARAM_ENCODE_BYTEWISE says integer
# parameters travel as their bytes in the float, as PX4's do (MAVSDK reads them so from a PX4).
CAPABILITIES = (mc.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mc.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mc.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mc.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mc.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mc.MAV_PROTOCOL_CAPABILITY_MAVLINK2)

# flight_sw_version as PX4 packs it: major << 24 | minor << 16 | patch << 8 | type (255: release).
# 1.15.0 is what we mimic; clients gate features on it.
FLIGHT_SW_VERSION = 1 << 24 | 15 << 16 | 0 << 8 | 255


def autopilot_version(uid: int = 0) -> mc.Msg:
    """The AUTOPILOT_VERSION answering MAVSDK's connect-time request."""
    return mc.Msg("AUTOPILOT_VERSION", {
        "capabilities": CAPABILITIES, "flight_sw_version": FLIGHT_SW_VERSION, "middleware_sw_version": 0,
        "os_sw_version": 0, "board_version": 0, "flight_custom_version": [0] * 8,
        "middleware_custom_version": [0] * 8, "os_custom_version": [0] * 8, "vendor_id": 0,
        "product_id": 0, "uid": int(uid)})
