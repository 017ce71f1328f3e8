"""tools/logtools.py: quadfl log dump, quadfl plot, quadfl link-trace."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

import mavlink_dialect as md
from mavlink_dialect.tlog import TlogWriter, read_tlog
from tools import logtools as lt
from tools.flight import fly
from vehicle_sil.link import load_trace

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
ARDUPILOT = SHARED / "ardupilot-mav1-capture.tlog"
BATTERY = SHARED / "mav2-battery-status.tlog"
PY = sys.executable
REPO = Path(__file__).resolve().parents[1]


def shared(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared test data {path} not present")
    return path


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lt") / "run"
    fly("r1_step", out, overrides={"duration": 2.0}, quiet=True, plot=False)
    return out


def dump_lines(capsys, *args, **kw):
    code = lt.main_dump(*args, **kw)
    cap = capsys.readouterr()
    return code, cap.out.splitlines(), cap.err.splitlines()


def fields_of(line: str) -> dict:
    """name=value pairs of a text dump line (values without spaces in our messages)."""
    return dict(tok.split("=", 1) for tok in line.split()[3:])


# ----------------------------------------------------------------- dump --

def test_dump_shows_our_dialect_with_sane_fields(run, capsys):
    code, out, err = dump_lines(capsys, run / "vehicle.tlog")
    assert code == 0
    n = sum(1 for _ in read_tlog(run / "vehicle.tlog"))
    assert len(out) == n
    truth = [l for l in out if l.split()[2] == "SIM_TRUTH"]
    snap = [l for l in out if l.split()[2] == "FL_SNAP_FF"]
    assert len(truth) == 1000 and snap                # 2 s at 500 Hz
    t, src, typ = truth[-1].split()[:3]
    assert src == "1/25" and len(t.split(".")[1]) == 6
    f = fields_of(truth[-1])
    assert int(f["time_usec"]) == round(float(t) * 1e6)
    q = json.loads(f["q"])
    assert abs(math.fsum(x * x for x in q) - 1) < 1e-5
    assert 5 < float(f["u"]) < 15                      # about hover thrust, m/s^2
    p = json.loads(f["p"])
    assert len(p) == 3 and all(abs(x) < 10 for x in p)
    s = fields_of(snap[0])
    assert snap[0].split()[1] == f"{md.GROUND_SYSID}/{md.GROUND_COMPID}"
    assert len(json.loads(s["s_ff"])) == 3 and all(math.isfinite(x) for x in json.loads(s["s_ff"]))
    assert "psi" in s and "psi_ddot" in s
    assert len(err) == 1 and err[-1].startswith(f"{run / 'vehicle.tlog'}: {n} records decoded")
    assert "decoded" in err[-1] and "0 bad stretches" in err[-1] and "0 truncated bytes" in err[-1]


def test_dump_json_lines_parse(run, capsys):
    code, out, err = dump_lines(capsys, run / "vehicle.tlog", json_lines=True)
    assert code == 0
    recs = [json.loads(l) for l in out]
    assert {"t_us", "src", "type", "fields"} <= set(recs[0])
    truth = [r for r in recs if r["type"] == "SIM_TRUTH"]
    assert truth[0]["src"] == [1, 25]
    assert all(r["t_us"] == r["fields"]["time_usec"] for r in truth)
    assert isinstance(truth[5]["fields"]["u"], float) and len(truth[5]["fields"]["q"]) == 4
    hb = next(r for r in recs if r["type"] == "HEARTBEAT")
    assert hb["fields"]["type"] == 2                    # MAV_TYPE_QUADROTOR: a field named type, kept apart


def test_dump_types_filter(run, capsys):
    code, out, err = dump_lines(capsys, run / "offboard.tlog", types={"fl_snap_ff", "ODOMETRY"})
    assert code == 0 and out
    assert {l.split()[2] for l in out} == {"FL_SNAP_FF", "ODOMETRY"}
    assert err[-1].endswith(f"; {len(out)} shown")
    code, out, err = dump_lines(capsys, run / "offboard.tlog", types=lt.parse_types("SIM_TRUHT"))
    assert code == 2 and out == [] and len(err) == 1
    assert "no message SIM_TRUHT" in err[0] and "SIM_TRUTH" in err[0]


def test_dump_json_nan_is_null(tmp_path, capsys):
    mod = md.dialect()
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    with TlogWriter(tmp_path / "nan.tlog") as w:
        w.write(4, mod.MAVLink_fl_snap_ff_message(4, [1.5, float("nan"), float("inf")], float("nan"),
                                                  0.25, 0.0).pack(mav))
    code, out, _ = dump_lines(capsys, tmp_path / "nan.tlog", json_lines=True)
    assert code == 0
    rec = json.loads(out[0])
    assert rec["fields"]["s_ff"] == [1.5, None, None] and rec["fields"]["psi"] is None
    assert rec["fields"]["psi_dot"] == 0.25 and rec["src"] == [md.GROUND_SYSID, md.GROUND_COMPID]
    code, out, _ = dump_lines(capsys, tmp_path / "nan.tlog")
    ids = f"{md.GROUND_SYSID}/{md.GROUND_COMPID}"
    assert "s_ff=[1.5,nan,inf]" in out[0] and out[0].startswith(f"0.000004 {ids} FL_SNAP_FF ")


def test_dump_battery_record_from_others(capsys):
    code, out, err = dump_lines(capsys, shared(BATTERY))
    assert len(out) == 1 and out[0].split()[1:3] == ["1/1", "BATTERY_STATUS"]
    assert "battery_remaining=100" in out[0]
    assert code == 1 and "damaged log" in err[-1] and "14 bytes" in err[-1]    # trailing junk after it


def _assert_no_records(code, out, err, path):
    assert code == 2 and out == []
    assert err[-1] == f"{path}: {lt.NO_RECORDS}"
    assert "0 records decoded" in err[-2]
    assert not any("Traceback" in l for l in err)


def test_dump_broken_ardupilot_log(capsys):
    path = shared(ARDUPILOT)
    _assert_no_records(*dump_lines(capsys, path), path)


def test_dump_random_bytes_and_text(tmp_path, capsys):
    rnd = tmp_path / "random.tlog"
    rnd.write_bytes(os.urandom(20000))
    _assert_no_records(*dump_lines(capsys, rnd), rnd)
    txt = tmp_path / "notes.tlog"
    txt.write_text("this is a text file\n" * 200)
    _assert_no_records(*dump_lines(capsys, txt), txt)
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    _assert_no_records(*dump_lines(capsys, empty), empty)


def test_dump_missing_file_and_folder(tmp_path, capsys):
    code, out, err = dump_lines(capsys, tmp_path / "nope.tlog")
    assert code == 2 and out == [] and len(err) == 1 and "nope.tlog" in err[0] and "No such file" in err[0]
    code, out, err = dump_lines(capsys, tmp_path)
    assert code == 2 and len(err) == 1 and "folder" in err[0]
    with pytest.raises(lt.LogToolError):
        lt.dump(tmp_path / "nope.tlog")


def _record_start_after(data: bytes, offset: int) -> int:
    """Offset of the first record starting at or after `offset` (walking MAVLink 2 records)."""
    i = 0
    while i < offset:
        assert data[i + 8] == 0xFD
        i += 8 + 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
    return i


def test_dump_truncated_log(run, tmp_path, capsys):
    data = (run / "vehicle.tlog").read_bytes()
    start = _record_start_after(data, len(data) // 2)
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: start + 15])              # timestamp and part of the header of one record
    code, out, err = dump_lines(capsys, cut)
    n_before = sum(1 for _ in read_tlog(cut))
    assert code == 1 and len(out) == n_before > 0
    assert err[-1].startswith(f"{cut}: damaged log: it ends in the middle of a record (15 bytes ignored")
    assert "15 truncated bytes" in err[-2]
    assert not any("Traceback" in l for l in err)
    with pytest.raises(lt.LogToolError) as e:
        list(lt.dump(cut))
    assert e.value.exit_code == 1


def test_dump_file_ending_in_a_mavlink1_marker(run, tmp_path, capsys):
    """A last byte 0xFE (a MAVLink 1 record cut after its start marker) stops the tlog
    reader with an IndexError: still one clear line."""
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(os.urandom(3000) + b"\xfe")
    _assert_no_records(*dump_lines(capsys, junk), junk)
    cut = tmp_path / "cut1.tlog"
    cut.write_bytes((run / "vehicle.tlog").read_bytes() + bytes(8) + b"\xfe")
    code, out, err = dump_lines(capsys, cut)
    assert code == 1 and len(out) == sum(1 for _ in read_tlog(run / "vehicle.tlog"))
    assert err[-1].startswith(f"{cut}: damaged log: it ends in the middle of a record")


def test_dump_cli_subprocess(tmp_path):
    rnd = tmp_path / "random.tlog"
    rnd.write_bytes(os.urandom(5000))
    paths = [rnd] + ([ARDUPILOT] if ARDUPILOT.is_file() else [])
    for path in paths:
        p = subprocess.run([PY, "-m", "tools.logtools", "dump", str(path)], capture_output=True, text=True,
                           timeout=60, cwd=tmp_path)
        assert p.returncode == 2 and p.stdout == ""
        assert p.stderr.splitlines()[-1] == f"logtools: {path}: {lt.NO_RECORDS}"
        assert "Traceback" not in p.stderr


def test_dump_cli_subprocess_ok(run, tmp_path):
    p = subprocess.run([PY, "-m", "tools.logtools", "log", "dump", str(run / "offboard.tlog"), "--json",
                        "--types", "FL_SNAP_FF"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    recs = [json.loads(l) for l in p.stdout.splitlines()]
    assert recs and all(r["type"] == "FL_SNAP_FF" for r in recs)


# ----------------------------------------------------------------- plot --

def test_plot_writes_flight_png(run, capsys):
    png = run / "flight.png"
    if png.exists():
        png.unlink()
    assert lt.main_plot(run) == 0
    assert png.is_file() and png.stat().st_size > 10000
    assert capsys.readouterr().out.strip() == f"figure: {png}"


def test_plot_without_logs(tmp_path, capsys):
    assert lt.main_plot(tmp_path) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "not a run folder" in err[0] and "vehicle.tlog" in err[0]
    assert lt.main_plot(tmp_path / "missing") == 2
    assert "no such run folder" in capsys.readouterr().err
    (tmp_path / "vehicle.tlog").write_bytes(os.urandom(3000))
    (tmp_path / "offboard.tlog").write_bytes(os.urandom(3000))
    assert lt.main_plot(tmp_path) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and lt.NO_RECORDS in err[0]


def test_quadfl_log_tools_errors_carry_the_prefix(tmp_path):
    """quadfl plot, link-trace and log dump print their problems as quadfl: ..., as every command does."""
    for args, words in ((["plot", str(tmp_path / "missing")], "no such run folder"),
                        (["link-trace", str(tmp_path)], "not a run folder"),
                        (["log", "dump", str(tmp_path / "x.tlog")], "x.tlog")):
        p = subprocess.run([PY, "-m", "tools.quadfl", *args], capture_output=True, text=True, timeout=60,
                           cwd=tmp_path)
        lines = p.stderr.splitlines()
        assert p.returncode == 2 and len(lines) == 1, p.stderr
        assert lines[0].startswith("quadfl: ") and words in lines[0], lines[0]


# ----------------------------------------------------------- link trace --

def test_link_trace_of_a_lockstep_run(run, tmp_path, capsys):
    out = tmp_path / "trace"
    assert lt.main_link_trace(run, out) == 0
    printed = capsys.readouterr().out
    assert "downlink:" in printed and "uplink:" in printed
    up, down = lt.extract_trace(run)
    assert len(down) > 390 and len(up) > 195       # 100 Hz poses and their answers for 2 s
    for rows in (up, down):
        assert rows.lost == 0 and rows.duplicates == 0 and rows.stray == 0
        assert [r.seq for r in rows] == list(range(len(rows)))
        assert all(r.t_arrive_us is not None for r in rows)
        assert set(rows.delays_us()) == {10000}
    assert {r.msg for r in down} >= {"ODOMETRY", "FL_VEHICLE_STATE", "HEARTBEAT"}
    assert {r.msg for r in up} >= {"FL_SNAP_FF", "FL_DISTURBANCE", "HEARTBEAT"}
    for name, rows in (("uplink.csv", up), ("downlink.csv", down)):
        delays = load_trace(out / name)
        assert delays == [10000] * len(rows)
    readme = (out / "README.txt").read_text()
    assert "pose time + the configured downlink latency" in readme and "TIMESYNC" in readme
    assert "min 20000 / median 20000 / max 20000 us" in readme        # measured round trip


def test_link_trace_default_folder_is_the_run(run):
    up, down, out = lt.write_trace(run)
    assert out == run and (run / "uplink.csv").is_file() and (run / "downlink.csv").is_file()
    assert len(load_trace(run / "downlink.csv")) == len(down)


def test_link_trace_errors(tmp_path, capsys):
    assert lt.main_link_trace(tmp_path) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "not a run folder" in err[0]
    (tmp_path / "vehicle.tlog").write_bytes(os.urandom(3000))
    (tmp_path / "offboard.tlog").write_bytes(b"")
    (tmp_path / "config.yaml").write_text("link: {uplink_latency_ms: 10, downlink_latency_ms: 10}\n")
    assert lt.main_link_trace(tmp_path) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0] == f"{tmp_path / 'vehicle.tlog'}: {lt.NO_RECORDS}"


# A synthetic run with honest sequence numbers: losses (one gap longer than 256
# packets), duplicates, and seq wrapping several times in each direction.

L = 10_000     # us, each way
POSE_US = 10_000


class _Stream:
    def __init__(self, sysid, compid):
        self.mav = md.new_mavlink(sysid, compid)

    def pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf


def _synthetic_run(d: Path, n_poses: int, lost_down: set, lost_up: set, dup_down: set,
                   short_end: bool = False):
    """Logs as the two nodes write them in lockstep (FL_VEHICLE_STATE standing in for the pose).

    The vehicle's last tick is 2 L after the last pose, or at it with `short_end` (the
    last pose and the last answers are then still in flight)."""
    mod = md.dialect()
    veh, truth = _Stream(1, 1), _Stream(1, 25)
    gnd = _Stream(255, 190)
    vlog, glog = [], []                    # (t, order, bytes)
    t_end = (n_poses - 1) * POSE_US + (0 if short_end else 2 * L)

    def hb(kind):
        return mod.MAVLink_heartbeat_message(kind, 0, 0, 0, 4, 3)

    hello = lambda role: mod.MAVLink_fl_hello_message(md.DIALECT_HASH, 1, 1, role)  # noqa: E731
    g_hs = [gnd.pack(hb(6)), gnd.pack(hello(2))]
    v_hs = [veh.pack(hb(2)), veh.pack(hello(1))]
    glog += [(0, 0, b) for b in g_hs] + [(0, 1, b) for b in v_hs]
    vlog += [(0, 0, b) for b in v_hs]
    expect_down, expect_up = [], []        # (t_send, t_arrive or None), packets in flight at the end left out
    n_down = 0
    for k in range(n_poses):
        t = k * POSE_US
        sent = [veh.pack(mod.MAVLink_fl_vehicle_state_message(t, 9.81, 0.0, 9.81, 1))]
        if k % 100 == 0:
            sent.append(veh.pack(hb(2)))
        pose_got = False
        for j, b in enumerate(sent):
            vlog.append((t, 2, b))
            got = n_down not in lost_down and t + L <= t_end
            if t + L <= t_end:
                expect_down.append((t, t + L if got else None))
            if got:
                pose_got |= j == 0
                for c in range(2 if n_down in dup_down else 1):
                    glog.append((t, 2 + 2 * j + c, b))
            n_down += 1
        if not pose_got:
            continue                        # the pose was lost (or is in flight): no answer
        ans = gnd.pack(mod.MAVLink_fl_snap_ff_message(t, [0.0, 1.0, 2.0], 0.0, 0.0, 0.0))
        glog.append((t, 9, ans))
        if t + 2 * L > t_end:
            continue
        got = len(expect_up) not in lost_up
        expect_up.append((t + L, t + 2 * L if got else None))
        if got:
            vlog.append((t + 2 * L, 1, ans))
    for t in range(0, t_end + 1, 2000):
        vlog.append((t, 3, truth.pack(mod.MAVLink_sim_truth_message(t, [0.0] * 3, [0.0] * 3,
                                                                    [1.0, 0, 0, 0], [0.0] * 3, 9.81))))
    for name, recs in (("vehicle.tlog", vlog), ("offboard.tlog", glog)):
        with TlogWriter(d / name) as w:
            for t, _, b in sorted(recs, key=lambda r: (r[0], r[1])):
                w.write(t, b)
    (d / "config.yaml").write_text("link: {uplink_latency_ms: 10.0, downlink_latency_ms: 10.0}\n")
    (d / "summary.json").write_text(json.dumps({"run": {"clock": "lockstep"}}))
    return expect_down, expect_up


def test_link_trace_losses_duplicates_and_seq_wrap(tmp_path):
    lost_down = {5, 6, 7, 300} | set(range(400, 700))   # 300 in a row: longer than a seq cycle
    lost_up = {3, 50, 51, 280}
    dup_down = {10, 11, 260}
    exp_down, exp_up = _synthetic_run(tmp_path, 1200, lost_down, lost_up, dup_down)
    up, down = lt.extract_trace(tmp_path)
    assert [(r.t_send_us, r.t_arrive_us) for r in down] == exp_down
    assert [(r.t_send_us, r.t_arrive_us) for r in up] == exp_up
    assert down.lost == len(lost_down) and down.duplicates == len(dup_down) and down.stray == 0
    assert up.lost == len(lost_up) and up.duplicates == 0 and up.stray == 0
    assert len(down) > 3 * 256 and len(up) > 2 * 256
    assert down.left_out == 2 and up.left_out == 2      # the hellos and heartbeats before them
    lt.write_trace(tmp_path, tmp_path / "tr")
    d = load_trace(tmp_path / "tr" / "downlink.csv")
    assert [i for i, x in enumerate(d) if x is None] == sorted(lost_down)
    assert set(x for x in d if x is not None) == {L}


def test_link_trace_leaves_out_packets_in_flight_at_the_end(tmp_path):
    exp_down, exp_up = _synthetic_run(tmp_path, 50, set(), set(), set(), short_end=True)
    up, down = lt.extract_trace(tmp_path)
    # the last pose cannot have reached the ground, nor the last answer the law, by the last tick
    assert [(r.t_send_us, r.t_arrive_us) for r in down] == exp_down and len(exp_down) == 50
    assert [(r.t_send_us, r.t_arrive_us) for r in up] == exp_up and len(exp_up) == 48
    assert down.in_flight == 1 and up.in_flight == 1 and down.lost == up.lost == 0


def test_match_stream_in_order_with_wrap_dups_and_reorder():
    n = 1000
    keys = [(1, j % 256, b"") for j in range(n)]          # identical payloads: only seq tells them apart
    t = list(range(0, 10 * n, 10))
    # lose 10..19 and 500..799 (300 in a row), duplicate 30, swap 40/41
    recv = [j for j in range(n) if not (10 <= j < 20 or 500 <= j < 800)]
    i30 = recv.index(30)
    recv.insert(i30 + 1, 30)
    i40 = recv.index(40)
    recv[i40], recv[i40 + 1] = recv[i40 + 1], recv[i40]
    upper = [t[j] + 5 for j in recv]
    first, dups, stray = lt.match_stream(keys, t, [keys[j] for j in recv], upper)
    assert dups == 1 and stray == 0
    got = {j for j, f in enumerate(first) if f is not None}
    assert got == set(recv)
    assert all(recv[f] == j for j, f in enumerate(first) if f is not None)
    # without time bounds: in order, a gap shorter than a seq cycle is still fine
    recv2 = [j for j in range(n) if not 10 <= j < 200]
    first2, dups2, _ = lt.match_stream(keys, t, [keys[j] for j in recv2], [None] * len(recv2))
    assert dups2 == 0 and {j for j, f in enumerate(first2) if f is not None} == set(recv2)


def test_module_parser_matches_the_quadfl_commands():
    ap = lt.build_parser()
    a = ap.parse_args(["log", "dump", "x.tlog", "--json", "--types", "A,B"])
    assert a.cmd == "log" and a.json and lt.parse_types(a.types) == {"A", "B"}
    a = ap.parse_args(["link-trace", "runs/x", "--out", "tr"])
    assert a.cmd == "link-trace" and a.out == Path("tr")
    assert ap.parse_args(["plot", "runs/x"]).out is None


def test_realtime_run_with_timesync_gives_measured_traces(tmp_path):
    """In realtime the ground runs TIMESYNC and stamps its log on the vehicle
    clock: the extracted per-packet delays are measured, about the emulated
    10 ms each way plus the loopback and the loop's own lateness."""
    import json
    import statistics

    from tools.logtools import extract_trace
    from tools.flight import fly
    fly("hover", tmp_path, clock="realtime", overrides={"duration": 2.0}, quiet=True, plot=False)
    g = json.loads((tmp_path / "offboard_stats.json").read_text())
    assert g["log_clock"].startswith("vehicle") and g["timesync"]["samples"] >= 1
    assert 10_000 <= g["timesync"]["best_rtt_us"] < 100_000       # two 10 ms links at least
    up, down = extract_trace(tmp_path)
    for rows in (up, down):
        d = rows.delays_us()
        assert len(d) > 100
        assert 8_000 <= statistics.median(d) <= 30_000, (rows.direction, statistics.median(d))
