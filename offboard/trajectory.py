"""Reference trajectories: position and its derivatives up to snap, and yaw
with its first two derivatives, as functions of the pose's time.

Every kind is an object with the same interface:

- ``sample(t) -> Reference`` (pure: time comes in as an argument, the time
  stamp of the pose being answered, never from a clock);
- ``duration``: when its motion ends, s (``math.inf`` for one that goes on,
  like the weave's circuits);
- ``start_pose``: (x, y, z, yaw), the pose both processes start from;
- ``segments(t_end)``: its own named pieces up to ``t_end``, for reports;
- optionally ``position(t) -> (p_w, psi)``: ``sample(t)``'s position and yaw
  alone, bit for bit, cheaper (the reports' error series, over every logged
  tick: ``tools.report.reference_at``);
- ``continuous``: False for the kinds that jump by design (``step``,
  ``side_steps``: the paper's Figs. 2, 3), which are exempt from continuity
  and envelope checks.

The registry is :mod:`offboard.kinds` (``KINDS``: ``trajectory.kind`` to its
class, each built by ``from_config(cfg.trajectory)``); the kind's keys and
their validation are in configs/schema.py (``TRAJECTORY_KINDS``), their
defaults in defaults.yaml.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_dialect.frames import wrap_pi

_ZERO = np.zeros(3)


@dataclass(frozen=True)
class Reference:
    """The desired flat output at one instant (world ENU, SI)."""

    p_w: np.ndarray
    v_w: np.ndarray
    a_w: np.ndarray
    j_w: np.ndarray
    s_w: np.ndarray
    psi: float
    psi_dot: float
    psi_ddot: float

    def __init__(self, p_w, v_w, a_w, j_w, s_w, psi, psi_dot, psi_ddot):
        # the fields stored straight in the instance's dict: the generated __init__ of a frozen
        # dataclass sets each through object.__setattr__, 2.3 us a reference against 1.0
        # (tests/test_trajectory.py checks this one against the fields)
        d = self.__dict__
        d["p_w"], d["v_w"], d["a_w"], d["j_w"], d["s_w"] = p_w, v_w, a_w, j_w, s_w
        d["psi"], d["psi_dot"], d["psi_ddot"] = psi, psi_dot, psi_ddot

    @classmethod
    def of_floats(cls, p_w, v_w, a_w, j_w, s_w, psi: float, psi_dot: float, psi_ddot: float) -> "Reference":
        """A reference from its vectors as tuples of Python floats, by a kind that
        computes them so (:meth:`Weave.sample`): they are its :meth:`floats`, and
        each array field is made from them (``np.array``) when first read. The
        ground's ``fl`` path reads only the floats: five small arrays a pose fewer."""
        ref = cls.__new__(cls)
        d = ref.__dict__
        d["psi"], d["psi_dot"], d["psi_ddot"] = psi, psi_dot, psi_ddot
        d["_floats"] = (p_w, v_w, a_w, j_w, s_w)
        return ref

    def __getattr__(self, name: str):
        # reached only for a name not in the instance's dict: an array field of an of_floats
        # reference not read yet, made now from its floats and kept
        i = _ARRAY_FIELDS.get(name)
        f = self.__dict__.get("_floats")
        if i is None or f is None:
            raise AttributeError(f"'{type(self).__name__}' object has no attribute '{name}'")
        arr = self.__dict__[name] = np.array(f[i])
        return arr

    def floats(self) -> tuple:
        """``(p_w, v_w, a_w, j_w, s_w)`` as sequences of Python floats, their
        values: made once per reference from the arrays (``tolist``), or those
        an :meth:`of_floats` reference was made from. For the ground's per-pose
        arithmetic in floats (``feedforward.snap_ff_floats``, the logged
        reference); read-only."""
        f = self.__dict__.get("_floats")
        if f is None:
            f = self.__dict__["_floats"] = (self.p_w.tolist(), self.v_w.tolist(), self.a_w.tolist(),
                                            self.j_w.tolist(), self.s_w.tolist())
        return f


_ARRAY_FIELDS = {"p_w": 0, "v_w": 1, "a_w": 2, "j_w": 3, "s_w": 4}      # Reference.floats()'s order


@dataclass(frozen=True)
class Segment:
    """A named piece of a trajectory, ``[t_start, t_end)`` in s."""

    name: str
    t_start: float
    t_end: float


class Hover:
    """Hold ``start`` = (x, y, z, yaw)."""

    continuous = True
    duration = 0.0

    def __init__(self, start):
        self.start_pose = tuple(float(x) for x in start)
        self._ref = Reference(np.array(start[:3], float), _ZERO, _ZERO, _ZERO, _ZERO,
                              float(start[3]), 0.0, 0.0)

    @classmethod
    def from_config(cls, tr) -> "Hover":
        return cls(tr.start)

    def segments(self, t_end: float) -> list[Segment]:
        return [Segment("hover", 0.0, t_end)]

    def sample(self, t: float) -> Reference:
        return self._ref


class Step:
    """A step from ``start`` to ``target`` (x, y, z, yaw) at time ``at``.

    The yaw target is taken the short way round: the reference jumps to
    ``start_yaw + wrap(target_yaw - start_yaw)``. All derivatives are zero:
    the step is felt through the position and yaw errors alone, as in the
    paper's Fig. 2.
    """

    continuous = False

    def __init__(self, start, target, at: float):
        self.start_pose = tuple(float(x) for x in start)
        psi0 = float(start[3])
        psi1 = psi0 + wrap_pi(float(target[3]) - psi0)
        self._before = Reference(np.array(start[:3], float), _ZERO, _ZERO, _ZERO, _ZERO, psi0, 0.0, 0.0)
        self._after = Reference(np.array(target[:3], float), _ZERO, _ZERO, _ZERO, _ZERO, psi1, 0.0, 0.0)
        self.at = float(at)

    @classmethod
    def from_config(cls, tr) -> "Step":
        return cls(tr.start, tr.target, tr.at)

    @property
    def duration(self) -> float:
        return self.at

    def segments(self, t_end: float) -> list[Segment]:
        return [Segment("before the step", 0.0, min(self.at, t_end)), Segment("after the step", self.at, t_end)]

    def sample(self, t: float) -> Reference:
        return self._after if t >= self.at else self._before


class SideSteps:
    """``count`` steps alternating between ``start`` and ``target``, the first at
    ``at``, one every ``period`` seconds (the paper's ten 3 m sideways steps)."""

    continuous = False

    def __init__(self, start, target, at: float, count: int, period: float):
        self.start_pose = tuple(float(x) for x in start)
        self._a = Step(start, target, 0.0)
        self.at = float(at)
        self.count = int(count)
        self.period = float(period)

    @classmethod
    def from_config(cls, tr) -> "SideSteps":
        return cls(tr.start, tr.target, tr.at, tr.count, tr.period)

    @property
    def duration(self) -> float:
        return self.at + (self.count - 1) * self.period

    def segments(self, t_end: float) -> list[Segment]:
        out = [Segment("before the steps", 0.0, min(self.at, t_end))]
        for k in range(self.count):
            t0 = self.at + k * self.period
            if t0 >= t_end:
                break
            t1 = t_end if k == self.count - 1 else min(t0 + self.period, t_end)
            out.append(Segment(f"step {k + 1}", t0, t1))
        return out

    def steps_before(self, t: float) -> int:
        """How many steps have happened by time ``t``."""
        if t < self.at:
            return 0
        return min(self.count, int((t - self.at) // self.period) + 1)

    def sample(self, t: float) -> Reference:
        n = self.steps_before(t)
        return self._a._after if n % 2 == 1 else self._a._before


def _ramp(t: float, t0: float, T: float) -> tuple[float, float, float, float, float]:
    """A smooth start: ``(s, s', s'', s''', s'''')`` of the integral ``s`` of a
    septic smoothstep rate ``r(t)`` that rises from 0 at ``t0`` to 1 at ``t0 + T``
    (zero rate derivatives up to the third at both ends, so snap is continuous).
    Returns the warped time ``s(t)`` and its derivatives."""
    if t <= t0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    if t >= t0 + T:
        # the integral of r over the ramp is T/2
        return t - t0 - T / 2.0, 1.0, 0.0, 0.0, 0.0
    x = (t - t0) / T
    # r(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7 (septic smoothstep), s = T * integral r dx
    r = x ** 4 * (35 - 84 * x + 70 * x * x - 20 * x ** 3)
    r1 = x ** 3 * (140 - 420 * x + 420 * x * x - 140 * x ** 3) / T
    r2 = x * x * (420 - 1680 * x + 2100 * x * x - 840 * x ** 3) / T ** 2
    r3 = x * (840 - 5040 * x + 8400 * x * x - 4200 * x ** 3) / T ** 3
    s = T * x ** 5 * (7 - 14 * x + 10 * x * x - 2.5 * x ** 3)
    return s, r, r1, r2, r3


class Weave:
    """The paper's 3D weave: ``p(t) = c + (1.4 sin 1.2 tau, 0.8 sin 2.4 tau,
    0.25 sin 3.6 tau)`` m (peak speed 2.7 m/s, peak acceleration 5.5 m/s^2;
    one circuit is 2 pi / 1.2 = 5.24 s of ``tau``), entered smoothly from hover
    at ``c``: ``tau`` is the time warped by :func:`_ramp` from ``at`` over
    ``ramp`` seconds, so position through snap are continuous. Yaw holds."""

    AMP = np.array([1.4, 0.8, 0.25])
    FREQ = np.array([1.2, 2.4, 3.6])
    CIRCUIT_S = 2.0 * math.pi / 1.2
    continuous = True
    duration = math.inf                    # circuits go on until the flight ends

    def __init__(self, start, at: float, ramp: float = 2.0):
        self.start_pose = tuple(float(x) for x in start)
        self.c = np.array(start[:3], float)
        self._c = self.c.tolist()
        A, w = self.AMP, self.FREQ
        self._A = A.tolist()
        self._w = w.tolist()
        # the vector form's coefficients, computed by numpy as it computes them (its w ** 4
        # is not Python's: 2.0735999999999994 against 2.0736)
        self._k = [x.tolist() for x in (A * w, -A * w ** 2, -A * w ** 3, A * w ** 4)]
        self.psi = float(start[3])
        self.at = float(at)
        self.ramp = float(ramp)

    @classmethod
    def from_config(cls, tr) -> "Weave":
        return cls(tr.start, tr.at, tr.ramp)

    def segments(self, t_end: float) -> list[Segment]:
        """Hover, then circuit 1 (the entry ramp and the rest of the first
        circuit of ``tau``), circuit 2, ...: circuit k ends where ``tau = k C``,
        at ``t = at + ramp / 2 + k C``; the last one ends with the flight."""
        out = [Segment("hover", 0.0, min(self.at, t_end))]
        k, t0 = 1, self.at
        while t0 < t_end:
            t1 = min(self.at + self.ramp / 2.0 + k * self.CIRCUIT_S, t_end)
            out.append(Segment(f"circuit {k}", t0, t1))
            k, t0 = k + 1, t1
        return out

    def tau(self, t: float) -> float:
        return _ramp(t, self.at, self.ramp)[0]

    def position(self, t: float) -> tuple[np.ndarray, float]:
        """``sample(t)``'s position and yaw alone, by the same operations
        (bit for bit), without the derivatives: the reports' error series, a
        tenth of ``sample``'s cost (tests/test_trajectory.py binds the two)."""
        return self.c + self.AMP * np.sin(self.FREQ * _ramp(t, self.at, self.ramp)[0]), self.psi

    def sample(self, t: float) -> Reference:
        """The chain rule through the warp ``tau = s(t)``: d/dt = s' d/dtau.

        Per axis in floats, with the sines, cosines and coefficients from the
        same numpy calls: the same IEEE operations in the same order as the
        vector form :meth:`sample_vector` (``(A * w) * cos``, ``(-A * w ** 2) *
        sin``, ...), so bit for bit the same reference (tests/test_trajectory.py
        binds the two), at a third of the cost of its twenty small-array
        operations per pose (8.6 against 26.6 us, measured in process)."""
        s, s1, s2, s3, s4 = _ramp(t, self.at, self.ramp)
        w0, w1, w2 = self._w
        ph = np.array((w0 * s, w1 * s, w2 * s))          # FREQ * s, without numpy's scalar handling
        n0, n1, n2 = np.sin(ph).tolist()
        c0, c1, c2 = np.cos(ph).tolist()
        s1_2, s1_3, s1_4 = s1 ** 2, s1 ** 3, s1 ** 4
        e4 = 3 * s2 ** 2 + 4 * s1 * s3             # the same in every axis
        (k10, k11, k12), (k20, k21, k22), (k30, k31, k32), (k40, k41, k42) = self._k
        # d/dtau, d2/dtau2, d3/dtau3, d4/dtau4 of each axis (A w cos, -A w^2 sin, -A w^3 cos, A w^4 sin)
        dx1, dy1, dz1 = k10 * c0, k11 * c1, k12 * c2
        dx2, dy2, dz2 = k20 * n0, k21 * n1, k22 * n2
        dx3, dy3, dz3 = k30 * c0, k31 * c1, k32 * c2
        dx4, dy4, dz4 = k40 * n0, k41 * n1, k42 * n2
        (cx, cy, cz), (ax, ay, az) = self._c, self._A
        p = (cx + ax * n0, cy + ay * n1, cz + az * n2)
        v = (dx1 * s1, dy1 * s1, dz1 * s1)
        a = (dx2 * s1_2 + dx1 * s2, dy2 * s1_2 + dy1 * s2, dz2 * s1_2 + dz1 * s2)
        j = (dx3 * s1_3 + 3 * dx2 * s1 * s2 + dx1 * s3, dy3 * s1_3 + 3 * dy2 * s1 * s2 + dy1 * s3,
             dz3 * s1_3 + 3 * dz2 * s1 * s2 + dz1 * s3)
        q = (dx4 * s1_4 + 6 * dx3 * s1_2 * s2 + dx2 * e4 + dx1 * s4,
             dy4 * s1_4 + 6 * dy3 * s1_2 * s2 + dy2 * e4 + dy1 * s4,
             dz4 * s1_4 + 6 * dz3 * s1_2 * s2 + dz2 * e4 + dz1 * s4)
        return Reference.of_floats(p, v, a, j, q, self.psi, 0.0, 0.0)     # its arrays made if read

    def sample_vector(self, t: float) -> Reference:
        """:meth:`sample` in its vector form, the reference its tests compare with."""
        s, s1, s2, s3, s4 = _ramp(t, self.at, self.ramp)
        A, w = self.AMP, self.FREQ
        ph = w * s
        sn, cs = np.sin(ph), np.cos(ph)
        d1 = A * w * cs                        # d/dtau
        d2 = -A * w ** 2 * sn
        d3 = -A * w ** 3 * cs
        d4 = A * w ** 4 * sn
        p = self.c + A * sn
        v = d1 * s1
        a = d2 * s1 ** 2 + d1 * s2
        j = d3 * s1 ** 3 + 3 * d2 * s1 * s2 + d1 * s3
        sn4 = d4 * s1 ** 4 + 6 * d3 * s1 ** 2 * s2 + d2 * (3 * s2 ** 2 + 4 * s1 * s3) + d1 * s4
        return Reference(p, v, a, j, sn4, self.psi, 0.0, 0.0)


class YawInPlace:
    """Hover at ``start`` while yawing at ``rate`` (rad/s) for ``turns``
    revolutions, rate ramped up and down smoothly over ``ramp`` seconds
    (the paper: 120 deg/s for 4 revolutions)."""

    continuous = True

    def __init__(self, start, at: float, rate: float, turns: float, ramp: float = 1.0):
        self.start_pose = tuple(float(x) for x in start)
        self.p = np.array(start[:3], float)
        self.psi0 = float(start[3])
        self.at = float(at)
        self.rate = float(rate)
        self.ramp = float(ramp)
        total = 2.0 * math.pi * float(turns) / abs(self.rate)   # tau-time at full rate
        self.stop = self.at + total            # where the slow-down ramp begins (in t)

    @classmethod
    def from_config(cls, tr) -> "YawInPlace":
        return cls(tr.start, tr.at, math.radians(tr.yaw_rate_deg_s), tr.turns, tr.ramp)

    @property
    def duration(self) -> float:
        return self.stop + self.ramp

    def segments(self, t_end: float) -> list[Segment]:
        end = min(self.duration, t_end)
        out = [Segment("hover", 0.0, min(self.at, t_end)), Segment("yaw", self.at, end)]
        if end < t_end:
            out.append(Segment("hover after", end, t_end))
        return [s for s in out if s.t_start < s.t_end]

    def sample(self, t: float) -> Reference:
        s_up, r_up, r1_up, _, _ = _ramp(t, self.at, self.ramp)
        s_dn, r_dn, r1_dn, _, _ = _ramp(t, self.stop, self.ramp)
        tau = s_up - s_dn                      # rate rises to 1, then falls back to 0
        psi = self.psi0 + self.rate * tau
        psi_dot = self.rate * (r_up - r_dn)
        psi_ddot = self.rate * (r1_up - r1_dn)
        return Reference(self.p, _ZERO, _ZERO, _ZERO, _ZERO, psi, psi_dot, psi_ddot)
