"""Incremental Sparse Spectrum GP Regression (ISSGPR) for the learned
acceleration error ``f_e(xi)`` (paper, section "Acceleration Model Learning";
Gijsberts and Metta 2013, random Fourier features of Rahimi and Recht 2007).

The model (eq. before ``eq:modd1``)::

    phi(xi) = sigma_f / sqrt(N) [cos(Omega xi); sin(Omega xi)]      (2N,)
    f_e(xi) = W^T phi(xi)                                           (n_outputs,)

with ``Omega = randn(N, d) @ diag(M)``, ``M_j = 1 / l_j`` (the inverse length
scales), and ``W`` (2N x n_outputs) the regularised least-squares solution
``(sigma_n^2 I + sum phi phi^T) W = sum phi y^T``, one column per world axis.
The paper's equations omit ``sigma_f`` (take ``sigma_f = 1``); it is kept here,
consistently in ``phi`` and in every derivative, as the authors' code does.

Incremental solution (the method chosen)
----------------------------------------
We keep the upper Cholesky factor ``R_`` of ``A = sigma_n^2 I + sum phi phi^T``
(``R_ = sigma_n I`` before any data, as the authors' code) and ``b_ = sum phi y^T``.
A sample updates ``R_`` by a rank-one Cholesky update in O(N^2) with *no Python
loop over the 2N columns*, by the product form of Gill, Golub, Murray and
Saunders (1974, "Methods for modifying matrix factorizations", method C1)::

    A + phi phi^T = R^T (I + w w^T) R,   w = R^{-T} phi   (one triangular solve)
    I + w w^T = L D L^T,  d_j = 1 + sum_{k<=j} w_k^2 (d_{-1} = 1),  D_j = d_j / d_{j-1},
                          L_ij = w_i w_j / d_j  (i > j)
    R' = D^{1/2} L^T R,   row j:  R'_j = sqrt(D_j) (R_j + (w_j / d_j) sum_{i>j} w_i R_i)
                                       = R_j / sqrt(D_j) + w_j / sqrt(d_j d_{j-1}) C_j,
                          C_j = sum_{i>=j} w_i R_i

The suffix sums ``C_j`` are one reversed ``numpy.cumsum`` over the rows of
``w[:, None] * R``: O(N^2) work in a handful of numpy calls, done in place in
``R_`` and one scratch array. The diagonal of ``R'`` is ``sqrt(D_j) R_jj``
(a sum of two positive terms, ``D_j >= 1``), so the factor stays positive
definite and its diagonal can only grow; the strict lower triangle stays exactly
zero. We chose this over Sherman-Morrison on ``P = A^{-1}``: it needs no
periodic re-factorisation (Sherman-Morrison subtracts at every sample,
``P' = P - P phi phi^T P / (1 + phi^T P phi)``, so its round-off accumulates
and ``P`` can drift from symmetric positive definite; here a factor whose
``R^T R`` is positive definite by construction is updated), it keeps what the
paper and the authors' code describe (a Cholesky factor with rank-one
updates), and after thousands of samples ``R_^T R_`` matches the batch ``A``
to ~1e-14 relative, and ``W_`` a batch ``numpy.linalg.solve`` to about
``cond(A) * 1e-16`` (1e-14 at cond 1e3, 3e-8 at cond 3e9), the accuracy of any
backward-stable solver (see the tests).

Weights by recursive least squares: ``W`` solves ``A W = b``; after the sample
``A' = A + phi phi^T``, ``b' = b + phi y^T``, so ``A' W' = A' W + phi (y^T - phi^T W)``::

    W' = W + k e^T,   e = y - W^T phi (the prior error),   k = A'^{-1} phi
    k = A^{-1} phi / (1 + phi^T A^{-1} phi) = R^{-1} w / (1 + w^T w) = R^{-1} w / d_{2N-1}

(the Sherman-Morrison identity applied to the one vector ``phi``, with the
factor itself: no inverse is carried from sample to sample, so what is said
above of ``P`` does not apply; ``w`` is the one of the Cholesky update and
``d_{2N-1} = 1 + w^T w >= 1``, no cancellation). That is one triangular solve
with the factor before its update (``R^{-1} w``) on top of the one the factor
update needs (``R^{-T} phi``), where solving ``R^T R W' = b'`` afresh took two
per output column (six): 2 solves a sample instead of 7. ``b_`` is still kept,
for the record, the tests and :meth:`ISSGPR.solve_weights`. The recursion does
not drift: an error in ``W`` is multiplied by ``I - k phi^T = A'^{-1} A`` at
each sample, a contraction in the ``A`` norm. After 10000 samples ``W_`` is
closer to a batch ``numpy.linalg.solve`` than the fresh solve from ``b`` was
(4e-15 against 5e-14 relative at cond(A) = 30, 9e-15 against 1e-13 at 230,
1.6e-11 against 1.1e-10 at 1e6), and differs from the fresh solve's ``W_`` by
6e-14, 1.3e-13 and 1.4e-10 there (largest difference over largest entry; the
only numbers this change moved: ``R_`` and ``b_`` are bit for bit those of the
fresh-solve code). Each sample costs O(N^2) and no
sample is ever revisited or stored.

Compiled kernels
----------------
With numba installed, one sample's update, ``predict`` at one input and
:meth:`ISSGPR.chain_pv` run as compiled loops (offboard/_issgpr_numba.py: the
same formulas, one pass over the triangle of ``R`` for the update), and
:meth:`ISSGPR.train_chain_pv`, the ground's pose (an update, then ``chain_pv``),
as one compiled call of the two. The numpy
code below is the reference and the fallback: it runs when numba is missing or
fails to load, with ``QUADFL_NO_NUMBA=1`` in the environment, or with
``offboard.issgpr.USE_NUMBA = False``. The two differ only in the order of the
sums inside dot products and triangular solves: a few units in the last place
per sample; after thousands of samples ``W_`` differs by <= 2e-15 relative at
cond(A) <= 1e3 and 1.4e-13 at 5e5, ``f`` and its derivatives by <= 2e-15
(tests/test_issgpr_kernels.py). numba is imported when the first model is made (not when
this module is), and its compiled code is cached (:func:`kernel_info`).

Frames and units: with the paper's features (``features_pv``) the inputs are
position ``p_w`` [m] and velocity ``v_w`` [m/s] in the world ENU frame, and the
outputs are the acceleration error ``f_e`` [m/s^2], world ENU, one column per
axis. Length scales carry the units of their input dimension.

Pure numpy/scipy (numba optional); no sockets, no clocks; files only in
``save``/``load`` (and numba's cache of compiled code).
"""
from __future__ import annotations

import math
import numbers
import os
import sys
import tempfile
import zipfile
from collections.abc import Sequence

import numpy as np

from offboard.hyperparams import nonnegative_int, positive_float, positive_int

FORMAT_NAME = "quadfl.offboard.issgpr"
FORMAT_VERSION = 1

__all__ = ["ISSGPR", "Jet", "features_pv", "features_pv_yaw", "feature_rates_pv", "feature_rates_pv_yaw",
           "training_target", "FORMAT_VERSION", "USE_NUMBA", "kernel_info"]


# ---------------------------------------------------------- numba kernels ---

USE_NUMBA: bool | None = None
"""None (the default): the compiled kernels if numba loads and the environment
had no ``QUADFL_NO_NUMBA=1`` (other than empty or 0) when this module was
imported; False: always the numpy reference; True: the kernels if numba loads,
whatever the environment. Read at every call, so a test can switch it
(``monkeypatch.setattr(issgpr, "USE_NUMBA", False)``)."""

_ENV_NO_NUMBA = os.environ.get("QUADFL_NO_NUMBA", "") not in ("", "0")

_KERNELS = None                 # None: not tried yet; {}: tried and failed; else name -> compiled function
_INFO: dict = {}


def _writable(folder: str) -> bool:
    """Whether ``folder`` exists or can be made, and a file can be written in it
    (numba's own test: ``os.access`` is not enough on read-only mounts)."""
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
        return True
    except OSError:
        return False


def _cache_dir() -> str | None:
    """The folder for numba's cache, chosen before numba is imported:
    ``NUMBA_CACHE_DIR`` if the environment sets it (and it is writable);
    numba's default next to the source (``offboard/__pycache__``) if writable;
    else ``$XDG_CACHE_HOME/quadfl/numba`` (``~/.cache``), else one under the
    temporary folder, set as ``NUMBA_CACHE_DIR``. None: nowhere writable, so no
    cache (each process compiles again)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return env if _writable(env) else None
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    if _writable(here):
        return here
    user = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    for folder in (os.path.join(user, "quadfl", "numba"),
                   os.path.join(tempfile.gettempdir(), f"quadfl-numba-{uid}")):
        if _writable(folder):
            os.environ["NUMBA_CACHE_DIR"] = folder
            if "numba" in sys.modules:          # numba read its config already: tell it too
                sys.modules["numba"].config.CACHE_DIR = folder
            return folder
    return None


def _load_kernels() -> dict:
    """Import numba, compile (or load from the cache) the kernels of
    offboard/_issgpr_numba.py; ``{}`` if numba is missing or anything fails
    (the numpy reference then runs, silently; :func:`kernel_info` says why)."""
    info = {"backend": "numpy", "reason": None, "cache_dir": None, "from_cache": 0}
    try:
        cache = _cache_dir()
        info["cache_dir"] = cache
        from configs.jit import import_numba
        numba = import_numba()          # without its BLAS probe: 0.1 s of the start (configs/jit.py)

        from offboard import _issgpr_numba
        kernels = _issgpr_numba.build(cache=cache is not None)
        info["backend"] = f"numba {numba.__version__}"
        info["from_cache"] = sum(1 for f in kernels.values() if sum(f.stats.cache_hits.values()))
    except Exception as exc:  # noqa: BLE001 -- missing, broken install, LLVM failure: the numpy path
        info["reason"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        kernels = {}
    _INFO.clear()
    _INFO.update(info)
    return kernels


def _kernels() -> dict | None:
    """The compiled kernels, or None for the numpy reference (:data:`USE_NUMBA`)."""
    global _KERNELS
    use = USE_NUMBA
    if use is False or (use is None and _ENV_NO_NUMBA):
        return None
    if _KERNELS is None:
        _KERNELS = _load_kernels()
    return _KERNELS or None


def kernel_info() -> dict:
    """Which path runs: ``backend`` ("numba X.Y" or "numpy"), ``reason`` (why
    numpy, if numba failed), ``cache_dir`` (None: no cache) and ``from_cache``
    (how many of the kernels the cache served rather than compiled). Loads the
    kernels if no model has yet; with ``QUADFL_NO_NUMBA=1`` or ``USE_NUMBA =
    False``: backend "numpy" and the reason. (What loading costs is timed from
    outside, by tools/bench_issgpr.py: this module has no clock.)"""
    if _kernels() is None and not _INFO.get("reason"):
        return {"backend": "numpy", "reason": "QUADFL_NO_NUMBA=1 or USE_NUMBA = False", "cache_dir": None,
                "from_cache": 0}
    return dict(_INFO)


# ------------------------------------------------------------ validation ---

def _length_scales(value) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"length_scales must be a sequence of positive finite numbers, got {value!r}")
    arr = np.asarray(value)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"length_scales must be a non-empty 1-D sequence, got shape {arr.shape}")
    return tuple(positive_float(f"length_scales[{i}]", v) for i, v in enumerate(value))


# ---------------------------------------------------------------- model ---

_DTRSV = None


def _load_dtrsv():
    """scipy's BLAS ``dtrsv``, imported on first use, not with the module: a
    ground without a learner (fl, fl+l1) then never imports scipy.linalg,
    a third of a second of its start-up."""
    global _DTRSV
    from scipy.linalg.blas import dtrsv
    _DTRSV = dtrsv
    return dtrsv


def _solve_rt(R: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``R^T x = b`` for upper-triangular, C-ordered ``R``, by BLAS ``dtrsv`` on
    ``R.T`` (a Fortran-ordered view of the lower factor, so nothing is copied):
    about 3 us against ~30 us through ``solve_triangular``'s checks."""
    return (_DTRSV or _load_dtrsv())(R.T, b, lower=1, trans=0)


def _solve_r(R: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``R x = b`` for upper-triangular, C-ordered ``R`` (see :func:`_solve_rt`)."""
    return (_DTRSV or _load_dtrsv())(R.T, b, lower=1, trans=1)


class ISSGPR:
    """Incremental sparse spectrum GP regression, shaped like a scikit-learn
    estimator (hyper-parameters only in the constructor, learned state in
    attributes with a trailing underscore, ``partial_fit``/``fit``/``predict``).

    Parameters
    ----------
    n_features : int
        ``N``, the number of random frequencies; the feature vector has 2N entries.
    length_scales : sequence of float
        Characteristic length scale ``l_j`` of each input dimension, in that
        dimension's units (``d = len(length_scales)``); ``M_j = 1 / l_j``.
    sigma_f : float
        Signal amplitude; scales ``phi`` (the paper's equations use 1).
    sigma_n : float
        Noise level; the regulariser is ``sigma_n^2 I``.
    n_outputs : int
        Number of output columns (3: one per world axis).
    seed : int
        Seed of ``numpy.random.default_rng`` drawing ``Omega_``; a seed fixes it.

    Attributes
    ----------
    Omega_ : ndarray, shape (N, d)
        Random frequencies, ``randn(N, d) @ diag(1 / length_scales)``.
    R_ : ndarray, shape (2N, 2N)
        Upper Cholesky factor of ``A = sigma_n^2 I + sum phi phi^T``; updated
        in place (copy it to keep a snapshot).
    b_ : ndarray, shape (2N, n_outputs)
        ``sum phi y^T``.
    W_ : ndarray, shape (2N, n_outputs)
        Weights, ``A^{-1} b``; updated in place.
    n_samples_ : int
        Accepted samples folded in.
    n_rejected_ : int
        Samples rejected for containing NaN or Inf.

    Notes
    -----
    The model is usable before any data (``W_ = 0`` so ``f_e = 0``): an online
    learner streams its prediction from the first pose.
    """

    def __init__(self, n_features: int = 50, length_scales=(1.0,) * 6, sigma_f: float = 1.0,
                 sigma_n: float = 0.1, n_outputs: int = 3, seed: int = 0):
        self.n_features = positive_int("n_features", n_features)
        self.length_scales = _length_scales(length_scales)
        self.sigma_f = positive_float("sigma_f", sigma_f)
        self.sigma_n = positive_float("sigma_n", sigma_n)
        self.n_outputs = positive_int("n_outputs", n_outputs)
        self.seed = nonnegative_int("seed", seed)
        self.reset()

    # ------------------------------------------------------------ params ---

    @property
    def n_inputs(self) -> int:
        """``d``, the input dimension (``len(length_scales)``)."""
        return len(self.length_scales)

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's hyper-parameters (scikit-learn convention)."""
        return {"n_features": self.n_features, "length_scales": self.length_scales,
                "sigma_f": self.sigma_f, "sigma_n": self.sigma_n, "n_outputs": self.n_outputs,
                "seed": self.seed}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"ISSGPR({args})"

    def reset(self) -> "ISSGPR":
        """Forget all data: draw ``Omega_`` from the seed, ``R_ = sigma_n I``, ``b_ = W_ = 0``."""
        n, d, m = self.n_features, self.n_inputs, self.n_outputs
        rng = np.random.default_rng(self.seed)
        inv_l = 1.0 / np.asarray(self.length_scales)
        self.Omega_ = rng.standard_normal((n, d)) * inv_l          # = randn(N, d) @ diag(M)
        self.R_ = self.sigma_n * np.eye(2 * n)
        self.b_ = np.zeros((2 * n, m))
        self.W_ = np.zeros((2 * n, m))
        self.n_samples_ = 0
        self.n_rejected_ = 0
        self._scale = self.sigma_f / math.sqrt(n)
        self._work = None
        # the compiled kernels' scratch (not state: every call overwrites what it uses)
        self._kwork = np.empty((6, max(2 * n, m)))
        self._kcs = np.empty((3, n))
        _kernels()                      # numba loads with the first model, not at its first sample
        return self

    # ---------------------------------------------------------- features ---

    def features(self, xi: np.ndarray) -> np.ndarray:
        """``phi(xi) = sigma_f / sqrt(N) [cos(Omega xi); sin(Omega xi)]``.

        Parameters
        ----------
        xi : array_like, shape (d,) or (n, d)

        Returns
        -------
        ndarray, shape (2N,) or (n, 2N)
        """
        s = self._check_xi(xi) @ self.Omega_.T
        return self._scale * np.concatenate((np.cos(s), np.sin(s)), axis=-1)

    # ------------------------------------------------------------ update ---

    def update(self, xi, y):
        """Fold in one sample ``(xi, y)`` or a batch, in O(N^2) per sample.

        Rank-one update of the Cholesky factor ``R_`` and the recursive
        least-squares step ``W_ += k e^T`` (module docstring), both in place.

        Parameters
        ----------
        xi : array_like, shape (d,) or (n, d)
        y : array_like, shape (n_outputs,) or (n, n_outputs)
            The target, e.g. ``training_target(...)`` [m/s^2, world].

        Returns
        -------
        bool or ndarray of bool, shape (n,)
            Whether each sample was accepted. A sample with a NaN or Inf in
            ``xi`` or ``y`` is not folded in and counts in ``n_rejected_``.
        """
        xi = np.asarray(xi, dtype=float)
        y = np.asarray(y, dtype=float)
        d, m = self.n_inputs, self.n_outputs
        if xi.shape == (d,) and y.shape == (m,):
            return self._update_one(xi, y)
        if xi.ndim == 2 and xi.shape[1] == d and y.shape == (xi.shape[0], m):
            return np.array([self._update_one(xi[k], y[k]) for k in range(xi.shape[0])], dtype=bool)
        raise ValueError(f"update needs xi (d,) and y (n_outputs,) or xi (n, d) and y (n, n_outputs) "
                         f"with d={d}, n_outputs={m}; got {xi.shape} and {y.shape}")

    def partial_fit(self, X, Y) -> "ISSGPR":
        """scikit-learn spelling of ``update`` for a batch; returns ``self``."""
        self.update(np.atleast_2d(X), np.atleast_2d(Y))
        return self

    def fit(self, X, Y) -> "ISSGPR":
        """Forget all data (``reset``) then ``partial_fit(X, Y)``; returns ``self``."""
        return self.reset().partial_fit(X, Y)

    def _update_one(self, xi: np.ndarray, y: np.ndarray) -> bool:
        k = _kernels()
        if k is not None:
            # the same steps, compiled (offboard/_issgpr_numba.py); it checks finiteness first
            if k["update_one"](self.Omega_, self._scale, xi, y, self.R_, self.b_, self.W_, self._kwork):
                self.n_samples_ += 1
                return True
            self.n_rejected_ += 1
            return False
        if not (np.isfinite(xi).all() and np.isfinite(y).all()):
            self.n_rejected_ += 1
            return False
        s = self.Omega_ @ xi
        phi = self._scale * np.concatenate((np.cos(s), np.sin(s)))
        R = self.R_
        e = y - phi @ self.W_                       # prior error of the sample
        # w = R^{-T} phi, so that A + phi phi^T = R^T (I + w w^T) R; v = R^{-1} w = A^{-1} phi
        # (with the factor before the update).
        w = _solve_rt(R, phi)
        v = _solve_r(R, w)
        d = 1.0 + np.cumsum(w * w)                  # d_j; d_{-1} = 1
        d_prev = np.empty_like(d)
        d_prev[0] = 1.0
        d_prev[1:] = d[:-1]
        # C_j = sum_{i>=j} w_i R_i (inclusive suffix sums of rows), then
        # R'_j = sqrt(D_j) (R_j + (w_j/d_j)(C_j - w_j R_j)) = R_j / sqrt(D_j) + w_j / sqrt(d_j d_{j-1}) C_j,
        # computed in place (the diagonal is a sum of two positive terms: no cancellation).
        C = self._work_buffer()
        np.multiply(w[:, None], R, out=C)
        np.cumsum(C[::-1], axis=0, out=C[::-1])
        C *= (w / np.sqrt(d * d_prev))[:, None]
        R *= np.sqrt(d_prev / d)[:, None]
        R += C
        # W' = W + k e^T with the gain k = A'^{-1} phi = v / (1 + w^T w) (module docstring)
        self.W_ += np.outer(v / d[-1], e)
        self.b_ += np.outer(phi, y)
        self.n_samples_ += 1
        return True

    def _work_buffer(self) -> np.ndarray:
        """Scratch (2N, 2N) array for the suffix sums, kept to spare an allocation
        per sample (not state: every update overwrites all of it)."""
        if self._work is None or self._work.shape != self.R_.shape:
            self._work = np.empty_like(self.R_)
        return self._work

    def solve_weights(self) -> np.ndarray:
        """``W = R^{-1} R^{-T} b_`` solved afresh from the factor (two triangular
        solves per output column), what ``W_`` tracks sample by sample; for checks.

        Per column (BLAS level 2, ``trsv``) rather than one multi-column solve
        (level 3, ``trsm``): OpenBLAS runs ``trsm`` multi-threaded, and with the
        cores busy (the vehicle process, other work) its threads wait on each
        other. Measured on a 2-core machine with both cores busy, N = 100: a
        whole ``update`` (when it solved afresh each sample) took ~17 ms with
        two ``trsm`` calls (~2.6 ms each) and ~0.6 ms with six ``trsv`` calls;
        unloaded, the two are about equal.
        """
        R, b = self.R_, self.b_
        W = np.empty_like(b)
        for k in range(b.shape[1]):
            W[:, k] = _solve_r(R, _solve_rt(R, b[:, k]))
        return W

    # ----------------------------------------------------------- predict ---

    def predict(self, xi, xi_dot=None, xi_ddot=None):
        """``f_e`` and, by the chain rule through eqs. ``eq:modd1`` and ``eq:modd2``,
        its first two time derivatives.

        ``f_dot = J xi_dot`` and ``f_ddot = J xi_ddot + xi_dot^T H xi_dot``
        (per output), computed without forming ``J`` or ``H``: with
        ``s = Omega xi``, ``r1 = Omega xi_dot``, ``r2 = Omega xi_ddot``
        and ``a = sigma_f / sqrt(N)``::

            f      = a W^T [cos s; sin s]
            f_dot  = a W^T [-sin s * r1; cos s * r1]
            f_ddot = a W^T [-sin s * r2 - cos s * r1^2; cos s * r2 - sin s * r1^2]

        Parameters
        ----------
        xi : array_like, shape (d,) or (n, d)
            Model input (e.g. ``features_pv(p_w, v_w)``).
        xi_dot, xi_ddot : array_like, same shape as ``xi``, optional
            Its first and second time derivatives (e.g. ``feature_rates_pv``).

        Returns
        -------
        f, f_dot, f_ddot : ndarray, shape (n_outputs,) or (n, n_outputs)
            ``f_dot`` is None without ``xi_dot``; ``f_ddot`` is None without
            ``xi_ddot``. Units: those of ``y`` (m/s^2, m/s^3, m/s^4 for ``f_e``).
        """
        xi = self._check_xi(xi)
        if xi_dot is None and xi_ddot is not None:
            raise ValueError("predict: xi_ddot needs xi_dot (f_ddot = J xi_ddot + xi_dot^T H xi_dot)")
        if xi.ndim == 1:
            k = _kernels()
            if k is not None:
                xd = xi if xi_dot is None else self._check_xi(xi_dot, xi.shape, "xi_dot")
                xdd = xd if xi_ddot is None else self._check_xi(xi_ddot, xi.shape, "xi_ddot")
                order = 0 if xi_dot is None else (1 if xi_ddot is None else 2)
                out = np.empty((3, self.n_outputs))
                k["predict_one"](self.Omega_, self._scale, self.W_, xi, xd, xdd, order, out)
                return out[0], (out[1] if order >= 1 else None), (out[2] if order >= 2 else None)
        W = self.W_
        s = xi @ self.Omega_.T
        c, sn = np.cos(s), np.sin(s)
        a = self._scale
        f = a * (np.concatenate((c, sn), axis=-1) @ W)
        if xi_dot is None:
            return f, None, None
        r1 = self._check_xi(xi_dot, xi.shape, "xi_dot") @ self.Omega_.T
        f_dot = a * (np.concatenate((-sn * r1, c * r1), axis=-1) @ W)
        if xi_ddot is None:
            return f, f_dot, None
        r2 = self._check_xi(xi_ddot, xi.shape, "xi_ddot") @ self.Omega_.T
        r1sq = r1 * r1
        f_ddot = a * (np.concatenate((-sn * r2 - c * r1sq, c * r2 - sn * r1sq), axis=-1) @ W)
        return f, f_dot, f_ddot

    def jet(self, xi) -> "Jet":
        """The model at one input ``xi`` (shape (d,)), its sines and cosines
        computed once, for a caller whose ``xi_dot`` depends on ``f`` and whose
        ``xi_ddot`` depends on ``f_dot`` (the ground: ``a = u z + g + f``,
        ``j = u_dot z + u z_dot + f_dot``): ``j = model.jet(xi)``, then ``j.f``,
        ``j.rate(xi_dot)``, ``j.accel(xi_ddot)``. Same numbers as ``predict``
        with the same arguments, a third of its cost when chained. For inputs
        that begin with ``(p, v)`` :meth:`chain_pv` does that chain in one call
        (compiled, with numba); this is its numpy reference."""
        return Jet(self, self._check_xi(xi, (self.n_inputs,)))

    def chain_pv(self, xi, xi_dot0, xi_ddot0, in_place: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``f``, ``f_dot``, ``f_ddot`` at one input whose derivatives depend on
        ``f`` itself, as the ground's do: for inputs that begin with ``(p, v)``
        (``features_pv``, ``features_pv_yaw``) and 3 outputs, ``xi_dot = (v, a,
        ...)`` and ``xi_ddot = (a, j, ...)`` with ``a = a0 + f`` (eq. ``eq:acc``)
        and ``j = j0 + f_dot`` (eq. ``eq:jerk``). The caller passes what does
        not depend on ``f``: ``xi_dot0 = (v, a0, ...)``, ``xi_ddot0 = (a0, j0,
        ...)``; then, in order,

            f      = f(xi)
            xi_dot = xi_dot0 + (0, f, 0...),       f_dot  = J xi_dot                        (eq:modd1)
            xi_ddot = xi_ddot0 + (f, f_dot, 0...), f_ddot = J xi_ddot + xi_dot^T H xi_dot   (eq:modd2)

        The numbers of ``jet(xi)`` with ``rate`` and ``accel`` so chained (the
        numpy reference computes exactly that), in one compiled call when the
        kernels are loaded. ``xi_dot0`` and ``xi_ddot0`` are not modified,
        unless ``in_place``: then, given as float64 arrays, they are completed in
        place (they come back as ``xi_dot`` and ``xi_ddot``), sparing their
        copies to a caller that made them for this call.

        Parameters
        ----------
        xi, xi_dot0, xi_ddot0 : array_like, shape (d,), d >= 6
        in_place : bool
            Complete ``xi_dot0`` and ``xi_ddot0`` in place rather than in copies.

        Returns
        -------
        f, f_dot, f_ddot : ndarray, shape (3,)
        """
        d = self.n_inputs
        if self.n_outputs != 3 or d < 6:
            raise ValueError(f"chain_pv needs 3 outputs and inputs beginning with (p, v) (d >= 6); "
                             f"this model has {self.n_outputs} outputs and d = {d}")
        xi = self._check_xi(xi, (d,))
        xd = self._check_xi(xi_dot0, (d,), "xi_dot0")             # completed below: copied unless in_place
        xdd = self._check_xi(xi_ddot0, (d,), "xi_ddot0")
        if not in_place:
            xd, xdd = np.array(xd), np.array(xdd)
        k = _kernels()
        if k is not None:
            out = np.empty((3, 3))
            k["chain_pv"](self.Omega_, self._scale, self.W_, xi, xd, xdd, self._kcs, out)
            return out[0], out[1], out[2]
        jet = Jet(self, xi)
        f = jet.f
        xd[3:6] += f
        f_dot = jet.rate(xd)
        xdd[0:3] += f
        xdd[3:6] += f_dot
        return f, f_dot, jet.accel(xdd)

    def train_chain_pv(self, x: np.ndarray, train: bool) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
        """The ground's learner for one pose, in one compiled call when the
        kernels are loaded: ``update(x[0:d], x[d:d+3])`` if ``train`` (the pair
        this pose completes), then ``chain_pv(x[d+3:2d+3], x[2d+3:3d+3],
        x[3d+3:4d+3], in_place=True)`` (``f`` and its derivatives at the pose,
        eqs. ``eq:modd1``, ``eq:modd2``). The same steps in the same order as
        the two calls, so the same numbers; the numpy reference makes exactly
        those two calls.

        Parameters
        ----------
        x : ndarray, float64, shape (4 d + 3,)
            ``(mid, y, xi, xi_dot0, xi_ddot0)`` laid end to end (``mid``, ``y``
            ignored without ``train``); its last two parts are completed in
            place (``chain_pv``'s ``in_place``).
        train : bool

        Returns
        -------
        accepted, f, f_dot, f_ddot
            ``accepted``: whether the pair was folded in (False without
            ``train``, or for a non-finite pair, counted in ``n_rejected_``).
        """
        d = len(self.length_scales)
        if x.ndim != 1 or x.shape[0] != 4 * d + 3 or x.dtype.char != "d" or self.n_outputs != 3 or d < 6:
            raise ValueError(f"train_chain_pv needs 3 outputs, d >= 6 and x float64 of shape (4 d + 3,); "
                             f"this model has {self.n_outputs} outputs, d = {d}; x {x.dtype} {x.shape}")
        k = _kernels()
        if k is None:
            ok = self._update_one(x[:d], x[d:d + 3]) if train else False
            xi, xd, xdd = x[d + 3:2 * d + 3], x[2 * d + 3:3 * d + 3], x[3 * d + 3:]
            return (ok, *self.chain_pv(xi, xd, xdd, in_place=True))
        out = np.empty((3, 3))
        ok = k["train_chain_pv"](self.Omega_, self._scale, x, train, self.R_, self.b_, self.W_, self._kwork,
                                 self._kcs, out)
        if train:
            if ok:
                self.n_samples_ += 1
            else:
                self.n_rejected_ += 1
        return ok, out[0], out[1], out[2]

    def jacobian(self, xi) -> np.ndarray:
        """``d f / d xi`` (eq. ``eq:modd1``, times ``sigma_f``).

        ``d f / d xi_i = sigma_f/sqrt(N) W^T [-sin(Omega xi) * Omega_i; cos(Omega xi) * Omega_i]``

        Parameters
        ----------
        xi : array_like, shape (d,) or (n, d)

        Returns
        -------
        ndarray, shape (n_outputs, d) or (n, n_outputs, d)
        """
        xi = self._check_xi(xi)
        s = xi @ self.Omega_.T
        N = self.n_features
        Wc, Ws = self.W_[:N], self.W_[N:]
        g = self._scale * (-np.sin(s)[..., :, None] * Wc + np.cos(s)[..., :, None] * Ws)   # (..., N, m)
        return np.einsum("...km,ki->...mi", g, self.Omega_)

    def hessian(self, xi) -> np.ndarray:
        """``d^2 f / d xi_i d xi_j`` (eq. ``eq:modd2``, times ``sigma_f``).

        ``sigma_f/sqrt(N) W^T [-cos(Omega xi) * Omega_i * Omega_j; -sin(Omega xi) * Omega_i * Omega_j]``

        Parameters
        ----------
        xi : array_like, shape (d,) or (n, d)

        Returns
        -------
        ndarray, shape (n_outputs, d, d) or (n, n_outputs, d, d)
        """
        xi = self._check_xi(xi)
        s = xi @ self.Omega_.T
        N = self.n_features
        Wc, Ws = self.W_[:N], self.W_[N:]
        h = -self._scale * (np.cos(s)[..., :, None] * Wc + np.sin(s)[..., :, None] * Ws)   # (..., N, m)
        return np.einsum("...km,ki,kj->...mij", h, self.Omega_, self.Omega_)

    def _check_xi(self, xi, shape=None, name="xi") -> np.ndarray:
        xi = np.asarray(xi, dtype=float)
        if shape is not None:
            if xi.shape != shape:
                raise ValueError(f"{name} must have the shape of xi {shape}, got {xi.shape}")
        elif xi.ndim not in (1, 2) or xi.shape[-1] != self.n_inputs:
            raise ValueError(f"{name} must have shape (d,) or (n, d) with d={self.n_inputs}, got {xi.shape}")
        return xi

    # ------------------------------------------------------- persistence ---

    def save(self, path) -> None:
        """Write hyper-parameters and the whole learned state to ``path`` (``numpy.savez``,
        no pickle; written to exactly ``path``, no ``.npz`` suffix added)."""
        with open(path, "wb") as fh:
            np.savez(fh, format_name=np.array(FORMAT_NAME), format_version=np.array(FORMAT_VERSION),
                     n_features=np.array(self.n_features), length_scales=np.array(self.length_scales),
                     sigma_f=np.array(self.sigma_f), sigma_n=np.array(self.sigma_n),
                     n_outputs=np.array(self.n_outputs), seed=np.array(self.seed),
                     Omega_=self.Omega_, R_=self.R_, b_=self.b_, W_=self.W_,
                     n_samples_=np.array(self.n_samples_), n_rejected_=np.array(self.n_rejected_))

    @classmethod
    def load(cls, path) -> "ISSGPR":
        """Read a model written by ``save``. It predicts bit-identically and
        continues learning identically to the model that was saved.

        Raises
        ------
        ValueError
            If the file is missing, truncated, or not an ISSGPR file of this format.
        """
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise ValueError(f"ISSGPR.load: no such file: {path}") from None
        except (OSError, EOFError, zipfile.BadZipFile, ValueError, KeyError) as exc:
            raise ValueError(f"ISSGPR.load: {path} is not a readable ISSGPR file "
                             f"({type(exc).__name__}: {exc})") from None
        if "format_name" not in data or data["format_name"].shape != () \
                or str(data["format_name"]) != FORMAT_NAME:
            raise ValueError(f"ISSGPR.load: {path} is not an ISSGPR file (no '{FORMAT_NAME}' tag)")
        version = int(data["format_version"]) if "format_version" in data else None
        if version != FORMAT_VERSION:
            raise ValueError(f"ISSGPR.load: {path} has format version {version}, expected {FORMAT_VERSION}")
        keys = ("n_features", "length_scales", "sigma_f", "sigma_n", "n_outputs", "seed",
                "Omega_", "R_", "b_", "W_", "n_samples_", "n_rejected_")
        missing = [k for k in keys if k not in data]
        if missing:
            raise ValueError(f"ISSGPR.load: {path} lacks {', '.join(missing)}")
        try:
            model = cls(n_features=int(data["n_features"]),
                        length_scales=tuple(float(v) for v in data["length_scales"]),
                        sigma_f=float(data["sigma_f"]), sigma_n=float(data["sigma_n"]),
                        n_outputs=int(data["n_outputs"]), seed=int(data["seed"]))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"ISSGPR.load: {path} holds bad hyper-parameters ({exc})") from None
        two_n, d, m = 2 * model.n_features, model.n_inputs, model.n_outputs
        shapes = {"Omega_": (model.n_features, d), "R_": (two_n, two_n), "b_": (two_n, m), "W_": (two_n, m)}
        for k, shape in shapes.items():
            arr = data[k]
            if arr.shape != shape or arr.dtype != np.float64:
                raise ValueError(f"ISSGPR.load: {path}: {k} has shape {arr.shape} dtype {arr.dtype}, "
                                 f"expected {shape} float64")
            setattr(model, k, np.array(arr))
        model.n_samples_ = int(data["n_samples_"])
        model.n_rejected_ = int(data["n_rejected_"])
        return model


class Jet:
    """``f_e`` and its chained time derivatives at one input (``ISSGPR.jet``;
    the formulas of ``ISSGPR.predict``, eqs. ``eq:modd1`` and ``eq:modd2``)."""

    __slots__ = ("_model", "_c", "_s", "_r1", "f", "f_dot")

    def __init__(self, model: ISSGPR, xi: np.ndarray):
        self._model = model
        s = model.Omega_ @ xi
        self._c, self._s = np.cos(s), np.sin(s)
        self._r1 = None
        self.f = model._scale * (np.concatenate((self._c, self._s)) @ model.W_)
        self.f_dot = None

    def rate(self, xi_dot) -> np.ndarray:
        """``f_dot = J xi_dot`` (eq. ``eq:modd1``), shape (n_outputs,)."""
        m = self._model
        r1 = self._r1 = m.Omega_ @ m._check_xi(xi_dot, (m.n_inputs,), "xi_dot")
        self.f_dot = m._scale * (np.concatenate((-self._s * r1, self._c * r1)) @ m.W_)
        return self.f_dot

    def accel(self, xi_ddot) -> np.ndarray:
        """``f_ddot = J xi_ddot + xi_dot^T H xi_dot`` (eq. ``eq:modd2``) with the
        ``xi_dot`` of the last ``rate`` call, shape (n_outputs,)."""
        m = self._model
        if self._r1 is None:
            raise ValueError("Jet.accel needs rate(xi_dot) first (f_ddot = J xi_ddot + xi_dot^T H xi_dot)")
        r2 = m.Omega_ @ m._check_xi(xi_ddot, (m.n_inputs,), "xi_ddot")
        r1sq = self._r1 * self._r1
        c, s = self._c, self._s
        return m._scale * (np.concatenate((-s * r2 - c * r1sq, c * r2 - s * r1sq)) @ m.W_)


# ------------------------------------------------------- paper features ---

def features_pv(p_w, v_w) -> np.ndarray:
    """The paper's model input ``xi = (p, v)``: position [m] and velocity [m/s],
    world ENU. Returns shape (6,)."""
    return np.concatenate((np.asarray(p_w, float).reshape(3), np.asarray(v_w, float).reshape(3)))


def features_pv_yaw(p_w, v_w, psi: float) -> np.ndarray:
    """``xi = (p, v, sin psi, cos psi)``, shape (8,): ``features_pv`` plus the
    yaw [rad] as a point on the circle (continuous across the wrap)."""
    return np.concatenate((features_pv(p_w, v_w), (math.sin(psi), math.cos(psi))))


def feature_rates_pv(v_w, a_w, j_w) -> tuple[np.ndarray, np.ndarray]:
    """``(xi_dot, xi_ddot)`` of ``features_pv``: ``((v, a), (a, j))`` from velocity
    [m/s], acceleration [m/s^2] and jerk [m/s^3], world ENU. Shapes (6,)."""
    return features_pv(v_w, a_w), features_pv(a_w, j_w)


def feature_rates_pv_yaw(v_w, a_w, j_w, psi: float, psi_dot: float, psi_ddot: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``(xi_dot, xi_ddot)`` of ``features_pv_yaw``, shapes (8,), by the chain rule:

    ``d/dt sin psi = cos psi psi_dot``, ``d/dt cos psi = -sin psi psi_dot``,
    ``d2/dt2 sin psi = -sin psi psi_dot^2 + cos psi psi_ddot``,
    ``d2/dt2 cos psi = -cos psi psi_dot^2 - sin psi psi_ddot``
    (``psi`` [rad], ``psi_dot`` [rad/s], ``psi_ddot`` [rad/s^2]).
    """
    s, c = math.sin(psi), math.cos(psi)
    xi_dot = np.concatenate((features_pv(v_w, a_w), (c * psi_dot, -s * psi_dot)))
    xi_ddot = np.concatenate((features_pv(a_w, j_w), (-s * psi_dot ** 2 + c * psi_ddot,
                                                      -c * psi_dot ** 2 - s * psi_ddot)))
    return xi_dot, xi_ddot


def training_target(v_t, v_prev, dT: float, u_prev: float, z_prev, g_w) -> np.ndarray:
    """The paper's training target ``y_t = (v_t - v_{t-1}) / dT - (u_{t-1} z_{t-1} + g)``.

    The observed acceleration (finite difference of the estimated velocity)
    minus the modelled one.

    Parameters
    ----------
    v_t, v_prev : array_like, shape (3,)
        Velocity at t and at t - dT [m/s], world ENU.
    dT : float
        Sample interval [s], positive.
    u_prev : float
        Mass-normalised thrust at t - dT [m/s^2].
    z_prev : array_like, shape (3,)
        Body z axis in the world frame at t - dT (unit vector).
    g_w : array_like, shape (3,)
        Gravity in the world frame [m/s^2], e.g. (0, 0, -9.81) in ENU.

    Returns
    -------
    ndarray, shape (3,)
        ``y_t`` [m/s^2], world ENU.
    """
    if isinstance(dT, bool) or not isinstance(dT, numbers.Real) or not (math.isfinite(dT) and dT > 0):
        raise ValueError(f"dT must be a positive finite number of seconds, got {dT!r}")
    v_t, v_prev, z_prev, g_w = (np.asarray(x, float).reshape(3) for x in (v_t, v_prev, z_prev, g_w))
    return (v_t - v_prev) / dT - (float(u_prev) * z_prev + g_w)
