"""MAVLink's checksum, CRC-16/MCRF4XX (the MAVLink guide's "X.25"): the one
implementation the fast path, the stream framer and the signature stripper use.

``crc16(data, crc=0xFFFF)`` is fastcrc's ``mcrf4xx`` (C; pymavlink's own CRC
since 2.4.41, so installed with it): about 0.1-0.2 us for a whole packet here,
against 10-25 us for the table-driven Python loop that stands in without it
(``crc16_py``, the same values). A packet's checksum is
``crc16(bytes((crc_extra,)), crc16(packet[1:end_of_payload]))``.
"""
from __future__ import annotations

__all__ = ["crc16", "crc16_py"]


def _table() -> tuple:
    """crc' = (crc >> 8) ^ T[(crc ^ byte) & 0xff] (pymavlink's mavcrc, unrolled)."""
    out = []
    for v in range(256):
        tmp = (v ^ (v << 4)) & 0xFF
        out.append((tmp << 8) ^ (tmp << 3) ^ (tmp >> 4))
    return tuple(out)


_T = _table()


def crc16_py(data, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of the bytes ``data``, continued from ``crc``, in Python."""
    t = _T
    for b in data:
        crc = (crc >> 8) ^ t[(crc ^ b) & 0xFF]
    return crc


try:
    from fastcrc.crc16 import mcrf4xx as crc16
except ImportError:                     # pragma: no cover - a pymavlink older than 2.4.41
    crc16 = crc16_py
