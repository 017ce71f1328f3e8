"""The paper's R3: learning the acceleration error online and flying through
the wind. ``quadfl experiment r3-weave`` and ``r3-yaw`` fly every strategy,
``--trials`` two-process runs each, per seed, the learned model carried from
trial to trial through its saved state, into ``OUT/seed<S>/<strategy>/trial<k>/``;
``r3-sweep`` flies the ratios against turbulence and the L1 bandwidth.
Figures and tables from ``SIM_TRUTH`` and the ground's logs."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from configs.schema import load_config, merge_overrides
from tools.report import disturbance_series, load_truth, moving_error, segment_errors, yaw_window
from tools.sweep import experiment_point, run_experiment

WEAVE_STRATEGIES = ("fl", "fl+l1", "pd+issgpr", "fl+issgpr", "fl+issgpr+l1")
YAW_STRATEGIES = ("fl", "fl+l1", "fl+issgpr-nodyn", "fl+issgpr", "fl+issgpr+l1")
HYBRID = "fl+issgpr+l1"                 # beyond the paper: the learned model with L1 on its residual
# the paper's colours (Figs. 7-9: adaptive blue, second strategy orange, proposed green)
COLOURS = {"fl+l1": "tab:blue", "pd+issgpr": "tab:orange", "fl+issgpr-nodyn": "tab:orange",
           "fl+issgpr": "tab:green", "fl": "tab:gray", "fl+issgpr+l1": "tab:purple"}
SCENARIOS = {"weave": "r3_weave", "yaw": "r3_yaw"}


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------- metrics ---

def weave_metrics(run: Path) -> dict:
    """Position error of a weave run against the reference on the truth's
    times: the mean from the entry on and per whole circuit (the weave's
    segments after its hover: ``tools.report.segment_errors``, ``moving_error``)."""
    cfg = load_config(run / "config.yaml")
    tr = load_truth(run / "vehicle.tlog")
    err, _, segs = segment_errors(tr, cfg.trajectory)
    on, per = moving_error(err, segs)
    return {"mean_error_m": float(err[on].mean()), "per_circuit_m": per,
            "t": tr.t[on].tolist()[::10], "error_m": err[on].tolist()[::10]}


def yaw_metrics(run: Path) -> dict:
    """Speed while yawing in place (from the start of the yaw ramp to its end)."""
    cfg = load_config(run / "config.yaml")
    tr = load_truth(run / "vehicle.tlog")
    tj = cfg.trajectory
    on = yaw_window(tr, tj)
    speed = np.linalg.norm(tr.v_w, axis=1)
    pos = np.linalg.norm(tr.p_w - np.asarray(tj.start[:3]), axis=1)
    return {"mean_speed_m_s": float(speed[on].mean()), "mean_position_error_m": float(pos[on].mean()),
            "t": tr.t[on].tolist()[::10], "speed_m_s": speed[on].tolist()[::10]}


# ---------------------------------------------------------- experiment ---

def r3_chains(kind: str, rel: str, strategies, seeds, trials: int, overrides: dict, clock: str = "lockstep",
              name: str | None = None, values: dict | None = None) -> list:
    """One chain per seed and strategy: its trials in order, into
    ``REL/seed<S>/<strategy>/trial<k>/``. Trial ``k`` starts from the model
    trial ``k - 1`` saved in its own folder (trial 1 from an empty one), so a
    resumed chain starts from the last complete trial's model."""
    chains = []
    for seed in seeds:
        for strat in strategies:
            folder = f"{rel}/seed{seed}/{strat}" if rel else f"seed{seed}/{strat}"
            chain = []
            for k in range(1, trials + 1):
                over = merge_overrides(overrides, {"strategy": strat, "seed": seed * 1000 + k})
                paths = {"learner.state_out": f"{folder}/trial{k}/model.npz"}
                if k > 1:
                    paths["learner.state_in"] = f"{folder}/trial{k - 1}/model.npz"
                else:
                    over = merge_overrides(over, {"learner": {"state_in": None}})
                chain.append(experiment_point(name or f"r3-{kind}", SCENARIOS[kind], f"{folder}/trial{k}",
                                              {**(values or {}), "kind": kind, "seed": seed, "strategy": strat,
                                               "trial": k}, over, clock, paths))
            chains.append(chain)
    return chains


def collect_r3(kind: str, out: Path, strategies, seeds, trials: int, overrides: dict, clock: str) -> dict:
    """The summary of R3 flights already in ``out`` (``r3_chains``' folders)."""
    metric = weave_metrics if kind == "weave" else yaw_metrics
    res: dict = {}
    for seed in seeds:
        for strat in strategies:
            folder = out / f"seed{seed}" / strat
            res.setdefault(f"seed{seed}", {})[strat] = [metric(folder / f"trial{k}") for k in range(1, trials + 1)]
    summary = summarize_r3(kind, res, trials)
    summary["config"] = {"seeds": list(seeds), "trials": trials, "overrides": overrides, "clock": clock}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def run_r3(kind: str, out: Path, strategies, seeds, trials: int, overrides: dict,
           clock: str = "lockstep", progress: bool = True, backend=None, plots: bool = False) -> dict:
    chains = r3_chains(kind, "", strategies, seeds, trials, overrides, clock)
    run_experiment(out, f"r3-{kind}", {"strategies": list(strategies), "seeds": list(seeds), "trials": trials,
                                       "overrides": overrides, "clock": clock}, chains, backend, progress=progress,
                   plots=plots)
    return collect_r3(kind, out, strategies, seeds, trials, overrides, clock)


def _key(kind):
    return "mean_error_m" if kind == "weave" else "mean_speed_m_s"


def settled_after(rows: list) -> int | None:
    """How many circuits the learner needs before every later circuit's mean
    error lies inside the band of the converged trials (2 on): the first
    circuit index ``k`` (counted over all trials) from which no circuit exceeds
    the largest per-circuit error of trials 2 on. ``2`` reads "settled within
    two circuits". ``None`` without a whole circuit in trial 1."""
    first = rows[0]["per_circuit_m"]
    band = [c for r in rows[1:] for c in r["per_circuit_m"]]
    if not first or not band:
        return None
    hi = max(band)
    k = len(first)
    while k > 0 and first[k - 1] <= hi:
        k -= 1
    return k


def summarize_r3(kind: str, res: dict, trials: int) -> dict:
    """Per seed: each strategy's figure per trial, its ``score`` (the mean of
    trials 2 on, the ``converged`` figure; with one trial, trial 1's figure,
    which is not converged: there is then no ``converged`` key) and the ratio
    against fl+l1 of the scores."""
    key = _key(kind)
    out: dict = {"experiment": f"r3-{kind}", "metric": key, "per_seed": {}, "trials": res}
    for seed, strats in res.items():
        n = min(len(rows) for rows in strats.values())
        score = {s: float(np.mean([r[key] for r in rows[1:]] if n > 1 else [rows[0][key]]))
                 for s, rows in strats.items()}
        of = f"trials 2-{n}" if n > 2 else ("trial 2" if n == 2 else "trial 1 only, not converged")
        d = {"score": score, "score_of": of,
             "per_trial": {s: [r[key] for r in rows] for s, rows in strats.items()}}
        if n > 1:
            d["converged"] = score
        if "fl+l1" in score and "fl+issgpr" in score:
            d["reduction_vs_l1"] = 1.0 - score["fl+issgpr"] / score["fl+l1"]
        if "fl+l1" in score and HYBRID in score:
            d["hybrid_reduction_vs_l1"] = 1.0 - score[HYBRID] / score["fl+l1"]
            if "fl+issgpr" in score:
                d["hybrid_reduction_vs_issgpr"] = 1.0 - score[HYBRID] / score["fl+issgpr"]
                d["hybrid_better_than_both"] = bool(score[HYBRID] < min(score["fl+l1"], score["fl+issgpr"]))
        if kind == "weave":
            d["per_circuit"] = {s: [c for r in rows for c in r["per_circuit_m"]] for s, rows in strats.items()}
            d["settled_after_circuits"] = {s: settled_after(rows) for s, rows in strats.items()
                                           if "issgpr" in s and len(rows) > 1}
        if kind == "yaw" and {"fl+issgpr", "fl+issgpr-nodyn", "fl+l1"} <= score.keys():
            d["ordering_holds"] = bool(score["fl+issgpr"] < score["fl+issgpr-nodyn"] < score["fl+l1"])
        out["per_seed"][seed] = d
    return out


def _lower(r: float) -> str:
    """A reduction as words: ``41.4 % lower`` or ``41.4 % higher``."""
    return f"{abs(r) * 100:.1f} % {'lower' if r >= 0 else 'higher'}"


def print_r3(summary: dict, out: Path) -> None:
    kind = summary["experiment"]
    unit = "mean position error (mm)" if kind == "r3-weave" else "mean speed (mm/s)"
    first = next(iter(summary["per_seed"].values()), {})
    n = len(next(iter(first.get("per_trial", {}).values()), []))
    head = ("converged = mean of trials 2 on" if n > 1
            else "one trial: nothing converged, the figures are trial 1's")
    print(f"\n{kind}: {unit}, per trial; {head}")
    for seed, d in summary["per_seed"].items():
        print(f"{seed}:")
        print(f"  {'strategy':<16} " + "  ".join(f"{'trial ' + str(k + 1):>7}" for k in range(n))
              + ("   converged" if "converged" in d else ""))
        for s, vals in d["per_trial"].items():
            trial_txt = "  ".join(f"{v * 1000:7.1f}" for v in vals)
            conv = f"   {d['converged'][s] * 1000:9.1f}" if "converged" in d else ""
            print(f"  {s:<16} {trial_txt}{conv}")
        if "reduction_vs_l1" in d:
            print(f"  fl+issgpr vs fl+l1 over {d['score_of']}: {_lower(d['reduction_vs_l1'])}")
        if "hybrid_reduction_vs_l1" in d:
            print(f"  {HYBRID} vs fl+l1 over {d['score_of']}: {_lower(d['hybrid_reduction_vs_l1'])}")
        if "hybrid_reduction_vs_issgpr" in d:
            print(f"  {HYBRID} vs fl+issgpr over {d['score_of']}: {_lower(d['hybrid_reduction_vs_issgpr'])}; "
                  f"better than both: {'yes' if d['hybrid_better_than_both'] else 'no'}")
        for s, k in d.get("settled_after_circuits", {}).items():
            print(f"  {s}: per-circuit error inside the converged trials' band after {k} circuit(s)")
        if "ordering_holds" in d:
            print(f"  fl+issgpr < fl+issgpr-nodyn < fl+l1: {'holds' if d['ordering_holds'] else 'does not hold'}")
    if kind == "r3-weave":
        print("  trial k: the strategy's mean distance from the weave reference over trial k, from the entry "
              "on (mm);\n  each trial starts from the model the previous one saved")
    else:
        print("  trial k: the strategy's mean speed while yawing in place over trial k, from the start "
              "of the yaw ramp\n  to its end (mm/s; the reference holds still, so any speed is the wind's "
              "push not compensated)")
    if n > 1:
        print("  converged: the mean of trials 2 on (trial 1 learns from an empty model)")
    print(f"files: {out}/ (summary.json, figures, seed<S>/<strategy>/trial<k>/, each with its flight.png unless --no-plots)")


# -------------------------------------------------------------- figures ---

def _finish(fig, ax, xlabel: str, ylabel: str, title: str, path: Path) -> Path:
    """Label, legend and grid one single-axis figure, write it to ``path``, close it."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_r3(out: Path, summary: dict) -> list[Path]:
    """The R3 figures of the first seed. Trials 2 on are the converged ones
    and the time plots show them; with one trial they show trial 1, and say so."""
    import warnings

    from tools.mplagg import pyplot
    pyplot()                                     # the Agg backend, imported quietly
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # no library warning reaches the terminal
        return _plot_r3(out, summary)


def _plot_r3(out: Path, summary: dict) -> list[Path]:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    kind = summary["experiment"]
    pngs = []
    seed = next(iter(summary["per_seed"]))
    trials = summary["trials"][seed]
    strategies = list(trials)
    n = min(len(rows) for rows in trials.values())
    k0 = 1 if n > 1 else 0                       # the first trial shown
    shown = "trials 2 and on" if n > 1 else "trial 1 (the only one: learning from an empty model)"
    if kind == "r3-weave":
        fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
        for s in strategies:
            t_off = 0.0
            for k, r in enumerate(trials[s]):
                t = np.asarray(r["t"])
                if k < k0 or not t.size:
                    continue
                e = np.convolve(r["error_m"], np.ones(25) / 25, mode="same")
                ax.plot(t - t[0] + t_off, e, color=COLOURS[s], label=s if k == k0 else None)
                t_off += t[-1] - t[0]
        pngs.append(_finish(fig, ax, f"time over {shown} (s)", "position error (m, smoothed)",
                            f"R3 weave, {seed}: position error (cf. the paper's Fig. 7)", out / "weave_error.png"))
        fig, ax = plt.subplots(figsize=(8, 4), constrained_layout=True)
        for s in strategies:
            pc = summary["per_seed"][seed]["per_circuit"][s]
            ax.plot(range(1, len(pc) + 1), np.asarray(pc) * 1000, "o-", color=COLOURS[s], label=s)
        n_circ = max((len(summary["per_seed"][seed]["per_circuit"][s]) for s in strategies), default=0)
        ax.set_xlim(0.5, max(n_circ, 1) + 0.5)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        pngs.append(_finish(fig, ax, "circuit (counted over the trials in order)",
                            "mean position error (mm)",
                            f"R3 weave, {seed}: mean error per circuit (cf. Fig. 8)", out / "weave_per_circuit.png"))
    else:
        fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
        for s in strategies:
            for k, r in enumerate(trials[s]):
                if k >= k0 and r["t"]:
                    sp = np.convolve(r["speed_m_s"], np.ones(25) / 25, mode="same")
                    ax.plot(r["t"], sp, color=COLOURS[s], alpha=0.8, label=s if k == k0 else None)
        pngs.append(_finish(fig, ax, "t (s)", "speed (m/s, smoothed)",
                            f"R3 yaw in place, {seed}: speed, {shown} overlaid (cf. the paper's Fig. 9)",
                            out / "yaw_speed.png"))
    # measured disturbance vs the learned prediction vs the L1 estimate (x, last trial)
    last = n
    fig, axs = plt.subplots(2, 1, figsize=(10, 5.5), constrained_layout=True, sharex=True)
    for ax, axis, name in ((axs[0], 1, "x"), (axs[1], 2, "y")):
        for s, colour, label in (("fl+issgpr", "tab:orange", "learned model (fl+issgpr)"),
                                 ("fl+l1", "tab:green", "L1 estimate (fl+l1)"),
                                 (HYBRID, "tab:purple", f"learned + residual L1 ({HYBRID})")):
            if s not in trials:
                continue
            ds = disturbance_series(out / seed / s / f"trial{last}")
            if s == "fl+issgpr":
                m = ds["measured"]
                ax.plot(m[:, 0], m[:, axis], color="k", lw=0.5, alpha=0.6, label="measured (fl+issgpr flight)")
            fe = ds["f_e"]
            ax.plot(fe[:, 0], fe[:, axis], color=colour, label=label)
        ax.set_ylabel(f"f_e {name} (m/s^2)")
        ax.grid(alpha=0.3)
    if axs[0].get_legend_handles_labels()[0]:
        axs[0].legend(fontsize=8)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"{kind}, {seed}, trial {last}: acceleration disturbance (cf. the paper's Fig. 10)")
    pngs.append(out / ("weave_disturbance.png" if kind == "r3-weave" else "yaw_disturbance.png"))
    fig.savefig(pngs[-1], dpi=110)
    plt.close(fig)
    return pngs


# ---------------------------------------------------------------- sweep ---

# what r3-sweep can sweep: the key, the strategies flown at every value, those
# flown once (at the first value: the swept key does not touch them) as references
SWEEPS = {
    "turbulence": (("wind", "turbulence"), ("fl+l1", "fl+issgpr"), ()),
    "l1": (("l1", "omega_c"), ("fl+l1",), ("fl+issgpr",)),
    "residual-l1": (("l1", "residual_omega_c"), (HYBRID,), ("fl+l1", "fl+issgpr")),
}


def run_sweep(out: Path, what: str, values, seeds, trials: int, overrides: dict,
              clock: str = "lockstep", backend=None, plots: bool = False) -> dict:
    """The R3 ratios (weave error, yaw speed: ``1 - strategy / fl+l1``,
    converged, each strategy's figure the mean over ``seeds``) against one key
    (``SWEEPS``): turbulence intensity, the L1 bandwidth (``fl+l1`` at each
    value, the learner once: it does not depend on it) or the residual L1's
    bandwidth (``fl+issgpr+l1`` at each value, ``fl+l1`` and ``fl+issgpr``
    once). Every value's chains fly in one run of the engine."""
    seeds = [seeds] if isinstance(seeds, int) else list(seeds)
    (section, key), every, once = SWEEPS[what]
    plan = []                                    # (value, kind, strategies, overrides)
    for i, v in enumerate(values):
        over = merge_overrides(overrides, {section: {key: v}})
        for kind in ("weave", "yaw"):
            plan.append((v, kind, every + (once if i == 0 else ()), over))
    chains = [c for v, kind, strategies, over in plan
              for c in r3_chains(kind, f"{what}-{v:g}/{kind}", strategies, seeds, trials, over, clock,
                                 name="r3-sweep", values={what: v})]
    _say(f"r3-sweep {what}: {len(values)} values, {sum(len(c) for c in chains)} flights")
    run_experiment(out, "r3-sweep", {"what": what, "values": list(values), "seeds": seeds, "trials": trials,
                                     "overrides": overrides, "clock": clock}, chains, backend, plots=plots)
    rows = []
    first: dict = {}                             # kind -> the once-flown strategies' figures per seed
    for v in values:
        row: dict = {"value": v}
        for pv, kind, strategies, over in plan:
            if pv != v:
                continue
            s = collect_r3(kind, out / f"{what}-{v:g}" / kind, strategies, seeds, trials, over, clock)
            conv = {st: [s["per_seed"][f"seed{sd}"]["score"][st] for sd in seeds] for st in strategies}
            for st in once:                      # the first value's figures serve them all
                conv[st] = first.setdefault(kind, {}).setdefault(st, conv.get(st))
            mean = {st: float(np.mean(x)) for st, x in conv.items()}
            r = {**mean, "per_seed": {f"seed{sd}": {st: conv[st][i] for st in conv} for i, sd in enumerate(seeds)}}
            for name, st, ref in (("reduction_vs_l1", "fl+issgpr", "fl+l1"),
                                  ("hybrid_reduction_vs_l1", HYBRID, "fl+l1"),
                                  ("hybrid_reduction_vs_issgpr", HYBRID, "fl+issgpr")):
                if st in mean and ref in mean:
                    r[name] = 1.0 - mean[st] / mean[ref]
                    for sd, d in r["per_seed"].items():
                        d[name] = 1.0 - d[st] / d[ref]
            row[kind] = r
        rows.append(row)
    summary = {"experiment": "r3-sweep", "what": what, "key": f"{section}.{key}", "seeds": seeds,
               "trials": trials, "rows": rows,
               "score_of": "trials 2 on, converged" if trials > 1 else "trial 1 only, not converged"}
    (out / f"sweep_{what}.json").write_text(json.dumps(summary, indent=1))
    plot_sweep(out, summary)
    return summary


# issue 4's bars (the paper reports about 40 % and 50 % on hardware)
CLAIMS = {"weave": 0.25, "yaw": 0.30}


def plot_sweep(out: Path, summary: dict) -> Path:
    """``sweep_<what>.png``: the ratios against the swept value for both
    kinds, the issue's bars dashed, the default configuration's value dotted."""
    from tools.mplagg import pyplot
    plt = pyplot()
    what, rows = summary["what"], summary["rows"]
    section, key = SWEEPS[what][0]
    cfg = load_config("r3_weave")
    scale = 100 if what == "turbulence" else 1
    default = getattr(getattr(cfg, section), key) * scale
    xlabel = {"turbulence": "turbulence (% of local mean wind)", "l1": "L1 bandwidth omega_c (rad/s)",
              "residual-l1": "residual L1 bandwidth l1.residual_omega_c (rad/s)"}[what]
    lines = [(name, lab, colour) for name, lab, colour in
             (("reduction_vs_l1", "fl+issgpr vs fl+l1", "tab:green"),
              ("hybrid_reduction_vs_l1", f"{HYBRID} vs fl+l1", "tab:purple"),
              ("hybrid_reduction_vs_issgpr", f"{HYBRID} vs fl+issgpr", "tab:brown"))
             if name in rows[0]["weave"]]
    fig, axs = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    x = [r["value"] * scale for r in rows]
    for ax, kind, lab in ((axs[0], "weave", "weave: error"), (axs[1], "yaw", "yaw: speed")):
        for name, label, colour in lines:
            ax.plot(x, [r[kind][name] * 100 for r in rows], "o-", color=colour, label=f"{label} (mean of seeds)")
            if len(summary["seeds"]) > 1:
                for sd in rows[0][kind]["per_seed"]:
                    ax.plot(x, [r[kind]["per_seed"][sd][name] * 100 for r in rows], ".", color=colour, alpha=0.5)
        ax.axhline(0, color="k", lw=0.8)
        ax.axhline(CLAIMS[kind] * 100, color="tab:red", ls="--", lw=1, label=f"issue's bar ({CLAIMS[kind]:.0%})")
        ax.axvline(default, color="tab:gray", ls=":", lw=1, label="default configuration")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{lab}: how much lower (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    seeds = ", ".join(str(v) for v in summary["seeds"])
    fig.suptitle(f"R3 sweep over {summary.get('key', what)} (seeds {seeds}; dots: each seed)")
    path = out / f"sweep_{what}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def print_sweep(s: dict, out: Path) -> None:
    seeds = ", ".join(str(x) for x in s["seeds"])
    of = ("converged figures (trials 2 on)" if s["trials"] > 1
          else "trial 1 figures (one trial: not converged)")
    print(f"\nr3-sweep over {s.get('key', s['what'])} (seeds {seeds}: the mean of their {of}; "
          f"{s['trials']} trial(s))")
    hybrid = HYBRID in s["rows"][0]["weave"]
    cols = [("fl+l1", "l1"), ("fl+issgpr", "ml")] + ([(HYBRID, "hyb")] if hybrid else [])
    cuts = [("reduction_vs_l1", "ml cut")] + ([("hybrid_reduction_vs_l1", "hyb cut"),
                                               ("hybrid_reduction_vs_issgpr", "hyb/ml")] if hybrid else [])
    head = f"{'value':>8}"
    for kind in ("weave", "yaw"):
        head += "".join(f" {kind + ' ' + short:>12}" for _, short in cols)
        head += "".join(f" {kind[0] + ' ' + short:>10}" for _, short in cuts)
    print(head)
    for r in s["rows"]:
        line = f"{r['value']:>8g}"
        for kind in ("weave", "yaw"):
            line += "".join(f" {r[kind][st] * 1000:12.1f}" for st, _ in cols)
            line += "".join(f" {r[kind][c] * 100:9.1f}%" for c, _ in cuts)
        print(line)
        if len(s["seeds"]) > 1:
            main = cuts[-2][0] if hybrid else "reduction_vs_l1"
            per = "  ".join(f"{sd}: weave {r['weave']['per_seed'][sd][main] * 100:.1f} %, "
                            f"yaw {r['yaw']['per_seed'][sd][main] * 100:.1f} %" for sd in r["weave"]["per_seed"])
            print(f"{'':>8}   per seed, {'hyb' if hybrid else 'ml'} cut: {per}")
    print(f"  value: the value of {s.get('key', s['what'])} flown\n"
          "  weave l1 / ml" + (" / hyb" if hybrid else "") + ": fl+l1's / fl+issgpr's"
          + (f" / {HYBRID}'s" if hybrid else "") + " mean position error on the weave (mm)\n"
          "  yaw ...: their mean speed while yawing in place (mm/s)\n"
          "  ml cut: 1 - ml / l1, how much lower fl+issgpr's figure is than fl+l1's (negative: higher)"
          + ("\n  hyb cut: 1 - hyb / l1; hyb/ml: 1 - hyb / ml" if hybrid else ""))
    print(f"files: {out}/sweep_{s['what']}.json, sweep_{s['what']}.png")


# ------------------------------------------------------------------ map ---
# issue 16's regime map: the weave cut against fl+l1, over the turbulence's
# intensity and its correlation time, the L1 bandwidths fixed at their defaults
MAP_TURBULENCE = (0.05, 0.10, 0.15, 0.20, 0.30)
MAP_CORRELATION_S = (0.05, 0.2, 0.5)
MAP_STRATEGIES = ("fl+l1", "fl+issgpr", HYBRID)
MAP_CONTOURS = (0.25, 0.40)                   # the issue's bar and the paper's figure on the weave


def map_cells(turbulence=MAP_TURBULENCE, correlation_s=MAP_CORRELATION_S) -> list[dict]:
    """The map's cells: every (intensity, correlation time), then one with no
    turbulence at all (``wind.turbulence`` and ``wind.turbulence_floor`` 0:
    the correlation time plays no part there)."""
    cells = [{"turbulence": tb, "correlation_time": T, "folder": f"turb{tb * 100:g}-T{T:g}",
              "wind": {"turbulence": tb, "correlation_time": T}} for tb in turbulence for T in correlation_s]
    cells.append({"turbulence": 0.0, "correlation_time": None, "folder": "no-turbulence",
                  "wind": {"turbulence": 0.0, "turbulence_floor": 0.0}})
    return cells


def run_map(out: Path, seeds, trials: int, overrides: dict, clock: str = "lockstep", backend=None,
            turbulence=MAP_TURBULENCE, correlation_s=MAP_CORRELATION_S, plots: bool = False) -> dict:
    """``quadfl experiment r3-map``: the weave, ``MAP_STRATEGIES``, ``trials``
    each, in every cell of :func:`map_cells`: the first seed everywhere, every
    seed at the default cell (the scenario's own turbulence and correlation
    time). Resumable (the sweep engine): the same command again flies only
    what is missing."""
    seeds = list(seeds)
    cfg = load_config("r3_weave", overrides)
    default = (cfg.wind.turbulence, cfg.wind.correlation_time)
    cells = map_cells(turbulence, correlation_s)
    chains = []
    for c in cells:
        c["default"] = (c["turbulence"], c["correlation_time"]) == default
        c["seeds"] = seeds if c["default"] else seeds[:1]
        over = merge_overrides(overrides, {"wind": c["wind"]})
        c["overrides"] = over
        chains += r3_chains("weave", c["folder"], MAP_STRATEGIES, c["seeds"], trials, over, clock, name="r3-map",
                            values={"turbulence": c["turbulence"], "correlation_time": c["correlation_time"]})
    _say(f"r3-map: {len(cells)} cells, {sum(len(ch) for ch in chains)} flights")
    run_experiment(out, "r3-map", {"seeds": seeds, "trials": trials, "overrides": overrides, "clock": clock,
                                   "turbulence": list(turbulence), "correlation_s": list(correlation_s)},
                   chains, backend, plots=plots)
    rows = []
    for c in cells:
        s = collect_r3("weave", out / c["folder"], MAP_STRATEGIES, c["seeds"], trials, c["overrides"], clock)
        per = {sd: d["score"] for sd, d in s["per_seed"].items()}
        mean = {st: float(np.mean([p[st] for p in per.values()])) for st in MAP_STRATEGIES}
        best = min(mean["fl+l1"], mean["fl+issgpr"])
        rows.append({"turbulence": c["turbulence"], "correlation_time": c["correlation_time"],
                     "default": c["default"], "seeds": c["seeds"], "folder": c["folder"],
                     "mean_error_m": mean, "per_seed": per,
                     "cut_issgpr": 1.0 - mean["fl+issgpr"] / mean["fl+l1"],
                     "cut_hybrid": 1.0 - mean[HYBRID] / mean["fl+l1"],
                     "hybrid_vs_best": mean[HYBRID] / best - 1.0,
                     "best_of_two": "fl+l1" if mean["fl+l1"] <= mean["fl+issgpr"] else "fl+issgpr"})
    summary = {"experiment": "r3-map", "seeds": seeds, "trials": trials, "default": list(default),
               "l1": {"omega_c": cfg.l1.omega_c, "residual_omega_c": cfg.l1.residual_omega_c},
               "score_of": "trials 2 on, converged" if trials > 1 else "trial 1 only, not converged",
               "turbulence": list(turbulence), "correlation_s": list(correlation_s), "cells": rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot_map(out, summary)
    return summary


def print_map(s: dict, out: Path) -> None:
    print(f"\nr3-map: the weave's mean position error, {s['score_of']}; the L1 bandwidths fixed at their "
          f"defaults (omega_c {s['l1']['omega_c']:g}, residual_omega_c {s['l1']['residual_omega_c']:g} rad/s)")
    print(f"{'turbulence':>10} {'T s':>5} {'l1 mm':>8} {'ml mm':>8} {'hyb mm':>8} {'ml cut':>8} {'hyb cut':>8} "
          f"{'hyb vs best':>12}  seeds")
    for r in s["cells"]:
        m = r["mean_error_m"]
        T = "-" if r["correlation_time"] is None else f"{r['correlation_time']:g}"
        flag = "  <- default" if r["default"] else ""
        warn = "  (worse than the better by > 5 %)" if r["hybrid_vs_best"] > 0.05 else ""
        print(f"{r['turbulence'] * 100:9g}% {T:>5} {m['fl+l1'] * 1000:8.1f} {m['fl+issgpr'] * 1000:8.1f} "
              f"{m[HYBRID] * 1000:8.1f} {r['cut_issgpr'] * 100:7.1f}% {r['cut_hybrid'] * 100:7.1f}% "
              f"{r['hybrid_vs_best'] * 100:+11.1f}%  {','.join(str(x) for x in r['seeds'])}{flag}{warn}")
    worse = [r for r in s["cells"] if r["hybrid_vs_best"] > 0.05]
    print(f"  cells where {HYBRID} is worse than the better of fl+issgpr and fl+l1 by more than 5 %: {len(worse)} "
          f"of {len(s['cells'])}")
    print("  l1 / ml / hyb: fl+l1's / fl+issgpr's / fl+issgpr+l1's mean distance from the weave reference (mm)\n"
          "  ml cut, hyb cut: how much lower than fl+l1's (1 - x / l1); hyb vs best: fl+issgpr+l1 against the "
          "better of the other two\n  (negative: better); turbulence: sigma per component as a fraction of the "
          "local mean wind; T: its correlation time;\n  the last row has no turbulence at all (no floor either); "
          "seeds: the seeds flown in the cell, its figures their mean")
    print(f"files: {out}/ (summary.json, map.png, results.csv, <cell>/seed<S>/<strategy>/trial<k>/)")


def plot_map(out: Path, summary: dict) -> Path:
    """``map.png``: the weave cut against fl+l1 of fl+issgpr and of
    fl+issgpr+l1 as a pair of heat maps, intensity against correlation time,
    the 25 % and 40 % contours drawn, the default cell starred; the cell with
    no turbulence as the bottom row (the correlation time plays no part in it)."""
    import warnings

    from tools.mplagg import pyplot
    plt = pyplot()
    cols = summary["correlation_s"]
    turb = summary["turbulence"]
    cells = summary["cells"]
    none = next(r for r in cells if r["correlation_time"] is None)

    def grid(key):
        g = np.full((len(turb) + 1, len(cols)), np.nan)
        g[0, :] = none[key]
        for r in cells:
            if r["correlation_time"] is not None:
                g[turb.index(r["turbulence"]) + 1, cols.index(r["correlation_time"])] = r[key]
        return g * 100

    panels = (("cut_issgpr", "fl+issgpr"), ("cut_hybrid", HYBRID))
    grids = [grid(k) for k, _ in panels]
    lo = min(0.0, min(np.nanmin(g) for g in grids))
    hi = max(50.0, max(np.nanmax(g) for g in grids))
    fig, axs = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True, sharey=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for ax, g, (_, name) in zip(axs, grids, panels):
            im = ax.imshow(g, origin="lower", aspect="auto", cmap="RdYlGn", vmin=lo, vmax=hi)
            # contours over the turbulent rows (cell centres); the no-turbulence row is apart
            if len(turb) > 1 and len(cols) > 1:
                X, Y = np.meshgrid(np.arange(len(cols)), np.arange(1, len(turb) + 1))
                cs = ax.contour(X, Y, g[1:], levels=[c * 100 for c in MAP_CONTOURS], colors=["k", "navy"],
                                linestyles=["--", "-"], linewidths=1.5)
                ax.clabel(cs, fmt="%g %%", fontsize=8)
            ax.axhline(0.5, color="w", lw=3)
            for i in range(g.shape[0]):
                for j in range(g.shape[1]):
                    if i == 0 and j != len(cols) // 2:
                        continue
                    ax.text(j, i, f"{g[i, j]:.0f}", ha="center", va="center", fontsize=9)
            d = summary["default"]
            if d[0] in turb and d[1] in cols:
                ax.plot(cols.index(d[1]) + 0.36, turb.index(d[0]) + 1 + 0.3, marker="*", ms=14, color="k")
            ax.set_xticks(range(len(cols)), [f"{c:g}" for c in cols])
            ax.set_yticks(range(len(turb) + 1), ["none"] + [f"{t * 100:g} %" for t in turb])
            ax.set_xlabel("turbulence correlation time (s)")
            ax.set_title(f"{name}: weave error lower than fl+l1 (%)")
        axs[0].set_ylabel("turbulence intensity (sigma / local mean wind)")
        fig.colorbar(im, ax=axs, label="cut against fl+l1 (%)")
    fig.suptitle(f"R3 weave regime map ({summary['score_of']}; star: the default; contours 25 % dashed, 40 % "
                 f"solid; L1 bandwidths fixed)")
    path = out / "map.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
