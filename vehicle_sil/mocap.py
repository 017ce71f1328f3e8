"""The SIL's motion-capture system (``sensors.pose_path: mocap``): when it takes
a sample, when the sample reaches the ground, which clock stamps it, and what
its ``ODOMETRY`` carries.

A real system exposes its cameras at its own rate, solves, and streams the pose
over wired Ethernet to the ground, stamped with the exposure's time on its own
clock; here it samples the plant every ``law_rate / mocap_rate`` ticks
(``configs/schema.py`` refuses a rate that does not divide the law's) and the
sample arrives ``mocap_latency_s`` later (no jitter, no loss: a wired link).
In lockstep the motion-capture clock is the vehicle's (one simulated time); in
realtime it is the host's monotonic clock at the sample's scheduled instant, as
a bridge on the ground PC stamps it, which the ground maps back to the
vehicle's by TIMESYNC (``offboard.pose_source.mocap_offset_us``).

Pure: plain ints and floats, nothing allocated per tick but on a sample.
"""
from __future__ import annotations

from mavlink_dialect import frames

_NAN3 = (float("nan"),) * 3


class MocapSchedule:
    """Which ticks take a sample and when each sample is released to the ground.

    ``every``: ticks between samples; ``latency_us``: exposure to arrival;
    ``clock_origin_us``: the motion-capture clock's reading at vehicle time 0
    (0 in lockstep)."""

    __slots__ = ("every", "latency_us", "clock_origin_us")

    def __init__(self, law_rate_hz: float, mocap_rate_hz: float, latency_s: float,
                 clock_origin_us: int = 0) -> None:
        every = law_rate_hz / mocap_rate_hz
        if abs(every - round(every)) > 1e-9 or round(every) < 1:
            raise ValueError(f"mocap rate {mocap_rate_hz:g} Hz must divide the law rate {law_rate_hz:g} Hz")
        self.every = int(round(every))
        self.latency_us = int(round(latency_s * 1e6))
        self.clock_origin_us = int(clock_origin_us)

    def due(self, k: int) -> bool:
        """Tick ``k`` takes a sample."""
        return k % self.every == 0

    def arrival_us(self, t_us: int) -> int:
        """Vehicle time the sample taken at ``t_us`` reaches the ground."""
        return t_us + self.latency_us

    def stamp_us(self, t_us: int) -> int:
        """The sample's ``time_usec``: its exposure on the motion-capture clock."""
        return t_us + self.clock_origin_us

    def answer_due_us(self, t_us: int, uplink_latency_us: int) -> int:
        """Lockstep: when the answer to the sample taken at ``t_us`` is due on
        the vehicle, ``t + L_mocap + L_up``."""
        return t_us + self.latency_us + uplink_latency_us


def mocap_odometry_fields(p_w, v_w, q_wb, omega_b) -> tuple:
    """``ODOMETRY``'s position, quaternion, velocity and rates (NED, FRD) for a
    motion-capture sample in the paper's frames; ``v_w`` or ``omega_b`` None:
    not measured, sent as NaN (the ground differences them)."""
    return (frames.enu_to_ned(p_w), frames.q_enu_flu_to_ned_frd(q_wb),
            _NAN3 if v_w is None else frames.enu_to_ned(v_w),
            _NAN3 if omega_b is None else frames.flu_to_frd(omega_b))
