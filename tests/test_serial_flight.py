"""Flights over a serial line (issue 12), on pseudo-terminals made here: R1
through ``quadfl fly --transport serial`` holds its bounds and replays with 0
differences; two processes started by hand behind a relay that flips bits and
drops bytes fly on, the damaged frames counted, nothing crashing."""
import json
import subprocess
import sys

import numpy as np

from tools.ptyrelay import PtyRelay
from tools.report import load_truth

PY = sys.executable


def test_r1_over_serial_at_921600_holds_the_bounds_and_replays(tmp_path):
    out = tmp_path / "run"
    p = subprocess.run([PY, "-m", "tools.quadfl", "fly", "r1_step", "--transport", "serial", "--baud", "921600",
                        "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    # the R1 bounds (tests/test_sil.py::test_r1_lockstep_holds_the_straight_line)
    tr = load_truth(out / "vehicle.tlog")
    assert tr.t[-1] >= 6.99
    assert np.abs(tr.p_w[:, 0]).max() < 0.010 and np.abs(tr.p_w[:, 2]).max() < 0.010
    assert abs(tr.p_w[-1, 1] - 3.0) < 0.010
    yaw_err = (tr.yaw[-1] - 3.1316 + np.pi) % (2 * np.pi) - np.pi
    assert abs(yaw_err) < 0.02 and tr.p_w[:, 1].max() > 3.1
    s = json.loads((out / "summary.json").read_text())
    st = s["figures"]["step"]
    assert st["max_cross_track_m"] < 0.010 and st["max_vertical_dev_m"] < 0.010
    for side in ("vehicle", "ground"):
        t = s["run"][side]["transport"]
        assert t["kind"] == "serial" and t["baud"] == 921600 and t["damaged_frames_in"] == 0, t
    r = subprocess.run([PY, "-m", "offboard.cli", "replay", str(out / "offboard.tlog")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "; 0 differences" in r.stdout, r.stdout + r.stderr


def test_two_processes_by_hand_behind_a_damaging_relay_fly_on(tmp_path):
    """115200 baud at 25 Hz poses (7.0 kB/s of 11.5), realtime: a frame lost to
    the line is a lost pose or command, as on a radio."""
    common = ["--config", "r1_step", "--duration", "3", "--set", "control.pose_rate_hz=25",
              "--set", "trajectory.at=0.5"]
    with PtyRelay(flip=3e-4, drop=2e-4, seed=3) as relay:
        v = subprocess.Popen([PY, "-m", "vehicle_sil.cli", "run", *common, "--link",
                              f"serial:{relay.paths[0]}:115200", "--clock", "realtime",
                              "--out", str(tmp_path / "v.tlog"), "--stats", str(tmp_path / "v.json")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        g = subprocess.Popen([PY, "-m", "offboard.cli", "run", *common, "--vehicle",
                              f"serial:{relay.paths[1]}:115200",
                              "--out", str(tmp_path / "g.tlog"), "--stats", str(tmp_path / "g.json")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        vout, verr = v.communicate(timeout=120)
        gout, gerr = g.communicate(timeout=120)
        damage = relay.stats()
    assert v.returncode == 0 and g.returncode == 0, verr + gerr
    assert "Traceback" not in verr + gerr
    assert damage["flipped"]["a_to_b"] + damage["dropped"]["a_to_b"] > 0, damage
    vs = json.loads((tmp_path / "v.json").read_text())
    gs = json.loads((tmp_path / "g.json").read_text())
    # the flight went on to its end, answered
    assert vs["sim_s"] >= 2.99 and vs["counters"]["poses_sent"] >= 70
    assert gs["counts"]["replies"] >= 0.5 * vs["counters"]["poses_sent"]
    # the damage was seen and counted: the ground's framer dropped damaged downlink frames
    gt = gs["transport"]
    assert gt["damaged_frames_in"] + gt["dropped_in"]["garbage_bytes"] > 0, gt
    assert gt["frames_in"] > 100
    print("relay:", damage, "\nground framer:", gt["dropped_in"], "\nvehicle framer:",
          vs["transport"]["dropped_in"], "\nreplies", gs["counts"]["replies"], "of", vs["counters"]["poses_sent"])


def test_the_relay_by_hand_prints_its_paths_relays_and_says_what_it_damaged():
    """``python -m tools.ptyrelay``: what a user runs to put the damaging cable
    between two processes started by hand (README, "Serial radio")."""
    import os
    import select
    import signal
    import tty
    p = subprocess.Popen([PY, "-m", "tools.ptyrelay", "--flip", "0.01", "--seed", "1"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        a, b = line.split(": ", 1)[1].split(" (")[0].split(" <-> ")
        fa = os.open(a, os.O_RDWR | os.O_NOCTTY)
        fb = os.open(b, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(fa)
        tty.setraw(fb)
        os.write(fa, b"x" * 2000)
        got = b""
        while len(got) < 2000:
            r, _, _ = select.select([fb], [], [], 10)
            if not r:
                break
            got += os.read(fb, 4096)
        os.close(fa)
        os.close(fb)
        flipped = sum(c != ord("x") for c in got)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert len(got) == 2000 and flipped > 0
    assert p.returncode == 130 and "Traceback" not in err, err
    assert f"relayed 2000 + 0 bytes, flipped {flipped} + 0, dropped 0 + 0" in out, out
