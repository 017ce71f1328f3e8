"""The onboard stack around the law: modes, which command is valid, the
link-loss failsafe and the cascade's thrust, as a flight controller holds them.

Pure: no socket, no clock, no file. Time comes in as integer microseconds of
vehicle time with each call; the node (:mod:`vehicle_sil.node`) owns the
transport, the schedule and the logs, and calls :meth:`Onboard.offer_snap` /
:meth:`Onboard.offer_attitude` when the link delivers a command and
:meth:`Onboard.control` once per law period.

Modes (the dialect's ``FL_MODE``, the same numbers):

- ``HOLD``: before the first valid command; the law holds hover with
  ``s_ff = 0`` at the start heading (the cascade holds level at hover thrust).
- ``FLY``: flying the ground's commands.
- ``FAILSAFE``: no valid command for ``command_hold_s`` while flying, or the
  ground lost (the node's lockstep watchdog): level and descend at a bounded
  rate from onboard sensing only (:func:`failsafe_accel`). A valid command
  brings it back to ``FLY``.

Command validity (:class:`CommandGate`): a command carries the time of the
pose it was computed from. The newest by that time is used; one as old as, or
older than, the newest accepted is stale; one computed from a pose older than
the hold time is not valid; one from a pose in the vehicle's future cannot come
from any ground that saw our poses (a forgery answered by a genuine ground) and
is refused, since taking it would lock out every real command after it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle_sil.law import LawParams, ThrustState, failsafe_s_ff, fl_step, hover_state

Vec3 = tuple[float, float, float]

HOLD, FLY, FAILSAFE = 0, 1, 2
MODE_NAMES = {HOLD: "HOLD", FLY: "FLY", FAILSAFE: "FAILSAFE"}

# CommandGate verdicts
ACCEPTED, STALE, TOO_OLD, FUTURE = "accepted", "stale", "too_old", "future"


class CommandGate:
    """Which command is valid, by the pose time it carries (module docstring).

    ``hold_us``: a command computed from a pose older than this, in vehicle
    time, is not valid; with no accepted command for this long, the commands
    have expired (:meth:`expired`)."""

    __slots__ = ("hold_us", "newest_us", "accepted_at_us")

    def __init__(self, hold_us: int) -> None:
        self.hold_us = hold_us
        self.newest_us = -1             # pose time of the newest accepted command
        self.accepted_at_us = None      # vehicle time it was accepted

    def offer(self, pose_time_us: int, t_us: int) -> str:
        """The verdict on a command from the pose at ``pose_time_us``, delivered
        at vehicle time ``t_us``; an accepted one becomes the newest."""
        if pose_time_us <= self.newest_us:
            return STALE
        if t_us - pose_time_us > self.hold_us:
            return TOO_OLD
        if pose_time_us > t_us:
            return FUTURE
        self.newest_us = pose_time_us
        self.accepted_at_us = t_us
        return ACCEPTED

    def expired(self, t_us: int) -> bool:
        """No command accepted for more than the hold time (never before the first)."""
        return self.accepted_at_us is not None and t_us - self.accepted_at_us > self.hold_us


@dataclass(frozen=True)
class FailsafeGains:
    """The failsafe's vertical loop (``configs/defaults.yaml``, ``failsafe:``).

    k_vz : 1/s, vertical-speed gain: acceleration command per m/s of speed error.
    a_max : m/s^2, bound on the commanded vertical acceleration.
    descent_rate : m/s, the descent speed it holds.
    """

    k_vz: float
    a_max: float
    descent_rate: float


def failsafe_accel(vz: float, gains: FailsafeGains) -> float:
    """The level-and-descend law's vertical acceleration command, m/s^2 (world
    up): a proportional loop on the vertical speed ``vz`` (m/s, up) toward
    ``-descent_rate``, bounded by ``+-a_max``. The horizontal command is zero
    (level; :func:`vehicle_sil.law.failsafe_s_ff`)."""
    a = -gains.k_vz * (vz + gains.descent_rate)
    lim = gains.a_max
    return lim if a > lim else (-lim if a < -lim else a)


def vertical_accel_w(R_wb: tuple, f_b: Vec3, gravity: float) -> float:
    """World-up acceleration from the IMU: the specific force ``f_b`` (body,
    m/s^2) rotated by the attitude estimate, less gravity."""
    return R_wb[6] * f_b[0] + R_wb[7] * f_b[1] + R_wb[8] * f_b[2] - gravity


def cascade_thrust(u_d: float, q_d: tuple, R_wb: tuple, u_max: float) -> float:
    """The cascade's collective thrust, m/s^2: the commanded thrust ``u_d``
    projected on the current body z, ``u_d (z_d . z_b)`` with ``z_d`` the body
    z of the desired attitude ``q_d`` (w, x, y, z) and ``z_b`` the third column
    of ``R_wb``, limited to ``[0, u_max]`` (Lee, Leok and McClamroch 2010;
    Mellinger and Kumar 2011)."""
    qw, qx, qy, qz = q_d
    zdx = 2.0 * (qx * qz + qw * qy)
    zdy = 2.0 * (qy * qz - qw * qx)
    zdz = 1.0 - 2.0 * (qx * qx + qy * qy)
    proj = zdx * R_wb[2] + zdy * R_wb[5] + zdz * R_wb[8]
    return min(max(u_d * proj, 0.0), u_max)


class Onboard:
    """The onboard stack of one flight: mode, command gate, the latest
    command, the law's thrust state and the failsafe's memory.

    ``att_law``: the cascaded baselines' attitude law
    (:data:`vehicle_sil.attitude.ATTITUDE_LAWS`), None for feedback
    linearization. ``why`` says why the mode last changed.

    Guard counters (plain integers, read by :meth:`counters`): for the law's
    tilt guard (body z below ``tilt_max_deg``: the levelling override of
    :func:`vehicle_sil.law.fl_step`) and its low-thrust guard (``u <= u_min``:
    the ``1/u`` taken at ``u_min``), how many times each took over
    (``*_entries``: periods in which it acted after one in which it did not)
    and for how many law periods (``*_ticks``); the same for the failsafe. The
    conditions are the law's own, tested in the same order on the same values;
    the cascade has neither guard.
    """

    def __init__(self, P: LawParams, hold_us: int, failsafe: FailsafeGains, yaw0: float,
                 q_hold: tuple, att_law=None, k_theta: Vec3 = (0.0, 0.0, 0.0),
                 k_omega: Vec3 = (0.0, 0.0, 0.0)) -> None:
        self.P = P
        self.gate = CommandGate(hold_us)
        self.failsafe = failsafe
        self.mode = HOLD
        self.why = "start"
        self.thrust = hover_state(P.gravity)
        self.s_ff_w: Vec3 = (0.0, 0.0, 0.0)
        self.yaw_ref: Vec3 = (yaw0, 0.0, 0.0)
        self.cascaded = att_law is not None
        self.att_law = att_law
        self.k_theta = k_theta
        self.k_omega = k_omega
        self.att_target = (q_hold, (0.0, 0.0, 0.0), P.gravity)   # hold: level, hover thrust
        self.fs_vz = 0.0             # failsafe: IMU-integrated vertical speed since entry
        self.fs_entry = None         # failsafe: when it began (None: not in failsafe)
        self.fs_yaw: Vec3 = (0.0, 0.0, 0.0)  # failsafe: the heading held
        self.tilt_guard_entries = 0
        self.tilt_guard_ticks = 0
        self.low_thrust_entries = 0
        self.low_thrust_ticks = 0
        self.failsafe_entries = 0
        self.failsafe_ticks = 0
        self._tilt_on = False        # the tilt guard acted last FL period
        self._low_on = False         # the low-thrust guard acted last FL period

    def counters(self) -> dict:
        """The guard and failsafe counters (class docstring), as a plain dict."""
        return {k: getattr(self, k) for k in (
            "tilt_guard_entries", "tilt_guard_ticks", "low_thrust_entries", "low_thrust_ticks",
            "failsafe_entries", "failsafe_ticks")}

    # ---------------------------------------------------------- commands --
    def _set_mode(self, mode: int, why: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self.why = why

    def offer_snap(self, pose_time_us: int, t_us: int, s_ff_w: Vec3, yaw_ref: Vec3) -> str:
        """An ``FL_SNAP_FF`` delivered at ``t_us``: its verdict; accepted, it
        is the command and the mode is ``FLY``."""
        v = self.gate.offer(pose_time_us, t_us)
        if v is ACCEPTED:
            self.s_ff_w = s_ff_w
            self.yaw_ref = yaw_ref
            self._set_mode(FLY, "commands from the ground")
        return v

    def offer_attitude(self, pose_time_us: int, t_us: int, q_d: tuple, omega_d: Vec3, u_d: float) -> str:
        """An ``FL_ATTITUDE_TARGET`` (cascaded baselines), as :meth:`offer_snap`."""
        v = self.gate.offer(pose_time_us, t_us)
        if v is ACCEPTED:
            self.att_target = (q_d, omega_d, u_d)
            self._set_mode(FLY, "commands from the ground")
        return v

    def ground_lost(self, why: str) -> None:
        """The node declared the ground lost (its lockstep watchdog)."""
        self._set_mode(FAILSAFE, why)

    # ----------------------------------------------------------- control --
    def control(self, t_us: int, R_est: tuple, omega_b: Vec3, q_est, imu,
                u_sat: float | None) -> tuple[float, Vec3]:
        """One law period at vehicle time ``t_us``: ``(u_cmd, alpha_b)``.

        ``R_est`` (row-major 9-tuple) and ``q_est`` are the attitude estimate
        (``q_est`` only read by the cascade), ``omega_b`` the gyro rate, ``f_b``
        an accelerometer: ``imu.specific_force_b`` (body, m/s^2) is read in
        failsafe only (the plant serves; a property costs a microsecond a tick), ``u_sat`` the thrust
        the actuators achieved if they saturated last period (else None)."""
        P = self.P
        if self.mode == FLY and self.gate.expired(t_us):
            self._set_mode(FAILSAFE, f"no command for {self.gate.hold_us / 1e6:g} s")
        mode = self.mode
        if mode == FAILSAFE:
            self.failsafe_ticks += 1
            if self.fs_entry is None:
                self.failsafe_entries += 1
                self.fs_entry = t_us
                self.fs_vz = 0.0
                self.fs_yaw = (math.atan2(R_est[3], R_est[0]), 0.0, 0.0)
            self.fs_vz += vertical_accel_w(R_est, imu.specific_force_b, P.gravity) * P.dt
            s_ff = failsafe_s_ff(failsafe_accel(self.fs_vz, self.failsafe), P.k3)
            yaw_ref = self.fs_yaw
        elif self.cascaded:
            self.fs_entry = None
            q_d, omega_d, u_d = self.att_target
            alpha_b = self.att_law(q_est, omega_b, q_d, omega_d, self.k_theta, self.k_omega)
            am = P.alpha_max
            alpha_b = (min(max(alpha_b[0], -am), am), min(max(alpha_b[1], -am), am),
                       min(max(alpha_b[2], -am), am))
            u_cmd = cascade_thrust(u_d, q_d, R_est, P.u_max)
            self.thrust = ThrustState(u_cmd, 0.0, u_cmd)
            return u_cmd, alpha_b
        else:
            self.fs_entry = None
            s_ff = self.s_ff_w
            yaw_ref = self.yaw_ref
        # the law's guards, counted with its own tests (fl_step: r22 >= cos_tilt_max, u > u_min)
        if R_est[8] >= P.cos_tilt_max:
            if self._tilt_on:
                self._tilt_on = False
        else:
            self.tilt_guard_ticks += 1
            if not self._tilt_on:
                self._tilt_on = True
                self.tilt_guard_entries += 1
        if self.thrust[0] > P.u_min:
            if self._low_on:
                self._low_on = False
        else:
            self.low_thrust_ticks += 1
            if not self._low_on:
                self._low_on = True
                self.low_thrust_entries += 1
        u_cmd, alpha_b, self.thrust = fl_step(self.thrust, omega_b, R_est, s_ff, yaw_ref, P, u_sat)
        return u_cmd, alpha_b
