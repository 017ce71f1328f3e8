"""The ISSGPR's compiled kernels (offboard/_issgpr_numba.py) against the numpy
reference of offboard/issgpr.py, the recursive least-squares weights against a
fresh solve, ``chain_pv`` against ``jet``, and how the kernels load: lazily,
cached, and falling back to numpy without a word when numba is missing or
switched off.

Agreement tolerance: 1e-12 relative, norm-wise (the largest difference over
the largest magnitude of the quantity compared), for ``R_``, ``b_``, ``W_``
along 3000 samples and for ``f``, ``f_dot``, ``f_ddot`` (``predict`` and
``chain_pv``) at 1000 inputs. The two paths do the same operations except the
order of the sums in dot products and triangular solves (sequential loops in
the kernels, OpenBLAS's blocked ones in numpy), so they differ by rounding:
measured <= 5e-15 for ``R_``, ``b_``, ``predict``, ``chain_pv``, and <= 2e-15 for
``W_`` at these conditionings (1.4e-13 at cond(A) = 5e5); norm-wise, because
a single component near zero has no relative accuracy in either path.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from offboard import _issgpr_numba, issgpr
from offboard.issgpr import ISSGPR

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-12
# n_features, sigma_n, length_scales, sigma_f: the paper's settings, the benchmark's, odd and small N
CASES = [
    (50, 1.0, (1.0,) * 6, 1.0),
    (50, 0.1, (1.0, 1.0, 1.0, 2.0, 2.0, 2.0), 1.0),
    (7, 0.05, (0.8, 1.0, 1.3, 0.7, 1.1, 2.0), 1.7),
    (1, 0.2, (1.0,) * 6, 1.0),
]

try:
    import numba
except ImportError:         # a dependency (pyproject.toml); without it only the numpy path is left to test
    numba = None
needs_numba = pytest.mark.skipif(numba is None, reason="the kernels need numba")


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


@pytest.fixture
def use(monkeypatch):
    """``use(True)``: the kernels; ``use(False)``: the numpy reference."""
    def set_path(compiled: bool):
        monkeypatch.setattr(issgpr, "USE_NUMBA", None if compiled else False)
        monkeypatch.setattr(issgpr, "_ENV_NO_NUMBA", False)
    return set_path


@needs_numba
def test_the_kernels_load_where_numba_is_installed(use):
    use(True)
    info = issgpr.kernel_info()
    assert info["backend"] == f"numba {numba.__version__}", info
    assert info["reason"] is None


@needs_numba
@pytest.mark.parametrize("n_features, sigma_n, scales, sigma_f", CASES)
def test_update_agrees_with_the_numpy_reference_over_thousands_of_samples(use, n_features, sigma_n, scales,
                                                                         sigma_f):
    rng = np.random.default_rng(n_features)
    X = rng.uniform(-2, 2, (3000, 6))
    Y = np.sin(X[:, :3]) + 0.1 * rng.standard_normal((3000, 3))
    a, b = (ISSGPR(n_features, scales, sigma_f=sigma_f, sigma_n=sigma_n, seed=3) for _ in range(2))
    worst = dict.fromkeys(("R_", "b_", "W_"), 0.0)
    for k in range(3000):
        use(True)
        assert a.update(X[k], Y[k]) is True
        use(False)
        assert b.update(X[k], Y[k]) is True
        if k % 100 == 99:
            for key in worst:
                worst[key] = max(worst[key], rel(getattr(a, key), getattr(b, key)))
    assert max(worst.values()) < TOL, worst
    assert (a.n_samples_, a.n_rejected_) == (b.n_samples_, b.n_rejected_) == (3000, 0)
    assert not np.tril(a.R_, -1).any() and (np.diag(a.R_) > 0).all()


@needs_numba
@pytest.mark.parametrize("n_features, sigma_n, scales, sigma_f", CASES)
def test_predict_and_chain_pv_agree_with_the_numpy_reference(use, n_features, sigma_n, scales, sigma_f):
    rng = np.random.default_rng(10 + n_features)
    m = ISSGPR(n_features, scales, sigma_f=sigma_f, sigma_n=sigma_n, seed=4)
    use(False)
    m.update(rng.uniform(-2, 2, (300, 6)), rng.standard_normal((300, 3)))
    P = rng.uniform(-2, 2, (1000, 3, 6))
    out = {}
    for compiled in (True, False):
        use(compiled)
        out[compiled] = (np.array([m.predict(x, xd, xdd) for x, xd, xdd in P]),
                         np.array([m.predict(x, xd)[:2] for x, xd, _ in P]),
                         np.array([m.predict(x)[0] for x, _, _ in P]),
                         np.array([m.chain_pv(x, xd, xdd) for x, xd, xdd in P]))
    (p2, p1, p0, ch), (q2, q1, q0, cq) = out[True], out[False]
    for i in range(3):                                  # f, f_dot, f_ddot
        assert rel(p2[:, i], q2[:, i]) < TOL and rel(ch[:, i], cq[:, i]) < TOL
    assert rel(p1, q1) < TOL and rel(p0, q0) < TOL
    # the kernel's f and f_dot do not depend on the order asked
    np.testing.assert_array_equal(p2[:, :2], p1)
    np.testing.assert_array_equal(p2[:, 0], p0)


@pytest.mark.parametrize("compiled", [True, False])
def test_recursive_weights_track_a_fresh_solve_and_the_batch_solution(use, compiled):
    """``W_ += k e^T`` against ``W = R^{-1} R^{-T} b_`` solved afresh (what
    ``W_`` was before the recursion) along 3000 samples, and against the batch
    least squares at the end: as close to it as the fresh solve, or closer."""
    use(compiled)
    rng = np.random.default_rng(5)
    X = rng.uniform(-3, 3, (3000, 6))
    Y = rng.standard_normal((3000, 3)) + np.sin(X[:, :3])
    m = ISSGPR(n_features=50, length_scales=(1.0, 0.5, 2.0, 1.0, 1.0, 3.0), sigma_f=1.3, sigma_n=0.1, seed=11)
    for k in range(3000):
        m.update(X[k], Y[k])
        if k % 300 == 299:
            assert rel(m.W_, m.solve_weights()) < 1e-12
    Phi = m.features(X)
    A = Phi.T @ Phi + 0.01 * np.eye(100)
    W = np.linalg.solve(A, Phi.T @ Y)
    err = np.linalg.norm(m.W_ - W) / np.linalg.norm(W)
    err_solve = np.linalg.norm(m.solve_weights() - W) / np.linalg.norm(W)
    assert err < 1e-13 and err <= 2 * err_solve + 1e-15, (err, err_solve)


@pytest.mark.parametrize("compiled", [True, False])
def test_same_seed_and_data_give_bit_identical_models(use, compiled):
    use(compiled)
    rng = np.random.default_rng(6)
    X, Y = rng.standard_normal((500, 6)), rng.standard_normal((500, 3))
    a, b = ISSGPR(seed=2), ISSGPR(seed=2)
    for k in range(500):
        a.update(X[k], Y[k])
        b.update(X[k], Y[k])
    for key in ("R_", "b_", "W_"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    for x, y in ((a.predict(X[0], X[1], X[2]), b.predict(X[0], X[1], X[2])),
                 (a.chain_pv(X[0], X[1], X[2]), b.chain_pv(X[0], X[1], X[2]))):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("compiled", [True, False])
def test_chain_pv_in_place_gives_the_same_numbers_and_completes_its_inputs(use, compiled):
    """``chain_pv(..., in_place=True)`` (the ground's call, on arrays it made for
    it): bit for bit the numbers of the copying call, and ``xi_dot0``,
    ``xi_ddot0`` come back completed: ``xd0 + (0, f)``, ``xdd0 + (f, f_dot)``."""
    use(compiled)
    rng = np.random.default_rng(8)
    for d in (6, 8):
        m = ISSGPR(n_features=30, length_scales=(1.0,) * d, seed=2)
        m.update(rng.uniform(-1, 1, (100, d)), rng.standard_normal((100, 3)))
        xi, xd0, xdd0 = rng.uniform(-1, 1, (3, d))
        want = m.chain_pv(xi, xd0, xdd0)
        xd, xdd = xd0.copy(), xdd0.copy()
        got = m.chain_pv(xi, xd, xdd, in_place=True)
        for u, v in zip(got, want):
            assert u.tobytes() == v.tobytes()
        f, fd, _ = want
        np.testing.assert_array_equal(xd, np.concatenate((xd0[:3], xd0[3:6] + f, xd0[6:])))
        np.testing.assert_array_equal(xdd, np.concatenate((xdd0[:3] + f, xdd0[3:6] + fd, xdd0[6:])))

@pytest.mark.parametrize("compiled", [True, False])
def test_train_chain_pv_is_update_then_chain_pv_bit_for_bit(use, compiled):
    """``train_chain_pv(x, train)`` (the ground's pose in one call; with the
    kernels one compiled call of the two kernels): the model's state, its
    counts, ``f``, ``f_dot``, ``f_ddot`` and the completed inputs are bit for
    bit those of ``update(mid, y)`` (if ``train``) then ``chain_pv(...,
    in_place=True)``, also for a pose that completes no pair and a non-finite pair."""
    use(compiled)
    rng = np.random.default_rng(12)
    for d in (6, 8):
        a, b = (ISSGPR(n_features=30, length_scales=(1.0,) * d, seed=5) for _ in range(2))
        for k in range(300):
            x = rng.uniform(-1, 1, 4 * d + 3)
            train = k % 7 != 3
            if k % 50 == 49:
                x[1] = np.nan                   # a non-finite pair: rejected, the prediction still made
            want_x = x.copy()
            ok_b = b.update(want_x[:d], want_x[d:d + 3]) if train else False
            want = b.chain_pv(want_x[d + 3:2 * d + 3], want_x[2 * d + 3:3 * d + 3], want_x[3 * d + 3:],
                              in_place=True)
            ok, *got = a.train_chain_pv(x, train)
            assert ok == ok_b == (train and k % 50 != 49)
            for u, v in zip(got, want):
                assert u.tobytes() == v.tobytes()
            assert x.tobytes() == want_x.tobytes()
        for key in ("R_", "b_", "W_"):
            assert getattr(a, key).tobytes() == getattr(b, key).tobytes()
        assert (a.n_samples_, a.n_rejected_) == (b.n_samples_, b.n_rejected_)
        assert a.n_rejected_ > 0
    with pytest.raises(ValueError, match="train_chain_pv needs"):
        ISSGPR().train_chain_pv(np.zeros(26), True)
    with pytest.raises(ValueError, match="train_chain_pv needs"):
        ISSGPR().train_chain_pv(np.zeros(27, dtype=np.float32), True)


@pytest.mark.parametrize("compiled", [True, False])
def test_chain_pv_is_the_jet_chained_through_acceleration_and_jerk(use, compiled):
    """``chain_pv(xi, xd0, xdd0)``: f at xi; xi_dot = xd0 + (0, f); xi_ddot =
    xdd0 + (f, f_dot) (the ground's eqs. acc and jerk) -- with the numpy path
    exactly ``jet``'s numbers, with the kernels to rounding; its inputs untouched."""
    use(compiled)
    rng = np.random.default_rng(7)
    for d in (6, 8):
        m = ISSGPR(n_features=30, length_scales=(1.0,) * d, seed=1)
        m.update(rng.uniform(-1, 1, (100, d)), rng.standard_normal((100, 3)))
        xi, xd0, xdd0 = rng.uniform(-1, 1, (3, d))
        keep = xd0.copy(), xdd0.copy()
        f, fd, fdd = m.chain_pv(xi, xd0, xdd0)
        np.testing.assert_array_equal(xd0, keep[0])
        np.testing.assert_array_equal(xdd0, keep[1])
        jet = m.jet(xi)
        xd = xd0.copy()
        xd[3:6] += jet.f
        xdd = xdd0.copy()
        xdd[0:3] += jet.f
        j_fd = jet.rate(xd)
        xdd[3:6] += j_fd
        j_fdd = jet.accel(xdd)
        for u, v in ((f, jet.f), (fd, j_fd), (fdd, j_fdd)):
            if compiled:
                np.testing.assert_allclose(u, v, rtol=0, atol=1e-13 * np.abs(v).max())
            else:
                np.testing.assert_array_equal(u, v)
    with pytest.raises(ValueError, match="chain_pv needs 3 outputs"):
        ISSGPR(length_scales=(1.0,) * 5).chain_pv(np.zeros(5), np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="chain_pv needs 3 outputs"):
        ISSGPR(n_outputs=2).chain_pv(np.zeros(6), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="xi_dot0"):
        ISSGPR().chain_pv(np.zeros(6), np.zeros(5), np.zeros(6))


@needs_numba
def test_kernels_reject_non_finite_samples_before_touching_the_model(use):
    use(True)
    m = ISSGPR(n_features=20, seed=1)
    m.update(np.ones(6), np.ones(3))
    before = [np.copy(getattr(m, k)) for k in ("R_", "b_", "W_")]
    bad = ((np.array([1, 2, np.nan, 0, 0, 0.0]), np.ones(3)), (np.ones(6), np.array([0, np.inf, 0.0])))
    for xi, y in bad:
        assert m.update(xi, y) is False
    for k, v in zip(("R_", "b_", "W_"), before):
        np.testing.assert_array_equal(getattr(m, k), v)
    assert (m.n_samples_, m.n_rejected_) == (1, 2)


# -------------------------------------------------------------- loading ---

def _run(code: str, **env) -> dict:
    e = dict(os.environ, PYTHONPATH=str(ROOT), **env)
    for k, v in env.items():
        if v is None:
            e.pop(k)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=e, capture_output=True, text=True,
                         timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "", out.stderr                 # silent, whichever path
    return json.loads(out.stdout.strip().splitlines()[-1])


_PROBE = """
import json, sys
{pre}
from offboard import issgpr, disturbance
before = "numba" in sys.modules
m = issgpr.ISSGPR(n_features=5)
m.update([0.1] * 6, [1.0, 2.0, 3.0])
info = issgpr.kernel_info()
print(json.dumps(dict(info, before=before, after="numba" in sys.modules, w=m.W_.sum())))
"""


@needs_numba
def test_numba_is_imported_with_the_first_model_not_with_the_module(tmp_path):
    r = _run(_PROBE.format(pre=""), NUMBA_CACHE_DIR=str(tmp_path), QUADFL_NO_NUMBA=None)
    assert not r["before"] and r["after"] and r["backend"].startswith("numba")


def test_quadfl_no_numba_and_a_missing_numba_fall_back_to_numpy_silently(tmp_path):
    ref = _run(_PROBE.format(pre=""), NUMBA_CACHE_DIR=str(tmp_path), QUADFL_NO_NUMBA=None)
    off = _run(_PROBE.format(pre=""), QUADFL_NO_NUMBA="1")
    assert off["backend"] == "numpy" and not off["after"]
    gone = _run(_PROBE.format(pre="sys.modules['numba'] = None   # as if not installed"),
                QUADFL_NO_NUMBA=None)
    assert gone["backend"] == "numpy" and gone["reason"].startswith(("ImportError", "ModuleNotFoundError"))
    assert off["w"] == pytest.approx(ref["w"], rel=1e-12) and gone["w"] == off["w"]


@needs_numba
def test_the_cache_serves_a_second_start(tmp_path):
    first = _run(_PROBE.format(pre=""), NUMBA_CACHE_DIR=str(tmp_path), QUADFL_NO_NUMBA=None)
    assert first["cache_dir"] == str(tmp_path)
    assert any(p.suffix == ".nbi" for p in tmp_path.rglob("*"))
    second = _run(_PROBE.format(pre=""), NUMBA_CACHE_DIR=str(tmp_path), QUADFL_NO_NUMBA=None)
    assert second["from_cache"] == len(_issgpr_numba.KERNELS) == 4 and second["w"] == first["w"]


@needs_numba
def test_cache_folder_choice(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)     # restored after the test
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    monkeypatch.setattr(os, "environ", env)
    here = str(Path(issgpr.__file__).resolve().parent / "__pycache__")
    real = issgpr._writable
    # the default next to the source, when writable: nothing set
    monkeypatch.setattr(issgpr, "_writable", lambda f: f == here or real(f))
    assert issgpr._cache_dir() == here and "NUMBA_CACHE_DIR" not in env
    # not writable: the user's cache folder, told to numba
    monkeypatch.setattr(issgpr, "_writable", lambda f: f != here and real(f))
    want = str(tmp_path / "xdg" / "quadfl" / "numba")
    assert issgpr._cache_dir() == want and env["NUMBA_CACHE_DIR"] == want and numba.config.CACHE_DIR == want
    # a NUMBA_CACHE_DIR that cannot be written: no cache at all
    (tmp_path / "file").write_text("")
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "file" / "sub")
    assert issgpr._cache_dir() is None
    # nowhere writable: no cache
    del env["NUMBA_CACHE_DIR"]
    monkeypatch.setattr(issgpr, "_writable", lambda f: False)
    assert issgpr._cache_dir() is None


def test_the_numpy_reference_passes_the_learner_tests():
    """tests/test_issgpr.py and tests/test_disturbance.py run with the kernels
    by default; here they run again on the numpy path (QUADFL_NO_NUMBA=1)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), QUADFL_NO_NUMBA="1")
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "tests/test_issgpr.py", "tests/test_disturbance.py"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
