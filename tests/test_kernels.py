"""The compiled plant steps (vehicle_sil/kernels.py) against the reference
(vehicle_sil/dynamics.py rk4_step over the plants' derivatives): bit for bit."""
import math
import random
import subprocess
import sys
from pathlib import Path

import pytest

from configs.schema import load_config
from vehicle_sil import kernels
from vehicle_sil.dynamics import make_plant, rk4_step, ideal_derivative, rotor_derivative

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def k():
    loaded = kernels.load()
    assert loaded is not None, "numba is a dependency: the compiled kernels must load here"
    return loaded


def _unit_q(rng):
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(a * a for a in q))
    return tuple(a / n for a in q)


def test_ideal_step_is_the_reference_bit_for_bit(k):
    rng = random.Random(7)
    for _ in range(5000):
        x = tuple(rng.uniform(-50, 50) for _ in range(6)) + _unit_q(rng) + \
            tuple(rng.uniform(-30, 30) for _ in range(3)) + (rng.uniform(0.0, 40.0),)
        cmd = tuple(rng.uniform(-100, 100) for _ in range(7))
        params = (9.81, rng.choice([0.0, 12.5, 50.0]))
        dt = rng.choice([0.002, 0.001, 1e-4])
        assert k.ideal_rk4(x, cmd, params, dt) == rk4_step(ideal_derivative, x, cmd, params, dt)


def test_rotor_step_is_the_reference_bit_for_bit(k):
    rng = random.Random(8)
    for _ in range(5000):
        x = tuple(rng.uniform(-50, 50) for _ in range(6)) + _unit_q(rng) + \
            tuple(rng.uniform(-30, 30) for _ in range(3)) + tuple(rng.uniform(0, 1500) for _ in range(4))
        cmd = tuple(rng.uniform(0, 1500) for _ in range(4)) + tuple(rng.uniform(-20, 20) for _ in range(3))
        params = (9.81, 1 / rng.uniform(0.3, 2.0), rng.uniform(1e-6, 1e-5), rng.uniform(1e-8, 1e-7),
                  rng.uniform(0.05, 0.3), *(rng.uniform(1e-3, 1e-2) for _ in range(3)),
                  *(rng.uniform(100, 1000) for _ in range(3)), 1 / rng.uniform(0.01, 0.1))
        assert k.rotor_rk4(x, cmd, params, 0.002) == rk4_step(rotor_derivative, x, cmd, params, 0.002)


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_a_plant_with_the_kernel_flies_as_the_reference(k, plant):
    """A thousand steps with changing commands and a wind force: the same states."""
    cfg = load_config("hover", {"plant": plant})
    ref, fast = make_plant(cfg), make_plant(cfg)
    assert fast.use_kernels(k) and not ref.use_kernels(None)
    rng = random.Random(3)
    for i in range(1000):
        u = 9.81 + rng.uniform(-3, 3)
        a = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-1, 1))
        f = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))
        ref.step(0.002, u, a, f)
        fast.step(0.002, u, a, f)
        assert fast.state_tuple() == ref.state_tuple(), i
        assert (fast.R_wb, fast.u, fast.achieved_u, fast.saturated) == (ref.R_wb, ref.u, ref.achieved_u,
                                                                         ref.saturated), i


def test_disabled_by_the_environment():
    """QUADFL_NO_NUMBA=1: the reference runs (load returns None)."""
    code = "from vehicle_sil import kernels; print(kernels.load() is None)"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env={"QUADFL_NO_NUMBA": "1", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)})
    assert r.stdout.strip() == "True", r.stderr


def test_an_unusable_cache_folder_is_not_relied_on(tmp_path):
    """A cache folder that cannot be made (a file stands in its path): the
    reference runs, with no error."""
    import os
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = "from vehicle_sil import kernels; print(kernels.load() is None)"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(blocker / "sub"), PYTHONPATH=str(ROOT))
    env.pop("QUADFL_NO_NUMBA", None)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env)
    assert r.stdout.strip() == "True" and not r.stderr, r.stderr


@pytest.mark.parametrize("yaw_first", [True, False])
def test_compiled_mixer_is_the_reference_bit_for_bit(k, yaw_first):
    """Thrust and speed commands and the saturation flag, across hover,
    yaw saturation, rotors clipped at 0 and at their maximum."""
    from dataclasses import replace

    from vehicle_sil.dynamics import Mixer
    veh = load_config("hover", {"plant": "rotors"}).vehicle
    mixer = Mixer(replace(veh, yaw_first_desaturation=yaw_first))
    flat = mixer.flat()
    rng = random.Random(11)
    seen_sat = 0
    for _ in range(20000):
        u = rng.choice([rng.uniform(-5, 60), 9.81 + rng.uniform(-1, 1)])
        a = tuple(rng.choice([rng.uniform(-400, 400), rng.uniform(-5, 5), 0.0]) for _ in range(3))
        w = tuple(rng.uniform(-20, 20) for _ in range(3))
        f, sat = mixer.thrusts(u, *a, *w)
        got = k.mix(u, *a, *w, flat)
        assert got == (*f, *mixer.speeds(f), sat)
        seen_sat += sat
    assert 1000 < seen_sat < 19000          # both branches were exercised


@pytest.mark.parametrize("yaw_first", [True, False])
def test_fused_rotor_step_is_the_reference_bit_for_bit(k, yaw_first):
    """plant_numba.rotor_step (mixer and RK4 step in one call, constants as
    arrays) against Mixer.thrusts, Mixer.speeds and rk4_step over
    rotor_derivative, over random states, commands and forces."""
    from dataclasses import replace

    import numpy as np

    from vehicle_sil.dynamics import Mixer, RotorPlant, rotation_from_quat
    veh = replace(load_config("hover", {"plant": "rotors"}).vehicle, yaw_first_desaturation=yaw_first)
    mixer = Mixer(veh)
    params = RotorPlant(veh, 9.81).params
    mp, pa = np.array(mixer.flat()), np.array(params)
    rng = random.Random(12)
    seen_sat = 0
    for _ in range(5000):
        x = tuple(rng.uniform(-50, 50) for _ in range(6)) + _unit_q(rng) + \
            tuple(rng.uniform(-30, 30) for _ in range(3)) + tuple(rng.uniform(0, 1500) for _ in range(4))
        u = rng.choice([rng.uniform(-5, 60), 9.81 + rng.uniform(-1, 1)])
        a = tuple(rng.choice([rng.uniform(-400, 400), rng.uniform(-5, 5), 0.0]) for _ in range(3))
        fe = tuple(rng.uniform(-20, 20) for _ in range(3))
        f, sat = mixer.thrusts(u, *a, x[10], x[11], x[12])
        w_cmd = mixer.speeds(f)
        im = params[1]
        y = rk4_step(rotor_derivative, x, w_cmd + (fe[0] * im, fe[1] * im, fe[2] * im), params, 0.002)
        got = k.rotor_step(x, u, *a, *fe, mp, pa, 0.002)
        w = y[13:17]
        assert got == (y, f, w_cmd, sat, (f[0] + f[1] + f[2] + f[3]) * im, rotation_from_quat(*y[6:10]),
                       params[2] * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + w[3] * w[3]) * im)
        seen_sat += sat
    assert 200 < seen_sat < 4800


@pytest.mark.parametrize("tau_u", [None, 10.0])
def test_compiled_law_is_the_reference_bit_for_bit(k, tau_u):
    """law_numba.fl_step against law.fl_step over random attitudes (tilt guard
    and a yaw near the singular attitude included), rates, thrust states (the
    low-thrust guard), feed-forwards, yaw references and saturated thrusts."""
    from dataclasses import replace

    import numpy as np

    from vehicle_sil.dynamics import rotation_from_quat
    from vehicle_sil.law import fl_step, law_consts, law_params
    c = replace(load_config("hover", {"plant": "rotors"}).control, tau_u=tau_u)
    P = law_params(c, 0.002)
    lp = np.array(law_consts(P))
    rng = random.Random(14 if tau_u is None else 15)
    tilted = low = sat = 0
    for _ in range(20000):
        q = _unit_q(rng) if rng.random() < 0.5 else \
            (1.0, rng.gauss(0, 0.2), rng.gauss(0, 0.2), rng.gauss(0, 1.0))
        n = math.sqrt(sum(a * a for a in q))
        R = rotation_from_quat(*(a / n for a in q))
        w = tuple(rng.choice([rng.uniform(-30, 30), rng.uniform(-0.5, 0.5)]) for _ in range(3))
        u = rng.choice([rng.uniform(-1.0, 50.0), 9.81 + rng.uniform(-0.5, 0.5), 0.0])
        state = (u, rng.uniform(-50, 50), u + rng.uniform(-2, 2))
        s_ff = tuple(rng.uniform(-3000, 3000) for _ in range(3))
        yaw = (rng.uniform(-4, 4), rng.uniform(-3, 3), rng.uniform(-10, 10))
        u_sat = rng.choice([None, None, rng.uniform(0.0, 50.0)])
        ref = fl_step(state, w, R, s_ff, yaw, P, u_sat)
        got = k.fl_step(*state, w, R, s_ff, yaw, lp, 0.0 if u_sat is None else u_sat, u_sat is not None)
        assert got == (ref[0], ref[1], tuple(ref[2])), (state, w, R, s_ff, yaw, u_sat)
        tilted += R[8] < P.cos_tilt_max
        low += u <= P.u_min
        sat += u_sat is not None
    assert tilted > 1000 and low > 1000 and sat > 1000


def test_an_onboard_stack_with_the_compiled_law_flies_as_the_reference(k):
    """Onboard.use_kernels: hold, fly (fresh snaps, saturated thrusts), the
    failsafe once the commands stop: the same commands and thrust states."""
    from types import SimpleNamespace

    from vehicle_sil.attitude import ATTITUDE_LAWS
    from vehicle_sil.dynamics import quat_from_yaw, rotation_from_quat
    from vehicle_sil.law import law_params
    from vehicle_sil.onboard import FailsafeGains, Onboard
    cfg = load_config("hover", {"plant": "rotors"})
    vp = cfg.vehicle_process
    P = law_params(cfg.control, 0.002)
    gains = FailsafeGains(vp.failsafe_speed_gain, vp.failsafe_accel_max, vp.failsafe_descent_rate)
    ref, fast = (Onboard(P, 200_000, gains, 0.3, quat_from_yaw(0.3), ATTITUDE_LAWS.get("fl"),
                         cfg.control.k_theta, cfg.control.k_omega) for _ in range(2))
    assert fast.use_kernels(k) and not ref.use_kernels(None)
    imu = SimpleNamespace(specific_force_b=(0.0, 0.0, 9.81))
    rng = random.Random(16)
    modes = set()
    for i in range(3000):
        t_us = i * 2000
        if 0 < i < 2000 and i % 10 == 5:
            snap = (tuple(rng.uniform(-500, 500) for _ in range(3)),
                    (rng.uniform(-3, 3), rng.uniform(-1, 1), 0.0))
            assert ref.offer_snap(t_us, t_us, *snap) == fast.offer_snap(t_us, t_us, *snap)
        R = rotation_from_quat(*_unit_q(rng)) if rng.random() < 0.05 else \
            rotation_from_quat(*quat_from_yaw(rng.uniform(-3, 3)))
        w = tuple(rng.uniform(-2, 2) for _ in range(3))
        u_sat = rng.choice([None, None, None, rng.uniform(5.0, 20.0)])
        assert fast.control(t_us, R, w, None, imu, u_sat) == ref.control(t_us, R, w, None, imu, u_sat), i
        assert fast.thrust == ref.thrust and type(fast.thrust) is type(ref.thrust) and fast.mode == ref.mode
        modes.add(ref.mode)
    assert len(modes) >= 3 and fast.counters() == ref.counters()


@pytest.mark.parametrize("fans", ["scenario", "mixed"])
def test_compiled_dryden_wind_is_the_reference_bit_for_bit(k, fans):
    """WindDisturbance.use_kernels (wind_numba.dryden_wind_force): forces,
    turbulence and air velocities of 2500 periods (over two white-noise
    blocks) at random points, velocities and attitudes, as the reference's;
    the r3_weave wind, and a gaussian fan with a cone one and a turbulence floor."""
    from dataclasses import replace

    from vehicle_sil.dynamics import rotation_from_quat
    from vehicle_sil.wind import FanJet, make_disturbance, wind_params_from_config
    cfg = load_config("r3_weave", {"strategy": "fl+issgpr"})
    prm = wind_params_from_config(cfg)
    if fans == "mixed":
        prm = replace(prm, turb_floor=0.3, turb_block=1000, fans=(
            FanJet((-2.0, 0.0, 1.5), (1.0, 0.2, 0.0), 9.0, 0.3, 10.0, 4.0),
            FanJet((2.0, 1.0, 1.0), (-1.0, 0.0, 0.1), 7.0, 0.25, 15.0, 3.0, 0.5, "cone")))
    ref, fast = make_disturbance(cfg, prm), make_disturbance(cfg, prm)
    assert fast.use_kernels(k) and not ref.use_kernels(None)
    rng = random.Random(17)
    for i in range(2500):
        p = (rng.uniform(-4, 4), rng.uniform(-2, 2), rng.uniform(0, 3))
        v = tuple(rng.uniform(-3, 3) for _ in range(3))
        R = rotation_from_quat(*_unit_q(rng))
        assert fast.force_w(i * 0.002, p, v, R) == ref.force_w(i * 0.002, p, v, R), i
        assert (fast.last_turbulence_w, fast.last_air_w) == (ref.last_turbulence_w, ref.last_air_w), i
    assert fast.wind_w(0.0, p) == ref.wind_w(0.0, p)


def test_the_compiled_wind_is_only_for_dryden_turbulence(k):
    from dataclasses import replace

    from vehicle_sil.wind import make_disturbance, wind_params_from_config
    cfg = load_config("r3_weave", {"strategy": "fl+issgpr"})
    prm = wind_params_from_config(cfg)
    assert not make_disturbance(cfg, replace(prm, turb_form="first_order")).use_kernels(k)
    assert not make_disturbance(cfg, replace(prm, turb_fraction=0.0, turb_floor=0.0)).use_kernels(k)


def test_both_processes_kernels_load_without_importing_scipy_linalg_which_stays_importable():
    """configs/jit.py: numba's BLAS probe (an import of scipy.linalg, 0.1 s of a
    process's start) is skipped; the kernels of both processes still load, and
    scipy.linalg imports as before afterwards."""
    pytest.importorskip("numba")
    code = (
        "import sys\n"
        "from vehicle_sil import kernels\n"
        "from offboard import issgpr\n"
        "assert kernels.load() is not None\n"
        "assert issgpr.kernel_info()['backend'].startswith('numba'), issgpr.kernel_info()\n"
        "assert 'scipy.linalg' not in sys.modules\n"
        "import scipy.linalg\n"
        "assert scipy.linalg.cholesky([[4.0]])[0][0] == 2.0\n"
        "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]


def _stack(cfg, k):
    """A flight's plant, onboard stack, wind and onboard noise as the node makes
    them, compiled (``k``) or not."""
    from vehicle_sil import seeds
    from vehicle_sil.dynamics import quat_from_yaw
    from vehicle_sil.law import law_params
    from vehicle_sil.onboard import FailsafeGains, Onboard
    from vehicle_sil.sensors import NoiseBlock
    from vehicle_sil.wind import make_disturbance
    vp = cfg.vehicle_process
    plant = make_plant(cfg)
    ob = Onboard(law_params(cfg.control, 0.002), int(vp.command_hold_s * 1e6),
                 FailsafeGains(vp.failsafe_speed_gain, vp.failsafe_accel_max, vp.failsafe_descent_rate),
                 0.0, quat_from_yaw(0.0), None, cfg.control.k_theta, cfg.control.k_omega)
    wind = make_disturbance(cfg)
    noise = NoiseBlock(seeds.rng(cfg.seed, "onboard_sensors"), [1e-3] * 3 + [2e-3] * 3, block=300)
    for part in (plant, ob, wind):
        if hasattr(part, "use_kernels"):
            part.use_kernels(k)
    return plant, ob, wind, noise


def _reference_tick(t_us, plant, ob, wind, noise, u_sat):
    """Steps 4 and 5 of VehicleNode._loop as separate calls (the node's fallback)."""
    from vehicle_sil.sensors import perturb_rotation
    from vehicle_sil.wind import NoWind
    nb = noise.next()
    R_true = plant.R_wb
    R_est = perturb_rotation(R_true, nb[3], nb[4], nb[5])
    w = plant.omega_b
    u_cmd, alpha_b = ob.control(t_us, R_est, (w[0] + nb[0], w[1] + nb[1], w[2] + nb[2]), None, plant, u_sat)
    x = plant.state_tuple()
    f = (0.0, 0.0, 0.0) if isinstance(wind, NoWind) else wind.force_w(t_us * 1e-6, x[0:3], x[3:6], R_true)
    plant.step(0.002, u_cmd, alpha_b, f)
    return u_cmd


def _same_stacks(a, b):
    (pa, oa, wa, na), (pb, ob, wb, nb) = a, b
    assert pa.state_tuple() == pb.state_tuple()
    assert (pa.R_wb, pa.u, pa.achieved_u, pa.saturated, pa.rotor_thrust_cmd, pa.rotor_speed_cmd,
            pa.achieved_alpha_b, pa.specific_force_b) == (pb.R_wb, pb.u, pb.achieved_u, pb.saturated,
                                                          pb.rotor_thrust_cmd, pb.rotor_speed_cmd,
                                                          pb.achieved_alpha_b, pb.specific_force_b)
    assert oa.thrust == ob.thrust and type(oa.thrust) is type(ob.thrust)
    assert (oa.mode, oa.counters(), oa.fs_entry) == (ob.mode, ob.counters(), ob.fs_entry)
    if hasattr(wa, "last_air_w"):
        assert (wa.last_turbulence_w, wa.last_air_w) == (wb.last_turbulence_w, wb.last_air_w)
    assert na._i == nb._i


@pytest.mark.parametrize("scenario", ["hover", "r3_weave"])
@pytest.mark.parametrize("tau_u", [None, 10.0])
def test_fused_tick_is_the_separate_calls_bit_for_bit(k, scenario, tau_u):
    """tick_numba.fl_rotor_tick through FusedTick.run against the reference
    (sensors.perturb_rotation, law.fl_step, wind.WindDisturbance.force_w,
    rk4_step over rotor_derivative, with no kernel at all) over random plant
    states (tilt guard, low thrust, saturated rotors), thrust states,
    commands and yaw references; calm and with the R3 wind (thrust error 3 %)."""
    from vehicle_sil.law import ThrustState
    from vehicle_sil.tick import FusedTick
    cfg = load_config(scenario, {"plant": "rotors", "control": {"tau_u": tau_u}, "strategy": "fl"})
    fast, ref = _stack(cfg, k), _stack(cfg, None)
    tick = FusedTick.make(k, fast[0], fast[1], fast[2], fast[3], 0.002)
    assert tick is not None and FusedTick.make(None, *ref, 0.002) is None
    rng = random.Random(21 if tau_u is None else 22)
    tilted = low = sat = 0
    for i in range(3000):
        t_us = i * 2000
        q = _unit_q(rng) if rng.random() < 0.3 else \
            (1.0, rng.gauss(0, 0.1), rng.gauss(0, 0.1), rng.gauss(0, 1.0))
        x = tuple(rng.uniform(-3, 3) for _ in range(6)) + q + \
            tuple(rng.uniform(-5, 5) for _ in range(3)) + tuple(rng.uniform(0, 1000) for _ in range(4))
        n = math.sqrt(sum(a * a for a in x[6:10]))
        x = x[:6] + tuple(a / n for a in x[6:10]) + x[10:]
        u = rng.choice([rng.uniform(-1.0, 30.0), 9.81 + rng.uniform(-0.5, 0.5), 0.0])
        th = ThrustState(u, rng.uniform(-50, 50), u + rng.uniform(-2, 2))
        snap = (tuple(rng.uniform(-3000, 3000) for _ in range(3)),
                (rng.uniform(-4, 4), rng.uniform(-3, 3), rng.uniform(-10, 10)))
        was_sat = rng.random() < 0.3
        u_ach = rng.uniform(0.0, 30.0)
        for plant, ob, _, _ in (fast, ref):
            plant._x = x                      # a state of the test's choosing, as the reference left it
            plant._saturated, plant._achieved_u = was_sat, u_ach
            ob.thrust = th
            assert ob.offer_snap(t_us, t_us, *snap) == "accepted"
        assert fast[1].law_plain(t_us)
        u_ref = _reference_tick(t_us, *ref, u_ach if was_sat else None)
        assert tick.run() == u_ref, i
        _same_stacks(fast, ref)
        tilted += fast[1]._tilt_on
        low += fast[1]._low_on
        sat += fast[0].saturated
    assert tilted > 300 and low > 300 and 100 < sat < 2900


def test_a_flight_alternating_fused_and_separate_ticks_is_the_reference(k):
    """The node's choice each period (Onboard.law_plain): fused in HOLD and
    FLY, the separate calls in the failsafe after the commands stop and when
    they come back; each state the other path left is taken up. A flight in
    the R3 wind against one with no kernel at all: the same, period by period."""
    from vehicle_sil.tick import FusedTick
    cfg = load_config("r3_weave", {"strategy": "fl"})
    fast, ref = _stack(cfg, k), _stack(cfg, None)
    tick = FusedTick.make(k, *fast, 0.002)
    rng = random.Random(23)
    u_sat = {id(fast): None, id(ref): None}
    kinds = set()
    for i in range(4000):
        t_us = i * 2000
        if 20 <= i < 1500 and i % 5 == 0 or i > 2200 and i % 5 == 0:     # the failsafe between (hold 0.5 s)
            snap = (tuple(rng.uniform(-300, 300) for _ in range(3)), (rng.uniform(-1, 1), 0.0, 0.0))
            for _, ob, _, _ in (fast, ref):
                ob.offer_snap(t_us, t_us, *snap)
        for stack in (fast, ref):
            plant, ob = stack[0], stack[1]
            if stack is fast and ob.law_plain(t_us):
                tick.run()
                kinds.add(("fused", ob.mode))
            else:
                _reference_tick(t_us, *stack, u_sat[id(stack)])
                if stack is fast:
                    kinds.add(("separate", ob.mode))
            u_sat[id(stack)] = plant.achieved_u if plant.saturated else None
        _same_stacks(fast, ref)
    assert kinds == {("fused", 0), ("fused", 1), ("separate", 2)}, kinds


def test_the_compiled_tick_is_compiled_again_when_what_it_calls_changed(tmp_path, monkeypatch):
    """numba's cache stamps tick_numba.py only: a digest of the kernels it calls
    is kept beside it (one per copy of the package), and a different one (or
    none) empties its cache first."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))

    class Dispatcher:
        emptied = 0

        def recompile(self):
            self.emptied += 1

    d = Dispatcher()
    kernels._fresh_if_stale(d, "abc")              # nothing kept: emptied
    kernels._mark_fresh("abc")
    kernels._fresh_if_stale(d, "abc")              # the same sources: kept
    kernels._fresh_if_stale(d, "abd")              # changed: emptied
    assert d.emptied == 2
    stamp = Path(kernels._tick_stamp())
    assert stamp.parent == tmp_path and stamp.read_text().strip() == "abc"
    assert len(kernels._tick_sources()) == 64


@pytest.mark.parametrize("scenario,plant", [("hover", "ideal"), ("hover", "rotors"), ("r3_weave", "rotors")])
def test_compiled_pose_sample_is_the_reference_bit_for_bit(k, tmp_path, scenario, plant):
    """pose_numba.pose_ned through VehicleNode._pose_fields against the
    reference (sensors.perturb_quaternion, DifferencedVelocity, the frames of
    mavlink_dialect.frames) over random plant states: noisy velocity (hover),
    differenced positions (r3_weave), either plant's state tuple, attitudes
    either side of the w >= 0 flip."""
    from mavlink_dialect.differencing import DifferencedVelocity
    from mavlink_dialect.transport import NullTransport
    from vehicle_sil.node import VehicleNode
    cfg = load_config(scenario, {"plant": plant})
    fast, ref = (VehicleNode(cfg, NullTransport(), str(tmp_path / f"{n}.tlog")) for n in ("fast", "ref"))
    fast._use_pose_kernel(k)
    ref._use_pose_kernel(None)
    assert fast._pose_k is not None and ref._pose_k is None
    assert (ref.vel_est is not None) == (scenario == "r3_weave")
    rng = random.Random(24)
    n = len(fast.plant.state_tuple())
    flips = 0
    for i in range(3000):
        x = tuple(rng.uniform(-5, 5) for _ in range(6)) + _unit_q(rng) + \
            tuple(rng.uniform(-5, 5) for _ in range(n - 10))
        fast.plant._x = ref.plant._x = x
        got, want = fast._pose_fields(), ref._pose_fields()
        assert got == want, i
        flips += (x[6] + x[9]) < 0.0
    assert 500 < flips < 2500
    if ref.vel_est is not None:
        assert isinstance(ref.vel_est, DifferencedVelocity)
        assert tuple(fast._pose_dv) == ref.vel_est.p + ref.vel_est.v
