"""Is this tree faster than a commit? ``python -m tools.bench_ab REV
[--scenario S] [--pairs N] [--set KEY=VALUE ...]`` flies ``S`` (default
``r3_weave``, lockstep, seed 7) alternately with a git worktree of ``REV`` and
with this tree, ``N`` times each (default 10), in one run on one machine, and
prints each figure's median over each tree's flights and the median of the
per-pair ratios (this tree / REV).

Why alternate: this VM's speed moves by up to 2x between runs minutes apart,
so figures taken at different times compare the machine, not the code. The
figures are each process's own (``offboard_stats.json``,
``vehicle_stats.json``): the ground's time per pose, its CPU per pose, the
vehicle's CPU per tick and its speed (simulated seconds per wall second). It
prints figures and asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from tools.flights_unchanged import ROOT, fly_in, worktree_of

#: (label, stats file, key path): each flight's figures
FIGURES = (
    ("ground per pose (us)", "offboard_stats.json", ("per_pose_us", "median")),
    ("ground CPU per pose (us)", "offboard_stats.json", ("cpu_us_per_pose",)),
    ("vehicle CPU per tick (us)", "vehicle_stats.json", ("cpu_us_per_tick",)),
    ("speed (sim s / wall s)", "vehicle_stats.json", ("speed",)),
)


def figures_of(run: Path) -> dict[str, float | None]:
    """The :data:`FIGURES` of one run folder (None where a stats file lacks one)."""
    out = {}
    for label, name, keys in FIGURES:
        x = json.loads((run / name).read_text())
        for k in keys:
            x = x.get(k) if isinstance(x, dict) else None
        out[label] = float(x) if isinstance(x, (int, float)) else None
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench_ab", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the commit to compare this tree against (e.g. HEAD~1)")
    ap.add_argument("--scenario", default="r3_weave", help="the scenario both trees fly (default r3_weave)")
    ap.add_argument("--pairs", type=int, default=10, help="flights per tree, alternated (default 10)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    ap.add_argument("--work", type=Path, help="folder for the worktree and the runs (default: a temporary one)")
    a = ap.parse_args(argv)
    if a.pairs < 1:
        raise SystemExit(f"bench_ab: --pairs must be >= 1, got {a.pairs}")
    args = [a.scenario, *[x for s in a.set for x in ("--set", s)]]
    runs: dict[str, list[dict]] = {"rev": [], "this": []}
    with worktree_of(a.rev, a.work, "bench_ab") as (before, work):
        for i in range(a.pairs):
            for name, tree in (("rev", before), ("this", ROOT)):
                out = work / name / f"{i}"
                fly_in(tree, args, out)
                runs[name].append(figures_of(out))
    print(f"{a.scenario}: {a.pairs} flights each, alternated; {a.rev} against this tree")
    print(f"   {'figure':28s} {a.rev[:12]:>12s} {'this tree':>12s} {'ratio (pairs)':>14s}")
    for label, _, _ in FIGURES:
        old = [r[label] for r in runs["rev"]]
        new = [r[label] for r in runs["this"]]
        if None in old or None in new:
            print(f"   {label:28s} {'n/a':>12s} {'n/a':>12s}")
            continue
        ratio = statistics.median(n / o for n, o in zip(new, old) if o)
        print(f"   {label:28s} {statistics.median(old):12.1f} {statistics.median(new):12.1f} {ratio:14.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
