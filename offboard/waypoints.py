"""The ``waypoints`` trajectory kind: a minimum-snap path from ``start`` at
rest through the scenario's waypoints to the last one at rest
(:class:`offboard.minsnap.MinSnap`), held there after it ends. One plan
through all of them leaves the velocity at each waypoint free (the least
snap: corners rounded, with overshoot); ``stop_at_waypoints`` plans each leg
from rest to rest instead (straight legs, everything up to snap zero at every
waypoint, so still continuous through snap).

The waypoints are inline (``trajectory.waypoints``) or in a file
(``trajectory.file``: YAML or CSV, :func:`offboard.trajfiles.read_waypoints`);
a problem with one is a ValueError of one line naming it (``FILE:LINE``, or
``trajectory.waypoints[k]``)."""
from __future__ import annotations

import bisect
import math

import numpy as np

from mavlink_dialect.frames import wrap_pi
from offboard.minsnap import MinSnap
from offboard.trajectory import Reference, Segment
from offboard.trajfiles import check_increasing, read_waypoints


class Waypoints:
    """Hover at ``start`` until ``at``, fly the plan, hold the last waypoint."""

    continuous = True

    def __init__(self, start, waypoints, at: float = 1.0, times=None, max_speed=None, max_accel=None,
                 max_yaw_rate=None, max_yaw_accel=None, yaw_mode: str = "short", stops: bool = False,
                 labels=None, time_labels=None, source: str = "trajectory.waypoints"):
        self.start_pose = tuple(float(x) for x in start)
        rows = [tuple(float(x) for x in r) for r in waypoints]
        labels = list(labels) if labels is not None else [f"trajectory.waypoints[{k}]" for k in range(len(rows))]
        if times is not None and time_labels is None:
            time_labels = [f"trajectory.times[{k}]" for k in range(len(times))]
        if rows and np.allclose(rows[0], self.start_pose, rtol=0, atol=1e-9):
            rows, labels = rows[1:], labels[1:]   # the list may begin at the start pose: that is not a leg
            if times is not None:
                times, time_labels = list(times)[1:], list(time_labels)[1:]
        if not rows:
            raise ValueError(f"{source}: no waypoint besides the start pose (a path needs at least two points)")
        if times is not None and len(times) != len(rows):
            raise ValueError(f"trajectory.times has {len(times)} entries for {len(rows)} waypoints")
        if times is not None:
            check_increasing(np.asarray(times, float), time_labels, (float(at), "trajectory.at"))
        else:
            _no_repeats(self.start_pose, rows, labels, yaw_mode)
        limits = {} if times is not None else dict(max_speed=max_speed, max_accel=max_accel,
                                                      max_yaw_rate=max_yaw_rate, max_yaw_accel=max_yaw_accel)
        self.at = float(at)
        if not stops:
            self.legs = [MinSnap(self.start_pose, rows, at=at, times=times, yaw=yaw_mode, **limits)]
        else:
            self.legs, pose, t0 = [], self.start_pose, self.at
            for k, row in enumerate(rows):
                tk = None if times is None else [times[k]]
                try:
                    leg = MinSnap(pose, [row], at=t0, times=tk, yaw=yaw_mode, **limits)
                except ValueError as e:
                    raise ValueError(f"{labels[k]}: {e}") from None
                self.legs.append(leg)
                pose, t0 = leg.end_pose, leg.t_end
        self._t0s = [leg.t0 for leg in self.legs]

    @classmethod
    def from_config(cls, tr) -> "Waypoints":
        rows, times, labels, time_labels, source = tr.waypoints, tr.times, None, None, "trajectory.waypoints"
        if tr.file is not None:
            rows, ftimes, labels, time_labels = read_waypoints(tr.file)
            source = tr.file
            if ftimes is not None and times is not None:
                raise ValueError(f"trajectory.times and the times in {tr.file}: give them in one place")
            if ftimes is not None:
                times = ftimes
            else:
                time_labels = None
        return cls(tr.start, rows, tr.at, times, tr.max_speed, tr.max_accel,
                   math.radians(tr.max_yaw_rate_deg_s), math.radians(tr.max_yaw_accel_deg_s2), tr.yaw_mode,
                   tr.stop_at_waypoints, labels, time_labels, source)

    @property
    def duration(self) -> float:
        return self.legs[-1].t_end

    @property
    def times(self) -> tuple[float, ...]:
        """Arrival time at each waypoint, s."""
        return tuple(t for leg in self.legs for t in leg.times)

    def segments(self, t_end: float) -> list[Segment]:
        out = [Segment("hover", 0.0, min(self.at, t_end))]
        k = 0
        for leg in self.legs:
            for s in leg.segments:
                k += 1
                if s.t_start < t_end:
                    out.append(Segment(f"leg {k}", s.t_start, min(s.t_end, t_end)))
        if self.duration < t_end:
            out.append(Segment("hold", self.duration, t_end))
        return [s for s in out if s.t_start < s.t_end]

    def sample(self, t: float) -> Reference:
        i = max(0, bisect.bisect_right(self._t0s, t) - 1)
        return self.legs[i].sample(t)


def _no_repeats(start, rows, labels, yaw_mode: str) -> None:
    """Two identical consecutive points (the start included) with no times
    given: a leg of no length and no turn, which no allocated time can fly."""
    prev, prev_name = start, "the start pose"
    for row, name in zip(rows, labels):
        dyaw = wrap_pi(row[3] - prev[3]) if yaw_mode == "short" else row[3] - prev[3]
        if np.allclose(row[:3], prev[:3], rtol=0, atol=1e-9) and abs(dyaw) <= 1e-9:
            raise ValueError(f"{name}: the same waypoint as {prev_name}, with no time between them "
                             f"(give times to wait there, or drop one)")
        prev, prev_name = row, name
