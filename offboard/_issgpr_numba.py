"""Compiled kernels of offboard/issgpr.py (numba), one sample per call.

The same arithmetic as the numpy reference in ``ISSGPR`` (module docstring of
offboard/issgpr.py: the product-form rank-one Cholesky update, the
recursive least-squares weight update, ``f_e`` and its derivatives of eqs.
``eq:modd1`` and ``eq:modd2``), written as loops so that one sample is one
call and one pass over the triangle of ``R``. What differs from the reference
is only the order of the sums inside the dot products and triangular solves
(fixed loops here, OpenBLAS's blocked kernels there; and on a machine where
numpy's cos and sin are its own SIMD versions, their last bit), a few units of
the last place per sample (tests/test_issgpr_kernels.py, the agreement tests).
No fastmath: no reassociation, no fused multiply-add contraction, so the
results do not depend on the CPU's vector width.

This module is imported only through ``offboard.issgpr._kernels()``, which
chooses the cache folder, compiles (or loads from the cache) and falls back to
numpy if anything here fails. The functions below are plain Python until
:func:`build` wraps them with ``numba.njit``; nothing is compiled on import.
"""
from __future__ import annotations

import math


def update_one(Omega, scale, xi, y, R, b, W, work):
    """Fold one sample ``(xi, y)`` into ``R``, ``b``, ``W`` in place; False
    (and nothing touched) if ``xi`` or ``y`` holds a NaN or an Inf.

    ``work`` is scratch of shape (6, max(2N, m)) (rows: phi, w, v, c, d, e).
    Steps, with ``n = 2N`` (see offboard/issgpr.py for the maths):

    1. ``phi = scale [cos(Omega xi); sin(Omega xi)]``;
    2. ``e = y - W^T phi``, the prior error of the sample;
    3. ``w = R^{-T} phi``, forward substitution row by row (axpy on rows of R);
    4. ``d_j = 1 + sum_{k<=j} w_k^2``;
    5. from the last row up, in one pass over row ``j`` of the old ``R``:
       ``v_j = (w_j - sum_{k>j} R_jk v_k) / R_jj`` (so ``v = R^{-1} w = A^{-1} phi``),
       the suffix sum ``c += w_j R_j`` and the new row
       ``R'_j = R_j sqrt(d_{j-1}/d_j) + c w_j / sqrt(d_j d_{j-1})``;
    6. ``W += (v / d_{n-1}) e^T`` (the gain ``k = A'^{-1} phi = A^{-1} phi / (1 + w^T w)``),
       ``b += phi y^T``.
    """
    n = R.shape[0]
    N = n // 2
    dim = xi.shape[0]
    m = y.shape[0]
    for i in range(dim):
        if not math.isfinite(xi[i]):
            return False
    for j in range(m):
        if not math.isfinite(y[j]):
            return False
    phi = work[0, :n]
    w = work[1, :n]
    v = work[2, :n]
    c = work[3, :n]
    d = work[4, :n]
    e = work[5, :m]
    for k in range(N):
        s = 0.0
        for i in range(dim):
            s += Omega[k, i] * xi[i]
        phi[k] = scale * math.cos(s)
        phi[N + k] = scale * math.sin(s)
    # e = y - W^T phi, the prior error
    for j in range(m):
        e[j] = 0.0
    for i in range(n):
        p = phi[i]
        for j in range(m):
            e[j] += p * W[i, j]
    for j in range(m):
        e[j] = y[j] - e[j]
    # w = R^{-T} phi. Inner loops run over slices from index 0: an index that
    # numba cannot prove non-negative gets a wrap-around select per access,
    # which keeps LLVM from vectorising the loop (5x slower here).
    for i in range(n):
        w[i] = phi[i]
    for i in range(n):
        wi = w[i] / R[i, i]
        w[i] = wi
        Ri = R[i, i + 1:]
        wt = w[i + 1:]
        for k in range(Ri.shape[0]):
            wt[k] -= wi * Ri[k]
    acc = 0.0
    for j in range(n):
        acc += w[j] * w[j]
        d[j] = 1.0 + acc
    for k in range(n):
        c[k] = 0.0
    for jj in range(n):
        j = n - 1 - jj
        dj = d[j]
        dp = d[j - 1] if j > 0 else 1.0
        alpha = math.sqrt(dp / dj)
        beta = w[j] / math.sqrt(dj * dp)
        wj = w[j]
        # v_j from the old row j, in eight partial sums: one dependent chain of
        # adds would wait on the add latency (without fastmath LLVM keeps the
        # order, so it does not vectorise a reduction; 8 chains: 1.6x faster than 4).
        Rj = R[j, j + 1:]
        vt = v[j + 1:]
        L = Rj.shape[0]
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
        k = 0
        while k + 7 < L:
            s0 += Rj[k] * vt[k]
            s1 += Rj[k + 1] * vt[k + 1]
            s2 += Rj[k + 2] * vt[k + 2]
            s3 += Rj[k + 3] * vt[k + 3]
            s4 += Rj[k + 4] * vt[k + 4]
            s5 += Rj[k + 5] * vt[k + 5]
            s6 += Rj[k + 6] * vt[k + 6]
            s7 += Rj[k + 7] * vt[k + 7]
            k += 8
        while k < L:
            s0 += Rj[k] * vt[k]
            k += 1
        v[j] = (wj - (((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7)))) / R[j, j]
        # the new row j: suffix sum c += w_j R_j, R'_j = R_j alpha_j + c beta_j
        Rj = R[j, j:]
        cj = c[j:]
        for k in range(Rj.shape[0]):
            r = Rj[k]
            ck = cj[k] + wj * r
            cj[k] = ck
            Rj[k] = r * alpha + ck * beta
    dl = d[n - 1]
    for i in range(n):
        ki = v[i] / dl
        p = phi[i]
        for j in range(m):
            W[i, j] += ki * e[j]
            b[i, j] += p * y[j]
    return True


def predict_one(Omega, scale, W, xi, xi_dot, xi_ddot, order, out):
    """``f``, ``f_dot``, ``f_ddot`` at one input into ``out`` (3, m), rows up to
    ``order`` (0: f; 1: and f_dot; 2: and f_ddot), with ``s = Omega xi``,
    ``r1 = Omega xi_dot``, ``r2 = Omega xi_ddot``::

        f      = scale W^T [cos s; sin s]
        f_dot  = scale W^T [-sin s r1; cos s r1]                         (eq:modd1)
        f_ddot = scale W^T [-sin s r2 - cos s r1^2; cos s r2 - sin s r1^2]  (eq:modd2)
    """
    N = Omega.shape[0]
    dim = Omega.shape[1]
    m = W.shape[1]
    for j in range(m):
        out[0, j] = 0.0
        out[1, j] = 0.0
        out[2, j] = 0.0
    for k in range(N):
        s = 0.0
        for i in range(dim):
            s += Omega[k, i] * xi[i]
        c = math.cos(s)
        sn = math.sin(s)
        for j in range(m):
            out[0, j] += c * W[k, j] + sn * W[N + k, j]
        if order >= 1:
            r1 = 0.0
            for i in range(dim):
                r1 += Omega[k, i] * xi_dot[i]
            for j in range(m):
                out[1, j] += (-sn * r1) * W[k, j] + (c * r1) * W[N + k, j]
            if order >= 2:
                r2 = 0.0
                for i in range(dim):
                    r2 += Omega[k, i] * xi_ddot[i]
                r1sq = r1 * r1
                g = -sn * r2 - c * r1sq
                h = c * r2 - sn * r1sq
                for j in range(m):
                    out[2, j] += g * W[k, j] + h * W[N + k, j]
    for j in range(m):
        out[0, j] *= scale
        out[1, j] *= scale
        out[2, j] *= scale


def chain_pv(Omega, scale, W, xi, xi_dot0, xi_ddot0, cs, out):
    """``ISSGPR.chain_pv`` for one input: ``f`` at ``xi``; then
    ``xi_dot = xi_dot0 + (0, f, 0...)`` (``f`` into slots 3..5, the acceleration
    of eq. ``eq:acc``) and ``f_dot``; then ``xi_ddot = xi_ddot0 + (f, f_dot, 0...)``
    (slots 0..2 and 3..5: acceleration and jerk, eq. ``eq:jerk``) and ``f_ddot``.

    ``cs`` is scratch (3, N) for the cosines, sines and ``Omega xi_dot``; ``xi_dot0`` and
    ``xi_ddot0`` are completed in place (they come back as ``xi_dot`` and
    ``xi_ddot``); ``out`` (3, 3) gets ``f``, ``f_dot``, ``f_ddot``.
    """
    N = Omega.shape[0]
    dim = Omega.shape[1]
    for j in range(3):
        out[0, j] = 0.0
        out[1, j] = 0.0
        out[2, j] = 0.0
    for k in range(N):
        s = 0.0
        for i in range(dim):
            s += Omega[k, i] * xi[i]
        c = math.cos(s)
        sn = math.sin(s)
        cs[0, k] = c
        cs[1, k] = sn
        for j in range(3):
            out[0, j] += c * W[k, j] + sn * W[N + k, j]
    for j in range(3):
        out[0, j] *= scale
        xi_dot0[3 + j] += out[0, j]
        xi_ddot0[j] += out[0, j]
    for k in range(N):
        r1 = 0.0
        for i in range(dim):
            r1 += Omega[k, i] * xi_dot0[i]
        cs[2, k] = r1
        c = cs[0, k]
        sn = cs[1, k]
        for j in range(3):
            out[1, j] += (-sn * r1) * W[k, j] + (c * r1) * W[N + k, j]
    for j in range(3):
        out[1, j] *= scale
        xi_ddot0[3 + j] += out[1, j]
    for k in range(N):
        r1 = cs[2, k]
        r2 = 0.0
        for i in range(dim):
            r2 += Omega[k, i] * xi_ddot0[i]
        c = cs[0, k]
        sn = cs[1, k]
        r1sq = r1 * r1
        g = -sn * r2 - c * r1sq
        h = c * r2 - sn * r1sq
        for j in range(3):
            out[2, j] += g * W[k, j] + h * W[N + k, j]
    for j in range(3):
        out[2, j] *= scale


def train_chain_pv(Omega, scale, x, train, R, b, W, work, cs, out):
    """One pose of the ground's learner in one call (``ISSGPR.train_chain_pv``):
    if ``train``, :func:`update_one` on the pair ``(x[0:d], x[d:d+3])``; then
    :func:`chain_pv` at ``xi = x[d+3:2d+3]`` with ``xi_dot0 = x[2d+3:3d+3]``,
    ``xi_ddot0 = x[3d+3:4d+3]`` (completed in place), into ``out`` (3, 3).
    The same two kernels in the same order as two calls: the same numbers.
    Returns whether the pair was folded in (False without ``train``)."""
    d = Omega.shape[1]
    ok = False
    if train:
        ok = _update_one(Omega, scale, x[0:d], x[d:d + 3], R, b, W, work)
    _chain_pv(Omega, scale, W, x[d + 3:2 * d + 3], x[2 * d + 3:3 * d + 3], x[3 * d + 3:4 * d + 3], cs, out)
    return ok


# what train_chain_pv calls: the plain functions above, until build() puts their compiled
# dispatchers here (numba compiles a call to a global dispatcher into the caller)
_update_one = update_one
_chain_pv = chain_pv

KERNELS = ("update_one", "predict_one", "chain_pv", "train_chain_pv")


def build(cache: bool):
    """``{name: numba.njit(cache=cache)(function)}`` for :data:`KERNELS`, each
    compiled (or loaded from the cache) by one call on small arrays of the
    types the model passes (float64, C-contiguous), so that no pose pays it."""
    import numpy as np
    from numba import njit

    g = globals()
    k = {}
    for name in KERNELS:
        k[name] = njit(cache=cache)(g[name])
        if name in ("update_one", "chain_pv"):
            g["_" + name] = k[name]          # train_chain_pv's callees, compiled (above)
    n, d, m = 2, 6, 3
    Omega, R = np.ones((n, d)), np.eye(2 * n)
    b, W = np.zeros((2 * n, m)), np.zeros((2 * n, m))
    x, y = np.zeros(d), np.zeros(m)
    k["update_one"](Omega, 1.0, x, y, R, b, W, np.empty((6, max(2 * n, m))))
    k["predict_one"](Omega, 1.0, W, x, x, x, 2, np.empty((3, m)))
    k["chain_pv"](Omega, 1.0, W, x, x.copy(), x.copy(), np.empty((3, n)), np.empty((3, 3)))
    k["train_chain_pv"](Omega, 1.0, np.zeros(4 * d + 3), True, R, b, W, np.empty((6, max(2 * n, m))),
                        np.empty((3, n)), np.empty((3, 3)))
    return k
