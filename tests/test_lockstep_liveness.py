"""Lockstep tells a dead peer from a slow one.

Time waits: a process starved of CPU or paused changes nothing about a
lockstep flight; only a dead one ends or degrades it. The wall-clock limits
are set tiny here (50 ms watchdog, 100 ms hello and vehicle-gone timeouts), so
any of them firing on a merely slow peer would show as a failsafe, a refused
start or a truncated flight, and as SIM_TRUTH that differs from the flight
flown alone."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from mavlink_dialect.tlog import read_tlog
from tools.flight import fly
from tools.procnet import udp_peer_alive

TINY = {"duration": 3.0,
        "vehicle_process": {"watchdog_s": 0.05, "hello_timeout_s": 0.1},
        "ground": {"vehicle_gone_s": 0.1, "hello_timeout_s": 0.1}}


def _truth(run: Path) -> list[bytes]:
    return [bytes(m.get_msgbuf()) for _, m in read_tlog(run / "vehicle.tlog") if m.get_type() == "SIM_TRUTH"]


def _pid_of(module: str, out: Path, stop: threading.Event) -> int | None:
    """The pid of the flight's process running ``module`` with ``out`` in its command line."""
    key = str(out).encode()
    while not stop.is_set():
        for d in os.listdir("/proc"):
            if not d.isdigit():
                continue
            try:
                with open(f"/proc/{d}/cmdline", "rb") as f:
                    cmd = f.read()
            except OSError:
                continue
            if module.encode() in cmd and key in cmd:
                return int(d)
        stop.wait(0.01)
    return None


def _pause_mid_flight(module: str, out: Path, pause_s: float, done: threading.Event, paused: list) -> None:
    """SIGSTOP the flight's ``module`` process once its ground log shows poses, for ``pause_s``."""
    pid = _pid_of(module, out, done)
    log = out / "offboard.tlog"
    while pid is not None and not done.is_set():
        if log.exists() and log.stat().st_size > 20_000:     # poses are flowing: it is in the air
            os.kill(pid, signal.SIGSTOP)
            for _ in range(1000):                                 # until the kernel shows it stopped
                with open(f"/proc/{pid}/stat") as f:
                    state = f.read().rsplit(")", 1)[1].split()[0]
                if state == "T":
                    break
                done.wait(0.001)
            paused.append(state)
            time.sleep(pause_s)                                   # the fault injected: a pause this long
            os.kill(pid, signal.SIGCONT)
            return
        done.wait(0.005)


def test_four_lockstep_flights_at_once_fly_as_they_fly_alone(tmp_path):
    """Four lockstep flights started at once on two cores, with two CPU
    burners beside them; in one the ground is paused 1 s mid-flight, in
    another the vehicle. Each gives byte for byte the SIM_TRUTH it gives alone,
    and no watchdog fired."""
    flights = [("r1_step", 1, None), ("r1_step", 2, "offboard.cli"), ("hover", 3, "vehicle_sil.cli"),
               ("r1_step", 4, None)]
    alone = {}
    alone_link = {}
    for sc, seed, _ in flights:
        out = tmp_path / f"alone-{sc}-{seed}"
        alone_link[(sc, seed)] = fly(sc, out, overrides={**TINY, "seed": seed}, quiet=True, plot=False)["figures"]["link"]
        alone[(sc, seed)] = _truth(out)
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    results: dict = {}
    errors: list = []
    done = threading.Event()
    paused: list = []
    try:
        def one(sc, seed, out):
            try:
                # a speed cap keeps the paused flights in the air long enough to pause them
                results[(sc, seed)] = fly(sc, out, overrides={**TINY, "seed": seed}, quiet=True, plot=False,
                                          speed=3.0 if seed in (2, 3) else None)
            except Exception as e:          # noqa: BLE001 - reported below, with the flight's name
                errors.append(f"{sc} seed {seed}: {e}")
        threads = []
        for sc, seed, pause in flights:
            out = tmp_path / f"together-{sc}-{seed}"
            threads.append(threading.Thread(target=one, args=(sc, seed, out)))
            if pause is not None:
                threads.append(threading.Thread(target=_pause_mid_flight,
                                                args=(pause, out, 1.0, done, paused), daemon=True))
        for t in threads:
            t.start()
        for t in threads:
            if t.daemon:
                continue
            t.join(timeout=300)
    finally:
        done.set()
        for b in burners:
            b.kill()
            b.wait()
    assert not errors, errors
    assert paused == ["T", "T"], paused                 # both pauses happened, mid-flight
    for sc, seed, _ in flights:
        s = results[(sc, seed)]
        assert s["run"]["vehicle"]["counters"]["watchdog_trips"] == 0
        assert s["run"]["vehicle"]["counters"]["mode_changes"] == 1          # HOLD -> FLY, nothing else
        together = _truth(tmp_path / f"together-{sc}-{seed}")
        assert len(together) == 1500
        assert together == alone[(sc, seed)], f"{sc} seed {seed} flew differently when starved"
        # and the link's counts too (a sweep's table): the answers to the last poses, which
        # arrive after the end, are waited for, not counted as the wall clock had it
        assert s["figures"]["link"] == alone_link[(sc, seed)], f"{sc} seed {seed}"


def test_udp_peer_alive_sees_a_socket_close():
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    addr = s.getsockname()
    assert udp_peer_alive(addr) is True
    s.close()
    assert udp_peer_alive(addr) is False
    assert udp_peer_alive(("192.0.2.1", addr[1])) is None      # another host: cannot be seen


def test_a_zero_uplink_latency_does_not_wait_for_an_answer_to_a_pose_not_yet_sent(tmp_path, capsys):
    """L_up = 0 with L_down > 0 (and on the mocap path): the answer fell due in
    the tick its pose left, and lockstep waited for it before sending the pose,
    until the backstop (600 s; found by a sweep). With the backstop cut to 3 s a
    hang shows as a watchdog trip. The answer acts one tick after the pose
    reached the ground, as with both latencies 0."""
    for name, over, lag_us in (("downlink", {}, 10_000 + 2_000),
                               ("mocap", {"sensors": {"pose_path": "mocap"}}, 6_000 + 2_000)):
        out = tmp_path / name
        fly("r1_step", out, overrides={**over, "duration": 1.0, "link": {"uplink_latency_ms": 0.0},
                                       "vehicle_process": {"peer_alive_backstop_s": 3.0}}, quiet=True, plot=False)
        import json
        v = json.loads((out / "vehicle_stats.json").read_text())
        assert v["counters"]["watchdog_trips"] == 0, v["counters"]
        lags = {t - m.time_usec for t, m in read_tlog(out / "vehicle.tlog") if m.get_type() == "FL_SNAP_FF"}
        assert lags == {lag_us}, (name, lags)
    # one second ends before R1's step: the summary says so (it was an internal error)
    from tools.flight import print_summary
    capsys.readouterr()
    print_summary(out, json.loads((out / "summary.json").read_text()))
    assert "step response: none, the flight ended before the step" in capsys.readouterr().out


def test_the_ground_collects_before_its_hello_not_as_the_vehicle_starts(tmp_path, monkeypatch):
    """The vehicle's loop starts as the handshake ends: a collection of the ground's
    heap then (26-83 ms measured with the learner's kernels loaded) held the
    flight's first answers. The ground freezes its heap before it says hello."""
    import gc

    from configs.schema import load_config
    from offboard.node import GroundNode
    from tools.cli import open_link

    import socket
    cfg = load_config("r3_weave", {"strategy": "fl+issgpr"})
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)     # a free port for the vehicle's place
    vehicle.bind(("127.0.0.1", 0))
    addr = vehicle.getsockname()
    link = open_link(f"udpout:127.0.0.1:{addr[1]}", "--vehicle", cfg, listen=False)
    seen = []

    class Stop(Exception):
        pass

    def handshake(self):
        seen.append(gc.get_freeze_count())
        raise Stop

    monkeypatch.setattr(GroundNode, "handshake", handshake)
    frozen = gc.get_freeze_count()
    try:
        node = GroundNode(cfg, link, addr, str(tmp_path / "offboard.tlog"))
        try:
            node.run()
        except Stop:
            pass
    finally:
        link.close()
        vehicle.close()
        if not frozen:
            gc.unfreeze()
    assert seen and seen[0] > 10_000


def test_a_pose_that_comes_with_the_vehicles_hello_is_answered(tmp_path):
    """The vehicle's clock starts as it answers the ground's hello, and over a
    fixed-delay downlink its first pose goes at once (vehicle_sil.node
    ._early_downlink_end): the ground may read it in the same drain as the
    hello. Its handshake returned on the hello and dropped the rest, and the
    vehicle then waited for that answer until the backstop (seen in
    tests/test_sweep.py, a 240 s timeout). Here everything the vehicle says,
    its goodbye included, is in the ground's socket before it reads any."""
    import socket

    import mavlink_dialect as md
    from configs.schema import load_config, shared_hash
    from mavlink_dialect.fastpath import Packer
    from offboard.node import GroundNode
    from tools.cli import open_link

    cfg = load_config("r1_step", {"duration": 1.0})
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    addr = vehicle.getsockname()
    link = open_link(f"udpout:127.0.0.1:{addr[1]}", "--vehicle", cfg, listen=False)
    m, mav = md.dialect(), md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    hb = m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_GENERIC, 0, 0, m.MAV_STATE_STANDBY, 3)
    hello = m.MAVLink_fl_hello_message(md.DIALECT_HASH, shared_hash(cfg), 1, m.FL_ROLE_VEHICLE)
    p = Packer(mav)
    cov = [0.0] * 21
    pose = (p.fl_vehicle_state(0, 9.81, 0.0, 9.81, 0)
            + p.odometry(0, m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_LOCAL_NED, 0.0, 0.0, -1.0, (1.0, 0.0, 0.0, 0.0),
                         0.0, 0.0, 0.0, 0.0, 0.0, 0.0, cov, cov, 0, m.MAV_ESTIMATOR_TYPE_MOCAP, 100))
    bye = m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_GENERIC, 0, 0, m.MAV_STATE_POWEROFF, 3)
    ground_port = link.local_address()[1]
    for buf in (md.pack(hb, mav) + md.pack(hello, mav), pose, md.pack(bye, mav)):
        vehicle.sendto(buf, ("127.0.0.1", ground_port))
    try:
        node = GroundNode(cfg, link, addr, str(tmp_path / "offboard.tlog"))
        assert node.run() == 0
    finally:
        link.close()
    vehicle.setblocking(False)
    got = []
    while True:
        try:
            got.append(vehicle.recv(65536))
        except BlockingIOError:
            break
    vehicle.close()
    assert node.counts["poses"] == 1 and node.counts["replies"] == 1, node.counts
    from mavlink_dialect.wire import Receiver
    rx = Receiver(md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID), md.GROUND_SYSID)
    answers = [x for d in got for x in rx.decode_datagram(d) if x.get_type() == "FL_SNAP_FF"]
    assert [a.time_usec for a in answers] == [0]
