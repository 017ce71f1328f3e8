"""Hostile input against the two running processes: fuzzing during a lockstep
flight, a flood, MAVLink 2 signing under attack, and SIGKILL mid-flight.

Everything binds 127.0.0.1 and takes its ports from the OS. Hostile traffic
comes two ways:

* from a socket of its own (another port than the real peer): what anyone who
  can reach the port sends; both processes must drop it by address
  (``rejected.foreign``);
* with the real peer's address forged (a raw IP socket, so root only; skipped
  otherwise): what an attacker on the path sends. These reach the decoder, so
  every reject kind is exercised in the running process. Such a corpus holds
  only what must be refused (each datagram is replayed through a local
  :class:`~mavlink_dialect.wire.Receiver` first and dropped if any message of
  it would be acted on), so the flight must be unchanged; the local replay
  also gives the reject counts the process must report.

"The flight is unchanged" means: the SIM_TRUTH records of the attacked run are
byte for byte those of a clean run of the same scenario, duration and seed
(lockstep is deterministic, whatever the wall clock does).
"""
from __future__ import annotations

import json
import os
import queue
import random
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import mavlink_dialect as md
from mavlink_dialect import frames
from mavlink_dialect.tlog import read_tlog
from mavlink_dialect.wire import MAX_DATAGRAM, Receiver, Rejects, enable_signing, validate
from tools.procnet import LO, backlog_drops, forged_udp, raw_socket, udp_socket_of, udp_table

PY = sys.executable
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
WAIT_S = 60.0                     # bound on any single wait for a child
REJECT_KINDS = tuple(Rejects().as_dict())


# ===================================================================== children

class Child:
    """A child process; threads collect its stdout and stderr lines."""

    def __init__(self, name: str, args: list[str]):
        self.name = name
        self.p = subprocess.Popen([PY, *args], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._q: queue.Queue = queue.Queue()
        self._eofs = 0
        self._threads = [threading.Thread(target=self._pump, args=(s,), daemon=True)
                         for s in (self.p.stdout, self.p.stderr)]
        for t in self._threads:
            t.start()

    def _pump(self, stream) -> None:
        for line in iter(stream.readline, ""):
            line = line.rstrip("\n")
            self.lines.append(line)
            self._q.put(line)
        self._q.put(None)

    def expect(self, pattern: str, timeout: float = WAIT_S) -> re.Match:
        """The first further output line matching ``pattern`` (bounded wait)."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{self.name}: no line matching {pattern!r} within {timeout:g} s\n"
                                     + self.output())
            try:
                line = self._q.get(timeout=left)
            except queue.Empty:
                continue
            if line is None:
                self._eofs += 1
                if self._eofs >= 2:
                    raise AssertionError(f"{self.name} ended (exit {self.p.wait()}) before a line "
                                         f"matching {pattern!r}\n" + self.output())
                continue
            m = rx.search(line)
            if m:
                return m

    def alive(self) -> bool:
        return self.p.poll() is None

    def wait(self, timeout: float = WAIT_S) -> int:
        try:
            rc = self.p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} still running after {timeout:g} s\n" + self.output()) from None
        for t in self._threads:
            t.join(timeout=5)
        return rc

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        try:
            self.p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass

    def output(self) -> str:
        return f"--- {self.name} output (last lines) ---\n" + "\n".join(self.lines[-30:])


class Flight:
    """The vehicle and the ground started by hand on a hover; both killed on exit."""

    def __init__(self, d: Path, duration: float, speed: float | None = None, key_file: Path | None = None,
                 vset: tuple = (), gset: tuple = (), progress: bool = False, clock: str = "lockstep"):
        d.mkdir(parents=True, exist_ok=True)
        self.dir = d
        self.duration = duration
        self.vtlog, self.gtlog = d / "vehicle.tlog", d / "ground.tlog"
        self.vstats_path, self.gstats_path = d / "vehicle.json", d / "ground.json"
        common = ["--set", f"link.signing_key_file={key_file}"] if key_file else []
        vargs = ["-m", "vehicle_sil.cli", "run", "--config", "hover", "--port", "0", "--out", str(self.vtlog),
                 "--duration", repr(float(duration)), "--stats", str(self.vstats_path), "--clock", clock, *common]
        if speed is not None:
            vargs += ["--speed", repr(float(speed))]
        if progress:
            vargs.append("--progress")
        for kv in vset:
            vargs += ["--set", kv]
        self.g = None
        self.v = Child("vehicle", vargs)
        try:
            self.port = int(self.v.expect(r"listening on udp 127\.0\.0\.1:(\d+)", 30).group(1))
            gargs = ["-m", "offboard.cli", "run", "--config", "hover", "--vehicle", f"udpout:{LO}:{self.port}",
                     "--out", str(self.gtlog), "--stats", str(self.gstats_path), *common]
            for kv in gset:
                gargs += ["--set", kv]
            self.g = Child("ground", gargs)
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> "Flight":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for c in (self.v, self.g):
            if c is not None:
                c.kill()

    def wait_flying(self) -> None:
        self.v.expect(r"mode FLY", 30)

    def ground_port(self) -> int:
        return udp_socket_of(self.g.p.pid)[1]

    def finish(self, timeout: float = WAIT_S) -> tuple[int, int]:
        return self.v.wait(timeout), self.g.wait(timeout)

    def output(self) -> str:
        return self.v.output() + "\n" + (self.g.output() if self.g else "")

    def vstats(self) -> dict:
        return json.loads(self.vstats_path.read_text())

    def gstats(self) -> dict:
        return json.loads(self.gstats_path.read_text())


def truth_records(path: Path) -> list[bytes]:
    return [m.get_msgbuf() for _, m in read_tlog(path) if m.get_type() == "SIM_TRUTH"]


# ============================================================ kernel's view

def drain_and_drops(inodes: list[int], timeout: float = 5.0) -> dict[int, int]:
    """Wait (bounded) until the sockets' receive queues are empty; their drop counts."""
    end = time.monotonic() + timeout
    while True:
        tab = udp_table()
        missing = [i for i in inodes if i not in tab]
        assert not missing, "a target process closed its socket before the injection was read"
        if all(tab[i][1] == 0 for i in inodes) or time.monotonic() > end:
            return {i: tab[i][2] for i in inodes}
        select.select([], [], [], 0.005)


# ================================================================== senders

class Spoofer:
    """UDP datagrams with a forged source (127.0.0.1:src_port), sent through a
    raw IP socket (tools/procnet.py): the receiver sees them as coming from its peer."""

    def __init__(self, s: socket.socket):
        self.s = s

    def sends(self, payloads, src_port: int, dst_port: int) -> list[tuple]:
        return [(self.s, forged_udp(p, src_port, dst_port), (LO, 0)) for p in payloads]

    def close(self) -> None:
        self.s.close()


def make_spoofer() -> Spoofer | None:
    s = raw_socket()
    return Spoofer(s) if s is not None else None


@pytest.fixture
def spoofer():
    s = make_spoofer()
    yield s
    if s is not None:
        s.close()


@pytest.fixture
def injector():
    """A plain UDP socket of its own on 127.0.0.1 (not the real peer's port)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LO, 0))
    yield s
    s.close()


def pace(sends: list[tuple], rate: float, chunk: int = 50) -> float:
    """Send ``(socket, bytes, address)`` triples at about ``rate`` per second; the wall time taken."""
    t0 = time.perf_counter()
    for k in range(0, len(sends), chunk):
        for s, data, addr in sends[k:k + chunk]:
            s.sendto(data, addr)
        ahead = t0 + (k + chunk) / rate - time.perf_counter()
        if ahead > 0:
            select.select([], [], [], ahead)
    return time.perf_counter() - t0


def interleave(*lists):
    out = []
    for i in range(max(map(len, lists))):
        for lst in lists:
            if i < len(lst):
                out.append(lst[i])
    return out


# ============================================================ hostile corpus

NAN, INF = float("nan"), float("inf")


def _odometry(mod, t, x=0.0, vx=0.0, q=None, yawspeed=0.0):
    q = list(q) if q is not None else list(frames.q_enu_flu_to_ned_frd((1.0, 0.0, 0.0, 0.0)))
    return mod.MAVLink_odometry_message(t, mod.MAV_FRAME_LOCAL_NED, mod.MAV_FRAME_LOCAL_NED, x, 0.0, 0.0, q,
                                        vx, 0.0, 0.0, 0.0, 0.0, yawspeed, [0.0] * 21, [0.0] * 21, 0,
                                        mod.MAV_ESTIMATOR_TYPE_MOCAP, 100)


def real_packets() -> tuple[list[bytes], list[bytes]]:
    """Well-formed packets as the ground (md.GROUND_SYSID/GROUND_COMPID) and the vehicle (1/1) send them."""
    mod = md.dialect()
    g = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    v = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    vt = md.new_mavlink(md.VEHICLE_SYSID, md.TRUTH_COMPID)
    t = 1_230_000
    ground = [
        mod.MAVLink_fl_snap_ff_message(t, [0.1, -0.2, 0.3], 0.5, 0.0, 0.0).pack(g),
        mod.MAVLink_fl_disturbance_message(t, [0.0] * 3, [0.0] * 3, [0.0] * 3).pack(g),
        mod.MAVLink_fl_attitude_target_message(t, [1.0, 0.0, 0.0, 0.0], [0.0] * 3, 9.81).pack(g),
        mod.MAVLink_heartbeat_message(mod.MAV_TYPE_GCS, mod.MAV_AUTOPILOT_INVALID, 0, 0,
                                      mod.MAV_STATE_ACTIVE, 3).pack(g),
        mod.MAVLink_fl_hello_message(md.DIALECT_HASH, 0x1234, 1, mod.FL_ROLE_GROUND).pack(g),
        mod.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(g),
    ]
    vehicle = [
        _odometry(mod, t, x=0.01).pack(v),
        mod.MAVLink_fl_vehicle_state_message(t, 9.81, 0.0, 9.81, mod.FL_MODE_FLY).pack(v),
        mod.MAVLink_heartbeat_message(mod.MAV_TYPE_QUADROTOR, mod.MAV_AUTOPILOT_GENERIC, 0, 1,
                                      mod.MAV_STATE_ACTIVE, 3).pack(v),
        mod.MAVLink_statustext_message(6, b"mode FLY: commands from the ground").pack(v),
        mod.MAVLink_sim_truth_message(t, [0.0] * 3, [0.0] * 3, [1.0, 0.0, 0.0, 0.0], [0.0] * 3, 9.81).pack(vt),
    ]
    return ground, vehicle


def hostile_values(target: str) -> list[bytes]:
    """Our dialect's messages from the right system id, with NaN, Inf or absurd values."""
    mod = md.dialect()
    t = 2_000_000
    if target == "vehicle":
        g = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
        msgs = [mod.MAVLink_fl_snap_ff_message(t, s, *y) for s, y in (
                    ([NAN, 0.0, 0.0], (0.0, 0.0, 0.0)), ([0.0, INF, 0.0], (0.0, 0.0, 0.0)),
                    ([0.0, 0.0, -INF], (0.0, 0.0, 0.0)), ([1e30, 0.0, 0.0], (0.0, 0.0, 0.0)),
                    ([0.0, 0.0, 0.0], (NAN, 0.0, 0.0)), ([0.0, 0.0, 0.0], (0.0, 0.0, 1e9)))]
        msgs += [mod.MAVLink_fl_attitude_target_message(t, q, w, u) for q, w, u in (
                    ([NAN, 0.0, 0.0, 0.0], [0.0] * 3, 9.81), ([1.0, 0.0, 0.0, 0.0], [INF, 0.0, 0.0], 9.81),
                    ([2.0, 0.0, 0.0, 0.0], [0.0] * 3, 9.81), ([0.5, 0.0, 0.0, 0.0], [0.0] * 3, 9.81),
                    ([1.0, 0.0, 0.0, 0.0], [0.0] * 3, -1.0), ([1.0, 0.0, 0.0, 0.0], [0.0] * 3, 1e30))]
        msgs += [mod.MAVLink_fl_disturbance_message(t, a, b, c) for a, b, c in (
                    ([NAN] * 3, [0.0] * 3, [0.0] * 3), ([0.0] * 3, [INF] * 3, [0.0] * 3),
                    ([1e30, 0.0, 0.0], [0.0] * 3, [0.0] * 3), ([0.0] * 3, [0.0] * 3, [1e30] * 3))]
        return [m.pack(g) for m in msgs]
    v = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    msgs = [_odometry(mod, t, x=NAN), _odometry(mod, t, x=1e30), _odometry(mod, t, vx=INF),
            _odometry(mod, t, vx=-1e30), _odometry(mod, t, q=[NAN, 0.0, 0.0, 0.0]),
            _odometry(mod, t, q=[5.0, 0.0, 0.0, 0.0]), _odometry(mod, t, yawspeed=1e9),
            mod.MAVLink_fl_vehicle_state_message(t, NAN, 0.0, 9.81, 1),
            mod.MAVLink_fl_vehicle_state_message(t, 9.81, 1e30, 9.81, 1),
            mod.MAVLink_fl_vehicle_state_message(t, 9.81, 0.0, -INF, 1)]
    return [m.pack(v) for m in msgs]


def dangerous_but_valid(target: str) -> list[bytes]:
    """Well-formed, in range, from the peer's system id: acted on if they came
    from the peer's address (so they go out only from a socket of our own)."""
    mod = md.dialect()
    g = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    v = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    future = 10 ** 12
    if target == "vehicle":
        return [mod.MAVLink_fl_snap_ff_message(future, [0.0, 0.0, 1e5], 0.0, 0.0, 0.0).pack(g),
                mod.MAVLink_fl_disturbance_message(future, [0.0, 0.0, 50.0], [0.0] * 3, [0.0] * 3).pack(g),
                mod.MAVLink_fl_hello_message(0xBAD, 0xBAD, 1, mod.FL_ROLE_GROUND).pack(g),
                mod.MAVLink_fl_hello_message(md.DIALECT_HASH, 0xBAD, 1, mod.FL_ROLE_GROUND).pack(g)]
    return [_odometry(mod, future, x=3.0).pack(v),
            mod.MAVLink_heartbeat_message(mod.MAV_TYPE_QUADROTOR, mod.MAV_AUTOPILOT_GENERIC, 0, 1,
                                          mod.MAV_STATE_POWEROFF, 3).pack(v),
            mod.MAVLink_fl_hello_message(0xBAD, 0xBAD, 1, mod.FL_ROLE_VEHICLE).pack(v)]


def split_tlog_records(data: bytes) -> list[bytes]:
    """The packets of a tlog whose records need not frame: a record is an
    8-byte timestamp and packet bytes; one starts where a timestamp sharing the
    first record's upper half (either byte order) is followed by a marker."""
    if len(data) < 9:
        return []
    be, le = data[0:4], data[4:8]
    starts = [0]
    j = 9
    while j + 8 < len(data):
        if data[j + 8] in (0xFD, 0xFE) and (data[j:j + 4] == be or data[j + 4:j + 8] == le):
            starts.append(j)
            j += 9
        else:
            j += 1
    ends = starts[1:] + [len(data)]
    return [data[s + 8:e] for s, e in zip(starts, ends)]


def shared_tlog_packets() -> list[bytes]:
    if not SHARED_DATA.is_dir():
        return []
    out = []
    for p in sorted(SHARED_DATA.glob("*.tlog")):
        out += split_tlog_records(p.read_bytes())
    return out


def _unknown_id_frame(rng: random.Random, sysid: int) -> bytes:
    mod = md.dialect()
    while True:
        mid = rng.randrange(1, 1 << 24)
        if mid not in mod.mavlink_map:
            break
    payload = rng.randbytes(rng.randrange(1, 60))
    hdr = bytes([0xFD, len(payload), 0, 0, rng.randrange(256), sysid, 1, mid & 0xFF, (mid >> 8) & 0xFF, mid >> 16])
    return hdr + payload + rng.randbytes(2)


def hostile_corpus(seed: int, n: int, target: str) -> list[bytes]:
    """``n`` datagrams aimed at ``target`` ('vehicle' or 'ground')."""
    rng = random.Random(seed)
    mod = md.dialect()
    ground_pk, vehicle_pk = real_packets()
    real = ground_pk + vehicle_pk
    peer_sysid = md.GROUND_SYSID if target == "vehicle" else md.VEHICLE_SYSID
    others = [md.new_mavlink(s, 1) for s in (42, 254, md.VEHICLE_SYSID if target == "vehicle" else md.GROUND_SYSID)]
    values = hostile_values(target)
    danger = dangerous_but_valid(target)
    shared = shared_tlog_packets()

    def random_bytes():
        return rng.randbytes(rng.randrange(0, 601))

    def random_framed():                       # past the marker check, into the framing and CRC
        return bytes([0xFD]) + rng.randbytes(rng.randrange(0, 600))

    def truncated():
        p = rng.choice(real)
        return p[:rng.randrange(0, len(p))]

    def oversized():
        p = rng.choice(real)
        k = rng.randrange(MAX_DATAGRAM + 1, 4097)
        return (p * (k // len(p) + 1))[:k] if rng.random() < 0.5 else p + rng.randbytes(k - len(p))

    def crc_broken():                          # one or two adjacent bytes flipped (a CRC-16 catches it)
        p = bytearray(rng.choice(real))
        i = rng.randrange(3, len(p) - 1)
        for k in range(i, min(len(p), i + rng.choice((1, 2)))):
            p[k] ^= rng.randrange(1, 256)
        return bytes(p)

    def mavlink1():
        mav = md.new_mavlink(peer_sysid, 1)
        msg = rng.choice([
            mod.MAVLink_heartbeat_message(mod.MAV_TYPE_GCS, mod.MAV_AUTOPILOT_INVALID, 0, 0, mod.MAV_STATE_ACTIVE, 3),
            mod.MAVLink_statustext_message(4, b"hello from MAVLink 1"),
            mod.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            mod.MAVLink_attitude_message(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)])
        return msg.pack(mav, force_mavlink1=True)

    def foreign_sysid():
        mav = rng.choice(others)
        msg = rng.choice([
            mod.MAVLink_fl_snap_ff_message(10 ** 12, [0.0, 0.0, 1e5], 0.0, 0.0, 0.0),
            mod.MAVLink_fl_disturbance_message(10 ** 12, [0.0, 0.0, 50.0], [0.0] * 3, [0.0] * 3),
            _odometry(mod, 10 ** 12, x=3.0),
            mod.MAVLink_fl_hello_message(0xBAD, 0xBAD, 1, mod.FL_ROLE_GROUND),
            mod.MAVLink_heartbeat_message(mod.MAV_TYPE_QUADROTOR, mod.MAV_AUTOPILOT_GENERIC, 0, 1,
                                          mod.MAV_STATE_POWEROFF, 3)])
        return msg.pack(mav)

    def bad_values():
        return rng.choice(values)

    def unserved():                            # well-formed, in range, nothing this process serves
        g = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
        return rng.choice([
            mod.MAVLink_fl_attitude_target_message(10 ** 12, [1.0, 0.0, 0.0, 0.0], [0.0] * 3, 9.81),
            mod.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            mod.MAVLink_request_data_stream_message(1, 1, 0, 10, 1)]).pack(g)

    def unknown_id():
        return _unknown_id_frame(rng, peer_sysid)

    def frame_then_junk():                     # a frame another system sent, and junk behind it
        return foreign_sysid() + rng.randbytes(rng.randrange(1, 40))

    def shared_record():
        return rng.choice(shared) if shared else random_bytes()

    def dangerous():
        return rng.choice(danger)

    mix = ([random_bytes] * 15 + [random_framed] * 10 + [truncated] * 10 + [oversized] * 5
           + [crc_broken] * 15 + [mavlink1] * 8 + [foreign_sysid] * 8 + [bad_values] * 12
           + [unserved] * 4 + [unknown_id] * 4 + [frame_then_junk] * 2 + [shared_record] * 5
           + [dangerous] * 2)
    out = [mix[i % len(mix)]() for i in range(n)]
    if shared:                                 # every record of the shared logs at least once
        out[:len(shared)] = shared
    rng.shuffle(out)
    return out


def vehicle_replay(datagram: bytes, rx: Receiver) -> tuple[bool, Rejects]:
    """What the flying vehicle does with ``datagram`` from its peer's address:
    (whether any message of it would be acted on, the rejects it counts)."""
    acted = False
    for m in rx.decode_datagram(datagram):
        bad = validate(m)
        if bad is not None:
            setattr(rx.rejects, bad, getattr(rx.rejects, bad) + 1)
        elif m.get_type() in ("FL_SNAP_FF", "FL_DISTURBANCE", "HEARTBEAT", "FL_HELLO"):
            acted = True
        else:
            rx.rejects.unserved += 1           # includes FL_ATTITUDE_TARGET: this vehicle flies 'fl'
    return acted, rx.rejects


def ground_replay(datagram: bytes, rx: Receiver) -> tuple[bool, Rejects]:
    """The same for the ground: every valid message is acted on (or logged)."""
    acted = False
    for m in rx.decode_datagram(datagram):
        bad = validate(m)
        if bad is not None:
            setattr(rx.rejects, bad, getattr(rx.rejects, bad) + 1)
        else:
            acted = True
    return acted, rx.rejects


def refused_only(corpus: list[bytes], target: str) -> tuple[list[bytes], dict]:
    """The datagrams of ``corpus`` that the process must refuse entirely when
    they come from its peer's address, and the reject counts they must cause."""
    peer = md.GROUND_SYSID if target == "vehicle" else md.VEHICLE_SYSID
    replay = vehicle_replay if target == "vehicle" else ground_replay
    kept = []
    total = Rejects()
    for d in corpus:
        rx = Receiver(md.new_mavlink(1, 1), peer)
        acted, rj = replay(d, rx)
        if acted or not d:                     # empty datagrams: see test_empty_datagram_is_counted
            continue
        kept.append(d)
        for k, n in rj.as_dict().items():
            setattr(total, k, getattr(total, k) + n)
    return kept, total.as_dict()


# ================================================================= fixtures

@pytest.fixture(scope="session")
def key_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("key") / "link.key"
    p.write_text("5f" * 16 + "a3c1" * 8 + "\n")
    return p


@pytest.fixture(scope="session")
def clean(tmp_path_factory):
    """Clean lockstep hover runs (no speed cap), cached: (duration, key file) ->
    (SIM_TRUTH records, vehicle stats, ground stats)."""
    cache = {}

    def get(duration: float, key: Path | None = None):
        if (duration, key) not in cache:
            with Flight(tmp_path_factory.mktemp("clean"), duration, key_file=key) as f:
                rc = f.finish()
                assert rc == (0, 0), f.output()
                cache[duration, key] = (truth_records(f.vtlog), f.vstats(), f.gstats())
        return cache[duration, key]
    return get


def assert_counts(name: str, got: dict, expected: dict, allowance: int) -> None:
    """Each reject kind as expected, give or take what the kernel dropped; none beyond."""
    for kind in REJECT_KINDS:
        e = expected.get(kind, 0)
        assert e - allowance <= got[kind] <= e, (name, kind, got, expected, allowance)
        if e > allowance:
            assert got[kind] > 0, (name, kind)


# ====================================================== 1. fuzz in lockstep

def test_fuzz_during_lockstep_flight_changes_nothing(tmp_path, clean, injector, spoofer):
    """10,000 hostile datagrams at each process from a socket of our own, and
    (with raw sockets) the refusable part of another 10,000 each with the
    peer's address forged: both finish, every datagram is counted by kind, and
    the flight is bit for bit the clean one."""
    duration = 20.0
    vcorpus = hostile_corpus(1, 10_000, "vehicle")
    gcorpus = hostile_corpus(2, 10_000, "ground")
    kinds_sent = {"vehicle": {}, "ground": {}}
    vk, gk = [], []
    if spoofer is not None:
        vk, kinds_sent["vehicle"] = refused_only(hostile_corpus(3, 10_000, "vehicle"), "vehicle")
        gk, kinds_sent["ground"] = refused_only(hostile_corpus(4, 10_000, "ground"), "ground")
    n_spoof = {"vehicle": len(vk), "ground": len(gk)}
    backlog0 = backlog_drops()
    with Flight(tmp_path, duration, speed=4) as f:
        f.wait_flying()
        vport, (g_inode, gport) = f.port, udp_socket_of(f.g.p.pid)
        v_inode = udp_socket_of(f.v.p.pid)[0]
        streams = [[(injector, d, (LO, vport)) for d in vcorpus],
                   [(injector, d, (LO, gport)) for d in gcorpus]]
        if spoofer is not None:
            streams += [spoofer.sends(vk, gport, vport), spoofer.sends(gk, vport, gport)]
        took = pace(interleave(*streams), rate=20_000)
        drops = drain_and_drops([v_inode, g_inode])
        assert f.v.alive() and f.g.alive(), "a process ended during the injection\n" + f.output()
        backlog = backlog_drops() - backlog0
        rc = f.finish()
    assert rc == (0, 0), f.output()
    assert took < 4.0
    vs, gs = f.vstats(), f.gstats()
    assert vs["sim_s"] == pytest.approx(duration) and vs["ticks"] == int(duration * 500)

    # the flight is the clean one, bit for bit
    c_truth, c_vs, _ = clean(duration)
    truth = truth_records(f.vtlog)
    assert len(truth) == int(duration * 500)
    assert truth == c_truth
    for k in ("snap_accepted", "poses_sent", "rx_stale", "watchdog_trips", "mode_changes", "hello_repeats"):
        assert vs["counters"][k] == c_vs["counters"][k], k

    # every injected datagram counted: by address (our socket) or by kind (forged address)
    for who, st, n_foreign, inode in (("vehicle", vs, len(vcorpus), v_inode), ("ground", gs, len(gcorpus), g_inode)):
        expected = dict(kinds_sent[who])
        expected["foreign"] = expected.get("foreign", 0) + n_foreign
        allowance = drops[inode] + backlog
        got = st["rejected"]
        print(f"{who}: sent {n_foreign} from our socket + {n_spoof[who]} forged in {took:.2f} s; kernel drops "
              f"{drops[inode]} (+{backlog} backlog); rejected {got}")
        assert sum(got.values()) >= n_foreign + n_spoof[who] - allowance, (who, got)
        assert_counts(who, got, expected, allowance)
        if spoofer is not None:
            for kind in ("oversized", "garbage", "mavlink1", "truncated", "crc", "unknown", "foreign",
                         "nonfinite", "absurd"):
                assert got[kind] > 0, (who, kind, got)
            if who == "vehicle":
                assert got["unserved"] > 0


def test_stray_hello_once_flying_kills_nothing(tmp_path, clean, injector, spoofer):
    """FL_HELLO with wrong hashes while flying, from a socket of our own and
    (raw sockets) from each peer's forged address: nobody stops, nothing changes."""
    mod = md.dialect()
    duration = 6.0
    g = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    v = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    to_vehicle = [mod.MAVLink_fl_hello_message(0xBAD0BAD0, 0xBAD, 1, mod.FL_ROLE_GROUND).pack(g),
                  mod.MAVLink_fl_hello_message(md.DIALECT_HASH, 0xBAD, 1, mod.FL_ROLE_GROUND).pack(g)]
    to_ground = [mod.MAVLink_fl_hello_message(0xBAD0BAD0, 0xBAD, 1, mod.FL_ROLE_VEHICLE).pack(v),
                 mod.MAVLink_fl_hello_message(md.DIALECT_HASH, 0xBAD, 1, mod.FL_ROLE_VEHICLE).pack(v)]
    with Flight(tmp_path, duration, speed=2) as f:
        f.wait_flying()
        gport = f.ground_port()
        sends = [(injector, d, (LO, f.port)) for d in to_vehicle] + [(injector, d, (LO, gport)) for d in to_ground]
        if spoofer is not None:
            sends += spoofer.sends(to_vehicle, gport, f.port) + spoofer.sends(to_ground, f.port, gport)
        pace(sends, rate=1000)
        rc = f.finish()
    assert rc == (0, 0), f"a stray hello stopped a process (exit codes {rc})\n" + f.output()
    vs, gs = f.vstats(), f.gstats()
    assert vs["rejected"]["foreign"] == 2 and gs["rejected"]["foreign"] == 2
    if spoofer is not None:
        assert vs["counters"]["hello_repeats"] == 2 and gs["counts"]["hello_repeats"] == 2
    assert truth_records(f.vtlog) == clean(duration)[0]


# ============================================================ 2. a flood

def test_burst_of_20k_per_second_changes_nothing(tmp_path, clean, injector, spoofer):
    """20,000 datagrams per second for 0.5 s at the vehicle mid-flight (half
    with the ground's address forged, if raw sockets are available): both
    processes keep running, every datagram is counted, the flight is unchanged."""
    duration, rate, burst_s = 6.0, 20_000, 0.5
    n = int(rate * burst_s)
    n_forged = n // 2 if spoofer is not None else 0
    plain = hostile_corpus(6, n - n_forged, "vehicle")
    forged, kinds = [], {}
    if n_forged:
        forged, _ = refused_only(hostile_corpus(5, n_forged + n_forged // 10, "vehicle"), "vehicle")
        forged, kinds = refused_only(forged[:n_forged], "vehicle")
        assert len(forged) == n_forged
    backlog0 = backlog_drops()
    with Flight(tmp_path, duration, speed=2) as f:
        f.wait_flying()
        gport = f.ground_port()
        v_inode = udp_socket_of(f.v.p.pid)[0]
        sends = [(injector, d, (LO, f.port)) for d in plain]
        if n_forged:
            sends = interleave(sends, spoofer.sends(forged, gport, f.port))
        took = pace(sends, rate=rate, chunk=100)
        still = (f.v.alive(), f.g.alive())
        drops = drain_and_drops([v_inode])[v_inode]
        backlog = backlog_drops() - backlog0
        rc = f.finish()
    assert still == (True, True), f.output()
    assert took < 1.5 * burst_s, f"the sender reached only {len(sends) / took:.0f}/s"
    assert rc == (0, 0), f.output()
    vs = f.vstats()
    got = vs["rejected"]
    assert sum(got.values()) >= len(sends) - drops - backlog, (got, drops, backlog)
    expected = dict(kinds)
    expected["foreign"] = expected.get("foreign", 0) + len(plain)
    assert_counts("vehicle", got, expected, drops + backlog)
    assert truth_records(f.vtlog) == clean(duration)[0]


# ================================================================ 3. signing

def _snap(mod, mav, t=10 ** 12, s_ff=(0.0, 0.0, 1e5)):
    return mod.MAVLink_fl_snap_ff_message(t, list(s_ff), 0.0, 0.0, 0.0).pack(mav)


def test_signed_flight_shrugs_off_unsigned_and_forged_commands(tmp_path, clean, key_file, injector, spoofer):
    """With a key on both sides: the clean flight is all signed commands; an
    unsigned future FL_SNAP_FF with a huge s_ff, and one signed with the wrong
    key and a far-future signing timestamp, change nothing and lock nobody out."""
    mod = md.dialect()
    duration, n = 6.0, 200
    c_truth, c_vs, c_gs = clean(duration, key_file)
    assert c_vs["counters"]["snap_accepted"] > 0
    assert c_vs["rejected"]["unsigned"] == 0 and sum(c_vs["rejected"].values()) == 0

    unsigned = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    forger = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    enable_signing(forger, b"\x42" * 32, timestamp=2 ** 47)
    bad_unsigned = [_snap(mod, unsigned) for _ in range(n)]
    bad_signed = [_snap(mod, forger) for _ in range(n)]          # timestamps 2**47 + 1, + 2, ...
    with Flight(tmp_path, duration, speed=2, key_file=key_file) as f:
        f.wait_flying()
        gport = f.ground_port()
        streams = [[(injector, d, (LO, f.port)) for d in bad_unsigned],
                   [(injector, d, (LO, f.port)) for d in bad_signed]]
        if spoofer is not None:                # the ground's own address: into the signature check
            streams += [spoofer.sends(bad_unsigned, gport, f.port), spoofer.sends(bad_signed, gport, f.port)]
        pace(interleave(*streams), rate=2000)
        rc = f.finish()
    assert rc == (0, 0), f.output()
    vs = f.vstats()
    rj = vs["rejected"]
    assert rj["foreign"] == 2 * n
    if spoofer is not None:
        assert rj["unsigned"] == n and rj["bad_signature"] == n, rj
    assert rj["replayed"] == 0
    assert vs["counters"]["snap_accepted"] == c_vs["counters"]["snap_accepted"]
    assert vs["counters"]["rx_stale"] == 0
    assert truth_records(f.vtlog) == c_truth


def test_signed_flight_survives_a_forged_future_pose_to_the_ground(tmp_path, clean, key_file, spoofer):
    """The downlink (poses) is not signed. One ODOMETRY with a far-future
    time_usec, forged with the vehicle's address and system id, must not make
    the ground sign a far-future command that the vehicle then prefers to
    every genuine one (a lock-out through the ground)."""
    if spoofer is None:
        pytest.skip("forging a source address needs a raw socket (CAP_NET_RAW)")
    mod = md.dialect()
    duration = 6.0
    c_truth, c_vs, _ = clean(duration, key_file)
    pose = _odometry(mod, 3_600 * 10 ** 6).pack(md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID))
    with Flight(tmp_path, duration, speed=2, key_file=key_file) as f:
        f.wait_flying()
        gport = f.ground_port()
        pace(spoofer.sends([pose], f.port, gport), rate=100)
        rc = f.finish()
    assert rc == (0, 0), f.output()
    vs = f.vstats()
    assert vs["counters"]["snap_accepted"] == c_vs["counters"]["snap_accepted"], (
        f"the vehicle took {vs['counters']['snap_accepted']} commands, {c_vs['counters']['snap_accepted']} "
        f"in the clean run; stale {vs['counters']['rx_stale']}; mode changes {vs['counters']['mode_changes']}")
    assert truth_records(f.vtlog) == c_truth


KEY = bytes(range(32))
WRONG = bytes(range(100, 132))
TS0 = int((time.time() - 1420070400) * 1e5)


def _signed(key: bytes, ts: int):
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    enable_signing(mav, key, timestamp=ts)
    return mav


def _receiver() -> Receiver:
    return Receiver(md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID), md.GROUND_SYSID,
                    key=KEY, require_signed=True)


def test_receiver_signing_unit():
    mod = md.dialect()
    good = _signed(KEY, TS0)
    rx = _receiver()
    p1 = _snap(mod, good, t=1000, s_ff=(0.0, 0.0, 0.0))
    assert len(rx.decode_datagram(p1)) == 1 and rx.accepted == 1
    # unsigned
    assert rx.decode_datagram(_snap(mod, md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID))) == [] and rx.rejects.unsigned == 1
    # the wrong key
    assert rx.decode_datagram(_snap(mod, _signed(WRONG, TS0 + 10))) == [] and rx.rejects.bad_signature == 1
    # a replay of the accepted packet
    assert rx.decode_datagram(p1) == [] and rx.rejects.replayed == 1
    # a forged packet far in the future, then the genuine sender carries on: accepted
    assert rx.decode_datagram(_snap(mod, _signed(WRONG, 2 ** 47))) == [] and rx.rejects.bad_signature == 2
    p2 = _snap(mod, good, t=2000, s_ff=(0.0, 0.0, 0.0))
    out = rx.decode_datagram(p2)
    assert len(out) == 1 and out[0].time_usec == 2000 and rx.accepted == 2
    assert rx.rejects.total() == 4


def test_receiver_forgeries_further_and_further_ahead_lock_nobody_out():
    """The attack on pymavlink's own check (its ``check_signature`` stores the
    stream's timestamp before verifying: pymavlink issue 961), pressed on our
    Receiver: forgeries with ever later far-future timestamps interleaved with
    the genuine stream. Every genuine packet passes, in order; every forgery is
    counted as a bad signature and as nothing else."""
    mod = md.dialect()
    good = _signed(KEY, TS0)
    rx = _receiver()
    taken = []
    for k in range(1, 51):
        forged = _snap(mod, _signed(WRONG, 2 ** 47 + k * 10 ** 9))
        assert rx.decode_datagram(forged) == []
        taken += [m.time_usec for m in rx.decode_datagram(_snap(mod, good, t=k))]
    assert taken == list(range(1, 51)) and rx.accepted == 50
    assert rx.rejects.as_dict() == {**Rejects().as_dict(), "bad_signature": 50}


def test_empty_datagram_is_counted():
    """A zero-length datagram from the peer's address is refused like any
    other: it must show in ``rejected`` (else hostile traffic hides)."""
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID)
    assert rx.decode_datagram(b"") == []
    assert rx.rejects.total() == 1, rx.rejects


# ================================================================ 4. SIGKILL

def _last_time(path: Path, typ: str | None = None) -> tuple[float, object]:
    r = read_tlog(path)
    last = None
    n = 0
    for _, m in r:
        n += 1
        if typ is None or m.get_type() == typ:
            last = m
    assert n > 10 and r.stats.truncated_bytes == 0 and r.stats.bad_data == 0, (path.name, r.stats)
    assert last is not None
    t = getattr(last, "time_usec", None)
    if t is None:
        t = last.time_boot_ms * 1000
    return t * 1e-6, r.stats


def test_sigkill_vehicle_mid_flight(tmp_path):
    """kill -9 of the vehicle at t = 1 s (speed 1): its log reads to the end,
    nothing truncated, with truth records to within ~0.1 s of the kill; the
    ground sees the vehicle's process gone (its socket closed) at once, well
    before its 1 s vehicle_gone_s, and exits 0 by itself."""
    with Flight(tmp_path, 600, speed=1, progress=True, gset=("ground.vehicle_gone_s=1.0",)) as f:
        f.wait_flying()
        f.v.expect(r"t = 1 / 600 s")
        os.kill(f.v.p.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        assert f.v.wait(10) == -signal.SIGKILL
        rg = f.g.wait(10)
        gone_after = time.monotonic() - t_kill
    assert rg == 0, f.g.output()
    assert any("the vehicle's process is gone" in line for line in f.g.lines)
    assert gone_after < 5.0
    t_last, _ = _last_time(f.vtlog, "SIM_TRUTH")
    print(f"vehicle killed: last SIM_TRUTH t = {t_last:.3f} s; the ground left {gone_after:.2f} s after the kill")
    # the kill came after t = 1.0 s of simulated (= wall) time; the writer hands
    # the OS its buffer at least every 0.1 s of wall time
    assert 1.0 - 0.1 - 0.05 <= t_last < 1.5, t_last
    t_g, _ = _last_time(f.gtlog, "ODOMETRY")
    assert t_g >= 1.0 - 0.1 - 0.05


def test_sigkill_ground_mid_flight(tmp_path):
    """kill -9 of the ground at t = 1 s (speed 1): its log reads to the end
    with records to within ~0.1 s of the kill; the vehicle's watchdog trips
    and it finishes the flight (failsafe) and exits 0 by itself."""
    duration = 2.5
    with Flight(tmp_path, duration, speed=1, progress=True, vset=("vehicle_process.watchdog_s=0.5",)) as f:
        f.wait_flying()
        f.v.expect(rf"t = 1 / {duration:g} s")
        os.kill(f.g.p.pid, signal.SIGKILL)
        assert f.g.wait(10) == -signal.SIGKILL
        f.v.expect(r"mode FAILSAFE.*watchdog", 10)
        rv = f.v.wait(30)
    assert rv == 0, f.v.output()
    vs = f.vstats()
    assert vs["counters"]["watchdog_trips"] == 1
    assert vs["sim_s"] == pytest.approx(duration)
    t_last, _ = _last_time(f.gtlog, "ODOMETRY")
    print(f"ground killed: its last ODOMETRY t = {t_last:.3f} s")
    # the ground's poses run 10 ms (the downlink) behind the vehicle's t = 1.0 s
    assert 1.0 - 0.01 - 0.1 - 0.08 <= t_last < 1.5, t_last
    _last_time(f.vtlog, "SIM_TRUTH")
