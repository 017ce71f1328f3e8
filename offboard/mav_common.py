"""The common.xml numbers the ground-station modules use, and the record of a message to send.

The pure ground-station modules (``px4_modes``, ``commands``, ``setpoints``,
``mission``, ``params``, ``geodesy``) may not import pymavlink
(``tests/test_layout.py``), so the few MAVLink enum values they need are
written here under pymavlink's own names; ``tests/test_gcs_identity.py``
checks every one against ``pymavlink.dialects.v20.common``.

What these modules want sent comes out as :class:`Msg`: the message's
pymavlink name and the keyword arguments of its ``*_encode`` method, so the
node sends one with ``getattr(mav, msg.name.lower() + "_encode")(**msg.fields)``
and a test reads it as plain data.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

# MAV_TYPE, MAV_AUTOPILOT, MAV_COMPONENT
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
MAV_COMP_ID_AUTOPILOT1 = 1

# MAV_MODE_FLAG (HEARTBEAT.base_mode, DO_SET_MODE param1)
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128

# MAV_STATE (HEARTBEAT.system_status)
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5

# MAV_RESULT (COMMAND_ACK.result)
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

# MAV_CMD
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520

# MAV_FRAME
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_LOCAL_ENU = 4
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
MAV_FRAME_BODY_FRD = 12

# MAV_MISSION_RESULT, MAV_MISSION_TYPE, MISSION_STATE
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID_PARAM2 = 7
MAV_MISSION_INVALID_PARAM5_X = 10
MAV_MISSION_INVALID_PARAM6_Y = 11
MAV_MISSION_INVALID_PARAM7 = 12
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15
MAV_MISSION_TYPE_MISSION = 0
MAV_MISSION_TYPE_FENCE = 1
MAV_MISSION_TYPE_RALLY = 2
MAV_MISSION_TYPE_ALL = 255
MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5

# MAV_PARAM_TYPE, MAV_SEVERITY, MAV_LANDED_STATE, MAV_VTOL_STATE
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_ERROR = 3
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
MAV_LANDED_STATE_UNDEFINED = 0
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4
MAV_VTOL_STATE_MC = 3

# MAV_PROTOCOL_CAPABILITY (AUTOPILOT_VERSION.capabilities)
MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT = 1
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT = 2
MAV_PROTOCOL_CAPABILITY_MISSION_INT = 4
MAV_PROTOCOL_CAPABILITY_COMMAND_INT = 8
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE = 16
MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED = 128
MAV_PROTOCOL_CAPABILITY_MAVLINK2 = 8192

# POSITION_TARGET_TYPEMASK (SET_POSITION_TARGET_LOCAL_NED.type_mask)
POSITION_TARGET_TYPEMASK_X_IGNORE = 1
POSITION_TARGET_TYPEMASK_Y_IGNORE = 2
POSITION_TARGET_TYPEMASK_Z_IGNORE = 4
POSITION_TARGET_TYPEMASK_VX_IGNORE = 8
POSITION_TARGET_TYPEMASK_VY_IGNORE = 16
POSITION_TARGET_TYPEMASK_VZ_IGNORE = 32
POSITION_TARGET_TYPEMASK_AX_IGNORE = 64
POSITION_TARGET_TYPEMASK_AY_IGNORE = 128
POSITION_TARGET_TYPEMASK_AZ_IGNORE = 256
POSITION_TARGET_TYPEMASK_FORCE_SET = 512
POSITION_TARGET_TYPEMASK_YAW_IGNORE = 1024
POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE = 2048

# message ids a client asks for by number (MAV_CMD_REQUEST_MESSAGE param1, SET_MESSAGE_INTERVAL param1)
MAVLINK_MSG_ID_HEARTBEAT = 0
MAVLINK_MSG_ID_SYS_STATUS = 1
MAVLINK_MSG_ID_ATTITUDE = 30
MAVLINK_MSG_ID_LOCAL_POSITION_NED = 32
MAVLINK_MSG_ID_GLOBAL_POSITION_INT = 33
MAVLINK_MSG_ID_MISSION_CURRENT = 42
MAVLINK_MSG_ID_AUTOPILOT_VERSION = 148
MAVLINK_MSG_ID_HOME_POSITION = 242
MAVLINK_MSG_ID_EXTENDED_SYS_STATE = 245

STATUSTEXT_LEN = 50  # STATUSTEXT.text is char[50]


@dataclass(frozen=True)
class Msg:
    """A message to send: its pymavlink name (``"COMMAND_ACK"``) and the
    keyword arguments of that message's ``*_encode``, in SI and MAVLink units
    as the message defines them (NED, degE7, mm where the field says so)."""

    name: str
    fields: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]


def statustext(text: str, severity: int = MAV_SEVERITY_INFO) -> Msg:
    """A STATUSTEXT of at most 50 characters (longer text is cut, ending in '~',
    so a reason is never silently split across packets clients may not join)."""
    text = str(text)
    if len(text) > STATUSTEXT_LEN:
        text = text[:STATUSTEXT_LEN - 1] + "~"
    return Msg("STATUSTEXT", {"severity": int(severity), "text": text.encode("ascii", "replace")})


def command_ack(command: int, result: int, target_system: int = 0, target_component: int = 0,
                result_param2: int = 0) -> Msg:
    """A COMMAND_ACK for ``command`` with a MAV_RESULT."""
    return Msg("COMMAND_ACK", {"command": int(command), "result": int(result), "progress": 0,
                               "result_param2": int(result_param2), "target_system": int(target_system),
                               "target_component": int(target_component)})


def statustexts(text: str, severity: int = MAV_SEVERITY_INFO, text_id: int = 1) -> list[Msg]:
    """A reason longer than 50 characters as MAVLink 2 STATUSTEXT chunks (``id`` nonzero, ``chunk_seq``
    0, 1, ...; a chunk shorter than 50 ends it), which MAVSDK and QGC join; 50 or fewer: one plain STATUSTEXT."""
    raw = str(text).encode("ascii", "replace")
    if len(raw) <= STATUSTEXT_LEN:
        return [Msg("STATUSTEXT", {"severity": int(severity), "text": raw})]
    parts = [raw[i:i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    if len(parts[-1]) == STATUSTEXT_LEN:
        parts.append(b"")
    tid = int(text_id) & 0xFFFF or 1
    return [Msg("STATUSTEXT", {"severity": int(severity), "text": p, "id": tid, "chunk_seq": i})
            for i, p in enumerate(parts)]
