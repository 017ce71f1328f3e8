"""The compiled pose sample of :mod:`vehicle_sil.kernels` (imported by its
:func:`~vehicle_sil.kernels.load` only, after ``NUMBA_CACHE_DIR`` is set).

:func:`pose_ned` is ``VehicleNode._pose_fields`` (the pose the radio pose path
sends, at the pose rate) in one call: the pose noise on the plant's position,
velocity and attitude (:func:`vehicle_sil.sensors.perturb_quaternion`), the
differenced velocity where the ground station differences positions
(:class:`mavlink_dialect.differencing.DifferencedVelocity`), and the frames
of ``ODOMETRY`` (:mod:`mavlink_dialect.frames`: ``enu_to_ned``,
``q_enu_flu_to_ned_frd``, ``flu_to_frd``). The same expressions in the same
order, in IEEE double without fast-math, so it returns the reference's values
bit for bit (``tests/test_kernels.py`` checks it).
"""
from numba import njit


@njit(cache=True, nogil=True)
def pose_ned(x, noise, i, dv, kc):
    """``(p_ned, v_ned, q_ned, w_frd)`` of the plant's state ``x`` (p_w, v_w,
    q_wb, omega_b first) with the pose noise row ``noise[i]`` (position,
    velocity, attitude error: sensors.NoiseBlock). ``kc``: 1.0 to difference
    positions (else 0.0), ``1 / T`` and the filter's gain ``a`` of
    DifferencedVelocity, and frames' ``1/sqrt(2)``; ``dv``: its ``p`` then
    ``v``, updated in place."""
    px, py, pz = x[0] + noise[i, 0], x[1] + noise[i, 1], x[2] + noise[i, 2]
    vx, vy, vz = x[3] + noise[i, 3], x[4] + noise[i, 4], x[5] + noise[i, 5]
    # sensors.perturb_quaternion(q_wb, dx, dy, dz)
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    hx, hy, hz = 0.5 * noise[i, 6], 0.5 * noise[i, 7], 0.5 * noise[i, 8]
    nw = w - qx * hx - qy * hy - qz * hz
    nx = qx + w * hx + qy * hz - qz * hy
    ny = qy + w * hy + qz * hx - qx * hz
    nz = qz + w * hz + qx * hy - qy * hx
    n = (nw * nw + nx * nx + ny * ny + nz * nz) ** -0.5
    q0, q1, q2, q3 = nw * n, nx * n, ny * n, nz * n
    if kc[0] != 0.0:
        # DifferencedVelocity.update(p_meas): v + a ((p - p_prev) / T - v)
        inv, a = kc[1], kc[2]
        v0 = dv[3] + a * ((px - dv[0]) * inv - dv[3])
        v1 = dv[4] + a * ((py - dv[1]) * inv - dv[4])
        v2 = dv[5] + a * ((pz - dv[2]) * inv - dv[5])
        dv[0] = px
        dv[1] = py
        dv[2] = pz
        dv[3] = v0
        dv[4] = v1
        dv[5] = v2
        vx, vy, vz = v0, v1, v2
    # frames._swap_frames (q_enu_flu_to_ned_frd), w >= 0
    s = kc[3]
    a_w = s * (q0 + q3)
    if a_w < 0.0:
        q_ned = (-a_w, -s * (q1 + q2), -s * (q1 - q2), -s * (q0 - q3))
    else:
        q_ned = (a_w, s * (q1 + q2), s * (q1 - q2), s * (q0 - q3))
    return (py, px, -pz), (vy, vx, -vz), q_ned, (x[10], -x[11], -x[12])
