"""A flight's figures, from its two telemetry logs: what was flown is read
from ``SIM_TRUTH`` in ``vehicle.tlog``, what was asked for from
``POSITION_TARGET_LOCAL_NED`` in ``offboard.tlog`` (on the vehicle's clock),
what the vehicle did about it (its thrust state and mode) from the
``FL_VEHICLE_STATE`` and ``STATUSTEXT`` it sent (``vehicle.tlog``), how often
its guards acted from its counters (``vehicle_stats.json``).

:func:`summarize` gives ``summary.json``'s ``figures``, :func:`warning_line`
the one line that says a flight hit a guard, saturated or went to failsafe,
:func:`plot_flight` the run's ``flight.png``, its panels chosen by the
trajectory's kind."""
from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavlink_dialect import frames
from mavlink_dialect.tlog import read_tlog


@dataclass(frozen=True)
class Truth:
    t: np.ndarray       # s
    p_w: np.ndarray     # (n, 3) m
    v_w: np.ndarray     # (n, 3) m/s
    q_wb: np.ndarray    # (n, 4)
    omega_b: np.ndarray
    u: np.ndarray
    yaw: np.ndarray     # rad, ENU heading of body x


@dataclass(frozen=True)
class Target:
    t: np.ndarray
    p_w: np.ndarray
    yaw: np.ndarray


def yaw_of(q: np.ndarray) -> np.ndarray:
    """ENU heading of the body x axis for quaternions (n, 4) w, x, y, z."""
    w, x, y, z = q.T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def load_truth(path: Path) -> Truth:
    rows = [(m.time_usec, *m.p, *m.v, *m.q, *m.omega, m.u)
            for _, m in read_tlog(path, light=True) if m.get_type() == "SIM_TRUTH"]
    if not rows:
        raise ValueError(f"{path}: no SIM_TRUTH records")
    a = np.array(rows, dtype=float)
    q = a[:, 7:11]
    return Truth(a[:, 0] * 1e-6, a[:, 1:4], a[:, 4:7], q, a[:, 11:14], a[:, 14], yaw_of(q))


GROUND_TYPES = ("ODOMETRY", "FL_VEHICLE_STATE", "POSITION_TARGET_LOCAL_NED", "FL_DISTURBANCE")


def ground_records(path: Path) -> dict:
    """One pass over the ground's log (``offboard.tlog``): its messages of
    :data:`GROUND_TYPES`, by type, in the log's order; what
    :func:`load_ground_series`, :func:`load_target` and
    :func:`disturbance_series` read (give it to them to read the log once)."""
    out: dict = {typ: [] for typ in GROUND_TYPES}
    for _, m in read_tlog(path, light=True):
        got = out.get(m.get_type())
        if got is not None:
            got.append(m)
    return out


def load_ground_series(run: Path, recs: dict | None = None) -> dict:
    """The poses the ground received in ``run/offboard.tlog``, ENU, with the
    thrust state of the same pose: arrays ``t`` (s), ``p``, ``v``, ``z`` (body z
    axis), ``psi`` (yaw, rad) and ``u`` (m/s^2), poses that have both only.
    ``recs``: the log's :func:`ground_records`, if already read."""
    recs = recs or ground_records(run / "offboard.tlog")
    odo, vs = {}, {}
    for m in recs["ODOMETRY"]:
        q = frames.q_ned_frd_to_enu_flu(tuple(m.q))
        R = np.array(frames.quat_to_rotmat(q))
        odo[m.time_usec] = (frames.ned_to_enu((m.x, m.y, m.z)), frames.ned_to_enu((m.vx, m.vy, m.vz)),
                            R[:, 2], float(np.arctan2(R[1, 0], R[0, 0])))
    for m in recs["FL_VEHICLE_STATE"]:
        vs[m.time_usec] = m.u
    ts = sorted(t for t in odo if t in vs)
    return {"t": np.array(ts, float) * 1e-6,
            "p": np.array([odo[t][0] for t in ts]), "v": np.array([odo[t][1] for t in ts]),
            "z": np.array([odo[t][2] for t in ts]), "psi": np.array([odo[t][3] for t in ts]),
            "u": np.array([vs[t] for t in ts])}


def load_target(path: Path, recs: dict | None = None) -> Target:
    """The reference the ground tracked (``POSITION_TARGET_LOCAL_NED`` in its
    log ``path``), ENU; ``recs``: the log's :func:`ground_records`, if read."""
    rows = []
    for m in (recs or ground_records(path))["POSITION_TARGET_LOCAL_NED"]:
        p = frames.ned_to_enu((m.x, m.y, m.z))
        rows.append((m.time_boot_ms * 1e-3, *p, frames.yaw_ned_to_enu(m.yaw)))
    if not rows:
        raise ValueError(f"{path}: no POSITION_TARGET_LOCAL_NED records")
    a = np.array(rows, dtype=float)
    return Target(a[:, 0], a[:, 1:4], a[:, 4])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def line_frame(p0, p1) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The straight line from ``p0`` to ``p1``: its length, its direction, and the
    horizontal and vertical directions across it (a vertical line: world x across)."""
    d = np.asarray(p1, float) - np.asarray(p0, float)
    L = float(np.linalg.norm(d))
    if L == 0:
        return 0.0, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    e = d / L
    h_dir = np.cross(np.array([0.0, 0.0, 1.0]), e)
    if np.linalg.norm(h_dir) < 1e-9:          # a purely vertical step
        h_dir = np.array([1.0, 0.0, 0.0])
    h_dir /= np.linalg.norm(h_dir)
    return L, e, h_dir, np.cross(e, h_dir)


def line_coordinates(p_w: np.ndarray, p0, p1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (n, 3) as ``(along, cross, vertical)`` about the line from ``p0``
    to ``p1`` (m): progress along it, horizontal and vertical deviation across it."""
    L, e, h_dir, v_dir = line_frame(p0, p1)
    rel = p_w - np.asarray(p0, float)
    along = rel @ e
    perp = rel - np.outer(along, e)
    return along, perp @ h_dir, perp @ v_dir


def step_response(t: np.ndarray, p_w: np.ndarray, p0, p1, t0: float, settle_frac: float = 0.02) -> dict:
    """Step-response figures of positions ``p_w`` (n, 3) at times ``t`` (s, all
    from the step at ``t0`` on) for a step from ``p0`` to ``p1``: the overshoot
    past the target along the line, the rise time (10 % to 90 % of the way), the
    time to 95 %, the settling time (from the step until the vehicle stays within
    ``settle_frac`` of the step length of the target; None if it never does) and
    the largest horizontal and vertical deviation from the line."""
    L = float(np.linalg.norm(np.asarray(p1, float) - np.asarray(p0, float)))
    along, cross, vert = line_coordinates(p_w, p0, p1)
    out = {"max_cross_track_m": float(np.max(np.abs(cross))),
           "max_vertical_dev_m": float(np.max(np.abs(vert))),
           "overshoot_m": float(max(0.0, np.max(along) - L)),
           "overshoot_pct": float(max(0.0, np.max(along) - L) / L * 100) if L > 0 else 0.0}

    def first(frac):
        i = np.nonzero(along >= frac * L)[0]
        return float(t[i[0]] - t0) if i.size else None
    t10, t90 = first(0.1), first(0.9)
    out["rise_s"] = t90 - t10 if t10 is not None and t90 is not None else None
    out["t95_s"] = first(0.95)
    outside = np.nonzero(np.linalg.norm(p_w - np.asarray(p1, float), axis=1) > settle_frac * L)[0]
    if not outside.size:
        out["settling_s"] = 0.0
    elif outside[-1] == len(t) - 1:
        out["settling_s"] = None                 # still outside the band at the end
    else:
        out["settling_s"] = float(t[outside[-1] + 1] - t0)
    return out


def step_metrics(tr: Truth, start, target, at: float) -> dict:
    """Straight-line and step-response figures of a step from ``start`` to
    ``target`` (x, y, z, yaw) at ``at``: the deviation from the line over the
    whole flight, overshoot, rise, 95 % and settling times (:func:`step_response`,
    settling within 2 % of the step length), the final errors."""
    p0 = np.asarray(start[:3], float)
    p1 = np.asarray(target[:3], float)
    d = p1 - p0
    L = float(np.linalg.norm(d))
    rel = tr.p_w - p0
    out: dict = {"step_length_m": L}
    if L > 0:
        _, cross, vert = line_coordinates(tr.p_w, p0, p1)
        after = tr.t >= at
        # a flight that ended before its step (quadfl fly r1_step --duration 1) has no response
        resp = (step_response(tr.t[after], tr.p_w[after], p0, p1, at) if after.any() else
                dict.fromkeys(("overshoot_m", "overshoot_pct", "rise_s", "t95_s", "settling_s")))
        out.update({
            "max_cross_track_m": float(np.max(np.abs(cross))),
            "max_vertical_dev_m": float(np.max(np.abs(vert))),
            "overshoot_m": resp["overshoot_m"], "overshoot_pct": resp["overshoot_pct"],
            "rise_s": resp["rise_s"], "t95_s": resp["t95_s"], "settling_s": resp["settling_s"],
        })
    psi0 = float(start[3])
    psi1 = psi0 + float(wrap(target[3] - psi0))
    out["final_position_error_m"] = float(np.linalg.norm(tr.p_w[-1] - p1))
    out["final_along_track_error_m"] = float((tr.p_w[-1] - p1) @ (d / L)) if L > 0 else 0.0
    out["final_yaw_error_rad"] = abs(float(wrap(tr.yaw[-1] - psi1)))
    # deviations along the world axes, as the paper's Fig. 2 shows them
    line = p0 + np.outer(np.clip((rel @ d) / (L * L) if L > 0 else 0 * tr.t, 0, None), d)
    dev = tr.p_w - line
    out["max_dev_x_m"] = float(np.max(np.abs(dev[:, 0])))
    out["max_dev_y_m"] = float(np.max(np.abs(dev[:, 1])))
    out["max_dev_z_m"] = float(np.max(np.abs(dev[:, 2])))
    return out


def side_step_metrics(tr: Truth, traj, settle_frac: float = 0.02) -> dict:
    """Per step of a side_steps flight: altitude error (max and RMS over the
    step's window), overshoot along the step, deviation across it, and settling
    time (within ``settle_frac`` of the step length of the new target, for good,
    inside the step's window; None if it never settled there)."""
    p0 = np.asarray(traj.start[:3])
    p1 = np.asarray(traj.target[:3])
    steps = []
    for k in range(traj.count):
        t0 = traj.at + k * traj.period
        t1 = t0 + traj.period
        win = (tr.t >= t0) & (tr.t < t1)
        if not win.any():
            break
        goal, frm = (p1, p0) if k % 2 == 0 else (p0, p1)
        z_err = tr.p_w[win, 2] - goal[2]
        r = step_response(tr.t[win], tr.p_w[win], frm, goal, t0, settle_frac)
        steps.append({"max_alt_err_m": float(np.abs(z_err).max()),
                      "rms_alt_err_m": float(np.sqrt(np.mean(z_err ** 2))), "settling_s": r["settling_s"],
                      "overshoot_m": r["overshoot_m"], "rise_s": r["rise_s"],
                      "max_cross_track_m": r["max_cross_track_m"]})
    st = [s["settling_s"] for s in steps if s["settling_s"] is not None]
    return {"steps": steps,
            "max_alt_err_m": max(s["max_alt_err_m"] for s in steps),
            "rms_alt_err_m": float(np.sqrt(np.mean([s["rms_alt_err_m"] ** 2 for s in steps]))),
            "max_overshoot_m": max(s["overshoot_m"] for s in steps),
            "max_cross_track_m": max(s["max_cross_track_m"] for s in steps),
            "median_settling_s": float(np.median(st)) if st else None,
            "unsettled_steps": sum(1 for s in steps if s["settling_s"] is None)}


def reference_at(t: np.ndarray, traj_cfg, traj=None) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's reference position (n, 3) and yaw (n,) at the times
    ``t``: the trajectory object the ground ran (``traj``, else made from
    ``traj_cfg``), by its ``position(t)`` where it has one (the same
    operations as ``sample``'s position and yaw, bit for bit, without the
    derivatives: tests/test_trajectory.py), else by ``sample``."""
    if traj is None:
        from offboard.kinds import make_trajectory
        traj = make_trajectory(traj_cfg)
    position = getattr(traj, "position", None)
    if position is not None:
        pairs = [position(x) for x in t]
        return np.array([p for p, _ in pairs]).reshape(-1, 3), np.array([y for _, y in pairs], float)
    refs = [traj.sample(x) for x in t]
    return np.array([r.p_w for r in refs]).reshape(-1, 3), np.array([r.psi for r in refs], float)


def segment_errors(tr: Truth, traj_cfg, ref: tuple | None = None) -> tuple[np.ndarray, np.ndarray, list]:
    """The flown position and yaw error against the scenario's reference at
    the truth's times (the trajectory object the ground ran), and each named
    segment of it: ``(err_m, yaw_err_rad, [(segment, mask, whole)])``. A
    segment holds the samples ``t_start < t <= t_end`` (the first one its start
    too); ``whole``: the flight reached its end. ``ref``: :func:`reference_at`
    of ``tr.t``, if already computed."""
    from offboard.kinds import make_trajectory
    traj = make_trajectory(traj_cfg)
    p_ref, psi_ref = ref if ref is not None else reference_at(tr.t, traj_cfg, traj)
    err = np.linalg.norm(tr.p_w - p_ref, axis=1)
    yaw_err = np.abs((tr.yaw - psi_ref + np.pi) % (2 * np.pi) - np.pi)
    t_given = float(tr.t[-1]) + 1e-9
    segs = []
    for k, sg in enumerate(traj.segments(t_given)):
        lo = (tr.t >= sg.t_start) if k == 0 else (tr.t > sg.t_start)
        segs.append((sg, lo & (tr.t <= sg.t_end), sg.t_end < t_given))
    return err, yaw_err, segs


def moving_error(err: np.ndarray, segs: list) -> tuple[np.ndarray, list]:
    """After the opening segment (the hover before the motion): the mask of
    its samples, and the mean error of each whole segment (R3's weave metric:
    the mean error from the entry on, and per circuit, a last partial circuit
    left out)."""
    on = np.zeros(len(err), bool)
    per = []
    for sg, m, whole in segs[1:]:
        on |= m
        if whole and m.any():
            per.append(float(err[m].mean()))
    return on, per


def tracking_metrics(tr: Truth, traj_cfg, ref: tuple | None = None) -> dict:
    """Error of the flown position and yaw against the scenario's reference:
    max and RMS overall, per named segment (and its mean), at the end, and
    after the opening hover (:func:`moving_error`). ``ref``: :func:`reference_at`
    of ``tr.t``, if already computed."""
    err, yaw_err, segs = segment_errors(tr, traj_cfg, ref)
    rows = []
    for sg, on, whole in segs:
        if on.any():
            rows.append({"name": sg.name, "t_start_s": sg.t_start, "t_end_s": min(sg.t_end, float(tr.t[-1])),
                         "whole": bool(whole),
                         "max_position_error_m": float(err[on].max()),
                         "rms_position_error_m": float(np.sqrt(np.mean(err[on] ** 2))),
                         "mean_position_error_m": float(err[on].mean()),
                         "max_yaw_error_rad": float(yaw_err[on].max())})
    on, per = moving_error(err, segs)
    return {"rms_position_error_m": float(np.sqrt(np.mean(err ** 2))),
            "max_position_error_m": float(np.max(err)),
            "rms_yaw_error_rad": float(np.sqrt(np.mean(yaw_err ** 2))),
            "max_yaw_error_rad": float(yaw_err.max()),
            "final_position_error_m": float(err[-1]),
            "final_speed_m_s": float(np.linalg.norm(tr.v_w[-1])),
            "moving_mean_error_m": float(err[on].mean()) if on.any() else None,
            "moving_mean_error_per_whole_segment_m": per,
            "segments": rows}


# ---------------------------------------------------------------- the vehicle's own record ---

@dataclass(frozen=True)
class VehicleState:
    """``FL_VEHICLE_STATE`` as the vehicle sent it (``vehicle.tlog``: every one,
    lost on the link or not), one per pose: the law's thrust state and the mode."""
    t: np.ndarray        # s
    u: np.ndarray        # m/s^2, the law's thrust (estimate, with a delay model)
    u_dot: np.ndarray
    u_des: np.ndarray    # m/s^2, the law's thrust command state
    mode: np.ndarray     # FL_MODE: 0 HOLD, 1 FLY, 2 FAILSAFE


@dataclass(frozen=True)
class VehicleLog:
    """One pass over ``vehicle.tlog``: the truth, the vehicle's thrust state and
    mode, and the ``STATUSTEXT`` lines it sent as ``(t, text)``."""
    truth: Truth
    state: VehicleState
    texts: list


def load_vehicle_log(path: Path) -> VehicleLog:
    import mavlink_dialect as md
    truth, state, texts = [], [], []
    for t, m in read_tlog(path, light=True):
        typ = m.get_type()
        if typ == "SIM_TRUTH":
            truth.append((m.time_usec, *m.p, *m.v, *m.q, *m.omega, m.u))
        elif typ == "FL_VEHICLE_STATE":
            state.append((m.time_usec, m.u, m.u_dot, m.u_des, m.mode))
        elif typ == "STATUSTEXT" and m.get_srcSystem() == md.VEHICLE_SYSID:
            texts.append((t * 1e-6, m.text if isinstance(m.text, str) else m.text.decode(errors="replace")))
    if not truth:
        raise ValueError(f"{path}: no SIM_TRUTH records")
    a = np.array(truth, dtype=float)
    q = a[:, 7:11]
    tr = Truth(a[:, 0] * 1e-6, a[:, 1:4], a[:, 4:7], q, a[:, 11:14], a[:, 14], yaw_of(q))
    s = np.array(state, dtype=float).reshape(-1, 5)
    return VehicleLog(tr, VehicleState(s[:, 0] * 1e-6, s[:, 1], s[:, 2], s[:, 3], s[:, 4].astype(int)), texts)


def tilt_deg(q: np.ndarray) -> np.ndarray:
    """Angle between body z and world up, deg, for quaternions (n, 4) w, x, y, z."""
    x, y = q[:, 1], q[:, 2]
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


def roll_pitch_deg(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ZYX roll and pitch of body FLU in world ENU, deg."""
    w, x, y, z = q.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return np.degrees(roll), np.degrees(pitch)


_MODE_TEXT = re.compile(r"mode (HOLD|FLY|FAILSAFE): ?(.*)")


def failsafe_intervals(vlog: VehicleLog) -> list:
    """``[start_s, end_s, why]`` of each failsafe, from the vehicle's mode
    STATUSTEXT (the tick it changed, and why); from ``FL_VEHICLE_STATE.mode``
    (pose times) where none was logged. ``end_s`` is the end of the flight for
    a failsafe still on there."""
    t_end = float(vlog.truth.t[-1])
    out, cur = [], None
    for t, text in vlog.texts:
        m = _MODE_TEXT.match(text)
        if not m:
            continue
        if m[1] == "FAILSAFE" and cur is None:
            cur = [t, None, m[2]]
        elif m[1] != "FAILSAFE" and cur is not None:
            cur[1] = t
            out.append(cur)
            cur = None
    if cur is not None:
        cur[1] = t_end
        out.append(cur)
    st = vlog.state
    if not out and st.t.size and (st.mode == 2).any():
        on = st.mode == 2
        edges = np.diff(np.concatenate(([0], on.astype(int), [0])))
        for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
            out.append([float(st.t[a]), float(st.t[b]) if b < st.t.size else t_end,
                        "(from FL_VEHICLE_STATE)"])
    return out


def blackout_intervals(cfg) -> dict:
    """``{"uplink": [[start_s, end_s], ...], "downlink": [...]}`` from the configuration."""
    return {d: [[float(a), float(a) + float(b)] for a, b in getattr(cfg.link, d).blackouts]
            for d in ("uplink", "downlink")}


# ------------------------------------------------------------------------- strategy ---

def strategy_of(cfg) -> dict:
    """What flew: the strategy label (the scenario's, or the one whose keys
    match), the controller, the compensation, whether ``f_e``'s derivatives were
    used (``disturbance_dynamics``; only with a compensation), and the plant."""
    from configs.schema import STRATEGIES
    label = cfg.strategy
    if label is None:
        if cfg.compensation == "none":
            label = cfg.controller
        else:
            own = f"{cfg.controller}+{cfg.compensation}" + ("" if cfg.disturbance_dynamics else "-nodyn")
            label = next((n for n, keys in STRATEGIES.items()
                          if all(getattr(cfg, k) == v for k, v in keys.items())), own)
    return {"strategy": label, "controller": cfg.controller, "compensation": cfg.compensation,
            "disturbance_dynamics": bool(cfg.disturbance_dynamics) if cfg.compensation != "none" else None,
            "plant": cfg.plant}


def strategy_text(st: dict) -> str:
    """``fl+issgpr (controller fl, compensation issgpr with f_e_dot, f_e_ddot) on the rotors plant``."""
    if st["compensation"] == "none":
        comp = "no compensation"
    else:
        comp = (f"compensation {st['compensation']} "
                + ("with f_e_dot, f_e_ddot" if st["disturbance_dynamics"] else "without f_e derivatives"))
    return f"{st['strategy']} (controller {st['controller']}, {comp}) on the {st['plant']} plant"


# ------------------------------------------------------------- attitude, thrust, guards ---

def attitude_figures(tr: Truth, cfg) -> dict:
    tilt = tilt_deg(tr.q_wb)
    rate = np.linalg.norm(tr.omega_b, axis=1)
    i, j = int(np.argmax(tilt)), int(np.argmax(rate))
    lim = cfg.control.tilt_max_deg
    dt = float(np.median(np.diff(tr.t))) if tr.t.size > 1 else 0.0
    return {"max_tilt_deg": float(tilt[i]), "t_max_tilt_s": float(tr.t[i]), "tilt_max_deg": float(lim),
            "beyond_tilt_max_s": float(np.count_nonzero(tilt > lim) * dt),
            "max_body_rate_rad_s": float(rate[j]), "t_max_body_rate_s": float(tr.t[j])}


def thrust_figures(vlog: VehicleLog, cfg) -> dict:
    """The plant's thrust (SIM_TRUTH ``u``) and the law's (FL_VEHICLE_STATE
    ``u``, ``u_des``): minimum and maximum, m/s^2, with the law's limits."""
    u = vlog.truth.u
    out = {"min_m_s2": float(u.min()), "max_m_s2": float(u.max()),
           "u_min_guard_m_s2": float(cfg.control.u_min), "u_max_m_s2": float(cfg.control.u_max)}
    st = vlog.state
    if st.t.size:
        out.update({"law_u_des_min_m_s2": float(st.u_des.min()), "law_u_des_max_m_s2": float(st.u_des.max())})
    return out


GUARDS = (("tilt_guard", "tilt_guard"), ("low_thrust_guard", "low_thrust"),
          ("thrust_limit", "thrust_limit"), ("mixer_saturation", "mixer_sat"), ("failsafe", "failsafe"))


def guard_figures(vstats: dict | None, cfg) -> dict:
    """Each guard's activations from the vehicle's counters: ``entries`` (how
    many times it took over), ``ticks`` (law periods it acted) and ``s``.

    - ``tilt_guard``: body z beyond ``tilt_max_deg``, the law levels instead of tracking;
    - ``low_thrust_guard``: the law's thrust at or below ``u_min``, its ``1/u`` taken at ``u_min``;
    - ``thrust_limit``: the thrust command at 0 or ``u_max``;
    - ``mixer_saturation``: the plant's mixer clipped a rotor or scaled yaw (the rotor plant);
    - ``failsafe``: the link-loss failsafe (level, bounded descent)."""
    c = (vstats or {}).get("counters", {})
    dt = 1.0 / cfg.control.law_rate_hz
    out = {}
    for name, key in GUARDS:
        if f"{key}_ticks" in c:
            n = int(c[f"{key}_ticks"])
            out[name] = {"entries": int(c[f"{key}_entries"]), "ticks": n, "s": n * dt}
    return out


def link_figures(vstats: dict | None, gstats: dict | None) -> dict:
    """Per direction: packets sent, lost (and by cause), duplicated, corrupted;
    the uplink's commands that arrived too late to be valid (older than
    ``command_hold_s``) or behind a newer one (overtaken, or a duplicate's
    second copy); the downlink's poses the ground took as stale (behind a newer one)."""
    out = {}
    for d in ("uplink", "downlink"):
        st = (vstats or {}).get(d)
        if not st:
            continue
        lost = {k[5:]: int(v) for k, v in st.items() if k.startswith("lost_") and v}
        n = sum(lost.values())
        out[d] = {"sent": int(st.get("sent", 0)), "lost": n, "lost_by_cause": lost,
                  "lost_pct": 100.0 * n / st["sent"] if st.get("sent") else 0.0,
                  "duplicated": int(st.get("duplicated", 0)), "corrupted": int(st.get("corrupted", 0))}
    c = (vstats or {}).get("counters", {})
    if "uplink" in out:
        out["uplink"]["commands_too_old"] = int(c.get("rx_too_old", 0))
        out["uplink"]["commands_overtaken"] = int(c.get("rx_stale", 0))
    if "downlink" in out and gstats:
        out["downlink"]["poses_overtaken"] = int(gstats.get("counts", {}).get("stale_poses", 0))
    return out


def _times(n: int) -> str:
    return "1 time" if n == 1 else f"{n} times"


def warning_line(figs: dict) -> str | None:
    """One line naming every guard that acted, every saturation and failsafe of
    the flight (None for a flight that had none): ``warning: the tilt guard
    acted 1 time (0.13 s; tilt up to 93 deg, tilt_max_deg 70), ...``."""
    g = figs.get("guards", {})
    att = figs.get("attitude", {})
    parts = []
    if g.get("tilt_guard", {}).get("entries"):
        x = g["tilt_guard"]
        parts.append(f"the tilt guard acted {_times(x['entries'])} ({x['s']:.2f} s; tilt up to "
                     f"{att.get('max_tilt_deg', float('nan')):.0f} deg, "
                     f"tilt_max_deg {att.get('tilt_max_deg', 0):g})")
    elif att and att["max_tilt_deg"] > att["tilt_max_deg"]:
        parts.append(f"the tilt reached {att['max_tilt_deg']:.0f} deg, "
                     f"past tilt_max_deg {att['tilt_max_deg']:g}")
    th = figs.get("thrust", {})
    u_min, u_max = th.get("u_min_guard_m_s2", 0), th.get("u_max_m_s2", 0)
    for key, what in (("low_thrust_guard", f"the low-thrust guard (u <= u_min = {u_min:g} m/s^2) acted"),
                      ("thrust_limit", f"the thrust command sat at 0 or u_max = {u_max:g} m/s^2"),
                      ("mixer_saturation", "the mixer saturated"),
                      ("failsafe", "failsafe")):
        x = g.get(key, {})
        if x.get("entries"):
            parts.append(f"{what} {_times(x['entries'])} ({x['s']:.2f} s)")
    return "warning: " + ", ".join(parts) if parts else None


def yaw_window(tr: Truth, traj) -> np.ndarray:
    """The samples of a yaw_in_place flight from the start of its yaw ramp to its end (R3's yaw metric)."""
    t_end = traj.at + 2 * np.pi * traj.turns / np.radians(abs(traj.yaw_rate_deg_s)) + traj.ramp
    return (tr.t >= traj.at) & (tr.t <= t_end)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def summarize(run_dir: Path, cfg, vstats: dict | None = None, gstats: dict | None = None,
              vlog: VehicleLog | None = None, ref: tuple | None = None) -> dict:
    """A run's ``figures``: what flew (``strategy``), the figures that fit its
    reference (a step: step-response figures; side steps: per step; a smooth
    reference: tracking error), the attitude and thrust extremes, each guard's
    activations, the link's faults, failsafe and blackout intervals, and the
    ``warning`` line (None when no guard acted). ``vstats`` / ``gstats``
    default to the run's ``vehicle_stats.json`` / ``offboard_stats.json``;
    ``ref``: :func:`reference_at` of the truth's times, if already computed."""
    vlog = vlog or load_vehicle_log(run_dir / "vehicle.tlog")
    if vstats is None:
        vstats = _read_json(run_dir / "vehicle_stats.json")
    if gstats is None:
        gstats = _read_json(run_dir / "offboard_stats.json")
    tr = vlog.truth
    out: dict = {"flown_s": float(tr.t[-1]), "strategy": strategy_of(cfg)}
    traj = cfg.trajectory
    from offboard.kinds import make_trajectory
    # no jumps: an error against it means something (a commanded reference is the ground's, in its log)
    if traj.kind != "commanded" and make_trajectory(traj).continuous:
        out.update(tracking_metrics(tr, traj, ref))
    if traj.kind == "step":
        out["step"] = step_metrics(tr, traj.start, traj.target, traj.at)
    elif traj.kind == "side_steps":
        out["side_steps"] = side_step_metrics(tr, traj)
    elif traj.kind == "hover":
        p0 = np.asarray(traj.start[:3])
        err = np.linalg.norm(tr.p_w - p0, axis=1)
        out["hover"] = {"max_position_error_m": float(err.max()),
                        "rms_position_error_m": float(np.sqrt(np.mean(err ** 2)))}
    elif traj.kind == "yaw_in_place":
        on = yaw_window(tr, traj)
        speed = np.linalg.norm(tr.v_w, axis=1)
        pos = np.linalg.norm(tr.p_w - np.asarray(traj.start[:3]), axis=1)
        out["yaw_in_place"] = {"mean_speed_m_s": float(speed[on].mean()) if on.any() else None,
                               "mean_position_error_m": float(pos[on].mean()) if on.any() else None}
    out["attitude"] = attitude_figures(tr, cfg)
    out["thrust"] = thrust_figures(vlog, cfg)
    out["guards"] = guard_figures(vstats, cfg)
    if "failsafe" in out["guards"]:
        out["guards"]["failsafe"]["intervals"] = failsafe_intervals(vlog)
    out["link"] = link_figures(vstats, gstats)
    out["link"]["blackouts"] = blackout_intervals(cfg)
    out["warning"] = warning_line(out)
    return out


def measured_disturbance(s: dict, dT: float, g_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The acceleration error the ground could measure, as its learner's
    training target (``tools.learner_targets.pairs``, kind ``velocity``, whose
    targets these are): over each pair interval ``dT`` (a whole number of pose
    periods), ``(v_t - v_{t-dT}) / dT - mean(u z + g over [t-dT, t))``, from
    :func:`load_ground_series` ``s``; ``(t, y)``, ``y`` (n, 3) m/s^2 world ENU."""
    t = s["t"]
    if len(t) < 2:
        return np.zeros(0), np.zeros((0, 3))
    h = float(np.median(np.diff(t)))
    n = max(1, int(round(dT / h)))
    if len(t) <= n:
        return np.zeros(0), np.zeros((0, 3))
    acc = s["u"][:, None] * s["z"] + g_w
    c = np.vstack((np.zeros((1, 3)), np.cumsum(acc, axis=0)))
    mean_acc = (c[n:len(t)] - c[:len(t) - n]) / n                  # mean of acc[j:i], j = i - n
    y = (s["v"][n:] - s["v"][:-n]) / (t[n:] - t[:-n])[:, None] - mean_acc
    return t[n:], y


def disturbance_series(run: Path, cfg=None, recs: dict | None = None) -> dict:
    """From the ground's log: the measured acceleration error (the learner's
    training target with the run's ``learner.dT``, before any model;
    :func:`measured_disturbance`) and the ``f_e`` the ground sent
    (FL_DISTURBANCE), world ENU; column 0 the time (s). ``recs``: the log's
    :func:`ground_records`, if already read."""
    from configs.schema import load_config
    cfg = cfg or load_config(run / "config.yaml")
    recs = recs or ground_records(run / "offboard.tlog")
    g = np.array([0.0, 0.0, -cfg.control.gravity])
    t, y = measured_disturbance(load_ground_series(run, recs), cfg.learner.dT, g)
    fe = [(m.time_usec * 1e-6, *m.f_e) for m in recs["FL_DISTURBANCE"]]
    return {"measured": np.column_stack((t, y)), "f_e": np.array(fe, float).reshape(-1, 4)}


# -------------------------------------------------------------------------- the figure ---

def _shade(ax, events: dict) -> None:
    """Blackouts (uplink grey, downlink purple) and failsafe (red) as bands."""
    for a, b in events.get("uplink", []):
        ax.axvspan(a, b, color="0.5", alpha=0.25, lw=0)
    for a, b in events.get("downlink", []):
        ax.axvspan(a, b, color="tab:purple", alpha=0.15, lw=0)
    for a, b, *_ in events.get("failsafe", []):
        ax.axvspan(a, b, color="tab:red", alpha=0.18, lw=0)


def _limit(ax, y: float, lo: float, hi: float, label: str, style: str = "--") -> None:
    """A limit as a horizontal line where it is within reach of the data
    (``lo`` to ``hi``, extended by its span); farther off it is named in the legend."""
    ext = max(hi - lo, 0.2 * max(abs(hi), abs(lo)), 1e-9)
    if lo - ext <= y <= hi + ext:
        ax.axhline(y, color="tab:red", ls=style, lw=1, label=label)
    else:
        ax.plot([], [], color="tab:red", ls=style, lw=1, label=f"{label} (off scale)")


def _ticks(ax) -> None:
    from matplotlib.ticker import MaxNLocator
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.grid(alpha=0.3)


def plot_flight(run_dir: Path, out_png: Path, title: str = "", cfg=None, vlog: VehicleLog | None = None,
                figs: dict | None = None, ref: tuple | None = None) -> None:
    """The run's figure: position against the reference, yaw, the position
    error, a path view chosen by the trajectory's kind (the deviation from the
    line for steps, the top view for a weave, the top view in mm for a hover),
    tilt against ``tilt_max_deg``, body rates, thrust against ``u_min`` and
    ``u_max``, and with a compensation ``f_e`` against the measured disturbance;
    blackouts and failsafe shaded. ``cfg`` defaults to the run's
    ``config.yaml`` (without one: no reference-dependent panels), ``figs`` to
    :func:`summarize` of the run (its strategy and warning head the figure);
    ``ref``: :func:`reference_at` of the truth's times, if already computed."""
    from tools.mplagg import pyplot
    plt = pyplot()

    if cfg is None and (run_dir / "config.yaml").is_file():
        from configs.schema import ConfigError, load_config
        try:
            cfg = load_config(run_dir / "config.yaml")
        except (ConfigError, OSError, ValueError):
            cfg = None
    vlog = vlog or load_vehicle_log(run_dir / "vehicle.tlog")
    tr = vlog.truth
    smooth = cfg is not None and cfg.trajectory.kind not in ("step", "side_steps")
    if ref is None and smooth:
        ref = reference_at(tr.t, cfg.trajectory)
    if figs is None and cfg is not None:
        figs = summarize(run_dir, cfg, vlog=vlog, ref=ref)
    recs = ground_records(run_dir / "offboard.tlog")
    try:
        tg = load_target(run_dir / "offboard.tlog", recs)
    except ValueError:
        tg = None
    events = blackout_intervals(cfg) if cfg is not None else {}
    events["failsafe"] = failsafe_intervals(vlog)
    comp = cfg is not None and cfg.compensation != "none"
    dist = None
    if comp:
        try:
            dist = disturbance_series(run_dir, cfg, recs)
        except (OSError, ValueError, IndexError):
            dist = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # no library warning reaches the terminal
        rows = 4 if dist is not None else 3
        height = 3.1 * rows + 0.9
        fig, axs = plt.subplots(rows, 3, figsize=(15, height))
        # fixed margins, in inches of this figure: the constrained layout measured every
        # text's extent, a third of the figure's cost (drawn for each run of an experiment)
        warn = figs is not None and figs.get("warning")
        fig.subplots_adjust(left=0.06, right=0.975, wspace=0.4, hspace=0.55, top=1.0 - 0.75 / height,
                            bottom=(0.75 if warn else 0.5) / height)
        t = tr.t
        # row 0: position against the reference
        for i, lab in enumerate(["x (m, east)", "y (m, north)", "z (m, up)"]):
            ax = axs[0, i]
            ax.plot(t, tr.p_w[:, i], color="tab:green", label="flown (SIM_TRUTH)")
            if tg is not None:
                ax.step(tg.t, tg.p_w[:, i], where="post", color="k", ls="--", lw=1, label="reference")
            ax.set_ylabel(lab)
        # row 1: yaw, position error, path view
        ax = axs[1, 0]
        if tg is not None:
            ref_yaw = np.unwrap(tg.yaw)
            i = np.clip(np.searchsorted(tg.t, t, side="right") - 1, 0, len(tg.t) - 1)
            # the heading, counted in the reference's turns
            ax.plot(t, ref_yaw[i] + wrap(tr.yaw - ref_yaw[i]), color="tab:green")
            ax.step(tg.t, ref_yaw, where="post", color="k", ls="--", lw=1)
        else:
            ax.plot(t, np.unwrap(tr.yaw), color="tab:green")
        ax.set_ylabel("yaw (rad)")
        kind = cfg.trajectory.kind if cfg is not None else None
        _error_panel(axs[1, 1], tr, cfg, kind, ref)
        _path_panel(axs[1, 2], tr, tg, cfg, kind)
        # row 2: tilt, body rates, thrust
        ax = axs[2, 0]
        tilt = tilt_deg(tr.q_wb)
        roll, pitch = roll_pitch_deg(tr.q_wb)
        ax.plot(t, roll, color="tab:blue", lw=0.8, label="roll")
        ax.plot(t, pitch, color="tab:orange", lw=0.8, label="pitch")
        ax.plot(t, tilt, color="k", lw=1.2, label="tilt")
        if cfg is not None:
            lo = min(float(roll.min()), float(pitch.min()), 0.0)
            tm = cfg.control.tilt_max_deg
            _limit(ax, tm, lo, float(tilt.max()), f"tilt_max_deg {tm:g}")
        ax.set_ylabel("attitude (deg)")
        ax.legend(fontsize=7, loc="best")
        ax = axs[2, 1]
        for k, (lab, c) in enumerate((("x", "tab:blue"), ("y", "tab:orange"), ("z", "tab:green"))):
            ax.plot(t, tr.omega_b[:, k], color=c, lw=0.8, label=f"omega {lab}")
        ax.set_ylabel("body rate (rad/s)")
        ax.legend(fontsize=7, loc="best", ncols=3)
        ax = axs[2, 2]
        ax.plot(t, tr.u, color="tab:green", lw=1, label="plant u (SIM_TRUTH)")
        st = vlog.state
        if st.t.size:
            ax.plot(st.t, st.u, color="k", lw=0.8, ls="--", label="law u (FL_VEHICLE_STATE)")
            ax.plot(st.t, st.u_des, color="tab:purple", lw=0.8, ls=":", label="law u_des")
        umax = max(float(tr.u.max()), float(st.u_des.max()) if st.t.size else -np.inf)
        umin = min(float(tr.u.min()), float(st.u_des.min()) if st.t.size else np.inf)
        if cfg is not None:
            _limit(ax, cfg.control.u_max, umin, umax, f"u_max {cfg.control.u_max:g}")
            _limit(ax, cfg.control.u_min, umin, umax, f"u_min guard {cfg.control.u_min:g}", ":")
        ax.set_ylabel("thrust (m/s^2)")
        ax.legend(fontsize=7, loc="best")
        # row 3: the disturbance the ground compensated, against what it measured
        if dist is not None:
            m, fe = dist["measured"], dist["f_e"]
            for k, lab in enumerate(("x", "y", "z")):
                ax = axs[3, k]
                if m.size:
                    ax.plot(m[:, 0], m[:, k + 1], color="0.6", lw=0.4, alpha=0.7,
                            label=f"measured (velocity difference over learner.dT {cfg.learner.dT:g} s)")
                    h = float(np.median(np.diff(m[:, 0]))) if len(m) > 1 else 0.1
                    n = max(1, int(round(0.1 / max(h, 1e-6))))
                    if len(m) > n:
                        ax.plot(m[:, 0], np.convolve(m[:, k + 1], np.ones(n) / n, mode="same"), color="k",
                                lw=0.9, label="measured, 0.1 s mean")
                if fe.size:
                    ax.plot(fe[:, 0], fe[:, k + 1], color="tab:blue", lw=1.2,
                            label=f"f_e sent ({cfg.compensation})")
                ax.set_ylabel(f"disturbance {lab} (m/s^2)")
            axs[3, 0].legend(fontsize=7, loc="best")
        for r in range(rows):
            for c in range(3):
                ax = axs[r, c]
                if not (r == 1 and c == 2):          # the path view has no time axis
                    _shade(ax, events)
                    ax.set_xlabel("t (s)")
                _ticks(ax)
        # legend of the position row, with the bands that appear
        from matplotlib.patches import Patch
        ax = axs[0, 0]
        h, lab = ax.get_legend_handles_labels()
        for key, colour, alpha, text in (("uplink", "0.5", 0.25, "uplink blackout"),
                                         ("downlink", "tab:purple", 0.15, "downlink blackout"),
                                         ("failsafe", "tab:red", 0.18, "failsafe")):
            if events.get(key):
                h.append(Patch(color=colour, alpha=alpha))
                lab.append(text)
        ax.legend(h, lab, loc="best", fontsize=8)
        head = [title or run_dir.name]
        if figs is not None:
            head.append(strategy_text(figs["strategy"]))
        fig.suptitle("\n".join(head))
        if figs is not None and figs.get("warning"):
            fig.supxlabel(figs["warning"], color="tab:red", fontsize=9)
        fig.savefig(out_png, dpi=100)
        plt.close(fig)


def _error_panel(ax, tr: Truth, cfg, kind, ref: tuple | None = None) -> None:
    """The position error over time: against the reference for a smooth one;
    for a step, the deviation from the straight line (mm) and the distance to
    the current target (m, right axis: the step-response view, not an error
    against a jump)."""
    if cfg is None:
        ax.set_visible(False)
        return
    traj = cfg.trajectory
    if kind in ("step", "side_steps"):
        p0, p1 = traj.start[:3], traj.target[:3]
        _, cross, vert = line_coordinates(tr.p_w, p0, p1)
        ax.plot(tr.t, cross * 1000, color="tab:blue", lw=0.9, label="off the line, horizontal (mm)")
        ax.plot(tr.t, vert * 1000, color="tab:orange", lw=0.9, label="off the line, vertical (mm)")
        ax.set_ylabel("deviation from the line (mm)")
        from offboard.kinds import make_trajectory
        traj_o = make_trajectory(traj)
        goal = np.array([traj_o.sample(x).p_w for x in tr.t])
        ax2 = ax.twinx()
        ax2.plot(tr.t, np.linalg.norm(tr.p_w - goal, axis=1), color="k", lw=0.8, ls="--",
                 label="distance to the target (m, right)")
        ax2.set_ylabel("distance to the target (m)")
        _ticks(ax2)
        ax2.grid(False)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=2,
                  frameon=False, title="step response", title_fontsize=8)
        return
    p_ref = (ref if ref is not None else reference_at(tr.t, traj))[0]
    e = tr.p_w - p_ref
    for k, (lab, c) in enumerate((("x", "tab:blue"), ("y", "tab:orange"), ("z", "tab:green"))):
        ax.plot(tr.t, e[:, k] * 1000, color=c, lw=0.7, label=lab)
    ax.plot(tr.t, np.linalg.norm(e, axis=1) * 1000, color="k", lw=1.1, label="|e|")
    ax.set_ylabel("position error (mm)")
    ax.set_title("position error against the reference", fontsize=9)
    ax.legend(fontsize=7, loc="best", ncols=4)


def _path_panel(ax, tr: Truth, tg, cfg, kind) -> None:
    """The path, as fits the trajectory: along/across the line for steps, the
    top view in mm about the point for a hover or a yaw in place, the top view at
    true scale for every path that goes somewhere (the weave, waypoints)."""
    if kind in ("step", "side_steps"):
        along, cross, vert = line_coordinates(tr.p_w, cfg.trajectory.start[:3], cfg.trajectory.target[:3])
        ax.plot(along, cross * 1000, color="tab:blue", lw=0.9, label="horizontal")
        ax.plot(along, vert * 1000, color="tab:orange", lw=0.9, label="vertical")
        ax.axhline(0, color="k", ls="--", lw=0.8)
        ax.set_xlabel("along the line from start to target (m)")
        ax.set_ylabel("deviation from the line (mm)")
        ax.set_title("the path about the straight line", fontsize=9)
        ax.legend(fontsize=7, loc="best")
    elif kind not in ("hover", "yaw_in_place"):      # a path that goes somewhere: true scale
        ax.plot(tr.p_w[:, 0], tr.p_w[:, 1], color="tab:green", lw=0.9, label="flown")
        if tg is not None:
            ax.plot(tg.p_w[:, 0], tg.p_w[:, 1], color="k", ls="--", lw=0.8, label="reference")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title("top view (true scale)", fontsize=9)
        ax.legend(fontsize=7, loc="best")
    else:
        c = np.asarray(cfg.trajectory.start[:3]) if cfg is not None else tr.p_w[0]
        ax.plot((tr.p_w[:, 0] - c[0]) * 1000, (tr.p_w[:, 1] - c[1]) * 1000, color="tab:green", lw=0.9)
        ax.plot([0], [0], "k+", ms=10)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x - x_ref (mm)")
        ax.set_ylabel("y - y_ref (mm)")
        ax.set_title("top view about the reference (mm)", fontsize=9)
