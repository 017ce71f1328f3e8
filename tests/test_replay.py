"""Recorded links replayed into fresh processes reproduce the flight."""
import subprocess
import sys

import pytest

from tools.flight import fly


@pytest.fixture(scope="module")
def lossy_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    over = {"duration": 3.0, "trajectory": {"at": 0.5},
            "link": {"uplink": {"loss": 0.2, "jitter_ms": 3.0}, "downlink": {"loss": 0.1}}}
    fly("r1_step", out, overrides=over, quiet=True, plot=False)
    return out


def run(*args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120)


def test_offboard_replay_matches_message_for_message(lossy_run):
    p = run("-m", "offboard.cli", "replay", str(lossy_run / "offboard.tlog"))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "0 differences" in p.stdout


def test_offboard_replay_reports_a_difference_by_time_and_field(lossy_run, tmp_path):
    cfg = (lossy_run / "config.yaml").read_text().replace("  - 1040.0\n", "  - 1041.0\n", 1)
    (tmp_path / "config.yaml").write_text(cfg)
    p = run("-m", "offboard.cli", "replay", str(lossy_run / "offboard.tlog"), "--config",
            str(tmp_path / "config.yaml"))
    assert p.returncode == 1
    assert "FL_SNAP_FF s_ff: recorded" in p.stdout and "t = " in p.stdout


def test_vehicle_replay_reproduces_sim_truth(lossy_run):
    p = run("-m", "vehicle_sil.cli", "replay", str(lossy_run / "vehicle.tlog"))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "identical" in p.stdout


@pytest.mark.parametrize("cli", ["offboard.cli", "vehicle_sil.cli"])
def test_replay_of_bad_logs_is_one_line(cli, lossy_run, tmp_path):
    name = "offboard.tlog" if cli == "offboard.cli" else "vehicle.tlog"
    (tmp_path / "config.yaml").write_text((lossy_run / "config.yaml").read_text())
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(bytes(range(256)) * 40)
    cut = tmp_path / "cut.tlog"
    data = (lossy_run / name).read_bytes()
    cut.write_bytes(data[:5000] + data[5000:5003])      # cut mid-record
    for path in (junk, tmp_path / "missing.tlog", tmp_path / "config.yaml"):
        p = run("-m", cli, "replay", str(path), "--config", str(tmp_path / "config.yaml"))
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert len([l for l in p.stderr.splitlines() if l.startswith(("offboard:", "vehicle-sil:"))]) == 1
    p = run("-m", cli, "replay", str(cut), "--config", str(tmp_path / "config.yaml"))
    assert "Traceback" not in p.stderr and p.returncode in (0, 1)


@pytest.mark.parametrize("cli, prog, given, right, other", [
    ("offboard.cli", "offboard", "vehicle.tlog", "offboard.tlog", "vehicle-sil replay"),
    ("vehicle_sil.cli", "vehicle-sil", "offboard.tlog", "vehicle.tlog", "offboard replay"),
])
def test_replay_of_the_other_processs_log_says_which_to_give(cli, prog, given, right, other, lossy_run):
    """Not a list of differences (offboard replay of vehicle.tlog reported 1111 of them): one line
    naming the log it was given, the one it takes and the command for this one."""
    p = run("-m", cli, "replay", str(lossy_run / given))
    assert p.returncode == 2 and p.stdout == "", p.stdout
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: {lossy_run / given} is the "), p.stderr
    assert f"takes {lossy_run / right}" in lines[0] and f"replay this one with {other}" in lines[0]


@pytest.mark.parametrize("cli, prog, name", [("offboard.cli", "offboard", "offboard.tlog"),
                                             ("vehicle_sil.cli", "vehicle-sil", "vehicle.tlog")])
def test_replay_without_a_config_says_how_to_give_one(cli, prog, name, lossy_run, tmp_path):
    (tmp_path / name).write_bytes((lossy_run / name).read_bytes())
    p = run("-m", cli, "replay", str(tmp_path / name))
    assert p.returncode == 2
    assert p.stderr.splitlines() == [f"{prog}: replay needs the run's configuration: no config.yaml beside "
                                     f"{tmp_path / name} (give the one it was flown with: --config PATH)"]
    p = run("-m", cli, "replay", str(tmp_path / name), "--config", str(tmp_path / "nope.yaml"))
    assert p.returncode == 2
    assert p.stderr.splitlines() == [f"{prog}: --config {tmp_path / 'nope.yaml'}: no such file (the run's "
                                     f"config.yaml, or a shipped scenario's name)"]
    p = run("-m", cli, "replay", str(tmp_path / name), "--config", str(lossy_run / "config.yaml"))
    assert p.returncode == 0, p.stdout + p.stderr
