"""R3 pieces flown through the two processes: the wind is felt, the learner
learns across trials through its saved state, the strategies map to keys."""
import json
import subprocess
import sys

import pytest

from configs.schema import ConfigError, load_config
from tools.experiments_r3 import run_r3, weave_metrics, yaw_metrics
from tools.flight import fly

SHORT = {"duration": 8.5}          # 1 s hover, 2 s entry, ~1 circuit


def test_strategies_are_labels_for_keys():
    c = load_config("r3_weave", {"strategy": "fl+issgpr-nodyn"})
    assert (c.controller, c.compensation, c.disturbance_dynamics) == ("fl", "issgpr", False)
    c = load_config("r3_weave", {"strategy": "pd+issgpr"})
    assert (c.controller, c.compensation) == ("so3", "issgpr")
    c = load_config("r3_weave", {"strategy": "fl+l1"})
    assert c.compensation == "l1"
    with pytest.raises(ConfigError):
        load_config("r3_weave", {"strategy": "fl+magic"})


@pytest.fixture(scope="module")
def weave(tmp_path_factory):
    out = tmp_path_factory.mktemp("r3")
    s = run_r3("weave", out, ("fl", "fl+issgpr"), [1], 2, SHORT, progress=False)
    return out, s


def test_learning_carries_over_and_beats_no_compensation(weave):
    out, s = weave
    d = s["per_seed"]["seed1"]["per_trial"]
    # the model was saved by trial 1 and loaded by trial 2
    g2 = json.loads((out / "seed1" / "fl+issgpr" / "trial2" / "offboard_stats.json").read_text())
    g1 = json.loads((out / "seed1" / "fl+issgpr" / "trial1" / "offboard_stats.json").read_text())
    assert not g1["learner"]["loaded"] and g2["learner"]["loaded"]
    assert g2["learner"]["samples_total"] == g1["learner"]["trained"] + g2["learner"]["trained"]
    assert g1["learner"]["trained"] > 100 and g2["learner"]["rejected"] == 0
    # learning pays: trial 2 flies closer than trial 1, and much closer than no compensation
    assert d["fl+issgpr"][1] < d["fl+issgpr"][0]
    assert d["fl+issgpr"][1] < 0.6 * d["fl"][1]


def test_the_wind_is_felt(weave):
    """Without compensation the fans push the weave off by decimetres."""
    out, _ = weave
    m = weave_metrics(out / "seed1" / "fl" / "trial1")
    assert m["mean_error_m"] > 0.1
    # a flight's own summary carries the same weave figures
    f = json.loads((out / "seed1" / "fl" / "trial1" / "summary.json").read_text())["figures"]
    assert f["moving_mean_error_m"] == m["mean_error_m"]
    assert f["moving_mean_error_per_whole_segment_m"] == m["per_circuit_m"]


def test_unknown_r3_options_are_one_line(tmp_path):
    for bad in (["--seeds", "a,b"], ["--trials", "0"], ["--set", "wind.turbulence=3"]):
        p = subprocess.run([sys.executable, "-m", "tools.quadfl", "experiment", "r3-weave", "--out",
                            str(tmp_path), *bad], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_restarted_ground_picks_up_the_model(tmp_path):
    model = tmp_path / "m.npz"
    over = {**SHORT, "duration": 4.0, "strategy": "fl+issgpr",
            "learner": {"state_in": str(model), "state_out": str(model)}}
    fly("r3_weave", tmp_path / "a", overrides=over, quiet=True, plot=False)
    assert model.exists()
    from offboard.issgpr import ISSGPR
    n1 = ISSGPR.load(model).n_samples_
    fly("r3_weave", tmp_path / "b", overrides=over, quiet=True, plot=False)
    assert ISSGPR.load(model).n_samples_ > n1 > 0


def test_settled_after_counts_circuits_until_the_converged_band():
    from tools.experiments_r3 import settled_after
    rows = [{"per_circuit_m": [0.17, 0.11, 0.083]}, {"per_circuit_m": [0.07, 0.082, 0.06]},
            {"per_circuit_m": [0.059, 0.08, 0.075]}]
    assert settled_after(rows) == 3                        # 0.083 > 0.082: the third circuit is still outside
    rows[0]["per_circuit_m"][2] = 0.081
    assert settled_after(rows) == 2
    rows[0]["per_circuit_m"] = [0.05, 0.09, 0.06]          # an early dip does not count: a later circuit is out
    assert settled_after(rows) == 2
    assert settled_after([{"per_circuit_m": []}, {"per_circuit_m": [0.1]}]) is None


def test_l1_sweep_flies_the_learner_once_and_averages_seeds(tmp_path):
    from tools.experiments_r3 import run_sweep
    s = run_sweep(tmp_path, "l1", [5.0, 20.0], [1, 2], 1, {"duration": 3.0})
    w0, w1 = s["rows"][0]["weave"], s["rows"][1]["weave"]
    assert not (tmp_path / "l1-20" / "weave" / "seed1" / "fl+issgpr").exists()
    assert w0["fl+l1"] != w1["fl+l1"]
    # every row's per-seed figures are those of the flights behind it, read back from
    # their logs: fl+l1 flown at the row's own omega_c, fl+issgpr (omega_c plays no
    # part in it) where it was flown, under the first value
    for row in s["rows"]:
        for kind, metric, key in (("weave", weave_metrics, "mean_error_m"), ("yaw", yaw_metrics, "mean_speed_m_s")):
            for sd in ("seed1", "seed2"):
                l1_run = tmp_path / f"l1-{row['value']:g}" / kind / sd / "fl+l1" / "trial1"
                ml_run = tmp_path / "l1-5" / kind / sd / "fl+issgpr" / "trial1"
                assert load_config(l1_run / "config.yaml").l1.omega_c == row["value"]
                got = row[kind]["per_seed"][sd]
                assert got["fl+l1"] == pytest.approx(metric(l1_run)[key], rel=1e-12), (row["value"], kind, sd)
                assert got["fl+issgpr"] == pytest.approx(metric(ml_run)[key], rel=1e-12), (row["value"], kind, sd)
    per = w1["per_seed"]
    assert set(per) == {"seed1", "seed2"}
    assert w1["fl+l1"] == pytest.approx((per["seed1"]["fl+l1"] + per["seed2"]["fl+l1"]) / 2)
    assert w1["reduction_vs_l1"] == pytest.approx(1 - w1["fl+issgpr"] / w1["fl+l1"])
    assert (tmp_path / "sweep_l1.json").exists() and (tmp_path / "sweep_l1.png").exists()
