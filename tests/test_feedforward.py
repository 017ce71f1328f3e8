"""The snap feedforward (offboard/feedforward.py) against the paper.

The paper (text just before eq. ``eq:swff``) defines

    s_ff = -k1 p_err - k2 v_err + k3 (a_des - f_e) + k4 (j_des - f_e_dot) + s_des - f_e_ddot,

``x_err = x - x_des``, and the vehicle closes the rest:
``s = s_ff - k3 (u z + g) - k4 (u_dot z + u z_dot) + f_e_ddot`` (eq. ``eq:swff``),
which is the linear law ``s = -k1 p_err - k2 v_err - k3 a_err - k4 j_err + s_des``
(eq. ``eq:snapcontrol``) with ``a`` and ``j`` from eqs. ``eq:acc``, ``eq:jerk``.
``k1``, ``k2`` are 3x3 gains (diagonal, passed as their diagonals), ``k3``,
``k4`` scalars (isotropic: eq. ``eq:angxybody`` needs ``k3 I``, ``k4 I``).
"""
import numpy as np
import pytest

from configs.schema import load_config
from offboard.feedforward import snap_ff, snap_ff_vector
from offboard.trajectory import Reference


def ref_of(p, v, a, j, s):
    return Reference(*(np.asarray(x, float) for x in (p, v, a, j, s)), 0.0, 0.0, 0.0)


def test_hand_computed_case():
    """One case worked by hand, every term of the formula nonzero in some
    axis and each distinct, so a dropped gain, a dropped disturbance term or
    a flipped sign changes the answer:

    p_err = (1, 0, -1),  -k1 p_err = -(2, 3, 4) * (1, 0, -1)       = (-2,  0,  4)
    v_err = (0, 1, 0),   -k2 v_err = -(1, 1, 2) * (0, 1, 0)        = ( 0, -1,  0)
    k3 (a_des - f_e)     = 5 ((1, 0, 0) - (0, 0, 1))               = ( 5,  0, -5)
    k4 (j_des - f_e_dot) = 0.5 ((0, 0, 2) - (2, 0, 0))             = (-1,  0,  1)
    s_des - f_e_ddot     = (0, 3, 0) - (1, 1, 1)                   = (-1,  2, -1)
    s_ff                                                           = ( 1,  1, -1)
    """
    ref = ref_of(p=(0, 0, 0), v=(0, 1, 0), a=(1, 0, 0), j=(0, 0, 2), s=(0, 3, 0))
    s = snap_ff(np.array([1.0, 0.0, -1.0]), np.array([0.0, 2.0, 0.0]), ref,
                np.array([2.0, 3.0, 4.0]), np.array([1.0, 1.0, 2.0]), 5.0, 0.5,
                f_e=np.array([0.0, 0.0, 1.0]), f_e_dot=np.array([2.0, 0.0, 0.0]),
                f_e_ddot=np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(s, [1.0, 1.0, -1.0], rtol=0, atol=1e-15)


def paper_s_ff(p, v, ref, K1, K2, k3, k4, f, fd, fdd):
    """The paper's formula with the gains as matrices (``K @ x``)."""
    return (-K1 @ (p - ref.p_w) - K2 @ (v - ref.v_w) + k3 * (ref.a_w - f) + k4 * (ref.j_w - fd)
            + ref.s_w - fdd)


@pytest.mark.parametrize("seed", range(5))
def test_random_case_matches_the_paper_and_closes_to_eq_snapcontrol(seed):
    """Random state, reference, disturbance terms and anisotropic gains, with
    the configured gains (``control.k1..k4``) in seed 0:

    1. ``snap_ff`` equals the paper's formula written with ``diag(k1)``,
       ``diag(k2)`` matrices;
    2. completed onboard by eq. ``eq:swff`` with a thrust state ``(u, u_dot,
       z, z_dot)``, it gives the snap of eq. ``eq:snapcontrol`` with
       ``a = u z + g + f_e`` and ``j = u_dot z + u z_dot + f_e_dot`` (eqs.
       ``eq:acc``, ``eq:jerk``): the independent route the paper derives it by,
       in which every disturbance term must cancel exactly.
    Both to 1e-12 relative to the largest term (the configured gains make
    terms of ~1e3)."""
    rng = np.random.default_rng(seed)
    c = load_config().control
    if seed == 0:
        k1, k2, k3, k4 = np.array(c.k1), np.array(c.k2), c.k3, c.k4
    else:
        k1, k2 = rng.uniform(1, 2000, 3), rng.uniform(1, 1000, 3)
        k3, k4 = rng.uniform(1, 300), rng.uniform(1, 40)
    p, v = rng.normal(0, 1, 3), rng.normal(0, 2, 3)
    ref = ref_of(*(rng.normal(0, 3, 3) for _ in range(5)))
    f, fd, fdd = (rng.normal(0, 2, 3) for _ in range(3))
    s = snap_ff(p, v, ref, k1, k2, k3, k4, f, fd, fdd)
    scale = max(np.abs(k1 * (p - ref.p_w)).max(), np.abs(k2 * (v - ref.v_w)).max(), 1.0)
    np.testing.assert_allclose(s, paper_s_ff(p, v, ref, np.diag(k1), np.diag(k2), k3, k4, f, fd, fdd),
                               rtol=0, atol=1e-13 * scale)
    # the vehicle's half, eq. swff, against the linear law eq. snapcontrol
    g = np.array([0.0, 0.0, -c.gravity])
    u, u_dot = rng.uniform(5, 20), rng.normal(0, 5)
    z = rng.normal(0, 1, 3)
    z /= np.linalg.norm(z)
    omega = rng.normal(0, 2, 3)
    z_dot = np.cross(omega, z)
    a = u * z + g + f                                    # eq. acc
    j = u_dot * z + u * z_dot + fd                       # eq. jerk
    s_swff = s - k3 * (u * z + g) - k4 * (u_dot * z + u * z_dot) + fdd
    s_law = (-k1 * (p - ref.p_w) - k2 * (v - ref.v_w) - k3 * (a - ref.a_w) - k4 * (j - ref.j_w) + ref.s_w)
    np.testing.assert_allclose(s_swff, s_law, rtol=0, atol=1e-12 * scale * max(1.0, k3, k4))


def test_each_term_enters_with_its_gain_and_sign():
    """Derivatives of ``s_ff`` by each input, by linearity (one unit input at
    a time from zero): d/dp = -k1, d/dv = -k2, d/da_des = k3, d/df_e = -k3,
    d/dj_des = k4, d/df_e_dot = -k4, d/ds_des = 1, d/df_e_ddot = -1, per axis,
    and nothing crosses axes. A missing gain on a disturbance term (e.g.
    ``- f_e`` for ``- k3 f_e``) fails here even where a hand case might
    balance out."""
    k1, k2, k3, k4 = np.array([2.0, 3.0, 5.0]), np.array([7.0, 11.0, 13.0]), 17.0, 19.0
    Z = np.zeros(3)
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = 1.0
        cases = {"p": (-k1, dict(p=e)), "v": (-k2, dict(v=e)), "a_des": (k3, dict(a=e)),
                 "f_e": (-k3, dict(f=e)), "j_des": (k4, dict(j=e)), "f_e_dot": (-k4, dict(fd=e)),
                 "s_des": (1.0, dict(s=e)), "f_e_ddot": (-1.0, dict(fdd=e)), "p_des": (k1, dict(pd=e)),
                 "v_des": (k2, dict(vd=e))}
        for name, (gain, kw) in cases.items():
            ref = ref_of(kw.get("pd", Z), kw.get("vd", Z), kw.get("a", Z), kw.get("j", Z), kw.get("s", Z))
            s = snap_ff(kw.get("p", Z), kw.get("v", Z), ref, k1, k2, k3, k4,
                        kw.get("f", Z), kw.get("fd", Z), kw.get("fdd", Z))
            want = np.asarray(gain, float) * e
            np.testing.assert_array_equal(s, want, err_msg=f"d s_ff / d {name}[{axis}]")


def test_on_the_reference_without_disturbance_s_ff_is_the_reference_feedforward():
    """On the reference (p = p_des, v = v_des) with ``f_e = 0`` and zero
    derivatives (``compensation: none``, or the ablation's derivatives),
    ``s_ff = k3 a_des + k4 j_des + s_des``: hover gives exactly zero."""
    rng = np.random.default_rng(9)
    ref = ref_of(*(rng.normal(0, 1, 3) for _ in range(5)))
    Z = np.zeros(3)
    k1, k2 = np.array([1040.0, 1040.0, 1900.0]), np.array([600.0, 600.0, 1140.0])
    s = snap_ff(ref.p_w.copy(), ref.v_w.copy(), ref, k1, k2, 190.0, 25.0, Z, Z, Z)
    np.testing.assert_allclose(s, 190.0 * ref.a_w + 25.0 * ref.j_w + ref.s_w, rtol=1e-15, atol=1e-13)
    hover = ref_of((0, 0, 1.5), Z, Z, Z, Z)
    np.testing.assert_array_equal(snap_ff(np.array([0, 0, 1.5]), Z, hover, k1, k2, 190.0, 25.0, Z, Z, Z), Z)


@pytest.mark.parametrize("seed", range(20))
def test_the_per_axis_floats_are_the_vector_form_bit_for_bit(seed):
    """``snap_ff`` (per axis in Python floats) gives the bits of its vector
    form ``snap_ff_vector`` (the numpy expression it replaced), over random
    inputs of mixed magnitudes: the same operations in the same order."""
    rng = np.random.default_rng(seed)
    x = [rng.normal(0, 1, 3) * 10.0 ** rng.integers(-3, 4, 3) for _ in range(10)]
    ref = ref_of(*x[2:7])
    k1, k2 = rng.uniform(0, 2000, 3), rng.uniform(0, 1200, 3)
    k3, k4 = float(rng.uniform(0, 200)), float(rng.uniform(0, 30))
    args = (x[0], x[1], ref, k1, k2, k3, k4, x[7], x[8], x[9])
    assert snap_ff(*args).tobytes() == snap_ff_vector(*args).tobytes()
