"""``python -m tools.bench [--quick] [--json FILE]``: how fast the SIL runs.

Prints figures, never asserts them (timings depend on the machine and on what
else runs on it). Four parts, all measured in one run:

1. lockstep speed (simulated s per wall s) of a hover flown with both processes
   (``tools.flight.fly``), for the ideal and the rotor plant, with each
   process's peak memory and the ground's in-flight time per pose;
2. the onboard law's cost per call (``fl_step``, without and with the thrust
   delay model), the plant step per call for both plants, the whole vehicle
   tick (sensing, law, plant, SIM_TRUTH pack and log), and the wind's
   ``force_w`` per call (the shipped ``wind.fans``, turbulence and plate, as
   R3 flies them; ``vehicle_sil/wind.py``) with the mean wind and force at the
   flight volume's centre;
3. the ground's cost per pose in process (parse ODOMETRY + FL_VEHICLE_STATE,
   ``GroundController.on_pose``, pack FL_DISTURBANCE + FL_SNAP_FF), with
   pymavlink and with the fast path the node runs (Receiver + validate,
   ``fastpath.Packer``);
4. encode (pack) and decode (``parse_buffer``) cost and packed size of each
   hot message, pymavlink's beside the fast path's (``mavlink_dialect/fastpath.py``:
   pack from field values, decode, and the nodes' whole receive path,
   ``Receiver`` + ``validate``, with either decoder; the uplink also signed).
4b. the minimum-snap planner (``offboard/minsnap.py``): planning 5, 20 and 100
   waypoints with allocated, scaled times, and one ``sample(t)``.
5. ISSGPR per sample, and the ground per pose while learning in a weave;
8. issue 15's targets, each figure the median of three flights next to its
   target (``tools/bench_targets.py``; ``--quick``: one short flight each).

Micro-benchmarks use ``timeit.repeat`` and quote the median over the repeats of
the time per call (``number`` is chosen so that one repeat takes about
``TARGET_S``); the timing overhead of calling a Python closure (tens of ns) is
measured and printed, not subtracted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

from tools.provenance import commit, version

REPEAT = 7
TARGET_S = 0.1            # wall time of one repeat
QUICK_REPEAT = 5
QUICK_TARGET_S = 0.05
SPEED_TARGET = 10.0       # lockstep goal: sim s per wall s


# ------------------------------------------------------------- helpers ---

def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_info() -> dict:
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"nproc": os.cpu_count(), "cpus_usable": affinity, "cpu": _cpu_model(),
            "platform": platform.platform(), "python": platform.python_version(),
            "implementation": platform.python_implementation(),
            "numpy": version("numpy"), "pymavlink": version("pymavlink"),
            "quadfl": version("quadfl"), "commit": commit(short=True), "loadavg_1_5_15": load}


class Timer:
    """``timeit.repeat`` with ``number`` calibrated to ``target_s`` per repeat."""

    def __init__(self, repeat: int, target_s: float):
        self.repeat = repeat
        self.target_s = target_s

    def __call__(self, fn, calls_per_fn: int = 1) -> dict:
        """Median (and min, max) seconds per call of ``fn``; ``fn`` may do
        ``calls_per_fn`` operations per call (the figure is per operation)."""
        n = 1
        while True:
            t = timeit.timeit(fn, number=n)
            if t >= 0.2 * self.target_s or n >= 1 << 24:
                break
            n *= 2 if t > 0.02 * self.target_s else 10
        number = max(1, int(round(n * self.target_s / max(t, 1e-9))))
        times = timeit.repeat(fn, number=number, repeat=self.repeat)
        per = sorted(x / (number * calls_per_fn) for x in times)
        return {"median_us": statistics.median(per) * 1e6, "min_us": per[0] * 1e6,
                "max_us": per[-1] * 1e6, "number": number, "repeat": self.repeat}


# ------------------------------------------------------- 1. lockstep run ---

# ``peak_rss_kib`` in the stats files is each process's own VmHWM (see
# ``tools.cli.peak_rss_kib``: ``ru_maxrss`` would start from the
# spawning parent's peak on Linux). Each flight is still launched from a fresh,
# small Python process, whose own peak is recorded for comparison.
_LAUNCHER = r"""
import json, resource, sys
from pathlib import Path
from tools.flight import FlyError, fly
out, over = Path(sys.argv[1]), json.loads(sys.argv[2])
rec = {"launcher_rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}
try:
    rec["summary"] = fly("hover", out / "run", overrides=over, quiet=True, plot=False)
except FlyError as e:
    rec["error"] = str(e)
(out / "launcher.json").write_text(json.dumps(rec))
"""


def _fly_fresh(tmp: Path, over: dict) -> dict:
    root = Path(__file__).resolve().parent.parent
    p = subprocess.run([sys.executable, "-c", _LAUNCHER, str(tmp), json.dumps(over)], cwd=root,
                       capture_output=True, text=True, timeout=600)
    f = tmp / "launcher.json"
    if not f.is_file():
        tail = (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]
        return {"error": f"launcher failed: {tail}"}
    return json.loads(f.read_text())


def bench_lockstep(duration: float) -> dict:
    from configs.schema import load_config

    out = {}
    for plant in ("ideal", "rotors"):
        over = {"duration": duration}
        if plant != "ideal":
            over["plant"] = plant
        cfg = load_config("hover", over)
        rec = {"plant": cfg.plant, "duration_s": duration,
               "uplink_latency_ms": cfg.link.uplink_latency_ms,
               "downlink_latency_ms": cfg.link.downlink_latency_ms,
               "law_rate_hz": cfg.control.law_rate_hz, "pose_rate_hz": cfg.control.pose_rate_hz,
               "tau_u": cfg.control.tau_u, "ideal_tau": cfg.ideal.tau}
        with tempfile.TemporaryDirectory(prefix=f"bench-{plant}-") as tmp:
            t0 = time.perf_counter()
            got = _fly_fresh(Path(tmp), over)
            rec["fly_call_wall_s"] = time.perf_counter() - t0
        if "error" in got:
            rec["error"] = got["error"]
            out[plant] = rec
            continue
        s = got["summary"]
        rec["launcher_rss_kib"] = got["launcher_rss_kib"]
        v = s["run"]["vehicle"]
        g = s["run"]["ground"]
        ticks = v.get("ticks") or 0
        rec.update({
            "speed": v.get("speed"),
            "speed_vs_target": (v["speed"] / SPEED_TARGET) if v.get("speed") else None,
            "sim_s": v.get("sim_s"), "loop_wall_s": v.get("wall_s"),
            "total_wall_s": s["run"]["wall_s_total"],
            "speed_incl_startup": (v["sim_s"] / s["run"]["wall_s_total"]) if s["run"]["wall_s_total"] else None,
            "ticks": ticks,
            "wall_us_per_tick": (v["wall_s"] / ticks * 1e6) if ticks else None,
            "vehicle_peak_rss_kib": v.get("peak_rss_kib"),
            "ground_peak_rss_kib": g.get("peak_rss_kib"),
            "ground_per_pose_us": g.get("per_pose_us"),
            "poses_sent": v["counters"].get("poses_sent"),
            "poses_answered": g["counts"].get("replies"),
            "watchdog_trips": v["counters"].get("watchdog_trips"),
            "mode_changes": v["counters"].get("mode_changes"),
            "hover_max_error_mm": (s["figures"].get("hover", {}).get("max_position_error_m", math.nan) * 1e3),
        })
        rec["rss_at_floor"] = [k for k in ("vehicle_peak_rss_kib", "ground_peak_rss_kib")
                               if (rec[k] or 0) <= rec["launcher_rss_kib"]]
        out[plant] = rec
    return out


# ------------------------------------------------------ 2. vehicle costs ---

def _realistic_attitude():
    from vehicle_sil.dynamics import rotation_from_quat
    q = (1.0, 0.012, -0.009, 0.02)
    n = math.sqrt(sum(c * c for c in q))
    q = tuple(c / n for c in q)
    return q, rotation_from_quat(*q)


def bench_vehicle(timer: Timer) -> dict:
    import numpy as np

    import mavlink_dialect as md
    from mavlink_dialect import frames
    from configs.schema import load_config
    from mavlink_dialect.tlog import TlogWriter
    from vehicle_sil.dynamics import make_plant
    from vehicle_sil.law import ThrustState, fl_step, law_params
    from vehicle_sil.onboard import FailsafeGains, Onboard
    from vehicle_sil.sensors import NoiseBlock, perturb_quaternion, perturb_rotation
    from vehicle_sil.wind import make_disturbance

    cfg = load_config("hover")
    cfg_tau = load_config("hover", {"control": {"tau_u": 10.0}})
    dt = 1.0 / cfg.control.law_rate_hz
    period_us = dt * 1e6
    P = law_params(cfg.control, dt)
    P_tau = law_params(cfg_tau.control, dt)
    g = cfg.control.gravity
    _, R = _realistic_attitude()
    omega = (0.05, -0.03, 0.01)
    s_ff = (0.35, -0.28, 1.1)
    yaw_ref = (0.01, 0.0, 0.0)
    st = ThrustState(g + 0.05, 0.3, g + 0.05)
    st_tau = ThrustState(g + 0.05, 0.3, g + 0.08)
    # both states must take the regular (not the tilt-guard) branch
    assert R[8] >= P.cos_tilt_max

    res: dict = {"period_us": period_us}
    res["law_tau_none"] = timer(lambda: fl_step(st, omega, R, s_ff, yaw_ref, P, None))
    res["law_tau_10"] = timer(lambda: fl_step(st_tau, omega, R, s_ff, yaw_ref, P_tau, None))
    from vehicle_sil import kernels
    k = kernels.load()          # the compiled plant step the vehicle flies with (None: the reference)

    # plant step: alternate the sign of alpha so the state stays near hover
    alpha_p, alpha_n = (0.3, -0.2, 0.1), (-0.3, 0.2, -0.1)
    f_ext = (0.0, 0.0, 0.0)
    res["plant_kernel"] = "numba" if k is not None else "python"
    for name in ("ideal", "rotors"):
        for compiled in (False, True):
            plant = make_plant(load_config("hover", {"plant": name}))
            if compiled and not plant.use_kernels(k):
                continue
            step = plant.step

            def two_steps(step=step):
                step(dt, g, alpha_p, f_ext)
                step(dt, g, alpha_n, f_ext)
            res[f"plant_{name}" + ("_compiled" if compiled else "")] = timer(two_steps, calls_per_fn=2)

    # SIM_TRUTH construct + pack, as the loop does it every tick
    mod = md.dialect()
    mav_truth = md.new_mavlink(md.VEHICLE_SYSID, md.TRUTH_COMPID)
    truth = mod.MAVLink_sim_truth_message
    plant = make_plant(cfg)
    p, v, q, w = plant.p_w, plant.v_w, plant.q_wb, plant.omega_b
    from mavlink_dialect.fastpath import Packer
    fast_truth = Packer(mav_truth).sim_truth        # what the vehicle packs with (mavlink_dialect/fastpath.py)
    res["sim_truth_new_pack"] = timer(lambda: fast_truth(1234, p, v, q, w, g))

    # pose sampling (every pose_div ticks): noise, frames, FL_VEHICLE_STATE + ODOMETRY new + pack
    mav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    pose_noise = NoiseBlock(np.random.default_rng(2), [5e-4] * 3 + [5e-3] * 3 + [5e-4] * 3)
    cov = [0.0] * 21
    packer = Packer(mav)

    def sample_pose():
        n = pose_noise.next()
        qq = perturb_quaternion(q, n[6], n[7], n[8])
        p_ned = frames.enu_to_ned((p[0] + n[0], p[1] + n[1], p[2] + n[2]))
        v_ned = frames.enu_to_ned((v[0] + n[3], v[1] + n[4], v[2] + n[5]))
        q_ned = frames.q_enu_flu_to_ned_frd(qq)
        w_frd = frames.flu_to_frd(w)
        a = packer.fl_vehicle_state(1234, g, 0.0, g, 1)
        b = packer.odometry(
            1234, mod.MAV_FRAME_LOCAL_NED, mod.MAV_FRAME_LOCAL_NED, p_ned[0], p_ned[1], p_ned[2],
            q_ned, v_ned[0], v_ned[1], v_ned[2], w_frd[0], w_frd[1], w_frd[2],
            cov, cov, 0, mod.MAV_ESTIMATOR_TYPE_MOCAP, 100)
        return a, b
    res["pose_sample"] = timer(sample_pose)
    pose_div = int(round(cfg.control.law_rate_hz / cfg.control.pose_rate_hz))
    res["pose_div"] = pose_div

    # the whole tick, closed loop: steps 4 and 5 of VehicleNode._loop (the onboard stack, the plant)
    with tempfile.TemporaryDirectory(prefix="bench-tlog-") as tmp:
        for name in ("ideal", "rotors"):
            c = load_config("hover", {"plant": name})
            for with_log in (False, True):
                pl = make_plant(c)
                pl.use_kernels(k)       # as in flight
                noise = NoiseBlock(np.random.default_rng(1), [3e-3] * 3 + [5e-4] * 3)
                dist = make_disturbance(c)
                tlog = TlogWriter(Path(tmp) / f"{name}{int(with_log)}.tlog")
                log = tlog.write
                box = {"u_sat": None, "t": 0}
                vp = c.vehicle_process
                ob = Onboard(P, int(vp.command_hold_s * 1e6),
                             FailsafeGains(vp.failsafe_speed_gain, vp.failsafe_accel_max, vp.failsafe_descent_rate),
                             yaw_ref[0], (1.0, 0.0, 0.0, 0.0))     # HOLD: s_ff = 0 at the start heading

                def tick(pl=pl, noise=noise, dist=dist, box=box, log=log, with_log=with_log, control=ob.control):
                    nb = noise.next()
                    R_true = pl.R_wb
                    R_est = perturb_rotation(R_true, nb[3], nb[4], nb[5])
                    w_ = pl.omega_b
                    om = (w_[0] + nb[0], w_[1] + nb[1], w_[2] + nb[2])
                    u_cmd, alpha_b = control(box["t"], R_est, om, None, pl, box["u_sat"])
                    t_us = box["t"]
                    pp = pl.p_w
                    vv = pl.v_w
                    buf = fast_truth(t_us, pp, vv, pl.q_wb, w_, pl.u)
                    if with_log:
                        log(t_us, buf)
                    f = dist.force_w(t_us * 1e-6, pp, vv, R_true)
                    pl.step(dt, u_cmd, alpha_b, f)
                    box["u_sat"] = pl.achieved_u if pl.saturated else None
                    box["t"] = t_us + 2000
                res[f"tick_{name}" + ("_log" if with_log else "")] = timer(tick)
                tlog.close()
    return res


def bench_wind(timer: Timer) -> dict:
    """The wind's ``force_w`` per call, the vehicle moving through the shipped
    field (two fans, Dryden turbulence, drag, plate: ``r3_weave``'s wind), and
    the mean wind and force on a level vehicle at rest at the centre."""
    from dataclasses import replace

    import numpy as np

    from configs.schema import load_config
    from vehicle_sil.wind import WindDisturbance, make_disturbance, wind_params_from_config

    cfg = load_config("r3_weave")
    d = make_disturbance(cfg)
    p = (0.3, -0.2, 1.45)
    v = (1.2, 0.5, -0.1)
    c, s = math.cos(0.4), math.sin(0.4)
    R = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    f = d.force_w
    res = {"n_fans": len(d.params.fans), "profiles": [j.profile for j in d.params.fans],
           "turbulence": d.params.turb_form, "force_w": timer(lambda: f(0.0, p, v, R))}
    # at rest at the centre, level, turbulence off: the mean push at two headings
    still = WindDisturbance(replace(wind_params_from_config(cfg), turb_fraction=0.0, turb_floor=0.0),
                            np.random.default_rng(0), d.dt)
    centre = tuple(cfg.wind.centre)
    res["centre"] = list(centre)
    res["mass_kg"] = cfg.vehicle.mass
    res["wind_at_centre"] = list(still.wind_w(0.0, centre))
    for yaw in (0, 90):
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        res[f"force_at_centre_yaw{yaw}"] = list(
            still.force_w(0.0, centre, (0.0, 0.0, 0.0), (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)))
    return res


# ------------------------------------------------------- 3. ground costs ---

def _vehicle_packets():
    """Packed FL_VEHICLE_STATE and ODOMETRY of a hovering vehicle, as sent."""
    import mavlink_dialect as md
    from mavlink_dialect import frames

    mod = md.dialect()
    mav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    q, _ = _realistic_attitude()
    p_ned = frames.enu_to_ned((0.0012, -0.0008, 0.0004))
    v_ned = frames.enu_to_ned((0.004, -0.003, 0.002))
    q_ned = frames.q_enu_flu_to_ned_frd(q)
    w_frd = frames.flu_to_frd((0.05, -0.03, 0.01))
    cov = [0.0] * 21
    for i in (0, 6, 11):
        cov[i] = 2.5e-7
    for i in (15, 18, 20):
        cov[i] = 2.5e-7
    t = 1_230_000
    st = mod.MAVLink_fl_vehicle_state_message(t, 9.83, 0.12, 9.83, mod.FL_MODE_FLY)
    od = mod.MAVLink_odometry_message(
        t, mod.MAV_FRAME_LOCAL_NED, mod.MAV_FRAME_LOCAL_NED, p_ned[0], p_ned[1], p_ned[2],
        list(q_ned), v_ned[0], v_ned[1], v_ned[2], w_frd[0], w_frd[1], w_frd[2],
        cov, list(cov), 0, mod.MAV_ESTIMATOR_TYPE_MOCAP, 100)
    return t, st, od, st.pack(mav), od.pack(mav)


def bench_ground(timer: Timer) -> dict:
    import mavlink_dialect as md
    from configs.schema import load_config
    from offboard.controller import GroundController
    from offboard.pose_source import OdometryPoseSource

    cfg = load_config("hover")
    mod = md.dialect()
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    parser = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    t, st, od, st_buf, od_buf = _vehicle_packets()
    ctl = GroundController(cfg)
    poses = OdometryPoseSource()
    # sanity (not timing): the packets decode to what was sent
    (m1,) = parser.parse_buffer(st_buf)
    (m2,) = parser.parse_buffer(od_buf)
    assert m1.get_type() == "FL_VEHICLE_STATE" and m2.get_type() == "ODOMETRY"
    pose = poses.accept(m2)
    ctl.on_vehicle_state(t, m1.u, m1.u_dot, m1.u_des)
    rep = ctl.on_pose(pose)
    dist = mod.MAVLink_fl_disturbance_message
    snap = mod.MAVLink_fl_snap_ff_message
    parse = parser.parse_buffer

    def do_parse():
        parse(st_buf)
        parse(od_buf)

    def do_pose():
        ctl.on_vehicle_state(t, 9.83, 0.12, 9.83)
        return ctl.on_pose(poses.accept(m2))

    def do_pack():
        a = dist(t, rep.f_e.tolist(), rep.f_e_dot.tolist(), rep.f_e_ddot.tolist()).pack(mav)
        b = snap(t, rep.s_ff_w.tolist(), *rep.yaw_ref).pack(mav)
        return a, b

    def do_all():
        (a,) = parse(st_buf)
        (b,) = parse(od_buf)
        ctl.on_vehicle_state(int(a.time_usec), a.u, a.u_dot, a.u_des)
        r = ctl.on_pose(poses.accept(b))
        tt = r.t_usec
        return (dist(tt, r.f_e.tolist(), r.f_e_dot.tolist(), r.f_e_ddot.tolist()).pack(mav),
                snap(tt, r.s_ff_w.tolist(), *r.yaw_ref).pack(mav))

    # the same with the fast path, as the node runs it (Receiver + validate, fastpath.Packer)
    from mavlink_dialect.fastpath import Packer
    from mavlink_dialect.wire import Receiver, validate

    rx = Receiver(md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID), md.VEHICLE_SYSID)
    fast = Packer(mav)
    receive = rx.decode_datagram

    def do_fast_parse():
        for buf in (st_buf, od_buf):
            for m in receive(buf):
                validate(m)

    def do_fast_pack():
        return (fast.fl_disturbance(t, rep.f_e.tolist(), rep.f_e_dot.tolist(), rep.f_e_ddot.tolist()),
                fast.fl_snap_ff(t, rep.s_ff_w.tolist(), *rep.yaw_ref))

    def do_fast_all():
        (a,) = receive(st_buf)
        (b,) = receive(od_buf)
        validate(a)
        validate(b)
        ctl.on_vehicle_state(int(a.time_usec), a.u, a.u_dot, a.u_des)
        r = ctl.on_pose(poses.accept(b))
        tt = r.t_usec
        return (fast.fl_disturbance(tt, r.f_e.tolist(), r.f_e_dot.tolist(), r.f_e_ddot.tolist()),
                fast.fl_snap_ff(tt, r.s_ff_w.tolist(), *r.yaw_ref))

    res = {
        "parse_state_and_odometry": timer(do_parse),
        "accept_and_on_pose": timer(do_pose),
        "on_pose_only": timer(lambda: ctl.on_pose(pose)),
        "pack_two_replies": timer(do_pack),
        "total": timer(do_all),
        "fast_receive_state_and_odometry": timer(do_fast_parse),
        "fast_pack_two_replies": timer(do_fast_pack),
        "fast_total": timer(do_fast_all),
    }
    return res


# ------------------------------------------------------ 4. message codec ---

def bench_messages(timer: Timer) -> dict:
    """Per message: pymavlink's pack and parse, and the fast path's
    (``mavlink_dialect.fastpath``) beside them, on the same values; and the
    receive path the nodes run (``Receiver.decode_datagram`` + ``validate``)
    with either decoder. ``signed``: the uplink's two messages signed (the
    ground signs with a key; the Receiver verifies and checks freshness)."""
    import mavlink_dialect as md
    from mavlink_dialect.fastpath import Packer, decoders
    from mavlink_dialect.wire import Receiver, enable_signing, validate

    mod = md.dialect()
    gmav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    vmav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    tmav = md.new_mavlink(md.VEHICLE_SYSID, md.TRUTH_COMPID)
    smav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    key = bytes(range(32))
    enable_signing(smav, key, 10**12)
    q, _ = _realistic_attitude()
    t = 1_230_000
    _, _, od, _, _ = _vehicle_packets()
    f3 = [0.012, -0.034, 0.0051]
    od_args = (t, od.frame_id, od.child_frame_id, od.x, od.y, od.z, od.q, od.vx, od.vy, od.vz, od.rollspeed,
               od.pitchspeed, od.yawspeed, od.pose_covariance, od.velocity_covariance, od.reset_counter,
               od.estimator_type, od.quality)
    # name: (codec, the sender's system id, constructor arguments)
    msgs = {
        "FL_SNAP_FF": (gmav, (t, [0.35, -0.28, 1.1], 0.01, 0.0, 0.0)),
        "FL_DISTURBANCE": (gmav, (t, f3, f3, f3)),
        "FL_SNAP_FF signed": (smav, (t, [0.35, -0.28, 1.1], 0.01, 0.0, 0.0)),
        "FL_DISTURBANCE signed": (smav, (t, f3, f3, f3)),
        "FL_ATTITUDE_TARGET": (gmav, (t, list(q), [0.05, -0.03, 0.01], 9.83)),
        "FL_VEHICLE_STATE": (vmav, (t, 9.83, 0.12, 9.83, mod.FL_MODE_FLY)),
        "ODOMETRY": (vmav, od_args),
        "SIM_TRUTH": (tmav, (t, [0.0012, -0.0008, 0.0004], [0.004, -0.003, 0.002], list(q), [0.05, -0.03, 0.01],
                             9.83)),
        "POSITION_TARGET_LOCAL_NED": (md.new_mavlink(md.GROUND_SYSID, md.TRUTH_COMPID),
                                      (t // 1000, mod.MAV_FRAME_LOCAL_NED, 0, 0.1, -0.2, -1.5, 0.01, 0.02, 0.0,
                                       0.0, 0.0, 0.0, 0.3, 0.0)),
    }
    fast_decode = decoders()
    out = {}
    for label, (mav, args) in msgs.items():
        name = label.split()[0]
        signed = label.endswith("signed")
        cls = getattr(mod, f"MAVLink_{name.lower()}_message")
        msg = cls(*args)
        buf = md.pack(msg, mav)
        fast_pack = getattr(Packer(mav), name.lower())
        twins = [md.new_mavlink(mav.srcSystem, mav.srcComponent) for _ in range(2)]
        if signed:
            for tw in twins:
                enable_signing(tw, key, 10**12)
        # sanity, not timing: the same bytes
        assert getattr(Packer(twins[0]), name.lower())(*args) == md.pack(cls(*args), twins[1]), name
        parser = md.new_mavlink(255 if mav.srcSystem == md.VEHICLE_SYSID else 1, 1)
        got = parser.parse_buffer(buf)
        assert got and got[0].get_type() == name, (name, got)   # sanity, not timing
        pack = msg.pack
        parse = parser.parse_buffer
        rec = {"bytes": len(buf), "payload_bytes": buf[1], "signed": signed,
               "pack": timer(lambda: pack(mav)),
               "new_pack": timer(lambda: cls(*args).pack(mav)),
               "fast_pack": timer(lambda: fast_pack(*args)),
               "parse": timer(lambda: parse(buf))}
        if cls.id in fast_decode:
            dec = fast_decode[cls.id]
            rec["fast_decode"] = timer(lambda: dec(buf))
            for kind, fast in (("receive", False), ("fast_receive", True)):
                rx = Receiver(md.new_mavlink(1, 1), mav.srcSystem, key=key if signed else None,
                              require_signed=signed, fast=fast)
                streams = rx._streams
                decode = rx.decode_datagram

                def receive(decode=decode, streams=streams):
                    streams.clear()                 # the same signed packet, fresh each time
                    for m in decode(buf):
                        validate(m)
                rec[kind] = timer(receive)
                assert rx.rejects.total() == 0 and rx.accepted > 0
        out[label] = rec
    return out


# ------------------------------------------- 4b. minimum-snap planner ---

def bench_minsnap(timer: Timer) -> dict:
    """Planning 5, 20 and 100 waypoints (a seeded random walk, 1.5 m steps; times
    allocated from 2 m/s and 3 m/s^2 and scaled to meet them), and one
    ``sample(t)`` of the 100-waypoint plan (100 times spread over it)."""
    import numpy as np

    from offboard.minsnap import MinSnap

    rng = np.random.default_rng(0)
    out = {"max_speed": 2.0, "max_accel": 3.0, "plan": {}}
    for n in (5, 20, 100):
        W = np.cumsum(rng.uniform(-1.5, 1.5, size=(n, 4)), axis=0)
        make = lambda W=W: MinSnap((0.0, 0.0, 1.0, 0.0), W, max_speed=2.0, max_accel=3.0)  # noqa: E731
        plan = make()
        out["plan"][n] = {**timer(make), "duration_s": plan.duration, "peak_speed": plan.peak(1),
                          "peak_accel": plan.peak(2)}
    ts = np.linspace(plan.t0, plan.t_end, 100).tolist()
    sample = plan.sample

    def sample_100():
        for t in ts:
            sample(t)

    out["sample"] = timer(sample_100, calls_per_fn=100)
    return out


# ------------------------------------------------------------- printing ---

def _us(r) -> str:
    return f"{r['median_us']:8.2f} us" if r else "       -   "


def _fmt_spread(r) -> str:
    return f"(min {r['min_us']:.2f}, max {r['max_us']:.2f}, n={r['number']}x{r['repeat']})"


def print_wind(w: dict, period_us: float) -> None:
    r = w["force_w"]
    kinds = "/".join(sorted(set(w["profiles"])))
    label = f"wind force_w ({w['n_fans']} {kinds} fans, {w['turbulence']}, plate)"
    print(f"   {label:40s} {_us(r)}  {100 * r['median_us'] / period_us:5.2f} % of period  {_fmt_spread(r)}")
    print("   (a wind flight adds it to every tick; the hover ticks above fly without wind)")
    U = w["wind_at_centre"]
    for yaw in (0, 90):
        F = w[f"force_at_centre_yaw{yaw}"]
        Fn = math.sqrt(sum(x * x for x in F))
        print(f"   at rest at the centre {tuple(w['centre'])}, level, yaw {yaw:2d} deg, no turbulence: "
              f"mean wind {tuple(round(x, 3) for x in U)} m/s, force {tuple(round(x, 3) for x in F)} N, "
              f"|F| {Fn:.3f} N = {Fn / w['mass_kg']:.2f} m/s^2 at {w['mass_kg']:g} kg")


def print_minsnap(ms: dict) -> None:
    print(f"\n4b. minimum-snap planner (offboard/minsnap.py): random walk, times allocated from "
          f"{ms['max_speed']:g} m/s and {ms['max_accel']:g} m/s^2 and scaled to meet them")
    for n, r in ms["plan"].items():
        print(f"   plan {n:3d} waypoints {r['median_us'] / 1e3:8.2f} ms  (min {r['min_us'] / 1e3:.2f}, "
              f"max {r['max_us'] / 1e3:.2f}, n={r['number']}x{r['repeat']}); flight {r['duration_s']:.1f} s, "
              f"peak |v| {r['peak_speed']:.3f} m/s, |a| {r['peak_accel']:.3f} m/s^2")
    print(f"   sample(t), 100-waypoint plan {_us(ms['sample'])}  {_fmt_spread(ms['sample'])}")


def print_report(fig: dict) -> None:
    m = fig["machine"]
    s = fig["settings"]
    print("quadfl benchmark" + (" (--quick)" if s["quick"] else ""))
    print(f"machine: nproc {m['nproc']} (usable {m['cpus_usable']}), {m['cpu']}, {m['platform']}")
    print(f"         python {m['python']} ({m['implementation']}), numpy {m['numpy']}, "
          f"pymavlink {m['pymavlink']}, quadfl {m['quadfl']}, commit {m['commit']}")
    print(f"         load average at start {m['loadavg_1_5_15']}")
    print(f"timing:  timeit.repeat, median of {s['repeat']} repeats of ~{s['target_s']:g} s each; "
          f"closure-call overhead {fig['overhead_ns']:.0f} ns per call (not subtracted)")

    print(f"\n1. lockstep flight, both processes (fly('hover', duration {s['duration_s']:g} s))")
    hdr = (f"   {'plant':7s} {'speed':>8s} {'vs 10x':>7s} {'loop wall':>10s} {'total wall':>10s} "
           f"{'us/tick':>8s} {'veh RSS':>9s} {'gnd RSS':>9s} {'gnd us/pose med/p99':>20s} {'hover err':>9s}")
    print(hdr)
    for name, r in fig["lockstep"].items():
        if "error" in r:
            print(f"   {name:7s} FAILED: {r['error']}")
            continue
        pp = r["ground_per_pose_us"] or {}
        print(f"   {r['plant']:7s} {r['speed']:7.1f}x {r['speed_vs_target']:6.2f}x {r['loop_wall_s']:9.2f}s "
              f"{r['total_wall_s']:9.2f}s {r['wall_us_per_tick']:8.1f} "
              f"{r['vehicle_peak_rss_kib'] / 1024:7.1f}MiB {r['ground_peak_rss_kib'] / 1024:7.1f}MiB "
              f"{pp.get('median', math.nan):9.1f} /{pp.get('p99', math.nan):7.1f} "
              f"{r['hover_max_error_mm']:7.2f}mm")
    r0 = next(iter(fig["lockstep"].values()))
    print(f"   link latency: uplink {r0['uplink_latency_ms']:g} ms, downlink {r0['downlink_latency_ms']:g} ms; "
          f"law {r0['law_rate_hz']:g} Hz, pose {r0['pose_rate_hz']:g} Hz; control.tau_u {r0['tau_u']}, "
          f"ideal.tau {r0['ideal_tau']}")
    print("   speed = simulated s / wall s of the vehicle loop (vehicle_stats.json); total wall includes "
          "process start-up and handshake")
    print("   RSS = peak_rss_kib (VmHWM) of each process; each flight is launched from a fresh small process")
    for name, r in fig["lockstep"].items():
        if "error" not in r:
            print(f"   {name}: {r['poses_sent']} poses sent, {r['poses_answered']} answered, "
                  f"{r['watchdog_trips']} watchdog trips; speed incl. start-up {r['speed_incl_startup']:.1f}x; "
                  f"launcher peak RSS {r['launcher_rss_kib'] / 1024:.1f} MiB"
                  + (f" (!! {', '.join(r['rss_at_floor'])} at this floor: not the process's own)"
                     if r["rss_at_floor"] else ""))

    v = fig["vehicle"]
    per = v["period_us"]
    print(f"\n2. onboard, per call (law period {per:.0f} us)")
    rows = [("fl_step, tau_u None", v["law_tau_none"]),
            ("fl_step, tau_u 10 (delay model)", v["law_tau_10"]),
            ("plant step, ideal (pure Python)", v["plant_ideal"]),
            ("plant step, rotors (pure Python)", v["plant_rotors"]),
            *((("plant step, ideal (numba)", v["plant_ideal_compiled"]),
               ("plant step, rotors (numba)", v["plant_rotors_compiled"])) if "plant_ideal_compiled" in v else ()),
            ("SIM_TRUTH pack (fast path)", v["sim_truth_new_pack"]),
            (f"pose sample + 2 packs (every {v['pose_div']} ticks)", v["pose_sample"])]
    for label, r in rows:
        print(f"   {label:40s} {_us(r)}  {100 * r['median_us'] / per:5.2f} % of period  {_fmt_spread(r)}")
    print(f"   vehicle tick (law + plant + SIM_TRUTH pack), plant step: {v.get('plant_kernel', 'python')}:")
    for name in ("ideal", "rotors"):
        plant_key = f"plant_{name}_compiled" if f"plant_{name}_compiled" in v else f"plant_{name}"
        parts = v["law_tau_none"]["median_us"] + v[plant_key]["median_us"] + v["sim_truth_new_pack"]["median_us"]
        amort = v["pose_sample"]["median_us"] / v["pose_div"]
        cl = v[f"tick_{name}"]["median_us"]
        cll = v[f"tick_{name}_log"]["median_us"]
        print(f"   {name:7s} sum of parts {parts:7.1f} us; closed loop incl. sensing {cl:7.1f} us, "
              f"+ tlog write {cll:7.1f} us; + pose amortised {amort:5.1f} us -> {cll + amort:6.1f} us "
              f"= {100 * (cll + amort) / per:4.1f} % of period, compute-bound ceiling "
              f"{per / (cll + amort):5.0f}x real time")
        lk = fig["lockstep"].get(name, {})
        if lk.get("wall_us_per_tick"):
            print(f"   {'':7s} measured in flight: {lk['wall_us_per_tick']:.1f} us per tick, i.e. "
                  f"{lk['wall_us_per_tick'] - cll - amort:.1f} us per tick beyond this estimate "
                  f"(socket I/O, link bookkeeping, waiting for the ground)")
    print_wind(fig["wind"], per)

    gd = fig["ground"]
    print("\n3. ground, per pose, in process")
    rows = [("parse FL_VEHICLE_STATE + ODOMETRY", gd["parse_state_and_odometry"]),
            ("pose accept + on_pose", gd["accept_and_on_pose"]),
            ("  of which on_pose", gd["on_pose_only"]),
            ("pack FL_DISTURBANCE + FL_SNAP_FF", gd["pack_two_replies"]),
            ("total (all of the above, one call)", gd["total"]),
            ("fast path: receive + validate the two", gd.get("fast_receive_state_and_odometry")),
            ("fast path: pack the two replies", gd.get("fast_pack_two_replies")),
            ("fast path: total, as the node runs it", gd.get("fast_total"))]
    for label, r in rows:
        if r:
            print(f"   {label:40s} {_us(r)}  {_fmt_spread(r)}")
    pose_period = 1e6 / r0["pose_rate_hz"]
    print(f"   total = {100 * gd['total']['median_us'] / pose_period:.2f} % of the {pose_period:.0f} us pose period"
          + (f"; with the fast path {100 * gd['fast_total']['median_us'] / pose_period:.2f} %"
             if gd.get("fast_total") else ""))
    for name, r in fig["lockstep"].items():
        pp = r.get("ground_per_pose_us")
        if pp:
            print(f"   in flight ({name}): per_pose_us median {pp['median']:.1f} us (on_pose, packs, "
                  f"tlog writes, reference log; no parse)")

    print("\n4. messages, per message: pymavlink's pack and parse, and the fast path's "
          "(mavlink_dialect/fastpath.py), the same bytes")
    print(f"   {'':25s} {'':9s}   {'-------------- pack --------------':34s}   "
          f"{'------------------------ parse ------------------------':55s}")
    print(f"   {'message':25s} {'bytes':>5s}   {'pymavlink':>11s} {'new + pack':>11s} {'fast':>11s}   "
          f"{'parse_buf':>11s} {'fast decode':>11s} {'rx+validate':>11s} {'fast rx+val':>11s}")
    for name, r in fig["messages"].items():
        print(f"   {name:25s} {r['bytes']:5d}   {_us(r['pack'])} {_us(r.get('new_pack'))} {_us(r.get('fast_pack'))}   "
              f"{_us(r['parse'])} {_us(r.get('fast_decode'))} {_us(r.get('receive'))} {_us(r.get('fast_receive'))}")
    print("   bytes: whole MAVLink 2 packet (10 header + payload with trailing zeros cut + 2 CRC, + 13 signed); "
          "fast pack: from the field values (no message object), vs 'new + pack'")
    print("   rx+validate: what a node runs per datagram of one message (wire.Receiver.decode_datagram, "
          "then wire.validate), with pymavlink's decode or the fast one; signed: signature and freshness "
          "checked; SIM_TRUTH and POSITION_TARGET_LOCAL_NED are log-only (no decoder)")
    if "minsnap" in fig:
        print_minsnap(fig["minsnap"])
    print(f"\nbenchmark wall time {fig['bench_wall_s']:.1f} s; load average at end {fig['loadavg_end_1_5_15']}")


# ---------------------------------------------------------------- main ---

def run(quick: bool) -> dict:
    t0 = time.perf_counter()
    repeat, target = (QUICK_REPEAT, QUICK_TARGET_S) if quick else (REPEAT, TARGET_S)
    duration = 10.0 if quick else 60.0
    timer = Timer(repeat, target)
    fig = {"machine": machine_info(),
           "settings": {"quick": quick, "repeat": repeat, "target_s": target, "duration_s": duration,
                        "speed_target": SPEED_TARGET}}
    fig["overhead_ns"] = timer(lambda: None)["median_us"] * 1e3
    fig["lockstep"] = bench_lockstep(duration)
    fig["vehicle"] = bench_vehicle(timer)
    fig["wind"] = bench_wind(timer)
    fig["ground"] = bench_ground(timer)
    fig["messages"] = bench_messages(timer)
    fig["minsnap"] = bench_minsnap(timer)
    fig["bench_wall_s"] = time.perf_counter() - t0
    try:
        fig["loadavg_end_1_5_15"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        fig["loadavg_end_1_5_15"] = None
    return fig


def bench_learner(quick: bool) -> dict:
    """5. ISSGPR per sample for N = 50..500 (tools/bench_issgpr.py), and the
    ground's total time per pose while learning in a lockstep weave."""
    from tools import bench_issgpr
    print("\n5. ISSGPR (offboard/issgpr.py), per sample")
    bench_issgpr.main(["--quick"] if quick else [])
    with tempfile.TemporaryDirectory() as d:
        from tools.flight import fly
        s = fly("r3_weave", Path(d) / "run", overrides={"duration": 8.0 if quick else 19.0,
                                                        "strategy": "fl+issgpr"}, quiet=True, plot=False)
    g = s["run"]["ground"]["per_pose_us"]
    v = s["run"]["speed_sim_per_wall"]
    print(f"   ground per pose while learning (r3_weave, fl+issgpr, N = 50, rotor plant, wind): "
          f"median {g['median']:.0f} us, p99 {g['p99']:.0f} us; lockstep speed {v:.1f}x real time")
    return {"ground_per_pose_us": g, "speed": v}


def bench_sweep(flights: int = 24, workers=(1, 2, 4), ray: bool = True) -> dict:
    """7. Sweep throughput: flights per minute of a ``flights``-flight sweep of
    the R1 step (lockstep, its full 7 s; the seeds make the points) with the
    local pool at each of ``workers`` and with a local Ray of ``os.cpu_count()``
    CPUs (two per flight), each into a fresh folder, from the first flight
    submitted to the table written (a local Ray's start is timed apart)."""
    from tools.backends import LocalPool, RayBackend
    from tools.sweep import definition, expand, run as run_sweep

    defn = definition("r1_step", {"link.uplink_latency_ms": [10]}, list(range(1, flights + 1)), {})
    res = {"cores": os.cpu_count(), "flights": flights, "per_minute": {}}
    print(f"\n7. sweep throughput: {flights} flights of the R1 step (7 s each, lockstep), {os.cpu_count()} cores")
    backends = [(f"local, {w} worker(s)", lambda w=w: LocalPool(w)) for w in workers]
    if ray:
        backends.append(("ray (local)", lambda: RayBackend(None)))
    for name, make in backends:
        t0 = time.perf_counter()
        be = make()
        start_s = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            rows = run_sweep(Path(d) / "s", defn, expand(defn), be, progress=False)
            wall = time.perf_counter() - t0
        getattr(be, "close", lambda: None)()
        ok = sum(r["status"] == "ok" for r in rows)
        fpm = ok / wall * 60
        res["per_minute"][name] = {"flights_per_min": fpm, "wall_s": wall, "ok": ok, "start_s": start_s}
        print(f"   {name:<22} {fpm:6.1f} flights/min ({ok} of {flights} in {wall:.0f} s"
              + (f"; Ray's start {start_s:.0f} s not counted" if name.startswith("ray") else "") + ")", flush=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sweep", action="store_true",
                    help="7. only the sweep throughput: flights per minute of a 24-flight R1 sweep with 1, 2 and 4 "
                         "local workers and a local Ray (minutes)")
    ap.add_argument("--quick", action="store_true", help="10 s flights, fewer and shorter repeats")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON here")
    ap.add_argument("--reject", action="store_true",
                    help="6. also measure how many hostile packets per second each process rejects while "
                         "holding its loop rate (tools/bench_reject.py, about 90 s)")
    args = ap.parse_args(argv)
    if args.sweep:
        fig = {"machine": machine_info(), "sweep": bench_sweep()}
        if args.json:
            args.json.write_text(json.dumps(fig, indent=2))
        return 0
    fig = run(args.quick)
    print_report(fig)
    fig["learner"] = bench_learner(args.quick)
    from tools import bench_targets
    fig["targets"] = bench_targets.measure(1 if args.quick else 3, args.quick)
    bench_targets.report(fig["targets"])
    if args.reject:
        from tools import bench_reject
        print("\n6. hostile packets rejected while holding the loop (tools/bench_reject.py)")
        bench_reject.main([])
    if args.json:
        args.json.write_text(json.dumps(fig, indent=2))
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
