"""The numba kernels of :mod:`vehicle_sil.kernels` (imported by its
:func:`~vehicle_sil.kernels.load` only, after ``NUMBA_CACHE_DIR`` is set).
Module-level functions, so that numba's on-disk cache keeps them between
runs (a function defined in a closure is compiled again in every process)."""
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _ideal_d(x, cmd, g, tau, out):
    """eq. ``sys2`` (dynamics.ideal_derivative), into ``out``."""
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    u = x[13]
    u_cmd, ax, ay, az, ex, ey, ez = cmd
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = 2.0 * u * (qx * qz + qw * qy) + ex
    out[4] = 2.0 * u * (qy * qz - qw * qx) + ey
    out[5] = u * (1.0 - 2.0 * (qx * qx + qy * qy)) - g + ez
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[10] = ax
    out[11] = ay
    out[12] = az
    out[13] = -tau * (u - u_cmd)


@njit(cache=True, nogil=True)
def _rotor_d(x, cmd, p, out):
    """dynamics.rotor_derivative, into ``out``."""
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    w0, w1, w2, w3 = x[13], x[14], x[15], x[16]
    c0, c1, c2, c3, ex, ey, ez = cmd
    g, im, kf, km, d, jx, jy, jz, ijx, ijy, ijz, itm = p
    s0, s1, s2, s3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    a = kf * (s0 + s1 + s2 + s3) * im
    dk = d * kf
    tx = dk * (s0 + s1 - s2 - s3)
    ty = dk * (s1 + s2 - s0 - s3)
    tz = km * (s1 + s3 - s0 - s2)
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = 2.0 * a * (qx * qz + qw * qy) + ex
    out[4] = 2.0 * a * (qy * qz - qw * qx) + ey
    out[5] = a * (1.0 - 2.0 * (qx * qx + qy * qy)) - g + ez
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[10] = (tx - (jz - jy) * wy * wz) * ijx
    out[11] = (ty - (jx - jz) * wz * wx) * ijy
    out[12] = (tz - (jy - jx) * wx * wy) * ijz
    out[13] = (c0 - w0) * itm
    out[14] = (c1 - w1) * itm
    out[15] = (c2 - w2) * itm
    out[16] = (c3 - w3) * itm


@njit(cache=True, nogil=True)
def _combine(x0, k1, k2, k3, k4, dt):
    """dynamics.rk4_step's final sum and quaternion renormalisation."""
    n = x0.shape[0]
    h6 = dt / 6.0
    y = np.empty(n)
    for i in range(n):
        y[i] = x0[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    qw, qx, qy, qz = y[6], y[7], y[8], y[9]
    s = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    y[6] = qw * s
    y[7] = qx * s
    y[8] = qy * s
    y[9] = qz * s
    return y


@njit(cache=True, nogil=True)
def _stage(x0, k, h, xs):
    for i in range(x0.shape[0]):
        xs[i] = x0[i] + h * k[i]


@njit(cache=True, nogil=True)
def ideal_rk4(x, cmd, params, dt):
    """One RK4 step of the ideal plant: ``rk4_step(ideal_derivative, x, cmd, params, dt)``."""
    g, tau = params
    x0 = np.empty(14)
    for i in range(14):
        x0[i] = x[i]
    k1 = np.empty(14)
    k2 = np.empty(14)
    k3 = np.empty(14)
    k4 = np.empty(14)
    xs = np.empty(14)
    h2 = 0.5 * dt
    _ideal_d(x0, cmd, g, tau, k1)
    _stage(x0, k1, h2, xs)
    _ideal_d(xs, cmd, g, tau, k2)
    _stage(x0, k2, h2, xs)
    _ideal_d(xs, cmd, g, tau, k3)
    _stage(x0, k3, dt, xs)
    _ideal_d(xs, cmd, g, tau, k4)
    y = _combine(x0, k1, k2, k3, k4, dt)
    return (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11], y[12], y[13])


@njit(cache=True, nogil=True)
def rotor_rk4(x, cmd, params, dt):
    """One RK4 step of the rotor plant: ``rk4_step(rotor_derivative, x, cmd, params, dt)``."""
    x0 = np.empty(17)
    for i in range(17):
        x0[i] = x[i]
    k1 = np.empty(17)
    k2 = np.empty(17)
    k3 = np.empty(17)
    k4 = np.empty(17)
    xs = np.empty(17)
    h2 = 0.5 * dt
    _rotor_d(x0, cmd, params, k1)
    _stage(x0, k1, h2, xs)
    _rotor_d(xs, cmd, params, k2)
    _stage(x0, k2, h2, xs)
    _rotor_d(xs, cmd, params, k3)
    _stage(x0, k3, dt, xs)
    _rotor_d(xs, cmd, params, k4)
    y = _combine(x0, k1, k2, k3, k4, dt)
    return (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11], y[12], y[13],
            y[14], y[15], y[16])


@njit(cache=True, nogil=True)
def mix(u_cmd, ax, ay, az, wx, wy, wz, mp):
    """dynamics.Mixer.thrusts then Mixer.speeds, in one call: ``mp`` is
    ``Mixer.flat()``. Returns ``(f_0..f_3, w_cmd_0..w_cmd_3, saturated)``."""
    mass, jx, jy, jz = mp[0], mp[1], mp[2], mp[3]
    m00, m01, m02, m03 = mp[4], mp[5], mp[6], mp[7]
    m10, m11, m12, m13 = mp[8], mp[9], mp[10], mp[11]
    m20, m21, m22, m23 = mp[12], mp[13], mp[14], mp[15]
    m30, m31, m32, m33 = mp[16], mp[17], mp[18], mp[19]
    fm, ik, wm, yaw_first = mp[20], mp[21], mp[22], mp[23]
    T = mass * u_cmd
    tx = jx * ax + (jz - jy) * wy * wz
    ty = jy * ay + (jx - jz) * wz * wx
    tz = jz * az + (jy - jx) * wx * wy
    b0 = m00 * T + m01 * tx + m02 * ty
    b1 = m10 * T + m11 * tx + m12 * ty
    b2 = m20 * T + m21 * tx + m22 * ty
    b3 = m30 * T + m31 * tx + m32 * ty
    y0, y1, y2, y3 = m03 * tz, m13 * tz, m23 * tz, m33 * tz
    sat = False
    if yaw_first != 0.0:
        if 0.0 <= b0 <= fm and 0.0 <= b1 <= fm and 0.0 <= b2 <= fm and 0.0 <= b3 <= fm:
            s = 1.0
            bs = (b0, b1, b2, b3)
            ys = (y0, y1, y2, y3)
            for i in range(4):
                b = bs[i]
                y = ys[i]
                if y > 0.0:
                    lim = (fm - b) / y
                elif y < 0.0:
                    lim = -b / y
                else:
                    continue
                if lim < s:
                    s = lim
            if s < 1.0:
                sat = True
                y0, y1, y2, y3 = s * y0, s * y1, s * y2, s * y3
        elif tz != 0.0:
            sat = True
            y0 = 0.0
            y1 = 0.0
            y2 = 0.0
            y3 = 0.0
    f0, f1, f2, f3 = b0 + y0, b1 + y1, b2 + y2, b3 + y3
    if f0 < 0.0:
        f0 = 0.0
        sat = True
    elif f0 > fm:
        f0 = fm
        sat = True
    if f1 < 0.0:
        f1 = 0.0
        sat = True
    elif f1 > fm:
        f1 = fm
        sat = True
    if f2 < 0.0:
        f2 = 0.0
        sat = True
    elif f2 > fm:
        f2 = fm
        sat = True
    if f3 < 0.0:
        f3 = 0.0
        sat = True
    elif f3 > fm:
        f3 = fm
        sat = True
    return (f0, f1, f2, f3, min(math.sqrt(f0 * ik), wm), min(math.sqrt(f1 * ik), wm),
            min(math.sqrt(f2 * ik), wm), min(math.sqrt(f3 * ik), wm), sat)


@njit(cache=True, nogil=True)
def rotation_from_quat(qw, qx, qy, qz):
    """dynamics.rotation_from_quat, compiled: ``R_wb`` (row-major 9-tuple) of
    the unit quaternion ``q_wb``, the same expressions in the same order."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


@njit(cache=True, nogil=True)
def rotor_step(x, u_cmd, ax, ay, az, fx, fy, fz, mp, params, dt):
    """RotorPlant.step away from the floor, in one call: :func:`mix` at the
    state's ``omega_b``, then :func:`rotor_rk4` with the speed commands and
    ``f_ext_w / mass`` (``params[1]`` is ``1 / mass``) held. Returns
    ``(x', (f_0..f_3), (w_cmd_0..w_cmd_3), saturated, achieved_u, R_wb', u')``,
    with ``achieved_u = (f_0 + f_1 + f_2 + f_3) / mass``, and the rotation
    (dynamics.rotation_from_quat) and the thrust acceleration (RotorPlant.u,
    ``params[2]`` is k_f) of the new state, which the 500 Hz loop reads next."""
    f0, f1, f2, f3, c0, c1, c2, c3, sat = mix(u_cmd, ax, ay, az, x[10], x[11], x[12], mp)
    im = params[1]
    y = rotor_rk4(x, (c0, c1, c2, c3, fx * im, fy * im, fz * im), params, dt)
    R = rotation_from_quat(y[6], y[7], y[8], y[9])
    w0, w1, w2, w3 = y[13], y[14], y[15], y[16]
    u = params[2] * (w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3) * im
    return y, (f0, f1, f2, f3), (c0, c1, c2, c3), sat, (f0 + f1 + f2 + f3) * im, R, u
