"""Where the ground's poses come from, behind one small interface.

A :class:`Pose` is what the ground needs of one state estimate, in the paper's
frames. :class:`OdometryPoseSource` makes poses from the standard MAVLink
``ODOMETRY`` (NED/FRD) the SIL vehicle sends on its radio downlink (time on the
vehicle's clock); :class:`MocapPoseSource` from the same message sent by a
motion-capture bridge (``sensors.pose_path: mocap``): time on the
motion-capture clock, mapped to the vehicle's, velocity and rates differenced
where the bridge sends none.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mavlink_dialect import frames
from mavlink_dialect.differencing import DifferencedVelocity, body_rates_from_attitudes


@dataclass(frozen=True)
class Pose:
    t_usec: int
    p_w: np.ndarray        # m, world ENU
    v_w: np.ndarray        # m/s, world ENU
    q_wb: np.ndarray       # w, x, y, z: body FLU -> world ENU
    omega_b: np.ndarray    # rad/s, body FLU

    def __init__(self, t_usec, p_w, v_w, q_wb, omega_b):
        # stored straight in the instance's dict, as offboard.trajectory.Reference (why there)
        d = self.__dict__
        d["t_usec"], d["p_w"], d["v_w"], d["q_wb"], d["omega_b"] = t_usec, p_w, v_w, q_wb, omega_b


class PoseSource(Protocol):
    def accept(self, msg) -> Pose | None:
        """A pose from one received message, or ``None`` if it carries none."""


class OdometryPoseSource:
    """Poses from ``ODOMETRY`` (frame_id LOCAL_NED, velocity in LOCAL_NED, rates body FRD)."""

    def __init__(self) -> None:
        self.rejected = 0

    def accept(self, msg) -> Pose | None:
        if msg.get_type() != "ODOMETRY":
            return None
        p = (msg.x, msg.y, msg.z)
        v = (msg.vx, msg.vy, msg.vz)
        q = msg.q
        w = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if not all(map(math.isfinite, (*p, *v, *q, *w))):
            self.rejected += 1
            return None
        return Pose(int(msg.time_usec), np.array(frames.ned_to_enu(p)), np.array(frames.ned_to_enu(v)),
                    np.array(frames.q_ned_frd_to_enu_flu(q)), np.array(frames.frd_to_flu(w)))


MAV_ESTIMATOR_TYPE_MOCAP = 6    # common.xml MAV_ESTIMATOR_TYPE (tests check it against the dialect)
# the wire's bounds on ODOMETRY (mavlink_dialect.wire._LIMITS): m, m/s, rad/s
_P_MAX, _V_MAX, _W_MAX = 1e6, 1e4, 1e3


def _bounded(vals, bound: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= bound for v in vals)


def mocap_to_vehicle_usec(t_mocap_usec: int, offset_us: int) -> int:
    """A motion-capture stamp on the vehicle's clock, on which command validity is
    judged: ``t_vehicle = t_mocap + offset``, ``offset`` = vehicle clock minus
    motion-capture clock (:func:`mocap_offset_us`)."""
    return int(t_mocap_usec) + int(offset_us)


def mocap_offset_us(timesync_offset_ns: int, mocap_minus_host_us: int = 0) -> int:
    """Vehicle clock minus motion-capture clock, in us, rounded to the nearest.

    The bridge stamps each pose on the ground host's clock (NatNet's
    ``CameraMidExposureTimestamp`` is in host ticks; VRPN and ROS bridges use the
    host's time), give or take a known ``mocap_minus_host_us``. TIMESYNC with the
    vehicle measures ``timesync_offset_ns`` = vehicle clock minus host clock
    (``offboard.node``: ``tc1 - (ts1 + rtt / 2)``), so the pose's offset is the
    difference of the two."""
    return (int(timesync_offset_ns) + 500) // 1000 - int(mocap_minus_host_us)


class MocapPoseSource:
    """Poses from a motion-capture bridge: ``ODOMETRY`` with ``estimator_type``
    ``MAV_ESTIMATOR_TYPE_MOCAP`` from the bridge's own system id, in the frames
    :class:`OdometryPoseSource` reads (position LOCAL_NED, quaternion body FRD to
    NED; velocity LOCAL_NED and rates body FRD where given).

    Time: ``time_usec`` is on the motion-capture clock; ``offset_us`` (vehicle
    minus motion-capture clock, set by the owner from TIMESYNC, or 0 where the
    two clocks are one: the lockstep SIL) maps it to the vehicle's
    (:func:`mocap_to_vehicle_usec`). Until an offset is known poses are refused
    (``unmapped``): a pose on the wrong clock would be judged against the wrong
    hold time on the vehicle.

    Missing velocity or rates (any component NaN: many bridges send none): the
    velocity is the differenced, low-passed position (``DifferencedVelocity``,
    the same filter the SIL's R3 pose path runs, cutoff ``velocity_cutoff_hz``,
    starting at rest at ``p0_w``), the rates the mean rate between successive
    attitudes (``body_rates_from_attitudes``); both over the motion-capture
    clock's own interval (an offset update does not enter them), the first pose
    over the nominal ``period_s``. Position and attitude must be finite.
    """

    def __init__(self, sysid: int, velocity_cutoff_hz: float, period_s: float, p0_w=(0.0, 0.0, 0.0),
                 offset_us: int | None = None) -> None:
        self.sysid = sysid
        self.offset_us = offset_us
        self.period_s = period_s
        self._vel = DifferencedVelocity(velocity_cutoff_hz, period_s, tuple(p0_w))
        self._last_t = None                 # motion-capture clock, us, of the last accepted pose
        self._last_q = None                 # its attitude, w x y z, body FLU -> world ENU
        self.rejected = 0                   # NaN position or attitude, or a time that does not advance
        self.foreign = 0                    # ODOMETRY from another system or estimator
        self.unmapped = 0                   # before the clock offset was known
        self.differenced_v = 0
        self.differenced_w = 0

    def accept(self, msg) -> Pose | None:
        if msg.get_type() != "ODOMETRY":
            return None
        if msg.get_srcSystem() != self.sysid or msg.estimator_type != MAV_ESTIMATOR_TYPE_MOCAP:
            self.foreign += 1
            return None
        # the wire's value check (wire.validate) refuses a NaN anywhere; from a bridge a NaN
        # velocity or rate means "not measured", so the check is this one: position and
        # attitude finite and bounded, velocity and rates bounded where finite
        if not (_bounded((msg.x, msg.y, msg.z), _P_MAX) and _bounded(msg.q, 1.5)
                and all(not math.isfinite(v) or abs(v) <= _V_MAX for v in (msg.vx, msg.vy, msg.vz))
                and all(not math.isfinite(v) or abs(v) <= _W_MAX
                        for v in (msg.rollspeed, msg.pitchspeed, msg.yawspeed))):
            self.rejected += 1
            return None
        if self.offset_us is None:
            self.unmapped += 1
            return None
        t_m = int(msg.time_usec)
        dt = None if self._last_t is None else (t_m - self._last_t) * 1e-6
        if dt is not None and dt <= 0.0:
            self.rejected += 1              # a repeated or reordered frame: no interval to difference over
            return None
        p_w = frames.ned_to_enu((msg.x, msg.y, msg.z))
        q_wb = frames.q_ned_frd_to_enu_flu(tuple(msg.q))
        vel = (msg.vx, msg.vy, msg.vz)
        v_w = self._vel.update(p_w, dt)     # kept running either way, so a bridge may switch
        if all(math.isfinite(v) for v in vel):
            v_w = frames.ned_to_enu(vel)
        else:
            self.differenced_v += 1
        rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if all(math.isfinite(v) for v in rates):
            omega_b = frames.frd_to_flu(rates)
        else:
            self.differenced_w += 1
            omega_b = ((0.0, 0.0, 0.0) if self._last_q is None
                       else body_rates_from_attitudes(self._last_q, q_wb, dt if dt is not None else self.period_s))
        self._last_t = t_m
        self._last_q = q_wb
        return Pose(
            t_usec=mocap_to_vehicle_usec(t_m, self.offset_us),
            p_w=np.array(p_w), v_w=np.array(v_w), q_wb=np.array(q_wb), omega_b=np.array(omega_b))
