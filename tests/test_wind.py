"""Tests of vehicle_sil.wind: the fan jets (from ``wind.fans``), the turbulence,
the drag and plate forces. The default wind is the configuration's
(``configs/defaults.yaml``); its wall time per call is ``tools.bench``'s."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from configs.schema import ConfigError, dump_yaml, load_config
from vehicle_sil import seeds
from vehicle_sil.wind import (Dryden3, FanField, FanJet, GaussMarkov3, NoWind, WindDisturbance, WindParams,
                              fans_from_config, make_disturbance, mean_flow_axis, wind_params_from_config)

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


def lab_config(scenario="hover", **wind):
    """A configuration with the shipped wind on (``wind`` overrides its keys)."""
    return load_config(scenario, {"wind": {"model": "fans", **wind}})


def lab(**over) -> WindParams:
    """The shipped wind's parameters (configs/defaults.yaml), ``over`` replacing fields."""
    return replace(wind_params_from_config(lab_config()), **over)


def still(fans, **kw):
    """A disturbance with turbulence off; only what ``kw`` turns on."""
    base = dict(fans=fans, turb_fraction=0.0, turb_floor=0.0, k_drag_plane=0.0, k_drag_axial=0.0,
                plate_area=0.0, dt=0.002)
    base.update(kw)
    return WindDisturbance(lab(**base), np.random.default_rng(0))


def norm(v):
    return math.sqrt(sum(x * x for x in v))


# --------------------------------------------------------------- slot ---

def test_current_config_gives_no_wind():
    cfg = load_config("hover")
    d = make_disturbance(cfg)
    assert isinstance(d, NoWind)
    assert d.force_w(0.0, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0), LEVEL) == ZERO
    d2 = make_disturbance(cfg, lab())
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
    fans = lab().fans
    field = FanField(fans)
    for p in ((0.3, -0.5, 1.4), (-1.0, 0.7, 1.7), (1.4, 0.0, 1.5)):
        want = np.sum([f.wind_w(p) for f in fans], axis=0)
        assert field.wind_w(p) == pytest.approx(tuple(want), rel=1e-12)


def test_default_field_gives_6_to_8_m_s_at_the_centre_along_x():
    prm = lab()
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
    d2 = WindDisturbance(wind_params_from_config(lab_config(centre=[2.0, -1.0, 1.0])),
                         np.random.default_rng(0), 0.002)
    assert d2.wind_w(0.0, (2.0, -1.0, 1.0)) == pytest.approx(w)


# ---------------------------------------------------------- turbulence ---

def turb_series(dt, n, seed=5, frac=0.15, T=0.2, p=(0.0, 0.0, 0.0), block=1024, form="first_order"):
    prm = lab(fans=(uniform(),), turb_fraction=frac, turb_floor=0.1, turb_T=T, dt=dt,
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
    fans = lab().fans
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
        lab(turb_form="karman")


def test_turbulence_follows_local_wind_and_has_a_floor():
    prm = lab(dt=0.002, turb_floor=0.1)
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
    # make_disturbance: the "wind" stream of cfg.seed (vehicle_sil.seeds), or the injected rng
    cfg = lab_config()
    prm = wind_params_from_config(cfg)
    assert seeds.STREAMS.index("wind") == 3              # the hand-numbered child 3 of before
    before = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(3,)))
    runs = []
    for d in (make_disturbance(cfg), make_disturbance(cfg, prm),
              WindDisturbance(prm, before, 0.002),
              make_disturbance(replace(cfg, seed=cfg.seed + 1)),
              make_disturbance(cfg, prm, np.random.default_rng(1))):
        runs.append([d.force_w(k * 0.002, CENTRE, ZERO, LEVEL) for k in range(200)])
    assert runs[0] == runs[1] == runs[2]
    assert runs[0] != runs[3] and runs[0] != runs[4]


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
    prm = lab(dt=0.002, turb_fraction=0.0, turb_floor=0.0)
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
    d = WindDisturbance(lab(dt=0.002, turb_fraction=0.0, turb_floor=0.0), np.random.default_rng(0))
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
    with pytest.raises(ValueError, match="lateral_decay"):
        FanJet(ZERO, (1.0, 0.0, 0.0), 5.0, 0.3, 10.0, 4.0, None, "cone")
    with pytest.raises(ValueError, match="lateral_decay"):
        FanJet(ZERO, (1.0, 0.0, 0.0), 5.0, 0.3, 10.0, 4.0, 0.25, "gaussian")
    with pytest.raises(ValueError, match="profile"):
        FanJet(ZERO, (1.0, 0.0, 0.0), 5.0, 0.3, 10.0, 4.0, None, "tophat")
    with pytest.raises(ValueError):
        lab(turb_T=0.0)
    with pytest.raises(ValueError):
        WindDisturbance(lab(), np.random.default_rng(0))                  # no dt anywhere
    p = lab(fans=((ZERO, (0.0, 2.0, 0.0), 5.0, 0.3, 10.0, 4.0),), plate_normal_b=(0.0, 0.0, 3.0))
    assert isinstance(p.fans[0], FanJet) and p.fans[0].n_w == (0.0, 1.0, 0.0)
    assert p.plate_normal_b == (0.0, 0.0, 1.0)


# ------------------------------------------------ wind.fans, the config ---

# Today's fan tuple (vehicle_sil/wind.py's default_wind_params before the fans
# became data), hard-coded: the shipped wind.fans must give exactly these.
def todays_fans(centre=(0.0, 0.0, 1.5)):
    cx, cy, cz = centre
    x_fan = cx - 2.75
    return tuple(FanJet((x_fan, cy + dy, cz), (1.0, 0.0, 0.0), 9.0, 0.3, 10.0, 4.0) for dy in (-0.4, 0.4))


def todays_params(centre=(0.0, 0.0, 1.5)):
    return WindParams(fans=todays_fans(centre), turb_fraction=0.15, turb_floor=0.1, turb_T=0.2,
                      turb_form="dryden", k_drag_plane=0.2, k_drag_axial=0.1, plate_normal_b=(1.0, 0.0, 0.0),
                      plate_area=0.05, plate_cd=1.28, rho=1.225, turb_block=1024, dt=None)


@pytest.mark.parametrize("centre", [(0.0, 0.0, 1.5), (2.0, -1.0, 1.0), (0.1, 0.7, 2.3)])
def test_shipped_fans_are_todays_bit_for_bit(centre):
    got = wind_params_from_config(lab_config(centre=list(centre)))
    want = todays_params(centre)
    assert got == want                                    # every field, fans included, exactly
    assert [f._consts() for f in got.fans] == [f._consts() for f in want.fans]
    rng = np.random.default_rng(4)
    pts = [tuple(float(x) for x in np.asarray(centre) + rng.uniform(-3.0, 3.0, 3)) for _ in range(300)]
    a, b = FanField(got.fans), FanField(want.fans)
    assert [a.wind_w(p) for p in pts] == [b.wind_w(p) for p in pts]
    # the whole disturbance, turbulence and plate included, call by call
    da = WindDisturbance(got, np.random.default_rng(9), 0.002)
    db = WindDisturbance(want, np.random.default_rng(9), 0.002)
    for k, p in enumerate(pts):
        R = yaw_R(0.01 * k)
        assert da.force_w(k * 0.002, p, (0.3, -0.2, 0.1), R) == db.force_w(k * 0.002, p, (0.3, -0.2, 0.1), R)
    # the R3 scenarios fly the shipped fans
    for name in ("r3_weave", "r3_yaw"):
        assert wind_params_from_config(load_config(name)).fans == todays_fans()


def fan(**kw):
    f = {"position": [-2.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0], "exit_speed": 8.0, "core_radius": 0.25,
         "spread_deg": 12.0, "axial_decay": 3.0, "lateral_decay": None, "profile": "gaussian"}
    f.update(kw)
    return f


@pytest.mark.parametrize("fans, words", [
    ([fan(), fan(axis=[0.0, 0.0, 0.0])], ["wind.fans[1].axis", "nonzero"]),
    ([fan(exit_speed=-1.0)], ["wind.fans[0].exit_speed", "out of range"]),
    ([fan(colour="red")], ["unknown config key 'wind.fans[0].colour'"]),
    ([fan(profile="tophat")], ["wind.fans[0].profile", "tophat", "gaussian", "cone"]),
    ([fan(profile="cone")], ["wind.fans[0].lateral_decay", "cone"]),
    ([fan(lateral_decay=0.3)], ["wind.fans[0].lateral_decay", "cone only"]),
    ([{k: v for k, v in fan().items() if k != "core_radius"}],
     ["missing config key 'wind.fans[0].core_radius'"]),
    ([fan(axis=[1.0, 0.0])], ["wind.fans[0].axis", "3 numbers"]),
    ([fan(spread_deg=95.0)], ["wind.fans[0].spread_deg", "out of range"]),
    (fan(), ["wind.fans", "list of mappings", "position"]),
    ([[1.0, 2.0]], ["wind.fans", "list of mappings"]),
])
def test_bad_fans_name_the_key(fans, words):
    with pytest.raises(ConfigError) as e:
        lab_config(fans=fans)
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_fans_from_yaml_load_reload_and_normalise(tmp_path):
    f = tmp_path / "my_lab.yaml"
    f.write_text("""\
wind:
  model: fans
  centre: [1.0, 2.0, 1.0]
  fans:
    - position: [0.0, -3.0, 0.5]
      axis: [0.0, 2.0, 0.0]
      exit_speed: 10.0
      core_radius: 0.2
      spread_deg: 15.0
      axial_decay: 3.3
      lateral_decay: 0.25
      profile: cone
""")
    cfg = load_config(f)
    (fc,) = cfg.wind.fans
    assert fc.axis == (0.0, 2.0, 0.0) and fc.profile == "cone" and fc.lateral_decay == 0.25
    (j,) = fans_from_config(cfg.wind)
    assert j.c_w == (1.0, -1.0, 1.5) and j.n_w == (0.0, 1.0, 0.0)     # relative to the centre; unit axis
    g = tmp_path / "resolved.yaml"
    g.write_text(dump_yaml(cfg))
    assert load_config(g) == cfg


def test_user_fan_lists_of_one_and_three():
    one = lab_config(fans=[fan(profile="cone", lateral_decay=0.3)])
    (j,) = wind_params_from_config(one).fans
    assert j.profile == "cone" and j.c_w == (-2.0, 0.0, 1.5)
    d = make_disturbance(one)
    assert d.wind_w(0.0, CENTRE) == pytest.approx(j.wind_w(CENTRE), rel=1e-12)
    assert d.wind_w(0.0, CENTRE)[0] == pytest.approx(8.0 * math.exp(-2.0 / 3.0), rel=1e-12)  # inside the core
    three = lab_config(fans=[fan(), fan(position=[0.0, -2.0, 0.0], axis=[0.0, 1.0, 0.0]),
                             fan(position=[0.5, 0.5, -1.0], axis=[0.0, 0.0, 1.0], profile="cone",
                                 lateral_decay=0.5, exit_speed=4.0)])
    prm = wind_params_from_config(three)
    assert len(prm.fans) == 3 and [f.profile for f in prm.fans] == ["gaussian", "gaussian", "cone"]
    d = make_disturbance(three)
    for p in ((0.0, 0.0, 1.5), (0.4, 0.3, 1.2), (-1.0, 1.0, 2.0)):
        want = np.sum([f.wind_w(p) for f in prm.fans], axis=0)
        assert d.wind_w(0.0, p) == pytest.approx(tuple(want), rel=1e-12, abs=1e-15)
        assert all(abs(c) > 0.0 for c in d.wind_w(0.0, p))          # every fan reaches these points
    F = [d.force_w(k * 0.002, CENTRE, ZERO, LEVEL) for k in range(50)]
    assert all(math.isfinite(c) for f in F for c in f) and len(set(F)) == 50
    assert mean_flow_axis(prm.fans) == pytest.approx(tuple(np.ones(3) / math.sqrt(3.0)))
    # no fans: room air only (the turbulence floor), no mean wind
    none = make_disturbance(lab_config(fans=[]))
    assert none.wind_w(0.0, CENTRE) == ZERO and norm(none.force_w(0.0, CENTRE, ZERO, LEVEL)) > 0.0


# ------------------------------------------------------- cone profile ---

def cone(V0=10.0, r0=0.2, spread=15.0, L=1.0 / 0.3, lat=0.25, c=ZERO, n=(1.0, 0.0, 0.0)):
    return FanJet(c, n, V0, r0, spread, L, lat, "cone")


def test_cone_is_flat_inside_its_radius_continuous_at_it_and_exponential_outside():
    f = cone()
    for s in (0.0, 0.5, 2.0, 5.0):
        R = f.cone_radius(s)
        assert R == pytest.approx(0.2 + s * math.tan(math.radians(15.0)))
        top = f.speed(s, 0.0)
        assert top == pytest.approx(10.0 * math.exp(-0.3 * s))
        assert all(f.speed(s, r) == top for r in np.linspace(0.0, R, 25))          # flat, exactly
        assert f.speed(s, R * (1.0 + 1e-9)) == pytest.approx(top, rel=1e-8)        # continuous at R(s)
        out = [f.speed(s, R + k * 0.25) for k in range(6)]                          # e-folds every 0.25 m
        for k in range(1, 6):
            assert out[k] == pytest.approx(top * math.exp(-k), rel=1e-12)
        logs = np.log([f.speed(s, R + x) for x in np.linspace(0.01, 2.0, 40)])
        assert np.allclose(np.diff(logs, 2), 0.0, atol=1e-9)                       # log-linear outside
    assert f.speed(-0.01, 0.0) == 0.0
    # the hot path gives the same field, inside the core and outside it
    field = FanField([f])
    for p in ((1.0, 0.1, 0.0), (1.0, 0.0, 0.4), (2.0, -1.3, 0.7), (0.3, 0.0, 0.0), (-0.1, 0.0, 0.0)):
        assert field.wind_w(p) == pytest.approx(f.wind_w(p), rel=1e-12, abs=1e-300)


def test_cone_is_the_authors_model():
    """The authors' WindModel.velocity (github.com/alspitz/python_utils, wind.py),
    written here from its formula with their defaults: vmax 10, radius 0.2,
    decay_lat 4, decay_long 0.3, dispangle 15 deg."""
    pos, direction = np.array((0.5, -0.2, 1.0)), np.array((1.0, 1.0, 0.0)) / math.sqrt(2.0)
    vmax, radius, decay_lat, decay_long, slope = 10.0, 0.2, 4.0, 0.3, math.tan(math.radians(15.0))

    def theirs(p):
        dist = p - pos
        along = dist @ direction
        if along < 0:
            return np.zeros(3)
        perp = np.linalg.norm(np.cross(dist, direction))
        beyond = max(0.0, perp - (radius + slope * along))
        return vmax * np.exp(-decay_lat * beyond) * np.exp(-decay_long * along) * direction

    f = cone(c=tuple(pos), n=(1.0, 1.0, 0.0), lat=1.0 / decay_lat, L=1.0 / decay_long)
    field = FanField([f])
    pts = np.random.default_rng(2).uniform(-4.0, 4.0, (500, 3))
    for p in pts:
        want = theirs(p)
        assert f.wind_w(tuple(p)) == pytest.approx(tuple(want), rel=1e-12, abs=1e-12)
        assert field.wind_w(tuple(p)) == pytest.approx(tuple(want), rel=1e-12, abs=1e-12)
