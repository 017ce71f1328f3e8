"""``quadfl``: the user's front end. ``quadfl fly`` starts the two processes
(``vehicle-sil run`` and ``offboard run``) on free UDP ports of 127.0.0.1,
flies a scenario, stops both, and writes the run folder with its summary and
figure; ``quadfl demo`` flies the R1 step with the defaults."""
from __future__ import annotations

if __name__ == "__main__":  # python -m tools.quadfl: Ctrl-C is one line from here on.
    import _signal          # An import of ours asks the path finders (milliseconds);
    import os               # the builtin _signal and the loaded os do not.
    if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
        _signal.signal(_signal.SIGINT, lambda s, f: (os.write(2, b"quadfl: interrupted\n"), os._exit(130)))

from tools.cli import quiet_interrupts  # cheap: first, so that a Ctrl-C during the imports below is one line

if __name__ == "__main__":              # python -m tools.quadfl
    quiet_interrupts("quadfl")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import yaml  # noqa: E402

from configs.schema import (ConfigError, load_config, merge_overrides, resolve_paths,  # noqa: E402
                            scenario_description, shipped_scenarios)
from tools import experiments as ex  # noqa: E402
from tools import experiments_r3 as r3  # noqa: E402
from tools import logtools  # noqa: E402
from tools import sweep  # noqa: E402
from tools.cli import (add_link_options, add_version, add_version_to_subcommands, link_overrides,  # noqa: E402
                       parse_set, run_main)
from tools.flight import FlyError, default_out, fly, prepare_out, print_summary, with_duration  # noqa: E402
from tools.backends import add_backend_options, make_backend  # noqa: E402

DESCRIPTION = ("quadfl: feedback-linearizing quadrotor control flown over a real MAVLink link. "
               "'quadfl fly SCENARIO' starts the two processes (vehicle-sil run and offboard run) on free "
               "UDP ports of 127.0.0.1, flies the scenario and writes a run folder with its summary and "
               "figure; 'quadfl scenarios' lists the shipped scenarios; 'quadfl demo' flies the paper's "
               "R1 step with the defaults.")
CLOCK_HELP = ("lockstep (default): simulated time, as fast as the CPU allows, reproducible; "
              "realtime: the wall clock")


def _r3(args, out: Path, over: dict) -> int:
    if args.config is not None:
        try:
            extra = yaml.safe_load(args.config.read_text()) or {}
        except OSError as e:
            raise ConfigError(f"--config {args.config}: {e.strerror}") from None
        except yaml.YAMLError:
            raise ConfigError(f"--config {args.config}: not valid YAML") from None
        if not isinstance(extra, dict):
            raise ConfigError(f"--config {args.config}: must be a mapping of keys")
        extra = resolve_paths(extra, args.config.absolute().parent)   # its paths: relative to it
        over = merge_overrides(extra, over)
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
        if args.values is None and args.what == "residual-l1":
            default = "2,3,5,7,10,15,20"
        try:
            values = [float(x) for x in (args.values or default).split(",")]
        except ValueError:
            raise ConfigError(f"--values expects numbers separated by commas, got '{args.values}'") from None
        out.mkdir(parents=True, exist_ok=True)
        r3.print_sweep(r3.run_sweep(out, args.what, values, seeds, args.trials, over, args.clock, args.backend,
                                    plots=args.plots), out)
        return 0
    if args.name == "r3-map":
        out.mkdir(parents=True, exist_ok=True)
        r3.print_map(r3.run_map(out, seeds, args.trials, over, args.clock, args.backend, plots=args.plots), out)
        return 0
    kind = "weave" if args.name == "r3-weave" else "yaw"
    strategies = r3.WEAVE_STRATEGIES if kind == "weave" else r3.YAW_STRATEGIES
    s = r3.run_r3(kind, out, strategies, seeds, args.trials, over, args.clock, backend=args.backend,
                  plots=args.plots)
    r3.plot_r3(out, s)
    r3.print_r3(s, out)
    return 0


def _traj(args) -> int:
    """``quadfl traj check``: the envelope table, exit 1 if a limit is broken;
    ``quadfl traj plot``: the trajectory's figure."""
    from offboard.kinds import make_trajectory
    from tools.envelope import check

    given = load_config(args.scenario, parse_set(args.set))
    if not args.dt > 0:
        raise ConfigError(f"--dt must be > 0, got {args.dt}")
    cfg = with_duration(given)
    try:
        traj = make_trajectory(cfg.trajectory)
    except ValueError as e:
        raise ConfigError(f"trajectory: {e}") from None
    if args.traj_cmd == "plot":
        from tools.trajplot import plot_trajectory
        out = plot_trajectory(traj, cfg, args.out, f"{args.scenario}: {cfg.trajectory.kind} trajectory",
                              dt=args.dt)
        print(f"figure: {out}")
        return 0
    env = check(traj, cfg, dt=args.dt, exempt=not traj.continuous)
    print(f"{args.scenario}: {cfg.trajectory.kind} trajectory, {cfg.plant} plant, controller {cfg.controller}")
    if given.duration == "auto":
        print(f"duration: auto = {traj.duration:.2f} s (the trajectory's end) + {cfg.settle_s:g} s (settle_s) "
              f"= {cfg.duration:.2f} s")
    print(env.table())
    return 0 if env.ok else 1


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="quadfl", description=DESCRIPTION)
    add_version(ap)
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly", help="fly a scenario with the two processes")
    f.add_argument("scenario", help="scenario YAML, by path or shipped name (quadfl scenarios lists them)")
    f.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep", help=CLOCK_HELP)
    f.add_argument("--seed", type=int, help="seed of every random process (noise, wind, link); overrides the "
                   "scenario's")
    f.add_argument("--duration", type=float, help="s, overrides the scenario's duration")
    f.add_argument("--speed", type=float, help="lockstep: cap at this many times real time")
    f.add_argument("--out", type=Path, help="run folder, new or empty (default: a new runs/<scenario>-<time>)")
    f.add_argument("--overwrite", action="store_true", help="empty the --out folder first if it holds a run")
    f.add_argument("--allow-infeasible", action="store_true",
                   help="fly a trajectory that breaks the flight envelope (quadfl traj check) anyway")
    f.add_argument("--gcs", metavar="ENDPOINT",
                   help="a ground station's endpoint, udpout:HOST:PORT or udpin:HOST:PORT: the ground presents "
                        "the vehicle there as one PX4 quadrotor (MAVSDK, MAVProxy, QGroundControl); in lockstep "
                        "the run is then paced at --speed 1 unless given")
    f.add_argument("--transport", choices=("udp", "serial"), default="udp",
                   help="the link between the two processes: udp (default) or serial (a relayed pseudo-terminal "
                        "pair, paced to --baud as a UART; the emulated link still applies on top)")
    f.add_argument("--baud", type=int, help="with --transport serial: the line's baud (default 921600)")
    f.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    f.add_argument("--quiet", action="store_true",
                   help="print only the summary, not the two processes' progress and messages")
    add_link_options(f)
    e = sub.add_parser("experiment", help="reproduce one of the paper's results (r1, r2, r3-weave, r3-yaw) or sweep")
    e.add_argument("name", help="r1 (position and yaw step, Fig. 2) | r2 (side steps and thrust delay, Fig. 3) "
                   "| link-sweep (R1 step over latency x loss) | r3-weave (Figs. 7, 8, 10 top) "
                   "| r3-yaw (Figs. 9, 10 bottom) | r3-sweep (the R3 ratios against turbulence or an L1 bandwidth) "
                   "| r3-map (the weave cut of fl+issgpr and fl+issgpr+l1 over turbulence intensity x correlation time)")
    e.add_argument("--plant", help="r1: ideal | rotors (default: the scenario's, ideal); "
                   "r2: ideal, rotors or both (default both)")
    e.add_argument("--tau", type=float, default=10.0, help="r2: thrust lag of the ideal plant, 1/s (default 10)")
    e.add_argument("--seed", type=int, help="r1, r2, link-sweep: the flights' seed (r3: --seeds)")
    e.add_argument("--out", type=Path, help="output folder, new or empty (default: a new runs/<name>-<time>)")
    e.add_argument("--overwrite", action="store_true", help="empty the --out folder first if it holds runs")
    e.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep", help=CLOCK_HELP)
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    e.add_argument("--trials", type=int, default=3, help="r3: trials per strategy and seed (default 3)")
    e.add_argument("--seeds", default="1,2", help="r3: seeds, comma-separated (default 1,2)")
    e.add_argument("--config", type=Path, help="r3: a YAML file overriding wind, vehicle, link, learner settings")
    e.add_argument("--what", choices=("turbulence", "l1", "residual-l1"), default="turbulence",
                   help="r3-sweep: sweep turbulence intensity (0-30 %%), the L1 bandwidth (l1.omega_c, fl+l1) or "
                        "the residual L1's (l1.residual_omega_c, fl+issgpr+l1)")
    e.add_argument("--values", help="r3-sweep: the values, comma-separated")
    e.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="draw each run folder's flight.png (the default; after the flights, on every core; about a second "
                        "of CPU a run, more than an R3 flight's loop: --no-plots skips them, and the experiment's own figures are drawn either way; given to "
                        "a finished experiment, draws the missing ones; quadfl plot RUN_DIR draws one)")
    add_backend_options(e)                           # --workers, --backend, --address, --timeout
    d = sub.add_parser("demo", help="fly the paper's R1 step with the defaults and show the result")
    d.add_argument("--out", type=Path, help="run folder, new or empty (default: a new runs/demo-r1_step-<time>)")
    d.add_argument("--overwrite", action="store_true", help="empty the --out folder first if it holds a run")
    d.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep", help=CLOCK_HELP)
    sub.add_parser("scenarios", help="list the shipped scenarios, one a line, with what each flies")
    t = sub.add_parser("traj", help="look at a scenario's trajectory before flying it")
    tsub = t.add_subparsers(dest="traj_cmd", required=True)
    tc = tsub.add_parser("check", help="the flight envelope: each peak (speed to angular acceleration, "
                         "rotor thrusts on the rotor plant) against its planning limit")
    tc.add_argument("scenario", help="scenario YAML, by path or shipped name")
    tc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    tc.add_argument("--dt", type=float, default=0.002, help="s, sampling step (default 0.002, the law period)")
    tp = tsub.add_parser("plot", help="draw the path in 3D with its waypoints, p, v, a, j, s over time and "
                         "the envelope against the planning limits")
    tp.add_argument("scenario", help="scenario YAML, by path or shipped name")
    tp.add_argument("--out", type=Path, required=True, help="the PNG to write")
    tp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    tp.add_argument("--dt", type=float, default=0.01, help="s, sampling step of the plot (default 0.01)")
    logtools.add_commands(sub)                       # log dump, plot, link-trace
    sweep.add_commands(sub)                          # sweep, sweep plot
    add_version_to_subcommands(ap)
    return ap


def print_scenarios() -> None:
    names = shipped_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {scenario_description(name)}")


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "fly":
        over = merge_overrides(parse_set(args.set), link_overrides(args))
        if args.seed is not None:
            over["seed"] = args.seed
        if args.duration is not None:
            over["duration"] = args.duration
        if args.speed is not None and not args.speed > 0:
            raise ConfigError(f"--speed must be > 0, got {args.speed}")
        if args.baud is not None and args.transport != "serial":
            raise ConfigError("--baud is for --transport serial")
        baud = 921600 if args.baud is None else args.baud
        from mavlink_dialect.transport import EndpointError, parse_endpoint
        try:
            parse_endpoint(f"serial:/dev/null:{baud}", "--baud")
        except EndpointError as e:
            raise ConfigError(str(e)) from None
        if args.gcs is not None:
            from offboard.gcs import parse_gcs
            parse_gcs(args.gcs)                         # a bad endpoint: one line, before anything flies
        out = args.out or default_out(args.scenario)
        try:
            s = fly(args.scenario, out, args.clock, over, speed=args.speed, gcs=args.gcs, quiet=args.quiet,
                    overwrite=args.overwrite, allow_infeasible=args.allow_infeasible,
                    transport=args.transport, baud=baud)
        except KeyboardInterrupt as e:
            if getattr(e, "summary", None) is not None:     # a ground-station session's end
                print_summary(out, e.summary)
            raise
        print_summary(out, s)
        return 0
    if args.cmd == "experiment":
        over = parse_set(args.set)
        if args.seed is not None:
            over["seed"] = args.seed
        if args.out is not None and (args.overwrite or not (args.out / "sweep.json").is_file()):
            prepare_out(args.out, args.overwrite)       # else: the same command again resumes it
        args.backend = make_backend(args)
        out = args.out or default_out(args.name)
        if args.name == "r1":
            if args.plant is not None:
                over["plant"] = args.plant
            load_config("r1_step", over)                 # validate before flying anything
            ex.print_r1(ex.run_r1(out, over, args.clock, args.backend, plots=args.plots), out)
            return 0
        if args.name == "r2":
            plants = ["ideal", "rotors"] if args.plant in (None, "both") else [args.plant]
            for p in plants:
                if p not in ("ideal", "rotors"):
                    raise ConfigError(f"--plant '{p}' is not one of: ideal, rotors, both")
            if not args.tau > 0:
                raise ConfigError(f"--tau must be > 0, got {args.tau}")
            load_config("r2_side_steps", over)
            ex.print_r2(ex.run_r2(out, plants, over, args.tau, args.clock, args.backend, plots=args.plots), out)
            return 0
        if args.name in ("r3-weave", "r3-yaw", "r3-sweep", "r3-map"):
            return _r3(args, out, over)
        if args.name == "link-sweep":
            load_config("r1_step", over)
            ex.print_link_sweep(ex.run_link_sweep(out, over, clock=args.clock, backend=args.backend,
                                                  plots=args.plots), out)
            return 0
        raise ConfigError(f"unknown experiment '{args.name}' (r1, r2, link-sweep, r3-weave, r3-yaw, r3-sweep, r3-map)")
    if args.cmd == "demo":
        out = args.out or default_out("demo-r1_step")
        print("quadfl demo: the paper's R1 step, feedback linearization over MAVLink, lockstep SIL")
        s = fly("r1_step", out, args.clock, overwrite=args.overwrite)
        print_summary(out, s)
        print(f"figure: {out / 'flight.png'}")
        return 0
    if args.cmd == "traj":
        return _traj(args)
    if args.cmd == "scenarios":
        print_scenarios()
        return 0
    if args.cmd == "sweep":
        return sweep.run_command(args)
    if args.cmd in ("log", "plot", "link-trace"):
        return logtools.run_command(args, prog="quadfl")
    return 2


def entry() -> None:
    run_main("quadfl", lambda: main(sys.argv[1:]), (FlyError,))


if __name__ == "__main__":
    entry()
