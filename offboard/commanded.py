"""The ``commanded`` trajectory kind: a reference that comes from the ground station.

It starts at rest where the vehicle starts (on the floor with a landed start:
the landing gear's rest height, the static sag included) and holds there until
a command moves it. Each motion (take-off, land, a new position setpoint, the
next mission leg, a hold) is planned from the current reference state, p to
snap and yaw to its acceleration, with :class:`offboard.minsnap.MinSnap`
started from ``self.sample(t_now)`` at ``t_now``: the reference stays
continuous through snap across every replan (the law needs it).

A velocity setpoint (:meth:`Commanded.plan_velocity`) is a
:class:`VelocityPlan`: one minimum-snap segment from the current reference to
the velocity (its end position left free at the snap optimum, its duration the
shortest within the acceleration and yaw limits), then a constant-velocity
:class:`Cruise` (yaw held, or the yaw rate integrated) until the next plan;
with a fence, a stop planned ahead to end :data:`FENCE_MARGIN_M` inside it (the
instant from ``Geofence.time_to_exit``). A hold from a velocity plan is a
transition to rest.

Time is an argument: ``t_now`` is the pose clock (the newest pose's time), never
a wall clock; the ground station's messages are stamped with it by the node.

The node (:mod:`offboard.gcs`) calls :meth:`Commanded.plan_to`,
:meth:`Commanded.hold` and :meth:`Commanded.rest_at`; this module decides
nothing about who may move the vehicle.
"""
from __future__ import annotations

import bisect
import math

import numpy as np

from mavlink_dialect.frames import wrap_pi
from offboard.minsnap import R_TAU, MinSnap
from offboard.trajectory import Hover, Reference, Segment

REST_EPS = 1e-6          # m, m/s...: a reference closer than this to its goal and at rest needs no plan
FENCE_CHECK_DT_S = 0.02  # s, how finely a plan's samples are checked against the geofence
MIN_TRANSITION_S = 0.5   # s, the shortest velocity transition (a small change still has a bounded jerk)
MAX_YAW_RATE = 1.0       # rad/s, as plan_to's yaw limits
MAX_YAW_ACCEL = 1.0      # rad/s^2
FENCE_MARGIN_M = 0.02    # m, a velocity reference stops this far inside the fence
_LIMIT_TOL = 1e-6
TRANSITION_GROWTH = 1.15  # the durations tried for a velocity transition: T0, 1.15 T0, ...
TRANSITION_GRID = 40      # ... up to T0 1.15^39 (about 230 T0)
OVERRUN_OK = 1.5          # a velocity transition may exceed its limits by this factor when none meets them


class Cruise:
    """Constant velocity from ``t0``: ``p0 + v (t - t0)``, yaw ``psi0 + r (t - t0)``
    (acceleration, jerk, snap and yaw acceleration zero)."""

    def __init__(self, t0: float, p0, v, psi0: float, rate: float):
        self.t0 = float(t0)
        self.p0 = np.asarray(p0, dtype=float)
        self.v = np.asarray(v, dtype=float)
        self.psi0, self.rate = float(psi0), float(rate)

    def sample(self, t: float) -> Reference:
        dt = t - self.t0
        z = np.zeros(3)
        return Reference(self.p0 + self.v * dt, self.v.copy(), z, z.copy(), z.copy(),
                         self.psi0 + self.rate * dt, self.rate, 0.0)


class VelocityPlan:
    """A velocity setpoint's reference: pieces ``(t_start, plan)``, each
    sampled from its start until the next one's (a transition, a cruise, then
    perhaps a stop before the fence and a cruise at rest). Every piece starts
    from the state the one before reaches at that instant: continuous through snap."""

    def __init__(self, pieces, t_end: float):
        self.pieces = list(pieces)
        self._starts = [p[0] for p in self.pieces]
        self.t0 = self._starts[0]
        self.t_end = float(t_end)           # when the last transition ends (inf: cruises on)

    def sample(self, t: float) -> Reference:
        i = max(0, bisect.bisect_right(self._starts, t) - 1)
        return self.pieces[i][1].sample(t)


def _free_end(T: float, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """The end value minimising the snap of one segment of duration ``T`` with
    start derivatives ``d0`` (5, c) orders 0..4 and end derivatives ``d1``
    (4, c) orders 1..4, the end value free: its displacement from the start."""
    s = T ** np.arange(1, 5)[:, None]
    e = np.zeros((10, d0.shape[1]))
    e[1:5] = d0[1:5] * s
    e[6:10] = d1 * s
    return -(R_TAU[5] @ e) / R_TAU[5, 5]


def velocity_transition(ref: Reference, t0: float, v1, yaw_w: float | None, yaw_rate: float | None,
                        max_accel: float, max_speed: float | None = None) -> MinSnap:
    """A minimum-snap segment from ``ref`` at ``t0`` to the velocity ``v1``
    (acceleration, jerk and snap zero) with, at its end, yaw ``yaw_w`` at rest
    (given), else yaw turning at ``yaw_rate`` (given), else yaw at rest where
    it comes to (the rate stopped). The end position (and yaw when not given)
    is left free, at the snap optimum: the velocity goes from the one to the
    other without overshoot when the start is unaccelerated. Its duration is
    the shortest from :data:`MIN_TRANSITION_S` up whose peak acceleration is
    within ``max_accel`` (and speed within ``max_speed``, given) and yaw
    within :data:`MAX_YAW_RATE`, :data:`MAX_YAW_ACCEL`.

    From a start still accelerating the other way (a reversal in the middle
    of a transition) no duration may meet them: the start's jerk and snap
    carry the acceleration on before it can turn. Then the plan that exceeds
    them least is flown when that is by at most :data:`OVERRUN_OK` (its
    ``limit_ratio`` says by how much: 1.22 for a full reversal 0.37 s into a
    1 m/s^2 transition), rather than leave the vehicle on the old velocity;
    beyond, ValueError."""
    v1 = np.asarray(v1, dtype=float)
    r1 = 0.0 if yaw_w is not None or yaw_rate is None else float(yaw_rate)
    d0 = np.vstack([np.zeros(3), ref.v_w, ref.a_w, ref.j_w, ref.s_w])
    y0 = np.array([[0.0], [ref.psi_dot], [ref.psi_ddot], [0.0], [0.0]])
    d1 = np.vstack([v1, np.zeros((3, 3))])
    y1 = np.array([[r1], [0.0], [0.0], [0.0]])
    dv = float(np.linalg.norm(v1 - ref.v_w))
    T0 = max(MIN_TRANSITION_S, dv / max_accel)
    best = math.inf
    # the peaks are not monotone in T when the start is accelerating (a start jerk and snap held
    # longer grow the acceleration): the shortest feasible duration on a geometric grid
    for k in range(TRANSITION_GRID):
        T = T0 * TRANSITION_GROWTH ** k
        dp = _free_end(T, d0, d1)
        p1 = ref.p_w + dp
        psi1 = ref.psi + (wrap_pi(float(yaw_w) - ref.psi) if yaw_w is not None else float(_free_end(T, y0, y1)[0]))
        end = Reference(p1, v1, np.zeros(3), np.zeros(3), np.zeros(3), psi1, r1, 0.0)
        plan = MinSnap(ref, [(*p1, psi1)], at=t0, times=[t0 + T], end=end, yaw="absolute")
        ratio = max(plan.peak(2) / max_accel, plan.peak(1, yaw=True) / max(MAX_YAW_RATE, abs(r1)),
                    plan.peak(2, yaw=True) / MAX_YAW_ACCEL,
                    0.0 if max_speed is None else plan.peak(1) / max(max_speed, float(np.linalg.norm(v1))))
        plan.limit_ratio = ratio
        if ratio <= 1.0 + _LIMIT_TOL:
            return plan
        if ratio < best:
            best, best_plan = ratio, plan
    ratio = best
    if ratio <= OVERRUN_OK:
        return best_plan
    raise ValueError(f"no velocity transition within {max_accel:g} m/s^2 (peak {ratio:.2f} x the limits)")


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
        if isinstance(self.plan, VelocityPlan):
            # from a velocity reference: a transition to rest (no overshoot of the stopping point)
            why = self.plan_velocity((0.0, 0.0, 0.0), None, None, t_now, max_accel, name="hold")
            if why is None:
                return
        v = r.v_w
        stop = r.p_w + v * float(np.linalg.norm(v)) / (2.0 * max_accel)
        self.plan_to(stop.tolist(), r.psi, t_now, max(float(np.linalg.norm(v)), 0.05), max_accel, name="hold")

    def plan_velocity(self, v_w, yaw_w: float | None, yaw_rate: float | None, t_now: float, max_accel: float,
                      name: str = "velocity", fence=None, max_speed: float | None = None) -> str | None:
        """Follow the velocity ``v_w`` (world ENU, within the speed limit: the
        caller clips) from the reference at ``t_now``: a transition to it
        (:func:`velocity_transition`), then constant velocity until the next
        plan. Yaw: ``yaw_w`` is reached and held; else ``yaw_rate`` is reached
        and integrated; else yaw stops turning. With ``fence``, the constant
        velocity stops (a transition to rest, yaw still turning at the rate)
        :data:`FENCE_MARGIN_M` inside the box, the time found with
        :meth:`~offboard.geofence.Geofence.time_to_exit`; when even the
        transition would leave the box, the plan is a stop from now instead
        (the note says so). Returns None when planned, a note starting with
        "fence" when stopping at the fence instead, or the reason it was not
        planned (the reference unchanged)."""
        ref = self.sample(t_now)
        v1 = np.asarray([float(c) for c in v_w])
        if not np.all(np.isfinite(v1)):
            return f"{name}: {v1.tolist()} is not a velocity"
        try:
            tr = velocity_transition(ref, t_now, v1, yaw_w, yaw_rate, max_accel, max_speed)
        except ValueError as e:
            return f"{name}: {e}"
        e = tr.sample(tr.t_end)
        pieces = [(t_now, tr), (tr.t_end, Cruise(tr.t_end, e.p_w, v1, e.psi, e.psi_dot))]
        t_end = tr.t_end if float(np.linalg.norm(v1)) < REST_EPS else math.inf
        note = None
        if fence is not None:
            ok = self._inside(fence, tr)
            if ok and t_end == math.inf:
                # the stop from the cruise: its length does not depend on where it starts
                proto = velocity_transition(e, tr.t_end, np.zeros(3), None, e.psi_dot, max_accel)
                d_stop = float(np.linalg.norm(proto.sample(proto.t_end).p_w - e.p_w))
                tau = fence.time_to_exit(e.p_w, v1)
                if math.isfinite(tau):
                    lead = tau - (d_stop + FENCE_MARGIN_M) / float(np.linalg.norm(v1))
                    if lead < 0.0:
                        ok = False
                    else:
                        t_b = tr.t_end + lead
                        b = pieces[1][1].sample(t_b)
                        stop = velocity_transition(b, t_b, np.zeros(3), None, e.psi_dot, max_accel)
                        s_end = stop.sample(stop.t_end)
                        pieces += [(t_b, stop), (stop.t_end, Cruise(stop.t_end, s_end.p_w, np.zeros(3), s_end.psi,
                                                                    s_end.psi_dot))]
                        t_end = stop.t_end
            if not ok:
                if name == "fence stop":
                    return f"{name}: cannot stop inside the fence"
                why = self.plan_velocity((0.0, 0.0, 0.0), None, None, t_now, max_accel, name="fence stop",
                                         fence=fence, max_speed=max_speed)
                if why is not None:
                    return f"{name}: leaves the fence, and {why}"
                return f"fence: {name} {v1.tolist()} m/s would leave the fence: stopping"
        self.plan = VelocityPlan(pieces, t_end)
        self.goal = (*pieces[-1][1].p0.tolist(), pieces[-1][1].psi0)
        self.plans += 1
        self._segments.append(Segment(name, t_now, t_end if math.isfinite(t_end) else t_now))
        return note

    @staticmethod
    def _inside(fence, plan) -> bool:
        for t in np.arange(plan.t0, plan.t_end + FENCE_CHECK_DT_S, FENCE_CHECK_DT_S):
            if not fence.contains(plan.sample(min(float(t), plan.t_end)).p_w):
                return False
        return True

    def end_time(self) -> float:
        """When the current plan comes to rest (0 for a hold)."""
        return float(getattr(self.plan, "t_end", 0.0))

    def rest_at(self, pose) -> None:
        """On the floor, disarmed: the reference jumps to rest at ``pose`` =
        (x, y, z, yaw) (the rotors are stopped: the law does not run, so the jump
        moves nothing; the next take-off plans from rest there)."""
        self.plan = Hover(tuple(float(c) for c in pose))
        self.goal = tuple(float(c) for c in pose)
