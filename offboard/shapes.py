"""The closed shapes: ``circle``, ``lemniscate`` (a figure-eight) and ``helix``.

Each is a path ``p(theta)`` with ``p(0) = start``, flown with the phase
``theta = omega * s(t)``, where ``s`` is the time warped as the weave's entry
is (:func:`offboard.trajectory._ramp`): it rises from rest at ``at`` to full
rate over ``ramp`` s, runs at full rate, and falls back to rest over the
last ``ramp`` s (``s = ramp_in(t) - ramp_out(t)``, as the yaw in place ramps
its rate). Position through snap are continuous (the warp's rate has zero
derivatives up to the third at each ramp end), and so the shapes are entered
from hover at ``start`` and left back to hover: at ``start`` for a circle or
a lemniscate flown whole laps, ``laps * rise_per_lap`` further along the
axis for a helix.

The phase rate ``omega`` is set by ``peak_speed``: the largest speed along
the path at full rate (after the warp), ``omega * max |dp/dtheta|``. The
circle and the helix fly at that speed all along; the lemniscate only as it
crosses its centre, slower towards its tips. ``laps`` whole turns of
``theta`` (2 pi each) take ``laps * 2 pi / omega`` of warped time, half a
ramp of it inside each ramp; the laps must at least fill the two ramps, or
the peak speed would never be reached (a ValueError naming ``laps``).

Where the shape lies, relative to ``start`` (the vehicle starts hovering
there and the path begins there, so no key can put it elsewhere): its
``plane`` (``xy``, ``xz`` or ``yz``) has axes ``e1, e2`` (x, y; x, z; y, z)
and leaves out the third axis ``n`` (z; y; x), along which a helix rises.

- ``circle``: radius ``radius``; ``start`` lies on it at ``start_angle_deg``
  about its centre, measured in the plane from ``e1`` towards ``e2``
  (-90: the centre is ``radius`` along ``e2`` from start, and the circle
  leaves start along ``+e1``); ``direction`` ``ccw`` turns from ``e1`` towards
  ``e2``, ``cw`` the other way.
- ``helix``: the circle, rising ``rise_per_lap`` m along ``+n`` per lap (a
  negative rise descends).
- ``lemniscate``: Gerono's, ``p = start + a sin(theta) e1 + b sin(2 theta) e2``:
  ``start`` is its centre, where the two lobes cross, ``a`` the half-width
  along ``e1`` and ``b`` the half-width of each lobe along ``e2``. Gerono's,
  not Bernoulli's: its two half-widths are independent (Bernoulli's has one
  size and a fixed aspect ratio), it is a sum of sinusoids so every
  derivative is exact and cheap (Bernoulli's is rational in the angle), and
  it is the paper's weave without the vertical term (1.4 sin 1.2 t,
  0.8 sin 2.4 t). Fastest at the centre: ``max |dp/dtheta| = sqrt(a^2 + 4 b^2)``.

Yaw: ``yaw_mode: hold`` holds start's yaw; ``tangent`` (plane ``xy`` only,
where the path's direction is horizontal) turns the heading with the path's
direction, keeping the offset from it that start's yaw has at the start (a
start yaw along the path's first direction flies nose first; for the
lemniscate that is ``atan2(2 b, a)``, for the circle at -90 deg, ccw, 0).
"""
from __future__ import annotations

import math

import numpy as np

from offboard.trajectory import Reference, Segment, _ramp

_ZERO = np.zeros(3)
TWO_PI = 2.0 * math.pi
# e1, e2 and the axis left out (n), as world indices
PLANES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}
_TABLE_N = 4096          # points per lap of the tangent-angle table that picks atan2's branch


def _cyc(x: float) -> tuple[float, float, float, float, float]:
    """``d^k/dx^k sin(x)`` for k = 0..4: sin, cos, -sin, -cos, sin."""
    s, c = math.sin(x), math.cos(x)
    return s, c, -s, -c, s


class _Shape:
    """A path ``start + E q(theta)`` flown with the warped phase (module
    docstring). Subclasses give ``_local(theta)``: ``q`` and its first four
    theta-derivatives in the plane's axes ``(e1, e2, n)``, ``q(0) = 0``, each
    derivative 2 pi periodic; and ``_fastest()``: ``max |dq/dtheta|``."""

    continuous = True

    def __init__(self, start, *, plane: str = "xy", peak_speed: float = 1.0, laps: float = 1.0,
                 at: float = 1.0, ramp: float = 2.0, yaw_mode: str = "hold"):
        self.start_pose = tuple(float(x) for x in start)
        self.p0 = np.array(self.start_pose[:3], float)
        self.psi0 = float(self.start_pose[3])
        if plane not in PLANES:
            raise ValueError(f"trajectory.plane must be one of {', '.join(PLANES)}, got {plane!r}")
        if yaw_mode not in ("hold", "tangent"):
            raise ValueError(f"trajectory.yaw_mode must be hold or tangent, got {yaw_mode!r}")
        if yaw_mode == "tangent" and plane != "xy":
            raise ValueError(f"trajectory.yaw_mode tangent needs plane xy (in plane {plane} the path's "
                             f"direction turns vertical, where a heading along it is undefined)")
        if not (peak_speed > 0 and laps > 0 and ramp > 0 and at >= 0):
            raise ValueError("trajectory: peak_speed, laps and ramp must be > 0 and at >= 0")
        self.plane = plane
        self.yaw_mode = yaw_mode
        self.peak_speed = float(peak_speed)
        self.laps = float(laps)
        self.at = float(at)
        self.ramp = float(ramp)
        E = np.zeros((3, 3))
        for col, row in enumerate(PLANES[plane]):
            E[row, col] = 1.0
        self._E = E                                 # plane axes (e1, e2, n) -> world
        self.omega = self.peak_speed / self._fastest()      # rad/s of theta at full rate
        self.lap_s = TWO_PI / self.omega            # s per lap at full rate
        self.theta_end = TWO_PI * self.laps
        self.stop = self.at + self.laps * self.lap_s        # where the exit ramp begins
        if self.stop - self.at < self.ramp:
            raise ValueError(f"trajectory.laps: {self.laps:g} laps at {self.peak_speed:g} m/s take "
                             f"{self.stop - self.at:.3g} s of full-rate time, less than the entry and exit "
                             f"ramps' {self.ramp:g} s: the peak speed would never be reached "
                             f"(more laps or a shorter ramp)")
        if yaw_mode == "tangent":
            self._tangent_table()

    # -- the interface -------------------------------------------------
    @property
    def duration(self) -> float:
        """When it is back at rest, s."""
        return self.stop + self.ramp

    @property
    def end_pose(self) -> tuple[float, float, float, float]:
        r = self.sample(self.duration)
        return (*map(float, r.p_w), float(r.psi))

    def segments(self, t_end: float) -> list[Segment]:
        """``hover`` until ``at``, ``entry`` (the ramp up), ``lap 1``, ``lap 2``
        ... at full rate (lap k ends where the phase reaches k turns; a lap
        wholly inside a ramp has no segment), ``exit`` (the ramp down),
        ``hold`` after it is back at rest."""
        out = [Segment("hover", 0.0, min(self.at, t_end)),
               Segment("entry", self.at, min(self.at + self.ramp, t_end))]
        t0, last, k = self.at + self.ramp, min(self.stop, t_end), 1
        while t0 < last:
            t1 = min(self.at + self.ramp / 2.0 + k * self.lap_s, last)
            if t1 > t0:
                out.append(Segment(f"lap {k}", t0, t1))
                t0 = t1
            k += 1
        out.append(Segment("exit", self.stop, min(self.duration, t_end)))
        out.append(Segment("hold", self.duration, t_end))
        return [s for s in out if s.t_start < s.t_end]

    def phase(self, t: float) -> tuple[float, float, float, float, float]:
        """``theta`` and its first four time derivatives at ``t``."""
        if t <= self.at:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        if t >= self.duration:
            return self.theta_end, 0.0, 0.0, 0.0, 0.0
        up = _ramp(t, self.at, self.ramp)
        dn = _ramp(t, self.stop, self.ramp)
        w = self.omega
        return tuple(w * (u - d) for u, d in zip(up, dn))

    def sample(self, t: float) -> Reference:
        th, t1, t2, t3, t4 = self.phase(t)
        q = self._local(th)
        d0, d1, d2, d3, d4 = (self._E @ np.asarray(x, float) for x in q)
        p = self.p0 + d0
        v = d1 * t1
        a = d2 * t1 ** 2 + d1 * t2
        j = d3 * t1 ** 3 + 3 * d2 * t1 * t2 + d1 * t3
        s = d4 * t1 ** 4 + 6 * d3 * t1 ** 2 * t2 + d2 * (3 * t2 ** 2 + 4 * t1 * t3) + d1 * t4
        if self.yaw_mode == "hold":
            return Reference(p, v, a, j, s, self.psi0, 0.0, 0.0)
        psi, g1, g2 = self._heading(th, q)
        return Reference(p, v, a, j, s, self.psi0 + psi, g1 * t1, g2 * t1 ** 2 + g1 * t2)

    # -- the tangent heading ---------------------------------------------
    @staticmethod
    def _angle_rates(q) -> tuple[float, float, float]:
        """The direction angle of ``(x', y')`` (q's first derivative in the
        plane), wrapped, and its first two theta-derivatives."""
        _, (x1, y1, _), (x2, y2, _), (x3, y3, _), _ = q
        D = x1 * x1 + y1 * y1
        N = x1 * y2 - y1 * x2
        N1 = x1 * y3 - y1 * x3
        D1 = 2.0 * (x1 * x2 + y1 * y2)
        return math.atan2(y1, x1), N / D, (N1 * D - N * D1) / (D * D)

    def _tangent_table(self) -> None:
        """The unwrapped direction angle over one lap (relative to theta = 0),
        only to choose atan2's branch, and its net turn per lap."""
        grid = np.linspace(0.0, TWO_PI, _TABLE_N + 1)
        ang = np.unwrap([self._angle_rates(self._local(float(x)))[0] for x in grid])
        self._a0 = float(ang[0])
        self._grid, self._table = grid, ang - ang[0]
        self._net = TWO_PI * round(float(self._table[-1]) / TWO_PI)

    def _heading(self, th: float, q) -> tuple[float, float, float]:
        """The heading's turn from the start, unwrapped, and its first two
        theta-derivatives."""
        ang, g1, g2 = self._angle_rates(q)
        k = math.floor(th / TWO_PI)
        approx = float(np.interp(th - k * TWO_PI, self._grid, self._table)) + k * self._net
        rel = ang - self._a0
        rel += TWO_PI * round((approx - rel) / TWO_PI)
        return rel, g1, g2

    # -- per shape ----------------------------------------------------------
    def _local(self, th: float):
        raise NotImplementedError

    def _fastest(self) -> float:
        raise NotImplementedError


class Circle(_Shape):
    """A circle of ``radius`` through ``start`` (module docstring)."""

    def __init__(self, start, radius: float, start_angle_deg: float = -90.0, direction: str = "ccw", **kw):
        if not radius > 0:
            raise ValueError(f"trajectory.radius must be > 0, got {radius!r}")
        if direction not in ("ccw", "cw"):
            raise ValueError(f"trajectory.direction must be ccw or cw, got {direction!r}")
        self.radius = float(radius)
        self.phi0 = math.radians(float(start_angle_deg))
        self.sigma = 1.0 if direction == "ccw" else -1.0
        super().__init__(start, **kw)
        e1, e2 = self._E[:, 0], self._E[:, 1]
        self.centre = self.p0 - self.radius * (math.cos(self.phi0) * e1 + math.sin(self.phi0) * e2)

    @classmethod
    def from_config(cls, tr) -> "Circle":
        return cls(tr.start, tr.radius, tr.start_angle_deg, tr.direction, plane=tr.plane,
                   peak_speed=tr.peak_speed, laps=tr.laps, at=tr.at, ramp=tr.ramp, yaw_mode=tr.yaw_mode)

    def _fastest(self) -> float:
        return self.radius

    def _local(self, th: float):
        R, sg, phi = self.radius, self.sigma, self.phi0 + self.sigma * th
        s, c = math.sin(phi), math.cos(phi)
        sn, cs = (s, c, -s, -c, s), (c, -s, -c, s, c)       # d^k sin(phi), d^k cos(phi) by phi
        out = [(R * (c - math.cos(self.phi0)), R * (s - math.sin(self.phi0)), 0.0)]
        for k in range(1, 5):
            f = R * sg ** k
            out.append((f * cs[k], f * sn[k], 0.0))
        return out


class Helix(Circle):
    """The circle, rising ``rise_per_lap`` m per lap along the axis the plane
    leaves out (module docstring); it ends ``laps * rise_per_lap`` from start."""

    def __init__(self, start, radius: float, rise_per_lap: float, start_angle_deg: float = -90.0,
                 direction: str = "ccw", **kw):
        self.h = float(rise_per_lap) / TWO_PI               # m per rad of theta
        super().__init__(start, radius, start_angle_deg, direction, **kw)

    @classmethod
    def from_config(cls, tr) -> "Helix":
        return cls(tr.start, tr.radius, tr.rise_per_lap, tr.start_angle_deg, tr.direction, plane=tr.plane,
                   peak_speed=tr.peak_speed, laps=tr.laps, at=tr.at, ramp=tr.ramp, yaw_mode=tr.yaw_mode)

    def _fastest(self) -> float:
        return math.hypot(self.radius, self.h)

    def _local(self, th: float):
        out = super()._local(th)
        out[0] = (out[0][0], out[0][1], self.h * th)
        out[1] = (out[1][0], out[1][1], self.h)
        return out


class Lemniscate(_Shape):
    """Gerono's figure-eight centred on ``start``, half-widths ``a`` along
    ``e1`` and ``b`` along ``e2`` (module docstring)."""

    def __init__(self, start, a: float, b: float, **kw):
        if not (a > 0 and b > 0):
            raise ValueError(f"trajectory.a and trajectory.b must be > 0, got {a!r}, {b!r}")
        self.a, self.b = float(a), float(b)
        super().__init__(start, **kw)
        self.centre = self.p0.copy()

    @classmethod
    def from_config(cls, tr) -> "Lemniscate":
        return cls(tr.start, tr.a, tr.b, plane=tr.plane, peak_speed=tr.peak_speed, laps=tr.laps,
                   at=tr.at, ramp=tr.ramp, yaw_mode=tr.yaw_mode)

    def _fastest(self) -> float:
        return math.hypot(self.a, 2.0 * self.b)             # at the centre, theta = 0, pi

    def _local(self, th: float):
        s1, s2 = _cyc(th), _cyc(2.0 * th)
        return [(self.a * s1[k], self.b * 2.0 ** k * s2[k], 0.0) for k in range(5)]
