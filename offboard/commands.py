"""COMMAND_LONG and COMMAND_INT as a pure decision table: (command, vehicle status) -> (result, reason, action).

The ground answers every command addressed to the vehicle with one
COMMAND_ACK and, where the answer needs a reason, one STATUSTEXT; the action
says what the node then does (arm, change mode, plan a take-off ...). Nothing
here moves anything: :func:`decide` only decides.

The table (PX4's behaviour where it has one; "floor" = landed):

=========================  =========================================================================
MAV_CMD_COMPONENT_ARM_DISARM  arm: on the floor, link healthy, no failsafe -> ACCEPTED, ``Arm``; already
                           armed -> ACCEPTED; in the air -> DENIED (forced or not: a disarmed vehicle in
                           the air is falling); link unhealthy -> TEMPORARILY_REJECTED.
                           disarm: on the floor -> ACCEPTED, ``Disarm``; in the air -> DENIED unless
                           param2 = 21196 (PX4's magic force number) -> ACCEPTED, ``Disarm(forced)``.
MAV_CMD_DO_SET_MODE        PX4 custom mode (offboard/px4_modes.py): OFFBOARD needs a live setpoint
                           stream (TEMPORARILY_REJECTED without, as PX4); MISSION a mission; TAKEOFF is
                           served as NAV_TAKEOFF to ``gcs.takeoff_alt_m``; LOITER, LAND, POSCTL always;
                           other modes (MANUAL, RTL ...) DENIED naming the mode.
MAV_CMD_NAV_TAKEOFF        armed, on the floor, link healthy -> ACCEPTED, ``Takeoff(z_w)``. Height: param7
                           AMSL (PX4's COMMAND_LONG reading) less the origin's altitude; NaN ->
                           ``gcs.takeoff_alt_m`` (MAVSDK's PX4 path sends NaN and sets MIS_TAKEOFF_ALT);
                           COMMAND_INT in a relative-altitude frame: z above the origin. Outside the
                           geofence's z range -> DENIED.
MAV_CMD_NAV_LAND           in the air -> ACCEPTED, ``Land`` (in place; a land position is reported and
                           ignored); on the floor -> ACCEPTED, nothing to do.
MAV_CMD_MISSION_START      armed, a mission, param1 a valid item -> ACCEPTED, ``StartMission(first)``.
MAV_CMD_REQUEST_MESSAGE    a message we serve -> ACCEPTED, ``SendMessage(id)``; else DENIED.
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES  -> ACCEPTED, ``SendMessage(AUTOPILOT_VERSION)`` (MAVSDK
                           sends this on connect: SystemImpl::set_connected).
MAV_CMD_GET_HOME_POSITION  -> ACCEPTED, ``SendMessage(HOME_POSITION)`` (deprecated form).
MAV_CMD_SET_MESSAGE_INTERVAL  a message we stream -> ACCEPTED, ``SetInterval(id, us)`` (MAVSDK's Action
                           asks EXTENDED_SYS_STATE at 1 Hz on connect); else DENIED.
anything else              UNSUPPORTED (MAV_CMD_REQUEST_PROTOCOL_VERSION included: QGC then keeps
                           the MAVLink 2 it already sees).
=========================  =========================================================================

Also here: :class:`GcsPeers` (who may command: the components that announce
themselves as ground stations) and :class:`CommandRateLimit` (a flood of
commands is answered TEMPORARILY_REJECTED, not served). Time is an argument.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_dialect.frames import yaw_ned_to_enu
from offboard import mav_common as mc
from offboard.px4_modes import Mode, pair_name, parse_set_mode

FORCE_MAGIC = 21196.0     # PX4: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces (Commander.cpp)

# MAV_TYPE_GCS: a component announcing itself so in its HEARTBEAT is a ground station
MAV_TYPE_GCS = 6
# the ground stations' own ids (issue 13): MAVSDK, MAVProxy, QGroundControl
KNOWN_GCS_IDS = frozenset({(245, 190), (255, 230), (255, 190)})

# what SET_MESSAGE_INTERVAL and REQUEST_MESSAGE may name: what the ground sends
STREAMED = frozenset({mc.MAVLINK_MSG_ID_HEARTBEAT, mc.MAVLINK_MSG_ID_SYS_STATUS, mc.MAVLINK_MSG_ID_ATTITUDE,
                      mc.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mc.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                      mc.MAVLINK_MSG_ID_MISSION_CURRENT, mc.MAVLINK_MSG_ID_HOME_POSITION,
                      mc.MAVLINK_MSG_ID_EXTENDED_SYS_STATE})
REQUESTABLE = STREAMED | {mc.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

_RELATIVE_FRAMES = {mc.MAV_FRAME_GLOBAL_RELATIVE_ALT, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_AMSL_FRAMES = {mc.MAV_FRAME_GLOBAL, mc.MAV_FRAME_GLOBAL_INT}


# ------------------------------------------------------------------ input ---

@dataclass(frozen=True)
class Command:
    """A command as received: COMMAND_LONG (``frame`` None, seven float params)
    or COMMAND_INT (``frame`` set; params 5, 6 are x, y as sent, 7 is z)."""

    command: int
    params: tuple[float, ...]              # param1 .. param7
    frame: int | None = None

    @classmethod
    def from_long(cls, command: int, p1: float, p2: float, p3: float, p4: float, p5: float, p6: float,
                  p7: float) -> Command:
        return cls(int(command), tuple(float(p) for p in (p1, p2, p3, p4, p5, p6, p7)))

    @classmethod
    def from_int(cls, command: int, frame: int, p1: float, p2: float, p3: float, p4: float, x: int, y: int,
                 z: float) -> Command:
        return cls(int(command), tuple(float(p) for p in (p1, p2, p3, p4, x, y, z)), int(frame))


@dataclass(frozen=True)
class VehicleStatus:
    """What the decisions depend on, as the node knows it at the command's arrival."""

    armed: bool
    landed: bool                   # on the floor (the land detector's verdict)
    mode: Mode
    link_healthy: bool             # the radio link to the vehicle carries fresh poses
    failsafe: bool = False         # the vehicle is in its link-loss failsafe
    setpoint_stream: bool = False  # a live offboard setpoint stream (offboard/setpoints.py)
    mission_count: int = 0         # items of the current mission (offboard/mission.py)


@dataclass(frozen=True)
class Limits:
    """The configuration a decision reads (from ``cfg.gcs``)."""

    takeoff_alt_m: float           # gcs.takeoff_alt_m
    origin_alt_m: float            # gcs.origin[2]
    z_min_w: float                 # gcs.geofence.min[2]
    z_max_w: float                 # gcs.geofence.max[2]

    @classmethod
    def from_config(cls, gcs) -> Limits:
        return cls(gcs.takeoff_alt_m, gcs.origin[2], gcs.geofence.min[2], gcs.geofence.max[2])


# ---------------------------------------------------------------- actions ---

@dataclass(frozen=True)
class Arm:
    """Arm the vehicle (over the uplink)."""


@dataclass(frozen=True)
class Disarm:
    """Disarm the vehicle; ``forced``: in the air, on the client's insistence (it falls)."""

    forced: bool = False


@dataclass(frozen=True)
class SetMode:
    """Enter ``mode`` (the node plans what the mode means from the current reference)."""

    mode: Mode


@dataclass(frozen=True)
class Takeoff:
    """Climb from the floor to ``z_w`` (m, world ENU), yaw ``yaw_w`` (rad, ENU) or None to keep."""

    z_w: float
    yaw_w: float | None = None


@dataclass(frozen=True)
class Land:
    """Descend where it is at ``gcs.land_speed_m_s``; yaw ``yaw_w`` or None to keep."""

    yaw_w: float | None = None


@dataclass(frozen=True)
class StartMission:
    """Fly the mission from item ``first``."""

    first: int


@dataclass(frozen=True)
class SendMessage:
    """Send message ``msg_id`` once, now."""

    msg_id: int


@dataclass(frozen=True)
class SetInterval:
    """Stream message ``msg_id`` every ``interval_us`` (-1: stop; 0: its default rate)."""

    msg_id: int
    interval_us: float


Action = Arm | Disarm | SetMode | Takeoff | Land | StartMission | SendMessage | SetInterval


@dataclass(frozen=True)
class Decision:
    """A command's answer: a MAV_RESULT, the reason (None: no STATUSTEXT) and the action (None: nothing)."""

    result: int
    reason: str | None = None
    action: Action | None = None
    severity: int = mc.MAV_SEVERITY_INFO

    def messages(self, command: int, target_system: int, target_component: int) -> list[mc.Msg]:
        """COMMAND_ACK to the sender, then the STATUSTEXT with the reason if there is one."""
        out = [mc.command_ack(command, self.result, target_system, target_component)]
        if self.reason:
            out.append(mc.statustext(self.reason, self.severity))
        return out


def _ok(action: Action | None = None, reason: str | None = None) -> Decision:
    return Decision(mc.MAV_RESULT_ACCEPTED, reason, action)


def _denied(reason: str) -> Decision:
    return Decision(mc.MAV_RESULT_DENIED, reason, None, mc.MAV_SEVERITY_WARNING)


def _later(reason: str) -> Decision:
    return Decision(mc.MAV_RESULT_TEMPORARILY_REJECTED, reason, None, mc.MAV_SEVERITY_WARNING)


# ------------------------------------------------------------------- table ---

def decide(cmd: Command, status: VehicleStatus, limits: Limits) -> Decision:
    """The answer to ``cmd`` given ``status``; never raises (a bad parameter is a DENIED with its reason)."""
    handler = _TABLE.get(cmd.command)
    if handler is None:
        return Decision(mc.MAV_RESULT_UNSUPPORTED, f"command {cmd.command} not supported")
    try:
        return handler(cmd, status, limits)
    except (ValueError, TypeError, OverflowError) as e:     # belt and braces: bad input is an answer
        return _denied(f"command {cmd.command}: {e}")


def _arm_disarm(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    p1, p2 = cmd.params[0], cmd.params[1]
    forced = p2 == FORCE_MAGIC
    if p1 == 1.0:
        if st.armed:
            return _ok()
        if not st.landed:
            return _denied("Arming denied: not on the floor")
        if st.failsafe:
            return _denied("Arming denied: vehicle in failsafe")
        if not st.link_healthy:
            return _later("Arming denied: link to vehicle not healthy")
        return _ok(Arm())
    if p1 == 0.0:
        if not st.armed:
            return _ok()
        if st.landed:
            return _ok(Disarm())
        if forced:
            return Decision(mc.MAV_RESULT_ACCEPTED, "Forced disarm in the air", Disarm(forced=True),
                            mc.MAV_SEVERITY_CRITICAL)
        return _denied("Disarming denied: in the air (land first)")
    return _denied(f"Arm/disarm: param1 = {p1:g} is neither 1 (arm) nor 0")


def _set_mode(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    req = parse_set_mode(*cmd.params[:3])
    if isinstance(req, str):
        return _denied(req)
    if not req.custom:
        return _denied("Set mode: needs a PX4 custom mode (param1 bit 1)")
    mode = req.mode
    if mode is None:
        return _denied(f"Mode {pair_name(req.main_mode, req.sub_mode)} not served")
    if mode is st.mode:
        return _ok()
    if mode is Mode.TAKEOFF:
        return _takeoff_to(lim.takeoff_alt_m, None, st, lim)
    if st.failsafe and mode is not Mode.LAND:
        return _denied(f"{mode.px4_name} denied: vehicle in failsafe")
    if not st.link_healthy and mode is not Mode.LAND:
        return _later(f"{mode.px4_name} denied: link not healthy")
    if mode is Mode.OFFBOARD and not st.setpoint_stream:
        return _later("Offboard denied: no setpoint stream")
    if mode is Mode.MISSION and st.mission_count == 0:
        return _denied("Mission denied: no mission uploaded")
    return _ok(SetMode(mode))


def _yaw_w(p: float) -> float | None:
    """A yaw parameter (deg, NED, NaN: keep) as ENU rad."""
    if not math.isfinite(p):
        return None
    return yaw_ned_to_enu(math.radians(p))


def _takeoff_to(z_w: float, yaw_w: float | None, st: VehicleStatus, lim: Limits) -> Decision:
    if not st.armed:
        return _denied("Takeoff denied: not armed")
    if not st.landed:
        return _denied("Takeoff denied: already in the air")
    if st.failsafe:
        return _denied("Takeoff denied: vehicle in failsafe")
    if not st.link_healthy:
        return _later("Takeoff denied: link not healthy")
    if not (lim.z_min_w < z_w <= lim.z_max_w):
        return _denied(f"Takeoff denied: {z_w:.2f} m outside fence z ({lim.z_min_w:g}, {lim.z_max_w:g}]")
    return _ok(Takeoff(z_w, yaw_w))


def _takeoff(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    alt = cmd.params[6]
    if not math.isfinite(alt):
        z_w = lim.takeoff_alt_m
    elif cmd.frame is None or cmd.frame in _AMSL_FRAMES:
        z_w = alt - lim.origin_alt_m
    elif cmd.frame in _RELATIVE_FRAMES:
        z_w = alt
    else:
        return _denied(f"Takeoff denied: frame {cmd.frame} not supported")
    return _takeoff_to(z_w, _yaw_w(cmd.params[3]), st, lim)


def _land(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    if not st.armed or st.landed:
        return _ok(reason="Already landed" if st.landed else None)
    lat, lon = cmd.params[4], cmd.params[5]
    note = None
    if math.isfinite(lat) and math.isfinite(lon) and (lat, lon) != (0.0, 0.0):
        note = "Landing in place (land position ignored)"
    return _ok(Land(_yaw_w(cmd.params[3])), note)


def _mission_start(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    if st.mission_count == 0:
        return _denied("Mission start denied: no mission")
    if not st.armed:
        return _denied("Mission start denied: not armed")
    if not st.link_healthy:
        return _later("Mission start denied: link not healthy")
    first = cmd.params[0]
    if not math.isfinite(first) or first != int(first) or not 0 <= first < st.mission_count:
        return _denied(f"Mission start denied: no item {first:g}")
    return _ok(StartMission(int(first)))


def _msg_id(p: float) -> int | None:
    return int(p) if math.isfinite(p) and p == int(p) and 0 <= p < 2 ** 24 else None


def _request_message(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    mid = _msg_id(cmd.params[0])
    if mid not in REQUESTABLE:
        return _denied(f"Message {cmd.params[0]:g} not served")
    return _ok(SendMessage(mid))


def _capabilities(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    return _ok(SendMessage(mc.MAVLINK_MSG_ID_AUTOPILOT_VERSION))


def _home(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    return _ok(SendMessage(mc.MAVLINK_MSG_ID_HOME_POSITION))


def _interval(cmd: Command, st: VehicleStatus, lim: Limits) -> Decision:
    mid, us = _msg_id(cmd.params[0]), cmd.params[1]
    if mid not in STREAMED:
        return _denied(f"Message {cmd.params[0]:g} not streamed")
    if not math.isfinite(us) or (us < 0 and us != -1.0):
        return _denied(f"Message interval {us:g} us invalid")
    return _ok(SetInterval(mid, us))


_TABLE = {
    mc.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mc.MAV_CMD_DO_SET_MODE: _set_mode,
    mc.MAV_CMD_NAV_TAKEOFF: _takeoff,
    mc.MAV_CMD_NAV_LAND: _land,
    mc.MAV_CMD_MISSION_START: _mission_start,
    mc.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mc.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _capabilities,
    mc.MAV_CMD_GET_HOME_POSITION: _home,
    mc.MAV_CMD_SET_MESSAGE_INTERVAL: _interval,
}


def addressed_to(target_system: int, target_component: int, our_system: int) -> bool:
    """Whether a command's target is us: our system or broadcast (0), component 1 or broadcast."""
    return target_system in (0, our_system) and target_component in (0, mc.MAV_COMP_ID_AUTOPILOT1)


# ------------------------------------------------------- who, how often ---

class GcsPeers:
    """Who may command the vehicle: a component that sent a HEARTBEAT with
    ``type = MAV_TYPE_GCS`` within ``timeout_s``. MAVSDK, MAVProxy and QGC
    all announce themselves so; anything else is refused (DENIED with a
    reason, and counted by the node)."""

    def __init__(self, timeout_s: float = 5.0, our_system: int = 1):
        self.timeout_s = float(timeout_s)
        self.our_system = int(our_system)
        self._seen: dict[tuple[int, int], float] = {}

    def on_heartbeat(self, sysid: int, compid: int, mav_type: int, t_s: float) -> None:
        if mav_type == MAV_TYPE_GCS and sysid != self.our_system:
            self._seen[(int(sysid), int(compid))] = float(t_s)

    def allowed(self, sysid: int, compid: int, t_s: float) -> str | None:
        """None when (sysid, compid) may command now; else the reason it may not."""
        seen = self._seen.get((int(sysid), int(compid)))
        if seen is None:
            return f"Refused {sysid}/{compid}: not a ground station"
        if t_s - seen > self.timeout_s:
            return f"Refused {sysid}/{compid}: ground station silent"
        return None


class CommandRateLimit:
    """A token bucket over commands: at most ``burst`` at once, refilled at
    ``rate_hz``; :meth:`take` says whether one more may be served at ``t_s``
    (a refused one is answered TEMPORARILY_REJECTED, and the flood is counted)."""

    def __init__(self, rate_hz: float = 20.0, burst: int = 20):
        self.rate_hz = float(rate_hz)
        self.burst = float(burst)
        self._tokens = float(burst)
        self._t: float | None = None
        self.refused = 0

    def take(self, t_s: float) -> bool:
        if self._t is not None and t_s > self._t:
            self._tokens = min(self.burst, self._tokens + (t_s - self._t) * self.rate_hz)
        self._t = t_s if self._t is None else max(self._t, t_s)
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        self.refused += 1
        return False

    @staticmethod
    def flood_decision() -> Decision:
        return _later("Command flood: try again")
