"""What a pose stream without velocity or rates means: the receiver differences.

A motion-capture bridge (NatNet, VRPN) usually streams only position and
attitude, with velocity and rates left out (NaN in ``ODOMETRY``). Whoever
consumes the stream then estimates them the way a motion-capture ground station
does, and both sides of this project must do it the same way: the SIL vehicle
when it plays that ground station on the radio downlink
(``sensors.velocity_source: differentiated``, R3), the ground when it takes the
motion-capture stream itself (``sensors.pose_path: mocap``). Hence here, the
one package both import.

Pure: the standard library only, plain floats (the SIL calls it at the pose rate).
"""
from __future__ import annotations

import math


class DifferencedVelocity:
    """Velocity as a motion-capture ground station estimates it: the finite
    difference of successive (noisy) positions, low-passed by a first-order
    filter of cutoff ``cutoff_hz``, discretised exactly for the sample period
    ``T``: ``v <- v + (1 - exp(-2 pi f_c T)) ((p_k - p_{k-1}) / T - v)``. It
    lags the true velocity and passes the position noise differentiated.

    ``update(p, dt)`` with the actual time since the previous sample (a
    receiver that may miss samples) uses that ``dt`` for both the difference and
    the filter's gain; without it, the nominal ``T`` (the SIL's fixed rate)."""

    def __init__(self, cutoff_hz: float, period_s: float, p0, v0=(0.0, 0.0, 0.0)):
        self.cutoff_hz = cutoff_hz
        self.T = period_s
        self.a = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period_s)
        self.p = tuple(p0)
        self.v = tuple(v0)

    def update(self, p_meas, dt: float | None = None) -> tuple[float, float, float]:
        if dt is None:
            inv = 1.0 / self.T
            a = self.a
        else:
            inv = 1.0 / dt
            a = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
        self.v = tuple(v + a * ((pm - pp) * inv - v) for v, pm, pp in zip(self.v, p_meas, self.p))
        self.p = tuple(p_meas)
        return self.v


def body_rates_from_attitudes(q0, q1, dt: float) -> tuple[float, float, float]:
    """The constant body rate that turns attitude ``q0`` into ``q1`` in ``dt``
    seconds: ``omega = theta n / dt`` for the relative rotation ``q0^-1 q1 =
    (cos(theta/2), sin(theta/2) n)``, taken the short way (``w >= 0``). The
    quaternions are (w, x, y, z), body to world, both unit; the rates come in
    the body frame of the quaternions (FLU for ``q_wb`` ENU/FLU). For the rates of
    a pose stream that carries none: the mean rate over the interval, i.e. the
    rate at its midpoint to second order."""
    w0, x0, y0, z0 = q0
    w1, x1, y1, z1 = q1
    # conj(q0) (x) q1
    w = w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1
    x = w0 * x1 - x0 * w1 - y0 * z1 + z0 * y1
    y = w0 * y1 + x0 * z1 - y0 * w1 - z0 * x1
    z = w0 * z1 - x0 * y1 + y0 * x1 - z0 * w1
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        k = 2.0 / dt               # the small-angle limit of 2 atan2(s, w) / (s dt)
    else:
        k = 2.0 * math.atan2(s, w) / (s * dt)
    return (k * x, k * y, k * z)
