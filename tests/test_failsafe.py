"""The link broken on purpose: blackouts, loss, the offboard-loss failsafe."""
import numpy as np

from mavlink_dialect.tlog import read_tlog
from tools.flight import fly
from tools.report import load_truth

FL_MODE_FLY, FL_MODE_FAILSAFE = 1, 2


def test_uplink_blackout_trips_failsafe_and_recovers(tmp_path):
    """A 0.5 s uplink blackout in hover: failsafe within the hold time (0.2 s)
    plus one tick of the last command delivered, the vehicle stays within
    0.5 m, and it flies the mission again when the link returns; the mode shows
    in FL_VEHICLE_STATE at once, in HEARTBEAT from the next one, in STATUSTEXT."""
    over = {"duration": 6.0, "link": {"uplink": {"blackouts": [[3.0, 0.5]]}}}
    fly("hover", tmp_path, overrides=over, quiet=True, plot=False)
    recs = list(read_tlog(tmp_path / "vehicle.tlog"))
    cmd_t = [t for t, m in recs if m.get_type() == "FL_SNAP_FF"]          # delivery times
    last_before = max(t for t in cmd_t if t < 3.5e6)
    first_after = min(t for t in cmd_t if t > 3.0e6 + 0.2e6)
    states = [(m.time_usec, m.mode) for t, m in recs if m.get_type() == "FL_VEHICLE_STATE"]
    texts = [(t, m.text) for t, m in recs if m.get_type() == "STATUSTEXT"]
    t_fs = next(t for t, txt in texts if "FAILSAFE" in txt)
    assert last_before + 200_000 < t_fs <= last_before + 200_000 + 2_000
    # FL_VEHICLE_STATE: failsafe in the first pose after the switch, fly after the link returns
    fs_states = [t for t, mode in states if mode == FL_MODE_FAILSAFE]
    assert fs_states and min(fs_states) - t_fs < 10_000 + 1
    assert max(fs_states) < first_after + 10_000
    assert states[-1][1] == FL_MODE_FLY
    hbs = [(t, m.custom_mode) for t, m in recs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    next_hb = next((t, mode) for t, mode in hbs if t >= t_fs)
    assert next_hb[1] == FL_MODE_FAILSAFE or next_hb[0] > max(fs_states)
    assert any("FLY" in txt for t, txt in texts if t > t_fs)
    tr = load_truth(tmp_path / "vehicle.tlog")
    assert np.linalg.norm(tr.p_w, axis=1).max() < 0.5
    assert np.linalg.norm(tr.p_w[-1]) < 0.02                            # back on station


def test_step_with_30_percent_loss_reaches_the_target(tmp_path):
    over = {"link": {"uplink": {"loss": 0.3}, "downlink": {"loss": 0.3}}}
    s = fly("r1_step", tmp_path, overrides=over, quiet=True, plot=False)
    st = s["figures"]["step"]
    assert st["final_position_error_m"] < 0.02 and st["final_yaw_error_rad"] < 0.02
    up = s["run"]["vehicle"]["uplink"]
    down = s["run"]["vehicle"]["downlink"]
    # the emulated loss is what was asked for (binomial, 4 sigma)
    for d in (up, down):
        n = d["sent"]
        assert abs(d["lost_random"] / n - 0.3) < 4 * np.sqrt(0.3 * 0.7 / n)
    # poses the downlink dropped were never answered: the ground saw only what arrived
    assert s["run"]["ground"]["counts"]["poses"] <= s["run"]["vehicle"]["counters"]["poses_sent"] * 0.8


def test_lossy_link_lockstep_is_deterministic(tmp_path):
    over = {"duration": 2.0, "trajectory": {"at": 0.3},
            "link": {"uplink": {"loss": 0.2, "jitter_ms": 4.0, "burst_len": 3.0},
                     "downlink": {"loss": 0.1, "jitter_ms": 2.0, "jitter_dist": "exponential"}}}
    a = fly("r1_step", tmp_path / "a", overrides=over, quiet=True, plot=False)
    b = fly("r1_step", tmp_path / "b", overrides=over, quiet=True, plot=False)
    ta = [m.get_msgbuf() for _, m in read_tlog(tmp_path / "a" / "vehicle.tlog") if m.get_type() == "SIM_TRUTH"]
    tb = [m.get_msgbuf() for _, m in read_tlog(tmp_path / "b" / "vehicle.tlog") if m.get_type() == "SIM_TRUTH"]
    assert ta == tb
    assert a["run"]["vehicle"]["uplink"] == b["run"]["vehicle"]["uplink"]


def test_link_options_on_the_command_line(tmp_path):
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-m", "tools.quadfl", "fly", "hover", "--duration", "2", "--quiet",
                        "--out", str(tmp_path), "--loss", "0.1:0.2", "--uplink-latency-ms", "15",
                        "--blackout", "1:0.1"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    from configs.schema import load_config
    cfg = load_config(tmp_path / "config.yaml")
    assert cfg.link.uplink.loss == 0.1 and cfg.link.downlink.loss == 0.2
    assert cfg.link.uplink_latency_ms == 15.0 and cfg.link.uplink.blackouts == ((1.0, 0.1),)
    for bad in (["--loss", "0.1:0.2:0.3"], ["--blackout", "3"], ["--loss", "x"], ["--loss", "1.5"]):
        p = subprocess.run([sys.executable, "-m", "tools.quadfl", "fly", "hover", "--out", str(tmp_path / "x"),
                            *bad], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_extracted_trace_replayed_reproduces_the_run(tmp_path):
    """A trace extracted from a lossy, jittery run (quadfl link-trace), flown
    again as the link (--link-trace, no parametric latency): every packet lands
    at the same tick, so the flight is the same, SIM_TRUTH bit for bit."""
    import subprocess
    import sys
    run = [sys.executable, "-m", "tools.quadfl"]
    a, b, tr = tmp_path / "a", tmp_path / "b", tmp_path / "trace"
    common = ["--duration", "3", "--quiet", "--set", "link.uplink.in_order=false"]
    for args in (["fly", "r1_step", "--out", str(a), "--jitter-ms", "4:0", "--loss", "0.1:0", *common],
                 ["link-trace", str(a), "--out", str(tr)],
                 ["fly", "r1_step", "--out", str(b), "--uplink-latency-ms", "0", "--downlink-latency-ms", "0",
                  "--link-trace", f"{tr / 'uplink.csv'}:{tr / 'downlink.csv'}", *common]):
        p = subprocess.run(run + args, capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
    ta = [m.get_msgbuf() for _, m in read_tlog(a / "vehicle.tlog") if m.get_type() == "SIM_TRUTH"]
    tb = [m.get_msgbuf() for _, m in read_tlog(b / "vehicle.tlog") if m.get_type() == "SIM_TRUTH"]
    assert len(ta) == 1500 and ta == tb
    # and the lossy link really was lossy: the trace holds losses
    assert ",\n" in (tr / "uplink.csv").read_text() or ",-1\n" in (tr / "uplink.csv").read_text()
