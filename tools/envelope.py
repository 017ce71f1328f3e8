"""The envelope of a planned reference: what flying it asks of the vehicle,
against the ``planning`` limits and the rotors' range, before it is flown.

``check(traj, cfg)`` samples the reference over its duration and maps every
sample through the flat map of the paper's model (``offboard/flatness.py``:
eqs. ``acc``, ``jerk``, ``snap``, ``uddot``, ``accxy``) to the thrust, the
tilt, the body rates and the body angular acceleration that fly it exactly;
on the rotor plant it also allocates ``(u, alpha_b, omega_b)`` to the four
rotors with the onboard mixer's own allocation (``vehicle_sil.dynamics.Mixer``)
and compares each rotor's thrust with the mixer's range ``[0, k_f w_max^2]``.
Every peak comes with its time and the segment it falls in.

This is an open-loop feasibility check of the reference alone: the feedback
that corrects tracking errors needs room on top of it, which is why the
``planning`` limits sit inside the law's guards (``configs/defaults.yaml``).
The reference is sampled every ``dt`` (a peak between samples is missed by at
most what the quantity changes over ``dt / 2``).

Discontinuous references (``step``, ``side_steps``) have no flat map: their
derivatives are zero between jumps and undefined at them, by design (the
paper's R1 and R2 are felt through the errors alone). The caller says so with
``exempt=True`` (the trajectory classes carry no such flag, and
``offboard/trajectory.py`` decides nothing here); the envelope then says
"exempt (discontinuous by design)" and has no violations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard import flatness
from vehicle_sil.dynamics import Mixer

EXEMPT = "exempt (discontinuous by design)"
_AXES = ("body x", "body y", "body z")


@dataclass(frozen=True)
class Peak:
    """One row of the envelope: the extreme of ``quantity`` over the plan.

    ``value`` is the largest value (the least, for a floor: ``lower``); a
    non-finite value (a singular flat map: zero thrust, body z horizontal) is
    kept as ``inf`` with ``detail`` "singular" and counts as a violation. ``limit`` and ``limit_key``
    are ``None`` for a quantity reported without a limit (speed, acceleration,
    jerk, snap: the planner's own business). ``detail`` names the axis or the
    rotor the peak is on."""

    quantity: str
    unit: str
    value: float
    limit: float | None
    limit_key: str | None
    t: float
    segment: str | None
    lower: bool = False
    detail: str = ""

    @property
    def violated(self) -> bool:
        if self.limit is None:
            return False
        if not math.isfinite(self.value):
            return True
        return self.value < self.limit if self.lower else self.value > self.limit

    def line(self) -> str:
        """``tilt 52.3 deg > planning.tilt_max_deg 45 at t = 3.21 s (leg 2)``."""
        what = f"{self.quantity} ({self.detail})" if self.detail else self.quantity
        op = "<" if self.lower else ">"
        seg = f" ({self.segment})" if self.segment else ""
        lim = "" if self.limit is None else f" {op} {self.limit_key} {self.limit:.4g}"
        return f"{what} {_num(self.value)} {self.unit}{lim} at t = {self.t:.2f} s{seg}"


@dataclass(frozen=True)
class Envelope:
    """The peaks of one plan (:func:`check`), or an exempt plan's verdict."""

    peaks: tuple[Peak, ...]
    t_start: float
    t_end: float
    dt: float
    exempt: bool = False
    samples: int = 0

    def violations(self) -> list[Peak]:
        """The peaks beyond their limits, earliest peak first (ties in table order)."""
        bad = [p for p in self.peaks if p.violated]
        return sorted(bad, key=lambda p: p.t)

    @property
    def ok(self) -> bool:
        return not self.violations()

    def error_line(self) -> str | None:
        """One line for the first violation (:meth:`violations`), or ``None``
        when nothing breaks its limit (and for an exempt plan)."""
        bad = self.violations()
        return bad[0].line() if bad else None

    def table(self) -> str:
        """The envelope as a text table: quantity, peak, limit, at t, in segment."""
        if self.exempt:
            return f"envelope: {EXEMPT}"
        head = (f"envelope over t = {self.t_start:.2f} .. {self.t_end:.2f} s, sampled every "
                f"{self.dt * 1e3:g} ms ({self.samples} samples)")
        rows = [("quantity", "peak", "limit", "at t", "in segment", "")]
        for p in self.peaks:
            what = f"{p.quantity} ({p.detail})" if p.detail else p.quantity
            if p.limit is None:
                lim = "-"
            else:
                lim = f"{'>=' if p.lower else '<='} {p.limit:.4g} ({p.limit_key})"
            rows.append((what, f"{_num(p.value)} {p.unit}", lim, f"{p.t:.2f} s", p.segment or "-",
                         "OVER" if p.violated else ""))
        w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = [head] + ["  ".join(c.ljust(w[i]) if i != 1 else c.rjust(w[i])
                                    for i, c in enumerate(r)).rstrip() for r in rows]
        bad = self.violations()
        lines.append(f"{len(bad)} over: {bad[0].line()}" if bad else "within every limit")
        return "\n".join(lines)


def _num(v: float) -> str:
    if not math.isfinite(v):
        return str(v)
    a = abs(v)
    return f"{v:.0f}" if a >= 100.0 else f"{v:.1f}" if a >= 10.0 else f"{v:.2f}"


def _segments(traj, t_end: float):
    """A trajectory kind's segments up to ``t_end`` (``segments(t_end)``, the
    interface of :mod:`offboard.trajectory`), or a plan's own tuple."""
    segs = getattr(traj, "segments", None)
    return segs(t_end) if callable(segs) else segs


def interval(traj, cfg) -> tuple[float, float]:
    """``(t_start, t_end)`` a trajectory is checked over: for a trajectory kind
    (offboard.kinds: what a scenario flies), the whole flight, 0 to
    ``cfg.duration``; for a bare plan, its own ``t0`` (else its first
    segment's start, else 0) to its ``t_end`` (else ``t_start + duration``),
    or, for a reference that runs for ever, 0 to ``cfg.duration``."""
    if callable(getattr(traj, "segments", None)):
        return 0.0, float(cfg.duration)
    segs = getattr(traj, "segments", None)
    t0 = getattr(traj, "t0", None)
    if t0 is None:
        t0 = segs[0].t_start if segs else 0.0
    t1 = getattr(traj, "t_end", None)
    if t1 is None:
        dur = getattr(traj, "duration", None)
        t1 = float(t0) + float(dur) if dur is not None else float(cfg.duration)
    return float(t0), float(t1)


def rotor_thrusts(mixer: Mixer, u: np.ndarray, alpha_b: np.ndarray, omega_b: np.ndarray) -> np.ndarray:
    """Per-rotor thrust (n, 4), N, the mixer's allocation before it saturates:
    ``T = m u``, ``tau = J alpha + omega x J omega``, ``f = A^-1 (T, tau)``
    (``Mixer.thrusts``' own ``M``, ``J``, ``mass``; inside ``[0, f_max]`` it is
    what the mixer commands, beyond it what the plan would need)."""
    J = np.asarray(mixer.J, float)
    w = np.asarray(omega_b, float)
    tau = J * np.asarray(alpha_b, float) + np.cross(w, J * w)
    wrench = np.column_stack([mixer.mass * np.asarray(u, float), tau])
    return wrench @ np.asarray(mixer.M, float).T


def _rowwise(a: np.ndarray, pick) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``a`` (n, k): the value ``pick`` (argmax or argmin) chooses and
    its column; a row with a non-finite entry gives NaN (a violation)."""
    ok = np.isfinite(a).all(axis=1)
    safe = np.where(np.isfinite(a), a, 0.0)
    idx = pick(safe, axis=1)
    val = np.take_along_axis(safe, idx[:, None], axis=1)[:, 0]
    return np.where(ok, val, np.nan), idx


def _segment_of(segs, t: float) -> str | None:
    if not segs:
        return None
    for s in segs:
        if s.t_start <= t < s.t_end:
            return s.name
    last = segs[-1]
    return last.name if t == last.t_end else None


def check(traj, cfg, dt: float = 0.002, *, exempt: bool = False,
          t_start: float | None = None, t_end: float | None = None,
          convention: str | None = None) -> Envelope:
    """The envelope of ``traj`` for the vehicle and limits of ``cfg``.

    Parameters
    ----------
    traj
        Anything with ``sample(t) -> Reference``; optionally ``t0``, ``t_end``
        or ``duration`` (the span checked, :func:`interval`) and ``segments``
        (items with ``name``, ``t_start``, ``t_end``: where each peak falls).
    cfg : Config
        ``control.gravity``, ``planning`` (the limits), ``plant`` (``"rotors"``
        adds the per-rotor check on ``vehicle``), ``controller`` (the heading
        convention, below), ``duration`` (the span of an endless reference).
    dt : float
        Sampling step, s (> 0); the samples include both ends.
    exempt : bool
        The caller's word that the reference is discontinuous by design
        (``step``, ``side_steps``): nothing is sampled, and the envelope says
        so (:data:`EXEMPT`) with no violations.
    t_start, t_end : float, optional
        Override the span checked.
    convention : "zxy" or "zyx", optional
        The heading construction of the attitude (``offboard/flatness.py``);
        default the one the controller flies: ``"zyx"`` for ``fl`` (its yaw is
        ``atan2(R10, R00)``), ``"zxy"`` for the cascades. Only the per-axis
        rates and accelerations and the rotor check depend on it.
    """
    if not (isinstance(dt, (int, float)) and dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    t0, t1 = interval(traj, cfg)
    t0 = t0 if t_start is None else float(t_start)
    t1 = t1 if t_end is None else float(t_end)
    if exempt:
        return Envelope((), t0, t1, float(dt), exempt=True)
    if not t1 > t0:
        raise ValueError(f"nothing to check: t_end {t1:g} s is not after t_start {t0:g} s")
    if convention is None:
        convention = "zyx" if cfg.controller == "fl" else "zxy"
    n = int(math.ceil((t1 - t0) / dt - 1e-9)) + 1        # both ends, spacing at most dt
    ts = np.linspace(t0, t1, n)
    refs = [traj.sample(float(t)) for t in ts]
    F = flatness.flat_state(refs, cfg.control.gravity, convention=convention)
    r = flatness.reference_arrays(refs)
    segs = _segments(traj, t1)
    pl = cfg.planning
    peaks: list[Peak] = []

    def add(quantity, unit, values, limit=None, key=None, lower=False, details=None):
        v = np.asarray(values, float)
        bad = ~np.isfinite(v)
        if bad.any():                                          # the flat map is singular there
            i = int(np.argmax(bad))
            val, detail = math.inf, "singular"
        else:
            i = int(np.argmin(v) if lower else np.argmax(v))
            val, detail = float(v[i]), details[i] if details is not None else ""
        t = float(ts[i])
        peaks.append(Peak(quantity, unit, val, limit, key, t, _segment_of(segs, t), lower, detail))

    for name, k, unit in (("speed", "v_w", "m/s"), ("acceleration", "a_w", "m/s^2"),
                          ("jerk", "j_w", "m/s^3"), ("snap", "s_w", "m/s^4")):
        add(name, unit, np.linalg.norm(r[k], axis=1))
    add("thrust max", "m/s^2", F.u, pl.u_max, "planning.u_max")
    add("thrust min", "m/s^2", F.u, pl.u_min, "planning.u_min", lower=True)
    add("tilt", "deg", F.tilt_deg, pl.tilt_max_deg, "planning.tilt_max_deg")
    for name, arr, lim, key, unit in (("body rate", F.omega_b, pl.omega_max, "planning.omega_max", "rad/s"),
                                      ("angular acceleration", F.alpha_b, pl.alpha_max, "planning.alpha_max",
                                       "rad/s^2")):
        val, axis = _rowwise(np.abs(arr), np.argmax)          # per-axis, as the guards are
        add(name, unit, val, lim, key, details=[_AXES[j] for j in axis])
    if cfg.plant == "rotors":
        mixer = Mixer(cfg.vehicle)
        f = rotor_thrusts(mixer, F.u, F.alpha_b, F.omega_b)
        val, j = _rowwise(f, np.argmax)
        add("rotor thrust max", "N", val, mixer.f_max, "mixer f_max",
            details=[f"rotor {i}" for i in j])
        val, j = _rowwise(f, np.argmin)
        add("rotor thrust min", "N", val, 0.0, "mixer f_min", lower=True, details=[f"rotor {i}" for i in j])
    return Envelope(tuple(peaks), t0, t1, float(dt), samples=n)
