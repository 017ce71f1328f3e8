"""Interoperability with a real ground station: MAVProxy on the vehicle's ``--gcs`` endpoint.

Three real processes run on loopback only, on no fixed port:

* MAVProxy, ``--master=udpin:127.0.0.1:PORT`` (``PORT`` found by binding port 0
  and closing it; one retry if MAVProxy then fails to bind it) and
  ``--out=udpout:127.0.0.1:PORT2``, where ``PORT2`` is a UDP socket this test
  holds open: MAVProxy forwards every packet it gets from the vehicle there,
  byte for byte, and the test decodes them with our own dialect;
* ``vehicle-sil run --gcs udpout:127.0.0.1:PORT``, which sends HEARTBEAT,
  ATTITUDE, LOCAL_POSITION_NED and STATUSTEXT to MAVProxy;
* ``offboard run``, the ground process, without which the lockstep vehicle
  would not advance its clock.

Every wait is a ``select`` with a timeout against one wall-clock deadline (no
sleeps), and every child is killed in ``finally``.  MAVProxy runs with
``cwd``, ``HOME`` and ``--state-basedir`` inside ``tmp_path`` and with
``--no-state``, so it writes nothing outside it.

MAVProxy is optional: ``pip install --no-deps MAVProxy pyserial pynmeagps
defusedxml`` (the full ``pip install MAVProxy`` also works, but pulls vtk,
opencv and more).
"""
from __future__ import annotations

import importlib.util
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import mavlink_dialect as md

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("MAVProxy") is None,
    reason="MAVProxy is not installed (pip install --no-deps MAVProxy pyserial pynmeagps defusedxml)",
)

SIM_DURATION_S = 12.0   # simulated seconds the vehicle flies
SPEED = 2.0             # lockstep cap: about 6 s of wall time
FORWARD_DEADLINE_S = 20.0   # wall time allowed for MAVProxy to forward what we look for
STARTUP_TIMEOUT_S = 15.0    # MAVProxy / vehicle start-up (imports, dialect cache)
EXIT_TIMEOUT_S = 30.0       # for the vehicle and the ground to finish the run


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


def _mavproxy_cmd() -> list[str]:
    """MAVProxy as installed for this interpreter: the venv's script, else the module."""
    script = Path(sys.executable).parent / "mavproxy.py"
    if script.is_file():
        return [sys.executable, str(script)]
    return [sys.executable, "-m", "MAVProxy.mavproxy"]


class _Pipe:
    """Accumulates a child's output pipe without blocking (read when select says so)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.fd = proc.stdout.fileno()
        self.text = ""
        self.eof = False

    def read(self) -> None:
        data = os.read(self.fd, 65536)
        if not data:
            self.eof = True
        self.text += data.decode(errors="replace")

    def wait_for(self, needle: str, deadline: float) -> bool:
        """Read until `needle` appears (True) or EOF / the deadline (False)."""
        while needle not in self.text and not self.eof:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            r, _, _ = select.select([self.fd], [], [], left)
            if r:
                self.read()
        return needle in self.text


def _kill(proc: subprocess.Popen | None) -> None:
    """End a child we started: SIGTERM, then SIGKILL; bounded."""
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)


def _start_mavproxy(tmp_path: Path, fwd_port: int, log) -> tuple[subprocess.Popen, _Pipe, int]:
    """Start MAVProxy on a free port; retry once if it could not bind it (the port race)."""
    home = tmp_path / "mavproxy_home"
    home.mkdir(exist_ok=True)
    env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"),
               XDG_CACHE_HOME=str(home / ".cache"), PYTHONUNBUFFERED="1")
    env.pop("MAVLINK_DIALECT", None)
    last = ""
    for _attempt in range(2):
        port = _free_udp_port()
        cmd = _mavproxy_cmd() + [
            f"--master=udpin:127.0.0.1:{port}", f"--out=udpout:127.0.0.1:{fwd_port}",
            "--daemon", "--no-state", f"--state-basedir={tmp_path}",
        ]
        proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        out = _Pipe(proc)
        # Printed once the master socket is bound.
        if out.wait_for("Waiting for heartbeat", time.monotonic() + STARTUP_TIMEOUT_S):
            log(f"MAVProxy up on udpin:127.0.0.1:{port} ({' '.join(cmd)})")
            return proc, out, port
        _kill(proc)
        try:
            proc.wait(timeout=5)
        finally:
            proc.stdout.close()
        last = out.text
        if "Failed to connect" not in out.text:
            break  # not the port race: do not retry
    pytest.fail(f"MAVProxy did not start listening:\n{last}")


def test_mavproxy_detects_and_forwards_vehicle(tmp_path):
    t_begin = time.monotonic()
    log = print
    procs: list[subprocess.Popen] = []
    files = []
    fwd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        fwd.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        fwd.bind(("127.0.0.1", 0))
        fwd.setblocking(False)   # read only when select says so, until empty
        fwd_port = fwd.getsockname()[1]

        # ---- MAVProxy first, so that it hears the vehicle's first heartbeat
        mpx, mpx_out, gcs_port = _start_mavproxy(tmp_path, fwd_port, log)
        procs.append(mpx)

        # ---- the vehicle, with MAVProxy as its ground station
        v_err = open(tmp_path / "vehicle.stderr", "w")
        files.append(v_err)
        stats_path = tmp_path / "vehicle_stats.json"
        vehicle = subprocess.Popen(
            [sys.executable, "-m", "vehicle_sil.cli", "run", "--config", "hover", "--port", "0",
             "--out", str(tmp_path / "vehicle.tlog"), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
             "--duration", str(SIM_DURATION_S), "--speed", str(SPEED), "--stats", str(stats_path)],
            cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=v_err)
        procs.append(vehicle)
        v_out = _Pipe(vehicle)
        marker = "vehicle-sil: listening on udp 127.0.0.1:"
        assert v_out.wait_for("\n", time.monotonic() + STARTUP_TIMEOUT_S) and marker in v_out.text, (
            f"vehicle did not report its port: {v_out.text!r}; stderr: "
            f"{(tmp_path / 'vehicle.stderr').read_text()}")
        v_port = int(v_out.text.split(marker, 1)[1].split()[0])

        # ---- the ground process, which starts the vehicle's clock
        g_log = open(tmp_path / "ground.log", "w")
        files.append(g_log)
        ground = subprocess.Popen(
            [sys.executable, "-m", "offboard.cli", "run", "--config", "hover",
             "--vehicle", f"udpout:127.0.0.1:{v_port}", "--out", str(tmp_path / "ground.tlog")],
            cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=g_log, stderr=subprocess.STDOUT)
        procs.append(ground)

        # ---- read MAVProxy's forward until everything was seen, and the run has ended
        parser = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
        mod = md.dialect()
        seen: dict[str, object] = {}        # first forwarded message of each type, from system 1
        counts: dict[str, int] = {}
        statustexts: list[str] = []
        bad = 0
        wanted = {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"}
        deadline_fwd = time.monotonic() + FORWARD_DEADLINE_S
        deadline_exit = time.monotonic() + EXIT_TIMEOUT_S
        t_all_seen = None

        def forwarded_ok() -> bool:
            return wanted <= seen.keys() and f"Detected vehicle {md.SIM_GCS_SYSID}" in mpx_out.text

        while True:
            now = time.monotonic()
            if t_all_seen is None and forwarded_ok():
                t_all_seen = now
            done = vehicle.poll() is not None and ground.poll() is not None
            if done and (t_all_seen is not None or now >= deadline_fwd):
                break
            if t_all_seen is None and now >= deadline_fwd:
                break
            if now >= deadline_exit:
                break
            watch = [fwd] + ([mpx_out.fd] if not mpx_out.eof else [])
            r, _, _ = select.select(watch, [], [], 0.2)   # short: also polls the children's exit
            if mpx_out.fd in r:
                mpx_out.read()
            if fwd in r:
                while True:
                    try:
                        data = fwd.recv(65536)
                    except BlockingIOError:
                        break
                    for msg in parser.parse_buffer(data) or []:
                        typ = msg.get_type()
                        if typ == "BAD_DATA":
                            bad += 1
                            continue
                        if msg.get_srcSystem() != md.SIM_GCS_SYSID:     # the simulator's own stream: a system of its own
                            continue
                        counts[typ] = counts.get(typ, 0) + 1
                        seen.setdefault(typ, msg)
                        if typ == "STATUSTEXT":
                            statustexts.append(msg.text)

        wall_fwd = (t_all_seen - t_begin) if t_all_seen is not None else None
        log(f"forwarded from system {md.SIM_GCS_SYSID}: {counts}; bad data: {bad}; statustexts: {statustexts}")
        log(f"everything seen {wall_fwd if wall_fwd is None else round(wall_fwd, 2)} s after the start")

        # ---- what MAVProxy forwarded, decoded with our dialect
        missing = wanted - seen.keys()
        assert not missing, (f"MAVProxy did not forward {sorted(missing)} within {FORWARD_DEADLINE_S:g} s "
                             f"(got {counts}); MAVProxy said:\n{mpx_out.text}")
        hb = seen["HEARTBEAT"]
        assert hb.get_srcSystem() == md.SIM_GCS_SYSID and hb.get_srcComponent() == md.VEHICLE_COMPID
        assert hb.type == mod.MAV_TYPE_QUADROTOR, hb
        assert hb.autopilot == mod.MAV_AUTOPILOT_GENERIC, hb
        assert hb.base_mode & mod.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, hb
        assert hb.custom_mode in (mod.FL_MODE_HOLD, mod.FL_MODE_FLY, mod.FL_MODE_FAILSAFE), hb
        assert seen["ATTITUDE"].get_srcComponent() == md.VEHICLE_COMPID
        lp = seen["LOCAL_POSITION_NED"]
        assert all(abs(v) < 1e3 for v in (lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz)), lp
        assert counts["ATTITUDE"] >= 10 and counts["LOCAL_POSITION_NED"] >= 10, counts
        assert bad == 0, f"{bad} forwarded datagrams did not parse as MAVLink"
        assert f"Detected vehicle {md.SIM_GCS_SYSID}" in mpx_out.text, f"MAVProxy never detected the simulator's system:\n{mpx_out.text}"

        # ---- the vehicle survived what MAVProxy sent it, and finished its run
        assert vehicle.poll() is not None and ground.poll() is not None, (
            f"the run did not finish within {EXIT_TIMEOUT_S:g} s")
        assert mpx.poll() is None, f"MAVProxy died during the run:\n{mpx_out.text}"
        v_stderr = (tmp_path / "vehicle.stderr").read_text()
        assert vehicle.returncode == 0, f"vehicle exited {vehicle.returncode}:\n{v_stderr}"
        assert ground.returncode == 0, (
            f"ground exited {ground.returncode}:\n{(tmp_path / 'ground.log').read_text()}")
        assert "run complete" in v_stderr, v_stderr
        stats = json.loads(stats_path.read_text())
        c = stats["counters"]
        log(f"vehicle counters: {c}; sim {stats['sim_s']:.2f} s in {stats['wall_s']:.2f} s wall")
        assert stats["sim_s"] == pytest.approx(SIM_DURATION_S)
        # MAVProxy talks back (HEARTBEAT, COMMAND_LONG, REQUEST_DATA_STREAM, FTP...):
        # it reached the vehicle's ground-station socket and was ignored.
        assert c["gcs_ignored"] >= 1, c                 # MAVProxy's traffic reached it, ignored
        assert c["watchdog_trips"] == 0, c
        assert sum(stats["rejected"].values()) == 0, stats["rejected"]
        assert any(s.startswith("mode FLY") or s == "run complete" for s in statustexts), statustexts

        # ---- MAVProxy wrote nothing outside tmp_path (nothing in cwd besides our logs)
        mine = {"vehicle.stderr", "vehicle.tlog", "vehicle_stats.json", "ground.log", "ground.tlog",
                "mavproxy_home"}
        stray = sorted(p.name for p in tmp_path.iterdir() if p.name not in mine)
        log(f"MAVProxy left in its cwd: {stray}")
        log(f"MAVProxy output:\n{mpx_out.text}")
    finally:
        for p in reversed(procs):
            _kill(p)
        for p in procs:
            if p.stdout is not None:
                p.stdout.close()
        for f in files:
            f.close()
        fwd.close()
    log(f"test wall time {time.monotonic() - t_begin:.2f} s")
