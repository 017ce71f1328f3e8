"""The paper's results as one command each: ``quadfl experiment r1`` (Fig. 2)
and ``quadfl experiment r2`` (Fig. 3). Each flies every configuration as its
own two-process run (``tools.flight.fly``) into ``OUT/<name>/``, then writes
``OUT/summary.json``, prints a table and draws the figures, all from the
runs' ``SIM_TRUTH``."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from configs.schema import load_config, merge_overrides
from tools.flight import fly  # noqa: F401 - the experiments' one flight, as tests and benchmarks use it
from tools.report import load_truth, side_step_metrics, step_metrics
from tools.sweep import experiment_point, run_experiment

# the paper's colours (Fig. 2: cascaded blue, reduced orange, FL green)
COLOURS = {"so3": "tab:blue", "reduced": "tab:orange", "fl": "tab:green"}
R1_CONTROLLERS = ("so3", "reduced", "fl")
R2_CONFIGS = (("fl-nodelay", None), ("fl-tau5", 5.0), ("fl-tau10", 10.0), ("fl-tau20", 20.0))


# ------------------------------------------------------------------- R1 ---

def run_r1(out: Path, overrides: dict, clock: str = "lockstep", backend=None, plots: bool = False) -> dict:
    chains = [[experiment_point("r1", "r1_step", ctl, {"controller": ctl},
                                merge_overrides(overrides, {"controller": ctl}), clock)] for ctl in R1_CONTROLLERS]
    run_experiment(out, "r1", {"overrides": overrides, "clock": clock}, chains, backend, plots=plots)
    rows = {}
    for ctl in R1_CONTROLLERS:
        s = json.loads((out / ctl / "summary.json").read_text())
        cfg = load_config(out / ctl / "config.yaml")
        st = step_metrics(load_truth(out / ctl / "vehicle.tlog"), cfg.trajectory.start,
                          cfg.trajectory.target, cfg.trajectory.at)
        rows[ctl] = {"max_dev_x_m": st["max_dev_x_m"], "max_dev_z_m": st["max_dev_z_m"],
                     "max_cross_track_m": st["max_cross_track_m"],
                     "max_vertical_dev_m": st["max_vertical_dev_m"],
                     "t95_s": st["t95_s"], "overshoot_pct": st["overshoot_pct"],
                     "final_position_error_m": st["final_position_error_m"],
                     "final_yaw_error_rad": st["final_yaw_error_rad"],
                     "speed": s["run"]["speed_sim_per_wall"]}
    cfg = load_config(out / "fl" / "config.yaml")
    summary = {"experiment": "r1", "plant": cfg.plant, "seed": cfg.seed, "clock": clock,
               "link_ms": [cfg.link.uplink_latency_ms, cfg.link.downlink_latency_ms],
               "controllers": rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_r1(out, out / "r1.png", summary)
    return summary


def print_r1(summary: dict, out: Path) -> None:
    print(f"\nR1: step (0,0,0,0) -> (0,3,0,pi-0.01), {summary['plant']} plant, seed {summary['seed']}, "
          f"links {summary['link_ms'][0]:g}/{summary['link_ms'][1]:g} ms")
    print(f"{'controller':<10} {'max |dx| mm':>12} {'max |dz| mm':>12} {'t95 s':>7} {'overshoot %':>12}")
    for ctl, r in summary["controllers"].items():
        t95 = f"{r['t95_s']:.2f}" if r["t95_s"] is not None else "-"
        print(f"{ctl:<10} {r['max_dev_x_m'] * 1000:12.1f} {r['max_dev_z_m'] * 1000:12.1f} {t95:>7} "
              f"{r['overshoot_pct']:12.1f}")
    print("  max |dx|, max |dz|: the largest deviation from the straight line along world x and z (mm)\n"
          "  t95: the time from the step until 95 % of the way along the line (s)\n"
          "  overshoot: the largest travel past the target along the line, % of the step length")
    print(f"files: {out}/ (summary.json, r1.png, and a run folder per controller, each with its flight.png "
          f"unless --no-plots)")


def plot_r1(out: Path, png: Path, summary: dict) -> None:
    from tools.mplagg import pyplot
    plt = pyplot()

    fig = plt.figure(figsize=(13, 8), constrained_layout=True)
    gs = fig.add_gridspec(4, 2)
    ax_t = [fig.add_subplot(gs[i, 0]) for i in range(4)]
    ax_top = fig.add_subplot(gs[0:2, 1])
    ax_side = fig.add_subplot(gs[2:4, 1])
    names = {"so3": "SO(3) cascaded", "reduced": "reduced attitude", "fl": "feedback linearization"}
    for ctl in summary["controllers"]:
        tr = load_truth(out / ctl / "vehicle.tlog")
        c = COLOURS[ctl]
        for i, lab in enumerate(["x (m)", "y (m)", "z (m)"]):
            ax_t[i].plot(tr.t, tr.p_w[:, i], color=c, label=names[ctl])
            ax_t[i].set_ylabel(lab)
        ax_t[3].plot(tr.t, np.unwrap(tr.yaw), color=c)
        ax_t[3].set_ylabel("yaw (rad)")
        ax_top.plot(tr.p_w[:, 1], tr.p_w[:, 0], color=c, label=names[ctl])
        ax_side.plot(tr.p_w[:, 1], tr.p_w[:, 2], color=c)
    ax_t[3].set_xlabel("t (s)")
    ax_t[0].legend(fontsize=8, loc="best")
    for a in ax_t:
        a.grid(alpha=0.3)
    ax_top.set_title("top view")
    ax_top.set_xlabel("y (m)")
    ax_top.set_ylabel("x (m)")
    ax_side.set_title("side view")
    ax_side.set_xlabel("y (m)")
    ax_side.set_ylabel("z (m)")
    for a in (ax_top, ax_side):
        a.plot([0, 3], [0, 0], "k--", lw=0.8)
        a.grid(alpha=0.3)
    fig.suptitle(f"R1: position and yaw step, {summary['plant']} plant (cf. the paper's Fig. 2)")
    fig.savefig(png, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------- R2 ---

def run_r2(out: Path, plants: list[str], overrides: dict, plant_tau: float,
           clock: str = "lockstep", backend=None, plots: bool = False) -> dict:
    jobs = [(p, name, tau_u) for p in plants for name, tau_u in R2_CONFIGS]
    chains = []
    for plant, name, tau_u in jobs:
        over = merge_overrides(overrides, {"plant": plant, "control": {"tau_u": tau_u}})
        if plant == "ideal":
            over = merge_overrides(over, {"ideal": {"tau": plant_tau}})
        chains.append([experiment_point("r2", "r2_side_steps", f"{plant}/{name}", {"plant": plant, "config": name},
                                        over, clock)])
    run_experiment(out, "r2", {"plants": plants, "overrides": overrides, "plant_tau": plant_tau, "clock": clock},
                   chains, backend, plots=plots)
    res: dict = {}
    for plant, name, tau_u in jobs:
        run = out / plant / name
        cfg = load_config(run / "config.yaml")
        m = side_step_metrics(load_truth(run / "vehicle.tlog"), cfg.trajectory)
        res.setdefault(plant, {})[name] = {"tau_u": tau_u, **m}
    cfg = load_config(out / plants[0] / R2_CONFIGS[0][0] / "config.yaml")
    rotor_rate = 1.0 / cfg.vehicle.rotor_time_constant
    summary = {"experiment": "r2", "seed": cfg.seed, "clock": clock,
               "plant_lag_1_s": {"ideal": plant_tau, "rotors": rotor_rate}, "steps": cfg.trajectory.count,
               "step_m": float(np.linalg.norm(np.subtract(cfg.trajectory.target[:3], cfg.trajectory.start[:3]))),
               "results": res}
    for plant, cfgs in res.items():
        base = cfgs["fl-nodelay"]["max_alt_err_m"]
        for name, r in cfgs.items():
            r["alt_err_reduction_vs_nodelay"] = base / r["max_alt_err_m"] if r["max_alt_err_m"] > 0 else None
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_r2(out, out / "r2.png", summary)
    return summary


def print_r2(summary: dict, out: Path) -> None:
    n, L = summary.get("steps", 10), summary.get("step_m", 3.0)
    print(f"\nR2: {n} {L:g} m sideways steps, FL with and without the thrust delay model")
    for plant, cfgs in summary["results"].items():
        lag = summary["plant_lag_1_s"][plant]
        what = (f"thrust lag tau = {lag:g} 1/s" if plant == "ideal"
                else f"rotor speed lag ~{lag:g} 1/s, saturating mixer")
        print(f"{plant} plant ({what}):")
        print(f"  {'config':<11} {'max alt err mm':>15} {'rms alt err mm':>15} {'settling s':>11} {'vs nodelay':>11}")
        for name, r in cfgs.items():
            st = f"{r['median_settling_s']:.2f}" if r["median_settling_s"] is not None else "-"
            red = r["alt_err_reduction_vs_nodelay"]
            print(f"  {name:<11} {r['max_alt_err_m'] * 1000:15.2f} {r['rms_alt_err_m'] * 1000:15.2f} "
                  f"{st:>11} {red:10.1f}x")
    print("  max / rms alt err: the altitude error over each step's window (mm), the largest of all steps / "
          "the RMS over all\n"
          "  settling s: the median over the steps of the time from a step until the vehicle stays\n"
          "    within 2 % of the step length of the new target\n"
          "  vs nodelay: fl-nodelay's max alt err divided by this row's (how many times smaller)")
    print(f"files: {out}/ (summary.json, r2.png, and a run folder per plant and configuration, "
          f"each with its flight.png unless --no-plots)")


def plot_r2(out: Path, png: Path, summary: dict) -> None:
    from tools.mplagg import pyplot
    plt = pyplot()

    plants = list(summary["results"])
    names = [n for n, _ in R2_CONFIGS]
    fig, axs = plt.subplots(len(plants), len(names), figsize=(14, 3.2 * len(plants)),
                            constrained_layout=True, squeeze=False, sharey="row")
    for i, plant in enumerate(plants):
        for j, name in enumerate(names):
            ax = axs[i, j]
            run = out / plant / name
            tr = load_truth(run / "vehicle.tlog")
            cfg = load_config(run / "config.yaml")
            tj = cfg.trajectory
            for k in range(tj.count):
                t0 = tj.at + k * tj.period
                win = (tr.t >= t0) & (tr.t < t0 + tj.period)
                ax.plot(tr.p_w[win, 1], tr.p_w[win, 2] * 1000, lw=0.8, color="tab:green", alpha=0.7)
            r = summary["results"][plant][name]
            ax.set_title(f"{plant}: {name}  (max {r['max_alt_err_m'] * 1000:.1f} mm)", fontsize=9)
            ax.set_xlabel("y (m)")
            ax.grid(alpha=0.3)
        axs[i, 0].set_ylabel("z (mm)")
    fig.suptitle("R2: side view of ten 3 m sideways steps, all overlaid (cf. the paper's Fig. 3)")
    fig.savefig(png, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------ link sweep ---
SWEEP_LATENCY_MS = (0.0, 10.0, 25.0, 50.0, 100.0)
SWEEP_LOSS = (0.0, 0.1, 0.3, 0.5)


def run_link_sweep(out: Path, overrides: dict, latencies=SWEEP_LATENCY_MS, losses=SWEEP_LOSS,
                   clock: str = "lockstep", backend=None, plots: bool = False) -> dict:
    """Two flights over a grid of one-way latency (both directions) and loss
    (both directions): the R1 step, and a hover in the steady fan wind with the
    L1 estimate compensating (``wind_hover``). A cell breaks down when the
    failsafe trips, the vehicle ends more than 0.1 m from its target, or (the
    step) leaves the line by more than 0.1 m."""
    jobs = [(sc, lat, loss) for sc in ("r1_step", "wind_hover") for lat in latencies for loss in losses]
    chains = []
    for sc, lat, loss in jobs:
        over = merge_overrides(overrides, {"link": {"uplink_latency_ms": lat, "downlink_latency_ms": lat,
                                           "uplink": {"loss": loss}, "downlink": {"loss": loss}}})
        chains.append([experiment_point("link-sweep", sc, f"{sc}/lat{lat:g}ms-loss{round(loss * 100)}",
                                        {"scenario": sc, "latency_ms": lat, "loss": loss}, over, clock)])
    run_experiment(out, "link-sweep", {"overrides": overrides, "latencies": list(latencies),
                                       "losses": list(losses), "clock": clock}, chains, backend, plots=plots)
    cells = []
    for sc, lat, loss in jobs:
        name = f"{sc}/lat{lat:g}ms-loss{round(loss * 100)}"
        s = json.loads((out / name / "summary.json").read_text())
        f = s["figures"]
        v = s["run"]["vehicle"]
        failsafe = v["counters"].get("failsafe_entries", v["counters"]["mode_changes"] - 1) > 0
        if sc == "r1_step":
            st = f["step"]
            dev = max(st["max_cross_track_m"], st["max_vertical_dev_m"])
            final = st["final_position_error_m"]
            cell = {"max_line_dev_m": dev, "overshoot_m": st["overshoot_m"]}
            why = [w for w, hit in (("failsafe", failsafe), ("ended > 0.1 m from the target", final > 0.1),
                                    ("left the line by > 0.1 m", dev > 0.1)) if hit]
        else:
            tr = load_truth(out / name / "vehicle.tlog")
            cfg = load_config(out / name / "config.yaml")
            err = np.linalg.norm(tr.p_w - np.asarray(cfg.trajectory.start[:3]), axis=1)
            final = float(err[-1])
            cell = {"rms_error_m": float(np.sqrt(np.mean(err ** 2))), "max_error_m": float(err.max())}
            why = [w for w, hit in (("failsafe", failsafe),
                                    ("ended > 0.1 m from the hover point", final > 0.1)) if hit]
        cells.append({"scenario": sc, "latency_ms": lat, "loss": loss, **cell, "final_position_error_m": final,
                      "failsafe": failsafe, "broke_down": bool(why), "broke_down_because": why, "run": name})
    summary = {"experiment": "link-sweep", "clock": clock, "cells": cells}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_link_sweep(summary, out / "link_sweep.png", latencies, losses)
    return summary


def print_link_sweep(summary: dict, out: Path) -> None:
    cells = summary["cells"]
    losses = sorted({c["loss"] for c in cells})
    lats = sorted({c["latency_ms"] for c in cells})
    for sc, what, fmt, legend in (
            ("r1_step", "R1 step: max deviation from the line / final position error (mm)",
             lambda c: f"{c['max_line_dev_m'] * 1000:.1f}/{c['final_position_error_m'] * 1000:.1f}",
             ["max deviation: the largest distance from the straight start-target line, horizontal or "
              "vertical",
              "final: the distance from the target at the end of the flight",
              "x: broke down: the failsafe engaged (no valid command for command_hold_s), or the vehicle "
              "ended",
              "   more than 0.1 m from its target, or it left the straight line by more than 0.1 m"]),
            ("wind_hover", "hover in steady wind, L1 compensating: rms / final position error (mm)",
             lambda c: f"{c['rms_error_m'] * 1000:.0f}/{c['final_position_error_m'] * 1000:.0f}",
             ["rms: the RMS distance from the hover point over the flight; final: the distance at its end",
              "x: broke down: the failsafe engaged (no valid command for command_hold_s), or the vehicle "
              "ended", "   more than 0.1 m from the hover point"])):
        print(f"\nlink sweep, {what}; latency and loss each way (x: broke down)")
        print(f"{'latency':>9} " + " ".join(f"{'loss ' + format(l * 100, 'g') + '%':>16}" for l in losses))
        for lat in lats:
            row = []
            for l in losses:
                c = next(c for c in cells if c["scenario"] == sc and c["latency_ms"] == lat and c["loss"] == l)
                row.append(f"{fmt(c) + (' x' if c['broke_down'] else ''):>16}")
            print(f"{lat:>7g}ms " + " ".join(row))
        for line in legend + ["latency: one way, in each direction; loss: the chance each packet is lost, "
                              "in each direction"]:
            print(f"  {line}")
    print(f"files: {out}/ (summary.json, link_sweep.png, and a run folder per cell, each with its flight.png "
          f"unless --no-plots)")


def plot_link_sweep(summary: dict, png: Path, latencies, losses) -> None:
    from tools.mplagg import pyplot
    plt = pyplot()
    from matplotlib.colors import LogNorm

    cells = summary["cells"]
    panels = (("r1_step", "max_line_dev_m", "R1 step: max deviation from the line (m)"),
              ("r1_step", "final_position_error_m", "R1 step: final position error (m)"),
              ("wind_hover", "rms_error_m", "hover in wind: rms error (m)"),
              ("wind_hover", "final_position_error_m", "hover in wind: final position error (m)"))
    fig, axs = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    for ax, (sc, key, label) in zip(axs.ravel(), panels):
        def cell(lat, l):
            return next(c for c in cells if c["scenario"] == sc and c["latency_ms"] == lat and c["loss"] == l)
        grid = np.array([[cell(lat, l)[key] for l in losses] for lat in latencies])
        im = ax.imshow(np.maximum(grid, 1e-4), origin="lower", aspect="auto", norm=LogNorm(), cmap="viridis")
        fig.colorbar(im, ax=ax, label=label)
        for i, lat in enumerate(latencies):
            for j, l in enumerate(losses):
                if cell(lat, l)["broke_down"]:
                    ax.text(j, i, "x", ha="center", va="center", color="red", fontsize=16)
        ax.set_xticks(range(len(losses)), [f"{l * 100:g}%" for l in losses])
        ax.set_yticks(range(len(latencies)), [f"{lat:g}" for lat in latencies])
        ax.set_xlabel("loss, each way")
        ax.set_ylabel("latency each way (ms)")
    fig.suptitle("link sweep: the table's figures under latency and loss\n(x: broke down: failsafe, "
                 "or ended > 0.1 m from the target, or the step left the line by > 0.1 m)")
    fig.savefig(png, dpi=110)
    plt.close(fig)
