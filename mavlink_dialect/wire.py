"""Receiving MAVLink safely: one datagram in, the valid messages out, every
rejected packet counted by kind; and MAVLink 2 signing done right.

Both processes read every socket through :class:`Receiver`. Each datagram is
framed on its own (a UDP datagram carries whole packets; nothing of one
datagram is ever joined with the next, as a stream parser would), so a
truncated or oversized packet cannot corrupt what follows. Only MAVLink 2 is
accepted on the link.

Signing (MAVLink 2, 32-byte key): pymavlink's ``check_signature`` stores the
stream's timestamp *before* it verifies the signature (pymavlink issue 961,
PR 1087), so one forged packet with a far-future timestamp locks the real
sender out. :meth:`Receiver.decode_datagram` verifies the signature first and
only then advances the stream's timestamp, as the MAVLink guide requires.
"""
from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass, field, fields
from operator import le
from pathlib import Path

from mavlink_dialect import fastpath
from mavlink_dialect.crc import crc16

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
SIGNED = 0x01
SIG_LEN = 13
HDR_V2 = 10
MAX_DATAGRAM = 2048          # no single MAVLink 2 packet exceeds 280 bytes; allow a few per datagram
_TS = struct.Struct("<IH")


class SigningError(ValueError):
    """A signing key that cannot be used (one line)."""


@dataclass
class Rejects:
    """Datagrams and packets refused, by kind."""

    oversized: int = 0       # a datagram larger than any honest sender sends
    garbage: int = 0         # not starting with a MAVLink marker
    mavlink1: int = 0        # MAVLink 1 framing: not accepted on this link
    truncated: int = 0       # shorter than its header says
    crc: int = 0             # failed its CRC (corrupted, or a different dialect)
    unknown: int = 0         # a message id this dialect does not know
    foreign: int = 0         # from a system id or an address that is not the peer
    unsigned: int = 0        # signing required, packet unsigned
    bad_signature: int = 0   # signed with another key (or forged)
    replayed: int = 0        # correctly signed, timestamp not newer than the stream's
    nonfinite: int = 0       # our message carrying NaN or Inf
    absurd: int = 0          # our message with a value outside any sane range
    unserved: int = 0        # well-formed, but not something this process serves

    def total(self) -> int:
        return sum(getattr(self, f.name) for f in fields(self))

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def load_key(path: str | Path) -> bytes:
    """A 32-byte signing key from a file: 64 hex digits, or else a passphrase
    (its SHA-256, as MAVProxy's ``signing setup PASSPHRASE`` does)."""
    try:
        text = Path(path).read_bytes().strip()
    except OSError as e:
        raise SigningError(f"cannot read signing key file {path}: {e.strerror}") from None
    if not text:
        raise SigningError(f"signing key file {path} is empty")
    try:
        raw = bytes.fromhex(text.decode("ascii"))
        if len(raw) == 32:
            return raw
    except (ValueError, UnicodeDecodeError):
        pass
    return hashlib.sha256(text).digest()


def enable_signing(mav, key: bytes, timestamp: int, link_id: int = 0) -> None:
    """Sign everything ``mav`` packs from now on. ``timestamp``: 10 us units
    since 2015-01-01 (the wall clock at start-up is the usual choice)."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp


def signature_ok(frame: bytes, key: bytes) -> bool:
    """Whether a signed MAVLink 2 frame's 6-byte signature matches ``key``."""
    return hashlib.sha256(key + frame[:-6]).digest()[:6] == frame[-6:]


def strip_signature(frame: bytes, crc_extra: int) -> bytes:
    """The frame without its signature block (for logs, as the MAVLink guide
    asks): signed flag cleared, CRC recomputed."""
    if len(frame) < HDR_V2 + 2 + SIG_LEN or frame[0] != MAGIC_V2 or not frame[2] & SIGNED:
        return frame
    body = bytearray(frame[:-SIG_LEN - 2])
    body[2] &= ~SIGNED & 0xFF
    crc = crc16(bytes((crc_extra,)), crc16(body[1:]))
    return bytes(body) + struct.pack("<H", crc)


@dataclass
class Receiver:
    """Decodes datagrams from one peer.

    Parameters
    ----------
    mav : MAVLink
        A generated ``MAVLink`` object of our dialect (used for ``decode``
        only), without a signing key: with one, pymavlink's ``decode`` would
        run its own signature check, the one that moves the timestamp first.
        ``ValueError`` if it has one.
    peer_sysid : int or None
        The only system id accepted (None: any; a ground-station link, where
        the clients' ids vary and who may command is decided after decoding).
    key : bytes or None
        With a key and ``require_signed``, only correctly signed, fresh
        packets pass (``require_signed`` without a key: ``ValueError``).
    fast : bool
        Decode the hot messages (``mavlink_dialect.fastpath``: FL_SNAP_FF,
        FL_DISTURBANCE, FL_ATTITUDE_TARGET, FL_VEHICLE_STATE, ODOMETRY) with
        the fast decoder, into light messages, instead of pymavlink's
        ``decode``; every check and count is the same either way. False: all
        through pymavlink (the comparison the tests and the benchmark make).
    """

    mav: object
    peer_sysid: int | None
    key: bytes | None = None
    require_signed: bool = False
    rejects: Rejects = field(default_factory=Rejects)
    accepted: int = 0
    fast: bool = True
    _streams: dict = field(default_factory=dict)
    _decoders: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if getattr(getattr(self.mav, "signing", None), "secret_key", None) is not None:
            raise ValueError("Receiver: the codec must have no signing key (the Receiver verifies "
                             "signatures itself)")
        if self.require_signed and self.key is None:
            raise ValueError("Receiver: require_signed needs a key")
        if self.fast:
            self._decoders = fastpath.decoders()

    def decode_datagram(self, data: bytes) -> list:
        r = self.rejects
        if len(data) > MAX_DATAGRAM:
            r.oversized += 1
            return []
        if not data:
            r.truncated += 1          # an empty datagram is the shortest truncated packet
            return []
        out = []
        i = 0
        n = len(data)
        while i < n:
            b0 = data[i]
            if b0 == MAGIC_V1:
                r.mavlink1 += 1
                return out
            if b0 != MAGIC_V2:
                r.garbage += 1
                return out
            if n - i < HDR_V2 + 2:
                r.truncated += 1
                return out
            plen = data[i + 1]
            signed = data[i + 2] & SIGNED
            flen = HDR_V2 + plen + 2 + (SIG_LEN if signed else 0)
            if n - i < flen:
                r.truncated += 1
                return out
            frame = data[i:i + flen]
            i += flen
            msg = self._decode_frame(frame, signed)
            if msg is not None:
                out.append(msg)
        return out

    def _decode_frame(self, frame: bytes, signed: int):
        r = self.rejects
        fast = self._decoders.get(frame[7] | frame[8] << 8 | frame[9] << 16)
        if fast is not None:
            # a hot message: pymavlink's decode can only fail it on its CRC (the framing
            # above made its length consistent; any payload length decodes)
            msg = fast(frame)
            if msg is None:
                r.crc += 1
                return None
            if signed:
                self.mav.signing.sig_count += 1         # pymavlink's decode counts signed frames
        else:
            try:
                msg = self.mav.decode(bytearray(frame))
            except Exception as e:      # pymavlink raises MAVError (CRC, lengths) and struct errors
                if "CRC" in str(e):
                    r.crc += 1
                else:
                    r.truncated += 1
                return None
            if msg.get_type() == "UNKNOWN" or msg.get_type().startswith("UNKNOWN_"):
                r.unknown += 1
                return None
        if self.peer_sysid is not None and msg.get_srcSystem() != self.peer_sysid:
            r.foreign += 1
            return None
        if self.require_signed:
            if not signed:
                r.unsigned += 1
                return None
            if not signature_ok(frame, self.key):
                r.bad_signature += 1
                return None
            # verified: only now may the stream's timestamp move (see the module docstring)
            tlow, thigh = _TS.unpack(frame[-12:-6])
            ts = tlow + (thigh << 32)
            stream = (frame[-13], msg.get_srcSystem(), msg.get_srcComponent())
            if ts <= self._streams.get(stream, -1):
                r.replayed += 1
                return None
            self._streams[stream] = ts
        self.accepted += 1
        return msg


def finite(values) -> bool:
    for v in values:
        if not math.isfinite(v):
            return False
    return True


# What our messages may carry: the fields checked and the largest magnitude
# that is still physics (anything beyond is a bug or an attack, not a flight).
_LIMITS = {
    "FL_SNAP_FF": (("s_ff", 1e6), ("psi", 1e3), ("psi_dot", 1e3), ("psi_ddot", 1e5)),
    "FL_DISTURBANCE": (("f_e", 1e4), ("f_e_dot", 1e6), ("f_e_ddot", 1e8)),
    "FL_ATTITUDE_TARGET": (("q_d", 1.5), ("omega_d", 1e3), ("u_d", 1e4)),
    "FL_VEHICLE_STATE": (("u", 1e4), ("u_dot", 1e6), ("u_des", 1e4)),
    "ODOMETRY": (("x", 1e6), ("y", 1e6), ("z", 1e6), ("vx", 1e4), ("vy", 1e4), ("vz", 1e4),
                 ("q", 1.5), ("rollspeed", 1e3), ("pitchspeed", 1e3), ("yawspeed", 1e3)),
}


def _bounds(cls) -> tuple:
    """A light message's checked bounds, aligned with its payload values in
    wire order (``Decoded._v``): a field's bound where ``_LIMITS`` checks it,
    +inf where not; ending with the last checked value."""
    lim = dict(_LIMITS.get(cls.msgname, ()))
    out = []
    for name, n in cls.wire:
        out += [lim.get(name, math.inf)] * n
    while out and out[-1] == math.inf:
        out.pop()
    return tuple(out)


# light message class -> its bounds (the checked fields of our hot messages come first in wire
# order); FL_ATTITUDE_TARGET's quaternion norm and thrust sign are checked apart, below
_QUICK = {cls: _bounds(cls) for cls in fastpath.DECODED if cls.msgname != "FL_ATTITUDE_TARGET"}


def validate(msg) -> str | None:
    """``None`` if the message's values are usable, else the reject kind
    (``'nonfinite'`` or ``'absurd'``). Messages not listed pass.

    A light message (``fastpath.Decoded``) is first checked in one pass over
    its payload values: every value within its bound (NaN and Inf are not)
    means nothing below could refuse it; otherwise, as for pymavlink's
    messages, field by field, so the kind is the same."""
    quick = _QUICK.get(msg.__class__)
    if quick is not None and all(map(le, map(abs, msg._v), quick)):
        return None
    lim = _LIMITS.get(msg.get_type())
    if lim is None:
        return None
    for name, bound in lim:
        v = getattr(msg, name)
        vals = v if isinstance(v, list) else (v,)
        for x in vals:
            if not math.isfinite(x):
                return "nonfinite"
            if abs(x) > bound:
                return "absurd"
    if msg.get_type() == "FL_ATTITUDE_TARGET":
        n = math.sqrt(sum(c * c for c in msg.q_d))
        if not 0.9 < n < 1.1 or msg.u_d < 0.0:
            return "absurd"
    return None


def whole_frame(buf: bytes) -> bool:
    """Whether ``buf`` is exactly one MAVLink 2 frame by its own header: the
    magic byte, and the length its payload length and signature flag give
    (the CRC is not checked). Whole frames may share a datagram:
    :meth:`Receiver.decode_datagram` cuts them apart exactly as it reads them
    one per datagram. A frame the link emulation corrupted in its header may
    not be whole, and then goes alone (:func:`join_frames`)."""
    n = len(buf)
    return n >= HDR_V2 + 2 and buf[0] == MAGIC_V2 and n == HDR_V2 + 2 + buf[1] + (SIG_LEN if buf[2] & SIGNED else 0)


def join_frames(bufs: list) -> list:
    """The datagrams that carry frames due at the same instant: one, the
    frames joined in order, when every one is whole and together they fit in
    :data:`MAX_DATAGRAM` (one wake-up of the receiving process instead of one
    per frame; PX4's MAVLink streams also pack several messages into one UDP
    datagram); else the frames as they are, one per datagram."""
    if len(bufs) < 2:
        return bufs
    total = 0
    for b in bufs:
        if not whole_frame(b):
            return bufs
        total += len(b)
    if total > MAX_DATAGRAM:
        return bufs
    return [b"".join(bufs)]
