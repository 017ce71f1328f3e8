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

The life cycle (issue 13; only with the floor, ``floor.enabled``: :func:`life_params`),
new numbers, the three above unchanged:

- ``DISARMED`` (3): on the floor, rotors stopped (``u_cmd = 0``). A landed
  start (``lifecycle.start: landed``) begins here; a valid command is taken
  (the gate, the latest ``s_ff``) but does not change the mode.
- ``ARMED`` (4): on the floor, rotors idling. :meth:`Onboard.arm` only from
  ``DISARMED``, on the floor, with a healthy link (:meth:`Onboard.link_healthy`).
  The thrust rises from 0 to ``idle_thrust`` in ``spoolup_s`` along a
  smoothstep (``u`` and ``u_dot`` continuous, ``u_dot`` 0 at both ends). No
  take-off within ``disarm_preflight_s``: disarmed.
- ``TAKEOFF`` (5): :meth:`Onboard.takeoff`, only from ``ARMED``. Once the
  spool-up is over the law takes over from the dynamic extension's state
  ``(u, u_dot) = (u_idle, 0)`` (and ``u_des = u_idle`` with the delay model,
  eq. ``thrustdelaymodel`` at rest): the thrust ``u = 0 < u_min`` of the
  floor is never the extension's state, so its ``1/u`` (eq. ``angxybody``)
  never meets the guard. With the ground's reference at rest on the floor,
  eq. ``udotdesbody`` then raises ``u`` smoothly as the extension's own second
  order response (``u'' = -k3 (u - g) - k4 u'``, k3 = 190, k4 = 25: about
  0.3 s) to hover, the floor carrying the difference; the reference's rise,
  continuous through snap, is the ground's (its planner from rest). The
  ground ends it with :meth:`Onboard.fly`.
- ``LAND`` (6): :meth:`Onboard.land`: the ground's commands (its landing
  reference to the floor) with the land detector
  (:mod:`vehicle_sil.land_detector`): from ground contact the vertical command
  is blended, over ``spoolup_s``, into the one that holds idle thrust (as
  PX4's position controller lowers thrust on ground contact); landed, it is
  ``ARMED`` again (the thrust to idle), and disarmed after ``disarm_land_s``
  (PX4's ``COM_DISARM_LAND``). The failsafe lands the same way.
- the link-loss failsafe in every mode: in the air ``FAILSAFE``; on the floor
  (the plant's contact) it means disarmed: ``ARMED`` and a vehicle touching
  the floor disarm, ``DISARMED`` stays so (and arming is refused).

Commands (:meth:`Onboard.arm`, :meth:`Onboard.disarm`, :meth:`Onboard.takeoff`,
:meth:`Onboard.land`, :meth:`Onboard.fly`, or :meth:`Onboard.request_mode` by
number) answer ``(accepted, reason)``: the reason is the one line for a
``STATUSTEXT`` and a ``COMMAND_ACK``.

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

from vehicle_sil.land_detector import GROUND_CONTACT, LANDED, LandDetector, LandParams, land_params
from vehicle_sil.law import LawParams, ThrustState, failsafe_s_ff, fl_step, hover_state, law_consts

Vec3 = tuple[float, float, float]

HOLD, FLY, FAILSAFE = 0, 1, 2
DISARMED, ARMED, TAKEOFF, LAND = 3, 4, 5, 6
MODE_NAMES = {HOLD: "HOLD", FLY: "FLY", FAILSAFE: "FAILSAFE", DISARMED: "DISARMED", ARMED: "ARMED",
              TAKEOFF: "TAKEOFF", LAND: "LAND"}
# MAVLink's MAV_STATE by mode (the names after MAV_STATE_), for HEARTBEAT.system_status
SYSTEM_STATE = {HOLD: "ACTIVE", FLY: "ACTIVE", FAILSAFE: "CRITICAL", DISARMED: "STANDBY", ARMED: "ACTIVE",
                TAKEOFF: "ACTIVE", LAND: "ACTIVE"}

# the modes on the floor: the thrust is the rotors' stop or their spool-up to idle, not the
# law's command (a thrust of 0 there is no limit reached)
ON_FLOOR = (DISARMED, ARMED)

_ZERO3 = (0.0, 0.0, 0.0)
_as_thrust = tuple.__new__     # ThrustState of a 3-tuple: ThrustState._make without its Python frame
_NO_THRUST = ThrustState(0.0, 0.0, 0.0)


def is_armed(mode: int) -> bool:
    """Whether the rotors may turn in ``mode`` (HEARTBEAT's
    ``MAV_MODE_FLAG_SAFETY_ARMED``): every mode but ``DISARMED``."""
    return mode != DISARMED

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


@dataclass(frozen=True)
class LifeParams:
    """The life cycle's constants (``configs/defaults.yaml``, ``lifecycle:``;
    :func:`life_params`), times in integer microseconds.

    landed : start landed and disarmed on the floor.
    u_idle : m/s^2, thrust while armed on the floor.
    spoolup_us : the smooth rise to idle at arming, the fall to idle on landing.
    disarm_preflight_us : armed on the floor without a take-off this long: disarmed.
    disarm_land_us : landed this long: disarmed (None: never).
    land : the land detector's thresholds.
    """

    landed: bool
    u_idle: float
    spoolup_us: int
    disarm_preflight_us: int
    disarm_land_us: int | None
    land: LandParams


def life_params(cfg) -> LifeParams | None:
    """:class:`LifeParams` of a configuration, or None without a floor
    (``floor.enabled`` false: the vehicle starts in the air and the stack is
    today's, modes ``HOLD``, ``FLY``, ``FAILSAFE`` only)."""
    if not cfg.floor.enabled:
        return None
    lc = cfg.lifecycle
    us = lambda s: int(round(s * 1e6))                  # noqa: E731
    return LifeParams(landed=lc.start == "landed", u_idle=float(lc.idle_thrust), spoolup_us=us(lc.spoolup_s),
                      disarm_preflight_us=us(lc.disarm_preflight_s),
                      disarm_land_us=None if lc.disarm_land_s is None else us(lc.disarm_land_s),
                      land=land_params(lc, cfg.control.gravity))


def smoothstep_thrust(t_us: int, t0_us: int, u0: float, u1: float, span_us: int) -> tuple[float, float]:
    """``(u, u_dot)`` of the rise (or fall) from ``u0`` at ``t0_us`` to ``u1``
    over ``span_us``: ``u0 + (u1 - u0) (3 s^2 - 2 s^3)``, ``s`` the elapsed
    fraction in [0, 1]; ``u`` and ``u_dot`` (m/s^3) continuous, ``u_dot`` 0 at
    both ends (so the law takes over from ``(u1, 0)``)."""
    if span_us <= 0 or t_us >= t0_us + span_us:
        return u1, 0.0
    s = (t_us - t0_us) / span_us
    if s < 0.0:
        s = 0.0
    du = u1 - u0
    return u0 + du * s * s * (3.0 - 2.0 * s), du * 6.0 * s * (1.0 - s) / (span_us * 1e-6)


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
                 k_omega: Vec3 = (0.0, 0.0, 0.0), life: LifeParams | None = None) -> None:
        self.P = P
        self.gate = CommandGate(hold_us)
        self.failsafe = failsafe
        self.mode = HOLD
        self.why = "start"
        self.thrust = hover_state(P.gravity)
        # the life cycle (module docstring); None: today's stack, the floor never sensed
        self.life = life
        self.detector = LandDetector(life.land) if life is not None else None
        self.on_floor = life is not None and life.landed   # the plant's contact, last period
        self.ground_is_lost = False  # the node declared the ground lost
        self.ramp = None             # (t0_us, u0, u1, span_us): spool-up / down to idle
        self.disarm_at_us = None     # ARMED: auto-disarm due then
        self.disarm_why = ""
        self.blend = 0.0             # LAND, FAILSAFE on ground contact: weight of the idle-thrust command
        self.refused_why = ""        # the last refused command's reason
        self.arms = self.disarms = self.auto_disarms = self.refusals = 0
        self.link_loss_disarms = self.link_loss_on_floor = 0
        if life is not None and life.landed:
            self.mode = DISARMED
            self.why = "landed start"
            self.thrust = _NO_THRUST
        self.s_ff_w: Vec3 = (0.0, 0.0, 0.0)
        self.yaw_ref: Vec3 = (float(yaw0), 0.0, 0.0)   # floats: the compiled law's argument types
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
        self._fl_k = None            # the compiled law (use_kernels), None: law.fl_step
        self._fl_consts = None

    def use_kernels(self, kernels) -> bool:
        """Run the law compiled (vehicle_sil/law_numba.py ``fl_step``, bit for bit
        :func:`vehicle_sil.law.fl_step`), from the namespace
        :func:`vehicle_sil.kernels.load` returns; ``None`` keeps the reference.
        Whether the compiled one is in use."""
        if kernels is None:
            return False
        import numpy as np

        self._fl_k = kernels.fl_step
        self._fl_consts = np.array(law_consts(self.P), dtype=np.float64)
        return True

    def counters(self) -> dict:
        """The guard and failsafe counters (class docstring), as a plain dict;
        with the life cycle also its own: arms, disarms (all), auto-disarms
        (pre-flight and after landing), refused commands, disarms for a link
        lost on the floor, link losses while disarmed, landings detected."""
        out = {k: getattr(self, k) for k in (
            "tilt_guard_entries", "tilt_guard_ticks", "low_thrust_entries", "low_thrust_ticks",
            "failsafe_entries", "failsafe_ticks")}
        if self.life is not None:
            out.update({k: getattr(self, k) for k in (
                "arms", "disarms", "auto_disarms", "refusals", "link_loss_disarms", "link_loss_on_floor")})
            out["landings_detected"] = self.detector.detections
        return out

    # -------------------------------------------------------- life cycle --
    def link_healthy(self, t_us: int) -> bool:
        """A valid command accepted within the hold time and the ground not lost."""
        g = self.gate
        return not self.ground_is_lost and g.accepted_at_us is not None and not g.expired(t_us)

    def _refuse(self, why: str) -> tuple[bool, str]:
        self.refusals += 1
        self.refused_why = why
        return False, why

    def _disarm(self, why: str) -> None:
        self._set_mode(DISARMED, why)
        self.disarms += 1
        self.thrust = _NO_THRUST
        self.ramp = None
        self.disarm_at_us = None
        self.blend = 0.0
        self.fs_entry = None
        self.detector.reset()

    def _to_idle(self, t_us: int, u0: float, disarm_in_us: int | None, why: str) -> None:
        """Rotors to idle on the floor (``ARMED``) from thrust ``u0``; disarm in ``disarm_in_us``."""
        self.ramp = (t_us, u0, self.life.u_idle, self.life.spoolup_us)
        self.disarm_at_us = None if disarm_in_us is None else t_us + disarm_in_us
        self.blend = 0.0
        self.fs_entry = None
        self.detector.reset()
        self._set_mode(ARMED, why)

    def _spooled(self, t_us: int) -> float:
        """The spool ramp's thrust now, held as the law's thrust state."""
        t0, u0, u1, span = self.ramp
        u, u_dot = smoothstep_thrust(t_us, t0, u0, u1, span)
        tau = self.P.tau_u
        self.thrust = ThrustState(u, u_dot, u + u_dot / tau if tau is not None else u)
        return u

    def arm(self, t_us: int) -> tuple[bool, str]:
        """Arm: only ``DISARMED``, on the floor, with a healthy link."""
        if self.life is None:
            return self._refuse("no life cycle without the floor (floor.enabled)")
        if self.mode != DISARMED:
            return self._refuse("already armed" if self.mode == ARMED else "already armed and flying")
        if not self.on_floor:
            return self._refuse("not on the floor")
        if not self.link_healthy(t_us):
            return self._refuse("link not healthy: no valid command from the ground")
        self.arms += 1
        self._to_idle(t_us, 0.0, self.life.disarm_preflight_us, "armed")
        self.disarm_why = "no take-off after arming: disarmed"
        return True, "armed"

    def disarm(self, t_us: int, force: bool = False) -> tuple[bool, str]:
        """Disarm: on the floor (or ``ARMED``); in the air only with ``force``
        (the rotors stop and it falls)."""
        if self.life is None:
            return self._refuse("no life cycle without the floor (floor.enabled)")
        if self.mode == DISARMED:
            return True, "already disarmed"
        if self.mode != ARMED and not self.on_floor:
            if not force:
                return self._refuse("in the air: disarm refused (force it to stop the rotors)")
            self._disarm("disarmed in the air (forced)")
            return True, "disarmed in the air (forced)"
        self._disarm("disarmed")
        return True, "disarmed"

    def takeoff(self, t_us: int) -> tuple[bool, str]:
        """Take off: only ``ARMED`` (a spool-up still running finishes first)."""
        if self.life is None:
            return self._refuse("no life cycle without the floor (floor.enabled)")
        if self.mode == DISARMED:
            return self._refuse("not armed")
        if self.mode != ARMED:
            return self._refuse("already flying")
        self.disarm_at_us = None
        self.detector.reset()
        self._set_mode(TAKEOFF, "take-off")
        return True, "taking off"

    def land(self, t_us: int) -> tuple[bool, str]:
        """Land: from ``TAKEOFF``, ``FLY``, ``HOLD`` or ``FAILSAFE``."""
        if self.life is None:
            return self._refuse("no life cycle without the floor (floor.enabled)")
        if self.mode in (DISARMED, ARMED):
            return self._refuse("on the floor")
        if self.mode == LAND:
            return True, "already landing"
        self.detector.reset()
        self._set_mode(LAND, "landing")
        return True, "landing"

    def fly(self, t_us: int) -> tuple[bool, str]:
        """Fly the ground's commands: ends a take-off, or aborts a landing."""
        if self.life is None:
            return self._refuse("no life cycle without the floor (floor.enabled)")
        if self.mode in (DISARMED, ARMED):
            return self._refuse("on the floor: take off first")
        if self.mode == FLY:
            return True, "already flying"
        if self.mode in (HOLD, FAILSAFE):
            return self._refuse("flies on the ground's next valid command")
        if self.mode == TAKEOFF and self.ramp is not None:
            return self._refuse("still spooling up")
        why = "take-off done" if self.mode == TAKEOFF else "landing aborted"
        self.blend = 0.0
        self._set_mode(FLY, why)
        return True, why

    def request_mode(self, mode: int, t_us: int, force: bool = False) -> tuple[bool, str]:
        """A mode asked for by number (the wire's ``FL_MODE``): the command
        that leads there (``ARMED``: :meth:`arm`, ``DISARMED``: :meth:`disarm`,
        ``TAKEOFF``, ``LAND``, ``FLY``); ``HOLD`` and ``FAILSAFE`` are the
        vehicle's own and cannot be asked for."""
        if mode == ARMED:
            return self.arm(t_us)
        if mode == DISARMED:
            return self.disarm(t_us, force)
        if mode == TAKEOFF:
            return self.takeoff(t_us)
        if mode == LAND:
            return self.land(t_us)
        if mode == FLY:
            return self.fly(t_us)
        return self._refuse(f"mode {MODE_NAMES.get(mode, mode)} cannot be asked for")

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
            if self.mode <= FAILSAFE:          # HOLD, FLY, FAILSAFE; not the floor's nor the ground's own
                self._set_mode(FLY, "commands from the ground")
        return v

    def offer_attitude(self, pose_time_us: int, t_us: int, q_d: tuple, omega_d: Vec3, u_d: float) -> str:
        """An ``FL_ATTITUDE_TARGET`` (cascaded baselines), as :meth:`offer_snap`."""
        v = self.gate.offer(pose_time_us, t_us)
        if v is ACCEPTED:
            self.att_target = (q_d, omega_d, u_d)
            if self.mode <= FAILSAFE:
                self._set_mode(FLY, "commands from the ground")
        return v

    def ground_lost(self, why: str) -> None:
        """The node declared the ground lost (its lockstep watchdog): in the
        air ``FAILSAFE``; on the floor (life cycle) disarmed, or stays so."""
        self.ground_is_lost = True
        if self.life is None:
            self._set_mode(FAILSAFE, why)
        elif self.mode == DISARMED:
            self.link_loss_on_floor += 1
        elif self.mode == ARMED or self.on_floor:
            self.link_loss_disarms += 1
            self._disarm(f"{why}: on the floor, disarmed")
        else:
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
        life = self.life
        if life is None:
            if self.mode == FLY and self.gate.expired(t_us):
                self._set_mode(FAILSAFE, f"no command for {self.gate.hold_us / 1e6:g} s")
        else:
            out = self._life(t_us, omega_b, imu)
            if out is not None:
                return out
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
            w = self.blend
            if w > 0.0:                                      # landing on the floor: toward idle
                u_cmd = (1.0 - w) * u_cmd + w * life.u_idle
            self.thrust = ThrustState(u_cmd, 0.0, u_cmd)
            return u_cmd, alpha_b
        else:
            self.fs_entry = None
            s_ff = self.s_ff_w
            yaw_ref = self.yaw_ref
        if life is not None and self.blend > 0.0:
            # landing on the floor: the vertical command blended into the one holding idle thrust
            w = self.blend
            s_ff = (s_ff[0], s_ff[1], (1.0 - w) * s_ff[2] + w * P.k3 * (life.u_idle - P.gravity))
        fl_k = self._fl_k
        if fl_k is None:
            u_cmd, alpha_b, th = fl_step(self.thrust, omega_b, R_est, s_ff, yaw_ref, P, u_sat)
        else:
            th = self.thrust
            u_cmd, alpha_b, th = fl_k(th[0], th[1], th[2], omega_b, R_est, s_ff, yaw_ref, self._fl_consts,
                                      0.0 if u_sat is None else u_sat, u_sat is not None)
        self.took_law(th, R_est[8])
        return u_cmd, alpha_b

    def took_law(self, thrust: tuple, r22: float) -> None:
        """The end of a period in which the law ran (:meth:`control`'s, or
        the compiled tick's when :meth:`law_plain`, vehicle_sil/tick_numba.py):
        the failsafe's memory dropped outside the failsafe, the law's guards
        counted with its own tests (fl_step: ``r22 >= cos_tilt_max`` of the
        attitude estimate it used, ``u > u_min`` of the thrust state it
        started from, :attr:`thrust` until now), and ``thrust`` (its next
        ``(u, u_dot, u_des)``) the state."""
        if self.mode != FAILSAFE:
            self.fs_entry = None
        P = self.P
        if r22 >= P.cos_tilt_max:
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
        self.thrust = _as_thrust(ThrustState, thrust)

    def law_plain(self, t_us: int) -> bool:
        """Whether :meth:`control` at ``t_us`` is the law alone: feedback
        linearization without the life cycle, in ``HOLD``, or in ``FLY`` with
        commands not expired (no mode change), so that the compiled tick
        (vehicle_sil/tick_numba.py) and :meth:`took_law` stand for it."""
        if self.cascaded or self.life is not None:
            return False
        mode = self.mode
        if mode == FLY:
            return not self.gate.expired(t_us)
        return mode == HOLD

    def _life(self, t_us: int, omega_b: Vec3, imu) -> tuple[float, Vec3] | None:
        """The life cycle's part of a period: the floor's contact read from
        ``imu`` (``in_contact``; ``v_w[2]`` for the land detector), expiry,
        auto-disarm, the spool ramps, the detector and the landing blend.
        ``(u_cmd, alpha_b)`` when the floor's modes decide the output, None
        when the law runs."""
        life = self.life
        contact = imu.in_contact
        self.on_floor = contact
        mode = self.mode
        if mode == DISARMED:
            self.thrust = _NO_THRUST
            return 0.0, _ZERO3
        if mode in (ARMED, TAKEOFF, LAND, FLY) and self.gate.expired(t_us):
            why = f"no command for {self.gate.hold_us / 1e6:g} s"
            if mode == ARMED or contact:
                self.link_loss_disarms += 1
                self._disarm(f"{why}: on the floor, disarmed")
                return 0.0, _ZERO3
            self._set_mode(FAILSAFE, why)
            mode = FAILSAFE
        if mode == ARMED:
            if self.disarm_at_us is not None and t_us >= self.disarm_at_us:
                self.auto_disarms += 1
                self._disarm(self.disarm_why)
                return 0.0, _ZERO3
            return self._spooled(t_us), _ZERO3
        if mode == TAKEOFF:
            if self.ramp is not None:
                t0, _, u1, span = self.ramp
                if t_us < t0 + span:
                    return self._spooled(t_us), _ZERO3
                self.ramp = None                 # the law takes over from (u_idle, 0)
                self.thrust = ThrustState(u1, 0.0, u1)
            return None
        if mode == HOLD:
            return None
        # FLY, LAND, FAILSAFE: the land detector
        det = self.detector
        st = det.update(t_us, contact, imu.v_w[2], self.thrust[0], omega_b)
        if st == LANDED:
            self.disarm_why = "landed: disarmed"
            self._to_idle(t_us, self.thrust[0], life.disarm_land_us, "landed")
            return self._spooled(t_us), _ZERO3
        if mode != FLY:
            step = self.P.dt * 1e6 / life.spoolup_us if life.spoolup_us > 0 else 1.0
            w = self.blend
            if st >= GROUND_CONTACT:
                w = w + step if w + step < 1.0 else 1.0
            elif w > 0.0:
                w = w - step if w - step > 0.0 else 0.0
            self.blend = w
        return None
