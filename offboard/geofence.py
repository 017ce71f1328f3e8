"""A box geofence in the local frame (world ENU): what lies outside is refused, not clipped.

Refuse, because a clipped target is a motion the user did not ask for: a
square's corner clipped to the fence becomes another shape, a mission leg
ends somewhere no one planned, and nothing tells the client which. A refused
setpoint keeps the vehicle on its last accepted target (a stream of refused
ones times out into hold, offboard/setpoints.py); a refused mission item
refuses the upload (the old mission stays, offboard/mission.py); both are
answered with the reason and logged by the node.

The box bounds targets, not paths: the minimum-snap plan between two targets
inside a convex box may overshoot a corner; the node checks a plan's samples
with :meth:`Geofence.contains` before flying it.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box, ``min_w`` to ``max_w`` (m, world ENU)."""

    min_w: tuple[float, float, float]
    max_w: tuple[float, float, float]

    @classmethod
    def from_config(cls, gcs) -> Geofence:
        """From ``cfg.gcs`` (``gcs.geofence.min``, ``gcs.geofence.max``)."""
        return cls(tuple(gcs.geofence.min), tuple(gcs.geofence.max))

    def contains(self, p_w: Sequence[float]) -> bool:
        """Whether ``p_w`` is inside the box (edges included); False for anything non-finite."""
        return all(math.isfinite(p) and lo <= p <= hi for p, lo, hi in zip(p_w, self.min_w, self.max_w))

    def check(self, p_w: Sequence[float], what: str = "target") -> str | None:
        """None when ``p_w`` is inside; else a one-line reason naming the axis and the bound."""
        for axis, p, lo, hi in zip("xyz", p_w, self.min_w, self.max_w):
            if not math.isfinite(p):
                return f"{what} {axis} = {p} is not a number"
            if p < lo:
                return f"{what} {axis} = {p:.2f} m below fence {lo:g}"
            if p > hi:
                return f"{what} {axis} = {p:.2f} m above fence {hi:g}"
        return None

    def time_to_exit(self, p_w: Sequence[float], v_w: Sequence[float]) -> float:
        """s until the straight line ``p_w + v_w t`` leaves the box (0 if outside, inf if never):
        how long a velocity setpoint may be followed before the node must stop it."""
        if not self.contains(p_w):
            return 0.0
        t = math.inf
        for p, v, lo, hi in zip(p_w, v_w, self.min_w, self.max_w):
            if not math.isfinite(v):
                return 0.0
            if v > 0.0:
                t = min(t, (hi - p) / v)
            elif v < 0.0:
                t = min(t, (lo - p) / v)
        return t
