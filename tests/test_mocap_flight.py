"""The motion-capture pose path flown (issue 12): the SIL plays the
motion-capture system on its own socket, the radio carries the state; R1 in
lockstep and in realtime, a lockstep flight reproduced bit for bit and replayed
by the ground, and a bridge that sends no velocity or rates."""
import json
import subprocess
import sys

import numpy as np
import pytest

import mavlink_dialect as md
from mavlink_dialect.tlog import read_tlog
from tools.flight import fly
from tools.report import load_truth

MOCAP = {"sensors": {"pose_path": "mocap"}}


def _r1_bounds(out, y_min):
    """R1's bounds (tests/test_sil.py) on a shortened flight: within 10 mm of the
    line in x and z, and the step flown."""
    tr = load_truth(out / "vehicle.tlog")
    assert np.abs(tr.p_w[:, 0]).max() < 0.010
    assert np.abs(tr.p_w[:, 2]).max() < 0.010
    assert tr.p_w[-1, 1] > y_min
    return tr


def _stats(out):
    return json.loads((out / "offboard_stats.json").read_text())


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mocap")
    fly("r1_step", out, overrides={**MOCAP, "duration": 3.0}, quiet=True, plot=False)
    return out


def test_lockstep_r1_over_mocap_holds_the_line(lockstep_run):
    _r1_bounds(lockstep_run, 2.9)
    s = _stats(lockstep_run)
    assert s["counts"]["replies"] == s["counts"]["poses"] == 300
    assert s["mocap"]["unmapped"] == 0 and s["mocap"]["untrained"] == 0
    # the poses came from the bridge's system id, the radio carried none
    src = {m.get_srcSystem() for _, m in read_tlog(lockstep_run / "offboard.tlog") if m.get_type() == "ODOMETRY"}
    assert src == {md.MOCAP_SYSID}
    v = json.loads((lockstep_run / "vehicle_stats.json").read_text())
    assert v["counters"]["snap_accepted"] >= 298
    # each answer is delivered at t + L_mocap + L_up = 6 + 10 ms after its pose's time t
    # (the downlink path: t + L_down + L_up = 20 ms), as the vehicle's log of the uplink says
    lags = {t - m.time_usec for t, m in read_tlog(lockstep_run / "vehicle.tlog") if m.get_type() == "FL_SNAP_FF"}
    assert lags == {16_000}, lags


def test_lockstep_mocap_flight_replays_on_the_ground(lockstep_run):
    p = subprocess.run([sys.executable, "-m", "offboard.cli", "replay", str(lockstep_run / "offboard.tlog")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "0 differences" in p.stdout


def test_learner_over_a_bridge_without_twist_is_reproducible(tmp_path):
    """fl+issgpr, velocity and rates left out by the bridge (the ground
    differences them), the state after its pose on the radio: two lockstep
    flights with one seed give the same SIM_TRUTH, byte for byte."""
    over = {"strategy": "fl+issgpr", "duration": 2.0,
            "sensors": {"pose_path": "mocap", "velocity_source": "differentiated", "mocap_sends_rates": False}}
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        fly("r1_step", out, overrides=over, quiet=True, plot=False)
        runs.append([m.get_msgbuf() for _, m in read_tlog(out / "vehicle.tlog") if m.get_type() == "SIM_TRUTH"])
        s = _stats(out)
        assert s["mocap"]["differenced_v"] == s["mocap"]["differenced_w"] == s["counts"]["poses"] == 200
        assert s["learner"]["trained"] > 150 and s["mocap"]["untrained"] == 0
    assert len(runs[0]) == 1000 and runs[0] == runs[1]
    tr = load_truth(tmp_path / "run0" / "vehicle.tlog")
    assert np.abs(tr.p_w[:, 0]).max() < 0.010 and np.abs(tr.p_w[:, 2]).max() < 0.010


def test_realtime_r1_over_mocap_holds_the_line(tmp_path):
    fly("r1_step", tmp_path, clock="realtime", overrides={**MOCAP, "duration": 3.0}, quiet=True, plot=False)
    _r1_bounds(tmp_path, 2.9)
    s = _stats(tmp_path)
    assert s["timesync"]["samples"] >= 1
    # poses wait for the first TIMESYNC answer (one round trip), then every one is mapped and answered
    assert s["mocap"]["unmapped"] <= 10
    assert s["counts"]["replies"] == s["counts"]["poses"] >= 280
    # and the vehicle took them: a clock offset from a first TIMESYNC that waited for the
    # vehicle's start maps poses ~20 ms into the vehicle's future, and every command of
    # the first second was refused as from the future (CommandGate) before it was fixed
    v = json.loads((tmp_path / "vehicle_stats.json").read_text())
    assert v["rejected"]["absurd"] == 0, v["rejected"]
    assert v["counters"]["snap_accepted"] >= s["counts"]["replies"] - 3
    assert v["counters"]["failsafe_entries"] == 0


def test_mocap_needs_its_endpoints():
    for mod, words in (("vehicle_sil.cli", "--mocap udpout:HOST:PORT"), ("offboard.cli", "--pose-source udpin:HOST:PORT")):
        args = ["run", "--config", "r1_step", "--set", "sensors.pose_path=mocap", "--out", "/dev/null"]
        args += ["--port", "0"] if mod == "vehicle_sil.cli" else ["--vehicle", "udpout:127.0.0.1:9"]
        p = subprocess.run([sys.executable, "-m", mod, *args], capture_output=True, text=True, timeout=60)
        assert p.returncode != 0 and words in p.stderr and len(p.stderr.strip().splitlines()) == 1
