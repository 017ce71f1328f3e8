"""The ``commanded`` trajectory kind: a reference that comes from the ground station.

It starts at rest where the vehicle starts (on the floor with a landed start:
the landing gear's rest height, the static sag included) and holds there until
a command moves it. Each motion (take-off, land, a new position setpoint, the
next mission leg, a hold) is planned from the current reference state, p to
snap and yaw to its acceleration, with :class:`offboard.minsnap.MinSnap`
started from ``self.sample(t_now)`` at ``t_now``: the reference stays
continuous through snap across every replan (the law needs it).

Time is an argument: ``t_now`` is the pose clock (the newest pose's time), never
a wall clock; the ground station's messages are stamped with it by the node.

The node (:mod:`offboard.gcs`) calls :meth:`Commanded.plan_to`,
:meth:`Commanded.hold` and :meth:`Commanded.rest_at`; this module decides
nothing about who may move the vehicle.
"""
from __future__ import annotations

import math

import numpy as np

from offboard.minsnap import MinSnap
from offboard.trajectory import Hover, Reference, Segment

REST_EPS = 1e-6          # m, m/s...: a reference closer than this to its goal and at rest needs no plan
FENCE_CHECK_DT_S = 0.02  # s, how finely a plan's samples are checked against the geofence


def floor_rest_z(cfg) -> float:
    """World z of the centre of mass of a vehicle resting on the floor: the
    gear's top less its static sag ``g / (2 pi f)^2`` (as vehicle_sil/floor.py's
    ``rest_z``; the ground does not import the vehicle)."""
    fl = cfg.floor
    wn = 2.0 * math.pi * fl.natural_freq_hz
    return float(fl.height) + float(fl.gear_height) - cfg.control.gravity / (wn * wn)


class Commanded:
    """A replannable reference (the kind's interface: :mod:`offboard.trajectory`)."""

    continuous = True
    duration = 0.0           # nothing is planned ahead when it starts: it ends when the front end stops

    def __init__(self, start):
        self.start_pose = tuple(float(x) for x in start)
        self.plan = Hover(self.start_pose)
        self.goal = self.start_pose
        self.plans = 0
        self._segments: list[Segment] = []

    @classmethod
    def from_config(cls, tr, cfg=None) -> "Commanded":
        """At ``trajectory.start``; with a landed start (``cfg`` given) at the floor's rest height below it."""
        start = list(tr.start)
        if cfg is not None and cfg.floor.enabled and cfg.lifecycle.start == "landed":
            start[2] = floor_rest_z(cfg)
        return cls(start)

    def segments(self, t_end: float) -> list[Segment]:
        return self._segments or [Segment("commanded", 0.0, t_end)]

    def sample(self, t: float) -> Reference:
        return self.plan.sample(t)

    # ------------------------------------------------------------ motions --
    def at_rest(self, t: float) -> bool:
        r = self.sample(t)
        return all(float(np.max(np.abs(x))) < REST_EPS for x in (r.v_w, r.a_w, r.j_w, r.s_w)) \
            and abs(r.psi_dot) < REST_EPS and abs(r.psi_ddot) < REST_EPS

    def plan_to(self, goal_w, yaw_w: float | None, t_now: float, max_speed: float, max_accel: float,
                start_at: float | None = None, name: str = "move", fence=None) -> str | None:
        """Plan from the reference at ``t_now`` (or, when it is at rest, from
        ``start_at`` >= ``t_now``: a take-off waiting for the spool-up) to rest
        at ``goal_w`` with yaw ``yaw_w`` (None: keep). ``fence``: a
        :class:`~offboard.geofence.Geofence` every sample must lie in. None
        when planned (or nothing to do), else the reason it was not (the
        reference is then unchanged)."""
        ref = self.sample(t_now)
        g = [float(c) for c in goal_w]
        if not all(math.isfinite(c) for c in g):
            return f"{name}: goal {g} is not a position"
        yaw = ref.psi if yaw_w is None else float(yaw_w)
        at = t_now
        if start_at is not None and start_at > t_now and self.at_rest(t_now):
            at = float(start_at)
        moving = not self.at_rest(t_now)
        dist = math.dist(ref.p_w.tolist(), g)
        if not moving and dist < REST_EPS and abs(math.remainder(yaw - ref.psi, 2 * math.pi)) < 1e-6:
            self.goal = (*g, yaw)
            return None
        try:
            plan = MinSnap(ref, [(*g, yaw)], at=at, max_speed=max_speed, max_accel=max_accel,
                           max_yaw_rate=1.0, max_yaw_accel=1.0)
        except ValueError:
            # the goal repeats the start while moving (a hold): stop there in a time the limits allow
            v = float(np.linalg.norm(ref.v_w))
            a = float(np.linalg.norm(ref.a_w))
            T = max(1.0, 3.0 * v / max_accel + 2.0 * math.sqrt(a / max_accel))
            try:
                plan = MinSnap(ref, [(*g, yaw)], at=at, times=[at + T])
            except ValueError as e:
                return f"{name}: {e}"
        if fence is not None:
            for t in np.arange(plan.t0, plan.t_end + FENCE_CHECK_DT_S, FENCE_CHECK_DT_S):
                p = plan.sample(float(t)).p_w
                if not fence.contains(p):
                    return (f"{name}: the path leaves the fence near ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m: "
                            f"refused")
        self.plan = plan
        self.goal = (*g, yaw)
        self.plans += 1
        self._segments.append(Segment(name, plan.t0, plan.t_end))
        return None

    def hold(self, t_now: float, max_accel: float) -> None:
        """Come to rest (AUTO.LOITER): at rest, stay; moving, stop at the
        stopping point of the current velocity (``p + v |v| / 2a``)."""
        if self.at_rest(t_now):
            r = self.sample(t_now)
            self.goal = (*r.p_w.tolist(), r.psi)
            return
        r = self.sample(t_now)
        v = r.v_w
        stop = r.p_w + v * float(np.linalg.norm(v)) / (2.0 * max_accel)
        self.plan_to(stop.tolist(), r.psi, t_now, max(float(np.linalg.norm(v)), 0.05), max_accel, name="hold")

    def end_time(self) -> float:
        """When the current plan comes to rest (0 for a hold)."""
        return float(getattr(self.plan, "t_end", 0.0))

    def rest_at(self, pose) -> None:
        """On the floor, disarmed: the reference jumps to rest at ``pose`` =
        (x, y, z, yaw) (the rotors are stopped: the law does not run, so the jump
        moves nothing; the next take-off plans from rest there)."""
        self.plan = Hover(tuple(float(c) for c in pose))
        self.goal = tuple(float(c) for c in pose)
