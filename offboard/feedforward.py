"""The ground's half of the law: the snap feedforward ``s_ff``.

Pure function of the pose, the reference and the disturbance model's output.
"""
from __future__ import annotations

import numpy as np

from offboard.trajectory import Reference


def snap_ff(p_w: np.ndarray, v_w: np.ndarray, ref: Reference, k1: np.ndarray, k2: np.ndarray,
            k3: float, k4: float, f_e: np.ndarray, f_e_dot: np.ndarray, f_e_ddot: np.ndarray
            ) -> np.ndarray:
    """``s_ff`` of the equation just before eq. ``swff``, world frame:

    ``s_ff = -k1 p_err - k2 v_err + k3 (a_des - f_e) + k4 (j_des - f_e_dot)
    + s_des - f_e_ddot``, with ``x_err = x - x_des``.

    The vehicle then closes the acceleration and jerk loops onboard
    (``s = s_ff - k3 (u z + g) - k4 (u_dot z + u z_dot) + f_e_ddot``).
    ``k1``, ``k2`` are the diagonals of the gain matrices; the vectors are
    numpy arrays of shape (3,).

    Per axis in Python floats, the vector form's operations in its order
    (``(-k1) * (p - p_des) - ...``, summed left to right): bit for bit its
    numbers (tests/test_feedforward.py binds the two), without the fourteen
    small-array operations (a numpy call on three numbers costs ~0.5-1 us).
    """
    return np.array(snap_ff_floats(p_w.tolist(), v_w.tolist(), ref.floats(), k1.tolist(), k2.tolist(), k3, k4,
                                   f_e.tolist(), f_e_dot.tolist(), f_e_ddot.tolist()))


def snap_ff_floats(p_w, v_w, ref_floats, k1, k2, k3: float, k4: float, f_e, f_e_dot, f_e_ddot) -> tuple:
    """:func:`snap_ff` on Python floats: every vector a sequence of 3 floats,
    the reference as ``Reference.floats()``; the three components as a tuple
    (the ground's per-pose call, which holds its gains as floats)."""
    p0, p1, p2 = p_w
    v0, v1, v2 = v_w
    (P0, P1, P2), (V0, V1, V2), (a0, a1, a2), (j0, j1, j2), (s0, s1, s2) = ref_floats
    f0, f1, f2 = f_e
    d0, d1, d2 = f_e_dot
    e0, e1, e2 = f_e_ddot
    g0, g1, g2 = k1
    h0, h1, h2 = k2
    return (-g0 * (p0 - P0) - h0 * (v0 - V0) + k3 * (a0 - f0) + k4 * (j0 - d0) + s0 - e0,
            -g1 * (p1 - P1) - h1 * (v1 - V1) + k3 * (a1 - f1) + k4 * (j1 - d1) + s1 - e1,
            -g2 * (p2 - P2) - h2 * (v2 - V2) + k3 * (a2 - f2) + k4 * (j2 - d2) + s2 - e2)


def snap_ff_vector(p_w: np.ndarray, v_w: np.ndarray, ref: Reference, k1: np.ndarray, k2: np.ndarray,
                   k3: float, k4: float, f_e: np.ndarray, f_e_dot: np.ndarray, f_e_ddot: np.ndarray
                   ) -> np.ndarray:
    """:func:`snap_ff` in its vector form, the reference its tests compare with."""
    return (-k1 * (p_w - ref.p_w) - k2 * (v_w - ref.v_w) + k3 * (ref.a_w - f_e)
            + k4 * (ref.j_w - f_e_dot) + ref.s_w - f_e_ddot)
