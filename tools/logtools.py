"""Tools for recorded logs: ``quadfl log dump``, ``quadfl plot`` and ``quadfl link-trace``.

Each command is a pure function (``dump``, ``plot``, ``extract_trace`` /
``write_trace``) that raises :class:`LogToolError` (a ``ValueError``) worded as
one line for the user, and a ``main_*`` function that prints and returns an
exit code; no command shows a traceback for a missing file, a truncated or
damaged log, a file that is not a tlog, or a log of another dialect.  Also
runnable as ``python -m tools.logtools {dump,plot,link-trace} ...``.

``dump``
    Every record of a ``.tlog`` (our dialect and the common messages), one a
    line: time in seconds (6 decimals, exact), ``sysid/compid``, type, then
    ``name=value`` for each field (``float`` fields in the shortest form that
    reads back to the same float32).  With ``--json``: one JSON object a line,
    ``{"t_us", "src": [sysid, compid], "seq", "type", "fields": {...}}`` (the
    fields are nested because some messages have fields named ``type``, such
    as HEARTBEAT's); floats are numbers, NaN and infinities ``null``.  At the
    end, on stderr, the reader's counts.  Exit codes of ``main_dump``: 0 the
    whole file read; 1 records shown but the log is damaged (bad stretches
    skipped, or it ends in the middle of a record); 2 nothing to show (missing
    file, no decodable record: not a tlog or another dialect, unknown
    ``--types`` name).

``plot``
    Redraws a run folder's ``flight.png`` from its logs (``tools.report.plot_flight``).

``link-trace``
    Per-packet link traces of a recorded run, one per direction, in the trace
    format of :mod:`vehicle_sil.link` (``seq,t_send_us,t_arrive_us``, ``seq``
    consecutive from 0, ``t_arrive_us`` empty when lost), written as
    ``uplink.csv`` and ``downlink.csv`` with a ``README.txt`` saying how they
    were derived; ``vehicle_sil.link.load_trace`` reads them back, so a run's
    link can be replayed in another run.

How the link traces are derived (and what they assume)
-------------------------------------------------------
Both logs hold the raw MAVLink 2 packets of the link, on the vehicle's clock:

* ``vehicle.tlog``: what the vehicle sent (system 1, component 1), stamped at
  send time; and the ground's packets (system 200, component 26; 255/190 in
  recordings from before issue 12, which are read the same) stamped when
  the emulated uplink delivered them to the law.  ``SIM_TRUTH`` (component 25)
  is not a link packet and is left out.
* ``offboard.tlog``: each packet the ground received from the vehicle, and
  each packet it sent, stamped with the time of the pose it was answering
  (``POSITION_TARGET_LOCAL_NED``, component 25, is log-only and left out).

Downlink (vehicle -> ground): send time = the vehicle's stamp (measured).
Arrival: the ground does not log when a packet arrived, only the pose time,
so it is *reconstructed* as ``pose time + link.downlink_latency_ms`` (from the
run's ``config.yaml``) for packets that carry a pose time (``ODOMETRY``,
``FL_VEHICLE_STATE``: their ``time_usec`` is their send time); packets that
carry none (``HEARTBEAT``, ``STATUSTEXT``, which the ground stamps with the
previous pose's time) get ``send time + link.downlink_latency_ms``.  Which
packets arrived (and so the losses) is measured; the downlink delays are the
configured latency by construction.

Uplink (ground -> vehicle): in lockstep the ground answers at the moment the
pose reaches it, so send time = the pose time the packet is stamped with +
``link.downlink_latency_ms`` (reconstructed); arrival = the vehicle's stamp
when the link delivered it to the law (measured, on the law's 500 Hz ticks).

These reconstructions are exact for a lockstep run whose downlink has a
fixed latency (no jitter, bandwidth limit or trace); otherwise the downlink
delays and the uplink send times are off by what the downlink added, and the
README says so.  The round trip pose -> answer delivered to the law is
measured entirely on the vehicle clock and is reported in the README as a
check of the configured ``L_down + L_up``.  A realtime run with TIMESYNC
(``quadfl fly --clock realtime``, or ``offboard run --timesync``; its
``offboard_stats.json`` says ``log_clock: vehicle (TIMESYNC)``) needs no
reconstruction: the ground stamped its log with measured times on the vehicle
clock, so both directions' send and arrival times are measured.  A realtime
run without TIMESYNC gets the reconstruction, and its uplink delays then also
hold the ground's compute time and the loopback transfer.

Matching: a packet is identified by its stream (``srcSystem, srcComponent``),
``msgid``, ``seq`` and payload; each stream is matched in send order, so
``seq`` wrapping at 256 is harmless, and a received packet is paired with the
next unmatched sent packet of the same identity, bounded by the receiver's
time (the vehicle's delivery stamp; for the ground, the next pose time it
received), which also pairs correctly across a gap of more than 256 lost
packets.  (The nodes pack with ``mavlink_dialect.pack``, which advances
``seq`` per stream; with it the payload tells apart packets 256 apart, and
heartbeats, whose payloads repeat, are paired in order.)  A second copy of a
packet already received is a duplicate (counted; the trace keeps the first
arrival).  A sent packet never received is lost.
Left out of the traces: the start-up handshake (``FL_HELLO`` and what the
ground sent before the vehicle's hello), the vehicle's end-of-run
``HEARTBEAT`` (``MAV_STATE_POWEROFF``): both go straight to the socket, not
through the emulated link; and the packets still in flight when the run
ended (sent later than the last tick minus the configured latency and never
received).
"""
from __future__ import annotations

import argparse
import bisect
import difflib
import json
import math
import os
import statistics
import struct
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import mavlink_dialect as md      # cheap: the generated dialect module loads on first use

__all__ = [
    "LogToolError", "Dump", "dump", "format_record", "stats_line", "main_dump",
    "plot", "main_plot",
    "TraceRow", "TraceRows", "extract_trace", "write_trace", "match_stream", "main_link_trace",
    "parse_types", "add_commands", "run_command", "build_parser", "main",
]

VEHICLE_TLOG = "vehicle.tlog"
OFFBOARD_TLOG = "offboard.tlog"
CONFIG_YAML = "config.yaml"
SUMMARY_JSON = "summary.json"
UPLINK_CSV = "uplink.csv"
DOWNLINK_CSV = "downlink.csv"
TRACE_README = "README.txt"

NO_RECORDS = "no MAVLink records (not a tlog, or another dialect)"

_VEHICLE_SYSID, _GROUND_SYSIDS, _TRUTH_COMPID = md.VEHICLE_SYSID, md.GROUND_SYSIDS, md.TRUTH_COMPID


class LogToolError(ValueError):
    """A problem with a user's file, worded as one line; ``exit_code`` for the CLI."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class _Records:
    """A reader's records, stopping cleanly where the reader itself fails.

    ``TlogReader`` raises IndexError on a file whose last byte is a MAVLink 1
    start marker (0xFE): its MAVLink 1 branch reads the length byte past the
    end.  That happens only at the very end of the file, so it is taken as
    what it is, a log that ends in the middle of a record (``cut_short``)."""

    def __init__(self, reader: Any) -> None:
        self.reader = reader
        self.cut_short = False

    def __iter__(self) -> Iterator[tuple[int, Any]]:
        it = iter(self.reader)
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except IndexError:
                self.cut_short = True
                return
            yield rec


def _open_tlog(path: Path):
    from mavlink_dialect.tlog import TlogError, read_tlog

    if path.is_dir():
        raise LogToolError(f"{path}: is a folder, not a tlog")
    try:
        return read_tlog(path)
    except TlogError as e:
        raise LogToolError(str(e)) from None


# ======================================================================= dump

_F32 = struct.Struct("<f")


def _f32(v: float) -> str:
    """Shortest decimal that reads back to the same float32."""
    if v != v:
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    b = _F32.pack(v)
    for p in (7, 8):
        s = f"{v:.{p}g}"
        if _F32.pack(float(s)) == b:
            return s
    return f"{v:.9g}"


def _text_value(v: Any, ftype: str) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_text_value(x, ftype) for x in v) + "]"
    if isinstance(v, (bytes, bytearray)):
        return "[" + ",".join(str(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return _f32(v) if ftype == "float" else repr(v)
    return str(v)


def _json_value(v: Any, ftype: str) -> Any:
    if isinstance(v, (list, tuple)):
        return [_json_value(x, ftype) for x in v]
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return None
        return float(_f32(v)) if ftype == "float" else v
    return v


def _time_text(t_us: int) -> str:
    return f"{t_us // 1_000_000}.{t_us % 1_000_000:06d}"


def format_record(t_us: int, msg: Any, json_lines: bool = False) -> str:
    """One line for one record: text (``t sys/comp TYPE name=value ...``) or JSON."""
    names = msg.get_fieldnames()
    types = getattr(msg, "fieldtypes", None) or [""] * len(names)
    if json_lines:
        obj = {"t_us": t_us, "src": [msg.get_srcSystem(), msg.get_srcComponent()], "seq": msg.get_seq(),
               "type": msg.get_type(),
               "fields": {n: _json_value(getattr(msg, n), ft) for n, ft in zip(names, types)}}
        return json.dumps(obj, allow_nan=False, separators=(",", ":"))
    parts = [_time_text(t_us), f"{msg.get_srcSystem()}/{msg.get_srcComponent()}", msg.get_type()]
    parts += [f"{n}={_text_value(getattr(msg, n), ft)}" for n, ft in zip(names, types)]
    return " ".join(parts)


def _message_names() -> set[str]:
    from mavlink_dialect import dialect

    return {cls.msgname for cls in dialect().mavlink_map.values()}


def _normalise_types(types: Iterable[str] | None) -> set[str] | None:
    if types is None:
        return None
    wanted = {t.strip().upper() for t in types if t and t.strip()}
    if not wanted:
        raise LogToolError("--types: no message type given (e.g. --types SIM_TRUTH,FL_SNAP_FF)")
    known = _message_names()
    for t in sorted(wanted - known):
        close = difflib.get_close_matches(t, known, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise LogToolError(f"--types: the dialect has no message {t}{hint}")
    return wanted


def stats_line(path: Path | str, stats: Any, shown: int | None = None) -> str:
    """The reader's counts for ``path`` as one line."""
    def n(k: int, one: str, many: str) -> str:
        return f"{k} {one if k == 1 else many}"

    text = (f"{path}: {n(stats.decoded, 'record', 'records')} decoded, "
            f"{n(stats.bad_data, 'bad stretch', 'bad stretches')} ({stats.skipped_bytes} bytes skipped), "
            f"{stats.truncated_bytes} truncated bytes")
    if stats.mavlink1:
        text += f", {stats.mavlink1} of them MAVLink 1"
    if stats.unknown:
        text += (f", {n(stats.unknown, 'record', 'records')} of message ids this dialect "
                 f"does not know (skipped)")
    if shown is not None:
        text += f"; {shown} shown"
    return text


def _stats_text(d: Dump) -> str:
    text = stats_line(d.path, d.stats, d.shown if d.types is not None else None)
    if d.cut_short:
        text += (" (the reader stopped at a partial record at the end of the file: "
                 "these counts may miss the bytes before it)")
    return text


def _damage(path: Path, stats: Any, cut_short: bool = False) -> str | None:
    """One line about what could not be read, or None for a clean log."""
    if stats.decoded == 0:
        return f"{path}: {NO_RECORDS}"
    parts = []
    if cut_short:
        parts.append("it ends in the middle of a record (the last bytes could not be read)")
    if stats.bad_data:
        parts.append(f"{stats.bad_data} damaged stretch{'es' if stats.bad_data != 1 else ''} "
                     f"({stats.skipped_bytes} bytes) skipped")
    if stats.truncated_bytes:
        parts.append(f"it ends in the middle of a record ({stats.truncated_bytes} bytes ignored: "
                     f"the log was cut short)")
    if not parts:
        return None
    shown = "the 1 readable record is shown" if stats.decoded == 1 else \
        f"the {stats.decoded} readable records are shown"
    return f"{path}: damaged log: " + "; ".join(parts) + "; " + shown


class Dump:
    """Iterator of a tlog's lines (see :func:`dump`); ``stats`` and ``shown`` after iteration."""

    def __init__(self, path: str | os.PathLike, json_lines: bool = False, types: Iterable[str] | None = None):
        self.path = Path(path)
        self.json_lines = bool(json_lines)
        self.types = _normalise_types(types)
        self._reader = _open_tlog(self.path)
        self.stats = self._reader.stats
        self.shown = 0
        self.cut_short = False      # the reader stopped at a partial record at the very end

    def __iter__(self) -> Iterator[str]:
        from mavlink_dialect.tlog import TlogError

        types, js = self.types, self.json_lines
        records = _Records(self._reader)
        try:
            for t_us, msg in records:
                if types is not None and msg.get_type() not in types:
                    continue
                self.shown += 1
                yield format_record(t_us, msg, js)
        except TlogError as e:
            raise LogToolError(str(e)) from None
        self.cut_short = records.cut_short
        problem = _damage(self.path, self.stats, self.cut_short)
        if problem is not None:
            raise LogToolError(problem, exit_code=2 if self.stats.decoded == 0 else 1)


def dump(path: str | os.PathLike, json_lines: bool = False, types: Iterable[str] | None = None) -> Dump:
    """The lines of ``quadfl log dump``: every record of a tlog, one a line.

    Parameters
    ----------
    path : path of the ``.tlog``.
    json_lines : one JSON object a line instead of text.
    types : message type names to keep (case-insensitive); None keeps all.

    Returns
    -------
    Dump
        An iterator of lines (no newline); its ``stats`` (the reader's
        ``TlogReadStats``) and ``shown`` are complete once it is exhausted.

    Raises
    ------
    LogToolError
        At the call: a missing or unreadable file, a folder, an unknown type
        name.  At the end of iteration, after the readable lines: the log held
        no decodable record (``exit_code`` 2: not a tlog, or another dialect),
        or it is damaged or truncated (``exit_code`` 1).
    """
    return Dump(path, json_lines, types)


def parse_types(text: str | None) -> set[str] | None:
    """``--types A,B`` -> {"A", "B"} (None: all)."""
    if text is None:
        return None
    return {t.strip() for t in text.split(",") if t.strip()}


def _stdout_gone() -> None:
    # the reader of a pipe (head, less) went away: no more output, no "Broken pipe" at exit
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _err(prog: str | None, message: object) -> None:
    """A problem on stderr, as ``PROG: message`` when the command's name is given."""
    print(f"{prog}: {message}" if prog else message, file=sys.stderr)


def main_dump(path: str | os.PathLike, json_lines: bool = False, types: Iterable[str] | None = None,
              prog: str | None = None) -> int:
    """``quadfl log dump``: print the lines to stdout, the counts and any problem to stderr
    (a problem prefixed ``PROG:`` when ``prog`` is given)."""
    out, err = sys.stdout, sys.stderr
    try:
        d = dump(path, json_lines, types)
    except LogToolError as e:
        _err(prog, e)
        return e.exit_code
    code = 0
    problem = None
    try:
        write = out.write
        for line in d:
            write(line)
            write("\n")
        out.flush()
    except LogToolError as e:
        problem, code = str(e), e.exit_code
    except BrokenPipeError:
        _stdout_gone()
        return 0
    print(_stats_text(d), file=err)
    if problem is not None:
        _err(prog, problem)
    return code


# ======================================================================= plot

def _read_yaml(path: Path) -> dict:
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise LogToolError(f"{path}: cannot read: {e.strerror or e}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise LogToolError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise LogToolError(f"{path}: not a run configuration (expected a YAML mapping)")
    return data


def _run_clock(run_dir: Path) -> str | None:
    try:
        return json.loads((run_dir / SUMMARY_JSON).read_text(encoding="utf-8"))["run"]["clock"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _check_run_dir(run_dir: Path, needs: Sequence[str]) -> None:
    if not run_dir.exists():
        raise LogToolError(f"{run_dir}: no such run folder")
    if not run_dir.is_dir():
        raise LogToolError(f"{run_dir}: not a folder (give the run folder that holds {' and '.join(needs)})")
    missing = [n for n in needs if not (run_dir / n).is_file()]
    if missing:
        raise LogToolError(f"{run_dir}: not a run folder: no {' or '.join(missing)} "
                           f"(a run of `quadfl fly` holds {', '.join(needs)})")


def _readable(path: Path) -> None:
    """Raise unless the tlog holds decodable records (a clear line instead of a plotting error)."""
    r = _open_tlog(path)
    for _ in _Records(r):
        r.close()
        return
    raise LogToolError(f"{path}: {NO_RECORDS}")


def plot(run_dir: str | os.PathLike, out_png: str | os.PathLike | None = None) -> Path:
    """Redraw a run's figure from its logs; returns the PNG written (default RUN_DIR/flight.png)."""
    from tools.report import plot_flight

    run_dir = Path(run_dir)
    _check_run_dir(run_dir, (VEHICLE_TLOG, OFFBOARD_TLOG))
    for name in (VEHICLE_TLOG, OFFBOARD_TLOG):
        _readable(run_dir / name)
    out = Path(out_png) if out_png is not None else run_dir / "flight.png"
    title = run_dir.resolve().name
    if (run_dir / CONFIG_YAML).is_file():
        try:
            cfg = _read_yaml(run_dir / CONFIG_YAML)
            clock = _run_clock(run_dir) or "lockstep"
            title = f"{title}: {cfg.get('controller', '?')} on the {cfg.get('plant', '?')} plant, {clock}"
        except LogToolError:
            pass
    try:
        plot_flight(run_dir, out, title=title)
    except ValueError as e:         # no SIM_TRUTH records
        raise LogToolError(str(e)) from None
    except IndexError:              # the reader's failure on a final 0xFE byte (see _Records)
        raise LogToolError(f"{run_dir}: a log ends in a partial MAVLink 1 record that the tlog reader "
                           f"cannot read past: cut it off (quadfl log dump shows where)") from None
    except OSError as e:
        raise LogToolError(f"{out}: cannot write the figure: {e.strerror or e}") from None
    return out


def main_plot(run_dir: str | os.PathLike, out_png: str | os.PathLike | None = None,
              prog: str | None = None) -> int:
    """``quadfl plot``: redraw and say where (a problem prefixed ``PROG:`` when given)."""
    try:
        out = plot(run_dir, out_png)
    except LogToolError as e:
        _err(prog, e)
        return e.exit_code
    print(f"figure: {out}")
    return 0


# ================================================================ link trace

class TraceRow(NamedTuple):
    """One packet of a trace: ``seq`` (row number), send and arrival times [us] (None: lost), type."""

    seq: int
    t_send_us: int
    t_arrive_us: int | None
    msg: str


class TraceRows(list):
    """The rows of one direction (a list of :class:`TraceRow`) with what was counted."""

    def __init__(self, direction: str, rows: Iterable[TraceRow] = ()) -> None:
        super().__init__(rows)
        self.direction = direction
        self.sender = ""
        self.receiver = ""
        self.received = 0
        self.lost = 0
        self.duplicates = 0
        self.stray = 0            # received packets with no sent packet to pair (sent outside the flight)
        self.in_flight = 0        # sent in the last latency before the end, never received: left out
        self.left_out = 0         # handshake and end-of-run packets (not sent through the emulated link)
        self.clamped = 0          # reconstructed send times raised to the previous one (kept in send order)

    def delays_us(self) -> list[int]:
        return [r.t_arrive_us - r.t_send_us for r in self if r.t_arrive_us is not None]


@dataclass
class _Pkt:
    t_us: int                      # the log's stamp
    stream: tuple[int, int]
    key: tuple                     # (msgid, seq, payload)
    msg: str
    time_usec: int | None          # the message's own time field, if any
    upper: int | None = None       # receiver: latest possible send time (None: unknown)
    extra: dict = field(default_factory=dict)


def match_stream(sent_keys: Sequence[Any], sent_t: Sequence[int], recv_keys: Sequence[Any],
                 recv_upper: Sequence[int | None], back: int = 64) -> tuple[list[int | None], int, int]:
    """Pair the received packets of one stream with the sent ones, in order.

    Parameters
    ----------
    sent_keys, sent_t : identity (e.g. ``(msgid, seq, payload)``) and send time of
        each sent packet, in send order.
    recv_keys, recv_upper : identity of each received packet, in arrival order,
        and the latest time it can have been sent (None: unknown).
    back : how far behind the last pairing (in sent packets) a received packet
        is still taken as a late (reordered) arrival or a duplicate.

    Returns
    -------
    (first, duplicates, stray)
        ``first[j]``: index of the received packet that delivered sent packet
        ``j`` first, or None (lost); the number of further copies; the number
        of received packets that pair with nothing sent.

    Notes
    -----
    Identities repeat (``seq`` wraps at 256; heartbeats have equal payloads),
    so a received packet takes the next unpaired sent packet of its identity
    after the last pairing -- or, with a time bound, the last one sent by
    then, which stays right across a gap of more than 256 lost packets.  If
    none is left ahead, the nearest one behind (within ``back``) is a late
    arrival if unpaired, else the packet is a duplicate.
    """
    by_key: dict[Any, list[int]] = {}
    for j, k in enumerate(sent_keys):
        by_key.setdefault(k, []).append(j)
    first: list[int | None] = [None] * len(sent_keys)
    ptr = 0
    dups = stray = 0
    for i, (k, upper) in enumerate(zip(recv_keys, recv_upper)):
        cands = by_key.get(k)
        if not cands:
            stray += 1
            continue
        pos = bisect.bisect_left(cands, ptr)
        j = None
        if upper is None:
            prev = cands[pos - 1] if pos > 0 else None
            if prev is not None and first[prev] is not None and ptr - prev <= back:
                dups += 1                          # a copy of what just arrived
                continue
            if pos < len(cands):
                j = cands[pos]
            elif prev is not None and ptr - prev <= back:
                j = prev
        else:
            if pos < len(cands) and sent_t[cands[pos]] <= upper:
                while pos + 1 < len(cands) and sent_t[cands[pos + 1]] <= upper:
                    pos += 1
                j = cands[pos]
            elif pos > 0 and ptr - cands[pos - 1] <= back and sent_t[cands[pos - 1]] <= upper:
                j = cands[pos - 1]
        if j is None:
            stray += 1
            continue
        if first[j] is not None:
            dups += 1
            continue
        first[j] = i
        ptr = max(ptr, j + 1)
    return first, dups, stray


def _read_packets(path: Path) -> tuple[list[_Pkt], int | None]:
    """Link packets of a log (SIM_TRUTH and other log-only component-25 records left out),
    and the last SIM_TRUTH time (the vehicle's last tick)."""
    reader = _open_tlog(path)
    poweroff = md.dialect().MAV_STATE_POWEROFF
    out: list[_Pkt] = []
    last_truth = None
    last_t = None
    from mavlink_dialect.tlog import TlogError
    try:
        for t_us, m in _Records(reader):
            last_t = t_us
            comp = m.get_srcComponent()
            if comp == _TRUTH_COMPID:
                if m.get_type() == "SIM_TRUTH":
                    last_truth = t_us
                continue
            names = m.get_fieldnames()
            tu = int(m.time_usec) if "time_usec" in names else None
            p = _Pkt(t_us, (m.get_srcSystem(), comp), (m.get_msgId(), m.get_seq(), bytes(m.get_payload())),
                     m.get_type(), tu)
            if p.msg == "HEARTBEAT":
                p.extra["poweroff"] = m.system_status == poweroff
            out.append(p)
    except TlogError as e:
        raise LogToolError(str(e)) from None
    if reader.stats.decoded == 0:
        raise LogToolError(f"{path}: {NO_RECORDS}")
    return out, (last_truth if last_truth is not None else last_t)


def _after_handshake(pkts: list[_Pkt], path: Path) -> tuple[list[_Pkt], list[_Pkt]]:
    """Split a log's packets at the vehicle's FL_HELLO: (the flight, the handshake).

    Any later FL_HELLO (a repeat crossing the answer) goes with the handshake."""
    idx = next((i for i, p in enumerate(pkts) if p.msg == "FL_HELLO" and p.stream[0] == _VEHICLE_SYSID), None)
    if idx is None:
        raise LogToolError(f"{path}: no FL_HELLO from the vehicle: not the log of a quadfl run")
    flight = [p for p in pkts[idx + 1:] if p.msg != "FL_HELLO"]
    return flight, pkts[:idx + 1] + [p for p in pkts[idx + 1:] if p.msg == "FL_HELLO"]


def _latencies(run_dir: Path) -> tuple[int, int, dict]:
    cfg = _read_yaml(run_dir / CONFIG_YAML)
    link = cfg.get("link")
    if not isinstance(link, dict):
        raise LogToolError(f"{run_dir / CONFIG_YAML}: no link section (needed for the link latencies)")
    lat = []
    for key in ("uplink_latency_ms", "downlink_latency_ms"):
        v = link.get(key)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0 <= v < 1e7:
            raise LogToolError(f"{run_dir / CONFIG_YAML}: link.{key} missing or not a number >= 0 ({v!r})")
        lat.append(int(round(v * 1000)))
    return lat[0], lat[1], link


def _variable_link(d: Any) -> list[str]:
    """What a direction's config adds to the fixed latency (empty: a fixed delay)."""
    if not isinstance(d, dict):
        return []
    out = []
    if d.get("jitter_ms"):
        out.append(f"jitter {d['jitter_ms']} ms")
    if d.get("rate_bytes_s"):
        out.append(f"bandwidth {d['rate_bytes_s']} B/s")
    if d.get("trace"):
        out.append(f"trace {d['trace']}")
    if d.get("preset"):
        out.append(f"preset {d['preset']}")
    if d.get("duplicate"):
        out.append(f"duplication {d['duplicate']} (a copy holds the packets behind it back)")
    return out


@dataclass
class _Extracted:
    uplink: TraceRows
    downlink: TraceRows
    up_latency_us: int
    down_latency_us: int
    clock: str | None
    round_trip_us: list[int]
    notes: list[str]


def _build(sent: list[_Pkt], recv: list[_Pkt], direction: str, t_send_of, t_arrive_of,
           latency_us: int, t_end: int) -> TraceRows:
    rows = TraceRows(direction)
    firsts: dict[int, int | None] = {}
    for stream in sorted({p.stream for p in sent}):
        s_idx = [j for j, p in enumerate(sent) if p.stream == stream]
        r_idx = [i for i, p in enumerate(recv) if p.stream == stream]
        first, dups, stray = match_stream([sent[j].key for j in s_idx], [sent[j].t_us for j in s_idx],
                                          [recv[i].key for i in r_idx], [recv[i].upper for i in r_idx])
        rows.duplicates += dups
        rows.stray += stray
        for j, f in zip(s_idx, first):
            firsts[j] = None if f is None else r_idx[f]
    streams = {q.stream for q in sent}
    rows.stray += sum(1 for p in recv if p.stream not in streams)
    prev_send = None
    for j, p in enumerate(sent):
        t_send = t_send_of(p)
        i = firsts.get(j)
        if i is None and t_send + latency_us > t_end:
            rows.in_flight += 1
            continue
        t_arr = None if i is None else t_arrive_of(recv[i], p)
        if prev_send is not None and t_send < prev_send:
            # the sender's log is in send order: an answer to an older pose (after a reordered
            # downlink) was sent no earlier than the answer logged before it
            t_send = prev_send
            rows.clamped += 1
        if t_arr is not None and t_arr < t_send:
            raise LogToolError(f"{direction}: {p.msg} sent at {t_send} us arrives at {t_arr} us, before it "
                               f"was sent: the latencies in config.yaml do not fit this run's logs")
        prev_send = t_send
        rows.append(TraceRow(len(rows), t_send, t_arr, p.msg))
    rows.received = sum(1 for r in rows if r.t_arrive_us is not None)
    rows.lost = len(rows) - rows.received
    return rows


def _measured_ground_clock(run_dir: Path) -> bool:
    """Whether the ground stamped its log with measured times on the vehicle
    clock (a realtime run with TIMESYNC: ``offboard_stats.json`` says so)."""
    try:
        stats = json.loads((run_dir / "offboard_stats.json").read_text())
    except (OSError, ValueError):
        return False
    return str(stats.get("log_clock", "")).startswith("vehicle")


def _extract(run_dir: Path) -> _Extracted:
    run_dir = Path(run_dir)
    _check_run_dir(run_dir, (VEHICLE_TLOG, OFFBOARD_TLOG, CONFIG_YAML))
    up_lat, down_lat, link = _latencies(run_dir)
    clock = _run_clock(run_dir)
    veh, t_end = _read_packets(run_dir / VEHICLE_TLOG)
    gnd, _ = _read_packets(run_dir / OFFBOARD_TLOG)
    veh, veh_hs = _after_handshake(veh, run_dir / VEHICLE_TLOG)
    gnd, gnd_hs = _after_handshake(gnd, run_dir / OFFBOARD_TLOG)
    assert t_end is not None

    def poweroff(p: _Pkt) -> bool:
        return p.extra.get("poweroff", False) and p.stream[0] == _VEHICLE_SYSID

    # downlink: vehicle -> ground
    down_sent = [p for p in veh if p.stream[0] == _VEHICLE_SYSID and not poweroff(p)]
    down_recv = [p for p in gnd if p.stream[0] == _VEHICLE_SYSID and not poweroff(p)]
    nxt = None
    for p in reversed(down_recv):          # bound: sent no later than the next pose the ground got
        if p.time_usec is not None:
            nxt = p.time_usec
        p.upper = p.time_usec if p.time_usec is not None else nxt
    measured = _measured_ground_clock(run_dir)
    if measured:      # a realtime run with TIMESYNC: the ground logged measured times on the vehicle clock
        down = _build(down_sent, down_recv, "downlink", lambda p: p.t_us, lambda r, s: r.t_us,
                      down_lat, t_end)
    else:
        down = _build(down_sent, down_recv, "downlink", lambda p: p.t_us,
                      lambda r, s: (r.time_usec if r.time_usec is not None else s.t_us) + down_lat,
                      down_lat, t_end)
    down.sender, down.receiver = f"vehicle.tlog ({_VEHICLE_SYSID}/1, as sent)", "offboard.tlog (as received)"

    # uplink: ground -> vehicle
    up_sent = [p for p in gnd if p.stream[0] in _GROUND_SYSIDS]
    up_recv = [p for p in veh if p.stream[0] in _GROUND_SYSIDS]
    for p in up_recv:
        p.upper = p.t_us + 3                # the delivery stamp (tlog stamps drop the low 2 bits)
    pose_t = lambda p: p.time_usec if p.time_usec is not None else p.t_us  # noqa: E731
    up = _build(up_sent, up_recv, "uplink", (lambda p: p.t_us) if measured else (lambda p: pose_t(p) + down_lat),
                lambda r, s: r.t_us, up_lat, t_end)
    up.sender, up.receiver = f"offboard.tlog (the ground's packets, as sent)", "vehicle.tlog (as delivered)"
    down.left_out = (sum(1 for p in veh_hs if p.stream[0] == _VEHICLE_SYSID)
                     + sum(1 for p in veh if poweroff(p)))
    up.left_out = sum(1 for p in gnd_hs if p.stream[0] in _GROUND_SYSIDS)

    # the round trip pose -> its answer delivered to the law, all on the vehicle clock
    rt = []
    delivered: dict[tuple[str, int], int] = {}
    for p in up_recv:                   # the first copy delivered (a duplicate comes later)
        if p.time_usec is not None:
            delivered.setdefault((p.msg, p.time_usec), p.t_us)
    for p in up_sent:
        if p.time_usec is not None and (p.msg, p.time_usec) in delivered:
            rt.append(delivered[(p.msg, p.time_usec)] - p.time_usec)
    notes = []
    var_down = _variable_link(link.get("downlink"))
    if var_down:
        notes.append(f"the downlink was not a fixed delay ({', '.join(var_down)}): downlink delays and "
                     f"uplink send times here assume the fixed {down_lat} us and are approximate")
    total = down_lat + up_lat
    off = [r for r in rt if r != total]
    if off:
        notes.append(f"{len(off)} of {len(rt)} answers' measured round trip differs from the configured "
                     f"{total} us (by {min(r - total for r in off)} to {max(r - total for r in off)} us): "
                     f"the reconstruction puts the difference on the uplink, though it may have been spent "
                     f"on the downlink")
    for rows in (up, down):
        if rows.clamped:
            notes.append(f"{rows.clamped} {rows.direction} send times reconstructed earlier than the packet "
                         f"logged before them were raised to that one's (the log is in send order)")
    gnd_end = max((p.t_us for p in gnd), default=0)
    if t_end - gnd_end > 1_000_000:
        notes.append(f"the ground's log ends at {gnd_end / 1e6:.3f} s, the vehicle's at {t_end / 1e6:.3f} s: "
                     f"what the vehicle sent after the ground stopped counts as lost")
    if clock is None:
        notes.append("the run's clock is not recorded (no summary.json): taken as lockstep")
    elif clock != "lockstep":
        notes.append(f"{clock} run: ground-side times are still reconstructed from the pose time and the "
                     f"configured latency, so uplink delays also hold the ground's compute time and the "
                     f"loopback")
    if not up or not down:
        empty = "uplink" if not up else "downlink"
        raise LogToolError(f"{run_dir}: no {empty} packets in the flight's logs")
    return _Extracted(up, down, up_lat, down_lat, clock, rt, notes)


def extract_trace(run_dir: str | os.PathLike) -> tuple[TraceRows, TraceRows]:
    """Per-packet link traces of a recorded run: ``(uplink_rows, downlink_rows)``.

    Each is a :class:`TraceRows` (a list of :class:`TraceRow`: ``seq`` from 0,
    ``t_send_us``, ``t_arrive_us`` or None when lost, message type) in send
    order, with the counts (``received``, ``lost``, ``duplicates``,
    ``in_flight``, ``stray``, ``left_out``) as attributes.  See the module
    docstring for how the times are derived.

    Raises
    ------
    LogToolError
        A missing folder or file, unreadable logs, a config without the link
        latencies, or logs that contradict the reconstruction.
    """
    x = _extract(Path(run_dir))
    return x.uplink, x.downlink


def _summary(rows: TraceRows) -> str:
    d = rows.delays_us()
    if d:
        delay = (f"delay min {min(d)} / median {int(statistics.median(d))} / max {max(d)} us")
    else:
        delay = "no packet received"
    return (f"{rows.direction}: {len(rows)} packets, {rows.received} received, {rows.lost} lost, "
            f"{rows.duplicates} duplicates; {delay}")


def _write_csv(path: Path, rows: Sequence[TraceRow]) -> None:
    from vehicle_sil.link import TRACE_HEADER

    lines = [",".join(TRACE_HEADER)]
    lines += [f"{r.seq},{r.t_send_us},{'' if r.t_arrive_us is None else r.t_arrive_us}" for r in rows]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def write_trace(run_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None
                ) -> tuple[TraceRows, TraceRows, Path]:
    """Extract the traces and write ``uplink.csv``, ``downlink.csv`` and ``README.txt``.

    Parameters
    ----------
    run_dir : the run folder (vehicle.tlog, offboard.tlog, config.yaml).
    out_dir : where to write (created if needed); default the run folder.

    Returns
    -------
    (uplink_rows, downlink_rows, out_dir)
    """
    run_dir = Path(run_dir)
    x = _extract(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir
    try:
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / UPLINK_CSV, x.uplink)
        _write_csv(out / DOWNLINK_CSV, x.downlink)
        (out / TRACE_README).write_text(_readme(run_dir, x), encoding="utf-8")
    except OSError as e:
        raise LogToolError(f"{out}: cannot write the traces: {e.strerror or e}") from None
    return x.uplink, x.downlink, out


def _readme(run_dir: Path, x: _Extracted) -> str:
    if _measured_ground_clock(run_dir):
        return (f"uplink.csv and downlink.csv: per-packet link traces (seq,t_send_us,t_arrive_us; "
                f"vehicle_sil.link.load_trace reads them) derived by `quadfl link-trace` from {run_dir.resolve()}"
                f"/vehicle.tlog and offboard.tlog, a realtime run with TIMESYNC: every time is measured and on "
                f"the vehicle clock (the ground stamped its log through the TIMESYNC offset, good to about "
                f"a millisecond on loopback); lost = sent but never in the other log.\n"
                + _summary(x.uplink) + "\n" + _summary(x.downlink) + "\n")
    lines = [
        f"uplink.csv and downlink.csv: per-packet link traces (seq,t_send_us,t_arrive_us; "
        f"vehicle_sil.link.load_trace reads them) derived by `quadfl link-trace` from {run_dir.resolve()}"
        f"/vehicle.tlog and offboard.tlog ({x.clock or 'lockstep (assumed)'} run), on the vehicle clock: "
        f"vehicle-side times as logged (downlink send, uplink delivery to the law); ground-side times "
        f"reconstructed as pose time + the configured downlink latency ({x.down_latency_us} us), since the "
        f"ground logs pose times, not arrival times; lost = sent but never in the other log.",
        "",
    ]
    for rows in (x.downlink, x.uplink):
        lines.append(_summary(rows))
        stray = f", {rows.stray} received packets that pair with nothing sent" if rows.stray else ""
        lines.append(f"  sender {rows.sender}, receiver {rows.receiver}; left out: {rows.left_out} "
                     f"handshake and end-of-run packets (not sent through the emulated link), "
                     f"{rows.in_flight} still in flight at the end of the run{stray}")
    if x.round_trip_us:
        rt = x.round_trip_us
        lines.append(f"round trip pose -> answer delivered to the law (measured, vehicle clock): "
                     f"min {min(rt)} / median {int(statistics.median(rt))} / max {max(rt)} us over "
                     f"{len(rt)} answers; configured downlink + uplink latency "
                     f"{x.down_latency_us + x.up_latency_us} us")
    for n in x.notes:
        lines.append(f"note: {n}")
    lines.append("measured ground-side times: fly in realtime with TIMESYNC (quadfl fly --clock realtime, "
                 "or offboard run --timesync), whose ground logs them on the vehicle clock")
    return "\n".join(lines) + "\n"


def main_link_trace(run_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                    prog: str | None = None) -> int:
    """``quadfl link-trace``: write the traces and print one line per direction (a problem
    prefixed ``PROG:`` when given)."""
    try:
        up, down, out = write_trace(run_dir, out_dir)
    except LogToolError as e:
        _err(prog, e)
        return e.exit_code
    print(f"{_summary(down)} -> {out / DOWNLINK_CSV}")
    print(f"{_summary(up)} -> {out / UPLINK_CSV}")
    print(f"how they were derived: {out / TRACE_README}")
    return 0


# ======================================================================== CLI

def _dump_args(d: argparse.ArgumentParser) -> None:
    d.add_argument("file", type=Path, metavar="FILE.tlog", help="a telemetry log (RUN_DIR/vehicle.tlog, "
                   "offboard.tlog, or any MAVLink tlog)")
    d.add_argument("--json", action="store_true", help="one JSON object a line")
    d.add_argument("--types", metavar="A,B", help="only these message types (comma-separated)")


def _run_dir_args(p: argparse.ArgumentParser, out_help: str, metavar: str) -> None:
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder of quadfl fly (vehicle.tlog, "
                   "offboard.tlog, config.yaml)")
    p.add_argument("--out", type=Path, metavar=metavar, help=out_help)


def add_commands(sub: Any) -> None:
    """Add ``log dump``, ``plot`` and ``link-trace`` to an argparse subparsers object (as quadfl has them)."""
    lg = sub.add_parser("log", help="look into a telemetry log (.tlog)")
    lsub = lg.add_subparsers(dest="log_cmd", required=True)
    _dump_args(lsub.add_parser("dump", help="print every message of a .tlog, one a line"))
    _run_dir_args(sub.add_parser("plot", help="redraw a run's flight.png from its logs"),
                  "figure to write (default RUN_DIR/flight.png)", "PNG")
    _run_dir_args(sub.add_parser("link-trace", help="per-packet link traces (uplink.csv, downlink.csv) "
                                                    "of a recorded run"),
                  "folder to write to (default RUN_DIR)", "DIR")


def run_command(args: argparse.Namespace, prog: str | None = None) -> int:
    """Dispatch a namespace parsed with :func:`add_commands` (or :func:`build_parser`);
    ``prog`` prefixes the problems it prints (``quadfl``)."""
    if args.cmd in ("log", "dump"):
        return main_dump(args.file, args.json, parse_types(args.types), prog=prog)
    if args.cmd == "plot":
        return main_plot(args.run_dir, args.out, prog=prog)
    if args.cmd == "link-trace":
        return main_link_trace(args.run_dir, args.out, prog=prog)
    return 2


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m tools.logtools",
                                 description="quadfl's log tools: log dump, plot, link-trace")
    sub = ap.add_subparsers(dest="cmd", required=True)
    add_commands(sub)                     # log dump, plot, link-trace (as in quadfl)
    _dump_args(sub.add_parser("dump", help="the same as log dump"))
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_command(args, prog="logtools")


if __name__ == "__main__":
    from tools.cli import run_main

    run_main("logtools", lambda: main(sys.argv[1:]), (LogToolError,))
