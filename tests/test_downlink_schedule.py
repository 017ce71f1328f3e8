"""When the vehicle hands its downlink's packets to the socket
(``VehicleNode._early_downlink_end``): in lockstep over a fixed-delay
downlink, when each is sent; otherwise when the emulated link delivers it.
Either way the ground is given the same bytes in the same order, and nothing
arriving at or after the end of the run leaves.

The vehicle flies here on a transport that records each datagram with the
vehicle time it was handed over, and with no ground (``ground_lost``), so
that lockstep waits for nothing and the downlink's schedule is all there is
to see. The whole flights are compared in ``tools/flights_unchanged.py``'s
terms by ``tests/test_sil.py`` and the other flight tests, which run with it.
"""
from __future__ import annotations

import struct

import pytest

from configs.schema import load_config
from mavlink_dialect.transport import Transport
from vehicle_sil.node import VehicleNode

ODOMETRY_ID = 331
LATENCY_MS = 10.0
DURATION_S = 0.3


class Recording(Transport):
    """A UDP-like link that keeps ``(vehicle time, datagram)`` of each send."""

    kind = "udp"
    has_addresses = True

    def __init__(self):
        self.node = None
        self.sent: list[tuple[int, bytes]] = []

    def send(self, buf: bytes, addr=None) -> None:
        self.sent.append((self.node.t_us, bytes(buf)))

    def receive(self):
        return []

    def wait(self, timeout_s: float, also: tuple = ()) -> bool:
        return False

    def describe(self) -> str:
        return "recording"


def frames(datagram: bytes) -> list[bytes]:
    out, i = [], 0
    while i < len(datagram):
        flen = 10 + datagram[i + 1] + 2 + (13 if datagram[i + 2] & 1 else 0)
        out.append(datagram[i:i + flen])
        i += flen
    return out


def pose_times(sent) -> list[tuple[int, int]]:
    """``(handed over at, pose time)`` of each ODOMETRY sent, in order."""
    out = []
    for t, d in sent:
        for f in frames(d):
            if f[7] | f[8] << 8 | f[9] << 16 == ODOMETRY_ID:
                out.append((t, struct.unpack_from("<Q", f, 10)[0]))
    return out


def fly(tmp_path, name: str, downlink: dict | None = None, early: bool = True, speed=None, uplink_ms=10.0):
    over = {"duration": DURATION_S, "link": {"downlink_latency_ms": LATENCY_MS, "downlink": downlink or {},
                                             "uplink_latency_ms": uplink_ms}}
    node = VehicleNode(load_config("hover", over), Recording(), str(tmp_path / f"{name}.tlog"), speed=speed)
    node.link.node = node
    node.ground_lost = True             # no ground: nothing is awaited
    if not early:
        node._early_downlink_end = lambda: 0
    node._loop()
    return node


def test_a_fixed_delay_downlink_hands_each_pose_over_when_it_is_sent(tmp_path):
    node = fly(tmp_path, "early")
    end_us = node.n_ticks * node.tick_us
    assert node.down_early_end == end_us
    poses = pose_times(node.link.sent)
    assert poses and all(t == t_pose for t, t_pose in poses)
    # the poses that would arrive at or after the end never leave, as with the radio's timing
    last = poses[-1][1]
    assert last + LATENCY_MS * 1000 < end_us <= last + LATENCY_MS * 1000 + node.tick_us * node.pose_div
    assert len(node.down_line) > 0


def test_it_gives_the_ground_the_same_bytes_in_the_same_order_as_the_radios_timing(tmp_path):
    early = fly(tmp_path, "early")
    late = fly(tmp_path, "late", early=False)
    assert late.down_early_end == 0
    late_poses = pose_times(late.link.sent)
    assert late_poses and all(t == t_pose + LATENCY_MS * 1000 for t, t_pose in late_poses)
    assert [p for _, p in pose_times(early.link.sent)] == [p for _, p in late_poses]
    assert b"".join(d for _, d in early.link.sent) == b"".join(d for _, d in late.link.sent)
    # the datagrams are the same too (a pose's ODOMETRY and FL_VEHICLE_STATE in one, each time)
    assert [d for _, d in early.link.sent] == [d for _, d in late.link.sent]
    assert (tmp_path / "early.tlog").read_bytes() == (tmp_path / "late.tlog").read_bytes()


@pytest.mark.parametrize("downlink", [{"jitter_ms": 2.0}, {"loss": 0.1}, {"rate_bytes_s": 1e5},
                                      {"blackouts": [[0.1, 0.05]]}],
                         ids=["jitter", "loss", "rate", "blackout"])
def test_a_link_that_does_more_than_delay_delivers_at_its_arrival(tmp_path, downlink):
    node = fly(tmp_path, "x", downlink)
    assert node.down_early_end == 0
    poses = pose_times(node.link.sent)
    assert poses and all(t >= t_pose + LATENCY_MS * 1000 for t, t_pose in poses)


def test_a_paced_run_keeps_the_radios_timing(tmp_path):
    node = fly(tmp_path, "paced", speed=1000.0)
    assert node.down_early_end == 0
    assert all(t == t_pose + LATENCY_MS * 1000 for t, t_pose in pose_times(node.link.sent))


@pytest.mark.parametrize("uplink_ms", [0.0, 1.0])
def test_an_uplink_faster_than_a_tick_keeps_the_radios_timing(tmp_path, uplink_ms):
    """Read early, its answer could act in the tick its pose arrived; under the
    radio's timing that pose left after the tick's deliveries, so the answer
    acted a tick later (tests/test_lockstep_liveness.py holds the flight to it)."""
    node = fly(tmp_path, "fast_up", uplink_ms=uplink_ms)
    assert node.down_early_end == 0
    assert all(t == t_pose + LATENCY_MS * 1000 for t, t_pose in pose_times(node.link.sent))
