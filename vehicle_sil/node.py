"""The vehicle process: owns the simulation clock, the emulated link, the
onboard law at 500 Hz, the plant, and the vehicle's telemetry log.

Schedule of one tick at time ``t`` (integer microseconds, multiples of the
law period):

1. lockstep: wait until every answer due by ``t`` is in (or the watchdog fires);
2. deliver uplink packets whose link arrival time is ``<= t`` to the law;
3. at pose ticks, sample the pose and hand ``FL_VEHICLE_STATE`` and
   ``ODOMETRY`` to the downlink; send downlink packets that are due;
4. the onboard stack (:mod:`vehicle_sil.onboard`: modes, command validity,
   failsafe, law) computes the command from the sensed state;
5. the plant integrates one period; ``SIM_TRUTH`` of time ``t`` is logged.

This module holds no control law: it is the transport, the clock, the
schedule and the logs around the pure onboard stack, the plant, the link
model and the sensors.

In lockstep a pose sampled at ``t`` reaches the ground at ``t + L_down``; its
answer arrives at ``t + L_down + L_up`` at the earliest, and the vehicle does
not run that tick without it (as PX4's lockstep SITL waits for its controller).
Ground messages without a pose time (heartbeats) travel with the answer that
follows them, so their timing is deterministic too.

Lockstep tells a dead ground from a slow one: it waits as long as the ground's
process is alive (``peer_alive``, the front end's check that its socket is
still open), up to a generous wall-clock backstop; only where liveness cannot
be seen (another host) does the wall-clock ``watchdog_s`` decide.
"""
from __future__ import annotations

import gc
import math
import socket
import sys
import time
from dataclasses import dataclass, field

import numpy as np

import mavlink_dialect as md
from mavlink_dialect import frames
from mavlink_dialect.fastpath import Packer
from configs.schema import Config, fixed_duration, shared_hash
from mavlink_dialect.linebudget import Stream, frame_bytes, refusal
from mavlink_dialect.tlog import TlogWriter
from mavlink_dialect.transport import Peer, Transport
from mavlink_dialect.wire import Receiver, join_frames, load_key, strip_signature, validate
from vehicle_sil.attitude import ATTITUDE_LAWS
from vehicle_sil import kernels
from vehicle_sil.dynamics import make_plant, quat_from_yaw
from vehicle_sil.law import law_params
from vehicle_sil import seeds
from vehicle_sil.link import DelayLine
from vehicle_sil.link_config import links_from_config
from vehicle_sil.onboard import (ACCEPTED, FAILSAFE, MODE_NAMES, ON_FLOOR, STALE, SYSTEM_STATE, TOO_OLD, FailsafeGains,
                                  Onboard, is_armed, life_params)
from vehicle_sil.mocap import MocapSchedule, mocap_odometry_fields
from vehicle_sil.sensors import DifferencedVelocity, NoiseBlock, perturb_quaternion, perturb_rotation
from vehicle_sil.tick import FusedTick
from vehicle_sil.wind import NoWind, make_disturbance

_ZERO3 = (0.0, 0.0, 0.0)     # the external force of a calm run (wind.NoWind), N
_SQRT_HALF = math.sqrt(0.5)  # the nonzero parts of q_ned_enu, as mavlink_dialect.frames takes them
LIVENESS_PERIOD_S = 0.25     # s of wall time between checks that a silent ground's process is alive


class VehicleError(RuntimeError):
    """A problem that ends the vehicle process with one clear line."""


@dataclass
class Counters:
    rx_packets: int = 0
    gcs_ignored: int = 0       # what a ground station sent on --gcs (never acted on)
    hello_repeats: int = 0     # the ground's hellos that crossed our answer
    reconnects: int = 0        # a restarted ground took over after the old one fell silent
    rx_stale: int = 0          # commands older than, or as old as, the newest accepted
    rx_too_old: int = 0        # commands computed from a pose older than command_hold_s
    snap_accepted: int = 0
    poses_sent: int = 0
    late_ticks: int = 0
    watchdog_trips: int = 0
    mode_changes: int = 0
    commands_unsupported: int = 0   # COMMAND_LONG / COMMAND_INT on the link, answered MAV_RESULT_UNSUPPORTED
    commands: int = 0               # FL_COMMAND delivered (life cycle: arm, disarm, take-off, land, fly)
    commands_refused: int = 0       # of those, refused (answered DENIED / TEMPORARILY_REJECTED)
    # saturation, per law period: *_entries counts the periods in which it began, *_ticks all periods in it
    thrust_limit_entries: int = 0   # the thrust command at a limit of the law (0 or control.u_max)
    thrust_limit_ticks: int = 0
    mixer_sat_entries: int = 0      # the plant's mixer gave something up (a rotor clipped, yaw scaled)
    mixer_sat_ticks: int = 0
    by_type: dict = field(default_factory=dict)


class VehicleNode:
    def __init__(self, cfg: Config, link: Transport, tlog_path: str, clock: str = "lockstep",
                 speed: float | None = None, gcs: tuple[str, int] | None = None,
                 progress: bool = False, peer_alive=None, supervised: bool = False,
                 mocap: tuple[str, int] | None = None, interrupted=None):
        self.cfg = cfg
        # () -> bool: a Ctrl-C came, whatever the code it hit made of it (tools.cli.interrupt_raised)
        self.interrupted = interrupted
        # the link to the ground (mavlink_dialect/transport.py: UDP, a serial line, or nothing in a replay)
        self.link = link
        self.clock = clock
        self.speed = speed
        self.progress = progress
        # peer_alive(addr) -> True | False | None (cannot tell): the front end's liveness check
        # (tools.procnet.udp_peer_alive), so lockstep tells a dead ground from a slow one
        self.peer_alive = peer_alive
        self._alive, self._alive_at = None, -math.inf   # its last answer, and when (wall clock)
        self.supervised = supervised
        self.mod = md.dialect()
        self.mav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
        self.mav_truth = md.new_mavlink(md.VEHICLE_SYSID, md.TRUTH_COMPID)
        # the hot messages (the poses, SIM_TRUTH) packed by the fast path: pymavlink's bytes, its codecs' state
        self.packer = Packer(self.mav)
        self.truth_packer = Packer(self.mav_truth)
        # the simulator's own ground-station stream (--gcs: the plant's truth) is a system of its own:
        # the vehicle's system id belongs to the ground's ground-station face (offboard run --gcs),
        # and two processes must never claim one system on one ground-station link
        self.mav_gcs = md.new_mavlink(md.SIM_GCS_SYSID, md.VEHICLE_COMPID)
        key = load_key(cfg.link.signing_key_file) if cfg.link.signing_key_file else None
        # every link packet comes through this: framed per datagram, counted when refused,
        # and with a signing key only correctly signed, fresh packets pass
        self.rx = Receiver(md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID), md.GROUND_SYSID,
                           key=key, require_signed=key is not None)
        self.hello_ok = False
        self.last_ground_wall = time.monotonic()
        self.replaying = False       # vehicle-sil replay: the uplink comes from a recorded log
        self.tlog = TlogWriter(tlog_path)
        self.gcs = gcs
        self.gcs_sock = None
        if gcs is not None:
            self.gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.gcs_sock.bind(("127.0.0.1" if gcs[0].startswith("127.") else "0.0.0.0", 0))
            self.gcs_sock.setblocking(False)
        self.peer: Peer | None = None      # the ground we shook hands with
        self.peer_addr = None               # its address (UDP), None on a serial line
        self.c = Counters()

        c = cfg.control
        self.tick_us = int(round(1e6 / c.law_rate_hz))
        self.dt = self.tick_us * 1e-6
        self.pose_div = int(round(c.law_rate_hz / c.pose_rate_hz))
        baud = getattr(link, "baud", None)
        if baud:
            why = refusal("vehicle's downlink", downlink_streams(self.mod, cfg), baud, cfg.link.serial_bits_per_byte,
                          DOWNLINK_REMEDIES)
            if why is not None:
                raise VehicleError(why)
        self.n_ticks = int(round(fixed_duration(cfg) * 1e6 / self.tick_us))   # auto: a one-line error
        self.P = law_params(c, self.dt)
        self.plant = make_plant(cfg)
        self.plant_kernel = "python"
        self.kernel_load_s = 0.0
        self.disturbance = make_disturbance(cfg)
        try:
            self.uplink, self.downlink = links_from_config(cfg)
        except ValueError as e:       # a bad link parameter, a trace file that cannot be read
            raise VehicleError(str(e)) from None
        self.up_line = DelayLine()
        self.down_line = DelayLine()
        # lockstep: downlink packets arriving before this vehicle time are handed to the socket
        # when sent (_early_downlink_end); 0: each at its arrival, as the radio delivers it
        self.down_early_end = 0

        sn = cfg.sensors
        self.onboard_noise = NoiseBlock(seeds.rng(cfg.seed, "onboard_sensors"),
                                        [sn.gyro_noise] * 3 + [sn.attitude_noise] * 3)
        self.pose_noise = NoiseBlock(seeds.rng(cfg.seed, "pose_sensors"),
                                     [sn.position_noise] * 3 + [sn.velocity_noise] * 3
                                     + [sn.attitude_noise] * 3)
        # velocity on the pose: truth plus white noise, or differentiated positions (a mocap ground station)
        self.vel_est = (DifferencedVelocity(sn.velocity_cutoff_hz, 1.0 / c.pose_rate_hz, cfg.trajectory.start[:3])
                        if sn.velocity_source == "differentiated" else None)
        pv, vv, av, gv = sn.position_noise ** 2, sn.velocity_noise ** 2, sn.attitude_noise ** 2, sn.gyro_noise ** 2
        self.pose_cov = self._cov21(pv, av)
        self.vel_cov = self._cov21(vv, gv)
        self._init_mocap(mocap)
        self._pose_k = self._pose_dv = self._pose_kc = None     # the compiled pose sample (_use_pose_kernel)

        # the onboard stack (modes, command validity, failsafe, law): pure, vehicle_sil/onboard.py
        psi0 = cfg.trajectory.start[3]
        vp = cfg.vehicle_process
        self.cascaded = cfg.controller != "fl"
        self.cmd_type = "FL_ATTITUDE_TARGET" if self.cascaded else "FL_SNAP_FF"
        self.onboard = Onboard(
            self.P, int(vp.command_hold_s * 1e6),
            FailsafeGains(vp.failsafe_speed_gain, vp.failsafe_accel_max, vp.failsafe_descent_rate),
            psi0, quat_from_yaw(psi0), ATTITUDE_LAWS.get(cfg.controller), c.k_theta, c.k_omega,
            life=life_params(cfg))
        self.f_e = (0.0, 0.0, 0.0)
        self.u_sat = None
        self.fused = None       # steps 4 and 5 in one compiled call where plain (vehicle_sil/tick.py)

        # lockstep bookkeeping
        self.awaiting: list[list] = []   # [pose_time_us, deadline_us, answered]
        self.release: dict[int, int] = {}  # pose time -> when it reached the ground
        # poses worth remembering: those whose answers could still be valid (hold time), twice over
        self.release_keep = 2 * max(1, int(cfg.vehicle_process.command_hold_s * cfg.control.pose_rate_hz) + 1) + 10
        self.held: list = []               # ground messages travelling with the next answer
        self.ground_lost = False
        self.t_us = 0
        self.jitter_us: list[float] = []
        self.wall_start = None
        self.wall_end = None
        self.blocked_s = 0.0            # wall time lockstep spent blocked on the ground's answers
        self.cpu_start = self.cpu_end = None    # this process's CPU time around the loop

    def _init_mocap(self, mocap) -> None:
        """``sensors.pose_path: mocap``: this process also plays the motion-capture
        system (vehicle_sil/mocap.py), sending the pose on its own socket, from
        its own system id, to ``mocap`` (the ground's --pose-source)."""
        sn = self.cfg.sensors
        self.mocap = None
        self.mocap_line = None
        if sn.pose_path != "mocap":
            return
        self.mocap = mocap              # None: a replay (vehicle_sil/replay.py), nothing is sent
        self.mocap_sched = MocapSchedule(self.cfg.control.law_rate_hz, sn.mocap_rate_hz, sn.mocap_latency_s)
        self.pose_div = self.mocap_sched.every          # the pose (and state) rate is the mocap's
        self.mocap_line = DelayLine()
        self.mav_mocap = md.new_mavlink(md.MOCAP_SYSID, md.MOCAP_COMPID)
        self.mocap_packer = Packer(self.mav_mocap)
        self.mocap_sock = None
        if mocap is not None:
            self.mocap_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.mocap_sock.bind(("127.0.0.1" if mocap[0].startswith("127.") else "0.0.0.0", 0))
            self.mocap_sock.setblocking(False)
        self.mocap_rates = sn.mocap_sends_rates
        if self.vel_est is not None:                    # the ground differences the positions itself
            self.vel_est = None
            self.mocap_sends_v = False
        else:
            self.mocap_sends_v = True

    def _noisy_pose(self) -> tuple[tuple, tuple, tuple]:
        """The pose as the sensors see it, one draw of the pose noise: position
        and velocity (world ENU) with their noise, the attitude perturbed."""
        pl = self.plant
        n = self.pose_noise.next()
        p = pl.p_w
        v = pl.v_w
        return ((p[0] + n[0], p[1] + n[1], p[2] + n[2]), (v[0] + n[3], v[1] + n[4], v[2] + n[5]),
                perturb_quaternion(pl.q_wb, n[6], n[7], n[8]))

    def _pose_fields(self) -> tuple[tuple, tuple, tuple, tuple]:
        """What ``ODOMETRY`` carries of one draw of the pose noise (the radio
        pose path): position and velocity (differenced where the ground station
        differences positions), NED; attitude, FRD to NED; the true body rates,
        FRD. Compiled (vehicle_sil/pose_numba.py, the same bits) once
        :meth:`_use_pose_kernel` swapped it in."""
        k = self._pose_k
        if k is not None:
            noise, i = self.pose_noise.next_index()
            return k(self.plant.state_tuple(), noise, i, self._pose_dv, self._pose_kc)
        p_meas, v_meas, q = self._noisy_pose()
        p_ned = frames.enu_to_ned(p_meas)
        v_ned = frames.enu_to_ned(self.vel_est.update(p_meas) if self.vel_est is not None else v_meas)
        return p_ned, v_ned, frames.q_enu_flu_to_ned_frd(q), frames.flu_to_frd(self.plant.omega_b)

    def _use_pose_kernel(self, kernels) -> None:
        """:meth:`_pose_fields` compiled (``kernels.pose_ned``), on the radio
        pose path; from then on the differenced velocity's state lives in
        ``_pose_dv`` (``p``, then ``v``), taken over from ``vel_est`` now."""
        if kernels is None or self.mocap_line is not None:
            return
        ve = self.vel_est
        if ve is None:
            self._pose_dv = np.zeros(6)
            self._pose_kc = np.array((0.0, 0.0, 0.0, _SQRT_HALF))
        else:
            self._pose_dv = np.array((*ve.p, *ve.v), dtype=np.float64)
            self._pose_kc = np.array((1.0, 1.0 / ve.T, ve.a, _SQRT_HALF))
        self._pose_k = kernels.pose_ned

    def _sample_mocap(self, t_us: int) -> None:
        """One motion-capture sample: the noisy pose to the ground on the wired
        mocap link, the thrust state on the radio downlink (the learner's u)."""
        m = self.mod
        p_meas, v_meas, q = self._noisy_pose()
        p_ned, q_ned, v_ned, w_frd = mocap_odometry_fields(
            p_meas, v_meas if self.mocap_sends_v else None, q, self.plant.omega_b if self.mocap_rates else None)
        th = self.onboard.thrust
        self._send_down_packed(self.packer.fl_vehicle_state(t_us, th.u, th.u_dot, th.u_des, self.onboard.mode))
        sched = self.mocap_sched
        buf = self.mocap_packer.odometry(
            sched.stamp_us(t_us), m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_LOCAL_NED, p_ned[0], p_ned[1], p_ned[2],
            q_ned, v_ned[0], v_ned[1], v_ned[2], w_frd[0], w_frd[1], w_frd[2],
            self.pose_cov, self.vel_cov, 0, m.MAV_ESTIMATOR_TYPE_MOCAP, 100)
        self._log(t_us, buf)
        t_r = sched.arrival_us(t_us)
        self.mocap_line.push(t_r, buf)
        self.c.poses_sent += 1
        if self.clock == "lockstep" and not self.ground_lost and not self.replaying:
            self._await_answer(t_us, t_r)       # due at t + L_mocap + L_up (MocapSchedule.answer_due_us)

    def _mocap_tick(self, t_us: int) -> None:
        """Send the motion-capture samples due now; in lockstep, before a downlink
        packet goes, wait for the answers to the samples that reached the ground."""
        if self.mocap_line.due(t_us):
            for buf in self.mocap_line.pop_due(t_us):
                if self.mocap_sock is not None:
                    try:
                        self.mocap_sock.sendto(buf, self.mocap)
                    except OSError:
                        pass
        if self.clock == "lockstep" and self.down_line.due(t_us):
            # the ground must see the poses and the states in the order they reach it, though
            # they come on two sockets: before a downlink packet arriving now is sent, every
            # pose that reached the ground by now is answered (received, hence processed)
            self._wait_answers(t_us + self.uplink.min_latency_us)

    # ------------------------------------------------------------ helpers --
    @staticmethod
    def _cov21(a: float, b: float) -> list[float]:
        """Upper triangle (row-major, 21) of diag(a, a, a, b, b, b)."""
        out = [0.0] * 21
        for k, i in enumerate((0, 6, 11, 15, 18, 20)):
            out[i] = a if k < 3 else b
        return out

    def _log(self, t_us: int, buf: bytes) -> None:
        self.tlog.write(t_us - (t_us & 3), buf)

    def _statustext(self, text: str, severity: int = 6) -> None:
        msg = self.mod.MAVLink_statustext_message(severity, text.encode()[:50])
        self._send_down(msg)
        self._send_gcs(msg)
        print(f"vehicle-sil: t={self.t_us / 1e6:.3f} s: {text}", file=sys.stderr)

    def _send_down(self, msg) -> None:
        """Hand a message to the downlink at the current vehicle time."""
        self._send_down_packed(md.pack(msg, self.mav))

    def _send_down_packed(self, buf: bytes) -> list[tuple[int, bytes]]:
        """Hand a packet (packed with ``self.mav``) to the downlink at the current
        vehicle time: logged, then each copy the link makes (arrival time, bytes
        as received) put on the line, keyed by when it goes to the socket
        (:meth:`_early_downlink_end`). Returns the copies."""
        t = self.t_us
        self._log(t, buf)
        early = self.down_early_end
        copies = self.downlink.transmit_packet(t, buf)
        for t_arr, b in copies:
            self.down_line.push(t if t_arr < early else t_arr, b)
        return copies

    def _send_gcs(self, msg) -> None:
        if self.gcs_sock is not None:
            try:
                self.gcs_sock.sendto(md.pack(msg, self.mav_gcs), self.gcs)
            except OSError:
                pass

    def _heartbeat(self):
        m = self.mod
        mode = self.onboard.mode
        # HOLD reads STANDBY (waiting for the ground's first command), as before the life cycle
        status = m.MAV_STATE_STANDBY if mode == m.FL_MODE_HOLD else getattr(m, "MAV_STATE_" + SYSTEM_STATE[mode])
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_GUIDED_ENABLED
        if is_armed(mode):
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        return m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_GENERIC, base,
                                           mode, status, 3)

    def _announce_mode(self) -> None:
        """Say on the link that the onboard mode changed, and why."""
        ob = self.onboard
        self.c.mode_changes += 1
        self._statustext(f"mode {MODE_NAMES[ob.mode]}: {ob.why}", 4 if ob.mode == FAILSAFE else 6)

    # ------------------------------------------------------------ receive --
    def _drain(self, t_now_us: int) -> None:
        """Read everything waiting on the link (non-blocking): datagrams, or frames cut from a stream."""
        for data, addr in self.link.receive():
            self._on_datagram(data, addr, t_now_us)

    def _on_datagram(self, data: bytes, addr, t_now_us: int) -> None:
        self.c.rx_packets += 1
        if self.peer is not None and addr != self.peer_addr:
            if self.hello_ok and self._ground_silent():
                self._maybe_reconnect(data, addr)
                return
            self.rx.rejects.foreign += 1      # only the ground we shook hands with
            return
        if self.hello_ok:
            self.last_ground_wall = time.monotonic()
        for msg in self.rx.decode_datagram(data):
            self._on_message(msg, addr, t_now_us)

    def _ground_silent(self) -> bool:
        """The ground we shook hands with is lost: the lockstep watchdog fired,
        its process is seen gone, or nothing came from it for the watchdog time
        (the backstop if it is seen alive; wall clock, I/O edge)."""
        if self.ground_lost:
            return True
        alive = self._ground_alive()
        if alive is False:
            return True
        vp = self.cfg.vehicle_process
        quiet = time.monotonic() - self.last_ground_wall
        return quiet > (vp.peer_alive_backstop_s if alive else vp.watchdog_s)

    def _maybe_reconnect(self, data: bytes, addr) -> None:
        """A restarted ground (a new address) may take over once the old one is
        silent, by a hello with the same dialect and shared configuration (and,
        with signing on, signed with the key). Anything else is refused as usual."""
        for msg in self.rx.decode_datagram(data):
            if not self._take_over(msg, addr):
                self.rx.rejects.foreign += 1

    def _take_over(self, msg, addr) -> bool:
        """A hello that may take over from a silent ground: whether it did."""
        if (msg.get_type() == "FL_HELLO" and msg.dialect_hash == md.DIALECT_HASH
                and msg.config_hash == self.shared):
            self._set_peer(addr, msg)
            self.last_ground_wall = time.monotonic()
            self.ground_lost = True        # lockstep no longer waits: the new ground's timing is its own
            self.awaiting.clear()
            self.release.clear()
            self.held = []
            self.c.reconnects += 1
            self._send_hello()
            self._statustext("ground re-connected (a new ground process)")
            return True
        return False

    def _on_message(self, msg, addr, t_now_us: int) -> None:
        c = self.c
        rj = self.rx.rejects
        typ = msg.get_type()
        bad = validate(msg)
        if bad is not None:
            setattr(rj, bad, getattr(rj, bad) + 1)
            return
        c.by_type[typ] = c.by_type.get(typ, 0) + 1
        if typ == "FL_HELLO":
            if self.hello_ok:
                if not self.link.has_addresses and self._ground_silent():
                    # a serial line has no addresses: a restarted ground is one that says
                    # hello on the line after the old one fell silent
                    if not self._take_over(msg, addr):
                        rj.foreign += 1
                    return
                c.hello_repeats += 1       # the flight is on: a later hello changes nothing
                return
            self._set_peer(addr, msg)
            self._on_hello(msg)
            return
        if self.peer is None:              # nothing but a hello (and heartbeats) before the handshake
            if typ != "HEARTBEAT":
                rj.unserved += 1
            return
        if typ == "FL_SNAP_FF" or typ == "FL_ATTITUDE_TARGET":
            if typ != self.cmd_type:
                rj.unserved += 1           # a command for the other controller
                return
            self._into_uplink(msg, t_now_us, msg.time_usec)
        elif typ == "FL_DISTURBANCE" or typ == "HEARTBEAT" or typ == "FL_COMMAND":
            self._into_uplink(msg, t_now_us, None)      # travels with the next answer (lockstep)
        elif typ == "TIMESYNC" and msg.tc1 == 0 and self.clock == "realtime":
            self._into_uplink(msg, t_now_us, None)     # answered when the link delivers it
        else:
            rj.unserved += 1               # COMMAND_LONG, REQUEST_DATA_STREAM, FTP...: not served
            if typ == "COMMAND_LONG" or typ == "COMMAND_INT":
                self._ack_unsupported(msg)

    def _ack_unsupported(self, msg) -> None:
        """A command this vehicle does not serve is answered, as an autopilot
        answers: COMMAND_ACK with MAV_RESULT_UNSUPPORTED, to its sender, on the
        downlink (emulated like every other packet)."""
        m = self.mod
        self.c.commands_unsupported += 1
        self._send_down(m.MAVLink_command_ack_message(msg.command, m.MAV_RESULT_UNSUPPORTED, 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent()))

    def _into_uplink(self, msg, t_now_us: int, pose_time: int | None) -> None:
        """Put a ground message on the emulated uplink at its send time."""
        if self.clock == "lockstep" and not self.ground_lost:
            if pose_time is None:
                self.held.append(msg)      # travels with the next answer
                return
            t_send = self.release.get(pose_time)
            if t_send is None:
                # an answer to a pose this vehicle never released (forged, or from
                # another run): it answers nothing, so it does not enter the link,
                # where an in-order radio would hold the real answers behind it
                self.rx.rejects.absurd += 1
                return
            for a in self.awaiting:
                if a[0] == pose_time:
                    a[2] = True
                    break
            batch = self.held + [msg]
            self.held = []
        else:
            t_send = t_now_us
            batch = [msg]
        floor = t_now_us if self.clock == "realtime" else 0
        for m in batch:
            buf = bytes(m.get_msgbuf())
            for t_arr, b in self.uplink.transmit_packet(t_send, buf):
                # a copy the link corrupted reaches the law's receiver as bytes that fail their CRC
                self.up_line.push(max(t_arr, floor), (b, m if b == buf else None))

    def _set_peer(self, addr, hello) -> None:
        self.peer = Peer(self.link, addr, hello.get_srcSystem(), hello.get_srcComponent())
        self.peer_addr = addr

    def _on_hello(self, msg) -> None:
        if msg.dialect_hash != md.DIALECT_HASH or msg.config_hash != self.shared:
            self._send_hello()
            what = "dialect" if msg.dialect_hash != md.DIALECT_HASH else "shared configuration (control section)"
            raise VehicleError(
                f"the ground's {what} differs from ours (dialect {msg.dialect_hash:016x} vs "
                f"{md.DIALECT_HASH:016x}, config {msg.config_hash:016x} vs {self.shared:016x}): "
                f"start both processes with the same scenario and version")
        self.hello_ok = True

    def _send_hello(self) -> None:
        if self.peer is None:
            return
        m = self.mod
        for msg in (self._heartbeat(),
                    m.MAVLink_fl_hello_message(md.DIALECT_HASH, self.shared, 1, m.FL_ROLE_VEHICLE)):
            buf = md.pack(msg, self.mav)
            self._log(self.t_us, buf)
            self.link.send(buf, self.peer_addr)

    # ------------------------------------------------------------ deliver --
    def _deliver(self, t_us: int) -> None:
        for buf, msg in self.up_line.pop_due(t_us):
            if msg is None:                # corrupted on the link: logged as received, refused
                self._log(t_us, buf)
                self.rx.rejects.crc += 1
                continue
            self._log(t_us, strip_signature(buf, msg.crc_extra) if buf[2] & 1 else buf)
            typ = msg.get_type()
            if typ == self.cmd_type:
                ob = self.onboard
                mode = ob.mode
                if self.cascaded:
                    v = ob.offer_attitude(msg.time_usec, t_us, tuple(msg.q_d), tuple(msg.omega_d), msg.u_d)
                else:
                    v = ob.offer_snap(msg.time_usec, t_us, tuple(msg.s_ff), (msg.psi, msg.psi_dot, msg.psi_ddot))
                if v is ACCEPTED:
                    self.c.snap_accepted += 1
                    if ob.mode != mode:
                        self._announce_mode()
                elif v is STALE:
                    self.c.rx_stale += 1
                elif v is TOO_OLD:
                    self.c.rx_too_old += 1
                else:                          # from a pose in our future (onboard.CommandGate)
                    self.rx.rejects.absurd += 1
            elif typ == "FL_DISTURBANCE":
                self.f_e = tuple(msg.f_e)
            elif typ == "FL_COMMAND":
                self._on_command(msg, t_us)
            elif typ == "TIMESYNC":
                # our clock in ns, measured now (not the tick's nominal time), with the ground's ts1
                now_ns = int((time.perf_counter() - self.wall_start) * 1e9)
                self._send_down(self.mod.MAVLink_timesync_message(now_ns, msg.ts1))

    def _on_command(self, msg, t_us: int) -> None:
        """An FL_COMMAND delivered at ``t_us`` (the tick its answer's pose
        answer reached the law): decided by the onboard stack, answered with
        FL_COMMAND_ACK, the reason of a refusal as STATUSTEXT."""
        m = self.mod
        ob = self.onboard
        mode0 = ob.mode
        self.c.commands += 1
        ok, why = ob.request_mode(int(msg.mode), t_us, bool(msg.force))
        if ok:
            result = m.MAV_RESULT_ACCEPTED
        else:
            self.c.commands_refused += 1
            result = (m.MAV_RESULT_TEMPORARILY_REJECTED if why.startswith(("still spooling", "link not healthy"))
                      else m.MAV_RESULT_DENIED)
        self._send_down(m.MAVLink_fl_command_ack_message(t_us, msg.seq, msg.mode, result, ob.mode))
        if not ok:
            self._statustext(f"{MODE_NAMES.get(int(msg.mode), msg.mode)} refused: {why}"[:50], 4)
        if ob.mode != mode0:
            self._announce_mode()

    # ---------------------------------------------------------------- run --
    def handshake(self) -> None:
        """Wait (wall clock) for the ground's FL_HELLO; answer it; the clock starts.
        Supervised (``quadfl fly``, which watches the ground's process and ends
        this one if the ground dies), the wait is bounded by the backstop only."""
        self.shared = shared_hash(self.cfg)
        self.hello_ok = False
        vp = self.cfg.vehicle_process
        limit = vp.peer_alive_backstop_s if self.supervised else vp.hello_timeout_s
        deadline = time.monotonic() + limit
        while not self.hello_ok:
            left = deadline - time.monotonic()
            if left <= 0:
                raise VehicleError(
                    f"no ground process said hello within {limit:g} s on {self.link.describe()}")
            if self.link.wait(min(left, 0.5)):
                self._drain(0)
        self._send_hello()
        # what the ground sent before its hello was answered is not part of the flight
        self.held = []
        self.up_line = DelayLine()

    def _ground_alive(self, fresh: bool = False) -> bool | None:
        """Whether the ground's process is alive (its socket open), None if
        this cannot be seen (another host, or no liveness check given). A look
        costs ~90 us (it reads /proc): unless ``fresh``, the last answer serves
        for LIVENESS_PERIOD_S, so a flood of foreign datagrams, each asking
        whether a takeover is due, cannot make the vehicle spend its time there."""
        if self.peer_alive is None or self.peer is None:
            return None
        now = time.monotonic()
        if fresh or now - self._alive_at >= LIVENESS_PERIOD_S:
            self._alive, self._alive_at = self.peer_alive(self.peer_addr), now
        return self._alive

    def _wait_answers(self, t_us: int, every: bool = False) -> None:
        """Lockstep: block until every answer due by ``t_us`` has arrived
        (``every``: every answer awaited, due or not: the end of the run).

        Time waits: a slow or paused ground changes nothing. The ground is
        declared lost (the watchdog: failsafe, and lockstep stops waiting) when
        its process is seen gone, checked every :data:`LIVENESS_PERIOD_S` of
        waiting; when its liveness cannot be seen, after ``watchdog_s`` of
        waiting; when it is seen alive but silent, after the backstop
        ``peer_alive_backstop_s``."""
        aw = self.awaiting
        vp = self.cfg.vehicle_process
        drained = False
        while aw and (every or aw[0][1] <= t_us):
            if aw[0][2]:
                aw.pop(0)
                continue
            if not drained:
                drained = True            # read what came first: the answer is usually there
                self._drain(t_us)
                continue
            t0 = time.monotonic()
            b0 = time.perf_counter()
            try:
                lost = self._block_on_answer(t_us, t0, vp)
            finally:
                self.blocked_s += time.perf_counter() - b0
            if lost:
                return

    def _block_on_answer(self, t_us: int, t0: float, vp) -> bool:
        """Block until the first awaited answer has come (False), or the ground
        is lost (True; :meth:`_wait_answers`)."""
        aw = self.awaiting
        next_check = t0 + min(LIVENESS_PERIOD_S, vp.watchdog_s)
        while not aw[0][2]:
            now = time.monotonic()
            if now >= next_check:
                waited = now - t0
                alive = self._ground_alive(fresh=True)
                why = None
                if alive is False:
                    why = "ground process gone (watchdog)"
                elif alive is None and waited >= vp.watchdog_s:
                    why = f"ground silent for {vp.watchdog_s:g} s (watchdog)"
                elif waited >= vp.peer_alive_backstop_s:
                    why = f"ground alive but silent for {vp.peer_alive_backstop_s:g} s (watchdog backstop)"
                if why is not None:
                    self._lose_ground(why)
                    return True
                next_check = now + LIVENESS_PERIOD_S
                if waited < vp.watchdog_s:
                    next_check = min(next_check, t0 + vp.watchdog_s)
            if self.link.wait(next_check - now):
                self._drain(t_us)
        return False

    def _lose_ground(self, why: str) -> None:
        """The lockstep watchdog: the ground is lost; failsafe, and stop waiting."""
        self.c.watchdog_trips += 1
        self.ground_lost = True
        self.awaiting.clear()
        self.release.clear()
        mode0 = self.onboard.mode
        self.onboard.ground_lost(why)
        if self.onboard.mode != mode0:
            self._announce_mode()

    def _sample_pose(self, t_us: int) -> None:
        if self.mocap_line is not None:
            self._sample_mocap(t_us)
            return
        m = self.mod
        p_ned, v_ned, q_ned, w_frd = self._pose_fields()
        th = self.onboard.thrust
        # both go into the downlink; the answer is awaited for the ODOMETRY
        self._send_down_packed(self.packer.fl_vehicle_state(t_us, th.u, th.u_dot, th.u_des, self.onboard.mode))
        buf = self.packer.odometry(
            t_us, m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_LOCAL_NED, p_ned[0], p_ned[1], p_ned[2],
            q_ned, v_ned[0], v_ned[1], v_ned[2], w_frd[0], w_frd[1], w_frd[2],
            self.pose_cov, self.vel_cov, 0, m.MAV_ESTIMATOR_TYPE_MOCAP, 100)
        # a corrupted copy is refused by the ground: no answer
        arrivals = [t_arr for t_arr, b in self._send_down_packed(buf) if b == buf]
        self.c.poses_sent += 1
        if arrivals and self.clock == "lockstep" and not self.ground_lost and not self.replaying:
            t_r = min(arrivals)
            self._await_answer(t_us, t_r)

    def _await_answer(self, t_us: int, t_r: int) -> None:
        """Lockstep: the pose taken at ``t_us`` reaches the ground at ``t_r``
        (radio or motion capture); remember when, and await its answer.
        ``release`` is kept (not popped on the answer) so a duplicated pose's
        second answer gets the same, deterministic send time; forgotten once far
        older than any valid command."""
        self.release[t_us] = t_r
        if len(self.release) > 4 * self.release_keep:
            cut = t_us - self.release_keep * self.tick_us * self.pose_div
            self.release = {k: v for k, v in self.release.items() if k >= cut}
        self.awaiting.append([t_us, t_r + self._answer_lag_us(), False])

    def _answer_lag_us(self) -> int:
        """Lockstep: the answer to a pose that reaches the ground at ``t_r`` is
        waited for at ``t_r + L_up``, but no sooner than the next tick: a pose
        leaves in step 3 of its tick, after that tick's wait (step 1), so an
        answer due at ``t_r`` itself (``L_up = 0``) was waited for before its
        pose had been sent, and the flight hung until the backstop. For ``L_up
        >= 0`` below a tick the first tick at or after the deadline was already
        the next one: only ``L_up = 0`` changes (its answer acts a tick later,
        as with both latencies 0)."""
        return max(self.uplink.min_latency_us, self.tick_us)

    def _send_due(self, t_us: int) -> None:
        """What the emulated downlink delivers now: on UDP the frames due at
        one instant in one datagram (a pose's ODOMETRY and FL_VEHICLE_STATE:
        one wake-up of the ground, not two; wire.join_frames); on a byte
        stream, frame by frame."""
        peer = self.peer_addr
        send = self.link.send
        due = self.down_line.pop_due(t_us)
        if self.link.kind == "udp":
            due = join_frames(due)
        for buf in due:
            try:
                send(buf, peer)
            except OSError:
                pass

    def _gcs_out(self, t_us: int) -> None:
        m = self.mod
        pl = self.plant
        q_ned = frames.q_enu_flu_to_ned_frd(pl.q_wb)
        roll, pitch, yaw = frames.euler_zyx_from_q(q_ned)
        w = frames.flu_to_frd(pl.omega_b)
        ms = t_us // 1000
        self._send_gcs(m.MAVLink_attitude_message(ms, roll, pitch, yaw, w[0], w[1], w[2]))
        p = frames.enu_to_ned(pl.p_w)
        v = frames.enu_to_ned(pl.v_w)
        self._send_gcs(m.MAVLink_local_position_ned_message(ms, p[0], p[1], p[2], v[0], v[1], v[2]))

    def run(self) -> int:
        """Fly the scenario; returns a process exit code."""
        try:
            # the compiled plant step, loaded while the ground starts (its hello waits in
            # the socket): about 0.7 s from numba's cache, which would otherwise add to
            # the flight's start (vehicle_sil/kernels.py)
            k0 = time.perf_counter()
            k = kernels.load()
            self.plant_kernel = "numba" if self.plant.use_kernels(k) else "python"
            self.onboard.use_kernels(k)                  # the law, compiled alike (vehicle_sil/law_numba.py)
            if hasattr(self.disturbance, "use_kernels"):   # the wind's force (vehicle_sil/wind_numba.py)
                self.disturbance.use_kernels(k)
            # all of them in one call, in the periods that are the law alone (vehicle_sil/tick_numba.py)
            self.fused = FusedTick.make(k, self.plant, self.onboard, self.disturbance, self.onboard_noise,
                                        self.dt)
            self._use_pose_kernel(k)                     # the pose sample (vehicle_sil/pose_numba.py)
            self.kernel_load_s = time.perf_counter() - k0
            if self.interrupted is not None and self.interrupted():
                # an interrupt inside a C extension's init comes out as ImportError, which the
                # kernel load's fallback takes for "no numba": stopped, not a flight to wait for
                raise KeyboardInterrupt
            if not self.replaying:
                self.handshake()
            # Move everything alive now (the 1.8 MB generated dialect above all) out of
            # the collector's reach: a full collection traversing it stalled the
            # realtime loop by 10-20 ms once a second.
            gc.collect()
            gc.freeze()
            self._loop()
            rj = self.rx.rejects
            if rj.total():
                kinds = ",".join(f"{k}={v}" for k, v in rj.as_dict().items() if v)
                self._statustext(f"rejected {rj.total()}: {kinds}"[:50])
            self._statustext("run complete")
            return 0
        except KeyboardInterrupt:
            print("vehicle-sil: interrupted; logs are complete", file=sys.stderr)
            return 130
        finally:
            self._finish()

    def _early_downlink_end(self) -> int:
        """Lockstep over a fixed-delay downlink: each packet goes to the socket
        when it is sent, not when it arrives; the packets arriving before the
        vehicle time returned go so (0: none; each leaves at its arrival, as
        the radio delivers it).

        Why it is the same flight: the ground has no clock of its own. What it
        computes depends on what it receives and in which order, never on
        when, and a fixed delay keeps the send order, which is the arrival
        order. Its answers still act when the emulated links say (an answer's
        send time is its pose's arrival, :meth:`_await_answer`), and what it
        sends besides travels with its next answer (:meth:`_into_uplink`).
        What changes is the wall time the ground has to answer in: the
        downlink's delay (10 ms, five ticks) more of the vehicle's, so the
        vehicle waits less (``tests/test_downlink_schedule.py``).

        Not with a link that draws, limits its rate, follows a trace or has
        blackouts (the arrival order is the link's), an uplink faster than a
        tick (its answer, read early, could act in the tick its pose arrived,
        which under the radio's timing left after that tick's deliveries:
        :meth:`_answer_lag_us`), a motion-capture link
        (two sockets: its own ordering, :meth:`_mocap_tick`), a replay, a
        paced run (``--speed``, watched live: the radio's timing), or the
        realtime clock. A packet arriving at or after the end never leaves
        (the loop ends before step 3 of its last tick), as before."""
        if (self.clock == "lockstep" and self.speed is None and self.link.kind == "udp"
                and self.downlink.fixed_delay_only and self.uplink.min_latency_us >= self.tick_us
                and self.mocap_line is None and not self.replaying):
            return self.n_ticks * self.tick_us
        return 0

    def _loop(self) -> None:
        cfg = self.cfg
        P = self.P
        plant = self.plant
        tick = self.tick_us
        dt = self.dt
        hb_div = int(round(1e6 / tick))
        gcs_div = max(1, int(round(cfg.control.law_rate_hz / cfg.vehicle_process.gcs_rate_hz)))
        lockstep = self.clock == "lockstep"
        noise = self.onboard_noise
        pack_truth = self.truth_packer.sim_truth_state
        log = self.tlog.write
        disturbance = self.disturbance
        calm = isinstance(disturbance, NoWind)      # its force is zero: not asked 500 times a second
        cascaded = self.cascaded
        onboard = self.onboard
        control = onboard.control
        wall0 = time.perf_counter()
        self.wall_start = wall0
        self.cpu_start = time.process_time()
        wait = self.link.wait
        jitter = self.jitter_us
        speed = self.speed
        n_ticks = self.n_ticks
        c = self.c
        u_max = P.u_max
        mocap_line = self.mocap_line
        if mocap_line is not None and not lockstep:
            # realtime: the motion-capture clock is the host's, read at each sample's scheduled
            # instant (the vehicle's clock is perf_counter from wall0)
            self.mocap_sched.clock_origin_us = time.monotonic_ns() // 1000 - int((time.perf_counter() - wall0) * 1e6)
        thr_on = False          # the thrust command was at a limit last period
        up_due = self.up_line.due
        down_due = self.down_line.due
        pose_div = self.pose_div
        gcs_sock = self.gcs_sock
        u_sat = self.u_sat      # the thrust the actuators achieved last period if they saturated
        sat_on = False          # the mixer saturated last period
        self.down_early_end = self._early_downlink_end()
        fused = self.fused
        plain = onboard.law_plain
        for k in range(n_ticks + 1):
            t_us = k * tick
            self.t_us = t_us
            # ---- 1. time: wait for answers (lockstep) or for the wall clock (realtime)
            if lockstep:
                aw = self.awaiting
                if aw:
                    # an answer is awaited: what the ground sends meanwhile is read when the
                    # first one is due (a read of an empty socket costs as much as the law's
                    # thrust part, and in lockstep nothing read acts before its answer's time)
                    if aw[0][1] <= t_us:
                        self._wait_answers(t_us)
                else:
                    self._drain(t_us)
                if speed is not None:
                    ahead = t_us * 1e-6 / speed - (time.perf_counter() - wall0)
                    if ahead > 0 and wait(ahead):
                        self._drain(t_us)
            else:
                sched = wall0 + t_us * 1e-6
                while True:
                    now = time.perf_counter()
                    if now >= sched:
                        break
                    if wait(sched - now):
                        self._drain(int((time.perf_counter() - wall0) * 1e6))
                late = (now - sched) * 1e6
                jitter.append(late)
                if late > tick:
                    self.c.late_ticks += 1
                self._drain(int((now - wall0) * 1e6))
            if k == n_ticks:
                if lockstep and self.awaiting:
                    # the answers to the last poses sent, due after the end, are still
                    # waited for: what the ground sent is then counted whatever the wall
                    # clock did (the uplink's 'sent' varied by a message or two under
                    # load); a pose due to leave at the end itself never left
                    rel = self.release
                    self.awaiting[:] = [a for a in self.awaiting if rel.get(a[0], t_us) < t_us]
                    self._wait_answers(t_us, every=True)
                break
            # ---- 2. uplink deliveries
            if up_due(t_us):
                self._deliver(t_us)
            # ---- 3. pose and downlink
            if k % pose_div == 0:
                self._sample_pose(t_us)
            if k % hb_div == 0:
                self._send_down(self._heartbeat())
                self._send_gcs(self._heartbeat())
                if self.progress and k:
                    print(f"vehicle-sil: t = {t_us / 1e6:.0f} / {cfg.duration:g} s", file=sys.stderr)
            if mocap_line is not None:
                self._mocap_tick(t_us)
            if down_due(t_us):
                self._send_due(t_us)
            if gcs_sock is not None and k % gcs_div == 0:
                self._gcs_out(t_us)
                self._drain_gcs()
            if fused is not None and plain(t_us):
                # ---- 4 and 5 in one compiled call: the law alone this period (no mode change)
                log(t_us, pack_truth(t_us, plant.state_tuple(), plant.u))
                u_cmd = fused.run()     # the saturated thrust of last period is the plant's, as u_sat is
            else:
                # ---- 4. sense and control
                nb = noise.next()
                R_true = plant.R_wb
                R_est = perturb_rotation(R_true, nb[3], nb[4], nb[5])
                w = plant.omega_b
                omega_b = (w[0] + nb[0], w[1] + nb[1], w[2] + nb[2])
                q_est = perturb_quaternion(plant.q_wb, nb[3], nb[4], nb[5]) if cascaded else None
                mode = onboard.mode
                u_cmd, alpha_b = control(t_us, R_est, omega_b, q_est, plant, u_sat)
                if onboard.mode != mode:
                    self._announce_mode()
                # ---- 5. truth and plant
                x = plant.state_tuple()
                log(t_us, pack_truth(t_us, x, plant.u))
                f_ext = _ZERO3 if calm else disturbance.force_w(t_us * 1e-6, x[0:3], x[3:6], R_true)
                plant.step(dt, u_cmd, alpha_b, f_ext)
            if 0.0 < u_cmd < u_max or onboard.mode in ON_FLOOR:     # stopped or spooling: not the law's limit
                thr_on = False
            else:
                c.thrust_limit_ticks += 1
                if not thr_on:
                    thr_on = True
                    c.thrust_limit_entries += 1
            if plant.saturated:
                u_sat = plant.achieved_u
                c.mixer_sat_ticks += 1
                if not sat_on:
                    sat_on = True
                    c.mixer_sat_entries += 1
            else:
                u_sat = None
                sat_on = False
        self.u_sat = u_sat
        self.wall_end = time.perf_counter()
        self.cpu_end = time.process_time()

    def _drain_gcs(self) -> None:
        """What a ground station sends (MAVProxy: COMMAND_LONG, REQUEST_DATA_STREAM,
        FTP) is read and ignored: this vehicle serves none of it."""
        while True:
            try:
                data, _ = self.gcs_sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError, OSError):
                return
            self.c.gcs_ignored += 1

    def _finish(self) -> None:
        try:
            # the end of the run, said on the link so the ground can stop
            if self.peer is not None:
                m = self.mod
                hb = m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_GENERIC,
                                                 m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.onboard.mode,
                                                 m.MAV_STATE_POWEROFF, 3)
                buf = md.pack(hb, self.mav)
                self._log(self.t_us, buf)
                for _ in range(3):
                    try:
                        self.link.send(buf, self.peer_addr)
                    except OSError:
                        pass
                self.link.drain_output(1.0)     # a serial line's queue: let the goodbye leave
        finally:
            self.tlog.close()

    def stats(self) -> dict:
        wall = (self.wall_end or time.perf_counter()) - (self.wall_start or time.perf_counter())
        sim = self.t_us * 1e-6
        out = {
            "clock": self.clock, "sim_s": sim, "wall_s": wall, "plant_kernel": self.plant_kernel,
            "kernel_load_s": self.kernel_load_s,
            # lockstep: the wall time blocked on the ground's answers; the rest is the vehicle's own
            "blocked_on_ground_s": self.blocked_s,
            "busy_us_per_tick": ((wall - self.blocked_s) / (self.t_us // self.tick_us) * 1e6
                                 if self.t_us >= self.tick_us else None),
            # the CPU this process used per tick over the loop (user + system): its own cost,
            # whoever else shared its core (the wall time above also holds the ground's turns)
            "cpu_us_per_tick": (((self.cpu_end or time.process_time()) - self.cpu_start) /
                                (self.t_us // self.tick_us) * 1e6
                                if self.cpu_start is not None and self.t_us >= self.tick_us else None),
            "speed": sim / wall if wall > 0 else None,
            "ticks": self.t_us // self.tick_us,
            "counters": {**{k: v for k, v in self.c.__dict__.items() if k != "by_type"},
                         **self.onboard.counters(), "by_type": self.c.by_type},
            "rejected": self.rx.rejects.as_dict(),
            "transport": {**self.link.stats(), "describe": self.link.describe(),
                          "peer": None if self.peer is None else self.peer.describe()},
            "uplink": {**self.uplink.stats(), "bytes_per_s": self.uplink.bytes_sent / sim if sim > 0 else None},
            "downlink": {**self.downlink.stats(), "bytes_per_s": self.downlink.bytes_sent / sim if sim > 0 else None},
        }
        if self.jitter_us:
            j = np.asarray(self.jitter_us)
            worst = np.argsort(j)[-5:][::-1]
            out["tick_lateness_us"] = {"median": float(np.median(j)), "p99": float(np.percentile(j, 99)),
                                       "max": float(j.max()),
                                       "worst": [[int(k) * self.tick_us / 1e6, float(j[k])] for k in worst]}
        return out


DOWNLINK_REMEDIES = ("lower control.pose_rate_hz, move the poses off the radio (the mocap pose path: "
                     "--set sensors.pose_path=mocap), or use a faster baud")


def downlink_streams(mod, cfg: Config) -> list:
    """What this vehicle sends its ground, per second (linebudget): each pose
    is an ODOMETRY and an FL_VEHICLE_STATE (``_sample_pose``), plus a 1 Hz
    HEARTBEAT. Unsigned: only the ground signs. STATUSTEXT (mode changes, a
    handful a flight) is left out. On the motion-capture pose path the poses
    go by the bridge's own link, not the radio: the radio carries the thrust
    state alone, at the motion capture's rate (``_init_mocap``)."""
    size = lambda cls: frame_bytes(cls.unpacker.size)      # noqa: E731 - the full payload: an upper bound
    state_and_beat = [Stream("HEARTBEAT", size(mod.MAVLink_heartbeat_message), 1.0)]
    if cfg.sensors.pose_path == "mocap":
        return [Stream("FL_VEHICLE_STATE", size(mod.MAVLink_fl_vehicle_state_message), cfg.sensors.mocap_rate_hz),
                *state_and_beat]
    r = cfg.control.pose_rate_hz
    return [Stream("ODOMETRY", size(mod.MAVLink_odometry_message), r),
            Stream("FL_VEHICLE_STATE", size(mod.MAVLink_fl_vehicle_state_message), r), *state_and_beat]
