"""``quadfl``: the user's front end. ``quadfl fly`` starts the two processes
(``vehicle-sil run`` and ``offboard run``) on free UDP ports of 127.0.0.1,
flies a scenario, stops both, and writes the run folder with its summary and
figure; ``quadfl demo`` flies the R1 step with the defaults."""
from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import threading
import time
from pathlib import Path

from mavlink_dialect.cli_support import run_main
from mavlink_dialect.config import (
    ConfigError,
    add_link_options,
    config_hash,
    dump_yaml,
    link_overrides,
    load_config,
    parse_set,
)
from tools.provenance import commit, versions

READY_TIMEOUT_S = 30.0


class FlyError(RuntimeError):
    pass


def _forward(stream, prefix_filter, sink, lines: list) -> None:
    for line in iter(stream.readline, ""):
        lines.append(line.rstrip("\n"))
        if prefix_filter(line):
            sink.write(line)
            sink.flush()
    stream.close()


def fly(scenario: str, out: Path, clock: str = "lockstep", overrides: dict | None = None,
        speed: float | None = None, gcs: str | None = None, quiet: bool = False,
        plot: bool = True) -> dict:
    """Fly one scenario with both processes; return the summary (also written)."""
    cfg = load_config(scenario, overrides)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.yaml"
    cfg_path.write_text(dump_yaml(cfg))
    env = dict(os.environ)
    py = sys.executable
    vcmd = [py, "-m", "vehicle_sil.cli", "run", "--config", str(cfg_path), "--port", "0",
            "--out", str(out / "vehicle.tlog"), "--clock", clock,
            "--stats", str(out / "vehicle_stats.json")]
    if not quiet:
        vcmd.append("--progress")
    if speed is not None:
        vcmd += ["--speed", str(speed)]
    if gcs is not None:
        vcmd += ["--gcs", gcs]
    show = (lambda line: False) if quiet else (lambda line: True)
    wall0 = time.perf_counter()
    veh = subprocess.Popen(vcmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    v_err: list[str] = []
    te = threading.Thread(target=_forward, args=(veh.stderr, show, sys.stderr, v_err), daemon=True)
    te.start()
    # the vehicle prints the port it bound (it asked the OS for a free one)
    port = None
    t_end = time.monotonic() + READY_TIMEOUT_S
    while port is None:
        left = t_end - time.monotonic()
        if left <= 0 or veh.poll() is not None:
            break
        r, _, _ = select.select([veh.stdout], [], [], left)
        if r:
            line = veh.stdout.readline()
            if not line:
                break
            if "listening on udp" in line:
                port = int(line.rsplit(":", 1)[1])
    if port is None:
        veh.kill()
        veh.wait()
        te.join(timeout=2)
        raise FlyError("the vehicle process did not start" + (f": {v_err[-1]}" if v_err else ""))
    tv = threading.Thread(target=_forward, args=(veh.stdout, show, sys.stdout, []), daemon=True)
    tv.start()
    gcmd = [py, "-m", "offboard.cli", "run", "--config", str(cfg_path), "--vehicle",
            f"udpout:127.0.0.1:{port}", "--out", str(out / "offboard.tlog"),
            "--stats", str(out / "offboard_stats.json")] + (["--timesync"] if clock == "realtime" else [])
    gnd = subprocess.Popen(gcmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    g_err: list[str] = []
    tg = threading.Thread(target=_forward, args=(gnd.stderr, show, sys.stderr, g_err), daemon=True)
    tg.start()
    try:
        rv = veh.wait()
        rg = gnd.wait(timeout=30)
    except KeyboardInterrupt:
        # the children got the same SIGINT and close their logs themselves
        veh.wait()
        gnd.wait()
        raise
    except subprocess.TimeoutExpired:
        gnd.kill()
        gnd.wait()
        rg = -9
    for t in (te, tv, tg):
        t.join(timeout=5)
    wall = time.perf_counter() - wall0
    if rv != 0 or rg != 0:
        lines = [l for l in v_err + g_err if l.startswith(("vehicle-sil:", "offboard:"))]
        raise FlyError(f"the flight failed (vehicle exit {rv}, ground exit {rg})"
                       + (f": {lines[-1]}" if lines else ""))
    return finish_run(out, cfg, clock, wall, plot=plot)


def finish_run(out: Path, cfg, clock: str, wall_s: float, plot: bool = True) -> dict:
    from tools.report import plot_flight, summarize

    vstats = json.loads((out / "vehicle_stats.json").read_text())
    gstats = json.loads((out / "offboard_stats.json").read_text())
    summary = {
        "figures": summarize(out, cfg),
        "run": {"clock": clock, "seed": cfg.seed, "config_hash": f"{config_hash(cfg):016x}",
                "plant": cfg.plant, "controller": cfg.controller,
                "speed_sim_per_wall": vstats.get("speed"), "wall_s_total": wall_s,
                "vehicle": vstats, "ground": gstats},
        "provenance": {"commit": commit(), **versions()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if plot:
        plot_flight(out, out / "flight.png", title=f"{out.name}: {cfg.controller} on the {cfg.plant} plant, {clock}")
    return summary


def print_summary(out: Path, s: dict) -> None:
    f = s["figures"]
    r = s["run"]
    print(f"\nflight: {r['controller']} on the {r['plant']} plant, {r['clock']}, seed {r['seed']}, "
          f"{f['flown_s']:.2f} s simulated at {r['speed_sim_per_wall'] or 0:.1f}x real time")
    if "step" in f:
        st = f["step"]
        print(f"  straight line: max cross-track {st.get('max_cross_track_m', 0) * 1000:.2f} mm, "
              f"max vertical {st.get('max_vertical_dev_m', 0) * 1000:.2f} mm")
        print(f"  along the step: overshoot {st.get('overshoot_m', 0):.3f} m, 95 % at "
              f"{st.get('t95_s') if st.get('t95_s') is not None else float('nan'):.2f} s after the step")
        print(f"  at the end: position error {st['final_position_error_m'] * 1000:.2f} mm, "
              f"yaw error {st['final_yaw_error_rad']:.4f} rad")
    if "hover" in f:
        h = f["hover"]
        print(f"  hover: max error {h['max_position_error_m'] * 1000:.2f} mm, "
              f"rms {h['rms_position_error_m'] * 1000:.2f} mm")
    if "weave" in f and f["weave"]["mean_error_m"] is not None:
        wv = f["weave"]
        per = ", ".join(f"{c * 1000:.1f}" for c in wv["per_circuit_m"])
        print(f"  weave: mean error {wv['mean_error_m'] * 1000:.1f} mm from the entry on; per circuit: {per} mm")
    if "step" not in f and "hover" not in f and "rms_position_error_m" in f:
        print(f"  tracking: rms error {f['rms_position_error_m'] * 1000:.1f} mm, "
              f"max {f['max_position_error_m'] * 1000:.1f} mm")
    lat = r["vehicle"].get("tick_lateness_us")
    if lat:
        print(f"  realtime loop: tick lateness median {lat['median']:.0f} us, p99 {lat['p99']:.0f} us, "
              f"max {lat['max']:.0f} us, {r['vehicle']['counters']['late_ticks']} late ticks")
    print(f"files: {out}/ (vehicle.tlog, offboard.tlog, config.yaml, summary.json"
          f"{', flight.png' if (out / 'flight.png').exists() else ''})")


def _r3(args, out: Path, over: dict) -> int:
    import yaml

    from tools import experiments_r3 as r3
    from tools.experiments import _merge
    if args.config is not None:
        try:
            extra = yaml.safe_load(args.config.read_text()) or {}
        except OSError as e:
            raise ConfigError(f"--config {args.config}: {e.strerror}") from None
        except yaml.YAMLError:
            raise ConfigError(f"--config {args.config}: not valid YAML") from None
        if not isinstance(extra, dict):
            raise ConfigError(f"--config {args.config}: must be a mapping of keys")
        over = _merge(extra, over)
    try:
        seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--seeds expects integers separated by commas, got '{args.seeds}'") from None
    if not seeds or args.trials < 1:
        raise ConfigError("--seeds needs at least one seed and --trials at least 1")
    for sc in ("r3_weave", "r3_yaw"):
        load_config(sc, over)                           # validate before flying anything
    if args.name == "r3-sweep":
        default = "0,0.05,0.1,0.15,0.2,0.3" if args.what == "turbulence" else "3,5,7,10,15,20,30"
        try:
            values = [float(x) for x in (args.values or default).split(",")]
        except ValueError:
            raise ConfigError(f"--values expects numbers separated by commas, got '{args.values}'") from None
        out.mkdir(parents=True, exist_ok=True)
        r3.print_sweep(r3.run_sweep(out, args.what, values, seeds, args.trials, over, args.clock), out)
        return 0
    kind = "weave" if args.name == "r3-weave" else "yaw"
    strategies = r3.WEAVE_STRATEGIES if kind == "weave" else r3.YAW_STRATEGIES
    s = r3.run_r3(kind, out, strategies, seeds, args.trials, over, args.clock)
    r3.plot_r3(out, s)
    r3.print_r3(s, out)
    return 0


def _default_out(name: str) -> Path:
    stem = Path(name).stem
    return Path("runs") / f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="quadfl", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly", help="fly a scenario with the two processes")
    f.add_argument("scenario", help="scenario YAML, by path or shipped name (e.g. r1_step)")
    f.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    f.add_argument("--seed", type=int)
    f.add_argument("--duration", type=float, help="s")
    f.add_argument("--speed", type=float, help="lockstep: cap at this many times real time")
    f.add_argument("--out", type=Path, help="run folder (default runs/<scenario>-<time>)")
    f.add_argument("--gcs", help="also stream to a ground station: udpout:HOST:PORT")
    f.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    f.add_argument("--quiet", action="store_true")
    add_link_options(f)
    e = sub.add_parser("experiment", help="reproduce one of the paper's results (r1, r2, r3-weave, r3-yaw) or sweep")
    e.add_argument("name", help="r1 (position and yaw step, Fig. 2) | r2 (side steps and thrust delay, Fig. 3) "
                   "| link-sweep (R1 step over latency x loss) | r3-weave (Figs. 7, 8, 10 top) "
                   "| r3-yaw (Figs. 9, 10 bottom) | r3-sweep (the R3 ratios against turbulence or the L1 bandwidth)")
    e.add_argument("--plant", help="r1: ideal | rotors (default: the scenario's, ideal); "
                   "r2: ideal, rotors or both (default both)")
    e.add_argument("--tau", type=float, default=10.0, help="r2: thrust lag of the ideal plant, 1/s (default 10)")
    e.add_argument("--seed", type=int)
    e.add_argument("--out", type=Path, help="output folder (default runs/<name>-<time>)")
    e.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    e.add_argument("--trials", type=int, default=3, help="r3: trials per strategy and seed (default 3)")
    e.add_argument("--seeds", default="1,2", help="r3: seeds, comma-separated (default 1,2)")
    e.add_argument("--config", type=Path, help="r3: a YAML file overriding wind, vehicle, link, learner settings")
    e.add_argument("--what", choices=("turbulence", "l1"), default="turbulence",
                   help="r3-sweep: sweep turbulence intensity (0-30 %%) or the L1 bandwidth")
    e.add_argument("--values", help="r3-sweep: the values, comma-separated")
    d = sub.add_parser("demo", help="fly the paper's R1 step with the defaults and show the result")
    d.add_argument("--out", type=Path)
    d.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    from tools.logtools import add_commands
    add_commands(sub)                       # log dump, plot, link-trace
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "fly":
        from tools.experiments import _merge
        over = _merge(parse_set(args.set), link_overrides(args))
        if args.seed is not None:
            over["seed"] = args.seed
        if args.duration is not None:
            over["duration"] = args.duration
        if args.speed is not None and not args.speed > 0:
            raise ConfigError(f"--speed must be > 0, got {args.speed}")
        out = args.out or _default_out(args.scenario)
        s = fly(args.scenario, out, args.clock, over, speed=args.speed, gcs=args.gcs, quiet=args.quiet)
        print_summary(out, s)
        return 0
    if args.cmd == "experiment":
        from tools import experiments as ex
        over = parse_set(args.set)
        if args.seed is not None:
            over["seed"] = args.seed
        out = args.out or _default_out(args.name)
        if args.name == "r1":
            if args.plant is not None:
                over["plant"] = args.plant
            load_config("r1_step", over)                 # validate before flying anything
            ex.print_r1(ex.run_r1(out, over, args.clock), out)
            return 0
        if args.name == "r2":
            plants = ["ideal", "rotors"] if args.plant in (None, "both") else [args.plant]
            for p in plants:
                if p not in ("ideal", "rotors"):
                    raise ConfigError(f"--plant '{p}' is not one of: ideal, rotors, both")
            if not args.tau > 0:
                raise ConfigError(f"--tau must be > 0, got {args.tau}")
            load_config("r2_side_steps", over)
            ex.print_r2(ex.run_r2(out, plants, over, args.tau, args.clock), out)
            return 0
        if args.name in ("r3-weave", "r3-yaw", "r3-sweep"):
            return _r3(args, out, over)
        if args.name == "link-sweep":
            load_config("r1_step", over)
            ex.print_link_sweep(ex.run_link_sweep(out, over, clock=args.clock), out)
            return 0
        raise ConfigError(f"unknown experiment '{args.name}' (r1, r2, link-sweep, r3-weave, r3-yaw, r3-sweep)")
    if args.cmd == "demo":
        out = args.out or _default_out("demo-r1_step")
        print("quadfl demo: the paper's R1 step, feedback linearization over MAVLink, lockstep SIL")
        s = fly("r1_step", out, args.clock)
        print_summary(out, s)
        print(f"figure: {out / 'flight.png'}")
        return 0
    if args.cmd in ("log", "plot", "link-trace"):
        from tools.logtools import run_command
        return run_command(args)
    return 2


def entry() -> None:
    run_main("quadfl", lambda: main(sys.argv[1:]), (FlyError,))


if __name__ == "__main__":
    entry()
