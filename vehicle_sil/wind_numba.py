"""The compiled wind force of :mod:`vehicle_sil.kernels` (imported by its
:func:`~vehicle_sil.kernels.load` only, after ``NUMBA_CACHE_DIR`` is set).

:func:`dryden_wind_force` is one period of
:meth:`vehicle_sil.wind.WindDisturbance.force_w` with Dryden turbulence: the
fans' mean field (:func:`vehicle_sil.wind._field_at`), one step of
:class:`vehicle_sil.wind.Dryden3` scaled by it, linear drag and the plate
(the module docstring of :mod:`vehicle_sil.wind`, a. and b.). The same
expressions in the same order, in IEEE double without fast-math, so it
returns the reference's values bit for bit (``tests/test_kernels.py``
checks it). Its arguments are arrays where they can be (numba converts an
array for about the cost of one float, a tuple element by element).
"""
import math

from numba import njit


@njit(cache=True, nogil=True)
def dryden_wind_force(fans, p_w, v_w, R_wb, white, i, st, kc):
    """The force (N, world) of one period; ``st`` (the turbulence's state
    ``eu, xv_0, xv_1, xw_0, xw_1``, then the period's turbulence velocity
    and air velocity, m/s, world) is updated in place.

    ``fans``: one row per fan, ``FanJet._consts`` (the cone flag 1.0 or 0.0);
    ``white[i]``: the period's five N(0, 1) draws (Dryden3's stream);
    ``kc``: ``WindDisturbance._k_consts``, i.e. Dryden3's ``a, b, phi,
    lq (l00, l10, l11), c, axes``, then ``turb_fraction, turb_floor, k_h,
    k_v - k_h, n_b, 0.5 rho C_d A``."""
    px, py, pz = p_w
    ux = 0.0
    uy = 0.0
    uz = 0.0
    for j in range(fans.shape[0]):                  # wind._field_at
        dx = px - fans[j, 0]
        dy = py - fans[j, 1]
        dz = pz - fans[j, 2]
        nx, ny, nz = fans[j, 3], fans[j, 4], fans[j, 5]
        V0, inv_L, r0, tan_a, inv_lat = fans[j, 6], fans[j, 7], fans[j, 8], fans[j, 9], fans[j, 11]
        s = dx * nx + dy * ny + dz * nz
        if s < 0.0:
            continue
        ex = dx - s * nx
        ey = dy - s * ny
        ez = dz - s * nz
        R = r0 + s * tan_a
        if fans[j, 10] != 0.0:
            out = math.sqrt(ex * ex + ey * ey + ez * ez) - R
            V = V0 * math.exp(-s * inv_L - out * inv_lat) if out > 0.0 else V0 * math.exp(-s * inv_L)
        else:
            V = V0 * math.exp(-s * inv_L - (ex * ex + ey * ey + ez * ez) / (R * R))
        ux += V * nx
        uy += V * ny
        uz += V * nz
    # Dryden3.step
    w0, w1, w2, w3, w4 = white[i, 0], white[i, 1], white[i, 2], white[i, 3], white[i, 4]
    a, b, p00, p01, p10, p11, l00, l10, l11, c0, c1 = (kc[0], kc[1], kc[2], kc[3], kc[4], kc[5], kc[6], kc[7],
                                                       kc[8], kc[9], kc[10])
    eu = a * st[0] + b * w0
    v0, v1 = st[1], st[2]
    xv0, xv1 = p00 * v0 + p01 * v1 + l00 * w1, p10 * v0 + p11 * v1 + l10 * w1 + l11 * w2
    v0, v1 = st[3], st[4]
    xw0, xw1 = p00 * v0 + p01 * v1 + l00 * w3, p10 * v0 + p11 * v1 + l10 * w3 + l11 * w4
    st[0] = eu
    st[1] = xv0
    st[2] = xv1
    st[3] = xw0
    st[4] = xw1
    ev = c0 * xv0 + c1 * xv1
    ew = c0 * xw0 + c1 * xw1
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = (kc[11], kc[12], kc[13], kc[14], kc[15], kc[16], kc[17],
                                                   kc[18], kc[19])
    e0 = a00 * eu + a01 * ev + a02 * ew
    e1 = a10 * eu + a11 * ev + a12 * ew
    e2 = a20 * eu + a21 * ev + a22 * ew
    # WindDisturbance.force_w
    frac, floor, kh, kdiff = kc[20], kc[21], kc[22], kc[23]
    bx, by, bz, cplate = kc[24], kc[25], kc[26], kc[27]
    sig = frac * math.sqrt(ux * ux + uy * uy + uz * uz)
    if sig < floor:
        sig = floor
    tx, ty, tz = sig * e0, sig * e1, sig * e2
    st[5] = tx
    st[6] = ty
    st[7] = tz
    ux += tx
    uy += ty
    uz += tz
    st[8] = ux
    st[9] = uy
    st[10] = uz
    vx, vy, vz = v_w
    rx = ux - vx
    ry = uy - vy
    rz = uz - vz
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R_wb
    ka = kdiff * (rx * r02 + ry * r12 + rz * r22)
    fx = kh * rx + ka * r02
    fy = kh * ry + ka * r12
    fz = kh * rz + ka * r22
    nx = r00 * bx + r01 * by + r02 * bz
    ny = r10 * bx + r11 * by + r12 * bz
    nz = r20 * bx + r21 * by + r22 * bz
    vn = rx * nx + ry * ny + rz * nz
    q = cplate * vn * abs(vn)
    return (fx + q * nx, fy + q * ny, fz + q * nz)
