"""The transport seam's pure parts (mavlink_dialect/transport.py,
mavlink_dialect/linebudget.py): the MAVLink stream framer, the UART pacing,
endpoint parsing, the start-up line budget; and their one-line errors on the
command lines. No hardware: pseudo-terminals made here, no sleeps, no timing."""
import os
import struct
import subprocess
import sys
import tty

import pytest
from pymavlink.generator.mavcrc import x25crc

import mavlink_dialect as md
from configs.schema import load_config
from mavlink_dialect.linebudget import Stream, frame_bytes, line_bytes_s, needed_bytes_s, refusal
from mavlink_dialect.transport import (EndpointError, SerialTransport, StreamFramer, TokenBucket, message_table,
                                       parse_endpoint)
from mavlink_dialect.wire import Receiver, enable_signing
from offboard.node import uplink_streams
from vehicle_sil.node import DOWNLINK_REMEDIES, downlink_streams

PY = sys.executable
MOD = md.dialect()
TABLE = message_table(MOD)


def frames_v2(n=4, signed=False):
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    if signed:
        enable_signing(mav, bytes(range(32)), 1000)
    out = []
    for k in range(n):
        msg = MOD.MAVLink_fl_snap_ff_message(1000 * k + 1, [0.5, -1.0, 2.0], 0.25, -0.125, 1.5)
        out.append(md.pack(msg, mav))
        out.append(md.pack(MOD.MAVLink_fl_disturbance_message(1000 * k + 1, [0.1] * 3, [0.2] * 3, [0.3] * 3), mav))
    return out


def frame_v1_heartbeat(seq=0):
    payload = struct.pack("<IBBBBB", 0, 2, 3, 81, 4, 3)          # custom_mode, type, autopilot, base, status, version
    hdr = struct.pack("<BBBBBB", 0xFE, len(payload), seq, 1, 1, 0)
    crc = x25crc(hdr[1:] + payload)
    crc.accumulate([MOD.MAVLink_heartbeat_message.crc_extra])
    return hdr + payload + struct.pack("<H", crc.crc)


# ---------------------------------------------------------------- framer --

def test_clean_stream_fed_byte_by_byte_gives_every_frame():
    fr = StreamFramer(TABLE)
    frames = frames_v2()
    got = []
    for b in b"".join(frames):
        got += fr.feed(bytes([b]))
    assert got == frames
    assert fr.drops.frames() == 0 and fr.drops.garbage_bytes == 0


def test_garbage_between_frames_is_counted_and_skipped():
    fr = StreamFramer(TABLE)
    frames = frames_v2(2)
    junk = [b"\x00\x11\x22", b"hello, line noise", b"\x01" * 40]
    data = junk[0] + frames[0] + junk[1] + frames[1] + frames[2] + junk[2] + frames[3]
    assert fr.feed(data) == frames
    assert fr.drops.garbage_bytes == sum(len(j) for j in junk)
    assert fr.drops.frames() == 0


def test_a_bit_flip_costs_that_frame_only_and_is_counted():
    frames = frames_v2()
    for pos in (3, 12, 20, len(frames[2]) - 1):          # header, payload, CRC
        fr = StreamFramer(TABLE)
        bad = bytearray(frames[2])
        bad[pos] ^= 0x10
        got = fr.feed(b"".join(frames[:2]) + bytes(bad) + b"".join(frames[3:]))
        assert got == frames[:2] + frames[3:], pos
        assert fr.drops.frames() >= 1


def test_a_flip_in_the_payload_is_a_crc_failure():
    frames = frames_v2()
    fr = StreamFramer(TABLE)
    bad = bytearray(frames[1])
    bad[15] ^= 0x01
    assert fr.feed(frames[0] + bytes(bad) + frames[2]) == [frames[0], frames[2]]
    assert fr.drops.crc == 1 and fr.drops.truncated == 0


def test_a_dropped_byte_is_a_truncated_frame_and_the_next_frame_survives():
    frames = frames_v2()
    fr = StreamFramer(TABLE)
    cut = frames[1][:20] + frames[1][21:]
    assert fr.feed(frames[0] + cut + frames[2] + frames[3]) == [frames[0], frames[2], frames[3]]
    assert fr.drops.truncated == 1


def test_mavlink1_and_signed_frames_are_framed():
    v1 = frame_v1_heartbeat()
    signed = frames_v2(1, signed=True)
    fr = StreamFramer(TABLE)
    got = []
    for b in v1 + signed[0] + v1 + signed[1]:
        got += fr.feed(bytes([b]))
    assert got == [v1, signed[0], v1, signed[1]]
    assert len(signed[0]) == frame_bytes(32, signed=True)          # FL_SNAP_FF: 32 B of payload, + 13 B signature
    # the framer passes MAVLink 1 on; the link's Receiver refuses it, counted
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID)
    assert rx.decode_datagram(v1) == [] and rx.rejects.mavlink1 == 1


def test_unknown_ids_bad_lengths_and_flags_are_counted():
    f = frames_v2(1)[0]
    unknown = bytearray(f)
    unknown[7:10] = (44999).to_bytes(3, "little")              # no such message
    flags = bytearray(f)
    flags[2] = 0x80                                            # an incompatibility flag we do not know
    toolong = bytearray(b"\xfd\xff\x00\x00\x00\xc8\x1a") + (45001).to_bytes(3, "little") + bytes(257)
    fr = StreamFramer(TABLE)
    assert fr.feed(bytes(unknown) + f) == [f]
    assert fr.feed(bytes(flags) + f) == [f]
    assert fr.feed(bytes(toolong) + f) == [f]
    d = fr.drops
    assert d.unknown_id >= 1 and d.bad_header >= 1 and d.bad_length >= 1


def test_random_damage_never_raises_and_never_passes_a_bad_frame():
    import random
    rng = random.Random(5)
    frames = frames_v2(50)
    data = bytearray(b"".join(frames))
    for _ in range(60):
        k = rng.randrange(len(data))
        if rng.random() < 0.5:
            data[k] ^= 1 << rng.randrange(8)
        else:
            del data[k]
    fr = StreamFramer(TABLE)
    got = []
    while data:
        n = rng.randrange(1, 300)
        got += fr.feed(bytes(data[:n]))
        del data[:n]
    assert set(got) <= set(frames) and len(got) > 30
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID)
    assert all(rx.decode_datagram(g) for g in got)


# ---------------------------------------------------------------- pacing --

def test_token_bucket_paces_to_the_rate():
    b = TokenBucket(1000.0, 64, now=0.0)
    assert b.available(0.0) == 64
    b.consume(64)
    assert b.available(0.0) == 0
    assert b.available(0.010) == 10
    assert b.wait_s(30, 0.010) == pytest.approx(0.020)
    b.consume(10)
    assert b.available(100.0) == 64                             # never more than the FIFO after a pause
    assert b.wait_s(10_000, 100.0) == 0.0                       # a long write goes a FIFO at a time


@pytest.fixture
def pty_pair():
    m, s = os.openpty()
    tty.setraw(s)
    tty.setraw(m)
    yield m, os.ttyname(s)
    for fd in (m, s):
        os.close(fd)


def read_master(master: int, n: int, timeout_s: float = 5.0) -> bytes:
    """Up to ``n`` bytes from a pty master: what the slave's writes put there
    reaches the master through the kernel's flip buffer, not always by the
    time write() returns, so one read may return part of it (seen)."""
    import select
    got = b""
    while len(got) < n:
        r, _, _ = select.select([master], [], [], timeout_s)
        if not r:
            break
        got += os.read(master, n - len(got))
    return got


def test_serial_transport_writes_at_the_baud_rate_not_faster(pty_pair):
    master, path = pty_pair
    now = [0.0]
    t = SerialTransport(path, 9600, TABLE, clock=lambda: now[0])        # 960 B/s, a FIFO of 64 B
    try:
        frames = frames_v2(10)
        for f in frames:
            t.send(f)
        total = sum(len(f) for f in frames)
        assert t.bytes_out == 64                                       # one FIFO at t = 0
        for k in range(1, 6):
            now[0] = k / 16                                            # 60 bytes of line a step
            t.pump()
            assert t.bytes_out == min(total, 64 + 60 * k)
        read = read_master(master, t.bytes_out)
        assert read == b"".join(frames)[:t.bytes_out]
        t.drain_output(0.0)
        assert t.stats()["tx_dropped"] == 0
    finally:
        t.close()


def test_serial_transport_drops_whole_frames_beyond_its_queue(pty_pair):
    _, path = pty_pair
    t = SerialTransport(path, 9600, TABLE, queue_limit_bytes=256, clock=lambda: 0.0)
    try:
        for f in frames_v2(20):
            t.send(f)
        st = t.stats()
        assert st["tx_dropped"] > 0 and len(t.txq) <= 256
    finally:
        t.close()


def test_serial_transport_reads_frames_from_the_line(pty_pair):
    master, path = pty_pair
    t = SerialTransport(path, 921600, TABLE)
    try:
        frames = frames_v2(3)
        os.write(master, b"noise" + b"".join(frames))
        got = []
        while len(got) < len(frames) and t.wait(5.0):
            got += [f for f, addr in t.receive()]
        assert got == frames and t.stats()["dropped_in"]["garbage_bytes"] == 5
    finally:
        t.close()


# ------------------------------------------------------------- endpoints --

@pytest.mark.parametrize("spec,want", [          # parsing only: nothing is bound to these ports
    ("udpin:127.0.0.1:14560", ("udpin", "127.0.0.1", 14560, "", 0)),
    ("udpout:10.0.0.2:14550", ("udpout", "10.0.0.2", 14550, "", 0)),
    ("serial:/dev/ttyUSB0:57600", ("serial", "", 0, "/dev/ttyUSB0", 57600)),
    ("serial:/dev/serial/by-id/usb-x:y:115200", ("serial", "", 0, "/dev/serial/by-id/usb-x:y", 115200)),
])
def test_endpoints_parse(spec, want):
    ep = parse_endpoint(spec)
    assert (ep.kind, ep.host, ep.port, ep.path, ep.baud) == want
    assert str(ep) == spec


@pytest.mark.parametrize("spec,words", [
    ("udp:127.0.0.1:1", ["udpin:HOST:PORT"]),
    ("udpin:127.0.0.1", ["udpin:HOST:PORT"]),
    ("udpout:host:abc", ["port 'abc' is not a number"]),
    ("udpout:host:70000", ["port 70000 is out of range"]),
    ("udpout:host:0", ["out of range 1-65535"]),
    ("serial:/dev/ttyUSB0", ["serial:PATH:BAUD"]),
    ("serial:/dev/ttyUSB0:12345", ["baud 12345 is not a standard rate", "57600"]),
    ("/dev/ttyUSB0", ["udpin:HOST:PORT, udpout:HOST:PORT or serial:PATH:BAUD"]),
])
def test_bad_endpoints_are_one_line(spec, words):
    with pytest.raises(EndpointError) as e:
        parse_endpoint(spec, "--link")
    text = str(e.value)
    assert "\n" not in text and text.startswith("--link")
    for w in words:
        assert w in text, text


def run_cli(args):
    return subprocess.run([PY, *args], capture_output=True, text=True, timeout=60)


def one_line(p, prog, *words):
    lines = p.stderr.splitlines()
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: ") and "Traceback" not in p.stderr, p.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_command_line_endpoint_errors_are_one_line(tmp_path):
    v = ["-m", "vehicle_sil.cli", "run", "--config", "r1_step", "--out", str(tmp_path / "v.tlog")]
    g = ["-m", "offboard.cli", "run", "--config", "r1_step", "--out", str(tmp_path / "g.tlog")]
    one_line(run_cli(v + ["--link", "udp:1:2"]), "vehicle-sil", "--link expects")
    one_line(run_cli(v), "vehicle-sil", "--link ENDPOINT", "--port")
    one_line(run_cli(v + ["--link", "udpout:127.0.0.1:9"]), "vehicle-sil", "udpin:HOST:PORT")
    one_line(run_cli(v + ["--link", f"serial:{tmp_path}/no-such-tty:57600"]), "vehicle-sil", "cannot open serial")
    one_line(run_cli(g + ["--vehicle", "udpin:127.0.0.1:9"]), "offboard", "the ground speaks first")
    one_line(run_cli(g + ["--vehicle", "serial:/dev/x:777"]), "offboard", "baud 777")
    one_line(run_cli(["-m", "tools.quadfl", "fly", "r1_step", "--baud", "57600"]), "quadfl", "--transport serial")


# ---------------------------------------------------------------- budget --

def test_line_budget_figures():
    assert line_bytes_s(57600) == 5760 and line_bytes_s(115200) == 11520 and line_bytes_s(921600) == 92160
    assert frame_bytes(233) == 245 and frame_bytes(233, signed=True) == 258
    s = [Stream("A", 100, 10.0), Stream("B", 50, 2.0)]
    assert needed_bytes_s(s) == 1100
    assert refusal("downlink", s, 115200) is None
    line = refusal("downlink", s, 9600, remedies="do less")
    assert line == ("the downlink needs 1.10 kB/s but 9600 baud carries 0.96 kB/s (10 bits a byte; "
                    "A: 100 B at 10 Hz): do less")


def test_r1_downlink_needs_27_8_kb_s_from_the_packed_lengths():
    cfg = load_config("r1_step")
    streams = downlink_streams(MOD, cfg)
    # ODOMETRY (233 B payload) + FL_VEHICLE_STATE (21 B) per pose at 100 Hz, HEARTBEAT (9 B) at 1 Hz
    assert {s.name: s.frame_bytes for s in streams} == {"ODOMETRY": 245, "FL_VEHICLE_STATE": 33, "HEARTBEAT": 21}
    assert needed_bytes_s(streams) == pytest.approx(27821.0)
    line = refusal("vehicle's downlink", streams, 57600, remedies=DOWNLINK_REMEDIES)
    assert "needs 27.82 kB/s but 57600 baud carries 5.76 kB/s" in line
    assert "control.pose_rate_hz" in line and "sensors.pose_path=mocap" in line and "faster baud" in line
    assert "115200 baud carries 11.52 kB/s" in refusal("vehicle's downlink", streams, 115200)
    assert refusal("vehicle's downlink", streams, 921600) is None
    # the uplink: FL_SNAP_FF at 100 Hz, FL_DISTURBANCE at 20 Hz, HEARTBEAT at 1 Hz: fits 57600
    up = uplink_streams(MOD, cfg, signed=False)
    assert needed_bytes_s(up) == pytest.approx(44 * 100 + 56 * 20 + 21)
    assert refusal("ground's uplink", up, 57600) is None
    assert needed_bytes_s(uplink_streams(MOD, cfg, signed=True)) > needed_bytes_s(up)


def test_the_mocap_pose_path_is_the_remedy_it_names_r1_fits_57600_baud():
    """The refusal's second remedy: with the poses on the bridge's own link the
    radio downlink carries the thrust state (33 B at 100 Hz) and a heartbeat."""
    cfg = load_config("r1_step", {"sensors": {"pose_path": "mocap"}})
    streams = downlink_streams(MOD, cfg)
    assert [s.name for s in streams] == ["FL_VEHICLE_STATE", "HEARTBEAT"]
    assert needed_bytes_s(streams) == pytest.approx(33 * 100 + 21)
    assert refusal("vehicle's downlink", streams, 57600) is None


def test_the_vehicle_refuses_r1_at_57600_baud_in_one_line(pty_pair, tmp_path):
    _, path = pty_pair
    p = run_cli(["-m", "vehicle_sil.cli", "run", "--config", "r1_step", "--link", f"serial:{path}:57600",
                 "--out", str(tmp_path / "v.tlog")])
    one_line(p, "vehicle-sil", "needs 27.82 kB/s but 57600 baud carries 5.76 kB/s", "control.pose_rate_hz",
             "sensors.pose_path=mocap", "faster baud")
