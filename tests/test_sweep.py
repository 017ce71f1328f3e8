"""The sweep engine (tools/sweep.py, tools/backends.py): the grid and its ids,
one definition per folder, failures as rows, resumption after a killed
driver, and the same table from one worker, two workers and Ray.

The flights are 1.5 s of the R1 step (the step at 0.5 s) (lockstep, deterministic with a seed)."""
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from configs.schema import ConfigError
from tools.sweep import definition, expand, parse_grid, parse_seeds, parse_values

PY = sys.executable
REPO = Path(__file__).resolve().parents[1]
SHORT = ["--set", "duration=1.5", "--set", "trajectory.at=0.5", "--set", "link.downlink_latency_ms=5"]


def quadfl(*args, timeout=240, **kw):
    return subprocess.run([PY, "-m", "tools.quadfl", *args], capture_output=True, text=True, timeout=timeout,
                          cwd=kw.pop("cwd", REPO), **kw)


def table(out: Path) -> list[dict]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------ the grid ---

def test_values_are_comma_lists_or_yaml_flow_lists():
    assert parse_values("k", "0,10,20") == [0, 10, 20]
    assert parse_values("k", "fl,so3") == ["fl", "so3"]
    assert parse_values("k", "[[1,2,3],[4,5,6]]") == [[1, 2, 3], [4, 5, 6]]
    assert parse_values("k", "0.5, 1e-3") == [0.5, 0.001]
    for bad in ("", "1,,2", "[1,2", "{a: 1}", "1,1"):
        with pytest.raises(ConfigError):
            parse_values("k", bad)


def test_seeds_take_lists_and_ranges():
    assert parse_seeds("1,2") == [1, 2]
    assert parse_seeds("1-4") == [1, 2, 3, 4]
    assert parse_seeds("3,1-2") == [3, 1, 2]
    for bad in ("x", "3-1", "1,1", "1-"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)


def test_grid_expands_to_the_product_with_ids_of_the_definition_not_the_order():
    g = parse_grid(["link.uplink_latency_ms=5,20", "link.uplink.loss=0,0.1,0.3"])
    d = definition("r1_step", g, [1, 2], {"duration": 1.0})
    pts = [c[0] for c in expand(d)]
    assert len(pts) == 2 * 3 * 2
    assert {(p.values["link.uplink_latency_ms"], p.values["link.uplink.loss"], p.values["seed"]) for p in pts} == \
        {(a, b, s) for a in (5, 20) for b in (0, 0.1, 0.3) for s in (1, 2)}
    assert len({p.id for p in pts}) == len(pts) and all(p.folder == f"runs/{p.id}" for p in pts)
    p = next(p for p in pts if p.values == {"link.uplink_latency_ms": 20, "link.uplink.loss": 0.1, "seed": 2})
    assert p.overrides["link"]["uplink_latency_ms"] == 20 and p.overrides["link"]["uplink"]["loss"] == 0.1
    assert p.overrides["seed"] == 2 and p.overrides["duration"] == 1.0
    # the same point in a grid written in another order, or with more values, keeps its id
    g2 = parse_grid(["link.uplink.loss=0.3,0.1", "link.uplink_latency_ms=20,50"])
    ids2 = {(q.values["link.uplink_latency_ms"], q.values["link.uplink.loss"], q.values["seed"]): q.id
            for q in (c[0] for c in expand(definition("r1_step", g2, [2], {"duration": 1.0})))}
    assert ids2[(20, 0.1, 2)] == p.id
    # but another fixed override or scenario is another point
    other = [c[0] for c in expand(definition("r1_step", g, [2], {"duration": 2.0}))]
    assert p.id not in {q.id for q in other}


def test_an_unknown_key_is_refused_naming_it():
    with pytest.raises(ConfigError, match=r"--grid link\.uplink_latncy_ms: .*uplink_latency_ms"):
        definition("r1_step", {"link.uplink_latncy_ms": [1]}, [1], {})


def test_bad_input_is_one_line(tmp_path):
    for args, what in ((["r1_step", "--grid", "link.nope=1,2"], "--grid link.nope"),
                       (["r1_step", "--grid", "control.k1=[[1,2"], "cannot read"),
                       (["r1_step", "--grid", "nokeyvalue"], "KEY=VALUES"),
                       (["r1_step", "--grid", "seed=1,2"], "--seeds"),
                       (["r1_step", "--grid", "duration=1", "--seeds", "2-1"], "backwards"),
                       (["no_such_scenario", "--grid", "duration=1"], "unknown scenario"),
                       (["r1_step"], "at least one --grid"),
                       (["plot", str(tmp_path), "--x", "a", "--y", "b"], "no results.csv")):
        p = quadfl("sweep", *args, "--out", str(tmp_path / "s"), timeout=60)
        lines = p.stderr.splitlines()
        assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("quadfl: ") and what in lines[0], \
            (args, p.stderr)


# ----------------------------------------------------- flying sweeps ---

def test_a_changed_definition_is_refused_and_a_failing_point_is_a_row(tmp_path):
    """One point's configuration is refused (a loss out of range): it is a
    row with status failed and its reason, the others fly, the exit code is 1.
    The same folder with another grid is refused in one line."""
    out = tmp_path / "s"
    p = quadfl("sweep", "r1_step", "--grid", "link.uplink.loss=0,5", *SHORT, "--out", str(out), "--workers", "2",
               "--plots")
    assert p.returncode == 1, p.stderr
    rows = table(out)
    assert [r["link.uplink.loss"] for r in rows] == ["0", "5"]
    ok, bad = rows
    assert ok["status"] == "ok" and float(ok["step.max_cross_track_m"]) > 0
    # --plots: the flown point's figure, drawn once the flights were done; none for the failed one
    assert (out / ok["folder"] / "flight.png").stat().st_size > 10000
    assert not (out / bad["folder"] / "flight.png").exists()
    assert bad["status"] == "failed" and "loss" in bad["error"] and bad["step.max_cross_track_m"] == ""
    assert "1 of 2 flights failed" in p.stderr and "Traceback" not in p.stderr
    assert json.loads((out / "sweep.json").read_text())["definition"]["grid"] == {"link.uplink.loss": [0, 5]}
    p = quadfl("sweep", "r1_step", "--grid", "link.uplink.loss=0,0.1", *SHORT, "--out", str(out), "--plots",
               timeout=60)
    lines = p.stderr.splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "another definition (differs in: grid)" in lines[0], p.stderr
    assert len(table(out)) == 2


def test_a_killed_driver_resumes_with_every_point_exactly_once(tmp_path):
    """The driver is killed (SIGKILL) once the first flights are complete;
    no flight outlives it; the same command again flies the rest, skips
    the complete ones, and the table has every point once."""
    out = tmp_path / "s"
    args = ["sweep", "r1_step", "--grid", "link.uplink_latency_ms=5,10,15", "--seeds", "1,2", *SHORT,
            "--out", str(out), "--workers", "1"]
    drv = subprocess.Popen([PY, "-m", "tools.quadfl", *args], cwd=REPO, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    for line in drv.stderr:                        # plain progress lines: no terminal
        if line.startswith("[2/6]"):
            break
    deadline = time.monotonic() + 60               # a guard: the next flight starts within a second or two
    tree = descendants(drv.pid)                    # the pool worker and the flight it is flying
    while not any(str(out) in cmdline(p) for p in tree) and time.monotonic() < deadline:
        tree = descendants(drv.pid)
    assert any(str(out) in cmdline(p) for p in tree), "no flight was running when the driver was killed"
    drv.kill()
    drv.wait()
    for pid in tree:                               # each dies with its parent (PR_SET_PDEATHSIG)
        assert wait_gone(pid), f"{cmdline(pid)} outlived its killed driver"
    ids = [q["id"] for q in json.loads((out / "sweep.json").read_text())["points"]]
    done_before = [i for i in ids if (out / "runs" / i / "summary.json").is_file()]
    assert 2 <= len(done_before) < 6
    mtimes = {i: (out / "runs" / i / "summary.json").stat().st_mtime_ns for i in done_before}
    p = quadfl(*args)
    assert p.returncode == 0, p.stderr
    assert f"{len(done_before)} of 6 flights already complete, skipped" in p.stderr
    rows = table(out)
    assert len(rows) == 6 and len({r["id"] for r in rows}) == 6 and all(r["status"] == "ok" for r in rows)
    assert sorted(os.listdir(out / "runs")) == sorted(r["id"] for r in rows)
    for i, m in mtimes.items():                    # the complete ones were not flown again
        assert (out / "runs" / i / "summary.json").stat().st_mtime_ns == m


def descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = subprocess.run(["pgrep", "-P", str(todo.pop())], capture_output=True, text=True).stdout.split()
        out += [int(k) for k in kids]
        todo += [int(k) for k in kids]
    return out


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def wait_gone(pid: int, guard_s: float = 60.0) -> bool:
    """Wait for a process that is not our child to end (its pidfd becomes readable)."""
    import select
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        return bool(select.select([fd], [], [], guard_s)[0])
    finally:
        os.close(fd)


FIGURES_EXCLUDED = {"wall_s", "host", "commit", "python", "error", "stderr_tail"}


def _figures(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in FIGURES_EXCLUDED} for r in table(out)]


def _sim_truth(tlog: Path) -> bytes:
    """Every SIM_TRUTH packet of a vehicle log, as sent (the log's own record times aside)."""
    from tools.report import read_tlog
    pk = [m.get_msgbuf() for _, m in read_tlog(tlog) if m.get_type() == "SIM_TRUTH"]
    assert len(pk) > 400                           # 500 Hz over 1.5 s
    return b"".join(pk)


def test_one_worker_two_workers_and_ray_give_the_same_table(tmp_path):
    """results.csv's figures and SIM_TRUTH byte for byte: the local pool with
    1 and 2 workers and a local Ray of two CPUs bound to loopback."""
    pytest.importorskip("ray")
    grid = ["--grid", "link.uplink_latency_ms=5,20", "--seeds", "1,2", *SHORT]
    outs = {}
    for name, extra in (("w1", ["--workers", "1"]), ("w2", ["--workers", "2"]), ("ray", ["--backend", "ray", "--workers", "1"])):
        outs[name] = tmp_path / name
        p = quadfl("sweep", "r1_step", *grid, "--out", str(outs[name]), *extra)
        assert p.returncode == 0, (name, p.stderr)
    ref = _figures(outs["w1"])
    assert len(ref) == 4 and all(r["status"] == "ok" for r in ref)
    assert all(float(r["step.max_cross_track_m"]) > 0 for r in ref)
    for name in ("w2", "ray"):
        assert _figures(outs[name]) == ref, name
        for r in ref:
            a = _sim_truth(outs["w1"] / r["folder"] / "vehicle.tlog")
            assert a == _sim_truth(outs[name] / r["folder"] / "vehicle.tlog"), (name, r["folder"])
    # Ray's flights came back as folders of their own, with their config and summary
    r0 = ref[0]["folder"]
    assert json.loads((outs["ray"] / r0 / "point.json").read_text())["status"] == "ok"
    assert (outs["ray"] / r0 / "config.yaml").is_file()


def test_run_figures_that_cannot_be_drawn_are_named_in_one_line_after_all_were_tried(tmp_path):
    from tools.flight import FlyError
    from tools.sweep import draw_flight_pngs
    folders = [tmp_path / "a", tmp_path / "b", tmp_path / "c"]
    for f in folders:
        f.mkdir()                                  # no summary.json: nothing to draw from
    for workers in (1, 2):
        with pytest.raises(FlyError, match=r"^3 of 3 run figures could not be drawn; first .*/a: "
                                           r"FileNotFoundError"):
            draw_flight_pngs(folders, workers)
    draw_flight_pngs([], 2)                        # nothing missing: nothing to do
