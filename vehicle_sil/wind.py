"""External disturbances on the vehicle: the wind/disturbance input slot of the
plant.

A disturbance is an object with ``force_w(t, p_w, v_w, R_wb) -> (fx, fy, fz)``
in newtons, world ENU (x east, y north, z up), evaluated by the vehicle process
once per law period (2 ms) and held over it. ``p_w``, ``v_w`` are the vehicle's
position (m) and velocity (m/s), 3 floats each; ``R_wb`` is the row-major
9-tuple rotating body FLU vectors into the world (body z is the thrust axis).

:class:`NoWind` is the zero disturbance. ``make_disturbance(cfg)`` builds the
run's disturbance from the configuration's ``wind`` section
(``configs/defaults.yaml`` holds every default, with units and sources):
:class:`NoWind` for ``wind.model: none``, else a :class:`WindDisturbance` of
the ``wind.fans`` list. The shipped default is the paper's lab (section
"Learned Acceleration Error Model": two industrial fans blowing across the
flight volume, a cardboard plate on the vehicle to amplify the wind):

1. Mean wind, a :class:`FanField`: a sum of :class:`FanJet` cones. A fan at
   ``c`` blowing along the unit axis ``n`` with exit speed ``V0`` and exit
   radius ``r0`` gives, at a point ``p`` with axial distance ``s = (p - c) . n``
   and radial distance ``r = |(p - c) - s n|``, a speed ``V(s, r)`` along ``n``
   for ``s >= 0`` and nothing behind the fan (``s < 0``). The radius grows
   linearly along the axis, ``R(s) = r0 + s tan(spread)``, and the speed decays
   exponentially along it, with one of two lateral profiles:

   - ``gaussian`` (the shipped lab)::

         V(s, r) = V0 exp(-s / L_axial) exp(-(r / R(s))^2)

     ``R(s)`` the 1/e radius. Smooth on the axis (no gradient kink there for a
     learned model's derivatives to trip on); the measured shape of round-jet
     velocity profiles.
   - ``cone``, the authors' public fan model (A. Spitzer, ``python_utils``,
     ``WindModel.velocity``: github.com/alspitz/python_utils, ``wind.py`` at
     commit d89a59c706d743958654daa2c78e8b83c4870637; the same file is in
     KevinHuang8/DATT, ``python_utils/wind.py``)::

         V(s, r) = V0 exp(-s / L_axial) exp(-max(0, r - R(s)) / L_lateral)

     flat inside ``R(s)`` (there ``R`` is the core's radius), decaying
     exponentially outside it; continuous at ``R(s)``, with a kink there and a
     flat top. The authors write rates: their ``decay_long`` is
     ``1 / L_axial``, ``decay_lat`` is ``1 / L_lateral``, ``radius`` is ``r0``,
     ``vmax`` is ``V0``, ``coneslope = tan(dispangle)`` is ``tan(spread)``
     (their defaults: ``decay_lat`` 4 1/m, ``decay_long`` 0.3 1/m,
     ``dispangle`` 15 deg). They write the two exponentials as a product; we
     sum the exponents (the same to rounding).

   Fans superpose linearly (a simplification: the jets' momenta, not speeds,
   add where they overlap). A ``wind.fans`` entry gives one fan
   (:func:`fans_from_config`): ``position`` (m, relative to ``wind.centre``)
   is ``c - centre``, ``axis`` is ``n``, ``exit_speed`` ``V0``,
   ``core_radius`` ``r0``, ``spread_deg`` the spread, ``axial_decay``
   ``L_axial``, ``lateral_decay`` ``L_lateral`` (``cone`` only), ``profile``
   the profile.
2. Turbulence on top, Dryden (:class:`Dryden3`; MIL-HDBK-1797, isotropic
   scales ``L_u = 2 L_v = 2 L_w``), in the frame of the mean flow (``n`` the
   fans' mean axis, world +x in the shipped lab): the longitudinal component first-order,
   ``H_u ~ 1 / (1 + T s)``, the two transverse ones second-order,
   ``H_v ~ (1 + sqrt(3) T s) / (1 + T s)^2``, with ``T = L_u / V`` the
   correlation time, each discretised exactly for the step ``dt`` and scaled
   to unit variance whatever ``dt``::

       u_turb = sigma(p) (eta_u n + eta_v e1 + eta_w e2),   sigma(p) = max(frac |wind(p)|, floor)

   so every component has variance ``sigma^2``; the longitudinal
   autocorrelation is ``exp(-lag / T)``, the transverse ``(1 - lag / (2T))
   exp(-lag / T)`` (half the low-frequency power, the rest at higher
   frequency). ``turb_form = first_order`` keeps the simpler first-order
   Gauss-Markov process on every world axis (:class:`GaussMarkov3`,
   ``eta <- a eta + sqrt(1 - a^2) w``, ``a = exp(-dt / T)``). Both start
   stationary (the first white-noise row draws the initial state) and draw from
   the injected ``numpy.random.Generator`` in blocks (C order, so the stream
   does not depend on the block size). **The turbulence advances one step of
   ``dt`` per ``force_w`` call**: call ``force_w`` exactly once per period, as
   the vehicle node does; ``wind_w`` does not advance it.
3. Aerodynamics on the vehicle, with the relative air velocity
   ``v_rel = wind(p) + u_turb - v`` (world):

   a. rotor and body drag, linear: ``F = k_h v_rel_plane + k_v v_rel_axial``,
      split along the body z (thrust) axis ``z = R_wb e3``:
      ``v_rel_axial = (v_rel . z) z``, ``v_rel_plane = v_rel - v_rel_axial``
      (level, these are the horizontal and vertical parts);
   b. the cardboard plate, a flat plate fixed to the body with unit normal
      ``n_b`` (body), area ``A``, drag coefficient ``C_d``; with ``n = R_wb n_b``
      ``F = 0.5 rho C_d A (v_rel . n) |v_rel . n| n`` - along the normal, in the
      direction the air pushes it, zero when the wind lies in the plate's plane.

   ``force_w`` returns the sum of (a) and (b). Thrust-coefficient changes with
   the inflow are the plant's business, not this module's.

Pure: no sockets, clock or files. The hot path is plain float maths on tuples
(a few microseconds per call; ``python -m tools.bench`` measures it, part 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from vehicle_sil import seeds

PROFILES = ("gaussian", "cone")
_Z3 = (0.0, 0.0, 0.0)


class NoWind:
    """No disturbance."""

    _Z = _Z3

    def force_w(self, t: float, p_w, v_w, R_wb) -> tuple[float, float, float]:
        return self._Z

    def wind_w(self, t: float, p_w) -> tuple[float, float, float]:
        return self._Z

    @property
    def last_turbulence_w(self) -> tuple[float, float, float]:
        return self._Z

    @property
    def last_air_w(self) -> tuple[float, float, float]:
        return self._Z


# ------------------------------------------------------------- fan jets ---

def _unit3(v, what: str) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    n = math.sqrt(x * x + y * y + z * z)
    if not n > 1e-12:
        raise ValueError(f"{what} must be a nonzero 3-vector")
    return (x / n, y / n, z / n)


@dataclass(frozen=True)
class FanJet:
    """One fan's jet (module docstring, item 1); ``wind.fans`` entries in the
    configuration (:func:`fans_from_config`).

    c_w : fan outlet centre, m, world ENU.
    n_w : blowing axis (normalised on construction).
    V0 : exit speed on the axis, m/s.
    r0 : exit radius, m: the 1/e radius of the cross-profile at the outlet
        (``gaussian``), the radius of the flat core (``cone``).
    half_angle_deg : spread angle of that radius, deg: ``R(s) = r0 + s tan``.
    L_axial : e-folding length of the on-axis speed, m.
    lateral_decay : ``cone`` only, m: e-folding length of the speed outside
        ``R(s)``; None for ``gaussian``.
    profile : ``gaussian`` or ``cone``.
    """

    c_w: tuple[float, float, float]
    n_w: tuple[float, float, float]
    V0: float
    r0: float
    half_angle_deg: float
    L_axial: float
    lateral_decay: float | None = None
    profile: str = "gaussian"

    def __post_init__(self):
        object.__setattr__(self, "c_w", tuple(float(c) for c in self.c_w))
        object.__setattr__(self, "n_w", _unit3(self.n_w, "FanJet.n_w"))
        if len(self.c_w) != 3:
            raise ValueError("FanJet.c_w must be a 3-vector")
        if not self.V0 >= 0.0:
            raise ValueError("FanJet.V0 must be >= 0")
        if not self.r0 > 0.0:
            raise ValueError("FanJet.r0 must be > 0")
        if not 0.0 <= self.half_angle_deg < 89.0:
            raise ValueError("FanJet.half_angle_deg must be in [0, 89)")
        if not self.L_axial > 0.0:
            raise ValueError("FanJet.L_axial must be > 0 (use a large value for no decay)")
        if self.profile not in PROFILES:
            raise ValueError(f"FanJet.profile must be one of {', '.join(PROFILES)}, not {self.profile!r}")
        if self.profile == "cone":
            if self.lateral_decay is None or not self.lateral_decay > 0.0:
                raise ValueError("FanJet.lateral_decay must be > 0 for profile cone")
        elif self.lateral_decay is not None:
            raise ValueError(f"FanJet.lateral_decay applies to profile cone only (None for {self.profile})")

    def cone_radius(self, s: float) -> float:
        """``R(s)`` at axial distance ``s`` >= 0, m: the cross-profile's 1/e
        radius (``gaussian``), the flat core's radius (``cone``)."""
        return self.r0 + s * math.tan(math.radians(self.half_angle_deg))

    def speed(self, s: float, r: float) -> float:
        """Jet speed (m/s) at axial distance ``s`` and radial distance ``r``; 0 for s < 0."""
        if s < 0.0:
            return 0.0
        R = self.cone_radius(s)
        if self.profile == "cone":
            return self.V0 * math.exp(-s / self.L_axial - max(0.0, r - R) / self.lateral_decay)
        return self.V0 * math.exp(-s / self.L_axial - (r / R) ** 2)

    def axial_radial(self, p_w) -> tuple[float, float]:
        """``(s, r)`` of the point ``p_w`` in this jet's frame."""
        cx, cy, cz = self.c_w
        nx, ny, nz = self.n_w
        dx, dy, dz = p_w[0] - cx, p_w[1] - cy, p_w[2] - cz
        s = dx * nx + dy * ny + dz * nz
        ex, ey, ez = dx - s * nx, dy - s * ny, dz - s * nz
        return s, math.sqrt(ex * ex + ey * ey + ez * ez)

    def wind_w(self, p_w) -> tuple[float, float, float]:
        """Mean wind of this fan at ``p_w``, m/s, world."""
        s, r = self.axial_radial(p_w)
        V = self.speed(s, r)
        nx, ny, nz = self.n_w
        return (V * nx, V * ny, V * nz)

    def _consts(self) -> tuple:
        cx, cy, cz = self.c_w
        nx, ny, nz = self.n_w
        cone = self.profile == "cone"
        return (cx, cy, cz, nx, ny, nz, float(self.V0), 1.0 / self.L_axial, float(self.r0),
                math.tan(math.radians(self.half_angle_deg)), cone,
                1.0 / self.lateral_decay if cone else 0.0)


def _field_at(consts: tuple, px: float, py: float, pz: float) -> tuple[float, float, float]:
    """Sum of the jets (precomputed constants) at a point: the hot path."""
    ux = uy = uz = 0.0
    exp = math.exp
    for cx, cy, cz, nx, ny, nz, V0, inv_L, r0, tan_a, cone, inv_lat in consts:
        dx = px - cx
        dy = py - cy
        dz = pz - cz
        s = dx * nx + dy * ny + dz * nz
        if s < 0.0:
            continue
        ex = dx - s * nx
        ey = dy - s * ny
        ez = dz - s * nz
        R = r0 + s * tan_a
        if cone:
            out = math.sqrt(ex * ex + ey * ey + ez * ez) - R
            V = V0 * exp(-s * inv_L - out * inv_lat) if out > 0.0 else V0 * exp(-s * inv_L)
        else:
            V = V0 * exp(-s * inv_L - (ex * ex + ey * ey + ez * ez) / (R * R))
        ux += V * nx
        uy += V * ny
        uz += V * nz
    return ux, uy, uz


class FanField:
    """A sum of :class:`FanJet` (mean wind, no turbulence)."""

    __slots__ = ("fans", "_consts")

    def __init__(self, fans: Sequence[FanJet]):
        self.fans = tuple(fans)
        self._consts = tuple(f._consts() for f in self.fans)

    def wind_w(self, p_w) -> tuple[float, float, float]:
        """Mean wind at ``p_w``, m/s, world."""
        return _field_at(self._consts, float(p_w[0]), float(p_w[1]), float(p_w[2]))


# ----------------------------------------------------------- turbulence ---

class _WhiteRows:
    """Rows of ``width`` N(0, 1) draws from ``rng``, fetched ``block`` rows at a
    time (C order: the stream does not depend on ``block``)."""

    __slots__ = ("_rng", "_block", "_width", "_rows", "_arr", "_i")

    def __init__(self, rng: np.random.Generator, width: int, block: int):
        self._rng = rng
        self._width = int(width)
        self._block = int(block)
        self._rows: list = []
        self._arr = None
        self._i = 0

    def _draw(self) -> None:
        self._arr = self._rng.standard_normal((self._block, self._width))
        self._rows = self._arr.tolist()

    def next(self) -> list:
        i = self._i
        if i >= len(self._rows):
            self._draw()
            i = 0
        self._i = i + 1
        return self._rows[i]

    def next_index(self) -> tuple[np.ndarray, int]:
        """The next row as ``(block, index)``, unconverted (the compiled wind
        reads it there): the same stream, and the same count, as :meth:`next`."""
        i = self._i
        if i >= len(self._rows):
            self._draw()
            i = 0
        self._i = i + 1
        return self._arr, i


class GaussMarkov3:
    """Three independent unit-variance first-order Gauss-Markov processes,
    discretised exactly: ``eta <- a eta + sqrt(1 - a^2) w``, ``a = exp(-dt / T)``.

    The first N(0, 1) triple of the stream is the initial state (stationary
    from the start); each :meth:`step` uses the next. White noise is drawn from
    ``rng`` in blocks of ``block`` x 3.
    """

    __slots__ = ("a", "b", "_white", "e")

    def __init__(self, T: float, dt: float, rng: np.random.Generator, block: int = 1024):
        if not T > 0.0 or not dt > 0.0:
            raise ValueError("GaussMarkov3 needs T > 0 and dt > 0")
        self.a = math.exp(-dt / T)
        self.b = math.sqrt(1.0 - self.a * self.a)
        self._white = _WhiteRows(rng, 3, block)
        self.e = tuple(self._white.next())

    def step(self) -> tuple[float, float, float]:
        w0, w1, w2 = self._white.next()
        a, b = self.a, self.b
        e0, e1, e2 = self.e
        e = (a * e0 + b * w0, a * e1 + b * w1, a * e2 + b * w2)
        self.e = e
        return e


class Dryden3:
    """Unit-variance Dryden turbulence (MIL-HDBK-1797 forms, isotropic scales
    ``L_u = 2 L_v = 2 L_w``), discretised exactly for the step ``dt``:

    - longitudinal, along the unit axis ``n_w`` (the mean flow):
      ``H_u(s) ~ 1 / (1 + T s)``, autocorrelation ``exp(-lag / T)``;
    - the two transverse components, along ``e1 = unit(z x n)``, ``e2 = n x e1``
      (``+y`` and ``+z`` for a flow along ``+x``):
      ``H_v(s) ~ (1 + sqrt(3) T s) / (1 + T s)^2``, autocorrelation
      ``(1 - lag / (2 T)) exp(-lag / T)``,

    with ``T = L_u / V``, the longitudinal correlation time. A transverse axis is
    the two-state system ``x' = A x + B w``, ``A = [[0, 1], [-1/T^2, -2/T]]``,
    ``B = (0, 1)``, output ``C x`` with ``C = (1, sqrt(3) T) / T^(3/2)``
    (unit variance: the stationary covariance is ``diag(T^3/4, T/4)``); a step
    is ``x <- Phi x + L w``, ``Phi = exp(A dt)`` in closed form (a double
    eigenvalue ``-1/T``), ``L L^T`` the exact covariance of the noise a step
    adds (``int_0^dt e^(A s) B B^T e^(A^T s) ds``, by Gauss-Legendre
    quadrature of a smooth integrand). Stationary from the first step: the
    first normal row of the stream draws the initial state. White noise comes
    from ``rng`` in blocks of ``block`` rows of 5 (one longitudinal, two per
    transverse axis; C order, so the stream does not depend on ``block``).

    :meth:`step` returns the unit-variance turbulence direction-weighted into the
    world frame: ``eta_u n + eta_v e1 + eta_w e2``.
    """

    __slots__ = ("a", "b", "phi", "lq", "c", "axes", "_white", "eu", "xv", "xw")

    def __init__(self, T: float, dt: float, rng: np.random.Generator, n_w=(1.0, 0.0, 0.0),
                 block: int = 1024):
        if not T > 0.0 or not dt > 0.0:
            raise ValueError("Dryden3 needs T > 0 and dt > 0")
        self.a = math.exp(-dt / T)
        self.b = math.sqrt(1.0 - self.a * self.a)
        lam = -1.0 / T
        A = np.array([[0.0, 1.0], [-1.0 / T ** 2, -2.0 / T]])
        M = A - lam * np.eye(2)                       # nilpotent: exp(A t) = e^(lam t) (I + M t)
        self.phi = tuple((math.exp(lam * dt) * (np.eye(2) + M * dt)).ravel().tolist())
        xg, wg = np.polynomial.legendre.leggauss(40)
        tau = 0.5 * dt * (xg + 1.0)
        eb = np.exp(lam * tau)[:, None] * np.stack((tau, 1.0 - tau / T), axis=1)   # e^(A tau) B
        Q = 0.5 * dt * np.einsum("k,ki,kj->ij", wg, eb, eb)
        self.lq = tuple(np.linalg.cholesky(Q).ravel().tolist())
        self.c = (T ** -1.5, math.sqrt(3.0) * T ** -0.5)
        n = np.asarray(_unit3(n_w, "Dryden3 axis"))
        e1 = np.cross((0.0, 0.0, 1.0), n)
        if np.linalg.norm(e1) < 1e-6:                 # a vertical flow: any transverse pair
            e1 = np.cross((1.0, 0.0, 0.0), n)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        self.axes = tuple(np.stack((n, e1, e2), axis=1).ravel().tolist())   # columns n, e1, e2
        self._white = _WhiteRows(rng, 5, block)
        w = self._white.next()
        self.eu = w[0]
        sx, sv = math.sqrt(T ** 3 / 4.0), math.sqrt(T / 4.0)     # stationary: diag(T^3/4, T/4)
        self.xv = (sx * w[1], sv * w[2])
        self.xw = (sx * w[3], sv * w[4])

    def step(self) -> tuple[float, float, float]:
        w0, w1, w2, w3, w4 = self._white.next()
        p00, p01, p10, p11 = self.phi
        l00, _, l10, l11 = self.lq
        eu = self.a * self.eu + self.b * w0
        v0, v1 = self.xv
        self.xv = xv = (p00 * v0 + p01 * v1 + l00 * w1, p10 * v0 + p11 * v1 + l10 * w1 + l11 * w2)
        v0, v1 = self.xw
        self.xw = xw = (p00 * v0 + p01 * v1 + l00 * w3, p10 * v0 + p11 * v1 + l10 * w3 + l11 * w4)
        self.eu = eu
        c0, c1 = self.c
        ev = c0 * xv[0] + c1 * xv[1]
        ew = c0 * xw[0] + c1 * xw[1]
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self.axes
        return (a00 * eu + a01 * ev + a02 * ew, a10 * eu + a11 * ev + a12 * ew,
                a20 * eu + a21 * ev + a22 * ew)


def mean_flow_axis(fans) -> tuple[float, float, float]:
    """The longitudinal axis of the turbulence: the unit mean of the fans' axes
    (world +x when there are none or they cancel)."""
    sx = sum(f.n_w[0] for f in fans)
    sy = sum(f.n_w[1] for f in fans)
    sz = sum(f.n_w[2] for f in fans)
    n = math.sqrt(sx * sx + sy * sy + sz * sz)
    return (sx / n, sy / n, sz / n) if n > 1e-9 else (1.0, 0.0, 0.0)


# ---------------------------------------------------------------- params ---

@dataclass(frozen=True)
class WindParams:
    """Every setting of :class:`WindDisturbance` (module docstring for the model).
    No defaults for the physics: a run's come from the configuration's ``wind``
    section (:func:`wind_params_from_config`; ``configs/defaults.yaml`` holds
    the numbers and their sources), and a test builds its own or replaces
    fields of that one.

    fans : the jets (:class:`FanJet`, or tuples of its fields converted on
        construction).
    turb_fraction : turbulence sigma per axis as a fraction of the local mean
        wind speed.
    turb_floor : least turbulence sigma per axis, m/s (room air outside the jets).
    turb_T : turbulence correlation time, s (the longitudinal one, ``L_u / V``).
    turb_form : ``dryden`` (:class:`Dryden3`: first-order along the fans' mean
        axis, the second-order Dryden form across it) or ``first_order``
        (:class:`GaussMarkov3`: first-order on every world axis).
    k_drag_plane, k_drag_axial : linear drag, N s/m, in the rotor plane and
        along the thrust axis (horizontal and vertical when level).
    plate_normal_b : plate unit normal, body FLU (normalised on construction).
    plate_area : m^2.  plate_cd : flat-plate drag coefficient.  rho : kg/m^3.
        ``plate_area = 0`` removes the plate.
    turb_block : white-noise block length (rows); the stream does not depend on it.
    dt : turbulence step, s; None = the node's law period from ``cfg``.

    When ``make_disturbance`` builds the generator itself it draws the
    ``"wind"`` stream of ``cfg.seed`` (:mod:`vehicle_sil.seeds`).
    """

    fans: tuple
    turb_fraction: float
    turb_floor: float
    turb_T: float
    turb_form: str
    k_drag_plane: float
    k_drag_axial: float
    plate_normal_b: tuple[float, float, float]
    plate_area: float
    plate_cd: float
    rho: float
    turb_block: int = 1024
    dt: float | None = None

    def __post_init__(self):
        fans = tuple(f if isinstance(f, FanJet) else FanJet(*f) for f in self.fans)
        object.__setattr__(self, "fans", fans)
        object.__setattr__(self, "plate_normal_b", _unit3(self.plate_normal_b, "plate_normal_b"))
        for name in ("turb_fraction", "turb_floor", "k_drag_plane", "k_drag_axial", "plate_area",
                     "plate_cd", "rho"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"WindParams.{name} must be >= 0")
        if not self.turb_T > 0.0:
            raise ValueError("WindParams.turb_T must be > 0")
        if self.turb_form not in ("dryden", "first_order"):
            raise ValueError(f"WindParams.turb_form must be dryden or first_order, not {self.turb_form!r}")
        if self.turb_block < 1:
            raise ValueError("WindParams.turb_block must be >= 1")
        if self.dt is not None and not self.dt > 0.0:
            raise ValueError("WindParams.dt must be > 0 or None")


# ----------------------------------------------------------- disturbance ---

class WindDisturbance:
    """Fan field + turbulence through linear drag and a flat plate (module docstring).

    ``force_w`` advances the turbulence by one ``dt``: call it once per period.
    """

    __slots__ = ("params", "dt", "field", "_consts", "_turb", "_frac", "_floor", "_kh", "_kdiff",
                 "_nb", "_cplate", "_last_turb", "_last_air", "_k", "_k_fans", "_k_consts", "_k_state")

    def __init__(self, params: WindParams, rng: np.random.Generator, dt: float | None = None):
        dt = params.dt if params.dt is not None else dt
        if dt is None or not dt > 0.0:
            raise ValueError("WindDisturbance needs a step dt > 0 (WindParams.dt or the dt argument)")
        self.params = params
        self.dt = float(dt)
        self.field = FanField(params.fans)
        self._consts = self.field._consts
        self._frac = float(params.turb_fraction)
        self._floor = float(params.turb_floor)
        on = self._frac > 0.0 or self._floor > 0.0
        if not on:
            self._turb = None
        elif params.turb_form == "first_order":
            self._turb = GaussMarkov3(params.turb_T, self.dt, rng, params.turb_block)
        else:
            self._turb = Dryden3(params.turb_T, self.dt, rng, mean_flow_axis(params.fans), params.turb_block)
        self._kh = float(params.k_drag_plane)
        self._kdiff = float(params.k_drag_axial) - self._kh
        self._nb = params.plate_normal_b
        self._cplate = 0.5 * params.rho * params.plate_cd * params.plate_area
        self._last_turb = _Z3
        self._last_air = _Z3
        self._k = None              # the compiled force (use_kernels); None: the reference below
        self._k_fans = self._k_consts = self._k_state = None

    def use_kernels(self, kernels) -> bool:
        """With Dryden turbulence, compute :meth:`force_w` with the compiled
        ``dryden_wind_force`` (vehicle_sil/wind_numba.py: the same field,
        turbulence step, drag and plate, bit for bit), from the namespace
        :func:`vehicle_sil.kernels.load` returns; ``None``, or another
        turbulence, keeps the reference. From then on the turbulence's state
        (and the last turbulence and air velocities) lives in ``_k_state``,
        stepped by the kernel from the :class:`Dryden3`'s state now, on its
        white-noise stream; the :class:`Dryden3` object itself is not stepped
        again. Whether the compiled one is in use."""
        turb = self._turb
        if kernels is None or not isinstance(turb, Dryden3):
            return False
        l00, _, l10, l11 = turb.lq
        bx, by, bz = self._nb
        self._k_fans = np.array([[float(c) for c in f] for f in self._consts],
                                dtype=np.float64).reshape(-1, 12)
        self._k_consts = np.array((turb.a, turb.b, *turb.phi, l00, l10, l11, *turb.c, *turb.axes, self._frac,
                                   self._floor, self._kh, self._kdiff, bx, by, bz, self._cplate),
                                  dtype=np.float64)
        self._k_state = np.array((turb.eu, *turb.xv, *turb.xw, *self._last_turb, *self._last_air),
                                 dtype=np.float64)
        self._k = kernels.dryden_wind_force
        return True

    def compiled_parts(self):
        """What the compiled tick (vehicle_sil/tick_numba.py) needs to compute
        :meth:`force_w` itself, as the compiled force does: ``(fans, consts,
        state, next_row)`` (``state`` stepped in place, ``next_row()`` the
        turbulence's white-noise row as ``(block, index)``); None unless
        :meth:`use_kernels` swapped the compiled force in."""
        if self._k is None:
            return None
        return self._k_fans, self._k_consts, self._k_state, self._turb._white.next_index

    def wind_w(self, t: float, p_w) -> tuple[float, float, float]:
        """Mean wind (fans, no turbulence) at ``p_w``, m/s, world. Does not advance anything."""
        return _field_at(self._consts, float(p_w[0]), float(p_w[1]), float(p_w[2]))

    @property
    def last_turbulence_w(self) -> tuple[float, float, float]:
        """Turbulence velocity (m/s, world) used by the last ``force_w`` call."""
        if self._k is not None:
            return tuple(self._k_state[5:8].tolist())
        return self._last_turb

    @property
    def last_air_w(self) -> tuple[float, float, float]:
        """Air velocity (mean + turbulence, m/s, world) at the vehicle in the last call."""
        if self._k is not None:
            return tuple(self._k_state[8:11].tolist())
        return self._last_air

    def force_w(self, t: float, p_w, v_w, R_wb) -> tuple[float, float, float]:
        k = self._k
        if k is not None:
            white, i = self._turb._white.next_index()
            return k(self._k_fans, p_w, v_w, R_wb, white, i, self._k_state, self._k_consts)
        px, py, pz = p_w
        ux, uy, uz = _field_at(self._consts, px, py, pz)
        turb = self._turb
        if turb is not None:
            sig = self._frac * math.sqrt(ux * ux + uy * uy + uz * uz)
            if sig < self._floor:
                sig = self._floor
            e0, e1, e2 = turb.step()
            tx, ty, tz = sig * e0, sig * e1, sig * e2
            self._last_turb = (tx, ty, tz)
            ux += tx
            uy += ty
            uz += tz
        self._last_air = (ux, uy, uz)
        vx, vy, vz = v_w
        rx = ux - vx
        ry = uy - vy
        rz = uz - vz
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R_wb
        # (a) linear drag: k_h in the rotor plane, k_v along body z = (r02, r12, r22)
        kh = self._kh
        ka = self._kdiff * (rx * r02 + ry * r12 + rz * r22)
        fx = kh * rx + ka * r02
        fy = kh * ry + ka * r12
        fz = kh * rz + ka * r22
        # (b) the plate: n = R_wb n_b
        bx, by, bz = self._nb
        nx = r00 * bx + r01 * by + r02 * bz
        ny = r10 * bx + r11 * by + r12 * bz
        nz = r20 * bx + r21 * by + r22 * bz
        vn = rx * nx + ry * ny + rz * nz
        q = self._cplate * vn * abs(vn)
        return (fx + q * nx, fy + q * ny, fz + q * nz)


def _node_period(cfg) -> float | None:
    """The vehicle node's law period (s), as the node rounds it; None without one."""
    rate = getattr(getattr(cfg, "control", None), "law_rate_hz", None)
    if rate is None:
        return None
    return int(round(1e6 / rate)) * 1e-6


def fans_from_config(wind) -> tuple[FanJet, ...]:
    """The :class:`FanJet` of each ``wind.fans`` entry (``configs.schema.Fan``),
    its ``position`` taken relative to ``wind.centre``."""
    cx, cy, cz = (float(c) for c in wind.centre)
    return tuple(FanJet((cx + f.position[0], cy + f.position[1], cz + f.position[2]), f.axis,
                        f.exit_speed, f.core_radius, f.spread_deg, f.axial_decay, f.lateral_decay,
                        f.profile)
                 for f in wind.fans)


def wind_params_from_config(cfg) -> WindParams | None:
    """:class:`WindParams` from ``cfg.wind`` (``model: fans``), else ``None``."""
    w = getattr(cfg, "wind", None)
    if w is None or w.model == "none":
        return None
    return WindParams(fans=fans_from_config(w), turb_fraction=w.turbulence, turb_floor=w.turbulence_floor,
                      turb_T=w.correlation_time, turb_form=w.turbulence_spectrum,
                      k_drag_plane=w.drag_plane, k_drag_axial=w.drag_axial, plate_normal_b=w.plate_normal,
                      plate_area=w.plate_area, plate_cd=w.plate_cd, rho=w.air_density)


def make_disturbance(cfg, params: WindParams | None = None, rng: np.random.Generator | None = None):
    """The disturbance of a run: ``params`` if given, else those of ``cfg.wind``
    (:func:`wind_params_from_config`); :class:`NoWind` when there are none
    (``wind.model: none``), else a :class:`WindDisturbance`.

    ``rng`` defaults to the ``"wind"`` stream of ``cfg.seed``
    (:func:`vehicle_sil.seeds.rng`); ``dt`` to ``params.dt``, else the node's
    law period from ``cfg``.
    """
    if params is None:
        params = wind_params_from_config(cfg)
    if params is None:
        return NoWind()
    if rng is None:
        seed = getattr(cfg, "seed", None)
        if seed is None:
            raise ValueError("make_disturbance needs an rng or a cfg with a seed")
        rng = seeds.rng(seed, "wind")
    return WindDisturbance(params, rng, _node_period(cfg))
