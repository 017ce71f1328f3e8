"""The closed shapes (offboard/shapes.py: ``circle``, ``lemniscate``,
``helix``), built through the registry from the configuration, and
``duration: auto`` (configs/schema.py resolve_duration, resolved by the front
end, refused by the processes started by hand).

Derivatives are checked against central finite differences with the
tolerance of tests/test_trajectory.py (its module docstring), away from the
ends of the two ramps, where the derivative above snap jumps by design;
at those ends, continuity is checked directly."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from configs.schema import ConfigError, dump_yaml, fixed_duration, load_config, resolve_duration
from offboard.kinds import KINDS, make_trajectory
from offboard.shapes import Circle, Helix, Lemniscate
from test_trajectory import H_BOUND, POS, YAW, check_all_derivatives, jumps, times_away_from
from tools.envelope import check
from tools.flight import fly, with_duration

START = [1.0, -2.0, 1.5, 0.4]


def shape(kind, **keys):
    cfg = load_config(None, {"trajectory": {"kind": kind, "start": START, **keys}})
    return make_trajectory(cfg.trajectory)


def ramp_ends(tr):
    return [tr.at, tr.at + tr.ramp, tr.stop, tr.stop + tr.ramp]


VARIANTS = {
    "circle": ("circle", {}),
    "circle xz cw at 30 deg": ("circle", {"plane": "xz", "direction": "cw", "start_angle_deg": 30.0,
                                          "radius": 0.7, "peak_speed": 1.3, "laps": 2}),
    "circle tangent cw": ("circle", {"yaw_mode": "tangent", "direction": "cw", "laps": 1.5}),
    "helix": ("helix", {}),
    "helix yz down": ("helix", {"plane": "yz", "rise_per_lap": -0.4, "laps": 1.25, "ramp": 1.3}),
    "helix tangent": ("helix", {"yaw_mode": "tangent", "start_angle_deg": 170.0}),
    "lemniscate": ("lemniscate", {}),
    "lemniscate xz": ("lemniscate", {"plane": "xz", "a": 1.0, "b": 0.3, "peak_speed": 1.5, "laps": 3}),
    "lemniscate tangent": ("lemniscate", {"yaw_mode": "tangent", "a": 2.0, "b": 0.5, "peak_speed": 1.5,
                                          "at": 0.0}),
}


@pytest.fixture(params=sorted(VARIANTS))
def variant(request):
    kind, keys = VARIANTS[request.param]
    return shape(kind, **keys)


# ----------------------------------------------------------- the interface ---

@pytest.mark.parametrize("kind, cls", [("circle", Circle), ("lemniscate", Lemniscate), ("helix", Helix)])
def test_each_kind_is_registered_with_its_keys(kind, cls):
    """The registry builds each kind from its defaults (defaults.yaml), as a
    continuous reference starting at ``start``; its keys are its dataclass's."""
    tr = shape(kind)
    assert type(tr) is cls is KINDS[kind] and tr.continuous
    assert tr.start_pose == tuple(START)
    cfg = load_config(None, {"trajectory": {"kind": kind}})
    assert math.isfinite(tr.duration) and tr.duration == tr.stop + tr.ramp
    assert {"plane", "peak_speed", "laps", "at", "ramp", "yaw_mode"} <= set(vars(cfg.trajectory.params))


def test_every_variant_has_the_one_interface(variant):
    """Segments tile [0, t_end) in order with unique names, ``hover``,
    ``entry``, ``lap k`` ..., ``exit``, ``hold``; lap k ends where the phase
    has made k turns (or at the exit); after ``duration`` it is at rest."""
    tr = variant
    t_end = tr.duration + 2.0
    segs = tr.segments(t_end)
    assert segs[0].t_start == 0.0 and segs[-1].t_end == t_end
    assert all(a.t_end == b.t_start for a, b in zip(segs, segs[1:])), segs
    names = [s.name for s in segs]
    assert len(set(names)) == len(names)
    laps = [s for s in segs if s.name.startswith("lap ")]
    assert names == (["hover"] if tr.at > 0 else []) + ["entry"] + [s.name for s in laps] + ["exit", "hold"]
    assert segs[names.index("entry")].t_end == tr.at + tr.ramp
    assert segs[names.index("exit")].t_start == tr.stop and segs[names.index("hold")].t_start == tr.duration
    for s in laps[:-1]:
        k = int(s.name.split()[1])
        assert tr.phase(s.t_end)[0] == pytest.approx(2 * math.pi * k, abs=1e-9)
    assert laps[-1].t_end == tr.stop
    r = tr.sample(tr.duration + 0.5)
    assert np.abs(np.concatenate([r.v_w, r.a_w, r.j_w, r.s_w])).max() == 0.0 and r.psi_dot == r.psi_ddot == 0.0


def test_the_figure_eight_scenario_segments():
    tr = make_trajectory(load_config("figure_eight").trajectory)
    assert [s.name for s in tr.segments(tr.duration + 3.0)] == ["hover", "entry", "lap 1", "lap 2", "exit",
                                                                 "hold"]


# ----------------------------------------------------------- smoothness ---

def test_each_derivative_is_the_rate_of_the_one_below(variant):
    """v, a, j, s and psi_dot, psi_ddot against central differences of the
    one below, over the whole flight and a second after it, away from the
    four ramp ends."""
    tr = variant
    ts = times_away_from(tr.duration + 1.0, ramp_ends(tr), 3 * H_BOUND)
    assert ts.size > 300
    check_all_derivatives(tr.sample, ts)


def test_continuous_through_snap_at_the_ends_of_the_warp(variant):
    """At the start and end of the warp in and of the warp out, p through s
    and the yaw agree on both sides (``delta = 1e-8 s``: a jump is at most
    ``2 delta`` times the next derivative, far below 1e-5; a warp continuous
    only to jerk jumps in snap by metres per s^4, tests/test_trajectory.py)."""
    tr = variant
    for b in ramp_ends(tr):
        for name, jump in jumps(tr.sample, b).items():
            assert jump <= 1e-5, f"{name} jumps by {jump:.3g} at t = {b}"
        lo, hi = tr.sample(b - 1e-8), tr.sample(b + 1e-8)
        for name in YAW:
            assert getattr(hi, name) == pytest.approx(getattr(lo, name), abs=1e-6), f"{name} at {b}"


# ------------------------------------------------------- rest, start, end ---

def at_rest(r):
    return np.abs(np.concatenate([r.v_w, r.a_w, r.j_w, r.s_w])).max()


def test_starts_and_ends_at_rest_at_start(variant):
    """Until ``at`` it is the hover at ``start`` (exactly); from ``duration``
    on it is at rest, at start after whole laps of a circle or a lemniscate,
    ``laps * rise_per_lap`` along the axis the plane leaves out for a helix
    (and for a circle's fractional lap, where the phase left it)."""
    tr = variant
    for t in (0.0, 0.5 * tr.at, tr.at):
        r = tr.sample(t)
        np.testing.assert_array_equal(r.p_w, START[:3])
        assert at_rest(r) == 0.0 and (r.psi, r.psi_dot, r.psi_ddot) == (START[3], 0.0, 0.0)
    end = tr.sample(tr.duration)
    assert at_rest(end) == 0.0
    want = np.array(START[:3]) + tr._E @ np.asarray(tr._local(2 * math.pi * tr.laps)[0])
    np.testing.assert_allclose(end.p_w, want, atol=1e-12)
    if isinstance(tr, Helix):
        n = np.zeros(3)
        n[{"xy": 2, "xz": 1, "yz": 0}[tr.plane]] = 1.0
        rise = tr.h * 2 * math.pi
        if float(tr.laps).is_integer():
            np.testing.assert_allclose(end.p_w, np.array(START[:3]) + tr.laps * rise * n, atol=1e-9)
    elif float(tr.laps).is_integer():
        np.testing.assert_allclose(end.p_w, START[:3], atol=1e-12)


def test_the_peak_speed_is_met(variant):
    """The sampled max |v| is within 1 % of ``peak_speed`` and never above it
    (the warp only slows it); the circle and the helix hold it all through
    the laps, at full rate."""
    tr = variant
    ts = np.linspace(0.0, tr.duration, 20001)
    speed = np.array([np.linalg.norm(tr.sample(t).v_w) for t in ts])
    assert speed.max() <= tr.peak_speed * (1 + 1e-12)
    assert speed.max() >= 0.99 * tr.peak_speed
    if isinstance(tr, Circle):
        full = (ts >= tr.at + tr.ramp) & (ts <= tr.stop)
        np.testing.assert_allclose(speed[full], tr.peak_speed, rtol=1e-12)


def test_figure_eight_speed_and_envelope():
    """The shipped figure-eight peaks at 2 m/s within 1 %, as it crosses its
    centre, and passes the envelope check."""
    cfg = with_duration(load_config("figure_eight"))
    tr = make_trajectory(cfg.trajectory)
    assert (tr.a, tr.b, tr.peak_speed, tr.laps) == (1.5, 0.75, 2.0, 2.0)
    ts = np.linspace(0.0, tr.duration, 20001)
    refs = [tr.sample(t) for t in ts]
    speed = np.array([np.linalg.norm(r.v_w) for r in refs])
    assert speed.max() == pytest.approx(2.0, rel=0.01)
    i = int(np.argmax(speed))
    assert np.linalg.norm(refs[i].p_w - cfg.trajectory.start[:3]) < 0.01
    assert check(tr, cfg).ok


# ------------------------------------------------------------- geometry ---

def test_circle_geometry_and_direction():
    """On the circle about the centre the start angle puts it, in the plane,
    turning ccw (from e1 towards e2) or cw; ``laps`` turns in all."""
    for plane, (i, j, k) in (("xy", (0, 1, 2)), ("xz", (0, 2, 1)), ("yz", (1, 2, 0))):
        for direction, sign in (("ccw", 1.0), ("cw", -1.0)):
            tr = shape("circle", plane=plane, direction=direction, radius=0.8, start_angle_deg=30.0, laps=1.5)
            c = tr.centre
            assert c[i] == pytest.approx(START[i] - 0.8 * math.cos(math.radians(30)), abs=1e-12)
            assert c[j] == pytest.approx(START[j] - 0.8 * math.sin(math.radians(30)), abs=1e-12)
            ts = np.linspace(0.0, tr.duration, 3001)
            p = np.array([tr.sample(t).p_w for t in ts])
            assert np.allclose(np.hypot(p[:, i] - c[i], p[:, j] - c[j]), 0.8, atol=1e-12)
            assert np.all(p[:, k] == START[k])
            ang = np.unwrap(np.arctan2(p[:, j] - c[j], p[:, i] - c[i]))
            assert ang[-1] - ang[0] == pytest.approx(sign * 1.5 * 2 * math.pi, abs=1e-9)
    tr = shape("circle")                                 # the defaults: leaves start along +x, centre +y
    np.testing.assert_allclose(tr.centre, np.array(START[:3]) + [0.0, 1.0, 0.0], atol=1e-15)
    v = tr.sample(tr.at + 0.05).v_w
    np.testing.assert_allclose(v / np.linalg.norm(v), [1.0, 0.0, 0.0], atol=1e-6)


def test_helix_rises_per_lap():
    tr = shape("helix", rise_per_lap=0.6, laps=3, radius=0.5, peak_speed=1.2)
    z0 = START[2]
    for k in (1, 2):
        t = tr.at + tr.ramp / 2 + k * tr.lap_s           # k turns of the phase, at full rate
        assert tr.sample(t).p_w[2] == pytest.approx(z0 + 0.6 * k, abs=1e-12)
    assert tr.sample(tr.duration).p_w[2] == pytest.approx(z0 + 1.8, abs=1e-12)
    # the speed along the helix is the peak speed: horizontal and vertical together
    v = tr.sample(tr.at + tr.ramp + 0.3).v_w
    assert np.linalg.norm(v) == pytest.approx(1.2, rel=1e-12)
    assert v[2] == pytest.approx(1.2 * tr.h / math.hypot(0.5, tr.h), rel=1e-12)


def test_lemniscate_is_gerono_about_start():
    """``p = start + a sin(th) e1 + b sin(2 th) e2``: extents a and b, the
    centre crossed twice per lap, symmetric lobes; in plane xz along x and z."""
    tr = shape("lemniscate", a=1.2, b=0.4, plane="xz", laps=2)
    ts = np.linspace(0.0, tr.duration, 40001)
    p = np.array([tr.sample(t).p_w for t in ts]) - START[:3]
    assert np.abs(p[:, 0]).max() == pytest.approx(1.2, abs=1e-6)
    assert np.abs(p[:, 2]).max() == pytest.approx(0.4, abs=1e-6)
    assert np.all(p[:, 1] == 0.0)
    th = np.array([tr.phase(t)[0] for t in ts])
    np.testing.assert_allclose(p[:, 0], 1.2 * np.sin(th), atol=1e-12)
    np.testing.assert_allclose(p[:, 2], 0.4 * np.sin(2 * th), atol=1e-12)


# -------------------------------------------------------------------- yaw ---

def test_tangent_yaw_flies_nose_first_through_the_figure_eight():
    """``yaw_mode: tangent`` keeps start's offset from the path's direction:
    with start's yaw along the first direction (atan2(2b, a)) the heading is
    the velocity's direction all through the laps, unwrapped (it swings
    through more than pi each lobe), and ends where it began."""
    a, b = 1.5, 0.75
    psi0 = math.atan2(2 * b, a)
    cfg = load_config(None, {"trajectory": {"kind": "lemniscate", "start": [0, 0, 1, psi0], "a": a, "b": b,
                                            "yaw_mode": "tangent", "laps": 2}})
    tr = make_trajectory(cfg.trajectory)
    ts = np.linspace(tr.at + 0.2, tr.duration - 0.2, 4001)
    refs = [tr.sample(t) for t in ts]
    psi = np.array([r.psi for r in refs])
    heading = np.array([math.atan2(r.v_w[1], r.v_w[0]) for r in refs])
    assert np.abs(np.angle(np.exp(1j * (psi - heading)))).max() < 1e-9
    assert np.abs(np.diff(psi)).max() < 0.1                 # no wrap: continuous
    assert psi.max() - psi.min() > math.pi
    assert tr.sample(tr.duration).psi == pytest.approx(psi0, abs=1e-9)


def test_tangent_yaw_on_the_circle_turns_once_per_lap():
    tr = shape("circle", yaw_mode="tangent", laps=2)
    assert tr.sample(tr.duration).psi == pytest.approx(START[3] + 4 * math.pi, abs=1e-9)
    t = tr.at + tr.ramp + 0.1
    assert tr.sample(t).psi_dot == pytest.approx(tr.omega, rel=1e-12)   # peak_speed / radius
    assert shape("circle", yaw_mode="hold").sample(t).psi == START[3]


# ----------------------------------------------------------------- errors ---

@pytest.mark.parametrize("keys, words", [
    ({"kind": "circle", "laps": 0.1}, "trajectory.laps: 0.1 laps"),
    ({"kind": "lemniscate", "yaw_mode": "tangent", "plane": "yz"}, "yaw_mode tangent needs plane xy"),
])
def test_a_shape_that_cannot_fly_is_a_line_naming_the_key(keys, words):
    cfg = load_config(None, {"trajectory": keys})
    with pytest.raises(ValueError, match=words):
        make_trajectory(cfg.trajectory)


@pytest.mark.parametrize("keys, words", [
    ({"kind": "lemniscate", "radius": 1.0}, "'trajectory.radius' is not a key of trajectory kind 'lemniscate'"),
    ({"kind": "circle", "plane": "xw"}, "trajectory.plane"),
    ({"kind": "helix", "direction": "left"}, "trajectory.direction"),
    ({"kind": "circle", "peak_speed": 0.0}, "trajectory.peak_speed"),
])
def test_bad_keys_are_refused_on_load(keys, words):
    with pytest.raises(ConfigError, match=words):
        load_config(None, {"trajectory": keys})


# --------------------------------------------------------- duration: auto ---

def test_duration_auto_resolves_to_the_end_plus_settle():
    cfg = load_config("figure_eight")
    assert cfg.duration == "auto" and cfg.settle_s == 3.0
    end = make_trajectory(cfg.trajectory).duration
    assert with_duration(cfg).duration == end + 3.0
    assert with_duration(load_config("figure_eight", {"settle_s": 0.5})).duration == end + 0.5
    assert with_duration(load_config("figure_eight", {"duration": 4.0})).duration == 4.0
    assert resolve_duration(load_config("r1_step"), 99.0) == load_config("r1_step")
    # step kinds end at their (last) step: auto flies settle_s after it
    assert with_duration(load_config("r1_step", {"duration": "auto"})).duration == 1.0 + 3.0
    assert with_duration(load_config("r3_yaw", {"duration": "auto"})).duration == pytest.approx(
        make_trajectory(load_config("r3_yaw").trajectory).duration + 3.0)


@pytest.mark.parametrize("scenario, words", [("r3_weave", "kind 'weave' never does"),
                                             ("hover", "kind 'hover' holds still")])
def test_duration_auto_needs_a_trajectory_that_ends(scenario, words):
    cfg = load_config(scenario, {"duration": "auto"})
    with pytest.raises(ConfigError, match=words) as e:
        with_duration(cfg)
    assert "config key 'duration'" in str(e.value) and "\n" not in str(e.value)


def test_duration_auto_on_load_and_in_config_yaml(tmp_path):
    with pytest.raises(ConfigError, match="'duration' must be a number or 'auto', got 'soon'"):
        load_config("hover", {"duration": "soon"})
    with pytest.raises(ConfigError, match="duration.*out of range"):
        load_config("hover", {"duration": 0.0})
    cfg = load_config("figure_eight")
    assert yaml.safe_load(dump_yaml(cfg))["duration"] == "auto"
    with pytest.raises(ConfigError, match="give --duration"):
        fixed_duration(cfg)
    assert fixed_duration(with_duration(cfg)) == with_duration(cfg).duration


def _run(*args, timeout=120):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout)


def test_the_processes_by_hand_need_duration(tmp_path):
    """``vehicle-sil run`` and ``offboard run`` on a scenario with duration
    auto end at once with one line saying to give --duration (only quadfl
    fly, which builds the trajectory, resolves it)."""
    for args in (["-m", "vehicle_sil.cli", "run", "--config", "figure_eight", "--port", "0",
                  "--out", str(tmp_path / "v.tlog")],
                 ["-m", "offboard.cli", "run", "--config", "figure_eight", "--vehicle", "udpout:127.0.0.1:9",
                  "--out", str(tmp_path / "g.tlog")]):
        p = _run(*args)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "'duration' is 'auto'" in lines[0] and "give --duration" in lines[0], lines
    assert not (tmp_path / "v.tlog").exists() and not (tmp_path / "g.tlog").exists()


def test_quadfl_says_what_auto_resolves_to_or_why_not(tmp_path):
    p = _run("-m", "tools.quadfl", "traj", "check", "figure_eight")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "duration: auto = 16.33 s (the trajectory's end) + 3 s (settle_s) = 19.33 s" in p.stdout
    assert p.stdout.rstrip().endswith("within every limit")
    p = _run("-m", "tools.quadfl", "fly", "r3_weave", "--set", "duration=auto", "--quiet",
             "--out", str(tmp_path / "w"))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "config key 'duration'" in p.stderr and "weave" in p.stderr
    assert not (tmp_path / "w").exists()


# ------------------------------------------------------------- closed loop ---

def test_figure_eight_flies_to_its_end_and_records_the_duration(tmp_path):
    """Closed loop, lockstep, ideal plant, 10 ms links: the run's config.yaml
    holds the resolved duration (the end plus settle_s) and repeats the run;
    every segment is reported, the error stays within a few centimetres (the
    link's delay is most of it) and the vehicle ends at rest at start."""
    s = fly("figure_eight", tmp_path / "run", quiet=True, plot=False)["figures"]
    written = load_config(tmp_path / "run" / "config.yaml")
    tr = make_trajectory(written.trajectory)
    assert written.duration == pytest.approx(tr.duration + 3.0, abs=1e-12)
    assert written == with_duration(load_config("figure_eight"))
    assert s["flown_s"] == pytest.approx(written.duration, abs=0.004)     # to the last law tick
    assert [sg["name"] for sg in s["segments"]] == ["hover", "entry", "lap 1", "lap 2", "exit", "hold"]
    assert s["max_position_error_m"] < 0.05 and s["rms_position_error_m"] < 0.03
    assert s["final_position_error_m"] < 0.002 and s["final_speed_m_s"] < 0.01


# ----------------------------------------------------------------- teeth ---

def test_the_checks_have_teeth(monkeypatch):
    """The continuity check catches a warp continuous only to jerk (the
    quintic smoothstep rate: snap jumps at every ramp end), and the
    derivative check a tangent heading whose psi_ddot drops the
    ``psi' theta''`` term (alive only inside the ramps)."""
    import offboard.shapes as shapes

    tr = shape("lemniscate", yaw_mode="tangent")
    ts = times_away_from(tr.duration, ramp_ends(tr), 3 * H_BOUND)
    ramp_ts = ts[((ts > tr.at) & (ts < tr.at + tr.ramp)) | ((ts > tr.stop) & (ts < tr.duration))]

    def mutated(t):
        th, t1, t2, _, _ = tr.phase(t)
        _, g1, _ = tr._heading(th, tr._local(th))
        return np.array([tr.sample(t).psi_ddot - g1 * t2])

    from test_trajectory import fd_excess, field, quintic
    assert fd_excess(field(tr.sample, "psi_dot"), mutated, ramp_ts) > 100
    assert fd_excess(field(tr.sample, "psi_dot"), field(tr.sample, "psi_ddot"), ramp_ts) <= 1.0

    monkeypatch.setattr(shapes, "_ramp", quintic)
    tr = shape("circle")
    for b in ramp_ends(tr):
        jump = jumps(tr.sample, b)
        assert all(jump[n] <= 1e-5 for n in POS[:4]), jump
        assert jump["s_w"] > 1.0, jump
