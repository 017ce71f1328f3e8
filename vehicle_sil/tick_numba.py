"""The compiled 500 Hz tick of :mod:`vehicle_sil.kernels` (imported by its
:func:`~vehicle_sil.kernels.load` only, after ``NUMBA_CACHE_DIR`` is set).

:func:`fl_rotor_tick` is steps 4 and 5 of ``VehicleNode._loop`` for the
feedback-linearizing law on the rotor plant away from the floor, in one call
(one dispatch instead of three, and none of the Python between them): the
attitude estimate (:func:`vehicle_sil.sensors.perturb_rotation` of the
plant's ``R_wb`` by the period's noise row), the gyro sample, the law
(:func:`vehicle_sil.law_numba.fl_step`), the wind's force
(:func:`vehicle_sil.wind_numba.dryden_wind_force`, or none in a calm run) and
the plant's step (:func:`vehicle_sil.plant_numba.rotor_step`). The same
expressions in the same order as the Python between them, in IEEE double
without fast-math, so a flight is bit for bit the one the separate calls fly
(``tests/test_kernels.py`` checks it over random states).

numba's cache does not see a change in the kernels this one calls (it
stamps this file only): :func:`vehicle_sil.kernels.load` recompiles it when
their sources changed since it was cached.
"""
from numba import njit

from vehicle_sil.law_numba import fl_step
from vehicle_sil.plant_numba import rotation_from_quat, rotor_step
from vehicle_sil.tick import (C_DT, C_GAIN, C_KC, C_LP, C_MP, C_PARAMS, C_WINDY, ST_HAS_SAT, ST_S_FF, ST_TH,
                              ST_U_SAT, ST_X, ST_YAW_REF)
from vehicle_sil.wind_numba import dryden_wind_force


@njit(cache=True, nogil=True)
def fl_rotor_tick(st, cst, fans, noise, i, white, j, wst):
    """One law period and plant step from the state in ``st`` (layout
    :data:`vehicle_sil.tick.ST_X` and after: the rotor plant's state, the
    law's thrust state ``(u, u_dot, u_des)``,
    the thrust the actuators achieved last period if they saturated and
    whether they did, ``s_ff_w``, ``yaw_ref``), which it advances in place.

    ``noise[i]``: the period's onboard noise row (gyro x, y, z, then the
    attitude error, rad: sensors.NoiseBlock); ``cst``: the constants
    (:data:`vehicle_sil.tick.C_LP` and after); with the wind on (``cst[C_WINDY]``),
    ``fans, white, j, wst``: wind_numba.dryden_wind_force's (``wst`` updated
    in place).

    Returns ``(u_cmd, (u, u_dot, u_des) next, r22 of the estimate, f_ext_w,
    x', (f_0..f_3), (w_cmd_0..w_cmd_3), saturated, achieved_u, u')``: the
    law's output and its next state, what its tilt guard tested, the force
    applied (N, world), and rotor_step's (less R_wb')."""
    x = st[ST_X:ST_X + 17]
    # the plant's R_wb (dynamics.rotation_from_quat of x's q_wb)
    R_wb = rotation_from_quat(x[6], x[7], x[8], x[9])
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R_wb
    # sensors.perturb_rotation(R_wb, dx, dy, dz), and the gyro: omega_b plus its noise
    n0, n1, n2, dx, dy, dz = noise[i, 0], noise[i, 1], noise[i, 2], noise[i, 3], noise[i, 4], noise[i, 5]
    R_est = (r00 + r01 * dz - r02 * dy, r01 - r00 * dz + r02 * dx, r02 + r00 * dy - r01 * dx,
             r10 + r11 * dz - r12 * dy, r11 - r10 * dz + r12 * dx, r12 + r10 * dy - r11 * dx,
             r20 + r21 * dz - r22 * dy, r21 - r20 * dz + r22 * dx, r22 + r20 * dy - r21 * dx)
    omega_b = (x[10] + n0, x[11] + n1, x[12] + n2)
    has_sat = st[ST_HAS_SAT] != 0.0
    s_ff_w = (st[ST_S_FF], st[ST_S_FF + 1], st[ST_S_FF + 2])
    yaw_ref = (st[ST_YAW_REF], st[ST_YAW_REF + 1], st[ST_YAW_REF + 2])
    u_cmd, alpha_b, th = fl_step(st[ST_TH], st[ST_TH + 1], st[ST_TH + 2], omega_b, R_est, s_ff_w, yaw_ref,
                                 cst[C_LP:C_LP + 13], st[ST_U_SAT] if has_sat else 0.0, has_sat)
    if cst[C_WINDY] != 0.0:
        f = dryden_wind_force(fans, (x[0], x[1], x[2]), (x[3], x[4], x[5]), R_wb, white, j, wst,
                              cst[C_KC:C_KC + 28])
    else:
        f = (0.0, 0.0, 0.0)
    y, f_rot, w_cmd, sat, achieved_u, _, u_n = rotor_step(
        x, u_cmd * cst[C_GAIN], alpha_b[0], alpha_b[1], alpha_b[2], f[0], f[1], f[2], cst[C_MP:C_MP + 24],
        cst[C_PARAMS:C_PARAMS + 12], cst[C_DT])
    for k in range(17):
        st[ST_X + k] = y[k]
    st[ST_TH] = th[0]
    st[ST_TH + 1] = th[1]
    st[ST_TH + 2] = th[2]
    st[ST_U_SAT] = achieved_u
    st[ST_HAS_SAT] = 1.0 if sat else 0.0
    return u_cmd, th, R_est[8], f, y, f_rot, w_cmd, sat, achieved_u, u_n
