"""Files a scenario names (issue 11): paths relative to the YAML that names
them, absolute in a run's config.yaml, input files copied into the run folder
with their sha256; waypoints from a file; the ``samples`` kind (a CSV of
timed positions fitted through snap); and every bad input as one line naming
the file and the row."""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from configs import CONFIG_DIR
from configs.schema import ConfigError, config_hash, dump_yaml, input_files, load_config, resolve_paths
from offboard.kinds import make_trajectory

REPO = Path(__file__).resolve().parents[1]
SHIPPED_CSV = CONFIG_DIR / "trajectories" / "lissajous_samples.csv"
START = (0.0, 0.0, 1.5, 0.0)


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd, env=dict(os.environ, PYTHONPATH=str(REPO)))


def _smoothstep9(x):
    """0 to 1 with derivatives 1..4 zero at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x ** 5 * (126 - 420 * x + 540 * x ** 2 - 315 * x ** 3 + 70 * x ** 4)


def _move_csv(path: Path, T: float = 2.0, d=(0.3, -0.2, 0.1), yaw: bool = True, hz: float = 50.0) -> Path:
    """A rest-to-rest move from START by ``d`` over ``T`` s (a smoothstep of degree 9), at ``hz``."""
    t = np.arange(0.0, T + 1e-9, 1.0 / hz)
    s = _smoothstep9(t / T)
    lines = ["t,x,y,z" + (",yaw" if yaw else "")]
    for ti, si in zip(t, s):
        row = [ti, START[0] + d[0] * si, START[1] + d[1] * si, START[2] + d[2] * si] + ([0.5 * si] if yaw else [])
        lines.append(",".join(repr(float(v)) for v in row))
    path.write_text("\n".join(lines) + "\n")
    return path


def _scenario(path: Path, **trajectory) -> Path:
    path.write_text(yaml.safe_dump({"duration": 3.0, "trajectory": {"start": list(START), **trajectory}}))
    return path


def _samples(path, **keys):
    return make_trajectory(load_config("hover", {"trajectory": {"kind": "samples", "start": list(START),
                                                                "file": str(path), **keys}}).trajectory)


# ----------------------------------------------------------------- paths ---

def test_a_scenarios_paths_are_relative_to_it_and_set_paths_to_the_current_folder(tmp_path, monkeypatch):
    sub = tmp_path / "scenarios"
    sub.mkdir()
    (tmp_path / "elsewhere").mkdir()
    _scenario(sub / "s.yaml", kind="samples", file="../data/move.csv")
    text = (sub / "s.yaml").read_text() + "link:\n  uplink:\n    trace: traces/up.csv\n"
    (sub / "s.yaml").write_text(text)
    monkeypatch.chdir(tmp_path / "elsewhere")
    c = load_config(sub / "s.yaml")
    assert c.trajectory.file == str(tmp_path / "data" / "move.csv")
    assert c.link.uplink.trace == str(sub / "traces" / "up.csv")
    assert input_files(c) == [("trajectory.file", str(tmp_path / "data" / "move.csv")),
                              ("link.uplink.trace", str(sub / "traces" / "up.csv"))]
    # by a relative path to the scenario itself, too
    monkeypatch.chdir(tmp_path)
    assert load_config("scenarios/s.yaml").trajectory.file == str(tmp_path / "data" / "move.csv")
    # --set (no file names it): the current folder; absolute stays, ~ is the home folder
    assert load_config(sub / "s.yaml", {"trajectory": {"file": "x.csv"}}).trajectory.file == str(tmp_path / "x.csv")
    assert load_config(sub / "s.yaml", {"trajectory": {"file": "/a/b.csv"}}).trajectory.file == "/a/b.csv"
    assert load_config(sub / "s.yaml", {"trajectory": {"file": "~/b.csv"}}).trajectory.file == \
        str(Path.home() / "b.csv")
    # the resolved configuration holds absolute paths: it loads the same from anywhere
    dumped = tmp_path / "elsewhere" / "config.yaml"
    dumped.write_text(dump_yaml(c))
    monkeypatch.chdir(sub)
    again = load_config(dumped)
    assert again == c and config_hash(again) == config_hash(c)
    # an override file (quadfl experiment --config) resolves against its own folder
    assert resolve_paths({"link": {"uplink": {"trace": "t.csv"}}, "duration": 1}, "/x/y") == \
        {"link": {"uplink": {"trace": "/x/y/t.csv"}}, "duration": 1}


def test_shipped_scenarios_name_no_file_but_samples_csv():
    from configs.schema import shipped_scenarios
    named = {n: input_files(load_config(n)) for n in shipped_scenarios()}
    assert named.pop("samples_csv") == [("trajectory.file", str(SHIPPED_CSV))]
    assert all(v == [] for v in named.values()), named


def test_the_csv_ships_as_package_data():
    import tomllib
    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "trajectories/*.csv" in data["configs"]
    assert SHIPPED_CSV.is_file()


@pytest.fixture(scope="module")
def far_run(tmp_path_factory):
    """A scenario in a folder of its own naming its CSV relatively, flown (3 s)
    from an unrelated working folder."""
    root = tmp_path_factory.mktemp("far")
    (root / "mission" / "data").mkdir(parents=True)
    (root / "cwd").mkdir()
    _move_csv(root / "mission" / "data" / "move.csv")
    _scenario(root / "mission" / "move.yaml", kind="samples", file="data/move.csv", at=0.5)
    out = root / "run"
    p = _run("tools.quadfl", "fly", str(root / "mission" / "move.yaml"), "--duration", "3", "--quiet",
             "--out", str(out), cwd=root / "cwd")
    assert p.returncode == 0, p.stdout + p.stderr
    return root, out, p.stdout


def test_a_csv_named_relatively_flies_from_any_folder_and_is_copied_with_its_hash(far_run):
    root, out, stdout = far_run
    csv = root / "mission" / "data" / "move.csv"
    assert "max error per segment (mm): hover" in stdout and "samples" in stdout
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["trajectory"]["file"] == str(csv)                     # absolute
    s = json.loads((out / "summary.json").read_text())
    assert s["run"]["inputs"] == [{"key": "trajectory.file", "path": str(csv), "copied_as": "trajectory.file.csv",
                                   "sha256": hashlib.sha256(csv.read_bytes()).hexdigest()}]
    assert (out / "trajectory.file.csv").read_bytes() == csv.read_bytes()
    f = s["figures"]
    assert f["max_position_error_m"] < 0.01 and [g["name"] for g in f["segments"]] == ["hover", "samples", "hold"]


def test_a_run_folder_replays_anywhere_from_its_copy(far_run, tmp_path):
    root, out, _ = far_run
    moved = tmp_path / "moved"
    shutil.copytree(out, moved)
    (root / "mission" / "data" / "move.csv").rename(root / "mission" / "data" / "gone.csv")
    try:
        p = _run("offboard.cli", "replay", str(moved / "offboard.tlog"), cwd=tmp_path)
        assert p.returncode == 0 and "0 differences" in p.stdout, p.stdout + p.stderr
        # a copy that is not the file the run read is refused in one line
        (moved / "trajectory.file.csv").write_text((moved / "trajectory.file.csv").read_text() + "\n")
        p = _run("offboard.cli", "replay", str(moved / "offboard.tlog"), cwd=tmp_path)
        assert p.returncode == 2 and "sha256" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    finally:
        (root / "mission" / "data" / "gone.csv").rename(root / "mission" / "data" / "move.csv")


# -------------------------------------------------------- waypoints file ---

SQUARE = [[1.0, 0.0, 1.5, 0.5], [1.0, 1.0, 1.5, 1.0], [0.0, 1.0, 1.5, 2.0]]


def _wp(**keys):
    return make_trajectory(load_config("hover", {"trajectory": {"kind": "waypoints", "start": list(START),
                                                                **keys}}).trajectory)


@pytest.mark.parametrize("times", [None, [3.0, 5.0, 7.5]])
def test_waypoints_from_a_yaml_or_csv_file_fly_the_same_as_inline(tmp_path, times):
    inline = _wp(waypoints=SQUARE, times=times)
    doc = {"waypoints": SQUARE, **({"times": times} if times else {})}
    (tmp_path / "w.yaml").write_text(yaml.safe_dump(doc))
    head = "x,y,z,yaw" + (",t" if times else "")
    rows = [",".join(map(str, r + ([times[k]] if times else []))) for k, r in enumerate(SQUARE)]
    (tmp_path / "w.csv").write_text("\n".join(["# a comment", head, *rows, ""]))
    for f in ("w.yaml", "w.csv"):
        tr = _wp(file=str(tmp_path / f))
        assert tr.times == inline.times
        for t in np.linspace(0.0, inline.duration + 1.0, 37):
            a, b = tr.sample(t), inline.sample(t)
            assert np.array_equal(a.p_w, b.p_w) and np.array_equal(a.s_w, b.s_w) and a.psi == b.psi
    # a file without times takes trajectory.times
    (tmp_path / "n.csv").write_text("x,y,z,yaw\n" + "\n".join(",".join(map(str, r)) for r in SQUARE))
    assert _wp(file=str(tmp_path / "n.csv"), times=[3.0, 5.0, 7.5]).times == (3.0, 5.0, 7.5)


def test_waypoints_inline_or_from_a_file_exactly_one(tmp_path):
    (tmp_path / "w.yaml").write_text(yaml.safe_dump({"waypoints": SQUARE, "times": [3.0, 5.0, 7.5]}))
    for keys, words in (({}, "one of them"),
                        ({"waypoints": SQUARE, "file": str(tmp_path / "w.yaml")}, "not both"),
                        ({"file": str(tmp_path / "w.txt")}, "ends in .yaml, .yml, .csv")):
        with pytest.raises(ConfigError, match=words) as e:
            _wp(**keys)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="give them in one place"):
        _wp(file=str(tmp_path / "w.yaml"), times=[3.0, 5.0, 7.5])


# ---------------------------------------------------------- samples kind ---

def test_samples_pass_every_sample_at_rest_at_the_ends_continuous_through_snap(tmp_path):
    csv = _move_csv(tmp_path / "m.csv")
    d = np.loadtxt(csv, delimiter=",", skiprows=1)
    tr = _samples(csv, at=0.5)
    assert tr.duration == pytest.approx(2.5) and tr.start_pose == START
    for row in d:
        r = tr.sample(0.5 + row[0])
        assert np.abs(r.p_w - row[1:4]).max() < 1e-9 and abs(r.psi - row[4]) < 1e-9
    for t in (0.0, 0.5, 2.5, 4.0):                     # before, at both ends, after: at rest
        r = tr.sample(t)
        assert np.abs(np.concatenate([r.v_w, r.a_w, r.j_w, r.s_w, [r.psi_dot, r.psi_ddot]])).max() < 1e-9
    ts = np.r_[0.5, 2.5, 0.5 + d[1:-1:7, 0]]
    for t in ts:                                       # across the ends and the knots
        a, b = tr.sample(t - 1e-9), tr.sample(t + 1e-9)
        for x, y in ((a.p_w, b.p_w), (a.v_w, b.v_w), (a.a_w, b.a_w), (a.j_w, b.j_w), (a.s_w, b.s_w)):
            assert np.abs(x - y).max() < 1e-5
    # the derivatives are the position's: velocity against a central difference
    t, h = 1.3, 1e-5
    assert np.allclose(tr.sample(t).v_w, (tr.sample(t + h).p_w - tr.sample(t - h).p_w) / (2 * h), atol=1e-6)
    assert [s.name for s in tr.segments(3.0)] == ["hover", "samples", "hold"]


def test_the_shipped_csv_smoothed_keeps_to_its_samples_and_unwraps_yaw():
    c = load_config("samples_csv")
    tr = make_trajectory(c.trajectory)
    d = np.loadtxt(SHIPPED_CSV, delimiter=",", skiprows=1)
    fit = np.array([tr.sample(c.trajectory.at + t).p_w for t in d[:, 0]])
    assert np.linalg.norm(fit - d[:, 1:4], axis=1).max() < 0.001        # mm rounding, smoothed out
    psi = [tr.sample(t).psi for t in np.linspace(0, c.duration, 400)]
    assert np.all(np.diff(psi) > -1e-6) and psi[-1] == pytest.approx(2 * math.pi, abs=0.01)   # across +-pi
    assert tr.duration < c.duration
    # without smoothing, the rounding is differentiated four times: the envelope check refuses it
    from tools.envelope import check
    rough = make_trajectory(load_config("samples_csv", {"trajectory": {"smoothing": None}}).trajectory)
    assert not check(rough, c, dt=0.01).ok


def test_a_fit_beyond_the_tolerance_is_refused_naming_the_row(tmp_path):
    with pytest.raises(ValueError) as e:
        _samples(SHIPPED_CSV, smoothing=3.0)
    msg = str(e.value)
    assert msg.startswith(f"{SHIPPED_CSV}:") and "mm from the sample (trajectory.tolerance_m 10.0 mm)" in msg
    assert "smoothing 3 s is too strong" in msg and "\n" not in msg
    # data that do not begin at rest: the fit is held at rest there, and says so
    lines = SHIPPED_CSV.read_text().splitlines()
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join([lines[0], *lines[200:]]) + "\n")
    first = [float(x) for x in lines[200].split(",")]
    with pytest.raises(ValueError, match=r"cut.csv:\d+: the fit is .* do not begin at rest"):
        make_trajectory(load_config("hover", {"trajectory": {
            "kind": "samples", "start": first[1:4] + [first[4]], "file": str(cut), "smoothing": 0.5}}).trajectory)


def test_start_must_be_the_first_sample(tmp_path):
    csv = _move_csv(tmp_path / "m.csv")
    with pytest.raises(ValueError, match=r"m.csv:2: the first sample \(0.000, 0.000, 1.500\) is 20.0 mm from "
                                         r"trajectory.start"):
        make_trajectory(load_config("hover", {"trajectory": {"kind": "samples", "start": [0, 0, 1.52, 0],
                                                             "file": str(csv)}}).trajectory)
    with pytest.raises(ValueError, match="yaw"):
        make_trajectory(load_config("hover", {"trajectory": {"kind": "samples", "start": [0, 0, 1.5, 0.5],
                                                             "file": str(csv)}}).trajectory)
    # within tolerance: flown from start exactly (no jump out of the hover)
    tr = make_trajectory(load_config("hover", {"trajectory": {"kind": "samples", "start": [0, 0, 1.505, 0],
                                                              "file": str(csv)}}).trajectory)
    assert np.array_equal(tr.sample(1.0 + 1e-12).p_w.round(9), np.array([0, 0, 1.505]))


# ------------------------------------------------------------- bad input ---

MOVE = "t,x,y,z\n0,0,0,1.5\n1,0.1,0,1.5\n2,0.2,0,1.5\n"
BAD_SAMPLES = [
    ("t,x,y,z\n0,0,0,1.5\n1,0.1,0,1.5\n1,0.2,0,1.5\n", r":4: t = 1 s does not increase on the row before"),
    ("t,x,y,z\n0,0,0,1.5\n1,nan,0,1.5\n", r":3: column x is nan: every value must be a finite number"),
    ("t,x,y,z\n0,0,0,1.5\n1,0.1,0,inf\n", r":3: column z is inf: every value must be a finite number"),
    ("t,x,y,z\n0,0,0,1.5\n", r": 1 sample row: a path needs at least two"),
    ("t,x,y\n0,0,0\n1,0.1,0\n", r":1: no column 'z': the header 't,x,y' must name t, x, y, z"),
    ("t,x,y,z,yaww\n0,0,0,1.5,0\n", r":1: unknown column 'yaww'"),
    ("t,x,y,z\n0,0,0,1.5\n1,0.1,1.5\n", r":3: 3 values, but the header has 4 columns"),
    ("t,x,y,z\n0,0,0,1.5\n1,0.1,x,1.5\n", r":3: column y: 'x' is not a number"),
    ("", r": empty: expected a header"),
]


@pytest.mark.parametrize("text, words", BAD_SAMPLES)
def test_bad_samples_get_one_line_naming_the_file_and_row(tmp_path, text, words):
    (tmp_path / "s.csv").write_text(text)
    with pytest.raises(ValueError, match="^" + re.escape(str(tmp_path / "s.csv")) + words) as e:
        _samples(tmp_path / "s.csv")
    assert "\n" not in str(e.value)


BAD_WAYPOINTS = [
    ("w.csv", "x,y,z,yaw,t\n1,0,1.5,0,3\n2,0,1.5,0,3\n", r"w.csv:3: t = 3 s does not increase on the row before"),
    ("w.csv", "x,y,z,yaw,t\n1,0,1.5,0,0.5\n", r"w.csv:2: t = 0.5 s is not after trajectory.at = 1 s"),
    ("w.csv", "x,y,z,yaw\n1,0,1.5,0\n1,0,1.5,0\n", r"w.csv:3: the same waypoint as .*w.csv:2, with no time"),
    ("w.csv", "x,y,z,yaw\n0,0,1.5,0\n0,0,1.5,0\n", r"w.csv:3: the same waypoint as the start pose"),
    ("w.csv", "x,y,z,yaw\n1,0,-inf,0\n", r"w.csv:2: column z is -inf"),
    ("w.csv", "x,y,z\n1,0,1.5\n", r"w.csv:1: no column 'yaw'"),
    ("w.csv", "x,y,z,yaw\n", r"w.csv: no waypoint rows after the header"),
    ("w.csv", "x,y,z,yaw\n0,0,1.5,0\n", r"w.csv: no waypoint besides the start pose"),
    ("w.yaml", "waypoints: [[1, 0, 1.5, 0], [1, 0, 1.5, 0]]\n", r"w.yaml: waypoints\[1\]: the same waypoint as "),
    ("w.yaml", "waypoints: [[1, 0, .nan, 0]]\n", r"w.yaml: waypoints\[0\] is nan"),
    ("w.yaml", "waypoints: [[1, 0, 1.5, 0], [2, 0, 1.5, 0]]\ntimes: [3, 2]\n",
     r"w.yaml: times\[1\]: t = 2 s does not increase"),
    ("w.yaml", "waypoints: [[1, 0, 1.5]]\n", r"w.yaml: waypoints\[0\] must be 4 numbers"),
    ("w.yaml", "waypoints: [[1, 0, 1.5, 0]]\ntime: [3]\n", r"w.yaml: unknown key 'time'"),
    ("w.yaml", "waypoints: [[1, 0, 1.5, 0]]\ntimes: [3, 4]\n", r"w.yaml: times has 2 entries for 1 waypoints"),
    ("w.yaml", "waypoints: [[1, 0, 1.5, 0]\n", r"w.yaml:2: not valid YAML"),
]


@pytest.mark.parametrize("name, text, words", BAD_WAYPOINTS)
def test_bad_waypoint_files_get_one_line_naming_the_file_and_row(tmp_path, name, text, words):
    (tmp_path / name).write_text(text)
    with pytest.raises(ValueError, match=words) as e:
        _wp(file=str(tmp_path / name))
    assert "\n" not in str(e.value) and str(tmp_path / name) in str(e.value)


def test_inline_waypoints_repeated_with_no_time_are_named():
    with pytest.raises(ValueError, match=r"trajectory.waypoints\[2\]: the same waypoint as trajectory.waypoints\[1\]"):
        _wp(waypoints=[SQUARE[0], SQUARE[1], SQUARE[1]])
    _wp(waypoints=[SQUARE[0], SQUARE[1], SQUARE[1]], times=[3.0, 5.0, 6.0])    # with time between: a wait


@pytest.mark.parametrize("kind", ["samples", "waypoints"])
def test_a_file_that_does_not_exist_is_one_line(tmp_path, kind):
    with pytest.raises(ValueError, match="^trajectory.file " + re.escape(str(tmp_path / "no.csv")) + ": no such file$"):
        make_trajectory(load_config("hover", {"trajectory": {"kind": kind, "file": str(tmp_path / "no.csv")}})
                        .trajectory)


@pytest.mark.parametrize("over, words", [
    ({"kind": "samples", "tolerance": 0.1}, "unknown config key 'trajectory.tolerance' "
                                            "(did you mean 'trajectory.tolerance_m'?)"),
    ({"kind": "waypoints", "waypoints": SQUARE, "smoothing": 0.5},
     "'trajectory.smoothing' is not a key of trajectory kind 'waypoints'"),
    ({"kind": "samples"}, "'trajectory.file' must name the CSV of samples"),
    ({"kind": "samples", "file": "s.yaml"}, "the samples file is a CSV"),
    ({"kind": "samples", "file": "s.csv", "tolerance_m": 0.0}, "trajectory.tolerance_m"),
    ({"kind": "samples", "file": "s.csv", "smoothing": -1.0}, "trajectory.smoothing"),
    ({"kind": "samples", "file": 3}, "'trajectory.file' must be a file path"),
])
def test_keys_the_kind_does_not_know_or_bad_values_are_one_line(over, words):
    with pytest.raises(ConfigError) as e:
        load_config("hover", {"trajectory": over})
    assert words in str(e.value) and "\n" not in str(e.value)


def test_the_front_ends_say_a_bad_file_in_one_line_without_a_traceback(tmp_path):
    (tmp_path / "s.csv").write_text(BAD_SAMPLES[0][0])
    _scenario(tmp_path / "s.yaml", kind="samples", file="s.csv")
    for cmd in (["traj", "check"], ["fly"]):
        p = _run("tools.quadfl", *cmd, str(tmp_path / "s.yaml"), "--out", str(tmp_path / "run"), cwd=tmp_path) \
            if cmd == ["fly"] else _run("tools.quadfl", *cmd, str(tmp_path / "s.yaml"), cwd=tmp_path)
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert p.stderr.strip() == f"quadfl: trajectory: {tmp_path / 's.csv'}:4: t = 1 s does not increase on " \
                                   f"the row before ({tmp_path / 's.csv'}:3: t = 1 s)"
    assert not (tmp_path / "run").exists()


# ----------------------------------------------------------- the shipped ---

def test_samples_csv_passes_traj_check_and_flies(tmp_path):
    p = _run("tools.quadfl", "traj", "check", "samples_csv", cwd=tmp_path)
    assert p.returncode == 0 and p.stdout.rstrip().endswith("within every limit"), p.stdout + p.stderr
    from tools.flight import fly
    s = fly("samples_csv", tmp_path / "run", quiet=True, plot=False)
    f = s["figures"]
    assert f["max_position_error_m"] < 0.012 and f["final_position_error_m"] < 0.002 and f["final_speed_m_s"] < 0.01
    assert [g["name"] for g in f["segments"]] == ["hover", "samples", "hold"]
    assert s["run"]["inputs"][0]["copied_as"] == "trajectory.file.csv"
    assert (tmp_path / "run" / "trajectory.file.csv").read_bytes() == SHIPPED_CSV.read_bytes()
