"""ISSGPR (offboard/issgpr.py): the analytic derivatives of eqs. ``eq:modd1`` and
``eq:modd2`` against finite differences, the incremental solution against a
batch solve, learning a known field, bad samples, persistence, seeding and
hyper-parameter validation."""
import math

import numpy as np
import pytest

from offboard.issgpr import (FORMAT_VERSION, ISSGPR, feature_rates_pv, feature_rates_pv_yaw, features_pv,
                             features_pv_yaw, training_target)

D = 6


def trained_model(n_features=40, n_samples=200, seed=3, **kw) -> ISSGPR:
    """A model with non-trivial weights (random targets on a box)."""
    rng = np.random.default_rng(seed)
    m = ISSGPR(n_features=n_features, length_scales=kw.pop("length_scales", (0.8, 1.0, 1.3, 0.7, 1.1, 2.0)),
               sigma_f=kw.pop("sigma_f", 1.7), sigma_n=kw.pop("sigma_n", 0.2), seed=seed, **kw)
    X = rng.uniform(-2, 2, (n_samples, m.n_inputs))
    Y = np.stack([np.sin(X[:, 0]) * X[:, 3], np.cos(X[:, 1] + X[:, 4]), X[:, 2] * X[:, 5] * 0.3], axis=1)
    assert m.update(X, Y[:, :m.n_outputs]).all()
    return m


# ----------------------------------------------------------- derivatives ---

def test_jacobian_matches_central_differences():
    m = trained_model()
    rng = np.random.default_rng(0)
    h = 1e-5
    for _ in range(5):
        xi = rng.uniform(-2, 2, D)
        J = m.jacobian(xi)
        assert J.shape == (3, D)
        J_fd = np.empty((3, D))
        for i in range(D):
            e = np.zeros(D)
            e[i] = h
            J_fd[:, i] = (m.predict(xi + e)[0] - m.predict(xi - e)[0]) / (2 * h)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-8 * max(1.0, np.abs(J).max()))
        assert np.abs(J).max() > 0.1          # a non-trivial model, so the check has teeth


def test_hessian_matches_central_differences_of_the_jacobian():
    m = trained_model()
    rng = np.random.default_rng(1)
    h = 1e-5
    for _ in range(5):
        xi = rng.uniform(-2, 2, D)
        H = m.hessian(xi)
        assert H.shape == (3, D, D)
        np.testing.assert_allclose(H, np.swapaxes(H, 1, 2), rtol=1e-13, atol=1e-14)
        H_fd = np.empty((3, D, D))
        for j in range(D):
            e = np.zeros(D)
            e[j] = h
            H_fd[:, :, j] = (m.jacobian(xi + e) - m.jacobian(xi - e)) / (2 * h)
        np.testing.assert_allclose(H, H_fd, rtol=0, atol=1e-7 * max(1.0, np.abs(H).max()))
        assert np.abs(H).max() > 0.1


def test_f_dot_and_f_ddot_along_a_smooth_curve_match_finite_differences():
    m = trained_model()
    rng = np.random.default_rng(2)
    a, b, c, w = (rng.uniform(-1, 1, D) for _ in range(4))
    w = 1.0 + 2.0 * np.abs(w)

    def xi(t):      # xi(t) = a + b sin(w t) + c t^2 and its exact derivatives
        return a + b * np.sin(w * t) + c * t ** 2

    def xi_dot(t):
        return b * w * np.cos(w * t) + 2 * c * t

    def xi_ddot(t):
        return -b * w ** 2 * np.sin(w * t) + 2 * c

    h1, h2 = 1e-5, 1e-4          # steps for the first and the second difference
    for t in (0.0, 0.37, 1.1, -0.8):
        f, f_dot, f_ddot = m.predict(xi(t), xi_dot(t), xi_ddot(t))
        F = lambda s: m.predict(xi(s))[0]                                # noqa: E731
        np.testing.assert_allclose(f_dot, (F(t + h1) - F(t - h1)) / (2 * h1), rtol=0,
                                   atol=1e-8 * max(1, np.abs(f_dot).max()))
        np.testing.assert_allclose(f_ddot, (F(t + h2) - 2 * f + F(t - h2)) / h2 ** 2, rtol=0,
                                   atol=1e-5 * max(1, np.abs(f_ddot).max()))
        assert np.abs(f_dot).max() > 0.1 and np.abs(f_ddot).max() > 0.1
        # the same through the explicit chain rule with jacobian() and hessian()
        J, H = m.jacobian(xi(t)), m.hessian(xi(t))
        np.testing.assert_allclose(f_dot, J @ xi_dot(t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f_ddot, J @ xi_ddot(t) + np.einsum("i,mij,j->m", xi_dot(t), H, xi_dot(t)),
                                   rtol=1e-11, atol=1e-11)


def test_sigma_f_enters_the_model_and_every_derivative_linearly():
    """Same data, sigma_f doubled -> phi doubled, W halved (up to regularisation);
    with the weights fixed, f and its derivatives scale exactly with sigma_f."""
    m1 = ISSGPR(n_features=20, sigma_f=1.0, seed=5)
    m2 = ISSGPR(n_features=20, sigma_f=2.0, seed=5)
    W = np.random.default_rng(0).standard_normal(m1.W_.shape)
    m1.W_, m2.W_ = W, W.copy()
    xi, xd, xdd = np.random.default_rng(1).standard_normal((3, D))
    for a, b in zip(m1.predict(xi, xd, xdd), m2.predict(xi, xd, xdd)):
        np.testing.assert_allclose(2 * a, b, rtol=1e-13)
    np.testing.assert_allclose(2 * m1.jacobian(xi), m2.jacobian(xi), rtol=1e-13)
    np.testing.assert_allclose(2 * m1.hessian(xi), m2.hessian(xi), rtol=1e-13)
    np.testing.assert_allclose(m1.features(xi), np.concatenate((np.cos(m1.Omega_ @ xi),
                                                               np.sin(m1.Omega_ @ xi))) / math.sqrt(20))


def test_predict_optional_derivatives_and_batches():
    m = trained_model()
    X = np.random.default_rng(4).uniform(-1, 1, (7, D))
    f, fd, fdd = m.predict(X[0])
    assert f.shape == (3,) and fd is None and fdd is None
    f, fd, fdd = m.predict(X[0], X[1])
    assert fd.shape == (3,) and fdd is None
    with pytest.raises(ValueError, match="xi_ddot needs xi_dot"):
        m.predict(X[0], None, X[1])
    with pytest.raises(ValueError, match="xi_dot"):
        m.predict(X[0], X[1][:4])
    Fb, Fdb, Fddb = m.predict(X, X[::-1], 2 * X)
    for k in range(len(X)):
        f, fd, fdd = m.predict(X[k], X[::-1][k], 2 * X[k])
        np.testing.assert_allclose(Fb[k], f, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(Fdb[k], fd, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(Fddb[k], fdd, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(m.jacobian(X)[2], m.jacobian(X[2]), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(m.hessian(X)[2], m.hessian(X[2]), rtol=1e-13, atol=1e-14)


def test_jet_gives_the_numbers_of_predict_and_of_the_jacobian_and_hessian():
    """``ISSGPR.jet`` (the ground's chained evaluation) is ``predict`` computed
    once: the same f, f_dot = J xi_dot, f_ddot = J xi_ddot + xi_dot^T H xi_dot."""
    m = trained_model()
    X = np.random.default_rng(8).uniform(-1, 1, (3, D))
    f, fd, fdd = m.predict(X[0], X[1], X[2])
    jet = m.jet(X[0])
    np.testing.assert_allclose(jet.f, f, rtol=1e-13, atol=1e-14)
    with pytest.raises(ValueError, match="rate"):
        jet.accel(X[2])
    np.testing.assert_allclose(jet.rate(X[1]), fd, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(jet.accel(X[2]), fdd, rtol=1e-13, atol=1e-14)
    J, H = m.jacobian(X[0]), m.hessian(X[0])
    np.testing.assert_allclose(jet.f_dot, J @ X[1], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(jet.accel(X[2]), J @ X[2] + np.einsum("mij,i,j->m", H, X[1], X[1]),
                               rtol=1e-12, atol=1e-13)
    with pytest.raises(ValueError, match="xi"):
        m.jet(X)                                 # one input, not a batch


def test_untrained_model_predicts_zero():
    f, fd, fdd = ISSGPR().predict(np.ones(D), np.ones(D), np.ones(D))
    assert not f.any() and not fd.any() and not fdd.any()


# -------------------------------------------------- incremental vs batch ---

@pytest.mark.parametrize("n_features, sigma_n", [(50, 0.1), (25, 0.01)])
def test_incremental_solution_equals_batch_regularised_least_squares(n_features, sigma_n):
    rng = np.random.default_rng(7)
    m = ISSGPR(n_features=n_features, length_scales=(1.0, 0.5, 2.0, 1.0, 1.0, 3.0), sigma_f=1.3,
               sigma_n=sigma_n, seed=11)
    X = rng.uniform(-3, 3, (500, D))
    Y = rng.standard_normal((500, 3)) + np.sin(X[:, :3])
    for k in range(500):                 # one sample at a time, as online
        assert m.update(X[k], Y[k]) is True
    assert m.n_samples_ == 500 and m.n_rejected_ == 0
    Phi = m.features(X)
    A = Phi.T @ Phi + sigma_n ** 2 * np.eye(2 * n_features)
    W = np.linalg.solve(A, Phi.T @ Y)
    rel = np.linalg.norm(m.W_ - W) / np.linalg.norm(W)
    assert rel < 1e-8, rel
    np.testing.assert_allclose(m.b_, Phi.T @ Y, rtol=1e-12, atol=1e-12)
    # R_ is the upper Cholesky factor of A: triangular, positive diagonal, R^T R = A
    assert not np.tril(m.R_, -1).any()
    assert (np.diag(m.R_) > 0).all()
    np.testing.assert_allclose(m.R_, np.linalg.cholesky(A).T, rtol=0, atol=1e-10 * np.abs(m.R_).max())


@pytest.mark.parametrize("n_features", [1, 7, 53])
def test_factor_stays_exact_for_awkward_sizes_and_many_samples(n_features):
    """Small and odd N, 3000 samples: R_ is still the Cholesky factor of A."""
    rng = np.random.default_rng(n_features)
    m = ISSGPR(n_features=n_features, sigma_n=0.05, seed=n_features)
    X, Y = rng.uniform(-3, 3, (3000, D)), rng.standard_normal((3000, 3))
    m.update(X, Y)
    Phi = m.features(X)
    A = Phi.T @ Phi + 0.05 ** 2 * np.eye(2 * n_features)
    np.testing.assert_allclose(m.R_.T @ m.R_, A, rtol=0, atol=1e-12 * np.abs(A).max())
    W = np.linalg.solve(A, Phi.T @ Y)
    assert np.linalg.norm(m.W_ - W) / np.linalg.norm(W) < 1e-8


def test_initial_factor_is_sigma_n_identity():
    m = ISSGPR(n_features=8, sigma_n=0.3)
    np.testing.assert_array_equal(m.R_, 0.3 * np.eye(16))
    assert not m.b_.any() and not m.W_.any()


def test_batch_update_equals_sample_by_sample_and_state_does_not_grow():
    rng = np.random.default_rng(8)
    X, Y = rng.standard_normal((300, D)), rng.standard_normal((300, 3))
    a, b = ISSGPR(n_features=30, seed=2), ISSGPR(n_features=30, seed=2)
    def state_sizes(m):
        return {k: v.size for k, v in vars(m).items() if k.endswith("_") and isinstance(v, np.ndarray)}

    sizes = state_sizes(a)
    assert set(sizes) == {"Omega_", "R_", "b_", "W_"}
    assert a.update(X, Y).tolist() == [True] * 300
    for k in range(300):
        b.update(X[k], Y[k])
    for k in ("R_", "b_", "W_"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert state_sizes(a) == sizes                                  # no samples kept
    fitted = ISSGPR(n_features=30, seed=2).partial_fit(X, Y)
    np.testing.assert_array_equal(fitted.W_, a.W_)
    np.testing.assert_array_equal(fitted.fit(X, Y).W_, a.W_)       # fit resets first
    assert fitted.n_samples_ == 300


def test_update_rejects_bad_shapes():
    m = ISSGPR()
    with pytest.raises(ValueError, match="update needs"):
        m.update(np.zeros(5), np.zeros(3))
    with pytest.raises(ValueError, match="update needs"):
        m.update(np.zeros((4, D)), np.zeros((3, 3)))
    assert m.n_samples_ == 0 and m.n_rejected_ == 0


# --------------------------------------------------------- learning a field ---

def _field(X):
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    return np.stack([np.sin(x), np.cos(y), 0.3 * x * z], axis=1)


def _field_jacobian(X):
    J = np.zeros((len(X), 3, D))
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    J[:, 0, 0], J[:, 1, 1], J[:, 2, 0], J[:, 2, 2] = np.cos(x), -np.sin(y), 0.3 * z, 0.3 * x
    return J


def test_learns_a_known_smooth_field():
    """f(p, v) = (sin x, cos y, 0.3 x z) on p in [-2, 2]^3 m, v in [-1, 1]^3 m/s
    (v irrelevant: long length scales), 2000 noisy samples (noise std 0.05),
    N = 100. Measured (seeds 0..4 of this set-up): held-out RMS error per axis
    at most 4.0 % of that axis's std (typically 1.3 / 2.9 / 3.5 %), and the
    Jacobian's RMS error 4 % of its RMS on the inner 75 % of the box. The bounds
    are twice the measured worst case, and well inside the brief's 10 %."""
    rng = np.random.default_rng(100)
    lo = np.array([-2.0, -2.0, -2.0, -1.0, -1.0, -1.0])
    X = rng.uniform(lo, -lo, (2000, D))
    Y = _field(X) + 0.05 * rng.standard_normal((2000, 3))
    m = ISSGPR(n_features=100, length_scales=(1.5, 1.5, 1.5, 10.0, 10.0, 10.0), sigma_n=0.05, seed=0)
    m.update(X, Y)
    Xt = rng.uniform(lo, -lo, (2000, D))
    Yt = _field(Xt)
    rel = np.sqrt(((m.predict(Xt)[0] - Yt) ** 2).mean(axis=0)) / Yt.std(axis=0)
    assert (rel < 0.08).all(), rel
    Xi = 0.75 * Xt
    Jt = _field_jacobian(Xi)
    jerr = np.sqrt(((m.jacobian(Xi) - Jt) ** 2).mean(axis=0).sum() / (Jt ** 2).mean(axis=0).sum())
    assert jerr < 0.08, jerr
    # and an untrained model is far off (the test can fail)
    rel0 = np.sqrt((Yt ** 2).mean(axis=0)) / Yt.std(axis=0)
    assert (rel0 > 0.9).all()


# ------------------------------------------------------------ bad samples ---

@pytest.mark.parametrize("where", ["xi", "y"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_are_rejected_and_leave_the_model_unchanged(where, bad):
    m = trained_model(n_samples=20)
    before = {k: np.copy(getattr(m, k)) for k in ("R_", "b_", "W_", "Omega_")}
    xi, y = np.ones(D), np.ones(3)
    (xi if where == "xi" else y)[1] = bad
    assert m.update(xi, y) is False
    assert m.n_samples_ == 20 and m.n_rejected_ == 1
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(m, k), v)
    # in a batch: only the bad row is skipped
    X, Y = np.zeros((3, D)), np.zeros((3, 3))
    (X if where == "xi" else Y)[1, 0] = bad
    assert m.update(X, Y).tolist() == [True, False, True]
    assert m.n_samples_ == 22 and m.n_rejected_ == 2
    ref = trained_model(n_samples=20)
    ref.update(X[[0, 2]], Y[[0, 2]])
    np.testing.assert_array_equal(m.W_, ref.W_)


# ------------------------------------------------------------ persistence ---

def test_save_load_round_trip_predicts_and_learns_identically(tmp_path):
    m = trained_model()
    m.update(np.full(D, np.nan), np.zeros(3))
    path = tmp_path / "model.issgpr"
    m.save(path)
    assert path.exists()                    # written to exactly this path
    m2 = ISSGPR.load(path)
    assert m2.get_params() == m.get_params()
    assert (m2.n_samples_, m2.n_rejected_) == (m.n_samples_, m.n_rejected_)
    X = np.random.default_rng(9).uniform(-2, 2, (40, D))
    for a, b in zip(m.predict(X[0], X[1], X[2]), m2.predict(X[0], X[1], X[2])):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(m.hessian(X[3]), m2.hessian(X[3]))
    Y = np.sin(X[:, :3])
    m.update(X, Y)
    m2.update(X, Y)
    for k in ("Omega_", "R_", "b_", "W_"):
        np.testing.assert_array_equal(getattr(m, k), getattr(m2, k))
    np.testing.assert_array_equal(m.predict(X)[0], m2.predict(X)[0])


def test_load_rejects_missing_truncated_and_foreign_files(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        ISSGPR.load(tmp_path / "absent.npz")
    good = tmp_path / "good.npz"
    trained_model(n_samples=5).save(good)
    raw = good.read_bytes()
    cases = {"truncated.npz": raw[: len(raw) // 2], "empty.npz": b"", "text.npz": b"hello, world\n"}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    np.savez(tmp_path / "foreign.npz", x=np.arange(3))
    np.savez(tmp_path / "pickled.npz", format_name=np.array([{"a": 1}], dtype=object))
    d = dict(np.load(good))
    d["format_version"] = np.array(FORMAT_VERSION + 1)
    np.savez(tmp_path / "future.npz", **d)
    d = dict(np.load(good))
    d["R_"] = d["R_"][:-1]
    np.savez(tmp_path / "badshape.npz", **d)
    for name in [*cases, "foreign.npz", "pickled.npz", "future.npz", "badshape.npz"]:
        with pytest.raises(ValueError) as exc:
            ISSGPR.load(tmp_path / name)
        msg = str(exc.value)
        assert "\n" not in msg and "ISSGPR.load" in msg, msg


# ----------------------------------------------------------------- seeding ---

def test_seed_fixes_omega_and_omega_follows_the_recipe():
    ls = (0.5, 1.0, 2.0, 4.0, 1.0, 1.0)
    a, b, c = (ISSGPR(n_features=64, length_scales=ls, seed=s) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.Omega_, b.Omega_)
    assert not np.array_equal(a.Omega_, c.Omega_)
    expected = np.random.default_rng(4).standard_normal((64, 6)) @ np.diag(1.0 / np.array(ls))
    np.testing.assert_allclose(a.Omega_, expected, rtol=1e-15, atol=0)
    big = ISSGPR(n_features=400, length_scales=ls)          # column std = 1/l to ~4 % (1/sqrt(2*400))
    np.testing.assert_allclose(big.Omega_.std(axis=0), 1.0 / np.array(ls), rtol=0.15)
    a.update(np.ones(D), np.ones(3))
    a.reset()
    np.testing.assert_array_equal(a.Omega_, b.Omega_)
    np.testing.assert_array_equal(a.R_, b.R_)
    assert a.n_samples_ == 0


# --------------------------------------------------------- hyper-parameters ---

@pytest.mark.parametrize("kwargs, name", [
    ({"n_features": 0}, "n_features"), ({"n_features": -3}, "n_features"),
    ({"n_features": 2.5}, "n_features"), ({"n_features": True}, "n_features"),
    ({"n_outputs": 0}, "n_outputs"), ({"n_outputs": "3"}, "n_outputs"),
    ({"sigma_f": 0.0}, "sigma_f"), ({"sigma_f": -1.0}, "sigma_f"), ({"sigma_f": math.nan}, "sigma_f"),
    ({"sigma_f": math.inf}, "sigma_f"), ({"sigma_f": "1"}, "sigma_f"), ({"sigma_n": 0.0}, "sigma_n"),
    ({"sigma_n": -0.1}, "sigma_n"), ({"sigma_n": math.inf}, "sigma_n"), ({"sigma_n": None}, "sigma_n"),
    ({"length_scales": ()}, "length_scales"), ({"length_scales": (1.0, 0.0)}, "length_scales"),
    ({"length_scales": (1.0, -2.0)}, "length_scales"), ({"length_scales": (1.0, math.nan)}, "length_scales"),
    ({"length_scales": (math.inf,)}, "length_scales"), ({"length_scales": "abc"}, "length_scales"),
    ({"length_scales": 1.0}, "length_scales"), ({"length_scales": [[1.0, 2.0]]}, "length_scales"),
    ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
])
def test_hyper_parameter_validation(kwargs, name):
    with pytest.raises(ValueError, match=name) as exc:
        ISSGPR(**kwargs)
    assert "\n" not in str(exc.value)


def test_valid_hyper_parameters_are_kept():
    m = ISSGPR(n_features=np.int64(7), length_scales=np.array([1, 2.0, 3.0]), sigma_f=2, sigma_n=0.5,
               n_outputs=2, seed=np.int64(9))
    assert m.get_params() == {"n_features": 7, "length_scales": (1.0, 2.0, 3.0), "sigma_f": 2.0,
                              "sigma_n": 0.5, "n_outputs": 2, "seed": 9}
    assert m.n_inputs == 3 and m.Omega_.shape == (7, 3) and m.W_.shape == (14, 2)
    assert m.update(np.ones(3), np.ones(2)) is True


# -------------------------------------------------------- paper features ---

def test_feature_helpers_and_their_rates_by_finite_differences():
    p = lambda t: np.array([np.sin(t), t ** 2, np.cos(2 * t)])          # noqa: E731
    v = lambda t: np.array([np.cos(t), 2 * t, -2 * np.sin(2 * t)])      # noqa: E731
    a = lambda t: np.array([-np.sin(t), 2.0, -4 * np.cos(2 * t)])       # noqa: E731
    j = lambda t: np.array([-np.cos(t), 0.0, 8 * np.sin(2 * t)])        # noqa: E731
    psi = lambda t: 3.0 * np.sin(0.7 * t) + 0.4 * t                     # noqa: E731
    psi_d = lambda t: 2.1 * np.cos(0.7 * t) + 0.4                       # noqa: E731
    psi_dd = lambda t: -1.47 * np.sin(0.7 * t)                          # noqa: E731
    h1, h2 = 1e-5, 1e-4
    for t in (0.0, 0.6, 2.3):
        xi = features_pv(p(t), v(t))
        np.testing.assert_array_equal(xi, np.r_[p(t), v(t)])
        xd, xdd = feature_rates_pv(v(t), a(t), j(t))
        np.testing.assert_array_equal(xd, np.r_[v(t), a(t)])
        np.testing.assert_array_equal(xdd, np.r_[a(t), j(t)])
        g = lambda s: features_pv_yaw(p(s), v(s), psi(s))               # noqa: E731
        assert g(t).shape == (8,)
        np.testing.assert_allclose(g(t)[6:], [np.sin(psi(t)), np.cos(psi(t))])
        yd, ydd = feature_rates_pv_yaw(v(t), a(t), j(t), psi(t), psi_d(t), psi_dd(t))
        np.testing.assert_allclose(yd, (g(t + h1) - g(t - h1)) / (2 * h1), rtol=0, atol=1e-8)
        np.testing.assert_allclose(ydd, (g(t + h2) - 2 * g(t) + g(t - h2)) / h2 ** 2, rtol=0, atol=1e-5)


def test_model_on_yaw_features_chains_through_the_helpers():
    """f_e(p(t), v(t), psi(t)) with the 8-feature input: predict's f_dot/f_ddot
    from the rate helpers match finite differences in time."""
    m = ISSGPR(n_features=30, length_scales=(1.0,) * 8, seed=1)
    rng = np.random.default_rng(3)
    m.update(rng.uniform(-1, 1, (100, 8)), rng.standard_normal((100, 3)))
    p = lambda t: np.array([t, np.sin(t), 0.5 * t ** 2])                 # noqa: E731
    v = lambda t: np.array([1.0, np.cos(t), t])                         # noqa: E731
    a = lambda t: np.array([0.0, -np.sin(t), 1.0])                      # noqa: E731
    j = lambda t: np.array([0.0, -np.cos(t), 0.0])                      # noqa: E731
    psi, psi_d, psi_dd = (lambda t: 2 * np.sin(t)), (lambda t: 2 * np.cos(t)), (lambda t: -2 * np.sin(t))
    F = lambda t: m.predict(features_pv_yaw(p(t), v(t), psi(t)))[0]     # noqa: E731
    t, h1, h2 = 0.4, 1e-5, 1e-4
    f, fd, fdd = m.predict(features_pv_yaw(p(t), v(t), psi(t)),
                           *feature_rates_pv_yaw(v(t), a(t), j(t), psi(t), psi_d(t), psi_dd(t)))
    np.testing.assert_allclose(fd, (F(t + h1) - F(t - h1)) / (2 * h1), rtol=0, atol=1e-8 * np.abs(fd).max())
    np.testing.assert_allclose(fdd, (F(t + h2) - 2 * f + F(t - h2)) / h2 ** 2, rtol=0,
                               atol=1e-5 * np.abs(fdd).max())
    assert np.abs(fd).max() > 0.1 and np.abs(fdd).max() > 0.1


def test_training_target():
    g_w = np.array([0.0, 0.0, -9.81])
    z = np.array([0.0, 0.6, 0.8])
    y = training_target(v_t=[1.0, 2.0, 3.0], v_prev=[0.9, 2.2, 3.0], dT=0.01, u_prev=12.0, z_prev=z, g_w=g_w)
    np.testing.assert_allclose(y, [10.0, -20.0 - 7.2, 0.0 - 9.6 + 9.81])
    # hover with no disturbance: thrust cancels gravity, velocity constant -> y = 0
    y0 = training_target(np.ones(3), np.ones(3), 0.002, 9.81, np.array([0, 0, 1.0]), g_w)
    np.testing.assert_allclose(y0, 0.0, atol=1e-15)
    for bad in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(ValueError, match="dT"):
            training_target(np.ones(3), np.ones(3), bad, 9.81, np.array([0, 0, 1.0]), g_w)
