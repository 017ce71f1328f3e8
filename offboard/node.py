"""The ground process's I/O shell: socket, handshake, log, and the loop that
hands each pose to :class:`~offboard.controller.GroundController`.

Wall clock only at the edges: the handshake's retries and the vehicle-gone
timeout. Everything sent in flight is stamped with the pose's time.

A slow vehicle is not a gone one: while the vehicle's process is seen alive
(``peer_alive``, the front end's check that its socket is still open) the
ground waits for it, up to a generous wall-clock backstop; a vehicle seen gone
ends the run at once; only where liveness cannot be seen (a vehicle on another
host, real hardware) do ``hello_timeout_s`` and ``vehicle_gone_s`` decide.
"""
from __future__ import annotations

import gc
import socket
import sys
import time

import mavlink_dialect as md
from mavlink_dialect import frames
from mavlink_dialect.fastpath import Packer
from configs.schema import Config, shared_hash
from mavlink_dialect.linebudget import Stream, frame_bytes, refusal
from mavlink_dialect.tlog import TlogWriter
from mavlink_dialect.transport import UDP_RCVBUF_BYTES, Peer, Transport
from mavlink_dialect.wire import Receiver, enable_signing, join_frames, load_key, strip_signature, validate
from offboard.controller import GroundController
from offboard.pose_source import MocapPoseSource, OdometryPoseSource, mocap_offset_us

LIVENESS_PERIOD_S = 0.25     # s of wall time between checks that a silent vehicle's process is alive
TS_BURST = 5                 # TIMESYNC requests at the start, TS_BURST_PERIOD_S apart (then 1 Hz)
TS_BURST_PERIOD_S = 0.1


class GroundError(RuntimeError):
    """A problem that ends the ground process with one clear line."""


UPLINK_REMEDIES = ("lower control.pose_rate_hz or ground.disturbance_rate_hz, move the poses off the radio "
                   "(the mocap pose path: --set sensors.pose_path=mocap), or use a faster baud")


def uplink_streams(mod, cfg: Config, signed: bool) -> list:
    """What this ground sends its vehicle, per second (linebudget): one command
    per pose (FL_SNAP_FF, or FL_ATTITUDE_TARGET for a cascade), FL_DISTURBANCE
    every ``dist_every`` poses, a 1 Hz HEARTBEAT; each signed with a key."""
    r = cfg.control.pose_rate_hz
    every = max(1, round(r / cfg.ground.disturbance_rate_hz))
    cmd = mod.MAVLink_fl_snap_ff_message if cfg.controller == "fl" else mod.MAVLink_fl_attitude_target_message
    size = lambda cls: frame_bytes(cls.unpacker.size, signed)   # noqa: E731 - the full payload: an upper bound
    return [Stream(cmd.msgname, size(cmd), r),
            Stream("FL_DISTURBANCE", size(mod.MAVLink_fl_disturbance_message), r / every),
            Stream("HEARTBEAT", size(mod.MAVLink_heartbeat_message), 1.0)]


class GroundNode:
    def __init__(self, cfg: Config, link: Transport, vehicle: tuple[str, int] | None, tlog_path: str,
                 timesync: bool = False, peer_alive=None, pose_source: tuple[str, int] | None = None,
                 gcs=None):
        """``link``: the transport to the vehicle (mavlink_dialect/transport.py);
        ``vehicle``: its UDP address (host, port), None on a serial line;
        ``pose_source``: the motion-capture bridge's (host, port) to bind
        (sensors.pose_path: mocap)."""
        self.cfg = cfg
        self.peer_alive = peer_alive        # addr -> True | False | None (cannot tell)
        # TIMESYNC (realtime): the vehicle clock's offset from ours, so that this log can be
        # stamped with measured times on the vehicle's clock (wall clock at the I/O edge only)
        self.timesync = timesync
        self.ts_offset_ns: int | None = None
        self.ts_best_rtt_ns = None
        self.ts_samples = 0
        self.ts_sent = 0
        self.ts_next = 0.0
        self.ts_vehicle_running = False     # its loop heard (an FL_VEHICLE_STATE): TIMESYNC may start
        self.ts_pending: list = []
        self.ts_last_stamp = 0
        self.vehicle = vehicle
        self.link = link
        self.mod = md.dialect()
        self.mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
        self.parser = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
        # log-only messages (the tracked reference) under their own component, so
        # the link's sequence numbers stay unbroken
        self.mav_log = md.new_mavlink(md.GROUND_SYSID, md.TRUTH_COMPID)
        # the hot messages (the answers to each pose, the logged reference) packed by the fast
        # path: pymavlink's bytes, signed as it signs, its codecs' sequence numbers and timestamps
        self.packer = Packer(self.mav)
        self.loop_cpu_s = None              # this process's CPU time over the flight's loop
        self.batch: list | None = None      # while a pose is answered: its packets, sent at its end
        self.log_packer = Packer(self.mav_log)
        self.tlog = TlogWriter(tlog_path)
        self.vehicle_addr = None
        if vehicle is not None:
            try:
                self.vehicle_addr = (socket.gethostbyname(vehicle[0]), vehicle[1])
            except OSError:
                raise GroundError(f"--vehicle: cannot resolve host '{vehicle[0]}'") from None
        # where the vehicle is, for messages: its UDP address, or the serial line
        self.where = f"udp {vehicle[0]}:{vehicle[1]}" if vehicle is not None else link.describe()
        self.peer: Peer | None = None        # the vehicle, once it has said hello
        self.rx = Receiver(self.parser, md.VEHICLE_SYSID)
        key = load_key(cfg.link.signing_key_file) if cfg.link.signing_key_file else None
        if key is not None:
            # 10 us units since 2015-01-01, from the wall clock (not part of any maths)
            enable_signing(self.mav, key, int((time.time() - 1420070400) * 1e5))
        baud = getattr(link, "baud", None)
        if baud:
            why = refusal("ground's uplink", uplink_streams(self.mod, cfg, key is not None), baud,
                          cfg.link.serial_bits_per_byte, UPLINK_REMEDIES)
            if why is not None:
                raise GroundError(why)
        self.ctl = GroundController(cfg)
        self.poses = OdometryPoseSource()
        self.pose_sock = None
        if cfg.sensors.pose_path == "mocap":
            self._init_mocap(pose_source)
        self.shared = shared_hash(cfg)
        self.next_hb_us = 0
        self.last_t_us = 0
        self.counts = {"poses": 0, "replies": 0, "statustext": 0, "hello_repeats": 0, "stale_poses": 0, "pose_gaps": 0,
                       "pose_gap_max_us": 0}
        period_us = 1e6 / (cfg.sensors.mocap_rate_hz if cfg.sensors.pose_path == "mocap" else cfg.control.pose_rate_hz)
        self.gap_us = 1.5 * period_us               # a pose later than this after the last is after a gap
        self.report_gap_us = max(0.1e6, 10 * period_us)
        self.dist_every = max(1, round(cfg.control.pose_rate_hz / cfg.ground.disturbance_rate_hz))
        self.compute_s: list[float] = []
        self.done = False
        self.after_hello: list = []     # what came in with the vehicle's hello (handshake), for the loop
        self.replayed = None          # a list while replaying a log (offboard/replay.py)
        # the ground-station face (--gcs: offboard/gcs.py), the one system a ground station sees
        self.gcs = None
        if gcs is not None:
            from offboard.commanded import Commanded
            from offboard.gcs import GcsFace
            traj = self.ctl.trajectory if isinstance(self.ctl.trajectory, Commanded) else None
            self.gcs = GcsFace(cfg, gcs, traj, lambda msg: self._send(msg, self.last_t_us), self._note,
                               reload_model=self._reload_model)

    def _note(self, text: str) -> None:
        """One line in this log (the log-only component) and on stderr: what the ground-station face did."""
        note = self.mod.MAVLink_statustext_message(6, text.encode()[:50])
        self._log(self.last_t_us, md.pack(note, self.mav_log))
        self._say(text)

    def _reload_model(self, cfg) -> None:
        """A parameter change (offboard/params.py) that touches the disturbance model: rebuilt."""
        from offboard.disturbance import make_disturbance_model
        old = self.cfg
        self.cfg = cfg
        if (cfg.compensation, cfg.l1, cfg.disturbance_dynamics) != (old.compensation, old.l1,
                                                                     old.disturbance_dynamics):
            self.ctl.disturbance = make_disturbance_model(cfg)

    def _init_mocap(self, pose_source) -> None:
        """``sensors.pose_path: mocap``: poses come from a motion-capture bridge on
        their own socket (``--pose-source udpin:HOST:PORT``), stamped on its clock:
        on the vehicle's by TIMESYNC when it runs (realtime), else taken as one
        clock (the lockstep SIL's motion capture is the vehicle's clock)."""
        cfg = self.cfg
        self.poses = MocapPoseSource(md.MOCAP_SYSID, cfg.sensors.velocity_cutoff_hz, 1.0 / cfg.sensors.mocap_rate_hz,
                                     cfg.trajectory.start[:3], offset_us=None if self.timesync else 0)
        self.pose_rx = Receiver(md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID), md.MOCAP_SYSID)
        self.pose_peer = None
        if pose_source is None:
            return                      # a replay: the recorded poses come through _on_message
        self.pose_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.pose_sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
        try:
            self.pose_sock.bind(pose_source)
        except OSError as e:
            raise GroundError(f"--pose-source: cannot bind udp {pose_source[0]}:{pose_source[1]}: {e.strerror}") from None
        self.pose_sock.setblocking(False)

    def _recv_poses(self) -> None:
        """Each datagram on the pose socket, one at a time, with the radio read
        first: what the vehicle sent before a pose reached us is handled before it
        (lockstep's order; the vehicle keeps the other half, vehicle_sil.node)."""
        while True:
            try:
                data, addr = self.pose_sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.pose_peer is not None and addr != self.pose_peer:
                self.pose_rx.rejects.foreign += 1          # the first bridge heard is the one
                continue
            for msg in self._recv():
                self._on_message(msg)
            for msg in self.pose_rx.decode_datagram(data):
                self.pose_peer = addr
                # ODOMETRY's values are checked by MocapPoseSource (NaN: not measured); the rest by the wire
                if msg.get_type() == "ODOMETRY" or validate(msg) is None:
                    self._on_message(msg)

    # ------------------------------------------------------------------ io --
    def _log(self, t_pose_us: int, buf: bytes) -> None:
        """Log one record: stamped with the pose's time, or with TIMESYNC with
        the measured time on the vehicle's clock (records written before the
        first offset estimate wait for it, keeping their own measured times)."""
        if not self.timesync:
            self.tlog.write(t_pose_us - (t_pose_us & 3), buf)
            return
        now = time.monotonic_ns()
        if self.ts_offset_ns is None:
            self.ts_pending.append((now, t_pose_us, buf))
            return
        self._write_measured(now, buf)

    def _write_measured(self, ns: int, buf: bytes) -> None:
        t = max(0, (ns + self.ts_offset_ns) // 1000)
        t = max(t - (t & 3), self.ts_last_stamp)          # a tlog's stamps never go back
        self.ts_last_stamp = t
        self.tlog.write(t, buf)

    def _flush_pending(self) -> None:
        pend, self.ts_pending = self.ts_pending, []
        for ns, t_pose, buf in pend:
            if self.ts_offset_ns is not None:
                self._write_measured(ns, buf)
            else:                                         # no TIMESYNC answer ever: pose times
                self.tlog.write(t_pose - (t_pose & 3), buf)

    def _timesync_tick(self) -> None:
        """Send a TIMESYNC request when one is due: none before the vehicle's loop
        is heard, then ``TS_BURST`` requests ``TS_BURST_PERIOD_S`` apart, then one a
        second. A request sent while the vehicle is still starting waits there, and
        half that wait would be the offset's error (measured: 23 ms, which put every
        mapped motion-capture pose of the first second in the vehicle's future, so
        the vehicle refused all its commands); the burst lets the quickest round
        trip (``_on_timesync``) win within a few tenths of a second."""
        if not (self.timesync and self.ts_vehicle_running):
            return
        now = time.monotonic()
        if now >= self.ts_next:
            self.ts_sent += 1
            self.ts_next = now + (TS_BURST_PERIOD_S if self.ts_sent < TS_BURST else 1.0)
            self._send(self.mod.MAVLink_timesync_message(0, time.monotonic_ns()), self.last_t_us)

    def _on_timesync(self, msg) -> None:
        if msg.tc1 == 0:
            return                                   # a request: the vehicle does not ask us
        rtt = time.monotonic_ns() - msg.ts1
        if rtt < 0 or rtt > 5_000_000_000:
            return
        # keep the estimate of the quickest round trip (least queueing), forgetting slowly
        if self.ts_best_rtt_ns is None or rtt <= self.ts_best_rtt_ns:
            self.ts_best_rtt_ns = rtt
            first = self.ts_offset_ns is None
            self.ts_offset_ns = msg.tc1 - (msg.ts1 + rtt // 2)
            if isinstance(self.poses, MocapPoseSource):
                self.poses.offset_us = mocap_offset_us(self.ts_offset_ns)
            if first:
                self._flush_pending()
        else:
            self.ts_best_rtt_ns = int(self.ts_best_rtt_ns * 1.05)
        self.ts_samples += 1

    def _send(self, msg, t_us: int) -> None:
        self._send_packed(md.pack(msg, self.mav), t_us)

    def _send_packed(self, buf: bytes, t_us: int) -> None:
        """Send a packet packed with ``self.mav`` (and log it)."""
        if self.replayed is not None:           # replay: collect, as the wire would carry it (float32)
            self.replayed.append((t_us, self.parser.decode(bytearray(buf))))
            return
        # the log keeps no signatures (the MAVLink guide asks for that)
        if buf[2] & 1:
            crc_extra = self.mod.mavlink_map[buf[7] | buf[8] << 8 | buf[9] << 16].crc_extra
            self._log(t_us, strip_signature(buf, crc_extra))
        else:
            self._log(t_us, buf)
        if self.batch is not None:
            self.batch.append(buf)              # an answer's packets leave together (_answer)
            return
        self._transmit(buf)

    def _transmit(self, buf: bytes) -> None:
        try:
            self.link.send(buf, self.vehicle_addr)
        except OSError as e:
            raise GroundError(f"cannot send to the vehicle at {self.where}: {e.strerror}") from None

    def _heartbeat(self):
        m = self.mod
        return m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3)

    def _hello(self):
        m = self.mod
        return m.MAVLink_fl_hello_message(md.DIALECT_HASH, self.shared, 1, m.FL_ROLE_GROUND)

    def _recv(self) -> list:
        out = []
        for data, addr in self.link.receive():
            if addr != self.vehicle_addr:
                self.rx.rejects.foreign += 1      # only the vehicle we talk to
                continue
            for msg in self.rx.decode_datagram(data):
                bad = validate(msg)
                if bad is not None:
                    setattr(self.rx.rejects, bad, getattr(self.rx.rejects, bad) + 1)
                else:
                    out.append(msg)
        return out

    # ----------------------------------------------------------- handshake --
    def _vehicle_alive(self) -> bool | None:
        return None if self.peer_alive is None else self.peer_alive(self.vehicle_addr)

    def handshake(self) -> None:
        """Say hello every 0.5 s until the vehicle answers: for ``hello_timeout_s``,
        or up to the backstop while the vehicle's process is seen alive (a
        vehicle started later, two terminals in either order, is waited for
        the hello timeout)."""
        timeout = self.cfg.ground.hello_timeout_s
        backstop = self.cfg.ground.peer_alive_backstop_s
        self._say(f"waiting for the vehicle at {self.where} (hello every 0.5 s)")
        t0 = time.monotonic()
        next_send = 0.0
        next_check = t0 + timeout
        while True:
            now = time.monotonic()
            if now >= next_check:
                alive = self._vehicle_alive()
                if not alive:
                    on = "that port" if self.vehicle is not None else "the other end of that line"
                    raise GroundError(f"no vehicle answered at {self.where} "
                                      f"within {timeout:g} s: is vehicle-sil running on {on}?")
                if now - t0 >= backstop:
                    raise GroundError(f"the vehicle at {self.where} is alive but did "
                                      f"not answer within {backstop:g} s (ground.peer_alive_backstop_s)")
                next_check = min(now + LIVENESS_PERIOD_S, t0 + backstop)
            if now >= next_send:
                for msg in (self._heartbeat(), self._hello()):
                    self._send(msg, 0)
                next_send = now + 0.5
            if not self.link.wait(min(next_send, next_check) - now):
                continue
            msgs = self._recv()
            for i, msg in enumerate(msgs):
                self.tlog.write(0, msg.get_msgbuf())
                if msg.get_type() == "FL_HELLO":
                    self._check_hello(msg)
                    self.peer = Peer(self.link, self.vehicle_addr, msg.get_srcSystem(), msg.get_srcComponent())
                    c = self.cfg
                    self._say(f"connected to the vehicle at {self.where}: "
                              f"{c.trajectory.kind} reference, controller {c.controller}, "
                              f"compensation {c.compensation}")
                    # the flight's first packets, read with the hello (the vehicle's clock starts
                    # as it answers, and it may send a pose at once): the loop's, not dropped, or
                    # lockstep would wait for their answers forever
                    self.after_hello = msgs[i + 1:]
                    return

    def _check_hello(self, msg) -> None:
        if msg.dialect_hash != md.DIALECT_HASH:
            raise GroundError(f"the vehicle's dialect differs from ours ({msg.dialect_hash:016x} vs "
                              f"{md.DIALECT_HASH:016x}): install the same quadfl version on both sides")
        if msg.config_hash != self.shared:
            raise GroundError(f"the vehicle's shared configuration (control section: gains, tau_u) differs "
                              f"from ours ({msg.config_hash:016x} vs {self.shared:016x}): start both with the same scenario")

    # ---------------------------------------------------------------- loop --
    def _say(self, text: str) -> None:
        if self.replayed is None:
            print(f"offboard: {text}", file=sys.stderr, flush=True)

    def closing_line(self) -> str:
        """One line on how the flight went, from the ground's side."""
        n = self.counts
        rj = self.rx.rejects.total() + self.poses.rejected
        learner = ""
        dist = self.ctl.disturbance
        if hasattr(dist, "model"):
            learner = f", learner trained on {dist.trained} pairs"
        gaps = f", {n['pose_gaps']} gaps in the poses" if n["pose_gaps"] else ""
        return (f"done: answered {n['replies']} of {n['poses']} poses up to t = {self.last_t_us / 1e6:.2f} s"
                f"{gaps}, refused {rj} packets{learner}")

    def run(self) -> int:
        try:
            # before the hello, not after: the vehicle's loop starts as the handshake ends, and a
            # collection then (tens of ms after the learner's kernels are loaded) held its
            # first answers, at the start of every flight
            gc.collect()
            gc.freeze()         # keep full collections off the dialect's objects (see vehicle_sil.node)
            self.handshake()
            c0 = time.process_time()
            try:
                self._loop()
            finally:
                self.loop_cpu_s = time.process_time() - c0
            self._say(self.closing_line())
            return 0
        except KeyboardInterrupt:
            print("offboard: interrupted; logs are complete", file=sys.stderr)
            return 130
        finally:
            self._flush_pending()
            rj = self.rx.rejects
            if rj.total():       # the reject counts in the log too (log-only component)
                kinds = ",".join(f"{k}={v}" for k, v in rj.as_dict().items() if v)
                note = self.mod.MAVLink_statustext_message(4, f"rejected {rj.total()}: {kinds}"[:50].encode())
                self._log(self.last_t_us, md.pack(note, self.mav_log))
            self.tlog.close()
            if self.gcs is not None:
                self.gcs.close()
            save = getattr(self.ctl.disturbance, "save", None)
            if save is not None and self.replayed is None:
                path = save()
                if path:
                    print(f"offboard: learned model saved to {path}", file=sys.stderr)

    def _loop(self) -> None:
        gone = self.cfg.ground.vehicle_gone_s
        backstop = self.cfg.ground.peer_alive_backstop_s
        wait = min(gone, LIVENESS_PERIOD_S) if self.peer_alive is not None else gone
        if self.timesync:
            wait = min(wait, 1.0)
        last_rx = time.monotonic()
        also = () if self.pose_sock is None else (self.pose_sock,)     # the bridge's socket (mocap)
        if self.gcs is not None:
            also = (*also, self.gcs.sock)
        msgs, self.after_hello = self.after_hello, []
        for msg in msgs:
            if not self.done:
                self._on_message(msg)
        while not self.done:
            self._timesync_tick()
            if not self.link.wait(wait, also):
                quiet = time.monotonic() - last_rx
                alive = self._vehicle_alive()
                if alive is False:
                    print("offboard: the vehicle's process is gone", file=sys.stderr)
                    return
                if (alive is None and quiet >= gone) or quiet >= backstop:
                    what = f"{gone:g} s" if alive is None else f"{backstop:g} s, alive but silent (the backstop)"
                    print(f"offboard: no packet from the vehicle for {what}: it is gone", file=sys.stderr)
                    return
                continue
            if self.gcs is not None:
                self.gcs.poll()
            msgs = self._recv()
            if msgs:
                last_rx = time.monotonic()
            for msg in msgs:
                self._on_message(msg)
                if self.done:
                    break
            if self.pose_sock is not None and not self.done:
                n0 = self.counts["poses"]
                self._recv_poses()
                if self.counts["poses"] != n0:
                    last_rx = time.monotonic()

    def _on_message(self, msg) -> None:
        typ = msg.get_type()
        t_log = self.last_t_us
        if typ == "FL_VEHICLE_STATE":
            self.ts_vehicle_running = True
            t_log = int(msg.time_usec)
            self.ctl.on_vehicle_state(t_log, msg.u, msg.u_dot, msg.u_des)
            if self.gcs is not None:
                self.gcs.on_vehicle_state(msg.mode)
        elif typ == "ODOMETRY":
            t_log = int(msg.time_usec)
        self._log(t_log, msg.get_msgbuf())
        if typ == "TIMESYNC":
            self._on_timesync(msg)
        if typ == "ODOMETRY":
            pose = self.poses.accept(msg)
            if pose is None:
                return
            gcs = self.gcs
            if gcs is not None:
                gcs.forward(msg)
                gcs.before_pose(pose)       # commands due now replan the reference before it is sampled
            self._answer(pose)
            if gcs is not None:
                gcs.after_pose(pose)
        elif typ == "HEARTBEAT":
            if msg.system_status == self.mod.MAV_STATE_POWEROFF:
                self.done = True
        elif typ == "STATUSTEXT":
            self.counts["statustext"] += 1
            if self.gcs is not None:
                self.gcs.forward(msg)
        elif typ == "FL_COMMAND_ACK":
            if self.gcs is not None:
                self.gcs.on_command_ack(msg)
        elif typ == "FL_HELLO":
            # the flight is on: a later hello (a copy, or forged) changes nothing
            self.counts["hello_repeats"] += 1

    def _answer(self, pose) -> None:
        """Answer one pose. Its packets are packed and logged first and sent
        last, together: on UDP in one datagram (one wake-up of the vehicle,
        which in lockstep may be waiting for them; wire.join_frames), after
        the time per pose is taken, so that ``per_pose_us`` is the ground's
        own work and not the vehicle's turn on a shared core that the send
        may hand it."""
        self.batch = []
        try:
            self._answer_packets(pose)
        finally:
            batch, self.batch = self.batch, None
            for buf in (join_frames(batch) if self.link.kind == "udp" else batch):
                self._transmit(buf)

    def _answer_packets(self, pose) -> None:
        t0 = time.perf_counter()
        t = pose.t_usec
        m = self.mod
        counts = self.counts
        n = counts["poses"]                         # before this one
        last = self.last_t_us
        stale = n > 0 and t <= last
        if stale:
            # reordered by the link: still answered (the vehicle, not the ground, decides what
            # is newest, and in lockstep it awaits every pose it released), never learned from
            counts["stale_poses"] += 1
        gap = t - last if n and not stale else 0
        fresh = gap <= self.gap_us and not stale
        if not fresh:
            counts["pose_gaps"] += 1
            counts["pose_gap_max_us"] = max(counts["pose_gap_max_us"], gap)
            if gap >= self.report_gap_us:
                print(f"offboard: no pose for {gap / 1e6:.2f} s before t = {t / 1e6:.2f} s "
                      f"(not learning across the gap)", file=sys.stderr)
        rep = self.ctl.on_pose(pose, fresh)
        if not stale:
            self.last_t_us = t
        n += 1
        counts["poses"] = n
        if t >= self.next_hb_us:                    # 1 Hz, paced by the pose clock
            self._send(self._heartbeat(), t)
            self.next_hb_us = (t // 1_000_000 + 1) * 1_000_000
        every = self.dist_every
        if every == 1 or n % every == 1:
            # the law does not need f_e: it has its own, lower rate (radio budget)
            self._send_packed(self.packer.fl_disturbance(t, rep.f_e.tolist(), rep.f_e_dot.tolist(),
                                                         rep.f_e_ddot.tolist()), t)
        if rep.attitude is None:
            self._send_packed(self.packer.fl_snap_ff(t, rep.s_ff_w.tolist(), *rep.yaw_ref), t)
        else:
            q_d, omega_d, u_d = rep.attitude
            self._send_packed(self.packer.fl_attitude_target(t, q_d, omega_d, u_d), t)
        counts["replies"] += 1
        # the reference being tracked, for the log only, on the vehicle's clock
        ref = rep.ref
        p_w, v_w, a_w, _, _ = ref.floats()
        p, v, a = frames.enu_to_ned(p_w), frames.enu_to_ned(v_w), frames.enu_to_ned(a_w)
        self._log(t, self.log_packer.position_target_local_ned(
            t // 1000, m.MAV_FRAME_LOCAL_NED, 0b0000_0000_0000_0000, p[0], p[1], p[2], v[0], v[1], v[2],
            a[0], a[1], a[2], frames.yaw_enu_to_ned(ref.psi), -ref.psi_dot))
        self.compute_s.append(time.perf_counter() - t0)

    def stats(self) -> dict:
        import numpy as np
        dist = self.ctl.disturbance
        out = {"counts": dict(self.counts), "pose_rejected": self.poses.rejected,
               "mocap": ({"foreign": self.poses.foreign, "unmapped": self.poses.unmapped,
                          "differenced_v": self.poses.differenced_v, "differenced_w": self.poses.differenced_w,
                          "untrained": self.ctl.untrained, "pose_peer": list(self.pose_peer or ()),
                          "pose_rx_rejected": self.pose_rx.rejects.as_dict()}
                         if isinstance(self.poses, MocapPoseSource) else None),
               "learner": ({"trained": dist.trained, "samples_total": dist.model.n_samples_,
                            "rejected": dist.model.n_rejected_, "loaded": dist.loaded}
                           if hasattr(dist, "model") else None),
               "rejected": self.rx.rejects.as_dict(),
               "transport": {**self.link.stats(), "describe": self.link.describe(),
                             "peer": None if self.peer is None else self.peer.describe()},
               "log_clock": "vehicle (TIMESYNC)" if self.ts_offset_ns is not None else "pose time",
               "timesync": ({"offset_ns": self.ts_offset_ns, "best_rtt_us": (None if self.ts_best_rtt_ns is None else self.ts_best_rtt_ns / 1e3),
                             "samples": self.ts_samples} if self.timesync else None),
               "gcs": None if self.gcs is None else self.gcs.stats()}
        if self.compute_s:
            c = np.asarray(self.compute_s) * 1e6
            out["per_pose_us"] = {"median": float(np.median(c)), "p99": float(np.percentile(c, 99))}
        if self.loop_cpu_s is not None and self.counts["poses"]:
            # all the CPU of the loop (receive, parse, answer, send, logs) per pose answered
            out["cpu_us_per_pose"] = self.loop_cpu_s / self.counts["poses"] * 1e6
        return out
