"""What a flight's summary, printout and figure say (tools/report.py,
tools/flight.py print_summary): a violent flight says its guards acted, a calm
one says nothing; the strategy is named; steps are judged by step-response
figures, not by an error against a jump; the link's faults and the failsafe
appear in the closing lines; R3 with one trial works and says nothing converged."""
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from configs.schema import load_config
from tools.report import step_response, strategy_of, warning_line


def _fly(tmp_path, name, *args):
    out = tmp_path / name
    p = subprocess.run([sys.executable, "-m", "tools.quadfl", "fly", *args, "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "Warning" not in p.stderr, p.stderr              # no library warning reaches the terminal
    return out, p.stdout, json.loads((out / "summary.json").read_text())


# the violent step: z = 1 to (2, 1, 2, 1.57), 40 ms links each way;
# the tilt passes tilt_max_deg at ~1.8 s
VIOLENT = ["r1_step", "--set", "trajectory.start=[0,0,1,0]", "--set", "trajectory.target=[2,1,2,1.57]",
           "--uplink-latency-ms", "40", "--downlink-latency-ms", "40", "--duration", "3"]


def test_a_violent_step_says_its_tilt_guard_acted(tmp_path):
    out, stdout, s = _fly(tmp_path, "violent", *VIOLENT)
    f = s["figures"]
    assert f["attitude"]["max_tilt_deg"] > f["attitude"]["tilt_max_deg"] == 70.0
    assert f["attitude"]["max_body_rate_rad_s"] > 10.0
    g = f["guards"]["tilt_guard"]
    assert g["entries"] >= 1 and g["ticks"] >= 1 and g["s"] == pytest.approx(g["ticks"] * 0.002)
    assert s["run"]["vehicle"]["counters"]["tilt_guard_entries"] == g["entries"]
    warn = [line for line in stdout.splitlines() if "warning:" in line]
    assert len(warn) == 1 and "the tilt guard acted" in warn[0] and warn[0] == "  " + f["warning"]
    assert "max tilt" in stdout and "max body rate" in stdout
    assert (out / "flight.png").stat().st_size > 20000


def test_a_calm_step_warns_of_nothing_and_reports_a_step_response(tmp_path):
    out, stdout, s = _fly(tmp_path, "calm", "r1_step", "--duration", "3")
    f = s["figures"]
    assert "warning" not in stdout and f["warning"] is None
    assert all(g["entries"] == 0 for g in f["guards"].values())
    # a step: no tracking error against the jump, step-response figures instead
    assert "rms_position_error_m" not in f and "max_position_error_m" not in f
    st = f["step"]
    assert 0 < st["rise_s"] < st["t95_s"] and st["settling_s"] is not None and st["overshoot_m"] > 0
    assert "rise (10-90 %)" in stdout and "settled (2 %)" in stdout and "rms error" not in stdout
    assert s["run"]["strategy"] == "fl" and s["run"]["compensation"] == "none"
    assert "link: no packet lost" in stdout


@pytest.mark.parametrize("extra, label, comp", [([], "fl+issgpr", "issgpr"),
                                               (["--set", "strategy=fl+l1"], "fl+l1", "l1")])
def test_the_strategy_is_named(tmp_path, extra, label, comp, monkeypatch):
    out, stdout, s = _fly(tmp_path, label, "r3_weave", "--duration", "3", *extra)
    assert s["run"]["strategy"] == label and s["run"]["compensation"] == comp
    assert s["figures"]["strategy"]["strategy"] == label
    assert f"flight: {label} (controller fl, compensation {comp}" in stdout
    assert (out / "flight.png").exists()
    # the figures read the logs through the light decoder and the weave's position():
    # pymavlink's decode and sample() give the same numbers, bit for bit
    from mavlink_dialect.tlog import read_tlog
    from offboard.trajectory import Weave
    from tools import report
    cfg = load_config(out / "config.yaml")
    fast = (report.summarize(out, cfg), report.disturbance_series(out, cfg))
    monkeypatch.setattr(report, "read_tlog", lambda path, **kw: read_tlog(path))
    monkeypatch.delattr(Weave, "position")
    slow = (report.summarize(out, cfg), report.disturbance_series(out, cfg))
    assert json.dumps(fast[0]) == json.dumps(slow[0]) == json.dumps(s["figures"])
    for k in ("measured", "f_e"):
        assert fast[1][k].tobytes() == slow[1][k].tobytes() and fast[1][k].size


def test_link_faults_and_the_failsafe_reach_the_closing_lines(tmp_path):
    out, stdout, s = _fly(tmp_path, "faults", "hover", "--duration", "3", "--blackout", "1:0.5",
                          "--loss", "0.3", "--burst-len", "3")
    link = s["figures"]["link"]
    up = s["run"]["vehicle"]["uplink"]
    assert link["uplink"]["lost"] == up["lost_burst"] + up["lost_blackout"] > 0
    assert f"uplink lost {link['uplink']['lost']} of {up['sent']}" in stdout
    assert "uplink blackout 1.00-1.50 s" in stdout
    fs = s["figures"]["guards"]["failsafe"]
    assert fs["entries"] >= 1 and fs["intervals"] and fs["intervals"][0][0] > 1.0
    assert "failsafe at" in stdout and "warning:" in stdout and "failsafe" in s["figures"]["warning"]


def test_r3_weave_with_one_trial_works_and_says_nothing_converged(tmp_path):
    p = subprocess.run([sys.executable, "-m", "tools.quadfl", "experiment", "r3-weave", "--trials", "1",
                        "--seeds", "1", "--set", "duration=3", "--out", str(tmp_path), "--no-plots"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "Warning" not in p.stderr, p.stderr
    assert "converged" not in p.stdout.replace("not converged", "").replace("nothing converged", "")
    assert "trial 1 only, not converged" in p.stdout
    assert re.search(r"fl\+issgpr vs fl\+l1 over trial 1 only, not converged: \d+\.\d % (lower|higher)\n",
                     p.stdout)
    s = json.loads((tmp_path / "summary.json").read_text())["per_seed"]["seed1"]
    assert "converged" not in s and s["score_of"] == "trial 1 only, not converged"
    for png in ("weave_error.png", "weave_per_circuit.png", "weave_disturbance.png"):
        assert (tmp_path / png).stat().st_size > 10000
    runs = [tmp_path / "seed1" / strat / "trial1"
            for strat in ("fl", "fl+l1", "pd+issgpr", "fl+issgpr", "fl+issgpr+l1")]
    assert not any((r / "flight.png").exists() for r in runs)     # --no-plots: the runs' figures skipped
    flown = [(r / "summary.json").stat().st_mtime_ns for r in runs]
    p = subprocess.run([sys.executable, "-m", "tools.quadfl", "experiment", "r3-weave", "--trials", "1",
                        "--seeds", "1", "--set", "duration=3", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert [(r / "summary.json").stat().st_mtime_ns for r in runs] == flown     # nothing flown again
    for r in runs:                                      # by default every run folder has its figure
        assert (r / "flight.png").stat().st_size > 10000


# ------------------------------------------------------------ pure pieces ---
def test_step_response_figures_of_a_known_response():
    t = np.arange(0.0, 4.0, 0.001)
    a = np.clip(t - 1.0, 0, None)
    along = 1.0 - np.exp(-3.0 * a) * (1 + 3.0 * a)             # critically damped, no overshoot
    p = np.column_stack((0 * t, 3.0 * along, 0 * t))
    after = t >= 1.0
    r = step_response(t[after], p[after], (0, 0, 0), (0, 3, 0), 1.0)
    # 1 - e^-x (1 + x) reaches 0.1 at x = 0.532, 0.9 at x = 3.890, 0.98 at x = 5.834
    assert r["rise_s"] == pytest.approx((3.890 - 0.532) / 3, abs=2e-3)
    assert r["settling_s"] == pytest.approx(5.834 / 3, abs=2e-3)
    assert r["overshoot_m"] == 0.0 and r["max_cross_track_m"] == 0.0


def test_strategy_labels_and_the_warning_line():
    assert strategy_of(load_config("r3_weave"))["strategy"] == "fl+issgpr"
    assert strategy_of(load_config("r1_step", {"controller": "so3"}))["strategy"] == "so3"
    c = load_config("r1_step", {"compensation": "l1", "disturbance_dynamics": False})
    assert strategy_of(c)["strategy"] == "fl+l1"
    figs = {"attitude": {"max_tilt_deg": 93.0, "tilt_max_deg": 70.0}, "thrust": {"u_min_guard_m_s2": 2.0},
            "guards": {"tilt_guard": {"entries": 3, "s": 0.42}, "mixer_saturation": {"entries": 2, "s": 0.8},
                       "failsafe": {"entries": 1, "s": 0.5}, "low_thrust_guard": {"entries": 0, "s": 0.0}}}
    w = warning_line(figs)
    assert w.startswith("warning: the tilt guard acted 3 times (0.42 s") and "\n" not in w
    assert "the mixer saturated 2 times (0.80 s)" in w and w.endswith("failsafe 1 time (0.50 s)")
    assert "low-thrust" not in w
    assert warning_line({"guards": {}, "attitude": {"max_tilt_deg": 10.0, "tilt_max_deg": 70.0}}) is None


def test_the_measured_disturbance_is_the_learners_target():
    """The figure's measured disturbance is what the learner trains on
    (tools.learner_targets.pairs, kind velocity), on made-up ground series."""
    from tools.learner_targets import pairs
    from tools.report import measured_disturbance
    rng = np.random.default_rng(3)
    n = 200
    t = np.arange(n) * 0.01
    s = {"t": t, "p": rng.normal(size=(n, 3)), "v": rng.normal(size=(n, 3)), "psi": rng.normal(size=n),
         "z": rng.normal(size=(n, 3)), "u": 9.8 + rng.normal(size=n)}
    g = np.array([0.0, 0.0, -9.81])
    _, Y, T = pairs(s, "velocity", 0.05, g, yaw=False)
    tm, ym = measured_disturbance(s, 0.05, g)
    assert np.array_equal(tm, T) and np.allclose(ym, Y, rtol=1e-12, atol=1e-12)
