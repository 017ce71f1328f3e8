"""The hot messages' fast path: packing and decoding them byte for byte as
pymavlink does, at a fraction of its cost.

Hot are the messages of every law tick and every pose: ``SIM_TRUTH`` (the
vehicle's log, every 2 ms tick), ``FL_VEHICLE_STATE`` and ``ODOMETRY``
(vehicle -> ground, every pose), ``FL_SNAP_FF`` or ``FL_ATTITUDE_TARGET`` and
``FL_DISTURBANCE`` (ground -> vehicle, every pose) and the ground's logged
reference ``POSITION_TARGET_LOCAL_NED``. pymavlink builds a message object,
a header object, several bytearrays and a CRC object per packet (7-9 us a
pack, 11-26 us a parse); here each message is one precompiled
:class:`struct.Struct` and a CRC call.

Packing (:class:`Packer`, bound to one ``MAVLink`` codec): exactly the bytes of
``mavlink_dialect.pack(MAVLink_<name>_message(*args), mav)``: the MAVLink 2
header with the codec's ids and sequence number (advanced as ``pack`` does),
the payload in wire order (mavgen sorts fields by size), trailing zero bytes
of the payload cut (at least one byte kept), CRC-16/MCRF4XX over header and
payload with the message's ``crc_extra``; with the codec's signing on, the
incompatibility flag set and the signature block appended as pymavlink's
``sign_packet`` does (link id, 48-bit timestamp, the first 6 bytes of
sha256(key + packet)), advancing ``mav.signing.timestamp`` by one. A pack that
raises (a value struct cannot pack) changes neither the sequence number nor
the timestamp, as with pymavlink.

Decoding (:func:`decoders`, used by :class:`mavlink_dialect.wire.Receiver`
after its framing): message id -> a function of one frame that returns a
light :class:`Decoded` message (the fields as pymavlink names them, arrays as
lists, the frame as ``get_msgbuf()``) or ``None`` when the CRC fails. As
pymavlink's ``decode``: a short payload is zero-filled, a payload longer than
the message's is cut to its length, floats are the float32 values widened.
The Receiver keeps every check and count it makes for pymavlink's messages
(CRC, system id, signature, replay; the nodes' :func:`~mavlink_dialect.wire.validate`).
:func:`log_decoders` adds the two hot messages only logged (``SIM_TRUTH``,
``POSITION_TARGET_LOCAL_NED``) for the log reader (``TlogReader(light=True)``:
the reports read a flight's 24 000 records in a tenth of pymavlink's time).

Fallback: each message's layout here (id, ``crc_extra``, struct format, wire
and argument order) is checked against the generated dialect on first use. A
message whose layout differs (the XML changed, another pymavlink) is packed
and decoded by pymavlink, never by a guess; :func:`fallbacks` names them.
``tests/test_fastpath.py`` holds every byte of this module to pymavlink's.

CRC: :func:`mavlink_dialect.crc.crc16` (fastcrc's C ``mcrf4xx``, as pymavlink
uses; the fastest here by two orders of magnitude over a Python loop).
"""
from __future__ import annotations

import hashlib
import struct
from typing import NamedTuple

from mavlink_dialect.crc import crc16

__all__ = ["DECODED", "HOT", "LOGGED", "Decoded", "Packer", "decoders", "fallbacks", "log_decoders"]

MAGIC = b"\xfd"
SIGNED = 0x01
_U16 = struct.Struct("<H")
_CRC_SIG = struct.Struct("<HBQ")        # CRC, then pymavlink's signature head: link id, timestamp (7 of 9 bytes kept)


# --------------------------------------------------------------- layouts --
class _Layout(NamedTuple):
    """What the hand-written code below assumes of one message."""

    name: str
    msgid: int
    crc_extra: int
    fmt: str                  # pymavlink's payload struct format (wire order)
    wire: tuple               # field names in wire order
    args: tuple               # field names in the constructor's order


HOT = {
    "SIM_TRUTH": _Layout("SIM_TRUTH", 45004, 206, "<Q3f3f4f3ff",
                         ("time_usec", "p", "v", "q", "omega", "u"),
                         ("time_usec", "p", "v", "q", "omega", "u")),
    "FL_VEHICLE_STATE": _Layout("FL_VEHICLE_STATE", 45003, 28, "<QfffB",
                                ("time_usec", "u", "u_dot", "u_des", "mode"),
                                ("time_usec", "u", "u_dot", "u_des", "mode")),
    "ODOMETRY": _Layout("ODOMETRY", 331, 91, "<Qfff4fffffff21f21fBBBBb",
                        ("time_usec", "x", "y", "z", "q", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed",
                         "pose_covariance", "velocity_covariance", "frame_id", "child_frame_id", "reset_counter",
                         "estimator_type", "quality"),
                        ("time_usec", "frame_id", "child_frame_id", "x", "y", "z", "q", "vx", "vy", "vz",
                         "rollspeed", "pitchspeed", "yawspeed", "pose_covariance", "velocity_covariance",
                         "reset_counter", "estimator_type", "quality")),
    "FL_DISTURBANCE": _Layout("FL_DISTURBANCE", 45002, 207, "<Q3f3f3f",
                              ("time_usec", "f_e", "f_e_dot", "f_e_ddot"),
                              ("time_usec", "f_e", "f_e_dot", "f_e_ddot")),
    "FL_SNAP_FF": _Layout("FL_SNAP_FF", 45001, 253, "<Q3ffff",
                          ("time_usec", "s_ff", "psi", "psi_dot", "psi_ddot"),
                          ("time_usec", "s_ff", "psi", "psi_dot", "psi_ddot")),
    "FL_ATTITUDE_TARGET": _Layout("FL_ATTITUDE_TARGET", 45005, 206, "<Q4f3ff",
                                  ("time_usec", "q_d", "omega_d", "u_d"),
                                  ("time_usec", "q_d", "omega_d", "u_d")),
    "POSITION_TARGET_LOCAL_NED": _Layout(
        "POSITION_TARGET_LOCAL_NED", 85, 140, "<IfffffffffffHB",
        ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate", "type_mask",
         "coordinate_frame"),
        ("time_boot_ms", "coordinate_frame", "type_mask", "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz",
         "yaw", "yaw_rate")),
}
"""The fast-pathed messages and the layout this module's code is written for."""

_checked: dict | None = None            # name -> the dialect's message class, for the layouts that match


def _matches(lay: _Layout, cls) -> bool:
    return (cls is not None and cls.msgname == lay.name and cls.crc_extra == lay.crc_extra
            and cls.unpacker.format == lay.fmt and tuple(cls.ordered_fieldnames) == lay.wire
            and tuple(cls.fieldnames) == lay.args)


def _classes() -> dict:
    """name -> the generated class, for each hot message whose layout matches the dialect."""
    global _checked
    if _checked is None:
        from mavlink_dialect import dialect

        mmap = dialect().mavlink_map
        _checked = {n: mmap.get(lay.msgid) for n, lay in HOT.items() if _matches(lay, mmap.get(lay.msgid))}
    return _checked


def fallbacks() -> list[str]:
    """The hot messages whose layout differs from the dialect's: pymavlink packs and decodes them."""
    ok = _classes()
    return [n for n in HOT if n not in ok]


# --------------------------------------------------------------- packing --
def _header_fmt(lay: _Layout) -> struct.Struct:
    """Header after the magic byte (length, flags, seq, ids, message id) + payload."""
    return struct.Struct("<BBBBBBHB" + lay.fmt[1:])


_S_TRUTH = _header_fmt(HOT["SIM_TRUTH"])
_S_STATE = _header_fmt(HOT["FL_VEHICLE_STATE"])
_S_ODOM = _header_fmt(HOT["ODOMETRY"])
_S_DIST = _header_fmt(HOT["FL_DISTURBANCE"])
_S_SNAP = _header_fmt(HOT["FL_SNAP_FF"])
_S_ATT = _header_fmt(HOT["FL_ATTITUDE_TARGET"])
_S_PTL = _header_fmt(HOT["POSITION_TARGET_LOCAL_NED"])


def _extra(name: str) -> bytes:
    return bytes((HOT[name].crc_extra,))


_X_TRUTH, _X_STATE, _X_ODOM, _X_DIST, _X_SNAP, _X_ATT, _X_PTL = (
    _extra(n) for n in ("SIM_TRUTH", "FL_VEHICLE_STATE", "ODOMETRY", "FL_DISTURBANCE", "FL_SNAP_FF",
                        "FL_ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED"))


def _plen(s: struct.Struct) -> int:
    return s.size - 9


_LEN = tuple(bytes((n,)) for n in range(256))


def _truncated(body: bytes) -> bytes:
    """``body`` (header without magic + payload) with the payload's trailing
    zero bytes cut, at least one kept, and the length byte set to match."""
    cut = body.rstrip(b"\0")
    plen = len(cut) - 9
    if plen < 1:                    # all zero (the strip may have eaten header bytes too)
        return _LEN[1] + body[1:10]
    return _LEN[plen] + cut[1:]


class Packer:
    """Packs the hot messages with one codec's ids, sequence number and
    signing, byte for byte as ``mavlink_dialect.pack`` would.

    Each method takes the fields in the order of the message's pymavlink
    constructor (``Packer(mav).fl_snap_ff(*args)`` is
    ``pack(MAVLink_fl_snap_ff_message(*args), mav)``), arrays as any indexable
    sequence, and returns the packet. The codec is read on every call, so packs
    through ``mavlink_dialect.pack`` on the same codec interleave freely.
    """

    def __init__(self, mav):
        self.mav = mav
        ok = _classes()
        for name in HOT:
            if name not in ok:             # the dialect's layout differs: pymavlink packs it
                setattr(self, name.lower(), self._pymavlink_packer(name))
        if "SIM_TRUTH" not in ok:
            self.sim_truth_state = lambda t, x, u: self.sim_truth(t, x[0:3], x[3:6], x[6:10], x[10:13], u)

    def _pymavlink_packer(self, name: str):
        """``pack(MAVLink_<name>_message(*args), mav)``, the class looked up when called
        (a message gone from the dialect fails where it is used, not here)."""
        from mavlink_dialect import dialect, pack

        mod, attr, mav = dialect(), f"MAVLink_{name.lower()}_message", self.mav
        return lambda *args: pack(getattr(mod, attr)(*args), mav)

    def _seal(self, body: bytes, extra: bytes, seq: int, sign) -> bytes:
        """Truncate, CRC, sign if ``sign``; advance the codec's sequence number."""
        if body[-1] == 0:
            body = _truncated(body)
        crc = crc16(extra, crc16(body))
        mav = self.mav
        if sign:
            sg = mav.signing
            key = sg.secret_key
            assert key is not None                  # pymavlink's sign_packet asserts the same
            ts = sg.timestamp
            frame = MAGIC + body + _CRC_SIG.pack(crc, sg.link_id, ts)[:9]
            frame += hashlib.sha256(key + frame).digest()[:6]
            sg.timestamp = ts + 1
        else:
            frame = MAGIC + body + _U16.pack(crc)
        mav.seq = (seq + 1) & 0xFF
        return frame

    def sim_truth(self, time_usec, p, v, q, omega, u) -> bytes:
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_TRUTH.pack(64, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 45004 & 0xFFFF,
                             45004 >> 16, time_usec, p[0], p[1], p[2], v[0], v[1], v[2], q[0], q[1], q[2], q[3],
                             omega[0], omega[1], omega[2], u)
        return self._seal(body, _X_TRUTH, seq, sign)

    def sim_truth_state(self, time_usec, x, u) -> bytes:
        """:meth:`sim_truth` of a plant state ``x`` laid out as SIM_TRUTH's
        arrays (``p, v, q, omega`` in ``x[0:13]``, the plants' state tuple):
        the same packet, without the four slices and thirteen subscripts."""
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_TRUTH.pack(64, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 45004 & 0xFFFF,
                             45004 >> 16, time_usec, *x[:13], u)
        return self._seal(body, _X_TRUTH, seq, sign)

    def fl_vehicle_state(self, time_usec, u, u_dot, u_des, mode) -> bytes:
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_STATE.pack(21, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 45003, 0,
                             time_usec, u, u_dot, u_des, mode)
        return self._seal(body, _X_STATE, seq, sign)

    def odometry(self, time_usec, frame_id, child_frame_id, x, y, z, q, vx, vy, vz, rollspeed, pitchspeed, yawspeed,
                 pose_covariance, velocity_covariance, reset_counter=0, estimator_type=0, quality=0) -> bytes:
        if len(pose_covariance) != 21 or len(velocity_covariance) != 21:
            # pymavlink reads elements 0-20 whatever the length: let it, with its own errors
            return self._pymavlink_packer("ODOMETRY")(
                time_usec, frame_id, child_frame_id, x, y, z, q, vx, vy, vz, rollspeed, pitchspeed, yawspeed,
                pose_covariance, velocity_covariance, reset_counter, estimator_type, quality)
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_ODOM.pack(233, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 331, 0,
                            time_usec, x, y, z, q[0], q[1], q[2], q[3], vx, vy, vz, rollspeed, pitchspeed, yawspeed,
                            *pose_covariance, *velocity_covariance, frame_id, child_frame_id, reset_counter,
                            estimator_type, quality)
        return self._seal(body, _X_ODOM, seq, sign)

    def fl_disturbance(self, time_usec, f_e, f_e_dot, f_e_ddot) -> bytes:
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_DIST.pack(44, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 45002, 0,
                            time_usec, f_e[0], f_e[1], f_e[2], f_e_dot[0], f_e_dot[1], f_e_dot[2],
                            f_e_ddot[0], f_e_ddot[1], f_e_ddot[2])
        return self._seal(body, _X_DIST, seq, sign)

    def fl_snap_ff(self, time_usec, s_ff, psi, psi_dot, psi_ddot) -> bytes:
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_SNAP.pack(32, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 45001, 0,
                            time_usec, s_ff[0], s_ff[1], s_ff[2], psi, psi_dot, psi_ddot)
        return self._seal(body, _X_SNAP, seq, sign)

    def fl_attitude_target(self, time_usec, q_d, omega_d, u_d) -> bytes:
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_ATT.pack(40, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 45005, 0,
                           time_usec, q_d[0], q_d[1], q_d[2], q_d[3], omega_d[0], omega_d[1], omega_d[2], u_d)
        return self._seal(body, _X_ATT, seq, sign)

    def position_target_local_ned(self, time_boot_ms, coordinate_frame, type_mask, x, y, z, vx, vy, vz,
                                  afx, afy, afz, yaw, yaw_rate) -> bytes:
        mav = self.mav
        seq = mav.seq
        sign = mav.signing.sign_outgoing
        body = _S_PTL.pack(51, SIGNED if sign else 0, 0, seq, mav.srcSystem, mav.srcComponent, 85, 0,
                           time_boot_ms, x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate, type_mask,
                           coordinate_frame)
        return self._seal(body, _X_PTL, seq, sign)


# Each payload length above is the struct's, less the 9 header bytes packed with it.
assert [_plen(s) for s in (_S_TRUTH, _S_STATE, _S_ODOM, _S_DIST, _S_SNAP, _S_ATT, _S_PTL)] == [
    64, 21, 233, 44, 32, 40, 51]
assert [HOT[n].msgid for n in HOT] == [45004, 45003, 331, 45002, 45001, 45005, 85]


# -------------------------------------------------------------- decoding --
_CODEC = None


def _codec():
    """A keyless codec of our dialect (for :meth:`Decoded.to_pymavlink`)."""
    global _CODEC
    if _CODEC is None:
        from mavlink_dialect import new_mavlink

        _CODEC = new_mavlink(0, 0)
    return _CODEC


class Decoded:
    """A hot message as the fast decoder returns it: its fields as attributes
    (pymavlink's names; arrays as lists), the accessors of pymavlink's
    messages that the nodes use (``get_type``, ``get_srcSystem``,
    ``get_srcComponent``, ``get_seq``, ``get_msgId``, ``get_msgbuf``,
    ``crc_extra``), and, for anything else pymavlink's message offers
    (``pack``, ``to_dict``, ``get_header``...), pymavlink's own decode of the
    same frame (:meth:`to_pymavlink`), made on demand.

    ``_v`` is the unpacked payload in wire order (the value checks of
    ``wire.validate`` read it in one pass).
    """

    __slots__ = ("_frame", "_v")
    msgname = ""
    id = 0
    crc_extra = 0
    wire: tuple = ()            # (field, count) in wire order

    def get_type(self) -> str:
        return self.msgname

    def get_msgId(self) -> int:
        return self.id

    def get_srcSystem(self) -> int:
        return self._frame[5]

    def get_srcComponent(self) -> int:
        return self._frame[6]

    def get_seq(self) -> int:
        return self._frame[4]

    def get_msgbuf(self) -> bytes:
        return self._frame

    def get_signed(self) -> bool:
        return False                # as pymavlink's decode by a codec without a key

    def to_pymavlink(self):
        """pymavlink's message for the same frame (its ``decode``, CRC checked again)."""
        return _codec().decode(bytearray(self._frame))

    def __getattr__(self, name: str):
        if name.startswith("__") or name in ("_frame", "_v"):
            raise AttributeError(name)
        return getattr(self.to_pymavlink(), name)

    def __eq__(self, other) -> bool:
        if isinstance(other, Decoded):
            other = other.to_pymavlink()
        return self.to_pymavlink() == other

    __hash__ = None             # as pymavlink's messages (equality by value)

    def __str__(self) -> str:
        return str(self.to_pymavlink())

    __repr__ = __str__


class FlVehicleState(Decoded):
    __slots__ = ("time_usec", "u", "u_dot", "u_des", "mode")
    msgname, id, crc_extra = "FL_VEHICLE_STATE", 45003, 28
    wire = (("time_usec", 1), ("u", 1), ("u_dot", 1), ("u_des", 1), ("mode", 1))

    def _fill(self, v):
        self.time_usec, self.u, self.u_dot, self.u_des, self.mode = v


class Odometry(Decoded):
    __slots__ = ("time_usec", "frame_id", "child_frame_id", "x", "y", "z", "q", "vx", "vy", "vz", "rollspeed",
                 "pitchspeed", "yawspeed", "reset_counter", "estimator_type", "quality")
    msgname, id, crc_extra = "ODOMETRY", 331, 91
    wire = (("time_usec", 1), ("x", 1), ("y", 1), ("z", 1), ("q", 4), ("vx", 1), ("vy", 1), ("vz", 1),
            ("rollspeed", 1), ("pitchspeed", 1), ("yawspeed", 1), ("pose_covariance", 21),
            ("velocity_covariance", 21), ("frame_id", 1), ("child_frame_id", 1), ("reset_counter", 1),
            ("estimator_type", 1), ("quality", 1))

    def _fill(self, v):
        (self.time_usec, self.x, self.y, self.z, q0, q1, q2, q3, self.vx, self.vy, self.vz, self.rollspeed,
         self.pitchspeed, self.yawspeed) = v[:14]
        self.q = [q0, q1, q2, q3]
        self.frame_id, self.child_frame_id, self.reset_counter, self.estimator_type, self.quality = v[56:]

    # read by no one in flight: made when asked for
    @property
    def pose_covariance(self) -> list:
        return list(self._v[14:35])

    @property
    def velocity_covariance(self) -> list:
        return list(self._v[35:56])


class FlDisturbance(Decoded):
    __slots__ = ("time_usec", "f_e", "f_e_dot", "f_e_ddot")
    msgname, id, crc_extra = "FL_DISTURBANCE", 45002, 207
    wire = (("time_usec", 1), ("f_e", 3), ("f_e_dot", 3), ("f_e_ddot", 3))

    def _fill(self, v):
        self.time_usec, a, b, c, d, e, f, g, h, i = v
        self.f_e = [a, b, c]
        self.f_e_dot = [d, e, f]
        self.f_e_ddot = [g, h, i]


class FlSnapFF(Decoded):
    __slots__ = ("time_usec", "s_ff", "psi", "psi_dot", "psi_ddot")
    msgname, id, crc_extra = "FL_SNAP_FF", 45001, 253
    wire = (("time_usec", 1), ("s_ff", 3), ("psi", 1), ("psi_dot", 1), ("psi_ddot", 1))

    def _fill(self, v):
        self.time_usec, a, b, c, self.psi, self.psi_dot, self.psi_ddot = v
        self.s_ff = [a, b, c]


class FlAttitudeTarget(Decoded):
    __slots__ = ("time_usec", "q_d", "omega_d", "u_d")
    msgname, id, crc_extra = "FL_ATTITUDE_TARGET", 45005, 206
    wire = (("time_usec", 1), ("q_d", 4), ("omega_d", 3), ("u_d", 1))

    def _fill(self, v):
        self.time_usec, a, b, c, d, e, f, g, self.u_d = v
        self.q_d = [a, b, c, d]
        self.omega_d = [e, f, g]


DECODED = (FlVehicleState, Odometry, FlDisturbance, FlSnapFF, FlAttitudeTarget)
"""The light message classes: the hot messages that arrive on a link."""


class SimTruth(Decoded):
    __slots__ = ("time_usec", "p", "v", "q", "omega", "u")
    msgname, id, crc_extra = "SIM_TRUTH", 45004, 206
    wire = (("time_usec", 1), ("p", 3), ("v", 3), ("q", 4), ("omega", 3), ("u", 1))

    def _fill(self, v):
        self.time_usec, a, b, c, d, e, f, g, h, i, j, k, l, m, self.u = v
        self.p = [a, b, c]
        self.v = [d, e, f]
        self.q = [g, h, i, j]
        self.omega = [k, l, m]


class PositionTargetLocalNed(Decoded):
    __slots__ = ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate",
                 "type_mask", "coordinate_frame")
    msgname, id, crc_extra = "POSITION_TARGET_LOCAL_NED", 85, 140
    wire = tuple((f, 1) for f in __slots__)

    def _fill(self, v):
        (self.time_boot_ms, self.x, self.y, self.z, self.vx, self.vy, self.vz, self.afx, self.afy, self.afz,
         self.yaw, self.yaw_rate, self.type_mask, self.coordinate_frame) = v


LOGGED = (*DECODED, SimTruth, PositionTargetLocalNed)
"""The light classes a log reader decodes (``TlogReader(light=True)``): those
that arrive on a link, and the two only logged, the vehicle's ``SIM_TRUTH`` and
the ground's reference ``POSITION_TARGET_LOCAL_NED``; every hot message."""


def _decoder(cls):
    """The frame -> message function of one light class (None: CRC failed)."""
    s = struct.Struct(HOT[cls.msgname].fmt)
    size = s.size
    zeros = bytes(size)
    extra = bytes((cls.crc_extra,))
    unpack, unpack_from = s.unpack, s.unpack_from
    new = object.__new__
    fill = cls._fill

    def decode(frame: bytes):
        end = 10 + frame[1]
        if crc16(extra, crc16(frame[1:end])) != frame[end] | frame[end + 1] << 8:
            return None
        plen = end - 10
        # pymavlink: a short payload zero-filled (MAVLink 2 cut its trailing zeros), a long one cut
        v = unpack_from(frame, 10) if plen >= size else unpack(frame[10:end] + zeros[plen:])
        m = new(cls)
        m._frame = frame
        m._v = v
        fill(m, v)
        return m

    return decode


def decoders() -> dict:
    """message id -> decode(frame) for the hot messages that arrive on a link
    (those whose layout matches the dialect); ``frame`` is one whole MAVLink 2
    frame as framed by the Receiver (length consistent with its header)."""
    ok = _classes()
    return {cls.id: _decoder(cls) for cls in DECODED if cls.msgname in ok}


def log_decoders() -> dict:
    """As :func:`decoders`, for every hot message (:data:`LOGGED`): what a log
    reader decodes without pymavlink (``mavlink_dialect.tlog``, ``light``)."""
    ok = _classes()
    return {cls.id: _decoder(cls) for cls in LOGGED if cls.msgname in ok}


assert all(c.id == HOT[c.msgname].msgid and c.crc_extra == HOT[c.msgname].crc_extra
           and tuple(f for f, _ in c.wire) == HOT[c.msgname].wire for c in LOGGED)
assert {c.msgname for c in LOGGED} == set(HOT)
