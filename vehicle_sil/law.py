"""The onboard feedback-linearization law (Spitzer and Michael, section III.B).

Pure functions, no sockets, clocks or files. This is the 500 Hz hot path, so
the law is written in plain float arithmetic on tuples: a numpy call on a
3-vector costs about 1 us (``np.cross`` 19 us), more than the whole law here.
A world-frame numpy form for tests lives in :func:`world_frame_law`.

Inputs are what a flight controller has: the gyro rate ``omega_b``, gravity in
the body frame ``g_b`` (from its attitude estimate), the latest ``s_ff`` rotated
into the body frame with that estimate, and its own thrust state. Only the yaw
part (body z of alpha) reads the heading, through ``R_wb``.

Frames: world ENU (z up), body FLU (z along thrust). ``R_wb`` is a 9-tuple,
row-major, rotating body vectors into the world. Gains ``k3``, ``k4`` are
isotropic, as eqs. ``angxybody`` and ``udotdesbody`` require (NOTES 3).
"""
from __future__ import annotations

import math
from typing import NamedTuple

Vec3 = tuple[float, float, float]

TWO_PI = 2.0 * math.pi


class LawParams(NamedTuple):
    """Constants of the law, precomputed once from ``Config.control``."""

    k3: float
    k4: float
    k_yaw: float
    k_yaw_rate: float
    tau_u: float | None       # 1/s; None: no thrust delay model (NOTES 6)
    u_min: float              # m/s^2, low-thrust guard for the 1/u of eq. angxybody
    u_max: float              # m/s^2, thrust limit
    alpha_max: float          # rad/s^2, per axis
    cos_tilt_max: float       # levelling override below this world-z component of body z
    gravity: float            # m/s^2
    dt: float                 # s, law period
    decay: float              # exp(-tau_u dt), 0 without a delay model


def law_params(control, dt: float) -> LawParams:
    """Build :class:`LawParams` from a ``Config.control`` section."""
    tau = control.tau_u
    return LawParams(
        k3=control.k3, k4=control.k4, k_yaw=control.k_yaw, k_yaw_rate=control.k_yaw_rate,
        tau_u=tau, u_min=control.u_min, u_max=control.u_max, alpha_max=control.alpha_max,
        cos_tilt_max=math.cos(math.radians(control.tilt_max_deg)), gravity=control.gravity,
        dt=dt, decay=math.exp(-tau * dt) if tau is not None else 0.0)


def law_consts(P: LawParams) -> tuple:
    """:class:`LawParams` as the flat floats the compiled law takes
    (vehicle_sil/law_numba.py ``fl_step``): ``k3, k4, k_yaw, k_yaw_rate,
    tau_u (0 without a delay model), 1.0 with a delay model else 0.0, u_min,
    u_max, alpha_max, cos_tilt_max, gravity, dt, decay``."""
    tau = P.tau_u
    return tuple(float(c) for c in (P.k3, P.k4, P.k_yaw, P.k_yaw_rate, 0.0 if tau is None else tau,
                                    0.0 if tau is None else 1.0, P.u_min, P.u_max, P.alpha_max,
                                    P.cos_tilt_max, P.gravity, P.dt, P.decay))


class ThrustState(NamedTuple):
    """The law's memory: the dynamic-extension thrust state.

    With a delay model, ``u`` is the estimated thrust of eq. ``thrustdelaymodel``
    and ``u_des`` the integrated command; ``u_dot = -tau_u (u - u_des)``.
    Without one, ``(u, u_dot)`` is the extension state and ``u_des = u``."""

    u: float
    u_dot: float
    u_des: float


def hover_state(gravity: float) -> ThrustState:
    return ThrustState(gravity, 0.0, gravity)


def wrap_pi(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def u_ddot_body(omega_b: Vec3, g_b: Vec3, s_ff_b: Vec3, u: float, u_dot: float,
                k3: float, k4: float) -> float:
    """Second derivative of thrust that yields the commanded snap, body frame.

    eq. ``udotdesbody``'s numerator, i.e. eq. ``uddot`` with eq. ``swff``:
    ``u_ddot = s_ff_b . e3 - k3 (u + g_b . e3) - k4 u_dot + u |omega_xy|^2``.
    """
    wx, wy, _ = omega_b
    return s_ff_b[2] - k3 * (u + g_b[2]) - k4 * u_dot + u * (wx * wx + wy * wy)


def alpha_xy_body(omega_b: Vec3, g_b: Vec3, s_ff_b: Vec3, u: float, u_dot: float,
                  k3: float, k4: float) -> tuple[float, float]:
    """Body x and y angular acceleration, eq. ``angxybody`` (NOTES 2, 3, 5).

    ``alpha_xy = (e3 x s_ff_b - k3 e3 x g_b - 2 u_dot omega_xy) / u
    - k4 omega_xy - omega_z e3 x omega``, with ``e3 x v = (-v_y, v_x, 0)``.
    ``u`` must already be guarded away from zero.
    """
    wx, wy, wz = omega_b
    inv_u = 1.0 / u
    ax = (-s_ff_b[1] + k3 * g_b[1] - 2.0 * u_dot * wx) * inv_u - k4 * wx + wz * wy
    ay = (s_ff_b[0] - k3 * g_b[0] - 2.0 * u_dot * wy) * inv_u - k4 * wy - wz * wx
    return ax, ay


def alpha_z_yaw(R_wb: tuple, omega_b: Vec3, alpha_x: float, alpha_y: float,
                psi_ref: float, psi_dot_ref: float, psi_ddot_ref: float,
                k_yaw: float, k_yaw_rate: float) -> float:
    """Body z angular acceleration that gives linear yaw error dynamics (NOTES 7).

    Heading ``psi = atan2(R10, R00)`` (body x projected on the world xy plane).
    Writing ``a = R00, b = R10``, ``n = a^2 + b^2``, differentiating the first
    column of ``R`` (``d/dt R e1 = R (omega x e1)``, second derivative
    ``R (omega x (omega x e1) + alpha x e1)``) gives

    - ``psi_dot = (a b' - b a') / n``,
    - ``psi_ddot = (a b'' - b a'') / n - 2 psi_dot (a a' + b b') / n``,

    and ``a b'' - b a''`` is affine in ``alpha_z`` with slope ``R00 R11 - R10 R01
    = R22``. Solving ``psi_ddot = psi_ddot_ref - k_yaw_rate (psi_dot - psi_dot_ref)
    - k_yaw wrap(psi - psi_ref)`` for ``alpha_z``. Singular only when body z is
    horizontal (``R22 = 0``); near there the yaw is left to rate damping.
    ``alpha_x`` does not enter (``alpha x e1`` has no x part).
    """
    r00, r01, r02, r10, r11, r12, _, _, r22 = R_wb
    wx, wy, wz = omega_b
    a = r00
    b = r10
    n = a * a + b * b
    if abs(r22) < 0.1 or n < 1e-6:
        return -k_yaw_rate * wz
    # first column rates: R (omega x e1) = R (0, wz, -wy)
    a_d = r01 * wz - r02 * wy
    b_d = r11 * wz - r12 * wy
    psi_dot = (a * b_d - b * a_d) / n
    # omega x (omega x e1) = (-(wy^2 + wz^2), wx wy, wx wz)
    c0 = -(wy * wy + wz * wz)
    c1 = wx * wy
    c2 = wx * wz
    a_dd0 = r00 * c0 + r01 * c1 + r02 * c2 - r02 * alpha_y   # without the alpha_z part
    b_dd0 = r10 * c0 + r11 * c1 + r12 * c2 - r12 * alpha_y
    psi = math.atan2(b, a)
    psi_ddot_cmd = (psi_ddot_ref - k_yaw_rate * (psi_dot - psi_dot_ref)
                    - k_yaw * wrap_pi(psi - psi_ref))
    # psi_ddot = (a b_dd0 - b a_dd0 + r22 alpha_z) / n - 2 psi_dot (a a_d + b b_d) / n
    return (n * psi_ddot_cmd + 2.0 * psi_dot * (a * a_d + b * b_d) - (a * b_dd0 - b * a_dd0)) / r22


def _clamp(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def fl_step(state: ThrustState, omega_b: Vec3, R_wb: tuple, s_ff_w: Vec3,
            yaw_ref: Vec3, P: LawParams, u_sat: float | None = None
            ) -> tuple[float, Vec3, ThrustState]:
    """One period of the onboard law: ``(u_cmd, alpha_b, next_state)``.

    ``R_wb`` is the attitude estimate: its third row is gravity in the body
    frame over ``-|g|`` (what an IMU-based estimate gives) and rotates ``s_ff``
    into the body frame; the heading enters only the yaw part.
    ``yaw_ref = (psi, psi_dot, psi_ddot)``. ``u_sat``: the thrust the actuators
    last achieved if they saturated, for anti-wind-up (else ``None``).

    ``u_cmd`` is what the plant should apply, held over the coming period: the
    mean of the law's thrust over that period (its exact integral of the
    dynamic extension), so the zero-order hold adds no lag of half a period.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R_wb
    g = P.gravity
    g_b = (-g * r20, -g * r21, -g * r22)                        # R^T (0, 0, -g)
    sx, sy, sz = s_ff_w
    s_ff_b = (r00 * sx + r10 * sy + r20 * sz,                    # R^T s_ff_w
              r01 * sx + r11 * sy + r21 * sz,
              r02 * sx + r12 * sy + r22 * sz)
    u, u_dot, u_des = state
    u_g = u if u > P.u_min else P.u_min                          # low-thrust guard
    k3 = P.k3
    k4 = P.k4
    if r22 >= P.cos_tilt_max:
        ax, ay = alpha_xy_body(omega_b, g_b, s_ff_b, u_g, u_dot, k3, k4)
    else:
        # Tilt guard: rotate body z back toward world up (reduced attitude PD,
        # axis e3_b x (R^T e3) = (-R21, R20, 0)), ignoring the position part.
        ax = k3 * (-r21) - k4 * omega_b[0]
        ay = k3 * r20 - k4 * omega_b[1]
    az = alpha_z_yaw(R_wb, omega_b, ax, ay, yaw_ref[0], yaw_ref[1], yaw_ref[2],
                     P.k_yaw, P.k_yaw_rate)
    am = P.alpha_max
    alpha_b = (_clamp(ax, am), _clamp(ay, am), _clamp(az, am))
    u_dd = u_ddot_body(omega_b, g_b, s_ff_b, u_g, u_dot, k3, k4)

    dt = P.dt
    u_max = P.u_max
    if P.tau_u is None:
        # NOTES 6: (u, u_dot) is the extension state; exact for constant u_ddot.
        u_cmd = u + u_dot * (0.5 * dt) + u_dd * (dt * dt / 6.0)
        u_n = u + u_dot * dt + u_dd * (0.5 * dt * dt)
        u_dot_n = u_dot + u_dd * dt
        if u_sat is not None and u_n > u_sat:                    # actuators saturated: no wind-up
            u_n, u_dot_n = u_sat, min(u_dot_n, 0.0)
        if u_n > u_max:
            u_n, u_dot_n = u_max, min(u_dot_n, 0.0)
        elif u_n < 0.0:
            u_n, u_dot_n = 0.0, max(u_dot_n, 0.0)
        u_cmd = min(max(u_cmd, 0.0), u_max)
        return u_cmd, alpha_b, ThrustState(u_n, u_dot_n, u_n)
    # Delay model: eq. udotdesbody, u_dot_des = u_dot + u_ddot / tau_u (NOTES 1, 3).
    tau = P.tau_u
    u_dot_des = u_dot + u_dd / tau
    u_cmd = u_des + u_dot_des * (0.5 * dt)
    u_des_n = u_des + u_dot_des * dt
    hi = u_max if u_sat is None else min(u_max, u_sat)
    if u_cmd > hi:
        u_cmd = hi
    elif u_cmd < 0.0:
        u_cmd = 0.0
    if u_des_n > hi:
        u_des_n = hi
    elif u_des_n < 0.0:
        u_des_n = 0.0
    # eq. thrustdelaymodel integrated exactly over the period of the held command
    u_n = u_cmd + (u - u_cmd) * P.decay
    return u_cmd, alpha_b, ThrustState(u_n, -tau * (u_n - u_des_n), u_des_n)


def failsafe_s_ff(a_z_cmd: float, k3: float) -> Vec3:
    """The ``s_ff`` a vehicle can form without position: hold zero horizontal
    acceleration (level flight, the body z balancing gravity) and a vertical
    acceleration ``a_z_cmd``. From the equation before eq. ``swff`` with
    ``p_err = v_err = 0``, ``a_des = (0, 0, a_z_cmd)``, no jerk or snap."""
    return (0.0, 0.0, k3 * a_z_cmd)


# ----------------------------------------------------------- world frame ---
# An independent numpy form for tests: the law before the isotropic
# simplification (NOTES 3), in the world frame, general diagonal K3, K4.

def world_frame_law(R_wb, omega_b, u, u_dot, s_ff_w, g_w, K3, K4):
    """``(alpha_xy_b, u_ddot)`` from eqs. ``accxy`` and ``uddot`` with eq. ``swff``.

    ``sigma = s_ff - K3 (u z + g) - K4 (u_dot z + u z_dot)`` is the snap less
    ``f_e_ddot`` (eq. ``swff``); then in the world frame
    ``alpha_xy_w = (z x sigma - 2 u_dot omega_xy_w) / u + (omega_w . z) omega_w x z``
    (eq. ``accxy``, NOTES 2), and ``u_ddot = sigma . z + u |z_dot|^2`` (eq. ``uddot``).
    """
    import numpy as np

    R = np.asarray(R_wb, float).reshape(3, 3)
    z = R[:, 2]
    w_w = R @ np.asarray(omega_b, float)
    z_dot = np.cross(w_w, z)
    sigma = (np.asarray(s_ff_w, float) - np.asarray(K3) * (u * z + np.asarray(g_w))
             - np.asarray(K4) * (u_dot * z + u * z_dot))
    w_xy_w = w_w - (w_w @ z) * z
    a_xy_w = (np.cross(z, sigma) - 2.0 * u_dot * w_xy_w) / u + (w_w @ z) * np.cross(w_w, z)
    u_dd = sigma @ z + u * (z_dot @ z_dot)
    return R.T @ a_xy_w, u_dd
