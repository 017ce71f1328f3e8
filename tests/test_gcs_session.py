"""The ground-station face end to end (issue 13): ``quadfl fly gcs_session --gcs ...`` driven by clients.

Each test starts the real front end (both processes) with its ground-station
face on ``udpout:127.0.0.1:PORT`` (a free port the client holds or binds),
drives it with a client, ends the run with SIGINT (the logs are complete) and
reads the truth from ``vehicle.tlog``. Every wait is a ``select`` on a socket
or a pipe against a wall-clock deadline (no sleeps as synchronisation); what is
asserted is what the vehicle did (SIM_TRUTH, its modes), never how long it took.

- a pymavlink client (255/190, QGroundControl's ids) checks each command's
  preconditions through the node, a command from another system, the
  parameter protocol, an interrupted mission upload, the geofence (mission and
  setpoint), the offboard setpoint timeout, landing and the automatic disarm,
  then replays the vehicle's log: 0 differences;
- with ``gcs.signing_key_file``: a client holding the key arms; an unsigned
  one and one with the wrong key are refused;
- MAVSDK (``tools/mavsdk_session.py``, the shipped script) flies the issue's session;
- MAVProxy: ``param show``, ``param set``, ``arm throttle``, take-off by
  ``long MAV_CMD_NAV_TAKEOFF``, ``long MAV_CMD_NAV_LAND``.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavcommon

import mavlink_dialect as md
from mavlink_dialect.tlog import read_tlog
from mavlink_dialect.wire import load_key

ROOT = Path(__file__).resolve().parent.parent
SPEED = "4"                 # lockstep cap: sim seconds per wall second
DEADLINE_S = 60.0           # wall time any one step may take (a loaded machine), never asserted on
ORIGIN_ALT = 488.0          # gcs.origin's altitude (defaults.yaml): a COMMAND_LONG take-off height is AMSL
DISARMED, ARMED, LAND_MODE = 3, 4, 6
PX4_LOITER = (4 << 16) | (3 << 24)


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def _start_fly(tmp_path: Path, port: int, *extra: str) -> subprocess.Popen:
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "tools.quadfl", "fly", "gcs_session", "--gcs", f"udpout:127.0.0.1:{port}",
           "--speed", SPEED, "--out", str(out), "--quiet", *extra]
    return subprocess.Popen(cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _stop_fly(proc: subprocess.Popen) -> str:
    """Ctrl-C for the front end (its children close their logs), then its output."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    return out or ""


def _truth(tlog: Path):
    tr, modes = [], []
    for _, m in read_tlog(tlog):
        ty = m.get_type()
        if ty == "SIM_TRUTH":
            tr.append((m.time_usec * 1e-6, *m.p))
        elif ty == "FL_VEHICLE_STATE":
            modes.append(int(m.mode))
    return np.array(tr), modes


class Client:
    """A ground station on a UDP socket of its own (the face sends to it), pymavlink's common dialect."""

    def __init__(self, sysid=255, compid=190, key: bytes | None = None, sock: socket.socket | None = None):
        self.sock = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if sock is None:
            self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavcommon.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
            self.mav.signing.allow_unsigned_callback = lambda mav, msg_id: True
        self.peer = None
        self.next_hb = 0.0
        self.texts: list[str] = []
        self.last: dict = {}

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def _beat(self) -> None:
        if self.peer is not None and time.monotonic() >= self.next_hb:
            self.next_hb = time.monotonic() + 0.5
            self.send(self.mav.heartbeat_encode(mavcommon.MAV_TYPE_GCS, mavcommon.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def until(self, ok, what: str, deadline_s: float = DEADLINE_S, every=None):
        """Read (and beat, and call ``every()`` each wake) until ``ok(msg)`` is true for a message: that one."""
        deadline = time.monotonic() + deadline_s
        while True:
            self._beat()
            if every is not None:
                every()
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{what}: not seen; last STATUSTEXTs {self.texts[-5:]}")
            r, _, _ = select.select([self.sock], [], [], min(left, 0.05))
            if not r:
                continue
            data, addr = self.sock.recvfrom(65536)
            if self.peer is None:
                self.peer = addr
            for m in self.mav.parse_buffer(data) or []:
                ty = m.get_type()
                self.last[ty] = m
                if ty == "STATUSTEXT":
                    self.texts.append(m.text)
                if ok(m):
                    return m

    def command(self, cmd: int, *params, sysid=1, compid=1) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(sysid, compid, cmd, 0, *p))
        return self.until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, f"ack of {cmd}").result

    def armed(self) -> bool:
        hb = self.until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, "heartbeat")
        return bool(hb.base_mode & mavcommon.MAV_MODE_FLAG_SAFETY_ARMED)


R = mavcommon
SET_MODE = R.MAV_CMD_DO_SET_MODE
CUSTOM = float(R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)


def _local_item(mav, seq, x_n, y_e, z_up):
    return mav.mission_item_int_encode(1, 1, seq, R.MAV_FRAME_LOCAL_NED, R.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                       0, 0.1, 0, math.nan, int(x_n * 1e4), int(y_e * 1e4), -z_up)


def _upload(c: Client, items, finish=True) -> int | None:
    c.send(c.mav.mission_count_encode(1, 1, len(items), 0))
    for k, it in enumerate(items):
        c.until(lambda m: m.get_type() == "MISSION_REQUEST_INT" and m.seq == k, f"request of item {k}")
        c.send(it)
        if not finish and k == 0:
            return None
    return c.until(lambda m: m.get_type() == "MISSION_ACK", "mission ack").type


def _mission_count(c: Client) -> int:
    c.send(c.mav.mission_request_list_encode(1, 1, 0))
    return c.until(lambda m: m.get_type() == "MISSION_COUNT", "mission count").count


def test_commanded_session_through_the_node(tmp_path):
    """Preconditions, foreign systems, params, an interrupted upload, the fence, the setpoint timeout, landing."""
    c = Client()
    fly = _start_fly(tmp_path, c.port)
    try:
        hb = c.until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, "the vehicle's heartbeat")
        assert (hb.get_srcComponent(), hb.type, hb.autopilot) == (1, R.MAV_TYPE_QUADROTOR, R.MAV_AUTOPILOT_PX4)
        assert not hb.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED
        # preconditions on the floor
        assert c.command(R.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == R.MAV_RESULT_DENIED        # not armed
        assert c.command(SET_MODE, CUSTOM, 6, 0) == R.MAV_RESULT_TEMPORARILY_REJECTED        # no setpoint stream
        assert c.command(SET_MODE, CUSTOM, 4, 4) == R.MAV_RESULT_DENIED                      # no mission
        assert c.command(SET_MODE, CUSTOM, 4, 5) == R.MAV_RESULT_DENIED                      # RTL: not served
        assert c.command(42424) == R.MAV_RESULT_UNSUPPORTED
        other = Client(77, 1, sock=c.sock)                    # same socket: another system, no GCS heartbeat
        other.peer = c.peer
        other.send(other.mav.command_long_encode(1, 1, R.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert c.until(lambda m: m.get_type() == "COMMAND_ACK", "ack to 77").result == R.MAV_RESULT_DENIED
        assert not c.armed()
        # parameters: a read, a refused change (read-only gain), an accepted one (the setpoint timeout: 2 s)
        c.send(c.mav.param_request_read_encode(1, 1, b"FL_K1_X", -1))
        k1 = c.until(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FL_K1_X", "FL_K1_X").param_value
        c.send(c.mav.param_set_encode(1, 1, b"FL_K1_X", k1 + 1.0, R.MAV_PARAM_TYPE_REAL32))
        assert c.until(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FL_K1_X", "k1").param_value == k1
        c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 2.0, R.MAV_PARAM_TYPE_REAL32))
        assert c.until(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "COM_OF_LOSS_T",
                       "COM_OF_LOSS_T").param_value == 2.0
        # missions: one accepted, one refused by the fence, one interrupted halfway: the first stays
        assert _upload(c, [_local_item(c.mav, 0, 0.5, 0.0, 1.5), _local_item(c.mav, 1, 0.0, 0.0, 1.5)]) == 0
        assert _upload(c, [_local_item(c.mav, 0, 9.0, 0.0, 1.5)]) == R.MAV_MISSION_INVALID_PARAM5_X
        _upload(c, [_local_item(c.mav, k, 0.2 * k, 0.0, 1.5) for k in range(3)], finish=False)
        c.until(lambda m: m.get_type() == "STATUSTEXT" and "timed out" in m.text, "the upload's timeout")
        assert _mission_count(c) == 2
        # arm, take off (NaN: MIS_TAKEOFF_ALT), forced disarm refused in the air without the magic
        assert c.command(R.MAV_CMD_COMPONENT_ARM_DISARM, 1) == R.MAV_RESULT_ACCEPTED
        assert c.armed()
        assert c.command(R.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == R.MAV_RESULT_ACCEPTED
        c.until(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.z < -1.45 and abs(m.vz) < 0.02, "1.5 m")
        assert c.command(R.MAV_CMD_COMPONENT_ARM_DISARM, 0) == R.MAV_RESULT_DENIED
        # offboard: a stream at the current point, a setpoint outside the fence and a NaN one refused
        here = lambda: c.send(c.mav.set_position_target_local_ned_encode(     # noqa: E731
            0, 1, 1, R.MAV_FRAME_LOCAL_NED, 0x09F8, 0.0, 0.0, -1.5, 0, 0, 0, 0, 0, 0, 0.0, 0))
        nxt = [0.0]

        def stream():
            if time.monotonic() >= nxt[0]:
                nxt[0] = time.monotonic() + 0.05
                here()
        c.until(lambda m: m.get_type() == "HEARTBEAT", "a beat while streaming", every=stream)
        c.send(c.mav.command_long_encode(1, 1, SET_MODE, 0, CUSTOM, 6, 0, 0, 0, 0, 0))
        ack = c.until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == SET_MODE, "offboard", every=stream)
        assert ack.result == R.MAV_RESULT_ACCEPTED
        c.send(c.mav.set_position_target_local_ned_encode(0, 1, 1, R.MAV_FRAME_LOCAL_NED, 0x09F8, 9.0, 0.0, -1.5,
                                                          0, 0, 0, 0, 0, 0, 0.0, 0))
        c.until(lambda m: m.get_type() == "STATUSTEXT" and "fence" in m.text, "fence refusal", every=stream)
        c.send(c.mav.set_position_target_local_ned_encode(0, 1, 1, R.MAV_FRAME_LOCAL_NED, 0x09F8, math.nan, 0.0,
                                                          -1.5, 0, 0, 0, 0, 0, 0, 0.0, 0))
        c.until(lambda m: m.get_type() == "STATUSTEXT" and "not a number" in m.text, "NaN refusal", every=stream)
        c.send(c.mav.set_position_target_local_ned_encode(0, 1, 1, 99, 0x09F8, 0.0, 0.0, -1.5,
                                                          0, 0, 0, 0, 0, 0, 0.0, 0))
        c.until(lambda m: m.get_type() == "STATUSTEXT" and "frame 99" in m.text, "frame refusal", every=stream)
        # the stream stops: offboard falls back to hold
        c.until(lambda m: m.get_type() == "STATUSTEXT" and "Offboard lost" in m.text, "the setpoint timeout")
        c.until(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == PX4_LOITER, "AUTO.LOITER")
        # a flood: some answered TEMPORARILY_REJECTED, none crash it
        for _ in range(60):
            c.send(c.mav.command_long_encode(1, 1, R.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0))
        c.until(lambda m: m.get_type() == "COMMAND_ACK" and m.result == R.MAV_RESULT_TEMPORARILY_REJECTED, "flood")
        for _ in range(2):           # a second of the pose clock: the bucket refills (20 commands a second)
            c.until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, "a beat after the flood")
        # land (DO_SET_MODE AUTO.LAND), detected, disarmed by the vehicle
        assert c.command(SET_MODE, CUSTOM, 4, 6) == R.MAV_RESULT_ACCEPTED
        c.until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
                and not m.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED, "disarmed after landing")
    finally:
        out = _stop_fly(fly)
    tlog = tmp_path / "run" / "vehicle.tlog"
    tr, modes = _truth(tlog)
    assert tr[:, 3].max() > 1.45, out
    assert np.abs(tr[:, 1:3]).max() < 0.05        # refused setpoints moved nothing
    assert modes[-1] == DISARMED and abs(tr[-1, 3] - tr[0, 3]) < 0.005
    # Ctrl-C is a session's end: the run folder is as complete as a flight's, its summary shown
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["figures"]["flown_s"] == pytest.approx(tr[-1, 0], abs=0.01)
    assert s["figures"]["warning"] is None, s["figures"]["warning"]     # disarmed on the floor: no limit
    assert (tmp_path / "run" / "flight.png").is_file()
    assert "flight: fl" in out and out.rstrip().endswith("quadfl: interrupted"), out
    r = subprocess.run([sys.executable, "-m", "vehicle_sil.cli", "replay", str(tlog)], cwd=ROOT, env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "identical" in r.stdout, r.stdout + r.stderr


VEL_MASK = 0x0DC7           # position, acceleration, yaw and yaw rate ignored: a velocity setpoint (yaw kept)
V_NORTH = 0.5               # m/s, the stream's velocity (NED north: world ENU y)


def test_velocity_setpoint_stream_moves_the_vehicle_at_that_velocity(tmp_path):
    """Offboard velocity setpoints: the truth moves north at the commanded speed; the stream's loss holds."""
    c = Client()
    fly = _start_fly(tmp_path, c.port)
    try:
        c.until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, "the vehicle's heartbeat")
        assert c.command(R.MAV_CMD_COMPONENT_ARM_DISARM, 1) == R.MAV_RESULT_ACCEPTED
        assert c.command(R.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == R.MAV_RESULT_ACCEPTED
        c.until(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.z < -1.45 and abs(m.vz) < 0.02, "1.5 m")
        nxt = [0.0]

        def stream():
            if time.monotonic() >= nxt[0]:
                nxt[0] = time.monotonic() + 0.05
                c.send(c.mav.set_position_target_local_ned_encode(
                    0, 1, 1, R.MAV_FRAME_LOCAL_NED, VEL_MASK, 0, 0, 0, V_NORTH, 0.0, 0.0, 0, 0, 0, 0.0, 0.0))
        c.until(lambda m: m.get_type() == "HEARTBEAT", "a beat while streaming", every=stream)
        c.send(c.mav.command_long_encode(1, 1, SET_MODE, 0, CUSTOM, 6, 0, 0, 0, 0, 0))
        ack = c.until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == SET_MODE, "offboard", every=stream)
        assert ack.result == R.MAV_RESULT_ACCEPTED
        c.until(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.x > 1.6, "1.6 m north", every=stream)
        # the stream stops: a stop, AUTO.LOITER
        c.until(lambda m: m.get_type() == "STATUSTEXT" and "Offboard lost" in m.text, "the setpoint timeout")
        c.until(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == PX4_LOITER, "AUTO.LOITER")
        c.until(lambda m: m.get_type() == "LOCAL_POSITION_NED" and abs(m.vx) < 0.01, "at rest")
        assert not any("not flown" in t for t in c.texts), c.texts
    finally:
        out = _stop_fly(fly)
    tr, _ = _truth(tmp_path / "run" / "vehicle.tlog")
    y = tr[:, 2]
    cruise = (y > 0.6) & (y < 1.5)                 # after the transition (0.25 m), before the stop
    t_c, y_c = tr[cruise, 0], y[cruise]
    v = np.polyfit(t_c, y_c, 1)[0]
    assert abs(v - V_NORTH) < 0.02, (v, out)
    assert np.abs(tr[cruise, 1]).max() < 0.05 and np.abs(tr[cruise, 3] - 1.5).max() < 0.05
    assert y.max() < 2.5                           # it stopped (inside the fence)
    print(f"velocity setpoint {V_NORTH} m/s: truth {v:.4f} m/s over y 0.6..1.5 m")
    r = subprocess.run([sys.executable, "-m", "vehicle_sil.cli", "replay", str(tmp_path / "run" / "vehicle.tlog")],
                       cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0 and "identical" in r.stdout, r.stdout + r.stderr


def test_signed_ground_station_link(tmp_path):
    """With gcs.signing_key_file: the key's holder arms; unsigned and wrong-key clients cannot."""
    keyfile = tmp_path / "gcs.key"
    keyfile.write_text("a passphrase only the ground station knows\n")
    key = load_key(keyfile)
    good = Client(key=key)
    fly = _start_fly(tmp_path, good.port, "--set", f"gcs.signing_key_file={keyfile}")
    try:
        hb = good.until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, "heartbeat")
        assert hb.get_signed()                                   # telemetry goes out signed
        plain = Client(sock=good.sock)
        plain.peer = good.peer
        plain.send(plain.mav.command_long_encode(1, 1, R.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert good.until(lambda m: m.get_type() == "COMMAND_ACK", "unsigned ack").result == R.MAV_RESULT_DENIED
        wrong = Client(key=bytes(32), sock=good.sock)
        wrong.peer = good.peer
        wrong.send(wrong.mav.command_long_encode(1, 1, R.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert good.until(lambda m: m.get_type() == "COMMAND_ACK", "wrong-key ack").result == R.MAV_RESULT_DENIED
        assert not good.armed()
        assert good.command(R.MAV_CMD_COMPONENT_ARM_DISARM, 1) == R.MAV_RESULT_ACCEPTED
        assert good.armed()
        assert good.command(R.MAV_CMD_COMPONENT_ARM_DISARM, 0) == R.MAV_RESULT_ACCEPTED
    finally:
        fly_out = _stop_fly(fly)
    import json
    stats = tmp_path / "run" / "offboard_stats.json"
    assert stats.exists(), f"the ground wrote no stats; quadfl said:\n{fly_out}"
    seen = json.loads(stats.read_text())
    assert "gcs" in seen, f"{seen}; quadfl said:\n{fly_out}"
    st = seen["gcs"]
    assert st["counts"]["unsigned_refused"] >= 2
    assert st["rejected_signed"]["unsigned"] >= 1 and st["rejected_signed"]["bad_signature"] >= 1


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(importlib.util.find_spec("mavsdk") is None, reason="mavsdk is not installed (test extra)")
def test_mavsdk_session(tmp_path):
    """tools/mavsdk_session.py: params, arm, take off to 1.5 m, a 1 m offboard square, a 3-waypoint mission, land."""
    port = _free_port()
    fly = _start_fly(tmp_path, port)
    try:
        # a generous guard on each step (wall time): on a loaded machine the pair flies slower
        r = subprocess.run([sys.executable, "-m", "tools.mavsdk_session", f"udpin://127.0.0.1:{port}",
                            "--timeout", str(3 * DEADLINE_S)], cwd=ROOT,
                           env=_env(), capture_output=True, text=True, timeout=600)
    finally:
        out = _stop_fly(fly)
    said = [ln for ln in (r.stdout + r.stderr).splitlines() if "mavsdk_session" in ln or "Warn" in ln]
    assert r.returncode == 0 and "mavsdk_session: done" in r.stdout, "\n".join(said[-30:]) + out[-2000:]
    tr, modes = _truth(tmp_path / "run" / "vehicle.tlog")
    assert 1.45 < tr[:, 3].max() < 1.6
    for n, e in [(1, 0), (1, 1), (0, 1), (0, 0), (0.5, 0.5)]:       # the square's corners, the mission's point
        d = np.sqrt((tr[:, 1] - e) ** 2 + (tr[:, 2] - n) ** 2 + (tr[:, 3] - 1.5) ** 2)
        assert d.min() < 0.1, (n, e, d.min())
    assert ARMED in modes and modes[-1] == DISARMED
    assert abs(tr[-1, 3] - tr[0, 3]) < 0.005                          # back on the floor, at rest


def _mavproxy_cmd() -> list[str]:
    script = Path(sys.executable).parent / "mavproxy.py"
    return [sys.executable, str(script)] if script.is_file() else [sys.executable, "-m", "MAVProxy.mavproxy"]


@pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy is not installed")
def test_mavproxy_params_arm_takeoff_land(tmp_path):
    """MAVProxy: param show, param set, arm throttle, long MAV_CMD_NAV_TAKEOFF, long MAV_CMD_NAV_LAND; disarmed at the end."""
    home = tmp_path / "home"
    home.mkdir()
    env = dict(_env(), HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"), XDG_CACHE_HOME=str(home / ".cache"))
    env.pop("MAVLINK_DIALECT", None)
    port = _free_port()
    mpx = subprocess.Popen(_mavproxy_cmd() + [f"--master=udpin:127.0.0.1:{port}", "--no-state",
                                              f"--state-basedir={tmp_path}", "--nowait"],
                           cwd=tmp_path, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, start_new_session=True)
    text = [""]

    def wait_for(needle: str, deadline_s: float = DEADLINE_S, count: int = 1) -> None:
        deadline = time.monotonic() + deadline_s
        while text[0].count(needle) < count:
            left = deadline - time.monotonic()
            assert left > 0 and mpx.poll() is None, f"MAVProxy never printed {needle!r}:\n{text[0][-3000:]}"
            r, _, _ = select.select([mpx.stdout], [], [], left)
            if r:
                text[0] += os.read(mpx.stdout.fileno(), 65536).decode(errors="replace")

    def say(cmd: str) -> None:
        mpx.stdin.write((cmd + "\n").encode())
        mpx.stdin.flush()

    fly = None
    fly_out = ""
    try:
        fly = _start_fly(tmp_path, port)
        wait_for("Detected vehicle 1:1")
        wait_for("Received 4")                       # the parameter list (MAVProxy prints "Received N parameters")
        say("param show MIS_TAKEOFF_ALT")
        wait_for("MIS_TAKEOFF_ALT")
        say("param set MPC_XY_CRUISE 0.8")          # MAVProxy queues a set and prints nothing for it:
        for k in range(1, 21):                      # fetch (it prints a fetched value) until the set is in
            say("param fetch MPC_XY_CRUISE")
            wait_for("MPC_XY_CRUISE = ", count=k)
            if "MPC_XY_CRUISE = 0.8" in text[0]:
                break
        assert "MPC_XY_CRUISE = 0.8" in text[0], text[0][-2000:]
        say("arm throttle")
        wait_for("ARMED")
        say(f"long MAV_CMD_NAV_TAKEOFF 0 0 0 0 0 0 {ORIGIN_ALT + 1.0}")
        wait_for("take-off done")                    # the vehicle's STATUSTEXT, forwarded by the ground
        say("long MAV_CMD_NAV_LAND 0 0 0 0 0 0 0")   # (its "mode LAND" goes to a land command wanting floats)
        wait_for("landed: disarmed")
    finally:
        if fly is not None:
            fly_out = _stop_fly(fly)
        if mpx.poll() is None:
            os.killpg(mpx.pid, signal.SIGTERM)
            try:
                mpx.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(mpx.pid, signal.SIGKILL)
                mpx.wait()
    tr, modes = _truth(tmp_path / "run" / "vehicle.tlog")
    assert 0.95 < tr[:, 3].max() < 1.1
    assert LAND_MODE in modes and modes[-1] == DISARMED
    import json
    stats = tmp_path / "run" / "offboard_stats.json"
    assert stats.exists(), f"the ground wrote no stats; quadfl said:\n{fly_out}"
    seen = json.loads(stats.read_text())
    assert "gcs" in seen, f"{seen}; quadfl said:\n{fly_out}"
    cfg_seen = seen["gcs"]["counts"]
    assert cfg_seen["param_sets"] >= 1
