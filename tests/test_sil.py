"""The two processes flying together over UDP on 127.0.0.1, as a user runs them."""
import json
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mavlink_dialect as md
from mavlink_dialect import register_with_mavutil
from mavlink_dialect.tlog import read_tlog
from tools.flight import fly
from tools.report import load_truth

PY = sys.executable


def truth_records(path: Path) -> list[bytes]:
    return [m.get_msgbuf() for _, m in read_tlog(path) if m.get_type() == "SIM_TRUTH"]


@pytest.fixture(scope="module")
def r1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("r1")
    summary = fly("r1_step", out, quiet=True, plot=True)
    return out, summary


def test_r1_lockstep_holds_the_straight_line(r1_run):
    """Issue 2: with 10 ms links each way and the default sensor noise, the
    vehicle (SIM_TRUTH) stays within 10 mm of the line in x and z, ends within
    1 cm of y = 3 m and within 0.02 rad of the yaw target."""
    out, s = r1_run
    tr = load_truth(out / "vehicle.tlog")
    assert tr.t[-1] >= 6.99
    assert np.abs(tr.p_w[:, 0]).max() < 0.010
    assert np.abs(tr.p_w[:, 2]).max() < 0.010
    assert abs(tr.p_w[-1, 1] - 3.0) < 0.010
    yaw_err = (tr.yaw[-1] - 3.1316 + np.pi) % (2 * np.pi) - np.pi
    assert abs(yaw_err) < 0.02
    # it did move: the step was flown, with the overshoot of the linear response
    assert tr.p_w[:, 1].max() > 3.1
    st = s["figures"]["step"]
    assert st["max_cross_track_m"] < 0.010 and st["max_vertical_dev_m"] < 0.010


def test_run_folder_is_complete(r1_run):
    out, s = r1_run
    for name in ("vehicle.tlog", "offboard.tlog", "config.yaml", "summary.json", "flight.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    prov = summary["provenance"]
    assert prov["numpy"] and prov["pymavlink"] and prov["python"]
    assert summary["run"]["clock"] == "lockstep" and summary["run"]["seed"] == 1
    assert summary["run"]["speed_sim_per_wall"] > 1.0
    # every pose answered, nothing rejected on a clean link
    c = summary["run"]["vehicle"]["counters"]
    assert sum(summary["run"]["vehicle"]["rejected"].values()) == 0
    assert sum(summary["run"]["ground"]["rejected"].values()) == 0
    # poses every 10 ms from t = 0; an answer lands 20 ms (two 10 ms links) after its pose,
    # so the answers of the poses at 6.98 and 6.99 s would land after the 7 s run
    assert c["poses_sent"] == 700
    assert c["snap_accepted"] == 698
    # the pose at 6.99 s would reach the ground at 7.00 s, when the run has ended
    assert summary["run"]["ground"]["counts"]["poses"] == 699


def test_logs_open_in_pymavlink_reader(r1_run):
    """The tlogs are standard: pymavlink's own reader decodes our dialect."""
    from pymavlink import mavutil
    out, _ = r1_run
    register_with_mavutil()
    types = {}
    for name in ("vehicle.tlog", "offboard.tlog"):
        mlog = mavutil.mavlink_connection(str(out / name))
        seen = set()
        while True:
            m = mlog.recv_match()
            if m is None:
                break
            seen.add(m.get_type())
        types[name] = seen
    assert {"SIM_TRUTH", "ODOMETRY", "FL_VEHICLE_STATE", "FL_SNAP_FF", "FL_DISTURBANCE",
            "HEARTBEAT"} <= types["vehicle.tlog"]
    assert {"ODOMETRY", "FL_VEHICLE_STATE", "FL_SNAP_FF", "FL_DISTURBANCE",
            "POSITION_TARGET_LOCAL_NED"} <= types["offboard.tlog"]


def test_reference_and_truth_share_the_vehicle_clock(r1_run):
    """POSITION_TARGET_LOCAL_NED's time_boot_ms is the pose's time: the step
    appears in the ground's log at the scenario's step time."""
    from tools.report import load_target
    out, _ = r1_run
    tg = load_target(out / "offboard.tlog")
    first = tg.t[np.argmax(tg.p_w[:, 1] > 1.5)]
    assert first == pytest.approx(1.0, abs=1e-9)


def test_lockstep_is_deterministic(tmp_path):
    """Two runs with one seed give identical SIM_TRUTH, bit for bit."""
    over = {"duration": 2.5, "trajectory": {"at": 0.5}}
    fly("r1_step", tmp_path / "a", overrides=over, quiet=True, plot=False)
    fly("r1_step", tmp_path / "b", overrides=over, quiet=True, plot=False)
    a = truth_records(tmp_path / "a" / "vehicle.tlog")
    b = truth_records(tmp_path / "b" / "vehicle.tlog")
    assert len(a) == 1250                        # 2.5 s at 500 Hz
    assert a == b
    # and a different seed changes the (noisy) flight
    fly("r1_step", tmp_path / "c", overrides={**over, "seed": 2}, quiet=True, plot=False)
    assert truth_records(tmp_path / "c" / "vehicle.tlog") != a


# ------------------------------------------------------------- bad input ---

def run_cli(args, timeout=60):
    p = subprocess.run([PY, *args], capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


PROGRESS = ("offboard: waiting for the vehicle at udp ",)      # said before any error, by design


def assert_one_line_error(code, err, *words):
    """One error line (besides the ground's 'waiting for' line), naming ``words``."""
    assert code != 0
    assert "Traceback" not in err
    lines = [l for l in err.strip().splitlines() if l.strip() and not l.startswith(PROGRESS)]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], lines[0]


def test_unknown_scenario(tmp_path):
    code, _, err = run_cli(["-m", "tools.quadfl", "fly", "no_such_scenario", "--out", str(tmp_path)])
    assert_one_line_error(code, err, "unknown scenario", "no_such_scenario", "r1_step")


@pytest.mark.parametrize("body, words", [
    ("duration: 7\nbogus: 1\n", ["unknown config key 'bogus'"]),
    ("control:\n  k3: -5\n", ["control.k3", "out of range"]),
    ("plant: helicopter\n", ["plant", "helicopter"]),
    ("trajectory:\n  start: [0, 0]\n", ["trajectory.start", "4"]),
    ("duration: [7\n", ["not valid YAML"]),
])
def test_bad_scenario_file(tmp_path, body, words):
    f = tmp_path / "s.yaml"
    f.write_text(body)
    for args in (["-m", "tools.quadfl", "fly", str(f), "--out", str(tmp_path / "o")],
                 ["-m", "vehicle_sil.cli", "run", "--config", str(f), "--port", "0", "--out", str(tmp_path / "v.tlog")],
                 ["-m", "offboard.cli", "run", "--config", str(f), "--vehicle", "udpout:127.0.0.1:9", "--out", str(tmp_path / "g.tlog")]):
        code, _, err = run_cli(args)
        assert_one_line_error(code, err, *words)


def test_port_in_use(tmp_path):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        code, _, err = run_cli(["-m", "vehicle_sil.cli", "run", "--config", "hover", "--port", str(port),
                                "--out", str(tmp_path / "v.tlog")])
    finally:
        s.close()
    assert_one_line_error(code, err, "in use", str(port))


def test_vehicle_never_answers(tmp_path):
    """A port with a live socket that swallows packets: the ground waits for it
    as for a slow vehicle, up to its backstop, then says so in one line."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))                     # a port that swallows packets and never answers
    port = s.getsockname()[1]
    try:
        code, _, err = run_cli(["-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                                f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog"),
                                "--set", "ground.hello_timeout_s=0.2", "--set", "ground.peer_alive_backstop_s=1.0"])
    finally:
        s.close()
    assert_one_line_error(code, err, "alive but did not answer within 1 s", str(port))


def test_no_vehicle_on_the_port(tmp_path):
    """Nothing bound on the port: after the hello timeout the ground gives up."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                    # a port nobody holds
    code, _, err = run_cli(["-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                            f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog"),
                            "--set", "ground.hello_timeout_s=1.0"])
    assert_one_line_error(code, err, "no vehicle answered", str(port))


def _start_vehicle(tmp_path, *extra):
    v = subprocess.Popen([PY, "-m", "vehicle_sil.cli", "run", "--config", "hover", "--port", "0",
                          "--out", str(tmp_path / "v.tlog"), *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = v.stdout.readline()
    assert "listening on udp" in line, line + v.stderr.read()
    return v, int(line.rsplit(":", 1)[1])


def test_shared_config_mismatch_stops_both(tmp_path):
    """Different gains on the two sides: both end with one clear line."""
    v, port = _start_vehicle(tmp_path)
    try:
        code, _, err = run_cli(["-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                                f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog"),
                                "--set", "control.k3=200"])
        assert_one_line_error(code, err, "shared configuration", "differs")
        v_out, v_err = v.communicate(timeout=30)
    finally:
        v.kill()
    assert v.returncode != 0
    assert "Traceback" not in v_err and "differs" in v_err


def test_two_terminals_by_hand_and_ctrl_c(tmp_path):
    """The processes started separately (ground first, as a user might), then
    Ctrl-C on the vehicle mid-flight: both exit, and both logs read to the end
    with no truncated record."""
    g = None
    v, port = _start_vehicle(tmp_path, "--duration", "600", "--speed", "5")
    try:
        g = subprocess.Popen([PY, "-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                              f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # wait until the flight is on: the vehicle reports its mode change
        for line in v.stderr:
            if "mode FLY" in line:
                break
        v.send_signal(signal.SIGINT)
        v.communicate(timeout=30)
        g.communicate(timeout=30)
    finally:
        v.kill()
        if g is not None:
            g.kill()
    assert v.returncode == 130
    assert g.returncode == 0
    for name in ("v.tlog", "g.tlog"):
        r = read_tlog(tmp_path / name)
        n = sum(1 for _ in r)
        assert n > 10 and r.stats.truncated_bytes == 0 and r.stats.bad_data == 0, (name, r.stats)


def test_any_horizontal_step_flies_straight(tmp_path):
    """A horizontal step in another direction, from another start, with a yaw
    change the short way round (-2.5 from 2.0 is +1.78 rad): still straight."""
    over = {"duration": 5.0, "trajectory": {"start": [1.0, -2.0, 0.5, 2.0],
                                             "target": [-1.5, 0.8, 0.5, -2.5], "at": 0.5}}
    s = fly("r1_step", tmp_path, overrides=over, quiet=True, plot=False)
    st = s["figures"]["step"]
    assert st["max_cross_track_m"] < 0.010 and st["max_vertical_dev_m"] < 0.010
    assert st["final_position_error_m"] < 0.010 and st["final_yaw_error_rad"] < 0.02
    tr = load_truth(tmp_path / "vehicle.tlog")
    yaw = np.unwrap(tr.yaw)
    assert yaw.max() < 2.0 + 1.79 + 0.3            # it went the short (positive) way
    assert yaw.min() > 2.0 - 0.05


def test_ground_lost_in_lockstep_trips_the_watchdog(tmp_path):
    """The ground killed mid-flight: the vehicle sees its process gone (its
    socket closed) at once, with a wall-clock watchdog of 600 s that cannot
    be what fired, goes to failsafe, says so (STATUSTEXT,
    HEARTBEAT.custom_mode), and finishes."""
    v, port = _start_vehicle(tmp_path, "--duration", "30", "--set", "vehicle_process.watchdog_s=600",
                             "--stats", str(tmp_path / "v.json"))
    g = subprocess.Popen([PY, "-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                          f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in v.stderr:
            if "mode FLY" in line:
                g.kill()
                g.wait(timeout=10)
            if "mode FAILSAFE" in line:
                assert "ground process gone (watchdog)" in line
                break
        v.communicate(timeout=60)
    finally:
        v.kill()
        g.kill()
    assert v.returncode == 0
    stats = json.loads((tmp_path / "v.json").read_text())
    assert stats["counters"]["watchdog_trips"] == 1
    assert stats["sim_s"] == pytest.approx(30.0)
    modes = {m.custom_mode for _, m in read_tlog(tmp_path / "v.tlog")
             if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1}
    texts = [m.text for _, m in read_tlog(tmp_path / "v.tlog") if m.get_type() == "STATUSTEXT"]
    assert 2 in modes                               # FL_MODE_FAILSAFE
    assert any("FAILSAFE" in t for t in texts)
    # the failsafe descends gently and stays level: no position runaway
    tr = load_truth(tmp_path / "v.tlog")
    assert np.abs(tr.p_w[:, :2]).max() < 0.5
    assert tr.v_w[:, 2].min() > -1.0


def test_restarted_ground_takes_over(tmp_path):
    """The ground killed mid-flight and started again: after the watchdog the
    vehicle accepts the new ground's hello (same configuration) and flies its
    commands again; nobody else could have taken over before."""
    v, port = _start_vehicle(tmp_path, "--duration", "40", "--speed", "4",
                             "--set", "vehicle_process.watchdog_s=0.5", "--stats", str(tmp_path / "v.json"))
    gcmd = [PY, "-m", "offboard.cli", "run", "--config", "hover", "--vehicle", f"udpout:127.0.0.1:{port}",
            "--stats", str(tmp_path / "g2.json")]
    g1 = subprocess.Popen(gcmd[:-2] + ["--out", str(tmp_path / "g1.tlog")], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    g2 = None
    try:
        for line in v.stderr:
            if "mode FLY" in line and g2 is None:
                g1.kill()
                g1.wait(timeout=10)
            if "mode FAILSAFE" in line and g2 is None:
                g2 = subprocess.Popen(gcmd + ["--out", str(tmp_path / "g2.tlog")], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
            if "re-connected" in line:
                break
        v.communicate(timeout=60)
        g2.communicate(timeout=30)
    finally:
        v.kill()
        g1.kill()
        if g2 is not None:
            g2.kill()
    assert v.returncode == 0 and g2.returncode == 0
    vs = json.loads((tmp_path / "v.json").read_text())
    assert vs["counters"]["reconnects"] == 1
    assert json.loads((tmp_path / "g2.json").read_text())["counts"]["poses"] > 100
    texts = [(t, m.text) for t, m in read_tlog(tmp_path / "v.tlog") if m.get_type() == "STATUSTEXT"]
    t_re = next(t for t, x in texts if "re-connected" in x)
    assert any("mode FLY" in x for t, x in texts if t > t_re)         # flying the new ground's commands


def test_unserved_command_is_answered_unsupported(tmp_path):
    """A COMMAND_LONG on the link (here: take off, which this vehicle does not
    serve) is answered with COMMAND_ACK, MAV_RESULT_UNSUPPORTED, addressed to
    its sender, and counted; the flight goes on."""
    from configs.schema import load_config, shared_hash
    mod = md.dialect()
    v, port = _start_vehicle(tmp_path, "--clock", "realtime", "--duration", "2",
                             "--stats", str(tmp_path / "v.json"))
    g = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    g.bind(("127.0.0.1", 0))
    g.settimeout(10.0)
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    parser = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    acks = []
    try:
        hello = mod.MAVLink_fl_hello_message(md.DIALECT_HASH, shared_hash(load_config("hover")), 1,
                                             mod.FL_ROLE_GROUND)
        g.sendto(md.pack(hello, mav), ("127.0.0.1", port))
        sent = False
        while not acks:
            data, _ = g.recvfrom(65536)
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "FL_HELLO" and not sent:
                    cmd = mod.MAVLink_command_long_message(md.VEHICLE_SYSID, md.VEHICLE_COMPID,
                                                           mod.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 1.0)
                    g.sendto(md.pack(cmd, mav), ("127.0.0.1", port))
                    sent = True
                elif m.get_type() == "COMMAND_ACK":
                    acks.append(m)
        v.communicate(timeout=60)
    finally:
        v.kill()
        g.close()
    a = acks[0]
    assert a.command == mod.MAV_CMD_NAV_TAKEOFF and a.result == mod.MAV_RESULT_UNSUPPORTED
    assert (a.target_system, a.target_component) == (md.GROUND_SYSID, md.GROUND_COMPID)
    stats = json.loads((tmp_path / "v.json").read_text())
    assert stats["counters"]["commands_unsupported"] == 1 and stats["rejected"]["unserved"] >= 1


def test_timesync_ground_against_a_lockstep_vehicle_writes_its_stats(tmp_path):
    """`offboard run --timesync --stats` against a lockstep vehicle (which does
    not answer TIMESYNC): the flight completes and the stats say no round trip
    was measured, rather than crashing on it."""
    v, port = _start_vehicle(tmp_path, "--duration", "1")
    g = subprocess.run([PY, "-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                        f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog"), "--timesync",
                        "--stats", str(tmp_path / "g.json")], capture_output=True, text=True, timeout=120)
    v.communicate(timeout=60)
    assert g.returncode == 0 and v.returncode == 0, g.stderr
    ts = json.loads((tmp_path / "g.json").read_text())["timesync"]
    assert ts == {"offset_ns": None, "best_rtt_us": None, "samples": 0}


def test_offboard_by_hand_says_where_it_waits_when_connected_and_how_it_went(tmp_path):
    """The ground started by hand (a second terminal) says where it waits, when
    it is connected, and closes with one line; it takes --duration and --seed
    as vehicle-sil run does."""
    v, port = _start_vehicle(tmp_path, "--duration", "1", "--seed", "3")
    g = subprocess.run([PY, "-m", "offboard.cli", "run", "--config", "hover", "--vehicle",
                        f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "g.tlog"),
                        "--duration", "1", "--seed", "3"], capture_output=True, text=True, timeout=120)
    v.communicate(timeout=60)
    assert g.returncode == 0 and v.returncode == 0, g.stderr
    lines = g.stderr.splitlines()
    assert lines[0] == f"offboard: waiting for the vehicle at udp 127.0.0.1:{port} (hello every 0.5 s)"
    assert lines[1].startswith(f"offboard: connected to the vehicle at udp 127.0.0.1:{port}: hover reference")
    assert re.match(r"offboard: done: answered 99 of 99 poses up to t = 0\.98 s, refused 0 packets$", lines[-1])
