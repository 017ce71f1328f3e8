"""A run folder holds one run: each flight gets a folder of its own, even when
many start at once; ``--out`` onto a used folder is refused unless
``--overwrite`` empties it first (and only a folder of ours)."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

PY = sys.executable
ROOT = Path(__file__).resolve().parents[1]


def _quadfl(args: list[str], cwd: Path, **kw) -> subprocess.Popen:
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    return subprocess.Popen([PY, "-m", "tools.quadfl", *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _folder(stdout: str, cwd: Path) -> Path:
    m = re.search(r"^files: (\S+)/ ", stdout, re.M)
    assert m, stdout
    return cwd / m.group(1)


def test_two_flights_started_at_once_get_two_complete_folders(tmp_path):
    """Two ``quadfl fly r1_step`` started at the same instant from one folder,
    default run folders: two folders, each complete, each with the figures of
    the same flight flown alone."""
    alone_dir = tmp_path / "alone"
    alone_dir.mkdir()
    p = _quadfl(["fly", "r1_step", "--quiet"], alone_dir)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    alone = json.loads((_folder(out, alone_dir) / "summary.json").read_text())["figures"]

    both = tmp_path / "both"
    both.mkdir()
    procs = [_quadfl(["fly", "r1_step", "--quiet"], both) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    folders = [_folder(o, both) for o, _ in outs]
    assert folders[0] != folders[1]
    assert sorted(f.name for f in (both / "runs").iterdir()) == sorted(f.name for f in folders)
    for f in folders:
        assert {"vehicle.tlog", "offboard.tlog", "config.yaml", "summary.json", "flight.png",
                "vehicle_stats.json", "offboard_stats.json"} <= {x.name for x in f.iterdir()}
        assert json.loads((f / "summary.json").read_text())["figures"] == alone


def test_out_onto_a_used_folder_is_refused_unless_overwrite(tmp_path):
    run = tmp_path / "reuse"
    p = _quadfl(["fly", "hover", "--duration", "1", "--quiet", "--out", str(run)], tmp_path)
    assert p.wait(timeout=300) == 0
    (run / "uplink.csv").write_text("a stray file of another tool\n")
    p = _quadfl(["fly", "hover", "--duration", "1", "--quiet", "--out", str(run)], tmp_path)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "not empty" in err and "--overwrite" in err and len(err.splitlines()) == 1
    assert (run / "uplink.csv").exists()                   # nothing touched
    p = _quadfl(["fly", "hover", "--duration", "1", "--quiet", "--out", str(run), "--overwrite"], tmp_path)
    assert p.wait(timeout=300) == 0
    assert not (run / "uplink.csv").exists() and (run / "summary.json").exists()


def test_overwrite_empties_only_a_folder_of_ours(tmp_path):
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "thesis.tex").write_text("\\section{}")
    p = _quadfl(["fly", "hover", "--quiet", "--out", str(mine), "--overwrite"], tmp_path)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "holds none of a run's files" in err
    assert (mine / "thesis.tex").exists()
