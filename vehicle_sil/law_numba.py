"""The compiled onboard law of :mod:`vehicle_sil.kernels` (imported by its
:func:`~vehicle_sil.kernels.load` only, after ``NUMBA_CACHE_DIR`` is set).

:func:`fl_step` is :func:`vehicle_sil.law.fl_step` (Spitzer and Michael,
section III.B: eqs. ``angxybody``, ``udotdesbody``, ``uddot`` with ``swff``,
``thrustdelaymodel``; the yaw law of NOTES 7) written out in one function:
the same expressions in the same order, in IEEE double without fast-math,
so it returns the reference's values bit for bit (``tests/test_kernels.py``
checks it over random states). Python's ``min``/``max`` are spelled out as
they compare (the first argument unless the second is strictly beyond it).
Module-level functions, so that numba's on-disk cache keeps them.
"""
import math

import numpy as np
from numba import njit

_TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True)
def _pymin(a, b):
    """Python's ``min(a, b)``."""
    return b if b < a else a


@njit(cache=True, nogil=True)
def _pymax(a, b):
    """Python's ``max(a, b)``."""
    return b if b > a else a


@njit(cache=True, nogil=True)
def _clamp(x, lim):
    """law._clamp."""
    return lim if x > lim else (-lim if x < -lim else x)


@njit(cache=True, nogil=True)
def _wrap_pi(a):
    """law.wrap_pi."""
    a = np.fmod(a + math.pi, _TWO_PI)           # C fmod, exact, as math.fmod
    if a <= 0.0:
        a += _TWO_PI
    return a - math.pi


@njit(cache=True, nogil=True)
def _alpha_z_yaw(R, wx, wy, wz, alpha_y, psi_ref, psi_dot_ref, psi_ddot_ref, k_yaw, k_yaw_rate):
    """law.alpha_z_yaw (NOTES 7)."""
    r00, r01, r02, r10, r11, r12, _, _, r22 = R
    a = r00
    b = r10
    n = a * a + b * b
    if abs(r22) < 0.1 or n < 1e-6:
        return -k_yaw_rate * wz
    a_d = r01 * wz - r02 * wy
    b_d = r11 * wz - r12 * wy
    psi_dot = (a * b_d - b * a_d) / n
    c0 = -(wy * wy + wz * wz)
    c1 = wx * wy
    c2 = wx * wz
    a_dd0 = r00 * c0 + r01 * c1 + r02 * c2 - r02 * alpha_y
    b_dd0 = r10 * c0 + r11 * c1 + r12 * c2 - r12 * alpha_y
    psi = math.atan2(b, a)
    psi_ddot_cmd = (psi_ddot_ref - k_yaw_rate * (psi_dot - psi_dot_ref)
                    - k_yaw * _wrap_pi(psi - psi_ref))
    return (n * psi_ddot_cmd + 2.0 * psi_dot * (a * a_d + b * b_d) - (a * b_dd0 - b * a_dd0)) / r22


@njit(cache=True, nogil=True)
def fl_step(u, u_dot, u_des, omega_b, R, s_ff_w, yaw_ref, lp, u_sat, has_sat):
    """law.fl_step: ``(u_cmd, alpha_b, (u, u_dot, u_des) next)``, the thrust
    state given as its three floats (a NamedTuple argument costs numba 2 us
    more than a tuple: its type is looked up in Python). ``lp`` is
    law.law_consts (a float array); ``u_sat`` counts only if ``has_sat``
    (the reference's ``u_sat is not None``)."""
    k3, k4, k_yaw, k_yaw_rate = lp[0], lp[1], lp[2], lp[3]
    tau, has_tau, u_min, u_max = lp[4], lp[5] != 0.0, lp[6], lp[7]
    alpha_max, cos_tilt_max, g, dt, decay = lp[8], lp[9], lp[10], lp[11], lp[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    gb0, gb1, gb2 = -g * r20, -g * r21, -g * r22
    sx, sy, sz = s_ff_w
    sb0 = r00 * sx + r10 * sy + r20 * sz
    sb1 = r01 * sx + r11 * sy + r21 * sz
    sb2 = r02 * sx + r12 * sy + r22 * sz
    u_g = u if u > u_min else u_min
    wx, wy, wz = omega_b
    if r22 >= cos_tilt_max:
        inv_u = 1.0 / u_g                                           # law.alpha_xy_body
        ax = (-sb1 + k3 * gb1 - 2.0 * u_dot * wx) * inv_u - k4 * wx + wz * wy
        ay = (sb0 - k3 * gb0 - 2.0 * u_dot * wy) * inv_u - k4 * wy - wz * wx
    else:
        ax = k3 * (-r21) - k4 * wx
        ay = k3 * r20 - k4 * wy
    az = _alpha_z_yaw(R, wx, wy, wz, ay, yaw_ref[0], yaw_ref[1], yaw_ref[2], k_yaw, k_yaw_rate)
    alpha_b = (_clamp(ax, alpha_max), _clamp(ay, alpha_max), _clamp(az, alpha_max))
    u_dd = sb2 - k3 * (u_g + gb2) - k4 * u_dot + u_g * (wx * wx + wy * wy)    # law.u_ddot_body

    if not has_tau:
        u_cmd = u + u_dot * (0.5 * dt) + u_dd * (dt * dt / 6.0)
        u_n = u + u_dot * dt + u_dd * (0.5 * dt * dt)
        u_dot_n = u_dot + u_dd * dt
        if has_sat and u_n > u_sat:
            u_n, u_dot_n = u_sat, _pymin(u_dot_n, 0.0)
        if u_n > u_max:
            u_n, u_dot_n = u_max, _pymin(u_dot_n, 0.0)
        elif u_n < 0.0:
            u_n, u_dot_n = 0.0, _pymax(u_dot_n, 0.0)
        u_cmd = _pymin(_pymax(u_cmd, 0.0), u_max)
        return u_cmd, alpha_b, (u_n, u_dot_n, u_n)
    u_dot_des = u_dot + u_dd / tau
    u_cmd = u_des + u_dot_des * (0.5 * dt)
    u_des_n = u_des + u_dot_des * dt
    hi = _pymin(u_max, u_sat) if has_sat else u_max
    if u_cmd > hi:
        u_cmd = hi
    elif u_cmd < 0.0:
        u_cmd = 0.0
    if u_des_n > hi:
        u_des_n = hi
    elif u_des_n < 0.0:
        u_des_n = 0.0
    u_n = u_cmd + (u - u_cmd) * decay
    return u_cmd, alpha_b, (u_n, -tau * (u_n - u_des_n), u_des_n)
