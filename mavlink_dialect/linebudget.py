"""Line rate is real: the bytes per second a process's configured messages
need, against what a serial line carries. Pure (numbers in, numbers and one
line out); each node lists its own streams and asks at start-up.

A MAVLink 2 frame is ``10`` header bytes + payload + ``2`` CRC bytes (+ a
``13``-byte signature when signed). The payload length counted is the full
one (extensions included): MAVLink 2 trims trailing zero bytes, which only
ever makes a frame shorter, so the figure is an upper bound. A UART sends
``bits_per_byte`` bits a byte (8N1: start + 8 data + stop = 10), so a line of
``baud`` carries ``baud / bits_per_byte`` bytes per second: 5760 B/s at
57600 baud, 11520 at 115200, 92160 at 921600.
"""
from __future__ import annotations

from dataclasses import dataclass

MAVLINK2_HEADER = 10
MAVLINK2_CRC = 2
MAVLINK2_SIGNATURE = 13


@dataclass(frozen=True)
class Stream:
    """One message stream: its name, the bytes of one frame, frames per second."""

    name: str
    frame_bytes: int
    rate_hz: float


def frame_bytes(payload_bytes: int, signed: bool = False) -> int:
    """Bytes of one MAVLink 2 frame with ``payload_bytes`` of payload."""
    return MAVLINK2_HEADER + payload_bytes + MAVLINK2_CRC + (MAVLINK2_SIGNATURE if signed else 0)


def needed_bytes_s(streams) -> float:
    """Bytes per second the streams need together."""
    return sum(s.frame_bytes * s.rate_hz for s in streams)


def line_bytes_s(baud: float, bits_per_byte: int = 10) -> float:
    """Bytes per second a UART line of ``baud`` carries."""
    return baud / bits_per_byte


def refusal(direction: str, streams, baud: int, bits_per_byte: int = 10, remedies: str = "") -> str | None:
    """``None`` if the streams fit the line, else the one line that says they
    do not: both figures, what needs the most, and ``remedies``."""
    need = needed_bytes_s(streams)
    cap = line_bytes_s(baud, bits_per_byte)
    if need <= cap:
        return None
    top = max(streams, key=lambda s: s.frame_bytes * s.rate_hz)
    return (f"the {direction} needs {need / 1e3:.2f} kB/s but {baud} baud carries {cap / 1e3:.2f} kB/s "
            f"({bits_per_byte} bits a byte; {top.name}: {top.frame_bytes} B at {top.rate_hz:g} Hz)"
            + (f": {remedies}" if remedies else ""))
