"""The flat map of the paper's model: from a reference (position through snap,
yaw with two derivatives) to the thrust, the attitude, the body rates and the
body angular acceleration that fly it exactly.

Pure: numpy only; no sockets, clocks or files. Vectorised: every function
takes arrays with a leading axis of ``n`` sample times (``(n, 3)`` vectors,
``(n,)`` scalars, ``(n, 3, 3)`` rotations), so a whole trajectory is one call.

The model is eq. ``sys`` (Spitzer and Michael): ``p_ddot = u z + g + f_e``,
``R_dot = R [omega_b]x``, ``omega_b_dot = alpha_b``, world ENU (z up), body
FLU, ``g = (0, 0, -gravity)``, ``z = R e3``. ``f_e`` is a known disturbance
acceleration (m/s^2) with its first two time derivatives, zero by default.
Its derivation, step by step:

1. eq. ``acc``: the thrust vector ``t = a - g - f_e`` gives ``u = |t|`` and
   ``z = t / u``;
2. eq. ``jerk``: ``t_dot = j - f_e_dot = u_dot z + u z_dot``; projected on
   ``z`` (``z . z_dot = 0``): ``u_dot = z . t_dot``,
   ``z_dot = (t_dot - u_dot z) / u``;
3. eq. ``snap`` and eq. ``uddot``: ``t_ddot = s - f_e_ddot``,
   ``u_ddot = z . t_ddot + u |z_dot|^2``,
   ``z_ddot = (t_ddot - u_ddot z - 2 u_dot z_dot) / u``;
4. the attitude: ``z`` and the heading ``psi`` fix ``R = [x y z]`` (two
   constructions, :data:`CONVENTIONS`, below);
5. the body rates: ``z_dot = R (omega x e3)`` gives ``omega_x = -y . z_dot``,
   ``omega_y = x . z_dot``; ``omega_z`` follows exactly from ``psi_dot`` by
   differentiating the construction's constraint (:func:`body_rates`);
6. the angular acceleration: ``alpha = omega_dot``, the analytic time
   derivative of step 5 (:func:`body_accel`); its x and y parts are eq.
   ``accxy`` in the body frame.

Two heading constructions (``convention``):

* ``"zxy"``: the cascade's (``offboard/cascade.py``, ``attitude_target``;
  Mellinger and Kumar 2011): ``x_c = (cos psi, sin psi, 0)``,
  ``y = z x x_c / |z x x_c|``, ``x = y x z``. Body y is perpendicular
  to the heading (``y . x_c = 0``): Z-X-Y Euler angles,
  and ``atan2(R10, R00)`` differs from ``psi`` when the body tilts both ways.
* ``"zyx"``: the FL law's (``vehicle_sil/law.py``, ``alpha_z_yaw``, NOTES 7:
  ``psi = atan2(R10, R00)``): ``y_c = (-sin psi, cos psi, 0)``,
  ``x = y_c x z / |y_c x z|``, ``y = z x x``. Body x lies in the vertical
  plane of the heading (``x . y_c = 0``): Z-Y-X Euler angles.

Both give the same ``u``, ``z``, tilt and ``|omega_xy|``; the per-axis rates
and ``alpha`` differ by the rotation about ``z`` between them, and
``omega_z``, ``alpha_z`` by the yaw convention. Singular where ``u = 0``
(free fall) or where the heading is undefined (``z`` along ``x_c`` for
``zxy``, along ``y_c`` for ``zyx``: 90 deg of tilt): the outputs there are
NaN or infinite, never an exception.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from offboard.trajectory import Reference

#: The heading constructions :func:`attitude` knows (module docstring).
CONVENTIONS = ("zxy", "zyx")


@dataclass(frozen=True)
class FlatState:
    """The flat map's outputs at ``n`` sample times (leading axis ``n``; none
    for a single :class:`Reference`). World ENU, body FLU, SI."""

    u: np.ndarray            # (n,) m/s^2, thrust acceleration along body z
    u_dot: np.ndarray        # (n,) m/s^3
    u_ddot: np.ndarray       # (n,) m/s^4
    z_w: np.ndarray          # (n, 3) body z in the world
    z_dot_w: np.ndarray      # (n, 3) 1/s
    z_ddot_w: np.ndarray     # (n, 3) 1/s^2
    tilt_deg: np.ndarray     # (n,) deg, angle between body z and world up
    R_wb: np.ndarray         # (n, 3, 3) body -> world
    omega_b: np.ndarray      # (n, 3) rad/s, body angular velocity
    alpha_b: np.ndarray      # (n, 3) rad/s^2, body angular acceleration


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _heading_axes(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x_c = (cos psi, sin psi, 0)`` and ``y_c = (-sin psi, cos psi, 0)``, (n, 3) each."""
    c, s = np.cos(psi), np.sin(psi)
    zero = np.zeros_like(c)
    return np.stack([c, s, zero], axis=-1), np.stack([-s, c, zero], axis=-1)


def _check_convention(convention: str) -> None:
    if convention not in CONVENTIONS:
        raise ValueError(f"convention must be one of {', '.join(CONVENTIONS)}, got {convention!r}")


def reference_arrays(refs: Reference | Sequence[Reference]) -> dict[str, np.ndarray]:
    """The fields of one or many references stacked on a leading axis ``n``:
    ``p_w, v_w, a_w, j_w, s_w`` (n, 3) and ``psi, psi_dot, psi_ddot`` (n,)."""
    if isinstance(refs, Reference):
        refs = [refs]
    out = {k: np.array([np.asarray(getattr(r, k), float) for r in refs], float).reshape(-1, 3)
           for k in ("p_w", "v_w", "a_w", "j_w", "s_w")}
    out.update({k: np.array([float(getattr(r, k)) for r in refs], float)
                for k in ("psi", "psi_dot", "psi_ddot")})
    return out


def thrust(a_w: np.ndarray, gravity: float, f_e_w: np.ndarray | float = 0.0
           ) -> tuple[np.ndarray, np.ndarray]:
    """``(u, z_w)`` from the acceleration, eq. ``acc``: ``t = a - g - f_e``,
    ``u = |t|``, ``z = t / u`` (NaN where ``u = 0``)."""
    t = np.asarray(a_w, float) - np.array([0.0, 0.0, -float(gravity)]) - np.asarray(f_e_w, float)
    u = np.linalg.norm(t, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = t / u[..., None]
    return u, z


def thrust_rate(u: np.ndarray, z_w: np.ndarray, j_w: np.ndarray, f_e_dot_w: np.ndarray | float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(u_dot, z_dot_w)`` from the jerk, eq. ``jerk``: ``t_dot = j - f_e_dot
    = u_dot z + u z_dot``, so ``u_dot = z . t_dot`` and
    ``z_dot = (t_dot - u_dot z) / u``."""
    td = np.asarray(j_w, float) - np.asarray(f_e_dot_w, float)
    u_dot = _dot(z_w, td)
    with np.errstate(divide="ignore", invalid="ignore"):
        z_dot = (td - u_dot[..., None] * z_w) / u[..., None]
    return u_dot, z_dot


def thrust_accel(u: np.ndarray, u_dot: np.ndarray, z_w: np.ndarray, z_dot_w: np.ndarray,
                 s_w: np.ndarray, f_e_ddot_w: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(u_ddot, z_ddot_w)`` from the snap, eqs. ``snap`` and ``uddot``:
    ``t_ddot = s - f_e_ddot = u_ddot z + 2 u_dot z_dot + u z_ddot``, with
    ``z . z_ddot = -|z_dot|^2``: ``u_ddot = z . t_ddot + u |z_dot|^2`` and
    ``z_ddot = (t_ddot - u_ddot z - 2 u_dot z_dot) / u``."""
    tdd = np.asarray(s_w, float) - np.asarray(f_e_ddot_w, float)
    u_ddot = _dot(z_w, tdd) + u * _dot(z_dot_w, z_dot_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        z_ddot = (tdd - u_ddot[..., None] * z_w - 2.0 * u_dot[..., None] * z_dot_w) / u[..., None]
    return u_ddot, z_ddot


def tilt_deg(z_w: np.ndarray) -> np.ndarray:
    """Angle between body z and world up, deg: ``atan2(|z_xy|, z_z)`` (accurate
    near zero, unlike ``acos z_z``)."""
    z = np.asarray(z_w, float)
    return np.degrees(np.arctan2(np.hypot(z[..., 0], z[..., 1]), z[..., 2]))


def attitude(z_w: np.ndarray, psi: np.ndarray, convention: str = "zxy") -> np.ndarray:
    """``R_wb = [x y z]`` (n, 3, 3) from body z and the heading ``psi`` (rad).

    ``"zxy"`` (the cascade's, ``offboard/cascade.py``): ``y = z x x_c / |.|``,
    ``x = y x z``; ``"zyx"`` (the FL law's yaw, NOTES 7): ``x = y_c x z / |.|``,
    ``y = z x x``. The paper leaves the heading to the yaw channel (the text
    after eq. ``accxy``)."""
    _check_convention(convention)
    z = np.asarray(z_w, float)
    x_c, y_c = _heading_axes(np.asarray(psi, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        if convention == "zxy":
            y = np.cross(z, x_c)
            y = y / np.linalg.norm(y, axis=-1)[..., None]
            x = np.cross(y, z)
        else:
            x = np.cross(y_c, z)
            x = x / np.linalg.norm(x, axis=-1)[..., None]
            y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def body_rates(R_wb: np.ndarray, z_dot_w: np.ndarray, psi: np.ndarray, psi_dot: np.ndarray,
               convention: str = "zxy") -> np.ndarray:
    """``omega_b`` (n, 3), rad/s, exact for the construction of :func:`attitude`.

    ``z_dot = omega_w x z = R (omega x e3) = R (omega_y, -omega_x, 0)`` gives
    ``omega_x = -y . z_dot``, ``omega_y = x . z_dot`` (eq. ``jerk`` supplies
    ``z_dot``). ``omega_z`` from the construction's constraint, differentiated
    with ``b_dot = omega_w x b`` for every body axis ``b``, ``x_c_dot = psi_dot y_c``,
    ``y_c_dot = -psi_dot x_c``:

    * ``"zxy"``, ``y . x_c = 0``: ``omega_w . (y x x_c) = -psi_dot (y . y_c)``,
      and ``y x x_c = (x_c . z) x - (x_c . x) z``, so
      ``omega_z = (psi_dot (y_c . y) + (x_c . z) omega_x) / (x_c . x)``;
    * ``"zyx"``, ``x . y_c = 0``: ``omega_w . (x x y_c) = psi_dot (x . x_c)``,
      and ``x x y_c = (y_c . y) z - (y_c . z) y``, so
      ``omega_z = (psi_dot (x_c . x) + (y_c . z) omega_y) / (y_c . y)``.

    Level, both give ``omega_z = psi_dot``. For ``"zxy"``, ``x_c . x = |z x x_c|``
    and ``y_c . y = z_z / |z x x_c|``, so the cascade's rate feedforward
    ``psi_dot (e3 . z)`` is its level limit, off by a term first order in the
    tilt, ``(x_c . z) omega_x / |z x x_c|``, and one second order.
    """
    _check_convention(convention)
    x, y, z = R_wb[..., :, 0], R_wb[..., :, 1], R_wb[..., :, 2]
    x_c, y_c = _heading_axes(np.asarray(psi, float))
    psi_dot = np.asarray(psi_dot, float)
    w_x = -_dot(y, z_dot_w)
    w_y = _dot(x, z_dot_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        if convention == "zxy":
            w_z = (psi_dot * _dot(y_c, y) + _dot(x_c, z) * w_x) / _dot(x_c, x)
        else:
            w_z = (psi_dot * _dot(x_c, x) + _dot(y_c, z) * w_y) / _dot(y_c, y)
    return np.stack([w_x, w_y, w_z], axis=-1)


def body_accel(R_wb: np.ndarray, omega_b: np.ndarray, z_dot_w: np.ndarray, z_ddot_w: np.ndarray,
               psi: np.ndarray, psi_dot: np.ndarray, psi_ddot: np.ndarray,
               convention: str = "zxy") -> np.ndarray:
    """``alpha_b = omega_b_dot`` (n, 3), rad/s^2: the analytic time derivative
    of :func:`body_rates` along the flat output.

    With ``x_dot = omega_z y - omega_y z`` and ``y_dot = omega_x z - omega_z x``
    (``R (omega x e1)``, ``R (omega x e2)``):

    * ``alpha_x = d/dt (-y . z_dot) = omega_z omega_y - y . z_ddot``,
    * ``alpha_y = d/dt (x . z_dot) = -omega_z omega_x + x . z_ddot``,

    eq. ``accxy`` in the body frame (its ``- omega_z e3 x omega``; ``z_ddot``
    from eq. ``snap`` carries the ``(z x s - 2 u_dot omega_xy) / u``).
    ``alpha_z = (N_dot - omega_z D_dot) / D`` for ``omega_z = N / D`` of
    :func:`body_rates`, each dot product differentiated by the product rule
    (``x_c_dot = psi_dot y_c``, ``y_c_dot = -psi_dot x_c``).
    """
    _check_convention(convention)
    x, y, z = R_wb[..., :, 0], R_wb[..., :, 1], R_wb[..., :, 2]
    w_x, w_y, w_z = omega_b[..., 0], omega_b[..., 1], omega_b[..., 2]
    x_c, y_c = _heading_axes(np.asarray(psi, float))
    pd = np.asarray(psi_dot, float)
    pdd = np.asarray(psi_ddot, float)
    x_dot = w_z[..., None] * y - w_y[..., None] * z
    y_dot = w_x[..., None] * z - w_z[..., None] * x
    x_c_dot = pd[..., None] * y_c
    y_c_dot = -pd[..., None] * x_c
    a_x = w_z * w_y - _dot(y, z_ddot_w)
    a_y = -w_z * w_x + _dot(x, z_ddot_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        if convention == "zxy":
            # N = psi_dot (y_c . y) + (x_c . z) omega_x,  D = x_c . x
            D = _dot(x_c, x)
            N_dot = (pdd * _dot(y_c, y) + pd * (_dot(y_c_dot, y) + _dot(y_c, y_dot))
                     + (_dot(x_c_dot, z) + _dot(x_c, z_dot_w)) * w_x + _dot(x_c, z) * a_x)
            D_dot = _dot(x_c_dot, x) + _dot(x_c, x_dot)
        else:
            # N = psi_dot (x_c . x) + (y_c . z) omega_y,  D = y_c . y
            D = _dot(y_c, y)
            N_dot = (pdd * _dot(x_c, x) + pd * (_dot(x_c_dot, x) + _dot(x_c, x_dot))
                     + (_dot(y_c_dot, z) + _dot(y_c, z_dot_w)) * w_y + _dot(y_c, z) * a_y)
            D_dot = _dot(y_c_dot, y) + _dot(y_c, y_dot)
        a_z = (N_dot - w_z * D_dot) / D
    return np.stack([a_x, a_y, a_z], axis=-1)


def flat_state(refs: Reference | Sequence[Reference], gravity: float = 9.81,
               f_e_w: np.ndarray | float = 0.0, f_e_dot_w: np.ndarray | float = 0.0,
               f_e_ddot_w: np.ndarray | float = 0.0, convention: str = "zxy") -> FlatState:
    """The whole flat map (module docstring, steps 1-6) at one reference or
    many: eqs. ``acc``, ``jerk``, ``snap``, ``uddot``, ``accxy``.

    Parameters
    ----------
    refs : Reference or sequence of Reference
        The flat output and its derivatives (world ENU, SI).
    gravity : float
        |g|, m/s^2 (``Config.control.gravity``); ``g = (0, 0, -gravity)``.
    f_e_w, f_e_dot_w, f_e_ddot_w : array (3,) or (n, 3), or 0
        A known disturbance acceleration (m/s^2) and its first two time
        derivatives, world frame: the ``f_e`` of eq. ``acc``.
    convention : "zxy" or "zyx"
        The heading construction (:func:`attitude`).

    Returns
    -------
    FlatState
        Leading axis ``n``; a single ``Reference`` gives unbatched fields.
    """
    _check_convention(convention)
    single = isinstance(refs, Reference)
    r = reference_arrays(refs)
    u, z = thrust(r["a_w"], gravity, f_e_w)
    u_dot, z_dot = thrust_rate(u, z, r["j_w"], f_e_dot_w)
    u_ddot, z_ddot = thrust_accel(u, u_dot, z, z_dot, r["s_w"], f_e_ddot_w)
    R = attitude(z, r["psi"], convention)
    omega = body_rates(R, z_dot, r["psi"], r["psi_dot"], convention)
    alpha = body_accel(R, omega, z_dot, z_ddot, r["psi"], r["psi_dot"], r["psi_ddot"], convention)
    out = FlatState(u, u_dot, u_ddot, z, z_dot, z_ddot, tilt_deg(z), R, omega, alpha)
    if single:
        out = FlatState(*(getattr(out, f)[0] for f in FlatState.__dataclass_fields__))
    return out
