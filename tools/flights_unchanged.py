"""Do flights fly the same before and after a change?

``python -m tools.flights_unchanged REV [--work DIR]`` checks out ``REV`` in a
git worktree, flies the same lockstep flights with that tree and with this
one (``quadfl fly``, each tree's own code, the same interpreter), and
byte-compares the ``SIM_TRUTH`` records of the two ``vehicle.tlog`` files:
their packed bytes and their log times. It prints one line per flight and
exits 1 if any differ. A refactor that claims "behaviour does not change"
shows it with this command.

The flights: the paper's R1 step, the R3 weave with the learner (``fl+issgpr``,
fans, turbulence, plate), the R1 step over a lossy, jittery, reordering link,
the R1 step with the cascaded SO(3) baseline on the rotor plant, and a hover
whose uplink is cut for 0.5 s (the failsafe and the recovery).
"""
from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FLIGHTS = {
    "r1_step": ["r1_step"],
    "r3_weave": ["r3_weave"],
    "lossy_r1_step": ["r1_step", "--loss", "0.2:0.1", "--jitter-ms", "4:2", "--burst-len", "2",
                      "--set", "link.uplink.jitter_dist=exponential", "--set", "link.uplink.in_order=false"],
    "so3_r1_step": ["r1_step", "--set", "controller=so3", "--set", "plant=rotors"],
    "failsafe_hover": ["hover", "--blackout", "3:0.5", "--duration", "8"],
}


def fly_in(tree: Path, args: list[str], out: Path) -> Path:
    shutil.rmtree(out, ignore_errors=True)          # a --work folder used before: fly afresh
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "tools.quadfl", "fly", *args, "--out", str(out), "--quiet", "--seed", "7"]
    r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"flights_unchanged: {' '.join(args)} failed in {tree}: {tail}")
    return out / "vehicle.tlog"


def truth_records(tlog: Path) -> list[tuple[int, bytes]]:
    """``(log time, packed bytes)`` of every ``SIM_TRUTH`` in a vehicle log."""
    from mavlink_dialect.tlog import read_tlog

    return [(t, bytes(m.get_msgbuf())) for t, m in read_tlog(tlog) if m.get_type() == "SIM_TRUTH"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.flights_unchanged", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the commit to compare this tree against (e.g. HEAD~3)")
    ap.add_argument("--work", type=Path, help="folder for the worktree and the runs (default: a temporary one)")
    ap.add_argument("--only", choices=tuple(FLIGHTS), action="append", help="fly only these")
    a = ap.parse_args(argv)
    same = True
    with worktree_of(a.rev, a.work, "flights_unchanged") as (before, work):
        for name in a.only or FLIGHTS:
            old = truth_records(fly_in(before, FLIGHTS[name], work / "before" / name))
            new = truth_records(fly_in(ROOT, FLIGHTS[name], work / "after" / name))
            if old == new:
                print(f"{name}: SIM_TRUTH identical ({len(new)} records, "
                      f"{sum(len(b) for _, b in new)} bytes)")
                continue
            same = False
            first = next((i for i, (x, y) in enumerate(zip(old, new)) if x != y), min(len(old), len(new)))
            print(f"{name}: SIM_TRUTH DIFFERS ({len(old)} records before, {len(new)} after; "
                  f"first difference at record {first})")
    return 0 if same else 1


@contextlib.contextmanager
def worktree_of(rev: str, work: Path | None, prog: str):
    """``(tree, work)``: a git worktree of ``rev`` at ``work/before-tree``; with
    no ``work``, in a temporary folder, removed afterwards."""
    folder = work or Path(tempfile.mkdtemp(prefix=f"{prog.replace('_', '-')}-"))
    folder.mkdir(parents=True, exist_ok=True)
    before = folder / "before-tree"
    if not before.exists():
        r = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before), rev],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"{prog}: cannot check out {rev}: {r.stderr.strip()}")
    try:
        yield before, folder
    finally:
        if work is None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before)],
                           capture_output=True)


if __name__ == "__main__":
    sys.exit(main())
