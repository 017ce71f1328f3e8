"""``offboard``: the ground process's command line."""
from __future__ import annotations

if __name__ == "__main__":  # python -m offboard.cli: Ctrl-C is one line from here on.
    import _signal          # An import of ours asks the path finders (milliseconds);
    import os               # the builtin _signal and the loaded os do not.
    if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
        _signal.signal(_signal.SIGINT, lambda s, f: (os.write(2, b"offboard: interrupted\n"), os._exit(130)))

from tools.cli import quiet_interrupts  # cheap: first, so that a Ctrl-C during the imports below is one line

if __name__ == "__main__":              # python -m offboard.cli (as quadfl fly starts it)
    quiet_interrupts("offboard")

import argparse  # noqa: E402
import sys  # noqa: E402

from configs.schema import ConfigError  # noqa: E402
from tools.cli import (add_version, add_version_to_subcommands, node_config, open_link, run_main,  # noqa: E402
                       run_node)
from tools.procnet import udp_peer_alive  # noqa: E402


def _udpin(spec: str) -> tuple[str, int]:
    """``--pose-source udpin:HOST:PORT``, written as every endpoint is (mavlink_dialect/transport.py)."""
    from mavlink_dialect.transport import EndpointError, parse_endpoint
    try:
        ep = parse_endpoint(spec, "--pose-source")
    except EndpointError as e:
        raise ConfigError(str(e)) from None
    if ep.kind != "udpin":
        raise ConfigError(f"--pose-source expects udpin:HOST:PORT (a motion-capture bridge sends UDP), got '{spec}'")
    return ep.host, ep.port


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="offboard", description="The offboard ground process: the reference "
                                 "trajectory, s_ff and the disturbance model, answering one vehicle's poses "
                                 "over UDP.")
    add_version(ap)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly a scenario's reference against one vehicle")
    r.add_argument("--config", required=True, help="scenario YAML, by path or shipped name")
    r.add_argument("--vehicle", required=True, metavar="ENDPOINT",
                   help="the vehicle's endpoint: udpout:HOST:PORT, or serial:PATH:BAUD (a telemetry radio, "
                        "e.g. serial:/dev/ttyUSB0:57600)")
    r.add_argument("--out", required=True, help="telemetry log to write (.tlog)")
    r.add_argument("--duration", type=float, help="s, overrides the scenario's duration (as vehicle-sil run "
                   "takes it; the vehicle owns the clock and ends the flight)")
    r.add_argument("--seed", type=int, help="overrides the scenario's seed (as vehicle-sil run takes it)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    r.add_argument("--stats", help="write run statistics (JSON) here")
    r.add_argument("--timesync", action="store_true",
                   help="run TIMESYNC with the vehicle (realtime) and stamp the log with measured times on its clock")
    r.add_argument("--gcs", metavar="ENDPOINT",
                   help="the ground-station face: udpout:HOST:PORT (to a listening MAVSDK, MAVProxy or "
                        "QGroundControl) or udpin:HOST:PORT (listen there); one PX4 quadrotor, the vehicle's "
                        "system id (offboard/gcs.py)")
    r.add_argument("--pose-source", help="sensors.pose_path mocap: where the motion-capture bridge's ODOMETRY "
                   "comes in, udpin:HOST:PORT (offboard/README.md)")
    rp = sub.add_parser("replay", help="feed a recorded downlink into a fresh ground and compare its answers")
    rp.add_argument("tlog", help="RUN_DIR/offboard.tlog")
    rp.add_argument("--config", help="the run's config.yaml (default: beside the tlog)")
    add_version_to_subcommands(ap)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "replay":
        from offboard.replay import main_replay
        return main_replay(args.tlog, args.config)
    cfg = node_config(args)             # duration: auto is quadfl fly's to resolve: here, --duration
    from offboard.node import GroundNode
    pose_source = _udpin(args.pose_source) if args.pose_source else None
    if cfg.sensors.pose_path == "mocap" and pose_source is None:
        raise ConfigError("sensors.pose_path is mocap: give the bridge's endpoint, --pose-source udpin:HOST:PORT")
    gcs = None
    if args.gcs:
        from offboard.gcs import parse_gcs
        gcs = parse_gcs(args.gcs)
    link = open_link(args.vehicle, "--vehicle", cfg, listen=False)
    try:
        addr = None
        if link.kind == "udp":
            host, _, port = args.vehicle.partition(":")[2].rpartition(":")
            addr = (host, int(port))
        node = GroundNode(cfg, link, addr, args.out, timesync=args.timesync,
                          peer_alive=udp_peer_alive if link.kind == "udp" else None,   # serial: the timeouts
                          pose_source=pose_source, gcs=gcs)
        return run_node(node, args.stats, "offboard")
    finally:
        link.close()


def _user_errors() -> tuple[type, ...]:
    # looked at once an error has ended main: only a module this run imported can have raised its
    # error (the ground-station face, offboard.gcs, is imported only with --gcs)
    mods = (("offboard.node", "GroundError"), ("offboard.replay", "ReplayError"), ("offboard.gcs", "GcsError"))
    return tuple(getattr(sys.modules[m], name) for m, name in mods if m in sys.modules)


def entry() -> None:
    run_main("offboard", lambda: main(sys.argv[1:]), _user_errors)


if __name__ == "__main__":
    entry()
