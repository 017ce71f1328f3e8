"""``vehicle-sil``: the vehicle process's command line."""
from __future__ import annotations

if __name__ == "__main__":  # python -m vehicle_sil.cli: Ctrl-C is one line from here on.
    import _signal          # An import of ours asks the path finders (milliseconds);
    import os               # the builtin _signal and the loaded os do not.
    if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
        _signal.signal(_signal.SIGINT, lambda s, f: (os.write(2, b"vehicle-sil: interrupted\n"), os._exit(130)))

from tools.cli import quiet_interrupts  # cheap: first, so that a Ctrl-C during the imports below is one line

if __name__ == "__main__":              # python -m vehicle_sil.cli (as quadfl fly starts it)
    quiet_interrupts("vehicle-sil")

import argparse  # noqa: E402
import sys  # noqa: E402

from configs.schema import ConfigError  # noqa: E402
from tools.cli import (add_link_options, add_version, add_version_to_subcommands, interrupt_raised,  # noqa: E402
                       link_overrides, node_config, open_link, run_main, run_node)
from tools.procnet import udp_peer_alive  # noqa: E402


def _gcs(spec: str | None, opt: str = "--gcs"):
    """``udpout:HOST:PORT`` -> (host, port), written as every endpoint is (mavlink_dialect/transport.py)."""
    if spec is None:
        return None
    from mavlink_dialect.transport import EndpointError, parse_endpoint
    try:
        ep = parse_endpoint(spec, opt)
    except EndpointError as e:
        raise ConfigError(str(e)) from None
    if ep.kind != "udpout":
        raise ConfigError(f"{opt} expects udpout:HOST:PORT, got '{spec}'")
    return ep.host, ep.port


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vehicle-sil", description="The SIL vehicle process: the onboard law, "
                                 "the plant and the emulated link, serving one ground process (offboard run) "
                                 "over UDP.")
    add_version(ap)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly a scenario, serving one ground process over UDP")
    r.add_argument("--config", required=True, help="scenario YAML, by path or shipped name")
    r.add_argument("--link", metavar="ENDPOINT",
                   help="the link to the ground: udpin:HOST:PORT (listen; port 0: a free one, printed) or "
                        "serial:PATH:BAUD (a telemetry radio, e.g. serial:/dev/ttyUSB0:57600)")
    r.add_argument("--port", type=int, help="shorthand for --link udpin:HOST:PORT (HOST: --host)")
    r.add_argument("--host", default="127.0.0.1", help="with --port: the address to bind (default 127.0.0.1)")
    r.add_argument("--out", required=True, help="telemetry log to write (.tlog)")
    r.add_argument("--duration", type=float, help="s, overrides the scenario's duration")
    r.add_argument("--seed", type=int, help="overrides the scenario's seed")
    r.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep (default): simulated time, waits for each answer; realtime: the wall clock")
    r.add_argument("--speed", type=float, help="lockstep: cap at this many times real time")
    r.add_argument("--gcs", help="ground-station endpoint, udpout:HOST:PORT (MAVProxy, QGroundControl)")
    r.add_argument("--mocap", help="sensors.pose_path mocap: the ground's pose endpoint, udpout:HOST:PORT "
                   "(this process plays the motion-capture system)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    r.add_argument("--stats", help="write run statistics (JSON) here")
    r.add_argument("--progress", action="store_true", help="print the simulated time every second")
    r.add_argument("--supervised", action="store_true",
                   help="started by a front end that watches the ground's process (quadfl fly): wait for the "
                        "ground's hello up to vehicle_process.peer_alive_backstop_s, not hello_timeout_s")
    add_link_options(r)
    rp = sub.add_parser("replay", help="feed a recorded uplink into a fresh vehicle; compare its SIM_TRUTH")
    rp.add_argument("tlog", help="RUN_DIR/vehicle.tlog")
    rp.add_argument("--config", help="the run's config.yaml (default: beside the tlog)")
    rp.add_argument("--out", help="also keep the replayed log here")
    add_version_to_subcommands(ap)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "replay":
        from vehicle_sil.replay import main_replay
        return main_replay(args.tlog, args.config, args.out)
    cfg = node_config(args, link_overrides(args))   # duration: auto is quadfl fly's: here, --duration
    if args.speed is not None and not args.speed > 0:
        raise ConfigError(f"--speed must be > 0, got {args.speed}")
    gcs = _gcs(args.gcs)
    if (args.link is None) == (args.port is None):
        raise ConfigError("vehicle-sil run: give the link to the ground as --link ENDPOINT "
                          "(udpin:HOST:PORT or serial:PATH:BAUD) or --port P, one of the two")
    spec = args.link if args.link is not None else f"udpin:{args.host}:{args.port}"
    mocap = _gcs(args.mocap, "--mocap")
    if cfg.sensors.pose_path == "mocap" and mocap is None:
        raise ConfigError("sensors.pose_path is mocap: give the ground's pose endpoint, --mocap udpout:HOST:PORT")
    from vehicle_sil.node import VehicleNode
    link = open_link(spec, "--link" if args.link is not None else "--port", cfg, listen=True)
    try:
        node = VehicleNode(cfg, link, args.out, clock=args.clock, speed=args.speed, gcs=gcs,
                           progress=args.progress,
                           peer_alive=udp_peer_alive if link.kind == "udp" else None,   # serial: the watchdog
                           supervised=args.supervised, mocap=mocap, interrupted=interrupt_raised)
    except BaseException:
        link.close()
        raise
    print(f"vehicle-sil: listening on {link.describe()}", flush=True)
    try:
        return run_node(node, args.stats, "vehicle-sil")
    finally:
        link.close()


def _user_errors() -> tuple[type, ...]:
    # looked at once an error has ended main: only a module this run imported can have raised its error
    mods = (("vehicle_sil.node", "VehicleError"), ("vehicle_sil.replay", "ReplayError"))
    return tuple(getattr(sys.modules[m], name) for m, name in mods if m in sys.modules)


def entry() -> None:
    run_main("vehicle-sil", lambda: main(sys.argv[1:]), _user_errors)


if __name__ == "__main__":
    entry()
