"""Tests of vehicle_sil.wind: the fan jets, the turbulence, the drag and plate forces."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from configs.schema import load_config
from vehicle_sil.wind import (Dryden3, FanField, FanJet, GaussMarkov3, NoWind, WindDisturbance, WindParams,
                              _benchmark, default_wind_params, make_disturbance, mean_flow_axis)

CENTRE = (0.0, 0.0, 1.5)
LEVEL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
ZERO = (0.0, 0.0, 0.0)
RHO, CD, AREA = 1.225, 1.28, 0.05


def yaw_R(psi):
    c, s = math.cos(psi), math.sin(psi)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def uniform(V=(6.0, 0.0, 0.0)):
    """A fan so wide and long it is a uniform wind V near the origin (to ~1e-6)."""
    s = math.sqrt(sum(x * x for x in V))
    n = tuple(x / s for x in V)
    c = tuple(-1.0 * x for x in n)
    return FanJet(c, n, s * math.exp(1.0 / 1e6), 1e4, 0.0, 1e6)


def still(fans, **kw):
    """A disturbance with turbulence off; only what ``kw`` turns on."""
    base = dict(fans=fans, turb_fraction=0.0, turb_floor=0.0, k_drag_plane=0.0, k_drag_axial=0.0,
                plate_area=0.0, dt=0.002)
    base.update(kw)
    return WindDisturbance(WindParams(**base), np.random.default_rng(0))


def norm(v):
    return math.sqrt(sum(x * x for x in v))


# --------------------------------------------------------------- slot ---

def test_current_config_gives_no_wind():
    cfg = load_config("hover")
    d = make_disturbance(cfg)
    assert isinstance(d, NoWind)
    assert d.force_w(0.0, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0), LEVEL) == ZERO
    d2 = make_disturbance(cfg, default_wind_params())
    assert isinstance(d2, WindDisturbance)
    assert d2.dt == pytest.approx(0.002)                 # the node's 500 Hz period
    assert norm(d2.force_w(0.0, CENTRE, ZERO, LEVEL)) > 1.0


# ------------------------------------------------------------- fan jet ---

def test_fan_exit_speed_decay_and_nothing_behind():
    f = FanJet((1.0, -2.0, 0.5), (0.0, 3.0, 0.0), 9.0, 0.3, 10.0, 4.0)   # axis normalised to +y
    assert f.n_w == (0.0, 1.0, 0.0)
    assert f.speed(0.0, 0.0) == pytest.approx(9.0)
    assert f.wind_w((1.0, -2.0, 0.5)) == pytest.approx((0.0, 9.0, 0.0))
    assert f.wind_w((1.0, -1.999, 0.5))[1] == pytest.approx(9.0, rel=1e-3)
    on_axis = [f.wind_w((1.0, -2.0 + s, 0.5))[1] for s in np.linspace(0.0, 8.0, 41)]
    assert all(a > b for a, b in zip(on_axis, on_axis[1:]))
    assert on_axis[20] == pytest.approx(9.0 * math.exp(-4.0 / 4.0))     # s = 4 m: exp(-s / L)
    for s in (0.0, 1.0, 3.0):
        across = [f.speed(s, r) for r in np.linspace(0.0, 3.0, 31)]
        assert all(a > b for a, b in zip(across, across[1:]))
        R = 0.3 + s * math.tan(math.radians(10.0))
        assert f.speed(s, R) == pytest.approx(f.speed(s, 0.0) * math.exp(-1.0))  # 1/e radius
    # the same through (s, r) of a point off the axis, in x and in z
    for off in ((0.5, 0.0, 0.0), (0.0, 0.0, -0.5)):
        p = (1.0 + off[0], -2.0 + 2.0, 0.5 + off[2])
        assert f.axial_radial(p) == pytest.approx((2.0, 0.5))
        assert f.wind_w(p)[1] == pytest.approx(f.speed(2.0, 0.5))
    # behind the fan: nothing, however close to the axis
    for p in ((1.0, -2.01, 0.5), (1.0, -5.0, 0.5), (1.2, -2.5, 0.4)):
        assert f.wind_w(p) == ZERO
        assert FanField([f]).wind_w(p) == ZERO


def test_oblique_fan_blows_along_its_axis():
    n = (1.0, 1.0, 0.0)
    f = FanJet(ZERO, n, 8.0, 0.25, 12.0, 3.0)
    w = f.wind_w((1.0, 1.2, 0.1))
    assert w[0] == pytest.approx(w[1]) and w[2] == 0.0 and w[0] > 0.0
    s, r = f.axial_radial((1.0, 1.2, 0.1))
    assert s == pytest.approx(2.2 / math.sqrt(2.0))
    assert r == pytest.approx(math.sqrt(0.2 ** 2 / 2.0 + 0.1 ** 2))
    assert norm(w) == pytest.approx(f.speed(s, r))


def test_field_is_the_sum_of_its_fans():
    fans = default_wind_params().fans
    field = FanField(fans)
    for p in ((0.3, -0.5, 1.4), (-1.0, 0.7, 1.7), (1.4, 0.0, 1.5)):
        want = np.sum([f.wind_w(p) for f in fans], axis=0)
        assert field.wind_w(p) == pytest.approx(tuple(want), rel=1e-12)


def test_default_field_gives_6_to_8_m_s_at_the_centre_along_x():
    prm = default_wind_params()
    assert len(prm.fans) == 2
    for f in prm.fans:                                     # to the side, at flight height, blowing +x
        assert f.c_w[0] < -1.4 - 1.0 and f.c_w[2] == pytest.approx(1.5) and f.n_w == (1.0, 0.0, 0.0)
    assert prm.fans[0].c_w[1] != prm.fans[1].c_w[1]        # side by side in y
    d = WindDisturbance(prm, np.random.default_rng(0), 0.002)
    w = d.wind_w(0.0, CENTRE)
    assert 6.0 <= w[0] <= 8.0
    assert abs(w[1]) < 1e-12 and abs(w[2]) < 1e-12
    # over the weave's x span the wind falls downstream: something to learn
    assert d.wind_w(0.0, (-1.4, 0.0, 1.5))[0] > w[0] > d.wind_w(0.0, (1.4, 0.0, 1.5))[0] > 4.0
    # a shifted flight volume moves the fans with it
    d2 = WindDisturbance(default_wind_params(centre=(2.0, -1.0, 1.0)), np.random.default_rng(0), 0.002)
    assert d2.wind_w(0.0, (2.0, -1.0, 1.0)) == pytest.approx(w)


# ---------------------------------------------------------- turbulence ---

def turb_series(dt, n, seed=5, frac=0.15, T=0.2, p=(0.0, 0.0, 0.0), block=1024, form="first_order"):
    prm = WindParams(fans=(uniform(),), turb_fraction=frac, turb_floor=0.1, turb_T=T, dt=dt,
                     turb_block=block, turb_form=form)
    d = WindDisturbance(prm, np.random.default_rng(seed))
    out = np.empty((n, 3))
    for i in range(n):
        d.force_w(i * dt, p, ZERO, LEVEL)
        out[i] = d.last_turbulence_w
    return out, d


@pytest.mark.parametrize("dt, n", [(0.002, 200_000), (0.05, 40_000)])     # 400 s and 2000 s
def test_turbulence_variance_and_correlation_do_not_depend_on_dt(dt, n):
    """An Euler step (b = sqrt(2 dt / T)) would give 1.27 sigma^2 at dt = 0.05; unscaled
    white noise (b = 1) sigma^2 / (1 - a^2)."""
    x, d = turb_series(dt, n)
    sigma = 0.15 * 6.0                                     # 15 % of the local mean wind
    # >= 400 s / (2 T) ~ 1000 independent samples per axis, 3 axes: variance to <= 2.6 % (1 sd)
    var = x.var(axis=0)
    assert var.mean() == pytest.approx(sigma ** 2, rel=0.10)
    assert np.all(np.abs(var / sigma ** 2 - 1.0) < 0.18)
    assert np.all(np.abs(x.mean(axis=0)) < 0.1 * sigma)
    lag = int(round(0.2 / dt))                             # lag T: exp(-1)
    rho = np.mean([np.corrcoef(x[:-lag, k], x[lag:, k])[0, 1] for k in range(3)])
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)
    rho1 = np.mean([np.corrcoef(x[:-1, k], x[1:, k])[0, 1] for k in range(3)])
    assert rho1 == pytest.approx(math.exp(-dt / 0.2), abs=0.02)
    # the axes are independent
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.1


@pytest.mark.parametrize("dt, n", [(0.002, 200_000), (0.05, 40_000)])     # 400 s and 2000 s
def test_dryden_variance_and_correlations_do_not_depend_on_dt(dt, n):
    """The default form: each component has the sigma^2 asked for at both steps;
    along the flow (x) the autocorrelation is exp(-lag/T), across it (y, z)
    (1 - lag/(2T)) exp(-lag/T), zero at lag 2T where the first-order form has 0.135."""
    x, d = turb_series(dt, n, form="dryden")
    assert isinstance(d._turb, Dryden3)
    sigma = 0.15 * 6.0
    var = x.var(axis=0)
    assert var.mean() == pytest.approx(sigma ** 2, rel=0.10)
    assert np.all(np.abs(var / sigma ** 2 - 1.0) < 0.18)
    assert np.all(np.abs(x.mean(axis=0)) < 0.1 * sigma)
    T = 0.2
    for lag_s in (0.1, 0.2, 0.4):
        lag = int(round(lag_s / dt))
        rho = [np.corrcoef(x[:-lag, k], x[lag:, k])[0, 1] for k in range(3)]
        assert rho[0] == pytest.approx(math.exp(-lag_s / T), abs=0.06)
        lat = (1.0 - lag_s / (2 * T)) * math.exp(-lag_s / T)
        assert np.mean(rho[1:]) == pytest.approx(lat, abs=0.05)
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.1


@pytest.mark.parametrize("T, dt", [(0.2, 0.002), (0.2, 0.05), (0.05, 0.2), (3.0, 0.01)])
def test_dryden_step_is_the_exact_discretisation(T, dt):
    """The transverse step keeps the stationary covariance P = diag(T^3/4, T/4)
    exactly (P = Phi P Phi^T + L L^T), and C P C^T = 1; Phi is exp(A dt) (checked
    against a Taylor series)."""
    g = Dryden3(T, dt, np.random.default_rng(0))
    Phi = np.array(g.phi).reshape(2, 2)
    L = np.array(g.lq).reshape(2, 2)
    P = np.diag([T ** 3 / 4, T / 4])
    np.testing.assert_allclose(Phi @ P @ Phi.T + L @ L.T, P, rtol=1e-10, atol=1e-14 * T ** 3)
    c = np.array(g.c)
    assert c @ P @ c == pytest.approx(1.0, rel=1e-12)
    A = np.array([[0.0, 1.0], [-1.0 / T ** 2, -2.0 / T]]) * dt
    E, term = np.eye(2), np.eye(2)
    for k in range(1, 40):
        term = term @ A / k
        E = E + term
    np.testing.assert_allclose(Phi, E, rtol=1e-9, atol=1e-12)
    assert g.a ** 2 + g.b ** 2 == pytest.approx(1.0)


def test_dryden_axes_follow_the_mean_flow():
    fans = default_wind_params().fans
    assert mean_flow_axis(fans) == pytest.approx((1.0, 0.0, 0.0))
    assert mean_flow_axis(()) == (1.0, 0.0, 0.0)
    g = Dryden3(0.2, 0.002, np.random.default_rng(0), n_w=(0.0, 1.0, 0.0))
    cols = np.array(g.axes).reshape(3, 3)
    np.testing.assert_allclose(cols.T @ cols, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(cols[:, 0], (0.0, 1.0, 0.0))
    # a flow along y: the longitudinal (first-order) component is the y one
    x = np.array([g.step() for _ in range(100_000)])
    lag = 100                                               # 0.2 s = T
    rho = [np.corrcoef(x[:-lag, k], x[lag:, k])[0, 1] for k in range(3)]
    assert rho[1] == pytest.approx(math.exp(-1.0), abs=0.06)
    assert max(rho[0], rho[2]) < 0.27
    with pytest.raises(ValueError, match="turb_form"):
        WindParams(turb_form="karman")


def test_turbulence_follows_local_wind_and_has_a_floor():
    prm = replace(default_wind_params(dt=0.002), turb_floor=0.1)
    d = WindDisturbance(prm, np.random.default_rng(3))
    behind = (-4.0, 0.0, 1.5)                              # behind the fans: mean wind 0, sigma = floor
    assert d.wind_w(0.0, behind) == ZERO
    x = np.array([(d.force_w(0.0, behind, ZERO, LEVEL), d.last_turbulence_w)[1] for _ in range(50_000)])
    assert x.std(axis=0).mean() == pytest.approx(0.1, rel=0.12)
    # no turbulence asked: exactly the mean wind, no draws
    q = still(prm.fans)
    q.force_w(0.0, CENTRE, ZERO, LEVEL)
    assert q.last_turbulence_w == ZERO and q.last_air_w == q.wind_w(0.0, CENTRE)


def test_gauss_markov_exact_discretisation():
    g = GaussMarkov3(0.2, 0.05, np.random.default_rng(0))
    assert g.a == pytest.approx(math.exp(-0.25))
    assert g.a ** 2 + g.b ** 2 == pytest.approx(1.0)
    # each step is a e + b w with the stream's next normal triple (the first triple is the start)
    w = np.random.default_rng(0).standard_normal((1024, 3))
    e = w[0]
    for k in range(1, 6):
        e = g.a * e + g.b * w[k]
        assert g.step() == pytest.approx(tuple(e), abs=1e-15)


def test_seeded_reproducibility_and_block_size_independence():
    for form in ("first_order", "dryden"):
        a, _ = turb_series(0.002, 3000, seed=11, form=form)
        b, _ = turb_series(0.002, 3000, seed=11, form=form)
        c, _ = turb_series(0.002, 3000, seed=12, form=form)
        e, _ = turb_series(0.002, 3000, seed=11, block=7, form=form)   # blocks of 7 rows: the same stream
        assert np.array_equal(a, b)
        assert np.allclose(a, e, rtol=0, atol=1e-15)
        assert not np.allclose(a, c)
    # make_disturbance: the stream of cfg.seed (child seed_stream), or the injected rng
    cfg = load_config("hover")
    prm = default_wind_params()
    runs = []
    for d in (make_disturbance(cfg, prm), make_disturbance(cfg, prm),
              make_disturbance(cfg, replace(prm, seed_stream=4)),
              make_disturbance(cfg, prm, np.random.default_rng(1))):
        runs.append([d.force_w(k * 0.002, CENTRE, ZERO, LEVEL) for k in range(200)])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2] and runs[0] != runs[3]


# --------------------------------------------------------- aerodynamics ---

def test_plate_drag_normal_edge_on_and_sign():
    V = 7.0
    q_max = 0.5 * RHO * CD * AREA * V * V
    for n_b in ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)):        # either face to the wind: pushed downwind
        d = still((uniform((V, 0.0, 0.0)),), plate_area=AREA, plate_cd=CD, rho=RHO, plate_normal_b=n_b)
        F = d.force_w(0.0, ZERO, ZERO, LEVEL)
        assert F == pytest.approx((q_max, 0.0, 0.0), rel=1e-5, abs=1e-9)
    d = still((uniform((V, 0.0, 0.0)),), plate_area=AREA, plate_cd=CD, rho=RHO)
    # wind in the plate's plane (plate normal body x): nothing
    for R, v in ((yaw_R(math.pi / 2), ZERO), (LEVEL, (V, 3.0, -2.0))):
        assert norm(d.force_w(0.0, ZERO, v, R)) < 1e-6
    # the vehicle flying into still air at speed V along the normal: pushed back
    s = still((), plate_area=AREA, plate_cd=CD, rho=RHO)
    assert s.force_w(0.0, ZERO, (V, 0.0, 0.0), LEVEL) == pytest.approx((-q_max, 0.0, 0.0))
    # oblique: (v . n) |v . n| along n; at 60 deg of yaw a quarter of the full force, along body x
    F = d.force_w(0.0, ZERO, ZERO, yaw_R(math.radians(60.0)))
    n = (0.5, math.sqrt(3.0) / 2.0, 0.0)
    assert F == pytest.approx(tuple(0.25 * q_max * c for c in n), rel=1e-5, abs=1e-9)
    # the force grows as the square of the relative wind
    d2 = still((uniform((2.0 * V, 0.0, 0.0)),), plate_area=AREA, plate_cd=CD, rho=RHO)
    assert d2.force_w(0.0, ZERO, ZERO, LEVEL)[0] == pytest.approx(4.0 * q_max, rel=1e-5)


def test_yawing_90_deg_turns_the_plate_from_facing_to_edge_on():
    prm = replace(default_wind_params(dt=0.002), turb_fraction=0.0, turb_floor=0.0)
    d = WindDisturbance(prm, np.random.default_rng(0))
    U = d.wind_w(0.0, CENTRE)[0]
    F0 = d.force_w(0.0, CENTRE, ZERO, yaw_R(0.0))
    F90 = d.force_w(0.0, CENTRE, ZERO, yaw_R(math.pi / 2))
    plate = 0.5 * prm.rho * prm.plate_cd * prm.plate_area * U * U
    drag = prm.k_drag_plane * U
    assert F0 == pytest.approx((drag + plate, 0.0, 0.0), abs=1e-12)    # facing the wind
    assert F90 == pytest.approx((drag, 0.0, 0.0), abs=1e-12)           # edge on: drag only
    assert F0[0] - F90[0] == pytest.approx(plate) and plate > 1.0


def test_linear_drag_proportional_to_relative_wind():
    W = (5.0, -1.0, 0.5)
    d = still((uniform(W),), k_drag_plane=0.2, k_drag_axial=0.2)
    for v in (ZERO, (1.0, 2.0, -0.5), (-3.0, 0.0, 1.0)):
        F = d.force_w(0.0, ZERO, v, yaw_R(0.7))
        assert F == pytest.approx(tuple(0.2 * (w - u) for w, u in zip(W, v)), rel=1e-5, abs=1e-9)
    # moving with the wind: no force (plate too)
    d = WindDisturbance(replace(default_wind_params(dt=0.002), turb_fraction=0.0, turb_floor=0.0),
                        np.random.default_rng(0))
    p = (0.4, 0.3, 1.4)
    assert d.force_w(0.0, p, d.wind_w(0.0, p), yaw_R(0.3)) == ZERO
    # plane and axis coefficients: level, horizontal vs vertical
    d = still((uniform((3.0, 0.0, -2.0)),), k_drag_plane=0.2, k_drag_axial=0.05)
    assert d.force_w(0.0, ZERO, ZERO, LEVEL) == pytest.approx((0.6, 0.0, -0.1), rel=1e-5)
    # tilted 90 deg about body y (body z along world x): the roles swap
    Ry = (0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0)
    assert d.force_w(0.0, ZERO, ZERO, Ry) == pytest.approx((0.15, 0.0, -0.4), rel=1e-5)


def test_params_validate():
    with pytest.raises(ValueError):
        FanJet(ZERO, ZERO, 5.0, 0.3, 10.0, 4.0)
    with pytest.raises(ValueError):
        WindParams(turb_T=0.0)
    with pytest.raises(ValueError):
        WindDisturbance(WindParams(), np.random.default_rng(0))           # no dt anywhere
    p = WindParams(fans=((ZERO, (0.0, 2.0, 0.0), 5.0, 0.3, 10.0, 4.0),), plate_normal_b=(0.0, 0.0, 3.0))
    assert isinstance(p.fans[0], FanJet) and p.fans[0].n_w == (0.0, 1.0, 0.0)
    assert p.plate_normal_b == (0.0, 0.0, 1.0)


def test_force_w_is_cheap():
    us = _benchmark(5000)
    print(f"force_w: {us:.2f} us per call")
    assert us < 20.0


if __name__ == "__main__":
    print(f"force_w: {_benchmark():.2f} us per call (default WindParams: two fans, turbulence, plate)")
