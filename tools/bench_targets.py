"""``python -m tools.bench_targets [--quick] [--runs N] [--json FILE]``: issue
15's figures, each next to its target (also the last part of ``python -m tools.bench``).

Prints figures, never asserts them: timings depend on the machine and on what
else runs on it. Each flight figure is the median over ``--runs`` flights
(default 3) flown one after another in this process's children, so every ratio
is taken in one run on one machine:

* lockstep hover, both processes over UDP, 10 ms links, 500 Hz, ideal and
  rotor plants: simulated seconds per wall second of the vehicle's loop;
* lockstep R3 weave with ``fl+issgpr`` (N = 50): the same speed;
* the ground's time per pose in that weave (``per_pose_us``: on_pose with the
  learner, packs, tlog writes, as the ground measures it);
* the vehicle's own time per tick in flight (``cpu_us_per_tick``: the CPU
  time its process used over the loop, per tick: its cost whoever shared its
  core), rotor hover with the default links and the R3 weave (rotors, fans,
  turbulence, plate);
* ISSGPR at N = 50, one update plus one prediction with both derivatives
  (``tools.bench_issgpr``);
* realtime mode: the vehicle's tick lateness (median, p99) over a hover;
* RotorPy's in-process speed at 500 Hz, if RotorPy is installed (not a
  dependency), as a ratio against our lockstep hover.

``--quick`` (CI): one short flight of each kind; it checks that the machinery
runs and prints every row, not the speed.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

#: (key, label, target, unit, direction): direction +1 means "at least", -1 "at most"
TARGETS = (
    ("hover_ideal_speed", "lockstep hover, ideal plant", 50.0, "x", +1),
    ("hover_rotors_speed", "lockstep hover, rotor plant", 50.0, "x", +1),
    ("weave_speed", "lockstep R3 weave, fl+issgpr, N = 50", 30.0, "x", +1),
    ("weave_ground_us_per_pose", "ground per pose, learning (r3_weave)", 100.0, "us", -1),
    ("hover_rotors_vehicle_us_per_tick", "vehicle per tick, rotor hover", 35.0, "us", -1),
    ("weave_vehicle_us_per_tick", "vehicle per tick, r3_weave", 50.0, "us", -1),
    ("issgpr_n50_us", "ISSGPR N = 50, update + predict", 30.0, "us", -1),
)
#: figures printed beside the targets, with no target of their own
EXTRA = (("weave_ground_cpu_us_per_pose", "ground CPU per pose, all of its loop (r3_weave)", "us"),)


def _fly(scenario: str, overrides: dict, clock: str = "lockstep") -> dict:
    from tools.flight import fly
    with tempfile.TemporaryDirectory(prefix="bench-targets-") as d:
        s = fly(scenario, Path(d) / "run", clock=clock, overrides=overrides, quiet=True, plot=False)
        v = json.loads((Path(d) / "run" / "vehicle_stats.json").read_text())
    return {"summary": s, "vehicle": v}


def _busy(v: dict) -> float | None:
    """The vehicle's own cost per tick: the CPU its process used over the loop
    per tick (``cpu_us_per_tick``); on a commit that does not record it, the
    wall time not blocked on the ground (``busy_us_per_tick``, which also holds
    the ground's turns when the two share a core)."""
    b = v.get("cpu_us_per_tick", v.get("busy_us_per_tick"))
    return float(b) if b is not None else None


def measure(runs: int = 3, quick: bool = False) -> dict:
    hover_s = 4.0 if quick else 60.0
    weave_s = 4.0 if quick else 19.0
    rows: dict[str, list] = {k: [] for k, *_ in (*TARGETS, *EXTRA)}
    for _ in range(runs):
        for plant in ("ideal", "rotors"):
            over = {"duration": hover_s}
            if plant == "rotors":
                over["plant"] = "rotors"
            r = _fly("hover", over)
            rows[f"hover_{plant}_speed"].append(r["vehicle"]["speed"])
            if plant == "rotors":
                rows["hover_rotors_vehicle_us_per_tick"].append(_busy(r["vehicle"]))
        r = _fly("r3_weave", {"duration": weave_s, "strategy": "fl+issgpr"})
        rows["weave_speed"].append(r["vehicle"]["speed"])
        rows["weave_ground_us_per_pose"].append(r["summary"]["run"]["ground"]["per_pose_us"]["median"])
        rows["weave_ground_cpu_us_per_pose"].append(r["summary"]["run"]["ground"].get("cpu_us_per_pose"))
        rows["weave_vehicle_us_per_tick"].append(_busy(r["vehicle"]))
    from tools import bench_issgpr
    for _ in range(runs):
        res = bench_issgpr.bench(sizes=(50,), repeat=3 if quick else 7, target_s=0.05 if quick else 0.2)
        rows["issgpr_n50_us"].append(res[0]["both_s"] * 1e6)
    rt = _fly("hover", {"duration": 2.0 if quick else 20.0}, clock="realtime")
    lat = rt["vehicle"].get("tick_lateness_us") or {}
    out = {"runs": runs, "quick": quick, "values": rows,
           "median": {k: (statistics.median([x for x in xs if x is not None])
                          if any(x is not None for x in xs) else None) for k, xs in rows.items()},
           "realtime_tick_lateness_us": {"median": lat.get("median"), "p99": lat.get("p99")}}
    out["rotorpy"] = rotorpy_speed(quick)
    return out


def rotorpy_speed(quick: bool) -> dict | None:
    """RotorPy's hover at 500 Hz in process, simulated s per wall s; None if not installed."""
    try:
        import rotorpy  # noqa: F401
    except ImportError:
        return None
    try:  # pragma: no cover - RotorPy is not a dependency; its API is its own
        import time

        import numpy as np
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
        veh = Multirotor(quad_params)
        ctl = SE3Control(quad_params)
        traj = HoverTraj()
        state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3),
                 "wind": np.zeros(3), "rotor_speeds": np.ones(4) * 1788.53}
        n = 1000 if quick else 5000
        t0 = time.perf_counter()
        for k in range(n):
            t = k * 0.002
            cmd = ctl.update(t, state, traj.update(t))
            state = veh.step(state, cmd, 0.002)
        wall = time.perf_counter() - t0
        return {"speed": n * 0.002 / wall}
    except Exception as e:  # noqa: BLE001 - report, do not fail the bench
        return {"error": f"{type(e).__name__}: {e}"}


def report(res: dict) -> None:
    print(f"\nissue 15 targets: median of {res['runs']} run(s) each" + (" (--quick: machinery only)"
                                                                          if res["quick"] else ""))
    print(f"   {'figure':42s} {'median':>9s} {'target':>10s}  verdict   all runs")
    for key, label, target, unit, sign in TARGETS:
        m = res["median"][key]
        runs = ", ".join("-" if x is None else f"{x:.1f}" for x in res["values"][key])
        if m is None:
            print(f"   {label:42s} {'n/a':>9s} {('>= ' if sign > 0 else '<= ') + f'{target:g}{unit}':>10s}  -         {runs}")
            continue
        ok = m >= target if sign > 0 else m <= target
        verdict = "met" if ok else "not met"
        print(f"   {label:42s} {m:8.1f}{unit:1s} {('>= ' if sign > 0 else '<= ') + f'{target:g}{unit}':>10s}  "
              f"{verdict:8s}  {runs}")
    for key, label, unit in EXTRA:
        m = res["median"].get(key)
        if m is not None:
            runs = ", ".join("-" if x is None else f"{x:.1f}" for x in res["values"][key])
            print(f"   {label:42s} {m:8.1f}{unit:1s} {'':>10s}            {runs}")
    lat = res["realtime_tick_lateness_us"]
    if lat["median"] is not None:
        print(f"   realtime hover tick lateness: median {lat['median']:.0f} us, p99 {lat['p99']:.0f} us")
    rp = res.get("rotorpy")
    if rp is None:
        print("   RotorPy: not installed (pip install rotorpy to print its in-process speed beside ours)")
    elif "error" in rp:
        print(f"   RotorPy: could not run ({rp['error']})")
    else:
        ours = res["median"]["hover_rotors_speed"]
        print(f"   RotorPy in process, 500 Hz hover: {rp['speed']:.1f}x real time; our lockstep rotor hover "
              f"over MAVLink is {ours / rp['speed']:.1f} times that")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench_targets", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one short flight of each kind: the machinery, not the speed")
    ap.add_argument("--runs", type=int, default=None, help="flights per figure (default 3; 1 with --quick)")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON here")
    args = ap.parse_args(argv)
    runs = args.runs if args.runs is not None else (1 if args.quick else 3)
    if runs < 1:
        ap.error("--runs must be at least 1")
    res = measure(runs, args.quick)
    report(res)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
