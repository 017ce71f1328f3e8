"""A flight's figures, from its two telemetry logs: what was flown is read
from ``SIM_TRUTH`` in ``vehicle.tlog``, what was asked for from
``POSITION_TARGET_LOCAL_NED`` in ``offboard.tlog`` (on the vehicle's clock)."""
from __future__ import annotations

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
            for _, m in read_tlog(path) if m.get_type() == "SIM_TRUTH"]
    if not rows:
        raise ValueError(f"{path}: no SIM_TRUTH records")
    a = np.array(rows, dtype=float)
    q = a[:, 7:11]
    return Truth(a[:, 0] * 1e-6, a[:, 1:4], a[:, 4:7], q, a[:, 11:14], a[:, 14], yaw_of(q))


def load_ground_series(run: Path) -> dict:
    """The poses the ground received in ``run/offboard.tlog``, ENU, with the
    thrust state of the same pose: arrays ``t`` (s), ``p``, ``v``, ``z`` (body z
    axis), ``psi`` (yaw, rad) and ``u`` (m/s^2), poses that have both only."""
    odo, vs = {}, {}
    for _, m in read_tlog(run / "offboard.tlog"):
        typ = m.get_type()
        if typ == "ODOMETRY":
            q = frames.q_ned_frd_to_enu_flu(tuple(m.q))
            R = np.array(frames.quat_to_rotmat(q))
            odo[m.time_usec] = (frames.ned_to_enu((m.x, m.y, m.z)), frames.ned_to_enu((m.vx, m.vy, m.vz)),
                                R[:, 2], float(np.arctan2(R[1, 0], R[0, 0])))
        elif typ == "FL_VEHICLE_STATE":
            vs[m.time_usec] = m.u
    ts = sorted(t for t in odo if t in vs)
    return {"t": np.array(ts, float) * 1e-6,
            "p": np.array([odo[t][0] for t in ts]), "v": np.array([odo[t][1] for t in ts]),
            "z": np.array([odo[t][2] for t in ts]), "psi": np.array([odo[t][3] for t in ts]),
            "u": np.array([vs[t] for t in ts])}


def load_target(path: Path) -> Target:
    rows = []
    for _, m in read_tlog(path):
        if m.get_type() == "POSITION_TARGET_LOCAL_NED":
            p = frames.ned_to_enu((m.x, m.y, m.z))
            rows.append((m.time_boot_ms * 1e-3, *p, frames.yaw_ned_to_enu(m.yaw)))
    if not rows:
        raise ValueError(f"{path}: no POSITION_TARGET_LOCAL_NED records")
    a = np.array(rows, dtype=float)
    return Target(a[:, 0], a[:, 1:4], a[:, 4])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def step_metrics(tr: Truth, start, target, at: float) -> dict:
    """Straight-line figures of a step from ``start`` to ``target`` (x, y, z, yaw)."""
    p0 = np.asarray(start[:3], float)
    p1 = np.asarray(target[:3], float)
    d = p1 - p0
    L = float(np.linalg.norm(d))
    rel = tr.p_w - p0
    out: dict = {"step_length_m": L}
    if L > 0:
        e = d / L
        along = rel @ e
        perp = rel - np.outer(along, e)
        # split the deviation from the line into a horizontal and a vertical part
        up = np.array([0.0, 0.0, 1.0])
        h_dir = np.cross(up, e)
        if np.linalg.norm(h_dir) < 1e-9:          # a purely vertical step
            h_dir = np.array([1.0, 0.0, 0.0])
        h_dir /= np.linalg.norm(h_dir)
        v_dir = np.cross(e, h_dir)
        cross = perp @ h_dir
        vert = perp @ v_dir
        out.update({
            "max_cross_track_m": float(np.max(np.abs(cross))),
            "max_vertical_dev_m": float(np.max(np.abs(vert))),
            "overshoot_m": float(max(0.0, np.max(along) - L)),
            "overshoot_pct": float(max(0.0, np.max(along) - L) / L * 100),
        })
        after = tr.t >= at
        reached = np.nonzero(after & (along >= 0.95 * L))[0]
        out["t95_s"] = float(tr.t[reached[0]] - at) if reached.size else None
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


def tracking_metrics(tr: Truth, traj_cfg) -> dict:
    """Error of the flown position against the scenario's reference, evaluated
    at the truth's times (the same trajectory code the ground ran)."""
    from offboard.trajectory import make_trajectory
    traj = make_trajectory(traj_cfg)
    ref = np.array([traj.sample(t).p_w for t in tr.t])
    err = np.linalg.norm(tr.p_w - ref, axis=1)
    return {"rms_position_error_m": float(np.sqrt(np.mean(err ** 2))),
            "max_position_error_m": float(np.max(err))}


def weave_error(tr: Truth, traj_cfg) -> tuple[np.ndarray, np.ndarray, list]:
    """R3's weave metric: the position error against the weave at the truth's
    times, a mask of the times after the entry starts (``tau > 0``), and the mean
    error of each whole circuit (5.24 s of the time-warped ``tau``; a last,
    partial circuit is left out)."""
    from offboard.trajectory import Weave
    w = Weave(traj_cfg.start, traj_cfg.at, traj_cfg.ramp)
    ref = np.array([w.sample(t).p_w for t in tr.t])
    err = np.linalg.norm(tr.p_w - ref, axis=1)
    tau = np.array([w.tau(t) for t in tr.t])
    on = tau > 0
    circ = np.floor(tau / Weave.CIRCUIT_S).astype(int)
    n_circ = int(np.floor(tau.max() / Weave.CIRCUIT_S)) if on.any() else 0
    per = [float(err[on & (circ == k)].mean()) for k in range(n_circ)]
    return err, on, per


def summarize(run_dir: Path, cfg) -> dict:
    tr = load_truth(run_dir / "vehicle.tlog")
    out: dict = {"flown_s": float(tr.t[-1])}
    out.update(tracking_metrics(tr, cfg.trajectory))
    traj = cfg.trajectory
    if traj.kind == "step":
        out["step"] = step_metrics(tr, traj.start, traj.target, traj.at)
    elif traj.kind == "hover":
        p0 = np.asarray(traj.start[:3])
        err = np.linalg.norm(tr.p_w - p0, axis=1)
        out["hover"] = {"max_position_error_m": float(err.max()),
                        "rms_position_error_m": float(np.sqrt(np.mean(err ** 2)))}
    elif traj.kind == "weave":
        err, on, per = weave_error(tr, traj)
        out["weave"] = {"mean_error_m": float(err[on].mean()) if on.any() else None, "per_circuit_m": per}
    return out


def plot_flight(run_dir: Path, out_png: Path, title: str = "") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = load_truth(run_dir / "vehicle.tlog")
    try:
        tg = load_target(run_dir / "offboard.tlog")
    except ValueError:
        tg = None
    fig, axs = plt.subplots(2, 3, figsize=(13, 6.5), constrained_layout=True)
    labels = ["x (m, east)", "y (m, north)", "z (m, up)"]
    for i, ax in enumerate([axs[0, 0], axs[0, 1], axs[0, 2]]):
        ax.plot(tr.t, tr.p_w[:, i], color="tab:green", label="flown (SIM_TRUTH)")
        if tg is not None:
            ax.step(tg.t, tg.p_w[:, i], where="post", color="k", ls="--", lw=1, label="reference")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    axs[0, 0].legend(loc="best", fontsize=8)
    ax = axs[1, 0]
    ax.plot(tr.t, np.unwrap(tr.yaw), color="tab:green")
    if tg is not None:
        ax.step(tg.t, np.unwrap(tg.yaw), where="post", color="k", ls="--", lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("yaw (rad)")
    ax.grid(alpha=0.3)
    ax = axs[1, 1]
    ax.plot(tr.p_w[:, 1], tr.p_w[:, 0] * 1000, color="tab:green")
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (mm)")
    ax.set_title("top view (x magnified)", fontsize=9)
    ax.grid(alpha=0.3)
    ax = axs[1, 2]
    ax.plot(tr.p_w[:, 1], tr.p_w[:, 2] * 1000, color="tab:green")
    ax.set_xlabel("y (m)")
    ax.set_ylabel("z (mm)")
    ax.set_title("side view (z magnified)", fontsize=9)
    ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
