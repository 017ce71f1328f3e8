"""The kernel's view of UDP sockets: whether a peer on this host is alive
(its socket still open), which the two processes use to tell a dead peer from
a slow one in lockstep; a process's UDP socket and forged loopback datagrams,
which the hostile-input tests (tests/test_hostile.py) and the reject benchmark
(tools/bench_reject.py) need. Linux only (``/proc``); forging needs a raw IP
socket (root or CAP_NET_RAW)."""
from __future__ import annotations

import os
import socket
import struct

LO = "127.0.0.1"


def socket_inodes(pid: int) -> set[int]:
    """Inodes of the sockets process ``pid`` holds open."""
    out = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            out.add(int(link[8:-1]))
    return out


def udp_table() -> dict[int, tuple[int, int, int]]:
    """inode -> (local port, rx_queue bytes, drops) of every IPv4 UDP socket."""
    rows = {}
    with open("/proc/net/udp") as f:
        next(f)
        for line in f:
            c = line.split()
            rows[int(c[9])] = (int(c[1].split(":")[1], 16), int(c[4].split(":")[1], 16), int(c[12]))
    return rows


def udp_peer_alive(addr: tuple[str, int]) -> bool | None:
    """Whether a UDP peer at ``addr`` on this host is alive: some socket is
    still bound to its port (a process that exits, or is killed, closes its
    sockets at once; a paused or starved one keeps them). ``None`` when this
    cannot be seen: a peer on another host, or no ``/proc``."""
    host, port = addr
    if not host.startswith("127.") and host != "localhost":
        return None
    try:
        with open("/proc/net/udp") as f:
            next(f)
            for line in f:
                local = line.split(None, 2)[1]
                if int(local.rsplit(":", 1)[1], 16) == port:
                    return True
    except (OSError, ValueError, IndexError, StopIteration):
        return None
    return False


def udp_socket_of(pid: int) -> tuple[int, int]:
    """(inode, port) of the one UDP socket of process ``pid``; RuntimeError if it has not exactly one."""
    tab = udp_table()
    mine = [(i, tab[i][0]) for i in socket_inodes(pid) if i in tab]
    if len(mine) != 1:
        raise RuntimeError(f"process {pid} has UDP sockets {mine}, expected one")
    return mine[0]


def backlog_drops() -> int:
    """Packets the kernel dropped before any socket (per-CPU input backlog full), all CPUs."""
    with open("/proc/net/softnet_stat") as f:
        return sum(int(line.split()[1], 16) for line in f if line.strip())


def raw_socket() -> socket.socket | None:
    """A raw IP socket for forged datagrams, or None without the privilege."""
    try:
        return socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
    except OSError:              # PermissionError without CAP_NET_RAW
        return None


def forged_udp(payload: bytes, src_port: int, dst_port: int) -> bytes:
    """An IPv4 + UDP packet 127.0.0.1:src_port -> 127.0.0.1:dst_port carrying
    ``payload`` (UDP checksum 0: none, allowed in IPv4), to send through
    :func:`raw_socket` to ``(LO, 0)``: the receiver sees it come from its peer."""
    lo = socket.inet_aton(LO)
    udp = struct.pack("!HHHH", src_port, dst_port, 8 + len(payload), 0) + payload
    return struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0x4000, 64, 17, 0, lo, lo) + udp
