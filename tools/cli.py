"""What every command-line front end shares (``quadfl``, ``vehicle-sil``,
``offboard``): one clear line for a user's mistake, never a traceback (unless
QUADFL_DEBUG is set), the exit codes, Ctrl-C at any moment as one line,
``--version``, the UDP bind with its clear errors, ``--set KEY=VALUE`` and the
link-emulation options. Argparse and process plumbing only: no maths, nothing
a flight's behaviour depends on.

Importing this module is cheap (the standard library's already loaded parts
only): the front ends import it first, to catch a Ctrl-C during their own
imports (numpy, scipy, the dialect), which take a good part of a second."""
from __future__ import annotations

import errno
import os
import _signal as signal  # the builtin: no enum module to import before the handler is in place
import sys
from collections.abc import Callable

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

_interrupt_said = False
_interrupt_raised = False               # a Ctrl-C raised KeyboardInterrupt while main() ran
_sigint_ignored: bool | None = None     # SIGINT was ignored when we started (nohup, a script's `cmd &`)


def _take_sigint(handler) -> None:
    """Handle SIGINT with ``handler``, unless the process started with it
    ignored (Python keeps it ignored then, and so do we) or this is not the
    main thread (signals are not ours to take there)."""
    global _sigint_ignored
    if _sigint_ignored is None:
        _sigint_ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    if not _sigint_ignored:
        try:
            signal.signal(signal.SIGINT, handler)
        except ValueError:
            pass


def _say_interrupted(prog: str) -> None:
    global _interrupt_said
    if not _interrupt_said:
        _interrupt_said = True
        try:
            sys.stdout.flush()
        except Exception:  # noqa: BLE001 - a signal may land inside a write; the line below matters more
            pass
        os.write(2, f"{prog}: interrupted\n".encode())


def _quiet_unraisable(unraisable) -> None:
    """``sys.unraisablehook`` while :func:`run_main` runs: our own Ctrl-C raised
    inside a callback that cannot pass it on (numba's cache load runs llvmlite's
    ctypes callbacks: "Exception ignored on calling ctypes callback function",
    with a traceback, seen on CI) is not printed; it is remembered
    (:func:`interrupt_raised`) and acted on when the callback returns. Anything
    else is printed as Python prints it."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _interrupt_raised:
        return
    sys.__unraisablehook__(unraisable)


def _raise_interrupt(signum, frame):
    """Python's own KeyboardInterrupt, remembered: a library may turn it into
    another error or swallow it. A C extension's init interrupted mid-import
    surfaces as ``ImportError: initialization failed`` (scipy's highspy, seen),
    and an ``except ImportError`` fallback around it loses the interrupt:
    the flight then flew to its end. :func:`run_main` ends as interrupted
    whatever came of it, and :func:`interrupt_raised` lets a long task check."""
    global _interrupt_raised
    _interrupt_raised = True
    raise KeyboardInterrupt


def interrupt_raised() -> bool:
    """A Ctrl-C came while main() ran, whatever the code it hit made of it."""
    return _interrupt_raised


def quiet_interrupts(prog: str) -> None:
    """From now on a Ctrl-C (SIGINT) ends the process at once with the one line
    ``PROG: interrupted`` and exit code 130: for the moments when nothing of
    ours is open to clean up (the imports before ``main`` runs, the exit after
    it), where Python's own KeyboardInterrupt would print a traceback."""
    def handler(signum, frame):
        _say_interrupted(prog)
        os._exit(EXIT_INTERRUPTED)

    _take_sigint(handler)


def run_main(prog: str, main: Callable[[], int],
             user_errors: tuple[type, ...] | Callable[[], tuple[type, ...]] = ()) -> None:
    """Call ``main`` and exit with its code; user errors become one line.

    ``user_errors``: the exception classes that are a user's mistake, or a
    function returning them, called once an error has ended ``main`` (a
    process's start-up need not import every module that defines one: an
    error of a module never imported cannot have been raised). While ``main``
    runs, Ctrl-C raises KeyboardInterrupt as usual, so the code it interrupts
    closes its logs; before and after, it ends the process at once. Once a
    Ctrl-C has come, the process ends as interrupted (130, one line) whatever
    the code it hit made of it (:func:`_raise_interrupt`)."""
    quiet_interrupts(prog)
    sys.unraisablehook = _quiet_unraisable
    known: tuple[type, ...] = ()
    try:
        try:
            from configs.schema import ConfigError
            known = (ConfigError,)
            _take_sigint(_raise_interrupt)
            code = main()
        finally:
            quiet_interrupts(prog)
        if _interrupt_raised and code != EXIT_INTERRUPTED:
            raise KeyboardInterrupt             # swallowed on the way: see _raise_interrupt
    except KeyboardInterrupt:
        _say_interrupted(prog)
        code = EXIT_INTERRUPTED
    except SystemExit:
        raise
    except BaseException as e:  # noqa: BLE001 - the last line of defence before a user's terminal
        if _interrupt_raised:                   # the interrupt, turned into another error
            _say_interrupted(prog)
            code = EXIT_INTERRUPTED
        else:
            code = _error_code(prog, e, (*known, *(user_errors() if callable(user_errors) else user_errors)))
    if code == EXIT_INTERRUPTED:
        # interrupted: the line is said and every log closed (the nodes close theirs).
        # Leave now: a normal interpreter exit after a KeyboardInterrupt could report
        # death by SIGINT (-2) instead of 130, measured on about half of the runs
        # interrupted during a flight's start-up (tests/test_cli.py).
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()
            except Exception:  # noqa: BLE001 - a closed or broken pipe: nothing more to say
                pass
        os._exit(code)
    sys.exit(code)


def _error_code(prog: str, e: BaseException, known: tuple[type, ...]) -> int:
    """The one line for an error that ended ``main``, and the exit code."""
    if isinstance(e, known):
        print(f"{prog}: {e}", file=sys.stderr)
        return EXIT_USAGE
    if isinstance(e, OSError):
        if e.errno == errno.EADDRINUSE:
            print(f"{prog}: address in use: {e.filename or ''}{e.strerror}", file=sys.stderr)
        else:
            where = f" {e.filename}" if e.filename else ""
            print(f"{prog}: {e.strerror or e}{where}", file=sys.stderr)
        return EXIT_USAGE
    if os.environ.get("QUADFL_DEBUG"):
        import traceback
        traceback.print_exception(e)
    print(f"{prog}: internal error: {type(e).__name__}: {e} (set QUADFL_DEBUG=1 for the traceback)",
          file=sys.stderr)
    return 70


def version_text(prog: str) -> str:
    """``PROG VERSION (commit SHA)``: the installed distribution's version and the checkout's commit."""
    from tools.provenance import commit, version

    v = version("quadfl")
    c = commit(short=True)
    text = f"{prog} {v}" if v else f"{prog} (version unknown: the package is not installed)"
    return text + (f" (commit {c})" if c else "")


def add_version(ap) -> None:
    """``--version``: print :func:`version_text` and exit (the commit is looked up only then)."""
    import argparse

    class _Version(argparse.Action):
        def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
            super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

        def __call__(self, parser, namespace, values, option_string=None):
            print(version_text(parser.prog.split()[0]))
            parser.exit()

    ap.add_argument("--version", action=_Version, help="print the version and the commit, and exit")


def add_version_to_subcommands(ap) -> None:
    """``--version`` on every subcommand under ``ap`` too (``quadfl fly
    --version``, ``vehicle-sil run --version``): call it once they are all
    added. A subcommand's positionals are not required first: argparse runs
    an action as it meets the flag."""
    import argparse

    for a in ap._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub in a.choices.values():
                if "--version" not in sub._option_string_actions:
                    add_version(sub)
                add_version_to_subcommands(sub)


def open_link(spec: str, option: str, cfg, listen: bool):
    """The transport for an endpoint written on a command line
    (``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``serial:PATH:BAUD``;
    mavlink_dialect/transport.py). ``listen``: the vehicle, which waits for
    the ground's hello (udpin or serial); otherwise the ground, which speaks
    first (udpout or serial). Every problem is one line (ConfigError, or an
    OSError with its reason)."""
    from configs.schema import ConfigError
    from mavlink_dialect.transport import EndpointError, TransportError, open_transport, parse_endpoint

    try:
        ep = parse_endpoint(spec, option, allow_port_zero=listen)
    except EndpointError as e:
        raise ConfigError(str(e)) from None
    if listen and ep.kind == "udpout":
        raise ConfigError(f"{option} {spec}: the vehicle listens for its ground: use udpin:HOST:PORT "
                          f"(or serial:PATH:BAUD)")
    if not listen and ep.kind == "udpin":
        raise ConfigError(f"{option} {spec}: the ground speaks first: give the vehicle's address as "
                          f"udpout:HOST:PORT (or serial:PATH:BAUD)")
    messages = None
    if ep.kind == "serial":
        import mavlink_dialect as md
        from mavlink_dialect.transport import message_table
        messages = message_table(md.dialect())
    try:
        return open_transport(ep, messages, bits_per_byte=cfg.link.serial_bits_per_byte,
                              queue_limit_bytes=int(cfg.link.serial_queue_bytes))
    except TransportError as e:
        raise OSError(e.errno, e.strerror) from None


def run_node(node, stats_path: str | None, prog: str) -> int:
    """Run a process's node to its end and return its exit code; its stats
    (``--stats``) are written however it ended."""
    try:
        return node.run()
    finally:
        if stats_path:
            try:
                stats = node.stats()
            except Exception as e:  # noqa: BLE001 - say what broke, in the file and on the way out
                write_stats(stats_path, {"stats_error": f"{type(e).__name__}: {e}"}, prog)
                raise
            write_stats(stats_path, stats, prog)


def write_stats(path: str, stats: dict, prog: str) -> None:
    """A process's run statistics as JSON, with its peak memory."""
    import json

    try:
        with open(path, "w") as f:
            json.dump({**stats, "peak_rss_kib": peak_rss_kib()}, f, indent=2)
    except OSError as e:
        print(f"{prog}: cannot write stats {path}: {e.strerror}", file=sys.stderr)


def peak_rss_kib() -> int:
    """This process's peak resident memory, KiB. ``VmHWM`` from /proc where it
    exists: ``ru_maxrss`` of a child started by ``subprocess`` starts from its
    parent's peak on Linux, so it overstates a small process started by a big one."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def parse_set(items: list[str]) -> dict:
    """``["control.k3=200", "plant=rotors"]`` -> nested mapping (values parsed as YAML)."""
    import yaml

    from configs.schema import ConfigError

    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects KEY=VALUE, got '{item}'")
        key, _, raw = item.partition("=")
        try:
            val = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--set {key}: cannot parse value '{raw}'") from None
        node = out
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {key}: '{p}' is set twice")
        node[parts[-1]] = val
    return out


def node_config(args, extra: dict | None = None):
    """The configuration a process started by hand flies (``offboard run``,
    ``vehicle-sil run``): ``--config`` with its ``--set``s, then ``extra`` (the
    vehicle's link flags), ``--duration`` and ``--seed``; its duration must be
    fixed (:func:`configs.schema.fixed_duration`: ``auto`` is quadfl fly's)."""
    from configs.schema import fixed_duration, load_config, merge_overrides

    over = merge_overrides(parse_set(args.set), extra or {})
    if args.duration is not None:
        over["duration"] = args.duration
    if args.seed is not None:
        over["seed"] = args.seed
    cfg = load_config(args.config, over)
    fixed_duration(cfg)
    return cfg

# ------------------------------------------------------- link options ---
# The link on the command line of `quadfl fly` and `vehicle-sil run`: a value
# UP:DOWN sets the two directions apart, a single value both.

def add_link_options(ap) -> None:
    g = ap.add_argument_group("link emulation (UP:DOWN sets the directions apart, one value both)")
    g.add_argument("--uplink-latency-ms", type=float, metavar="MS",
                   help="fixed delay ground -> vehicle, ms (link.uplink_latency_ms)")
    g.add_argument("--downlink-latency-ms", type=float, metavar="MS",
                   help="fixed delay vehicle -> ground, ms (link.downlink_latency_ms)")
    g.add_argument("--jitter-ms", metavar="MS[:MS]",
                   help="ms, random part of the latency (its distribution: link.uplink.jitter_dist, uniform)")
    g.add_argument("--loss", metavar="P[:P]", help="loss probability, 0 to 0.99")
    g.add_argument("--burst-len", metavar="N[:N]",
                   help="packets: mean length of a loss burst (Gilbert-Elliott); unset, losses are independent")
    g.add_argument("--blackout", action="append", default=[], metavar="START:DURATION",
                   help="s: cut the uplink (repeatable)")
    g.add_argument("--link-trace", metavar="CSV[:CSV]",
                   help="per-packet delays and losses from a recorded trace (as quadfl link-trace writes); "
                        "replaces jitter and loss")
    g.add_argument("--link-preset", metavar="NAME[:NAME]",
                   help="radio-2g4 | telemetry-57k6: sets only the radio's air rate, framing overhead and "
                        "queue limit (where not set); latency, jitter, loss, duplicates and corruption "
                        "stay the scenario's")


def _split(opt: str, raw: str, conv) -> tuple:
    from configs.schema import ConfigError

    parts = raw.split(":")
    if len(parts) not in (1, 2) or not all(parts):
        raise ConfigError(f"--{opt} expects VALUE or UP:DOWN, got '{raw}'")
    try:
        vals = [conv(p) for p in parts]
    except ValueError:
        raise ConfigError(f"--{opt}: cannot read '{raw}'") from None
    return (vals[0], vals[-1])


def link_overrides(args) -> dict:
    """A nested override mapping from the link options of :func:`add_link_options`."""
    from configs.schema import ConfigError

    up: dict = {}
    down: dict = {}
    link: dict = {}
    if args.uplink_latency_ms is not None:
        link["uplink_latency_ms"] = args.uplink_latency_ms
    if args.downlink_latency_ms is not None:
        link["downlink_latency_ms"] = args.downlink_latency_ms
    for opt, key, conv in (("jitter_ms", "jitter_ms", float), ("loss", "loss", float),
                           ("burst_len", "burst_len", float), ("link_trace", "trace", str),
                           ("link_preset", "preset", str)):
        raw = getattr(args, opt)
        if raw is not None:
            u, d = _split(opt.replace("_", "-"), raw, conv)
            up[key], down[key] = u, d
    if args.blackout:
        bo = []
        for raw in args.blackout:
            parts = raw.split(":")
            try:
                if len(parts) != 2:
                    raise ValueError
                bo.append([float(parts[0]), float(parts[1])])
            except ValueError:
                raise ConfigError(f"--blackout expects START:DURATION in seconds, got '{raw}'") from None
        up["blackouts"] = bo
    if up:
        link["uplink"] = up
    if down:
        link["downlink"] = down
    return {"link": link} if link else {}
