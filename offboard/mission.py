"""The MAVLink mission protocol as a pure state machine, and the legs a mission flies.

Served (https://mavlink.io/en/services/mission.html, MISSION_TYPE_MISSION only):

- upload: MISSION_COUNT -> MISSION_REQUEST_INT(0) -> MISSION_ITEM_INT(0) ... ->
  MISSION_ACK. The new mission replaces the old only when its last item has
  come and every item is followable; an upload refused, cancelled (the client's
  MISSION_ACK), restarted (a new MISSION_COUNT) or gone silent for
  ``gcs.mission_timeout_s`` leaves the old mission as it was. A missing item
  is asked again every ``gcs.mission_retry_s`` (PX4's 250 ms). MISSION_ITEM
  (the float form) is read as well, for older clients.
- download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT(seq) ->
  MISSION_ITEM_INT; fence and rally lists are empty (QGC asks all three on connect).
- MISSION_CLEAR_ALL, MISSION_SET_CURRENT; MISSION_CURRENT and MISSION_ITEM_REACHED
  while it is flown (:meth:`MissionServer.reached`).

Items flown: NAV_TAKEOFF (climb in place to its altitude), NAV_WAYPOINT (param1
hold s, param2 acceptance radius m, param4 yaw deg; NaN yaw: keep) and NAV_LAND
(to its position at the current height and down; lat/lon 0 or NaN: in place),
in MAV_FRAME_LOCAL_NED (MISSION_ITEM_INT: x, y in 1e-4 m, z m down) or a
global frame about ``gcs.origin`` converted with pymap3d (offboard/geodesy.py):
GLOBAL(_INT) with altitude AMSL, GLOBAL_RELATIVE_ALT(_INT) above the origin
(the floor; PX4 counts from home, which is where it was armed, on the floor).
DO_CHANGE_SPEED (param1 0 or 1, param2 m/s; -1 no change, -2 back to the
default) sets the speed limit of the legs after it, capped at
``gcs.max_speed_m_s``. Any other item is accepted, kept for download, skipped
in flight and reported by one STATUSTEXT. An upload is refused only for an
item the vehicle cannot follow: a position that is NaN or outside the fence
(MAV_MISSION_INVALID_PARAM5_X / 6_Y / 7 naming the axis: param5 is north,
param6 east, param7 up or down), or a flown item in a frame we do not serve
(MAV_MISSION_UNSUPPORTED_FRAME).

Every output is a :class:`~offboard.mav_common.Msg` addressed to the client;
time is an argument.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_dialect.frames import ned_to_enu, yaw_ned_to_enu
from offboard import mav_common as mc
from offboard.geodesy import Origin, geodetic_to_enu
from offboard.geofence import Geofence

NAV_FLOWN = {mc.MAV_CMD_NAV_TAKEOFF: "takeoff", mc.MAV_CMD_NAV_WAYPOINT: "waypoint", mc.MAV_CMD_NAV_LAND: "land"}
_GLOBAL_INT = {mc.MAV_FRAME_GLOBAL_INT, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_GLOBAL_FLOAT = {mc.MAV_FRAME_GLOBAL, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT}
_RELATIVE = {mc.MAV_FRAME_GLOBAL_RELATIVE_ALT, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_PARAM_OF_AXIS = {"y": ("param5", mc.MAV_MISSION_INVALID_PARAM5_X), "x": ("param6", mc.MAV_MISSION_INVALID_PARAM6_Y),
                  "z": ("param7", mc.MAV_MISSION_INVALID_PARAM7)}


@dataclass(frozen=True)
class Item:
    """One mission item as received (MISSION_ITEM_INT's fields; ``x``, ``y`` as
    sent: ints for the _INT form, floats for MISSION_ITEM, ``is_int`` says which)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    is_int: bool = True

    def as_int_fields(self) -> dict:
        """MISSION_ITEM_INT's fields (for a download), converting a float item's x, y."""
        x, y = self.x, self.y
        if not self.is_int:
            scale = 1e7 if self.frame in _GLOBAL_FLOAT | _GLOBAL_INT else 1e4
            x, y = (round(v * scale) if math.isfinite(v) else 0 for v in (x, y))
        return {"seq": self.seq, "frame": self.frame, "command": self.command, "current": self.current,
                "autocontinue": self.autocontinue, "param1": self.param1, "param2": self.param2,
                "param3": self.param3, "param4": self.param4, "x": int(x), "y": int(y), "z": self.z,
                "mission_type": mc.MAV_MISSION_TYPE_MISSION}


@dataclass(frozen=True)
class Leg:
    """One flown leg: ``kind`` takeoff | waypoint | land, from item ``seq``.

    ``p_w`` (m, world ENU): the goal; for a take-off only its z counts (climb in
    place), for a land in place x and y are NaN (land where it is) and z is the
    floor's. ``speed_m_s`` caps the leg's planned speed."""

    seq: int
    kind: str
    p_w: tuple[float, float, float]
    yaw_w: float | None
    speed_m_s: float
    acceptance_radius_m: float
    hold_s: float


@dataclass(frozen=True)
class Mission:
    """An accepted mission: the items (for download) and the legs (to fly)."""

    items: tuple[Item, ...] = ()
    legs: tuple[Leg, ...] = ()
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class MissionLimits:
    """What converting and checking items reads (from ``cfg.gcs``)."""

    origin: Origin
    fence: Geofence
    max_speed_m_s: float
    acceptance_radius_m: float
    max_items: int
    retry_s: float
    timeout_s: float

    @classmethod
    def from_config(cls, gcs) -> MissionLimits:
        return cls(Origin.from_config(gcs), Geofence.from_config(gcs), gcs.max_speed_m_s,
                   gcs.acceptance_radius_m, gcs.mission_max_items, gcs.mission_retry_s, gcs.mission_timeout_s)


class ItemError(Exception):
    """An item the vehicle cannot follow: ``result`` (MAV_MISSION_RESULT) and a one-line reason."""

    def __init__(self, result: int, reason: str):
        super().__init__(reason)
        self.result = result
        self.reason = reason


def _position_w(item: Item, lim: MissionLimits) -> tuple[float, float, float]:
    """An item's position in world ENU (NaN where the item leaves it unset)."""
    f = item.frame
    if f == mc.MAV_FRAME_LOCAL_NED:
        scale = 1e-4 if item.is_int else 1.0
        return tuple(float(c) for c in ned_to_enu((item.x * scale, item.y * scale, item.z)))
    if f in _GLOBAL_INT | _GLOBAL_FLOAT:
        # MISSION_ITEM_INT carries degE7 in every global frame (MAVSDK sends GLOBAL_RELATIVE_ALT, 3, in it)
        scale = 1e-7 if item.is_int else 1.0
        lat, lon = item.x * scale, item.y * scale
        alt = item.z + lim.origin.alt_m if f in _RELATIVE else item.z
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat, lon) == (0.0, 0.0):
            z = geodetic_to_enu(lim.origin.lat_deg, lim.origin.lon_deg, alt, lim.origin)[2] \
                if math.isfinite(alt) else math.nan
            return (math.nan, math.nan, z)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or not math.isfinite(alt):
            bad = "param7" if -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 else "param5/6"
            raise ItemError(mc.MAV_MISSION_INVALID_PARAM7 if bad == "param7" else mc.MAV_MISSION_INVALID_PARAM5_X,
                            f"Mission item {item.seq}: {bad} not a position")
        return geodetic_to_enu(lat, lon, alt, lim.origin)
    raise ItemError(mc.MAV_MISSION_UNSUPPORTED_FRAME, f"Mission item {item.seq}: frame {f} not supported")


def _check(item: Item, p_w, axes: str, lim: MissionLimits) -> None:
    for axis in axes:
        i = "xyz".index(axis)
        v = p_w[i]
        param, code = _PARAM_OF_AXIS[axis]
        if not math.isfinite(v):
            raise ItemError(code, f"Mission item {item.seq}: {param} is not a number")
        lo, hi = lim.fence.min_w[i], lim.fence.max_w[i]
        if not lo <= v <= hi:
            raise ItemError(code, f"Mission item {item.seq}: {axis} = {v:.2f} m outside fence [{lo:g}, {hi:g}]")


def build_mission(items: list[Item], lim: MissionLimits) -> Mission:
    """The legs of ``items`` (in seq order), or :class:`ItemError` for the first that cannot be followed."""
    legs, ignored = [], []
    speed = lim.max_speed_m_s
    notes = []
    for it in items:
        kind = NAV_FLOWN.get(it.command)
        if it.command == mc.MAV_CMD_DO_CHANGE_SPEED:
            kind_of_speed, v = it.param1, it.param2
            if kind_of_speed in (0.0, 1.0) and math.isfinite(v):
                if v == -2.0:
                    speed = lim.max_speed_m_s
                elif v > 0.0:
                    speed = min(v, lim.max_speed_m_s)
                    if v > lim.max_speed_m_s:
                        notes.append(f"Speed {v:g} m/s capped at {lim.max_speed_m_s:g}")
                elif v != -1.0:
                    raise ItemError(mc.MAV_MISSION_INVALID_PARAM2,
                                    f"Mission item {it.seq}: speed {v:g} m/s invalid")
            else:
                notes.append(f"Item {it.seq}: speed type {kind_of_speed:g} not honoured")
            continue
        if kind is None:
            ignored.append(it)
            continue
        p_w = _position_w(it, lim)
        yaw = yaw_ned_to_enu(math.radians(it.param4)) if math.isfinite(it.param4) else None
        if kind == "takeoff":
            _check(it, p_w, "z", lim)
            goal = (math.nan, math.nan, p_w[2])
        elif kind == "land":
            in_place = not (math.isfinite(p_w[0]) and math.isfinite(p_w[1]))
            if not in_place:
                _check(it, p_w, "xy", lim)
            goal = (math.nan, math.nan, lim.fence.min_w[2]) if in_place else (p_w[0], p_w[1], lim.fence.min_w[2])
        else:
            _check(it, p_w, "yxz", lim)
            goal = p_w
        radius = it.param2 if kind == "waypoint" and math.isfinite(it.param2) and it.param2 > 0 \
            else lim.acceptance_radius_m
        hold = it.param1 if kind == "waypoint" and math.isfinite(it.param1) and it.param1 > 0 else 0.0
        legs.append(Leg(it.seq, kind, tuple(float(c) for c in goal), yaw, speed, float(radius), float(hold)))
    if ignored:
        cmds = sorted({it.command for it in ignored})
        notes.append(f"Mission: {len(ignored)} item(s) not flown (cmd {', '.join(map(str, cmds))})")
    return Mission(tuple(items), tuple(legs), tuple(notes))


class MissionServer:
    """The vehicle's side of the mission protocol.

    Call ``on_*`` with each received message's fields and the sender
    (``sysid``, ``compid``), and :meth:`tick` on every loop; each returns the
    :class:`~offboard.mav_common.Msg` list to send. ``mission`` is the accepted
    mission; ``changed`` turns True whenever it is replaced or cleared (the
    node stops flying the old one and clears the flag)."""

    def __init__(self, limits: MissionLimits):
        self.lim = limits
        self.mission = Mission()
        self.current = 0
        self.completed = False                # the last item was flown: MISSION_CURRENT says so until a new start
        self.changed = False
        self.refused = 0
        self._up: dict | None = None          # upload in progress
        self._peer = (0, 0)

    # ---- helpers
    def _to(self, peer, name: str, **fields) -> mc.Msg:
        return mc.Msg(name, {"target_system": peer[0], "target_component": peer[1], **fields})

    def _ack(self, peer, result: int, mission_type: int = mc.MAV_MISSION_TYPE_MISSION) -> mc.Msg:
        return self._to(peer, "MISSION_ACK", type=int(result), mission_type=int(mission_type))

    def _request(self, peer, seq: int) -> mc.Msg:
        return self._to(peer, "MISSION_REQUEST_INT", seq=int(seq), mission_type=mc.MAV_MISSION_TYPE_MISSION)

    @property
    def uploading(self) -> bool:
        return self._up is not None

    # ---- upload
    def on_count(self, count: int, mission_type: int, sysid: int, compid: int, t_s: float) -> list[mc.Msg]:
        """MISSION_COUNT: start an upload (a running one is dropped; the old mission stays until this one ends)."""
        peer = (sysid, compid)
        if mission_type != mc.MAV_MISSION_TYPE_MISSION:
            return [self._ack(peer, mc.MAV_MISSION_UNSUPPORTED, mission_type)]
        self._up = None
        if count == 0:
            return self._replace(Mission(), peer)
        if not 0 < count <= self.lim.max_items:
            self.refused += 1
            return [self._ack(peer, mc.MAV_MISSION_NO_SPACE),
                    mc.statustext(f"Mission of {count} items refused (max {self.lim.max_items})",
                                  mc.MAV_SEVERITY_WARNING)]
        self._up = {"peer": peer, "count": int(count), "items": [], "t_progress": t_s, "t_request": t_s}
        return [self._request(peer, 0)]

    def on_item(self, item: Item, mission_type: int, sysid: int, compid: int, t_s: float) -> list[mc.Msg]:
        """MISSION_ITEM_INT (or MISSION_ITEM, ``item.is_int`` False) during an upload."""
        up = self._up
        peer = (sysid, compid)
        if mission_type != mc.MAV_MISSION_TYPE_MISSION:
            return [self._ack(peer, mc.MAV_MISSION_UNSUPPORTED, mission_type)]
        if up is None or peer != up["peer"]:
            return []                              # not ours to take (no upload, or another client's)
        expected = len(up["items"])
        if item.seq < expected:
            return []                              # a duplicate of one we have
        if item.seq > expected:
            up["t_request"] = t_s
            return [self._request(peer, expected)]     # one went missing: ask again
        up["items"].append(item)
        up["t_progress"] = up["t_request"] = t_s
        if len(up["items"]) < up["count"]:
            return [self._request(peer, expected + 1)]
        self._up = None
        try:
            mission = build_mission(up["items"], self.lim)
        except ItemError as e:
            self.refused += 1
            return [self._ack(peer, e.result), mc.statustext(e.reason, mc.MAV_SEVERITY_WARNING)]
        return self._replace(mission, peer)

    def _replace(self, mission: Mission, peer) -> list[mc.Msg]:
        self.mission = mission
        self.current = 0
        self.completed = False
        self.changed = True
        out = [self._ack(peer, mc.MAV_MISSION_ACCEPTED)]
        out += [mc.statustext(n, mc.MAV_SEVERITY_NOTICE) for n in mission.notes]
        out.append(self.current_msg())
        return out

    def on_ack(self, result: int, sysid: int, compid: int) -> list[mc.Msg]:
        """The client's MISSION_ACK: ends a download, or cancels an upload (the old mission stays)."""
        if self._up is not None and (sysid, compid) == self._up["peer"]:
            self._up = None
            return [mc.statustext("Mission upload cancelled: old mission kept", mc.MAV_SEVERITY_NOTICE)]
        return []

    def tick(self, t_s: float) -> list[mc.Msg]:
        """Ask again for a missing item, or give an upload up after ``timeout_s`` without progress."""
        up = self._up
        if up is None:
            return []
        if t_s - up["t_progress"] > self.lim.timeout_s:
            self._up = None
            return [mc.statustext("Mission upload timed out: old mission kept", mc.MAV_SEVERITY_WARNING)]
        if t_s - up["t_request"] >= self.lim.retry_s:
            up["t_request"] = t_s
            return [self._request(up["peer"], len(up["items"]))]
        return []

    # ---- download, clear, current
    def on_request_list(self, mission_type: int, sysid: int, compid: int) -> list[mc.Msg]:
        """MISSION_REQUEST_LIST: the count (0 for fence and rally, which we hold none of)."""
        n = len(self.mission.items) if mission_type == mc.MAV_MISSION_TYPE_MISSION else 0
        return [self._to((sysid, compid), "MISSION_COUNT", count=n, mission_type=int(mission_type))]

    def on_request(self, seq: int, mission_type: int, sysid: int, compid: int) -> list[mc.Msg]:
        """MISSION_REQUEST_INT (or MISSION_REQUEST) during a download: that item."""
        peer = (sysid, compid)
        if mission_type != mc.MAV_MISSION_TYPE_MISSION or not 0 <= seq < len(self.mission.items):
            return [self._ack(peer, mc.MAV_MISSION_INVALID_SEQUENCE, mission_type)]
        it = self.mission.items[seq]
        return [self._to(peer, "MISSION_ITEM_INT", **{**it.as_int_fields(), "current": int(seq == self.current)})]

    def on_clear_all(self, mission_type: int, sysid: int, compid: int) -> list[mc.Msg]:
        """MISSION_CLEAR_ALL: no mission (fence and rally: nothing to clear, accepted)."""
        if mission_type not in (mc.MAV_MISSION_TYPE_MISSION, mc.MAV_MISSION_TYPE_ALL):
            return [self._ack((sysid, compid), mc.MAV_MISSION_ACCEPTED, mission_type)]
        self._up = None
        out = self._replace(Mission(), (sysid, compid))
        if mission_type == mc.MAV_MISSION_TYPE_ALL:
            out[0] = self._ack((sysid, compid), mc.MAV_MISSION_ACCEPTED, mission_type)
        return out

    def on_set_current(self, seq: int) -> list[mc.Msg]:
        """MISSION_SET_CURRENT: the item to fly next (answered with MISSION_CURRENT)."""
        if not 0 <= seq < max(1, len(self.mission.items)):
            return [mc.statustext(f"Mission: no item {seq}", mc.MAV_SEVERITY_WARNING)]
        self.current = int(seq)
        self.completed = False
        return [self.current_msg()]

    def reached(self, seq: int, done: bool = False) -> list[mc.Msg]:
        """The node flew item ``seq``: MISSION_ITEM_REACHED, then MISSION_CURRENT of the next
        (``done``: it was the last)."""
        self.current = min(int(seq) + 1, max(0, len(self.mission.items) - 1))
        if done:
            self.completed = True
        return [mc.Msg("MISSION_ITEM_REACHED", {"seq": int(seq)}), self.current_msg(done=done)]

    def start(self, first: int) -> None:
        """The mission starts (again) at item ``first``: no longer complete."""
        self.current = int(first)
        self.completed = False

    def current_msg(self, active: bool = False, done: bool = False) -> mc.Msg:
        """MISSION_CURRENT (streamed at 1 Hz or more by the node, as PX4 does). A
        mission flown to its end stays COMPLETE until it is started again, set
        to another item or replaced, as PX4 reports it: MAVSDK's
        ``is_mission_finished`` reads this state, and a stream that fell back to
        NOT_STARTED right after the one COMPLETE left a client polling it a
        window of milliseconds (tests/test_gcs_session.py's MAVSDK session timed
        out waiting in about one run in six)."""
        n = len(self.mission.items)
        state = (mc.MISSION_STATE_NO_MISSION if n == 0
                 else mc.MISSION_STATE_COMPLETE if done or (self.completed and not active)
                 else mc.MISSION_STATE_ACTIVE if active else mc.MISSION_STATE_NOT_STARTED)
        return mc.Msg("MISSION_CURRENT", {"seq": int(self.current), "total": n, "mission_state": state,
                                          "mission_mode": 0})

    def next_leg(self, after_seq: int | None = None) -> Leg | None:
        """The first leg at or after the current item (or after ``after_seq``)."""
        start = self.current if after_seq is None else after_seq + 1
        return next((leg for leg in self.mission.legs if leg.seq >= start), None)


def item_from_fields(seq: int, frame: int, command: int, current: int, autocontinue: int, param1: float,
                     param2: float, param3: float, param4: float, x: float, y: float, z: float,
                     is_int: bool = True) -> Item:
    """An :class:`Item` from a received message's fields (MISSION_ITEM_INT: ``is_int``; MISSION_ITEM: not)."""
    return Item(int(seq), int(frame), int(command), int(current), int(autocontinue), float(param1), float(param2),
                float(param3), float(param4), x if not is_int else int(x), y if not is_int else int(y), float(z),
                bool(is_int))


__all__ = [
    "Item",
    "ItemError",
    "Leg",
    "Mission",
    "MissionLimits",
    "MissionServer",
    "build_mission",
    "item_from_fields",
]
