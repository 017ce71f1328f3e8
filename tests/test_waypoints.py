"""The ``waypoints`` trajectory kind (offboard/waypoints.py) built from the
configuration, and flown closed loop."""
from __future__ import annotations

import math

import numpy as np
import pytest

from configs.schema import ConfigError, load_config
from offboard.kinds import make_trajectory
from tools.flight import fly


def _traj(**keys):
    return make_trajectory(load_config("waypoints_square", {"trajectory": keys}).trajectory)


@pytest.mark.parametrize("stops", [False, True])
def test_the_path_passes_every_waypoint_at_its_time_at_rest_at_the_ends(stops):
    cfg = load_config("waypoints_square", {"trajectory": {"stop_at_waypoints": stops}})
    tr = make_trajectory(cfg.trajectory)
    assert len(tr.times) == 4 and tr.duration == tr.times[-1] < cfg.duration
    for row, t in zip(cfg.trajectory.waypoints, tr.times):
        r = tr.sample(t)
        np.testing.assert_allclose(r.p_w, row[:3], atol=1e-9)
        assert math.remainder(r.psi - row[3], 2 * math.pi) == pytest.approx(0.0, abs=1e-4)
        if stops:
            assert np.abs(np.concatenate([r.v_w, r.a_w, r.j_w, r.s_w])).max() < 1e-9
    for t in (0.0, tr.duration + 1.0):
        r = tr.sample(t)
        assert np.abs(np.concatenate([r.v_w, r.a_w, r.j_w, r.s_w])).max() < 1e-9


def test_continuous_through_snap_across_the_stops():
    tr = _traj()
    for t in tr.times[:-1]:
        a, b = tr.sample(t - 1e-9), tr.sample(t + 1e-9)
        for x, y in ((a.p_w, b.p_w), (a.v_w, b.v_w), (a.a_w, b.a_w), (a.j_w, b.j_w), (a.s_w, b.s_w)):
            assert np.abs(x - y).max() < 1e-6


def test_yaw_turns_the_short_way_across_pi():
    tr = _traj()
    psi = [tr.sample(t).psi for t in tr.times]
    assert np.diff(psi) == pytest.approx([math.pi / 2] * 3, abs=1e-4)   # pi -> -pi/2 is +pi/2


def test_limits_are_met_and_segments_named():
    tr = _traj(max_speed=0.8, max_accel=0.5)
    ts = np.linspace(0.0, tr.duration, 6000)
    v = max(np.linalg.norm(tr.sample(t).v_w) for t in ts)
    a = max(np.linalg.norm(tr.sample(t).a_w) for t in ts)
    assert v <= 0.8 * (1 + 1e-6) and a <= 0.5 * (1 + 1e-6)
    assert max(v / 0.8, a / 0.5) > 0.97                        # the scaling is tight
    assert [s.name for s in tr.segments(tr.duration + 2)] == ["hover", "leg 1", "leg 2", "leg 3", "leg 4", "hold"]


def test_bad_waypoints_get_one_line():
    for keys, words in (({"waypoints": [[1, 2, 3]]}, "trajectory.waypoints"),
                        ({"waypoints": [[0, 0, float("nan"), 0]]}, "finite"),
                        ({"times": [1.0, 2.0]}, "trajectory.times has 2 entries for 4 waypoints"),
                        ({"times": [3.0, 2.0, 4.0, 5.0]}, "times")):
        with pytest.raises((ConfigError, ValueError), match=words):
            _traj(**keys)


def test_waypoints_square_flies_and_ends_at_rest_on_the_last_waypoint(tmp_path):
    """Closed loop, lockstep, ideal plant, 10 ms links: the flown path ends at
    rest within 10 mm of the last waypoint, and tracks within a centimetre."""
    s = fly("waypoints_square", tmp_path / "run", quiet=True, plot=False)["figures"]
    assert s["final_position_error_m"] < 0.010 and s["final_speed_m_s"] < 0.01
    assert s["max_position_error_m"] < 0.010
    assert [sg["name"] for sg in s["segments"]] == ["hover", "leg 1", "leg 2", "leg 3", "leg 4", "hold"]


FAST = ["--set", "trajectory.times=[1.6,2.2,2.8,3.4]"]       # 2 m legs in 0.6 s: far past the envelope


def _quadfl(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "tools.quadfl", *args], capture_output=True, text=True,
                          timeout=300)


def test_an_infeasible_trajectory_is_refused_before_take_off(tmp_path):
    p = _quadfl("fly", "waypoints_square", *FAST, "--quiet", "--out", str(tmp_path / "x"))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "breaks the flight envelope: angular acceleration" in p.stderr and "(leg 2)" in p.stderr
    assert "--allow-infeasible" in p.stderr
    assert not (tmp_path / "x").exists()                 # neither process started, nothing written
    p = _quadfl("fly", "waypoints_square", *FAST, "--duration", "2", "--quiet", "--allow-infeasible",
                "--out", str(tmp_path / "y"))
    assert p.returncode == 0, p.stderr


def test_traj_check_prints_the_envelope_table():
    p = _quadfl("traj", "check", "waypoints_square")
    assert p.returncode == 0 and p.stdout.rstrip().endswith("within every limit"), p.stdout
    for q in ("speed", "jerk", "snap", "thrust max", "tilt", "body rate", "angular acceleration"):
        assert q in p.stdout
    p = _quadfl("traj", "check", "waypoints_square", *FAST)
    assert p.returncode == 1 and "OVER" in p.stdout
    p = _quadfl("traj", "check", "r1_step")
    assert p.returncode == 0 and "exempt (discontinuous by design)" in p.stdout


def test_traj_plot_draws_the_trajectory(tmp_path):
    for sc in ("waypoints_square", "r1_step"):
        out = tmp_path / f"{sc}.png"
        p = _quadfl("traj", "plot", sc, "--out", str(out))
        assert p.returncode == 0 and p.stdout.strip() == f"figure: {out}" and not p.stderr, p.stderr
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
