"""The paper's R1 and R2, flown through the two processes as the experiment
commands fly them (shorter where a shorter flight shows the same thing)."""
import json
import subprocess
import sys

import pytest

from configs.schema import load_config
from tools.experiments import side_step_metrics
from tools.flight import fly
from tools.report import load_truth


@pytest.fixture(scope="module")
def r1(tmp_path_factory):
    out = tmp_path_factory.mktemp("r1")
    p = subprocess.run([sys.executable, "-m", "tools.quadfl", "experiment", "r1", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return out, p.stdout


def test_r1_fl_is_straight_and_the_cascades_are_not(r1):
    """The paper's Fig. 2: FL within 10 mm of the line in x and z; SO(3) leaves
    it by more than 100 mm; reduced attitude control less than SO(3)."""
    out, _ = r1
    s = json.loads((out / "summary.json").read_text())["controllers"]
    assert s["fl"]["max_dev_x_m"] < 0.010 and s["fl"]["max_dev_z_m"] < 0.010
    assert max(s["so3"]["max_dev_x_m"], s["so3"]["max_dev_z_m"]) > 0.100
    assert s["reduced"]["max_dev_x_m"] < s["so3"]["max_dev_x_m"]
    assert s["reduced"]["max_dev_z_m"] < s["so3"]["max_dev_z_m"]
    for ctl in ("fl", "so3", "reduced"):         # every controller still reaches the target
        assert s[ctl]["final_position_error_m"] < 0.02
        assert s[ctl]["final_yaw_error_rad"] < 0.02


def test_r1_writes_its_folders_table_and_figure(r1):
    out, stdout = r1
    for ctl in ("fl", "so3", "reduced"):
        assert (out / ctl / "vehicle.tlog").stat().st_size > 0
        assert load_config(out / ctl / "config.yaml").controller == ctl
    assert (out / "r1.png").stat().st_size > 10000
    assert "so3" in stdout and "max |dx| mm" in stdout
    for ctl in ("fl", "so3", "reduced"):                 # by default every run folder has its own figure
        assert (out / ctl / "flight.png").stat().st_size > 10000
    # every column is explained under the table
    assert "max |dx|, max |dz|: the largest deviation" in stdout and "t95: the time from the step" in stdout
    assert "overshoot: the largest travel past the target" in stdout


def test_r2_delay_model_cuts_altitude_error(tmp_path):
    """On the ideal plant with tau = 10, FL with tau_u = 10 cuts the maximum
    altitude error of the side steps at least five-fold (four steps here)."""
    res = {}
    for name, tau_u in (("nodelay", None), ("tau10", 10.0)):
        over = {"duration": 17.0, "trajectory": {"count": 4}, "control": {"tau_u": tau_u}}
        fly("r2_side_steps", tmp_path / name, overrides=over, quiet=True, plot=False)
        cfg = load_config(tmp_path / name / "config.yaml")
        assert cfg.ideal.tau == 10.0
        res[name] = side_step_metrics(load_truth(tmp_path / name / "vehicle.tlog"), cfg.trajectory)
    assert len(res["nodelay"]["steps"]) == 4
    assert res["nodelay"]["max_alt_err_m"] > 5 * res["tau10"]["max_alt_err_m"]
    assert res["nodelay"]["max_alt_err_m"] > 0.02          # the ringing is real, not noise
    assert res["tau10"]["unsettled_steps"] == 0


def test_unknown_experiment_is_one_line():
    p = subprocess.run([sys.executable, "-m", "tools.quadfl", "experiment", "r9"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "unknown experiment 'r9'" in p.stderr
