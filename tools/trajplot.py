"""``quadfl traj plot``: a trajectory before it flies. The path in 3D with its
waypoints, position and its four derivatives over time, and the flight
envelope (tilt, thrust, body rate, angular acceleration) against the planning
limits, each segment marked."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from offboard import flatness
from tools.envelope import interval


def plot_trajectory(traj, cfg, out: Path, title: str, dt: float = 0.01) -> Path:
    """Draw ``traj`` (a trajectory kind) to ``out`` (PNG); returns ``out``."""
    from tools.mplagg import pyplot
    plt = pyplot()

    t0, t1 = interval(traj, cfg)
    ts = np.linspace(t0, t1, max(2, int(round((t1 - t0) / dt)) + 1))
    refs = [traj.sample(float(t)) for t in ts]
    r = flatness.reference_arrays(refs)
    convention = "zyx" if cfg.controller == "fl" else "zxy"
    F = flatness.flat_state(refs, cfg.control.gravity, convention=convention) if traj.continuous else None
    segs = traj.segments(t1)
    pl = cfg.planning

    fig = plt.figure(figsize=(15, 9.5), layout="constrained")
    gs = fig.add_gridspec(3, 4)
    ax3 = fig.add_subplot(gs[:2, :2], projection="3d")
    p = r["p_w"]
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:green", lw=1.2, label="reference")
    ax3.scatter(*traj.start_pose[:3], color="k", marker="o", label="start")
    knots = [s.t_end for s in segs if s.name.startswith("leg ")]
    if knots:
        kp = np.array([traj.sample(t).p_w for t in knots])
        ax3.scatter(kp[:, 0], kp[:, 1], kp[:, 2], color="tab:red", marker="^", label="waypoints")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.legend(fontsize=8, loc="upper left")
    ax3.set_title("the path (world ENU)", fontsize=10)

    def shade(ax):
        for k, s in enumerate(segs):
            if k % 2:
                ax.axvspan(s.t_start, s.t_end, color="0.92", lw=0)

    names = ("p_w", "v_w", "a_w", "j_w", "s_w")
    labels = ("position (m)", "velocity (m/s)", "acceleration (m/s^2)", "jerk (m/s^3)", "snap (m/s^4)")
    cells = [gs[0, 2], gs[0, 3], gs[1, 2], gs[1, 3], gs[2, 0]]
    for name, label, cell in zip(names, labels, cells):
        ax = fig.add_subplot(cell)
        y = r[name]
        for i, c in enumerate("xyz"):
            ax.plot(ts, y[:, i], lw=0.9, label=c)
        shade(ax)
        ax.set_ylabel(label)
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    if F is not None:
        for cell, y, label, lim in ((gs[2, 1], F.tilt_deg, "tilt (deg)", pl.tilt_max_deg),
                                    (gs[2, 2], F.u, "thrust u (m/s^2)", (pl.u_min, pl.u_max)),
                                    (gs[2, 3], np.abs(F.omega_b).max(axis=1), "max |body rate| (rad/s)",
                                     pl.omega_max)):
            ax = fig.add_subplot(cell)
            ax.plot(ts, y, color="tab:blue", lw=0.9)
            for v in np.atleast_1d(lim):
                ax.axhline(v, color="tab:red", ls="--", lw=0.8)
            shade(ax)
            ax.set_ylabel(label)
            ax.set_xlabel("t (s)")
            ax.set_title("planning limit dashed", fontsize=8)
    fig.suptitle(title + ("" if traj.continuous else " (discontinuous by design: no envelope)"), fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
