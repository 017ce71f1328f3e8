"""Wire I/O: the one small interface both processes (and the replay tools)
move MAVLink bytes through, and its implementations.

A :class:`Transport` sends bytes (to an address, where it has addresses) and
hands back what arrived as ``(bytes, address)`` units that
:meth:`mavlink_dialect.wire.Receiver.decode_datagram` frames:

- :class:`UdpTransport`: a UDP socket; each datagram is one unit, framed on
  its own (nothing of one datagram is ever joined with the next); peers are
  told apart by their UDP address.
- :class:`SerialTransport`: a byte stream through pyserial (a telemetry radio
  on ``/dev/ttyUSB0``, or a pseudo-terminal in the SIL). A
  :class:`StreamFramer` cuts the stream into MAVLink frames, re-synchronising
  after garbage (bit flips, dropped bytes), and counts what it drops by kind
  (:class:`StreamDrops`). Reads are non-blocking; writes are queued and paced
  to the line's byte rate (baud / bits per byte: 10 for 8N1), as a UART
  would; a pseudo-terminal ignores baud, so without this a SIL link would be
  infinitely fast. The pacing (:class:`TokenBucket`) takes ``now`` as an
  argument; only this I/O edge reads the wall clock.
- :class:`NullTransport`: receives nothing, sends nowhere (replays).

Endpoints are written one way everywhere (:func:`parse_endpoint`):
``udpin:HOST:PORT`` (bind and listen), ``udpout:HOST:PORT`` (send to),
``serial:PATH:BAUD``. A bad one is an :class:`EndpointError` of one line.

This module imports the standard library, (for serial, when opened)
pyserial, and of ours only the checksum (:mod:`mavlink_dialect.crc`).
"""
from __future__ import annotations

import errno
import os
import select
import socket
import time
from dataclasses import dataclass, fields

from mavlink_dialect.crc import crc16

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HDR_V2 = 10                  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
HDR_V1 = 6                   # magic, len, seq, sysid, compid, msgid
SIG_LEN = 13
INCOMPAT_SIGNED = 0x01
UDP_RCVBUF_BYTES = 4 << 20
BAUDS = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000,
         921600, 1000000, 1152000, 1500000, 2000000, 3000000)
_EMPTY: tuple = ()


class EndpointError(ValueError):
    """An endpoint that cannot be used, worded as one line."""


class TransportError(OSError):
    """A transport that cannot be opened, worded as one line."""


# ------------------------------------------------------------ endpoints --
@dataclass(frozen=True)
class Endpoint:
    """``kind`` udpin | udpout | serial; ``host``/``port`` for UDP, ``path``/``baud`` for serial."""

    kind: str
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.path}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_endpoint(spec: str, option: str = "endpoint", allow_port_zero: bool = False) -> Endpoint:
    """``udpin:HOST:PORT`` | ``udpout:HOST:PORT`` | ``serial:PATH:BAUD`` -> :class:`Endpoint`.

    ``option`` names the command-line option in the error line. Port 0 (a
    free one) only with ``allow_port_zero`` (a listener). The baud must be a
    standard UART rate (:data:`BAUDS`)."""
    form = "udpin:HOST:PORT, udpout:HOST:PORT or serial:PATH:BAUD"
    kind, sep, rest = spec.partition(":")
    if not sep or kind not in ("udpin", "udpout", "serial"):
        raise EndpointError(f"{option} expects {form}, got '{spec}'")
    where, sep, num = rest.rpartition(":")
    if not sep or not where:
        what = "PATH:BAUD" if kind == "serial" else "HOST:PORT"
        raise EndpointError(f"{option} expects {kind}:{what}, got '{spec}'")
    try:
        n = int(num)
    except ValueError:
        what = "baud" if kind == "serial" else "port"
        raise EndpointError(f"{option}: {what} '{num}' is not a number (in '{spec}')") from None
    if kind == "serial":
        if n not in BAUDS:
            raise EndpointError(f"{option}: baud {n} is not a standard rate "
                                f"({', '.join(str(b) for b in BAUDS if 9600 <= b <= 921600)}, ...)")
        return Endpoint("serial", path=where, baud=n)
    lo = 0 if allow_port_zero else 1
    if not lo <= n < 65536:
        raise EndpointError(f"{option}: port {n} is out of range {lo}-65535 (in '{spec}')")
    return Endpoint(kind, host=where, port=n)


# ---------------------------------------------------------------- pacing --
class TokenBucket:
    """A UART's byte rate as a token bucket: ``rate`` bytes per second, at most
    ``burst`` bytes at once (the transmit FIFO). Pure: ``now`` (s, any
    monotonic clock) is an argument."""

    __slots__ = ("rate", "burst", "tokens", "t")

    def __init__(self, rate_bytes_s: float, burst_bytes: float, now: float):
        if not rate_bytes_s > 0 or not burst_bytes >= 1:
            raise ValueError("TokenBucket: rate must be > 0 and burst >= 1 byte")
        self.rate = float(rate_bytes_s)
        self.burst = float(burst_bytes)
        self.tokens = self.burst
        self.t = now

    def available(self, now: float) -> int:
        """Whole bytes that may be written at ``now``."""
        if now > self.t:
            self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
            self.t = now
        return int(self.tokens)

    def consume(self, n: int) -> None:
        self.tokens -= n

    def wait_s(self, n: int, now: float) -> float:
        """Seconds from ``now`` until ``n`` bytes (at most ``burst``) may be written."""
        have = self.available(now)
        need = min(float(n), self.burst) - have
        return 0.0 if need <= 0 else need / self.rate


# --------------------------------------------------------------- framing --
@dataclass
class StreamDrops:
    """What the stream framer threw away, by kind."""

    garbage_bytes: int = 0   # bytes outside any frame (noise, the rest of a damaged frame)
    crc: int = 0             # a frame-shaped run of bytes that failed its CRC (bit flips)
    truncated: int = 0       # a frame cut short (bytes dropped): its CRC failed and a valid frame began inside it
    bad_length: int = 0      # a payload length longer than the message id has
    bad_header: int = 0      # MAVLink 2 incompatibility flags this framer does not know
    unknown_id: int = 0      # a message id the dialect does not know (its CRC cannot be checked)

    def frames(self) -> int:
        """Damaged or unusable frames (garbage bytes not included)."""
        return self.crc + self.truncated + self.bad_length + self.bad_header + self.unknown_id

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class StreamFramer:
    """Cuts a MAVLink byte stream into frames (MAVLink 1 and 2, signed or not).

    ``messages``: message id -> (crc_extra, max payload length), from the
    dialect (:func:`message_table`). A frame is passed on only if its CRC
    holds; after anything else the framer moves one byte on and looks for the
    next start marker, so a damaged frame costs that frame only. Signatures
    are not checked here (the Receiver does). What is dropped is counted in
    :attr:`drops`."""

    def __init__(self, messages: dict, max_buffer: int = 1 << 16):
        self.messages = messages
        self.buf = bytearray()
        self.drops = StreamDrops()
        self.frames_ok = 0
        self.max_buffer = max_buffer
        self._suspect_end = -1       # a CRC failure spanning up to here: a frame found inside it was cut short

    def feed(self, data: bytes) -> list:
        """Add bytes; return the complete frames (bytes) now available."""
        buf = self.buf
        buf += data
        out = []
        d = self.drops
        msgs = self.messages
        i = 0
        n = len(buf)
        while i < n:
            b0 = buf[i]
            if b0 == MAGIC_V2:
                if n - i < HDR_V2:
                    break
                plen = buf[i + 1]
                incompat = buf[i + 2]
                if incompat & ~INCOMPAT_SIGNED:
                    d.bad_header += 1
                    i += 1
                    continue
                msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                flen = HDR_V2 + plen + 2 + (SIG_LEN if incompat & INCOMPAT_SIGNED else 0)
                crc_at = i + HDR_V2 + plen
            elif b0 == MAGIC_V1:
                if n - i < HDR_V1:
                    break
                plen = buf[i + 1]
                msgid = buf[i + 5]
                flen = HDR_V1 + plen + 2
                crc_at = i + HDR_V1 + plen
            else:
                # skip to the next marker in one step (bytes.find is C-fast)
                j2 = buf.find(b"\xfd", i + 1)
                j1 = buf.find(b"\xfe", i + 1)
                j = min(j2 if j2 >= 0 else n, j1 if j1 >= 0 else n)
                d.garbage_bytes += j - i
                i = j
                continue
            info = msgs.get(msgid)
            if info is None:
                d.unknown_id += 1
                i += 1
                continue
            if plen > info[1]:
                d.bad_length += 1
                i += 1
                continue
            if n - i < flen:
                break                                    # wait for the rest
            crc = buf[crc_at] | (buf[crc_at + 1] << 8)
            if crc16(bytes((info[0],)), crc16(buf[i + 1:crc_at])) != crc:
                d.crc += 1
                self._suspect_end = max(self._suspect_end, i + flen)
                i += 1
                continue
            if i < self._suspect_end:                    # a good frame inside a failed one:
                d.crc -= 1                               # that one lost bytes
                d.truncated += 1
                self._suspect_end = -1
            out.append(bytes(buf[i:i + flen]))
            self.frames_ok += 1
            i += flen
        if i:
            del buf[:i]
            self._suspect_end = max(-1, self._suspect_end - i)
        if len(buf) > self.max_buffer:                   # cannot happen with honest headers (<= 280 B)
            d.garbage_bytes += len(buf)
            buf.clear()
        return out


def message_table(mod) -> dict:
    """message id -> (crc_extra, full payload length) of a generated dialect module."""
    out = {}
    for msgid, cls in mod.mavlink_map.items():
        out[msgid] = (cls.crc_extra, cls.unpacker.size)
    return out


# ------------------------------------------------------------ transports --
class Transport:
    """The seam. ``kind``: 'udp' | 'serial' | 'null'. ``has_addresses``: units
    come with their sender's address (UDP), or not (a serial line's one peer:
    address None). ``baud``: the line's, None without one (UDP)."""

    kind = "null"
    has_addresses = False
    baud = None

    def fileno(self) -> int:
        return -1

    def describe(self) -> str:
        return "nothing"

    def send(self, buf: bytes, addr=None) -> None:
        """Send (UDP) or queue (serial) ``buf``; never blocks."""

    def receive(self):
        """What arrived since the last call: ``(bytes, address)`` units
        (datagrams, or frames cut from a stream); never blocks."""
        return _EMPTY

    def wait(self, timeout_s: float, also: tuple = ()) -> bool:
        """Wait up to ``timeout_s`` for input (meanwhile writing queued bytes);
        whether something may have arrived. ``also``: other readable objects
        (file descriptors, sockets) to wake for, such as a motion-capture
        bridge's socket beside the radio (sensors.pose_path: mocap)."""
        if also:
            r, _, _ = select.select(list(also), [], [], max(0.0, timeout_s))
            return bool(r)
        return False

    def drain_output(self, timeout_s: float) -> None:
        """Write what is queued, waiting up to ``timeout_s`` (at the end of a run)."""

    def stats(self) -> dict:
        return {"kind": self.kind}

    def close(self) -> None:
        pass


@dataclass
class Peer:
    """The other end: its transport, its address where the transport has one
    (UDP: ``(host, port)``; a serial line: None), and the system and
    component ids it said hello from."""

    transport: Transport
    address: object
    sysid: int
    compid: int

    def describe(self) -> str:
        where = (f"udp {self.address[0]}:{self.address[1]}" if self.address is not None
                 else self.transport.describe())
        return f"{where}, system {self.sysid} component {self.compid}"


class NullTransport(Transport):
    """Receives nothing and sends nowhere: the replays' link."""

    def describe(self) -> str:
        return "replay (no link)"


class UdpTransport(Transport):
    """A non-blocking UDP socket; each datagram framed on its own."""

    kind = "udp"
    has_addresses = True

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self._recvfrom = sock.recvfrom

    @classmethod
    def bind(cls, host: str, port: int, rcvbuf: int = UDP_RCVBUF_BYTES) -> UdpTransport:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        try:
            s.bind((host, port))
        except OSError as e:
            s.close()
            if e.errno == errno.EADDRINUSE:
                raise TransportError(errno.EADDRINUSE, f"UDP port {host}:{port} is in use (pick another port, "
                                     f"or 0 for a free one)") from None
            raise TransportError(e.errno, f"cannot bind UDP {host}:{port}: {e.strerror}") from None
        s.setblocking(False)
        return cls(s)

    def fileno(self) -> int:
        return self.sock.fileno()

    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def describe(self) -> str:
        h, p = self.sock.getsockname()
        return f"udp {h}:{p}"

    def send(self, buf: bytes, addr=None) -> None:
        self.sock.sendto(buf, addr)

    def receive(self):
        out = None
        recv = self._recvfrom
        while True:
            try:
                unit = recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue             # ICMP port unreachable from an earlier send: no peer yet
            except OSError:
                break
            if out is None:
                out = [unit]
            else:
                out.append(unit)
        return _EMPTY if out is None else out

    def wait(self, timeout_s: float, also: tuple = ()) -> bool:
        r, _, _ = select.select([self.sock, *also] if also else [self.sock], [], [], max(0.0, timeout_s))
        return bool(r)

    def close(self) -> None:
        self.sock.close()


class SerialTransport(Transport):
    """A serial line (pyserial), framed by :class:`StreamFramer`, writes
    queued and paced to ``baud / bits_per_byte`` bytes per second.

    ``queue_limit_bytes``: a frame that would make the write queue longer is
    dropped whole and counted (``tx_dropped``): a radio link that cannot carry
    the load loses packets rather than delaying all of them without bound."""

    kind = "serial"
    has_addresses = False

    def __init__(self, path: str, baud: int, messages: dict, bits_per_byte: int = 10,
                 queue_limit_bytes: int = 8192, clock=time.monotonic):
        try:
            import serial                                   # pyserial
        except ImportError:                                 # pragma: no cover - a dependency
            raise TransportError(errno.ENOENT, "the serial transport needs pyserial (pip install pyserial)") from None
        try:
            self.port = serial.Serial(path, baud, timeout=0, write_timeout=0, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as e:
            why = getattr(e, "strerror", None) or str(e)
            raise TransportError(getattr(e, "errno", None) or errno.EIO,
                                 f"cannot open serial {path} at {baud} baud: {why}") from None
        self.fd = self.port.fileno()
        os.set_blocking(self.fd, False)
        self.path = path
        self.baud = baud
        self.bits_per_byte = bits_per_byte
        self.rate_bytes_s = baud / bits_per_byte
        self.clock = clock
        # a UART's transmit FIFO: bytes go out at most this many at once (2 ms of line, >= 64 B)
        self.bucket = TokenBucket(self.rate_bytes_s, max(64.0, 0.002 * self.rate_bytes_s), clock())
        self.txq = bytearray()
        self.queue_limit = queue_limit_bytes
        self.framer = StreamFramer(messages)
        self.bytes_in = 0
        self.bytes_out = 0
        self.tx_dropped = 0
        self.tx_dropped_bytes = 0
        self.read_errors = 0
        self._rfds = [self.fd]

    def fileno(self) -> int:
        return self.fd

    def describe(self) -> str:
        return f"serial {self.path} at {self.baud} baud"

    def send(self, buf: bytes, addr=None) -> None:
        if len(self.txq) + len(buf) > self.queue_limit:
            self.tx_dropped += 1
            self.tx_dropped_bytes += len(buf)
        else:
            self.txq += buf
        self.pump()

    def pump(self) -> float | None:
        """Write what the line rate allows now; seconds until more may go
        (None: the queue is empty)."""
        q = self.txq
        if not q:
            return None
        now = self.clock()
        n = self.bucket.available(now)
        if n > 0:
            try:
                w = os.write(self.fd, q[:n])
            except (BlockingIOError, InterruptedError):
                w = 0
            except OSError:                     # the other end is gone (a pty without its peer): drop
                w = len(q)
            if w:
                self.bucket.consume(w)
                self.bytes_out += w
                del q[:w]
        if not q:
            return None
        return max(self.bucket.wait_s(len(q), now), 0.0002)

    def receive(self):
        if self.txq:
            self.pump()
        try:
            data = os.read(self.fd, 65536)
        except (BlockingIOError, InterruptedError):
            return _EMPTY
        except OSError:                         # EIO: a pty whose other side is closed
            self.read_errors += 1
            return _EMPTY
        if not data:
            return _EMPTY
        self.bytes_in += len(data)
        frames = self.framer.feed(data)
        if not frames:
            return _EMPTY
        return [(f, None) for f in frames]

    def wait(self, timeout_s: float, also: tuple = ()) -> bool:
        deadline = self.clock() + max(0.0, timeout_s)
        rfds = [*self._rfds, *also] if also else self._rfds
        while True:
            nxt = self.pump()
            left = deadline - self.clock()
            t = left if nxt is None else min(left, nxt)
            r, _, _ = select.select(rfds, [], [], max(0.0, t))
            if r:
                return True
            if self.clock() >= deadline:
                return False

    def drain_output(self, timeout_s: float) -> None:
        """Write what is queued, waiting up to ``timeout_s`` (at the end of a run)."""
        deadline = self.clock() + timeout_s
        while self.txq and self.clock() < deadline:
            nxt = self.pump()
            if nxt is not None:
                time.sleep(min(nxt, max(0.0, deadline - self.clock())))

    def stats(self) -> dict:
        return {"kind": "serial", "path": self.path, "baud": self.baud,
                "line_bytes_s": self.rate_bytes_s, "bytes_in": self.bytes_in, "bytes_out": self.bytes_out,
                "frames_in": self.framer.frames_ok, "dropped_in": self.framer.drops.as_dict(),
                "damaged_frames_in": self.framer.drops.frames(),
                "tx_dropped": self.tx_dropped, "tx_dropped_bytes": self.tx_dropped_bytes,
                "tx_queued_at_end": len(self.txq), "read_errors": self.read_errors}

    def close(self) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001 - closing at the end: nothing left to report
            pass


def open_transport(ep: Endpoint, messages: dict | None = None, bits_per_byte: int = 10,
                   queue_limit_bytes: int = 8192) -> Transport:
    """The transport for an endpoint: ``udpin`` binds HOST:PORT; ``udpout``
    binds a free port on the interface that reaches HOST; ``serial`` opens
    PATH at BAUD (``messages``: :func:`message_table`)."""
    if ep.kind == "serial":
        return SerialTransport(ep.path, ep.baud, messages or {}, bits_per_byte, queue_limit_bytes)
    if ep.kind == "udpin":
        return UdpTransport.bind(ep.host, ep.port)
    local = "127.0.0.1" if ep.host.startswith("127.") or ep.host == "localhost" else "0.0.0.0"
    return UdpTransport.bind(local, 0)
