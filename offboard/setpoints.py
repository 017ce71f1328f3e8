"""Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED read with PX4's semantics, and the stream that carries them.

:func:`parse_local_ned` turns one message's fields into a :class:`Setpoint`
in the paper's frames (world ENU, yaw from east counter-clockwise), or into a
:class:`Refusal` with its reason. NED appears only in the arguments; the
conversion is ``mavlink_dialect/frames.py``'s.

Frames accepted (the message's own list, common.xml):

- ``MAV_FRAME_LOCAL_NED`` (1): position from the local origin, velocity and
  acceleration in NED axes (MAVSDK's ``Offboard.set_position_ned`` sends this);
- ``MAV_FRAME_LOCAL_OFFSET_NED`` (7): position as an offset from the current
  reference position, NED axes;
- ``MAV_FRAME_BODY_NED`` (8): position as LOCAL_NED, velocity and acceleration
  in axes turned by the current heading (forward, right, down);
- ``MAV_FRAME_BODY_OFFSET_NED`` (9): position offset, velocity and acceleration
  all in the heading-turned axes.

The body frames turn by the heading alone (a position target does not follow
the vehicle's roll and pitch). Any other frame (LOCAL_ENU, the global ones:
those are SET_POSITION_TARGET_GLOBAL_INT's) is refused naming it.

``type_mask`` (POSITION_TARGET_TYPEMASK): bits 0-2 ignore x, y, z; 3-5 vx, vy,
vz; 6-8 ax, ay, az; 9 FORCE_SET (afx.. are forces: refused); 10 ignore yaw;
11 ignore yaw rate. 0 uses everything. A group is used whole or ignored whole
(a position with x but not y is refused, as PX4 cannot follow it either).
The kind follows from what is used: position (velocity and acceleration, if
given, fed forward), velocity (acceleration fed forward), or acceleration.
MAVSDK's position setpoint is ``type_mask`` 0x09F8: position and yaw.

A used field that is NaN or absurd (beyond :data:`ABSURD`) is refused with
its name; an ignored one is not read.

:class:`SetpointStream` is the stream's state: live while setpoints keep
coming within ``gcs.offboard_loss_timeout_s`` (PX4 COM_OF_LOSS_T), the
condition for entering OFFBOARD (PX4 requires a stream first), and the source
of the target while offboard lasts; a stream that stops while offboard is
reported once so the node falls back to hold. Time is an argument.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mavlink_dialect.frames import ned_to_enu, wrap_pi, yaw_enu_to_ned, yaw_ned_to_enu
from offboard import mav_common as mc
from offboard.geofence import Geofence

ACCEPTED_FRAMES = {mc.MAV_FRAME_LOCAL_NED: "LOCAL_NED", mc.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
                   mc.MAV_FRAME_BODY_NED: "BODY_NED", mc.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED"}
_OFFSET_FRAMES = {mc.MAV_FRAME_LOCAL_OFFSET_NED, mc.MAV_FRAME_BODY_OFFSET_NED}
_BODY_AXES = {mc.MAV_FRAME_BODY_NED, mc.MAV_FRAME_BODY_OFFSET_NED}

POS_IGNORE = 0b000000000111
VEL_IGNORE = 0b000000111000
ACC_IGNORE = 0b000111000000
FORCE_SET = mc.POSITION_TARGET_TYPEMASK_FORCE_SET
YAW_IGNORE = mc.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = mc.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
KNOWN_BITS = POS_IGNORE | VEL_IGNORE | ACC_IGNORE | FORCE_SET | YAW_IGNORE | YAW_RATE_IGNORE

# Beyond these a value is not a setpoint but a bug (|component|): the geofence and the
# planner's limits bound what is flown; these only keep garbage out of them.
ABSURD = {"position": 1.0e4, "velocity": 100.0, "acceleration": 100.0, "yaw": 100.0, "yaw_rate": 100.0}

POSITION, VELOCITY, ACCELERATION = "position", "velocity", "acceleration"


@dataclass(frozen=True)
class Setpoint:
    """One accepted setpoint in the paper's frames. ``kind`` is what it
    commands; the other vectors, when not None, are fed forward."""

    kind: str                                      # position | velocity | acceleration
    p_w: tuple[float, float, float] | None         # m, world ENU
    v_w: tuple[float, float, float] | None         # m/s, world ENU
    a_w: tuple[float, float, float] | None         # m/s^2, world ENU
    yaw_w: float | None                            # rad, from east counter-clockwise; None: keep
    yaw_rate_w: float | None                       # rad/s about up; None: none
    t_s: float                                     # when it arrived (the node's clock, passed in)


@dataclass(frozen=True)
class Refusal:
    """A setpoint not taken, with a one-line reason."""

    reason: str


def _group(mask: int, bits: int, name: str) -> bool | str:
    """True when the group is used, False when ignored, a reason when partial."""
    got = mask & bits
    if got == 0:
        return True
    if got == bits:
        return False
    return f"setpoint: {name} partly ignored (type_mask {mask:#06x})"


def _vec(values: Sequence[float], names: str, what: str) -> tuple[float, float, float] | str:
    out = []
    for n, v in zip(names, values):
        v = float(v)
        if not math.isfinite(v):
            return f"setpoint: {n} = {v} is not a number"
        if abs(v) > ABSURD[what]:
            return f"setpoint: {n} = {v:g} is absurd (|{what}| > {ABSURD[what]:g})"
        out.append(v)
    return tuple(out)


def _turn(v_frd: Sequence[float], yaw_w: float) -> tuple[float, float, float]:
    """Forward-right-down axes turned by the heading to NED (heading from north = yaw NED)."""
    psi = yaw_enu_to_ned(yaw_w)
    c, s = math.cos(psi), math.sin(psi)
    f, r, d = v_frd
    return (c * f - s * r, s * f + c * r, d)


def parse_local_ned(coordinate_frame: int, type_mask: int, x: float, y: float, z: float,
                    vx: float, vy: float, vz: float, afx: float, afy: float, afz: float,
                    yaw: float, yaw_rate: float, t_s: float, p_ref_w: Sequence[float] = (0.0, 0.0, 0.0),
                    yaw_ref_w: float = 0.0) -> Setpoint | Refusal:
    """One SET_POSITION_TARGET_LOCAL_NED's fields (NED, rad) to a :class:`Setpoint` or a :class:`Refusal`.

    ``p_ref_w``, ``yaw_ref_w``: the current reference (world ENU), from which
    the offset frames count and by whose heading the body frames turn."""
    try:
        frame, mask = int(coordinate_frame), int(type_mask)
    except (TypeError, ValueError):
        return Refusal("setpoint: frame or type_mask not an integer")
    if frame not in ACCEPTED_FRAMES:
        return Refusal(f"setpoint: frame {frame} not supported (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, "
                       f"BODY_OFFSET_NED)")
    if mask & ~KNOWN_BITS & 0xFFFF:
        return Refusal(f"setpoint: unknown type_mask bits {mask & ~KNOWN_BITS:#06x}")
    if mask & FORCE_SET:
        return Refusal("setpoint: force setpoints not supported")
    used = {}
    for bits, name in ((POS_IGNORE, POSITION), (VEL_IGNORE, VELOCITY), (ACC_IGNORE, ACCELERATION)):
        g = _group(mask, bits, name)
        if isinstance(g, str):
            return Refusal(g)
        used[name] = g
    if not any(used.values()):
        return Refusal("setpoint: ignores position, velocity and acceleration")
    vecs = {}
    for name, vals, names in ((POSITION, (x, y, z), ("x", "y", "z")), (VELOCITY, (vx, vy, vz), ("vx", "vy", "vz")),
                              (ACCELERATION, (afx, afy, afz), ("afx", "afy", "afz"))):
        if used[name]:
            v = _vec(vals, names, name)
            if isinstance(v, str):
                return Refusal(v)
            vecs[name] = v
    yaw_w = yaw_rate_w = None
    if not mask & YAW_IGNORE:
        v = _vec((yaw,), ("yaw",), "yaw")
        if isinstance(v, str):
            return Refusal(v)
        yaw_w = yaw_ned_to_enu(v[0])
    if not mask & YAW_RATE_IGNORE:
        v = _vec((yaw_rate,), ("yaw_rate",), "yaw_rate")
        if isinstance(v, str):
            return Refusal(v)
        yaw_rate_w = -v[0]                          # about down (NED) -> about up (ENU)
    if not all(math.isfinite(float(c)) for c in p_ref_w) or not math.isfinite(float(yaw_ref_w)):
        return Refusal("setpoint: no current reference to count from")
    body = frame in _BODY_AXES
    out = {}
    for name, v in vecs.items():
        if body and (name != POSITION or frame in _OFFSET_FRAMES):
            v = _turn(v, yaw_ref_w)
        e = ned_to_enu(v)
        if name == POSITION and frame in _OFFSET_FRAMES:
            e = tuple(float(a) + b for a, b in zip(p_ref_w, e))
        out[name] = tuple(float(c) for c in e)
    kind = POSITION if used[POSITION] else VELOCITY if used[VELOCITY] else ACCELERATION
    return Setpoint(kind, out.get(POSITION), out.get(VELOCITY), out.get(ACCELERATION),
                    None if yaw_w is None else wrap_pi(yaw_w), yaw_rate_w, float(t_s))


def fence_check(sp: Setpoint, fence: Geofence) -> Refusal | None:
    """A position setpoint outside the fence is refused (offboard/geofence.py: refused, not clipped);
    velocity and acceleration setpoints are bounded by the node with ``Geofence.time_to_exit``."""
    if sp.p_w is not None:
        why = fence.check(sp.p_w, "setpoint")
        if why is not None:
            return Refusal(why)
    return None


class SetpointStream:
    """The offboard setpoint stream: live while setpoints arrive within ``timeout_s``.

    The node calls :meth:`on_setpoint` with each accepted setpoint (refused
    ones do not keep a stream alive), asks :meth:`live` before entering
    OFFBOARD, follows :meth:`target` while in it, and calls :meth:`check_loss`
    on every tick while in OFFBOARD: it returns a reason once when the stream
    has stopped, and the node then falls back to hold (AUTO.LOITER)."""

    def __init__(self, timeout_s: float):
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"setpoint stream timeout {timeout_s!r} s must be positive")
        self.timeout_s = float(timeout_s)
        self.last: Setpoint | None = None
        self.accepted = 0
        self.refused = 0
        self._lost_reported = False

    def on_setpoint(self, sp: Setpoint | Refusal) -> None:
        """Take one parsed setpoint (a :class:`Refusal` is only counted)."""
        if isinstance(sp, Refusal):
            self.refused += 1
            return
        if self.last is not None and sp.t_s < self.last.t_s:
            sp = Setpoint(sp.kind, sp.p_w, sp.v_w, sp.a_w, sp.yaw_w, sp.yaw_rate_w, self.last.t_s)
        self.last = sp
        self.accepted += 1
        self._lost_reported = False

    def age(self, t_s: float) -> float:
        """s since the last accepted setpoint (inf before any)."""
        return math.inf if self.last is None else max(0.0, t_s - self.last.t_s)

    def live(self, t_s: float) -> bool:
        """Whether a stream is running at ``t_s`` (PX4: offboard may be entered)."""
        return self.age(t_s) <= self.timeout_s

    def target(self, t_s: float) -> Setpoint | None:
        """The setpoint to follow at ``t_s``: the latest while live, else None (hold)."""
        return self.last if self.live(t_s) else None

    def check_loss(self, t_s: float) -> str | None:
        """While in OFFBOARD: a reason, once per loss, when the stream has stopped."""
        if self.live(t_s) or self._lost_reported:
            return None
        self._lost_reported = True
        age = self.age(t_s)
        since = "no setpoint yet" if math.isinf(age) else f"no setpoint for {age:.2f} s"
        return f"Offboard lost ({since}): holding"
