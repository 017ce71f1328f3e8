"""The ground's face to a ground station (``offboard run --gcs``, ``quadfl fly --gcs``): one PX4 quadrotor.

Over one UDP endpoint the ground presents ONE MAVLink system: the vehicle's
system id, component 1 (MAV_COMP_ID_AUTOPILOT1), ``MAV_TYPE_QUADROTOR``,
``MAV_AUTOPILOT_PX4`` with PX4's custom modes (:mod:`offboard.px4_modes`: the
identity MAVSDK and QGroundControl command by). The vehicle process's own
``--gcs`` stream (the simulator's truth) is a system of its own
(``mavlink_dialect.SIM_GCS_SYSID``), never this one.

What it serves, each by its pure module (this module is the wiring):

- COMMAND_LONG / COMMAND_INT: :func:`offboard.commands.decide`. Arm, disarm,
  take-off and land cross the radio as ``FL_COMMAND``; their COMMAND_ACK is
  the vehicle's answer (``FL_COMMAND_ACK``), sent when it comes back (a
  pose's round trip), so a client that arms and then takes off sees the
  vehicle armed. A repeat of a command still waiting for its answer is not
  served twice.
- SET_POSITION_TARGET_LOCAL_NED: :mod:`offboard.setpoints` (PX4's semantics);
  position setpoints are flown in OFFBOARD, each new target planned from the
  current reference (:mod:`offboard.commanded`), the plan's samples checked
  against the fence (:mod:`offboard.geofence`: refused, not clipped).
  Velocity setpoints (position ignored) are flown too: clipped to
  ``gcs.max_speed_m_s`` in norm as PX4 clips them (one STATUSTEXT per run of
  clipped ones), reached by a transition from the current reference within
  ``gcs.max_accel_m_s2`` and kept at constant velocity (yaw held, or the yaw
  rate integrated) until the next setpoint, the stream's loss (a stop) or the
  fence (a stop planned inside it, ``Geofence.time_to_exit``).
  Acceleration setpoints are parsed and refused (counted, one STATUSTEXT): an
  acceleration held has no bound on speed or position. A stream silent for
  ``gcs.offboard_loss_timeout_s`` falls back to hold (AUTO.LOITER).
- the mission protocol: :class:`offboard.mission.MissionServer`; legs flown
  one after the other, each planned from the current reference, reached when
  the plan has ended and the measured pose is within the leg's acceptance
  radius.
- the parameter protocol: :class:`offboard.params.ParamTable`; an accepted
  change applies at once (limits, take-off height, the stream timeout, the
  disturbance model).

Who may command: the components that announce themselves as ground stations
(:class:`offboard.commands.GcsPeers`), at most :class:`CommandRateLimit`'s
rate. With ``gcs.signing_key_file`` set, commands, setpoints, mission
uploads, mission clears and parameter changes are served only signed with
that key, verified by :class:`mavlink_dialect.wire.Receiver` (the signature
checked before the stream's timestamp moves, as on the radio link);
unsigned, badly signed and replayed ones are refused and counted, commands
answered COMMAND_ACK DENIED. What the ground sends the ground station is then
signed too (MAVLink 2 signing, timestamps from the wall clock: no maths reads
them), so a client that accepts only signed packets hears it. Reads
(heartbeats, parameter and mission downloads, message requests) pass unsigned.

Time: every decision takes the pose clock (the newest pose's time, in s),
never the wall clock; the wall clock only stamps outgoing signatures.
"""
from __future__ import annotations

import math
import socket
import sys
import time

import numpy as np

import mavlink_dialect as md
from mavlink_dialect import frames
from mavlink_dialect.transport import UDP_RCVBUF_BYTES
from mavlink_dialect.wire import Receiver, enable_signing, load_key
from offboard import mav_common as mc
from offboard import px4_modes
from offboard.commanded import MAX_YAW_RATE, floor_rest_z
from offboard.commands import (KNOWN_GCS_IDS, Arm, Command, CommandRateLimit, Disarm, GcsPeers, Land, Limits, SendMessage,
                               SetInterval, SetMode, StartMission, Takeoff, VehicleStatus, addressed_to, decide)
from offboard.geodesy import Origin, global_position_int, home_position
from offboard.geofence import Geofence
from offboard.mission import MissionLimits, MissionServer, item_from_fields
from offboard.params import ParamTable
from offboard.px4_modes import Mode
from offboard.setpoints import (ACCELERATION, VELOCITY, Refusal, Setpoint, SetpointStream, fence_check,
                                parse_local_ned)

# the vehicle's onboard modes (the dialect's FL_MODE)
HOLD, FLY, FAILSAFE, DISARMED, ARMED, TAKEOFF, LAND = 0, 1, 2, 3, 4, 5, 6
FORCE_DISARM = 1
LAND_BELOW_FLOOR_M = 0.03     # a landing reference ends this far into the floor (the gear is pressed, not hovering)
SPOOLUP_MARGIN_S = 0.05       # the take-off plan starts this long after the vehicle's spool-up ends
PARAMS_PER_POSE = 10          # a parameter list goes out this many PARAM_VALUE per pose (paced, not in one burst)

GUARDED = frozenset({"COMMAND_LONG", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "MISSION_COUNT",
                     "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "PARAM_SET"})

# default stream intervals, us (SET_MESSAGE_INTERVAL changes them)
DEFAULT_INTERVAL_US = {
    mc.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000, mc.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    mc.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1_000_000, mc.MAVLINK_MSG_ID_HOME_POSITION: 2_000_000,
    mc.MAVLINK_MSG_ID_MISSION_CURRENT: 1_000_000, mc.MAVLINK_MSG_ID_ATTITUDE: 50_000,
    mc.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50_000, mc.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 100_000,
}
ODOMETRY_FORWARD_US = 50_000   # the vehicle's ODOMETRY, forwarded as it reached us, at most this often

# MAV_SYS_STATUS_SENSOR bits a simulated quadrotor has, all present, enabled and healthy
_SENSORS = (0x1 | 0x2 | 0x4 | 0x8 | 0x20 | 0x400 | 0x800 | 0x1000 | 0x8000 | 0x200000)


class GcsError(RuntimeError):
    """A ground-station endpoint that cannot be opened: one line."""


class GcsFace:
    def __init__(self, cfg, endpoint, trajectory, send_vehicle, log_note, sysid: int = md.VEHICLE_SYSID,
                 reload_model=None):
        """``endpoint``: a parsed ``udpin:`` / ``udpout:`` endpoint; ``trajectory``: the
        :class:`~offboard.commanded.Commanded` reference the ground flies (None: a fixed
        trajectory, watched only: motion commands are refused); ``send_vehicle(msg)``
        puts a dialect message on the uplink; ``log_note(text)`` logs one line in the
        ground's log; ``reload_model(cfg)`` applies a parameter change to the
        disturbance model."""
        self.cfg = cfg
        self.traj = trajectory
        self.send_vehicle = send_vehicle
        self.log_note = log_note
        self.reload_model = reload_model
        self.sysid = sysid
        self.mod = md.dialect()
        self.mav = md.new_mavlink(sysid, mc.MAV_COMP_ID_AUTOPILOT1)
        g = cfg.gcs
        self.key = load_key(g.signing_key_file) if g.signing_key_file else None
        if self.key is not None:
            # 10 us units since 2015-01-01, from the wall clock (a signature's stamp, not part of any maths)
            enable_signing(self.mav, self.key, int((time.time() - 1420070400) * 1e5))
        self.rx_open = Receiver(md.new_mavlink(sysid, 0), None)
        self.rx_signed = (Receiver(md.new_mavlink(sysid, 0), None, key=self.key, require_signed=True)
                          if self.key is not None else None)
        self._open_socket(endpoint)
        self._apply_gcs(cfg)
        self.stream = SetpointStream(g.offboard_loss_timeout_s)
        self.mission = MissionServer(MissionLimits.from_config(g))
        self.params = ParamTable(cfg)
        self.origin = Origin.from_config(g)
        self.peers = GcsPeers(our_system=sysid)
        self.peers.allowed = self._allowed
        self.rate = CommandRateLimit()
        self.rest_z = floor_rest_z(cfg) if cfg.floor.enabled else None
        self.landed_start = cfg.floor.enabled and cfg.lifecycle.start == "landed"
        self.spoolup_s = cfg.lifecycle.spoolup_s
        # what the ground knows of the vehicle
        self.fl_mode = DISARMED if self.landed_start else HOLD
        self.mode = Mode.POSCTL if self.landed_start else Mode.LOITER
        self.t = 0.0                     # s, the pose clock: the newest pose's time
        self.t_us = 0
        self.pose = None                 # the newest pose (offboard.pose_source.Pose)
        self.have_pose = False
        self.home_w = None
        self.t_armed_s = None            # vehicle time of the last arming (its spool-up began then)
        self.intervals = dict(DEFAULT_INTERVAL_US)
        self.next_due = {k: 0 for k in self.intervals}
        self.next_odom_us = 0
        self.param_queue: list = []
        self.seq = 0
        self.pending: dict[int, tuple] = {}    # FL_COMMAND seq -> (command id or None, src, on_accept)
        self.after_takeoff = None        # what follows a take-off plan's end (None: hold)
        self.takeoff_fly_sent = False
        self.takeoff_end_s = None
        self.offboard_goal = None
        self.leg = None                  # the mission leg being flown
        self.leg_phase = None            # "fly" | "hold" | "land"
        self.leg_arrived_s = None
        self.last_refusal = ""
        self.last_clip = ""
        self.counts = {"rx": 0, "commands": 0, "commands_denied": 0, "commands_unsupported": 0, "not_addressed": 0,
                       "not_a_gcs": 0, "flood": 0, "unsigned_refused": 0, "setpoints": 0, "setpoints_refused": 0,
                       "setpoints_clipped": 0, "fence_stops": 0,
                       "fence_refused": 0, "param_sets": 0, "mission_uploads": 0, "vehicle_refusals": 0,
                       "sent": 0, "send_errors": 0}

    # ------------------------------------------------------------- socket --
    def _open_socket(self, ep) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
        self.clients: list = []          # where to send: udpout's address, or udpin's senders
        try:
            if ep.kind == "udpin":
                self.sock.bind((ep.host or "127.0.0.1", ep.port))
            else:
                addr = (socket.gethostbyname(ep.host), ep.port)
                self.sock.bind(("127.0.0.1" if addr[0].startswith("127.") else "0.0.0.0", 0))
                self.clients.append(addr)
        except OSError as e:
            raise GcsError(f"--gcs: cannot open udp {ep.host}:{ep.port}: {e.strerror or e}") from None
        self.sock.setblocking(False)
        self.kind = ep.kind
        self.where = f"{ep.kind}:{ep.host}:{ep.port}"

    def close(self) -> None:
        self.sock.close()

    def _send(self, msg) -> None:
        """Send one message (a pymavlink message, or a :class:`~offboard.mav_common.Msg`)."""
        if isinstance(msg, mc.Msg):
            msg = getattr(self.mav, msg.name.lower() + "_encode")(**msg.fields)
        buf = md.pack(msg, self.mav)
        for addr in self.clients:
            try:
                self.sock.sendto(buf, addr)
                self.counts["sent"] += 1
            except OSError:
                self.counts["send_errors"] += 1

    def _send_all(self, msgs) -> None:
        for m in msgs:
            self._send(m)

    def _say(self, text: str, severity: int = mc.MAV_SEVERITY_INFO) -> None:
        """A STATUSTEXT to the ground station, and the same line in the ground's log."""
        self._send_all(mc.statustexts(text, severity))
        self.log_note(text)

    # ------------------------------------------------------ configuration --
    def _apply_gcs(self, cfg) -> None:
        g = cfg.gcs
        self.cfg = cfg
        self.limits = Limits.from_config(g)
        self.fence = Geofence.from_config(g)
        self.max_speed = g.max_speed_m_s
        self.max_accel = g.max_accel_m_s2
        self.land_speed = g.land_speed_m_s
        if hasattr(self, "stream"):
            self.stream.timeout_s = float(g.offboard_loss_timeout_s)

    # ------------------------------------------------------------ status --
    @property
    def armed(self) -> bool:
        return self.fl_mode != DISARMED if self.rest_z is not None else True

    @property
    def landed(self) -> bool:
        return self.fl_mode in (DISARMED, ARMED)

    def status(self) -> VehicleStatus:
        return VehicleStatus(armed=self.armed, landed=self.landed, mode=self.mode,
                             link_healthy=self.have_pose and self.fl_mode != FAILSAFE,
                             failsafe=self.fl_mode == FAILSAFE, setpoint_stream=self.stream.live(self.t),
                             mission_count=len(self.mission.mission.items))

    # ---------------------------------------------------- from the vehicle --
    def on_vehicle_state(self, mode: int) -> None:
        if mode == self.fl_mode:
            return
        was = self.fl_mode
        self.fl_mode = mode
        if mode == DISARMED and was != DISARMED:
            self._on_disarmed()
        elif mode == ARMED and was in (LAND, FLY, FAILSAFE, TAKEOFF, HOLD):
            self._on_landed()

    def _on_disarmed(self) -> None:
        if self.traj is not None and self.pose is not None and self.rest_z is not None:
            p = self.pose.p_w
            self.traj.rest_at((float(p[0]), float(p[1]), self.rest_z, self.traj.sample(self.t).psi))
        self.mode = Mode.POSCTL
        self.leg = None
        self.after_takeoff = None

    def _on_landed(self) -> None:
        if self.mode is Mode.MISSION and self.leg is not None and self.leg.kind == "land":
            self._send_all(self.mission.reached(self.leg.seq, done=True))
            self.leg = None
        self.mode = Mode.LAND

    def on_command_ack(self, msg) -> None:
        """The vehicle's answer to one of our FL_COMMANDs: the client's COMMAND_ACK, and the motion it starts."""
        p = self.pending.pop(int(msg.seq), None)
        self.fl_mode_now(int(msg.mode_now))
        if p is None:
            return
        cmd_id, src, on_accept = p
        ok = msg.result == mc.MAV_RESULT_ACCEPTED
        if ok:
            if int(msg.mode) == ARMED:
                self.t_armed_s = msg.time_usec * 1e-6
                if self.pose is not None:
                    self.home_w = tuple(float(c) for c in self.pose.p_w)
                    self._send(home_position(self.home_w, self.origin, self.traj.sample(self.t).psi
                                             if self.traj is not None else 0.0))
            if on_accept is not None:
                on_accept()
        else:
            self.counts["vehicle_refusals"] += 1
        if cmd_id is not None:
            self._send(mc.command_ack(cmd_id, int(msg.result), src[0], src[1]))

    def fl_mode_now(self, mode: int) -> None:
        self.on_vehicle_state(mode)

    def forward(self, msg) -> None:
        """A vehicle message forwarded as it reached us (with the radio's delay): STATUSTEXT, ODOMETRY."""
        typ = msg.get_type()
        if typ == "ODOMETRY":
            t = int(msg.time_usec)
            if t < self.next_odom_us:
                return
            self.next_odom_us = t + ODOMETRY_FORWARD_US
        self._send(msg)

    def _command_vehicle(self, mode: int, on_accept=None, cmd_id=None, src=(0, 0), force: bool = False) -> None:
        self.seq = (self.seq + 1) & 0xFFFF
        self.pending[self.seq] = (cmd_id, src, on_accept)
        self.send_vehicle(self.mod.MAVLink_fl_command_message(self.t_us, self.seq, mode, int(force)))

    def _pending_for(self, cmd_id: int, src) -> bool:
        return any(c == cmd_id and s == src for c, s, _ in self.pending.values())

    # ------------------------------------------------------------ receive --
    def poll(self) -> None:
        """Read everything the ground station sent (non-blocking)."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.kind == "udpin" and addr not in self.clients:
                self.clients.append(addr)
                del self.clients[:-4]            # the latest few senders
            self.counts["rx"] += 1
            if self.rx_signed is not None:
                msgs = self.rx_signed.decode_datagram(data)
                if msgs:
                    for m in msgs:
                        self._on_message(m, True)
                    continue
                for m in self.rx_open.decode_datagram(data):
                    self._on_message(m, False)
            else:
                for m in self.rx_open.decode_datagram(data):
                    self._on_message(m, True)

    def _on_message(self, m, verified: bool) -> None:
        typ = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if src[0] == self.sysid:
            return                                  # our own echo (a ground station forwarding)
        if typ == "HEARTBEAT":
            self.peers.on_heartbeat(src[0], src[1], m.type, self.t)
            return
        if typ in GUARDED and not verified:
            self.counts["unsigned_refused"] += 1
            if typ in ("COMMAND_LONG", "COMMAND_INT") and addressed_to(m.target_system, m.target_component,
                                                                         self.sysid):
                self._send(mc.command_ack(m.command, mc.MAV_RESULT_DENIED, src[0], src[1]))
                self._send_all(mc.statustexts("Refused: not signed with the key", mc.MAV_SEVERITY_WARNING))
            return
        if typ in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(m, src)
        elif typ == "SET_POSITION_TARGET_LOCAL_NED":
            self._on_setpoint(m, src)
        elif typ in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if not addressed_to(m.target_system, m.target_component, self.sysid):
                return
            if typ == "PARAM_REQUEST_LIST":
                self.param_queue = self.params.on_request_list()
            elif typ == "PARAM_REQUEST_READ":
                self._send_all(self.params.on_request_read(m.param_id, m.param_index))
            else:
                if self.peers.allowed(*src, self.t) is not None:
                    self.counts["not_a_gcs"] += 1
                    return
                self.counts["param_sets"] += 1
                msgs, new = self.params.on_set(m.param_id, m.param_value, m.param_type)
                self._send_all(msgs)
                if new is not None:
                    self._apply_gcs(new)
                    if self.reload_model is not None:
                        self.reload_model(new)
                    self.log_note(f"param {m.param_id} = {m.param_value:g}")
        elif typ.startswith("MISSION_"):
            self._on_mission(m, typ, src)

    def _allowed(self, sysid: int, compid: int, t_s: float) -> str | None:
        """Who may command: a component that announced itself as a ground station
        (GcsPeers), or one with a known ground station's ids (MAVSDK 245/190,
        MAVProxy 255/230, QGroundControl 255/190), whose first commands may come
        before its first heartbeat (MAVSDK asks for AUTOPILOT_VERSION at once)."""
        if (sysid, compid) in KNOWN_GCS_IDS:
            return None
        return GcsPeers.allowed(self.peers, sysid, compid, t_s)

    # ------------------------------------------------------------ commands --
    def _on_command(self, m, src) -> None:
        if not addressed_to(m.target_system, m.target_component, self.sysid):
            self.counts["not_addressed"] += 1
            return
        why = self.peers.allowed(*src, self.t)
        if why is not None:
            self.counts["not_a_gcs"] += 1
            self._send(mc.command_ack(m.command, mc.MAV_RESULT_DENIED, src[0], src[1]))
            return
        if self._pending_for(m.command, src):
            return                                  # a repeat of one on its way to the vehicle
        if not self.rate.take(self.t):
            self.counts["flood"] += 1
            self._send_all(CommandRateLimit.flood_decision().messages(m.command, *src))
            return
        self.counts["commands"] += 1
        if m.get_type() == "COMMAND_LONG":
            cmd = Command.from_long(m.command, m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        else:
            cmd = Command.from_int(m.command, m.frame, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)
        d = decide(cmd, self.status(), self.limits)
        a = d.action
        if d.result == mc.MAV_RESULT_UNSUPPORTED:
            self.counts["commands_unsupported"] += 1
        elif d.result != mc.MAV_RESULT_ACCEPTED:
            self.counts["commands_denied"] += 1
        # a motion without a commanded reference, or offboard / mission on the floor: refused here
        refusal = self._refuse_action(a)
        if refusal is not None:
            self.counts["commands_denied"] += 1
            self._send(mc.command_ack(cmd.command, mc.MAV_RESULT_DENIED, *src))
            self._say(refusal, mc.MAV_SEVERITY_WARNING)
            return
        if isinstance(a, (Arm, Disarm, Takeoff, Land)) or (isinstance(a, SetMode) and a.mode is Mode.LAND):
            # answered when the vehicle has answered (its reason, if any, comes as its STATUSTEXT)
            for msg in d.messages(cmd.command, *src)[1:]:
                self._send(msg)
            self._act(a, cmd.command, src)
            return
        self._send_all(d.messages(cmd.command, *src))
        if d.reason and d.result != mc.MAV_RESULT_ACCEPTED:
            self.log_note(d.reason)
        if a is not None:
            self._act(a, cmd.command, src)

    def _refuse_action(self, a) -> str | None:
        moves = isinstance(a, (Takeoff, Land, StartMission)) or (
            isinstance(a, SetMode) and a.mode in (Mode.OFFBOARD, Mode.MISSION, Mode.LAND, Mode.LOITER))
        if moves and self.traj is None:
            return "Refused: this scenario's reference is fixed (trajectory.kind: commanded to command it)"
        if isinstance(a, (Arm, Takeoff)) and self.rest_z is None:
            return "Refused: no life cycle without the floor (floor.enabled)"
        if self.landed and (isinstance(a, StartMission) or (isinstance(a, SetMode) and a.mode in (
                Mode.OFFBOARD, Mode.MISSION))):
            first = self.mission.next_leg(a.first - 1 if isinstance(a, StartMission) else None)
            if first is None or first.kind != "takeoff" or not self.armed:
                return "Refused: on the floor (arm and take off first)"
        return None

    def _act(self, a, cmd_id: int, src) -> None:
        t = self.t
        if isinstance(a, Arm):
            self._command_vehicle(ARMED, None, cmd_id, src)
        elif isinstance(a, Disarm):
            self._command_vehicle(DISARMED, None, cmd_id, src, force=a.forced)
        elif isinstance(a, Takeoff):
            self._takeoff(a.z_w, a.yaw_w, cmd_id, src)
        elif isinstance(a, Land):
            self._land(a.yaw_w, cmd_id, src)
        elif isinstance(a, SetMode):
            m = a.mode
            if m is Mode.LAND:
                self._land(None, cmd_id, src)
            elif m is Mode.OFFBOARD:
                self._leave_mission()
                self.mode = Mode.OFFBOARD
                self.offboard_goal = None
                sp = self.stream.target(t)
                if sp is not None:
                    self._follow(sp)
            elif m is Mode.MISSION:
                self._start_mission(self.mission.current)
            elif m in (Mode.LOITER, Mode.POSCTL):
                self._leave_mission()
                self.mode = m
                if not self.landed and self.traj is not None:
                    self.traj.hold(t, self.max_accel)
        elif isinstance(a, StartMission):
            self._start_mission(a.first)
        elif isinstance(a, SendMessage):
            self._send_now(a.msg_id)
        elif isinstance(a, SetInterval):
            if a.msg_id in self.intervals or a.msg_id in DEFAULT_INTERVAL_US:
                us = a.interval_us
                self.intervals[a.msg_id] = (DEFAULT_INTERVAL_US.get(a.msg_id, 1_000_000) if us == 0
                                            else -1 if us < 0 else int(us))
                self.next_due[a.msg_id] = self.t_us

    # --------------------------------------------------------- the motions --
    def _takeoff(self, z_w: float, yaw_w, cmd_id=None, src=(0, 0), then=None) -> None:
        def planned():
            r = self.traj.sample(self.t)
            start_at = (self.t_armed_s or self.t) + self.spoolup_s + SPOOLUP_MARGIN_S
            why = self.traj.plan_to((float(r.p_w[0]), float(r.p_w[1]), z_w), yaw_w, self.t, self.max_speed,
                                    self.max_accel, start_at=start_at, name="take-off")
            if why is not None:
                self._say(why, mc.MAV_SEVERITY_WARNING)
            self.mode = Mode.TAKEOFF if then is None else Mode.MISSION
            self.takeoff_end_s = self.traj.end_time() if why is None else self.t
            self.after_takeoff = then
            self.takeoff_fly_sent = False
            self.log_note(f"take-off to {z_w:.2f} m")
        self._command_vehicle(TAKEOFF, planned, cmd_id, src)

    def _land(self, yaw_w, cmd_id=None, src=(0, 0)) -> None:
        if self.landed:
            if cmd_id is not None:
                self._send(mc.command_ack(cmd_id, mc.MAV_RESULT_ACCEPTED, *src))
            return

        def planned():
            self._leave_mission(keep_leg=True)
            r = self.traj.sample(self.t)
            why = self.traj.plan_to((float(r.p_w[0]), float(r.p_w[1]), self.rest_z - LAND_BELOW_FLOOR_M), yaw_w,
                                    self.t, self.land_speed, self.max_accel, name="land")
            if why is not None:
                self._say(why, mc.MAV_SEVERITY_WARNING)
            if self.mode is not Mode.MISSION:
                self.mode = Mode.LAND
            self.log_note("landing")
        self._command_vehicle(LAND, planned, cmd_id, src)

    def _leave_mission(self, keep_leg: bool = False) -> None:
        if not keep_leg:
            self.leg = None
        self.after_takeoff = None

    def _follow(self, sp) -> None:
        """Fly a setpoint (OFFBOARD): a new target is planned from the current reference."""
        if sp.kind == VELOCITY:
            self._follow_velocity(sp)
            return
        goal = sp.p_w
        key = (goal, sp.yaw_w)
        if key == self.offboard_goal:
            return
        self.offboard_goal = key
        why = self.traj.plan_to(goal, sp.yaw_w, self.t, self.max_speed, self.max_accel, name="setpoint",
                                fence=self.fence)
        if why is not None:
            self.counts["fence_refused"] += 1
            self._say(why, mc.MAV_SEVERITY_WARNING)

    def _follow_velocity(self, sp) -> None:
        """A velocity setpoint (already within the speed limit): reach it from the current
        reference, then keep it until the next setpoint, the stream's loss or the fence."""
        key = (VELOCITY, sp.v_w, sp.yaw_w, None if sp.yaw_w is not None else sp.yaw_rate_w)
        if key == self.offboard_goal:
            return
        why = self.traj.plan_velocity(sp.v_w, sp.yaw_w, sp.yaw_rate_w, self.t, self.max_accel,
                                      name="velocity setpoint", fence=self.fence, max_speed=self.max_speed)
        if why is None or why.startswith("fence"):
            self.offboard_goal = key             # flown (or stopped at the fence): not planned again
        if why is not None:
            if why.startswith("fence"):
                self.counts["fence_stops"] += 1
            if why != self.last_refusal:         # a refused one is retried with the next: said once
                self.last_refusal = why
                self._say(why, mc.MAV_SEVERITY_WARNING)

    def _clip_speed(self, sp):
        """PX4 clips a velocity setpoint to its limits (MPC_XY_VEL_MAX..): so does this ground, to
        ``gcs.max_speed_m_s`` in norm (the direction kept), once said per stream of clipped ones;
        a yaw rate is clipped to the planner's yaw-rate limit likewise."""
        v = sp.v_w
        n = math.sqrt(sum(c * c for c in v))
        rate = sp.yaw_rate_w
        notes = {}
        if n > self.max_speed:
            v = tuple(c * self.max_speed / n for c in v)
            notes["speed"] = f"speed {n:.2f} m/s clipped to {self.max_speed:g} m/s"
        if sp.yaw_w is None and rate is not None and abs(rate) > MAX_YAW_RATE:
            rate = math.copysign(MAX_YAW_RATE, rate)
            notes["yaw rate"] = f"yaw rate {abs(sp.yaw_rate_w):.2f} rad/s clipped to {MAX_YAW_RATE:g} rad/s"
        what = "+".join(notes)
        if what != self.last_clip:                   # once per run of clipped setpoints, not 20 a second
            self.last_clip = what
            if notes:
                self._say("setpoint: " + ", ".join(notes.values()), mc.MAV_SEVERITY_INFO)
        if not notes:
            return sp
        self.counts["setpoints_clipped"] += 1
        return Setpoint(sp.kind, sp.p_w, v, sp.a_w, sp.yaw_w, rate, sp.t_s)

    def _on_setpoint(self, m, src) -> None:
        if not addressed_to(m.target_system, m.target_component, self.sysid) or \
                self.peers.allowed(*src, self.t) is not None:
            self.counts["not_a_gcs"] += 1
            return
        self.counts["setpoints"] += 1
        r = self.traj.sample(self.t) if self.traj is not None else None
        p_ref = r.p_w.tolist() if r is not None else (0.0, 0.0, 0.0)
        sp = parse_local_ned(m.coordinate_frame, m.type_mask, m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy, m.afz,
                             m.yaw, m.yaw_rate, self.t, p_ref, r.psi if r is not None else 0.0)
        if not isinstance(sp, Refusal):
            f = fence_check(sp, self.fence)
            if f is not None:
                self.counts["fence_refused"] += 1
                sp = f
            elif sp.kind == ACCELERATION:
                sp = Refusal("setpoint: acceleration setpoints are not flown (position or velocity): "
                             "an acceleration held has no speed or position bound")
            elif sp.kind == VELOCITY:
                sp = self._clip_speed(sp)
        if isinstance(sp, Refusal):
            self.stream.on_setpoint(sp)
            self.counts["setpoints_refused"] += 1
            if sp.reason != self.last_refusal:       # once per reason, not 20 a second
                self.last_refusal = sp.reason
                self._say(sp.reason, mc.MAV_SEVERITY_WARNING)
            return
        self.stream.on_setpoint(sp)
        if self.mode is Mode.OFFBOARD and self.traj is not None and not self.landed:
            self._follow(sp)

    # ------------------------------------------------------------ mission --
    def _on_mission(self, m, typ: str, src) -> None:
        if hasattr(m, "target_system") and not addressed_to(m.target_system, m.target_component, self.sysid):
            return
        ms = self.mission
        mt = getattr(m, "mission_type", mc.MAV_MISSION_TYPE_MISSION)
        if typ in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT") \
                and self.peers.allowed(*src, self.t) is not None:
            self.counts["not_a_gcs"] += 1
            return
        if typ == "MISSION_COUNT":
            self.counts["mission_uploads"] += 1
            out = ms.on_count(m.count, mt, *src, self.t)
        elif typ in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            is_int = typ == "MISSION_ITEM_INT"
            out = ms.on_item(item_from_fields(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1,
                                              m.param2, m.param3, m.param4, m.x, m.y, m.z, is_int=is_int),
                             mt, *src, self.t)
        elif typ == "MISSION_REQUEST_LIST":
            out = ms.on_request_list(mt, *src)
        elif typ in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            out = ms.on_request(m.seq, mt, *src)
        elif typ == "MISSION_ACK":
            out = ms.on_ack(m.type, *src)
        elif typ == "MISSION_CLEAR_ALL":
            out = ms.on_clear_all(mt, *src)
        elif typ == "MISSION_SET_CURRENT":
            out = ms.on_set_current(m.seq)
        else:
            return
        self._send_all(out)
        if ms.changed:
            ms.changed = False
            self.log_note(f"mission: {len(ms.mission.items)} items, {len(ms.mission.legs)} legs")
            if self.mode is Mode.MISSION:
                self.leg = None
                self.mode = Mode.LOITER
                if not self.landed:
                    self.traj.hold(self.t, self.max_accel)

    def _start_mission(self, first: int) -> None:
        self.mission.start(first)
        leg = self.mission.next_leg()
        self.mode = Mode.MISSION
        self._fly_leg(leg)

    def _fly_leg(self, leg) -> None:
        self.leg = leg
        self.leg_arrived_s = None
        if leg is None:
            self.mode = Mode.LOITER
            if not self.landed:
                self.traj.hold(self.t, self.max_accel)
            return
        self.mission.current = leg.seq
        self._send(self.mission.current_msg(active=True))
        r = self.traj.sample(self.t)
        if leg.kind == "takeoff":
            if self.landed:
                self._takeoff(leg.p_w[2], leg.yaw_w, then=leg)
                self.leg_phase = "fly"
                return
            goal = (float(r.p_w[0]), float(r.p_w[1]), leg.p_w[2])
        elif leg.kind == "land":
            if math.isnan(leg.p_w[0]):
                self.leg_phase = "land"
                self._land(leg.yaw_w)
                return
            goal = (leg.p_w[0], leg.p_w[1], float(r.p_w[2]))
        else:
            goal = leg.p_w
        self.leg_goal = goal
        self.leg_phase = "fly"
        why = self.traj.plan_to(goal, leg.yaw_w, self.t, leg.speed_m_s, self.max_accel,
                                name=f"mission item {leg.seq}", fence=self.fence)
        if why is not None:
            self._say(why, mc.MAV_SEVERITY_WARNING)
            self._fly_leg(None)

    def _mission_tick(self) -> None:
        leg = self.leg
        if leg is None or self.leg_phase != "fly" or self.fl_mode == TAKEOFF:
            return
        if self.t < self.traj.end_time():
            return
        goal = getattr(self, "leg_goal", None) or self.traj.goal[:3]
        if math.dist(self.pose.p_w.tolist(), goal) > leg.acceptance_radius_m:
            return
        if self.leg_arrived_s is None:
            self.leg_arrived_s = self.t
        if self.t - self.leg_arrived_s < leg.hold_s:
            return
        if leg.kind == "land":                     # at the land position: now down
            self.leg_phase = "land"
            self._land(leg.yaw_w)
            return
        nxt = self.mission.next_leg(after_seq=leg.seq)
        self._send_all(self.mission.reached(leg.seq, done=nxt is None))
        self.log_note(f"mission item {leg.seq} reached")
        self.leg_goal = None
        self._fly_leg(nxt)

    # ---------------------------------------------------------- each pose --
    def before_pose(self, pose) -> None:
        """A pose has come (its time is the clock now): what is due before it is answered."""
        self.t_us = int(pose.t_usec)
        self.t = self.t_us * 1e-6
        self.pose = pose
        self.have_pose = True
        t = self.t
        self._send_all(self.mission.tick(t))
        if self.traj is None:
            return
        if self.fl_mode == TAKEOFF and not self.takeoff_fly_sent and self.takeoff_end_s is not None \
                and t >= self.takeoff_end_s:
            # the take-off plan has ended (a client may have moved on already: offboard, a mission)
            self.takeoff_fly_sent = True
            then = self.after_takeoff

            def flying():
                if then is None:
                    if self.mode is Mode.TAKEOFF:
                        self.mode = Mode.LOITER
                else:
                    self.leg_goal = tuple(self.traj.goal[:3])
                    self.leg_phase = "fly"
            self._command_vehicle(FLY, flying)
        if self.mode is Mode.OFFBOARD:
            why = self.stream.check_loss(t)
            if why is not None:
                self.mode = Mode.LOITER
                self.traj.hold(t, self.max_accel)
                self._say(why, mc.MAV_SEVERITY_WARNING)
        elif self.mode is Mode.MISSION:
            self._mission_tick()

    def after_pose(self, pose) -> None:
        """Telemetry due at this pose's time (the radio's delay included: the pose came over it)."""
        t_us = self.t_us
        for mid, iv in self.intervals.items():
            if iv < 0 or t_us < self.next_due.get(mid, 0):
                continue
            self.next_due[mid] = t_us + iv
            self._send_now(mid)
        if self.param_queue:
            batch, self.param_queue = self.param_queue[:PARAMS_PER_POSE], self.param_queue[PARAMS_PER_POSE:]
            self._send_all(batch)

    def _send_now(self, mid: int) -> None:
        m = self.mod
        pose = self.pose
        ms = self.t_us // 1000
        if mid == mc.MAVLINK_MSG_ID_HEARTBEAT:
            self._send(px4_modes.heartbeat(self.mode, self.armed, self.fl_mode == FAILSAFE).msg())
        elif mid == mc.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send(px4_modes.autopilot_version(self.sysid))
        elif mid == mc.MAVLINK_MSG_ID_SYS_STATUS:
            self._send(m.MAVLink_sys_status_message(_SENSORS, _SENSORS, _SENSORS, 0, 16000, -1, 100, 0, 0, 0, 0, 0, 0))
        elif mid == mc.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = (m.MAV_LANDED_STATE_ON_GROUND if self.landed else m.MAV_LANDED_STATE_TAKEOFF
                      if self.fl_mode == TAKEOFF else m.MAV_LANDED_STATE_LANDING if self.fl_mode == LAND
                      else m.MAV_LANDED_STATE_IN_AIR)
            self._send(m.MAVLink_extended_sys_state_message(m.MAV_VTOL_STATE_UNDEFINED, landed))
        elif mid == mc.MAVLINK_MSG_ID_MISSION_CURRENT:
            self._send(self.mission.current_msg(active=self.mode is Mode.MISSION))
        elif pose is None:
            return
        elif mid == mc.MAVLINK_MSG_ID_HOME_POSITION:
            home = self.home_w or tuple(float(c) for c in pose.p_w)
            self._send(home_position(home, self.origin, 0.0))
        elif mid == mc.MAVLINK_MSG_ID_ATTITUDE:
            q_ned = frames.q_enu_flu_to_ned_frd(tuple(float(c) for c in pose.q_wb))
            roll, pitch, yaw = frames.euler_zyx_from_q(q_ned)
            w = frames.flu_to_frd(tuple(float(c) for c in pose.omega_b)) if pose.omega_b is not None else (0, 0, 0)
            self._send(m.MAVLink_attitude_message(ms, roll, pitch, yaw, w[0], w[1], w[2]))
        elif mid == mc.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            p = frames.enu_to_ned(pose.p_w.tolist())
            v = frames.enu_to_ned(pose.v_w.tolist())
            self._send(m.MAVLink_local_position_ned_message(ms, p[0], p[1], p[2], v[0], v[1], v[2]))
        elif mid == mc.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            q = pose.q_wb
            yaw = math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
            home_alt = None
            self._send(global_position_int(pose.p_w.tolist(), pose.v_w.tolist(), yaw, self.origin, ms, home_alt))

    def stats(self) -> dict:
        return {"counts": dict(self.counts), "where": self.where, "mode": self.mode.px4_name,
                "vehicle_mode": self.fl_mode, "stream": {"accepted": self.stream.accepted,
                                                         "refused": self.stream.refused},
                "mission": {"items": len(self.mission.mission.items), "refused": self.mission.refused},
                "params": {"unknown": self.params.unknown, "refused": self.params.refused},
                "rejected_open": self.rx_open.rejects.as_dict(),
                "rejected_signed": None if self.rx_signed is None else self.rx_signed.rejects.as_dict(),
                "flood_refused": self.rate.refused, "planned": getattr(self.traj, "plans", 0)}


def parse_gcs(spec: str):
    """``--gcs udpout:HOST:PORT | udpin:HOST:PORT`` (udpin binds 127.0.0.1 unless a host is named)."""
    from configs.schema import ConfigError
    from mavlink_dialect.transport import EndpointError, parse_endpoint
    try:
        ep = parse_endpoint(spec, "--gcs")
    except EndpointError as e:
        raise ConfigError(str(e)) from None
    if ep.kind not in ("udpin", "udpout"):
        raise ConfigError(f"--gcs expects udpout:HOST:PORT or udpin:HOST:PORT, got '{spec}'")
    return ep


__all__ = ["GcsError", "GcsFace", "parse_gcs", "np", "sys"]
