"""The floor under both plants (vehicle_sil/floor.py, issue 13): a vehicle
dropped on it comes to rest on it, a sliding one stops, one above it flies bit
for bit as without a floor, and the contact is stable at the law's step."""
from dataclasses import replace

import pytest

from configs.schema import ConfigError, load_config
from vehicle_sil.dynamics import IdealPlant, RotorPlant, make_plant
from vehicle_sil.floor import contact_accel, floor_params, rest_z, rk4_margin, rk4_radius

DT = 0.002
G = 9.81


def _cfg(**over):
    base = {"floor": {"enabled": True}, "trajectory": {"start": [0.0, 0.0, 1.0, 0.0]}}
    base.update(over)
    return load_config("hover", base)


def _plant(kind, cfg, p0, **kw):
    F = floor_params(cfg.floor, cfg.vehicle, G)
    if kind == "ideal":
        return IdealPlant(cfg.ideal, cfg.vehicle, G, p0, 0.0, F, **kw), F
    return RotorPlant(cfg.vehicle, G, p0, 0.0, F, **kw), F


@pytest.mark.parametrize("kind", ["ideal", "rotors"])
def test_a_vehicle_dropped_from_half_a_metre_comes_to_rest_on_the_floor(kind):
    """No thrust, feet 0.5 m above the floor: it hits at 3.1 m/s, the gear
    takes it within 12 mm (measured: 9.1 mm), it never leaves the floor again,
    and 0.15 s after the impact it rests within 0.1 mm of the static sag
    (0.62 mm), slower than 1 mm/s (measured: 0.06 s)."""
    cfg = _cfg()
    F = floor_params(cfg.floor, cfg.vehicle, G)
    pl, F = _plant(kind, cfg, (0.0, 0.0, F.top + 0.5), landed=False)
    u = 0.0
    t_hit = t_rest = None
    z_min = 1e9
    for k in range(int(1.0 / DT)):
        pl.step(DT, u, (0.0, 0.0, 0.0))
        z = pl.p_w[2]
        if t_hit is None and pl.in_contact:
            t_hit = k * DT
        if t_hit is not None:
            assert pl.in_contact and z < F.top                            # no bounce off the floor
            if t_rest is None and abs(z - rest_z(F, G)) < 1e-4 and max(abs(c) for c in pl.v_w) < 1e-3:
                t_rest = k * DT
        z_min = min(z_min, z)
    lag = 0.0 if kind == "ideal" else cfg.vehicle.rotor_time_constant   # the rotors spin down from hover first
    assert t_hit == pytest.approx((2 * 0.5 / G) ** 0.5 + lag / 2, abs=0.01)   # free fall first
    assert F.top - z_min < 0.012                                           # the gear's stroke
    assert t_rest - t_hit < 0.15
    assert abs(pl.p_w[2] - rest_z(F, G)) < 1e-4
    assert max(abs(c) for c in pl.v_w) < 1e-3
    assert max(abs(c) for c in pl.omega_b) < 1e-3


@pytest.mark.parametrize("kind", ["ideal", "rotors"])
def test_a_vehicle_sliding_on_the_floor_stops_as_coulomb_friction_says(kind):
    """Resting, no thrust, pushed to 1 m/s along x: it stops within
    v^2 / (2 mu g) = 0.102 m (the regularisation lets it creep a little
    further: within 10 %) and is still 0.5 s later."""
    cfg = _cfg()
    F = floor_params(cfg.floor, cfg.vehicle, G)
    pl, F = _plant(kind, cfg, (0.0, 0.0, 0.0), landed=True)
    x = pl._x
    pl._x = x[:3] + (1.0, 0.0) + x[5:]
    for _ in range(int(1.0 / DT)):
        pl.step(DT, 0.0, (0.0, 0.0, 0.0))
    d = 1.0 / (2 * F.mu * G)
    assert d <= pl.p_w[0] < 1.1 * d
    x_then = pl.p_w[0]
    for _ in range(int(0.5 / DT)):
        pl.step(DT, 0.0, (0.0, 0.0, 0.0))
    assert abs(pl.p_w[0] - x_then) < 1e-4
    assert abs(pl.v_w[0]) < 1e-4


def test_a_tilted_vehicle_set_down_is_levelled_by_its_gear():
    """Resting with 10 deg of roll and a yaw rate: the loaded gear levels it
    and stops the turn."""
    import math
    cfg = _cfg()
    pl, F = _plant("ideal", cfg, (0.0, 0.0, 0.0), landed=True)
    a = math.radians(10.0)
    x = pl._x
    pl._x = x[:6] + (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0) + (0.0, 0.0, 1.0) + x[13:]
    for _ in range(int(1.0 / DT)):
        pl.step(DT, 0.0, (0.0, 0.0, 0.0))
    assert pl.R_wb[8] > math.cos(math.radians(0.1))
    assert max(abs(w) for w in pl.omega_b) < 1e-3


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_above_the_floor_a_flight_is_bit_identical_to_one_without(plant):
    """A hover 1 m up, and one whose feet are 2 cm above the floor (inside
    the band where the floor's derivative is used): every state, bit for bit,
    as without a floor, and no contact."""
    for z in (1.0, 0.1):
        with_floor = make_plant(_cfg(plant=plant, trajectory={"start": [0.0, 0.0, z, 0.0]}))
        without = make_plant(load_config("hover", {"plant": plant, "trajectory": {"start": [0.0, 0.0, z, 0.0]}}))
        assert with_floor.floor is not None and without.floor is None
        for k in range(500):
            sg = 1.0 if k % 2 else -1.0
            cmd = (G + 0.3 * (k % 7 - 3), (0.5 * sg, -0.2 * sg, 0.1 * sg))
            for pl in (with_floor, without):
                pl.step(DT, cmd[0], cmd[1], (0.01, 0.0, 0.0))
            assert with_floor.state_tuple() == without.state_tuple()
            assert not with_floor.in_contact
        assert with_floor.p_w[2] - with_floor.floor.top > 0.005     # it came near, not into it
        assert with_floor.specific_force_b == without.specific_force_b


def test_contact_pushes_never_pulls_and_is_zero_above():
    cfg = _cfg()
    F = floor_params(cfg.floor, cfg.vehicle, G)
    level = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert contact_accel(F, (0.0, 0.0, F.top + 1e-12, 0.0, 0.0, -5.0) + level) is None
    assert contact_accel(F, (0.0, 0.0, F.top - 1e-3, 0.0, 0.0, 2.0) + level) is None   # leaving fast
    a = contact_accel(F, (0.0, 0.0, F.top - 1e-3, 0.0, 0.0, -1.0) + level)
    assert a[2] == pytest.approx(F.w2 * 1e-3 + F.c2 * 1.0)


def test_the_contact_is_inside_rk4s_stability_region_at_the_step():
    """RK4 reaches 2.785 along the negative real axis; the defaults' stiffest
    part (the yaw grip, -403 1/s) has a margin of 3.46 at 500 Hz; a
    floor too stiff for the step is refused on loading the plant."""
    assert rk4_radius(complex(-1.0, 0.0)) == pytest.approx(2.785, abs=1e-3)
    assert rk4_radius(complex(0.0, 1.0)) == pytest.approx(2.828, abs=1e-3)
    cfg = _cfg()
    F = floor_params(cfg.floor, cfg.vehicle, G)
    assert 3.4 < rk4_margin(F, DT) < 3.5
    stiff = _cfg(floor={"enabled": True, "natural_freq_hz": 200.0})
    with pytest.raises(ConfigError, match="floor.natural_freq_hz"):
        make_plant(stiff)


def test_the_floor_keys_are_checked_on_load():
    with pytest.raises(ConfigError, match="lifecycle.start"):
        load_config("hover", {"lifecycle": {"start": "landed"}})
    with pytest.raises(ConfigError, match="trajectory.start"):
        load_config("hover", {"floor": {"enabled": True}})              # hover starts at z = 0: inside
    with pytest.raises(ConfigError, match="lifecycle.idle_thrust"):
        load_config("hover", {"lifecycle": {"idle_thrust": 1.0}})       # below control.u_min
    with pytest.raises(ConfigError, match="out of range"):
        load_config("hover", {"floor": {"damping_ratio": -0.1}})
    cfg = load_config("hover", {"floor": {"enabled": True}, "lifecycle": {"start": "landed"}})
    pl = make_plant(cfg)
    assert pl.in_contact and pl.u == 0.0 and pl.v_w == (0.0, 0.0, 0.0)
    assert pl.specific_force_b[2] == pytest.approx(G, abs=1e-9)            # the floor holds it: the IMU reads 1 g
    rot = make_plant(replace(cfg, plant="rotors"))
    assert rot.rotor_speeds == (0.0, 0.0, 0.0, 0.0) and rot.in_contact
