"""Which training target gives the learner the most accurate model?

An offline study on recorded R3 flights, judged against the simulator's truth
and nothing else (not the closed-loop comparison with L1): for each way of
forming the training pairs ``(xi, y)`` from what the ground receives (ODOMETRY
and FL_VEHICLE_STATE), fit ISSGPR with the flight's hyper-parameters on the
first trials of a strategy folder, predict at the poses of the last trial, and
report the RMS error of that prediction against the true acceleration error
``a_true - (u z + g)`` (``a_true`` from SIM_TRUTH velocities, ``u`` the law's
thrust state, ``z`` the true body z axis).

Targets compared (``h`` the pose period, ``dT`` the pair interval):

- ``velocity``: the paper's pair with the ground's velocity estimate,
  ``y = (v_t - v_{t-dT}) / dT - mean(u z + g over [t-dT, t))``, ``xi`` at the
  interval's midpoint (what ``offboard/disturbance.py`` did first);
- ``true error`` (the floor): the same model fitted to the true error itself,
  no target noise, nothing misaligned; what any training target could at best
  give with these features and hyper-parameters;
- ``position``: the velocity estimated over the pair interval itself,
  ``v_t = (p_t - p_{t-dT}) / dT``, so that
  ``y = (p_t - 2 p_{t-dT} + p_{t-2dT}) / dT^2 - sum_k w_k (u z + g)_k``. The
  second difference of positions is exactly the average of the acceleration
  under a triangular kernel over ``[t-2dT, t]``; the weights ``w_k`` are that
  kernel on the pose samples, so the modelled acceleration is averaged the same
  way and nothing is misaligned. ``xi`` at ``t - dT``, the kernel's centre.
  Its noise is correlated with that of the input: ``-2 p_{t-dT}`` enters the
  target and the same position's noise enters ``v_{t-dT}`` (differenced from
  positions), so at small ``dT`` the fit learns a spurious slope in ``v`` (at
  0.02 s the model is worse than no model). The ``velocity`` target's noise
  ``v_t - v_{t-dT}`` is uncorrelated with its input ``(v_t + v_{t-dT}) / 2``
  (equal variances), which is why the midpoint is used.

``python -m tools.learner_targets RUN_FOLDER [--dT 0.02,0.05,0.1] [--train 1,2 --test 3]``
where ``RUN_FOLDER`` is an ``OUT/seed<S>/<strategy>`` folder of ``quadfl
experiment r3-weave`` or ``r3-yaw``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from configs.schema import load_config
from offboard.issgpr import ISSGPR, features_pv, features_pv_yaw
from tools.report import load_ground_series, load_truth


def true_error(run: Path, s: dict, g_w: np.ndarray, half: float = 0.004) -> np.ndarray:
    """``a_true - (u z + g)`` at the pose times: ``a_true`` a central difference
    of the truth velocity over ``+-half`` s, ``z`` the truth body z axis."""
    tr = load_truth(run / "vehicle.tlog")
    v = [np.interp(s["t"][:, None] + np.array([-half, half]), tr.t, tr.v_w[:, k]) for k in range(3)]
    a = np.stack([(vk[:, 1] - vk[:, 0]) / (2 * half) for vk in v], axis=1)
    q = tr.q_wb
    # body z of the truth attitude (w, x, y, z), nearest sample
    i = np.clip(np.searchsorted(tr.t, s["t"]), 0, len(tr.t) - 1)
    w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    zb = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return a - (s["u"][:, None] * zb + g_w)


def pairs(s: dict, kind: str, dT: float, g_w: np.ndarray, yaw: bool):
    """Training pairs ``(X, Y)`` of one run (module docstring), and the time
    (s) at which each pair is complete, ``T``."""
    h = float(np.median(np.diff(s["t"])))
    n = max(1, int(round(dT / h)))
    acc = s["u"][:, None] * s["z"] + g_w
    xi = (lambda p, v, psi: features_pv_yaw(p, v, psi)) if yaw else (lambda p, v, psi: features_pv(p, v))
    X, Y, T = [], [], []
    if kind == "velocity":
        for i in range(n, len(s["t"])):
            j = i - n
            y = (s["v"][i] - s["v"][j]) / (s["t"][i] - s["t"][j]) - acc[j:i].mean(axis=0)
            psi = np.arctan2(np.sin(s["psi"][i]) + np.sin(s["psi"][j]), np.cos(s["psi"][i]) + np.cos(s["psi"][j]))
            X.append(xi(0.5 * (s["p"][i] + s["p"][j]), 0.5 * (s["v"][i] + s["v"][j]), psi))
            Y.append(y)
            T.append(s["t"][i])
    elif kind == "position":
        # the second difference of a trajectory whose acceleration is held over each
        # pose period is exactly sum_m w_m acc_m over the 2n periods of [t-2dT, t),
        # w = (1/2, 3/2, ..., n-1/2, n-1/2, ..., 1/2) / n^2 (a triangle, sum 1)
        half = np.arange(n) + 0.5
        w = np.concatenate((half, half[::-1])) / (n * n)
        for i in range(2 * n, len(s["t"])):
            j, k = i - n, i - 2 * n
            Tn = 0.5 * (s["t"][i] - s["t"][k])
            y = (s["p"][i] - 2 * s["p"][j] + s["p"][k]) / (Tn * Tn) - w @ acc[k:i]
            X.append(xi(s["p"][j], s["v"][j], s["psi"][j]))
            Y.append(y)
            T.append(s["t"][i])
    else:
        raise ValueError(f"unknown target kind {kind!r}")
    return np.array(X), np.array(Y), np.array(T)


def study(folder: Path, dTs, train, test) -> list[dict]:
    runs = {k: folder / f"trial{k}" for k in (*train, test)}
    cfg = load_config(runs[test] / "config.yaml")
    L = cfg.learner
    yaw = L.features == "pv_yaw"
    scales = (L.length_scale_pv,) * 6 + ((L.length_scale_yaw,) * 2 if yaw else ())
    g_w = np.array([0.0, 0.0, -cfg.control.gravity])
    series = {k: load_ground_series(r) for k, r in runs.items()}
    st = series[test]
    f_true = true_error(runs[test], st, g_w)
    xi_test = np.array([features_pv_yaw(p, v, psi) if yaw else features_pv(p, v)
                        for p, v, psi in zip(st["p"], st["v"], st["psi"])])
    rows = [{"target": "zero (no model)", "dT": None, "rms_m_s2": float(np.sqrt((f_true ** 2).mean()))}]
    # the floor: the same model fitted to the true error itself (no target noise,
    # no misalignment): what any training target could at best give
    m = ISSGPR(L.n_features, scales, sigma_f=L.sigma_f, sigma_n=L.sigma_n, seed=L.seed)
    for k in train:
        sk = series[k]
        m.update(np.array([features_pv_yaw(p, v, psi) if yaw else features_pv(p, v)
                           for p, v, psi in zip(sk["p"], sk["v"], sk["psi"])]), true_error(runs[k], sk, g_w))
    f, _, _ = m.predict(xi_test)
    rows.append({"target": "true error", "dT": None, "rms_m_s2": float(np.sqrt(((f - f_true) ** 2).mean())),
                 "rms_axes_m_s2": np.sqrt(((f - f_true) ** 2).mean(axis=0)).round(3).tolist()})
    for kind in ("velocity", "position"):
        for dT in dTs:
            m = ISSGPR(L.n_features, scales, sigma_f=L.sigma_f, sigma_n=L.sigma_n, seed=L.seed)
            for k in train:
                X, Y, _ = pairs(series[k], kind, dT, g_w, yaw)
                m.update(X, Y)
            f, _, _ = m.predict(xi_test)
            _, Yt, _ = pairs(st, kind, dT, g_w, yaw)
            rows.append({"target": kind, "dT": dT, "rms_m_s2": float(np.sqrt(((f - f_true) ** 2).mean())),
                         "target_std_m_s2": float(np.sqrt(((Yt - Yt.mean(axis=0)) ** 2).mean()))})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.learner_targets", description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="OUT/seed<S>/<strategy> folder of an r3 experiment")
    ap.add_argument("--dT", default="0.02,0.05,0.1", help="pair intervals to compare, s (default 0.02,0.05,0.1)")
    ap.add_argument("--train", default="1,2", help="trials to fit on (default 1,2)")
    ap.add_argument("--test", type=int, default=3, help="trial to judge on (default 3)")
    a = ap.parse_args(argv)
    try:
        dTs = [float(x) for x in a.dT.split(",")]
        train = [int(x) for x in a.train.split(",")]
        for k in (*train, a.test):
            if not (a.folder / f"trial{k}" / "vehicle.tlog").exists():
                raise ValueError(f"{a.folder / f'trial{k}'}: no vehicle.tlog (not an r3 strategy folder?)")
        rows = study(a.folder, dTs, train, a.test)
    except (ValueError, OSError) as exc:
        print(f"learner_targets: {exc}", file=sys.stderr)
        return 2
    print(f"{a.folder}: fit on trials {a.train}, judged on trial {a.test} against SIM_TRUTH")
    print(f"{'target':<16} {'dT s':>6} {'model rms m/s^2':>16} {'target std m/s^2':>17}")
    for r in rows:
        dT = "" if r["dT"] is None else f"{r['dT']:.3f}"
        sd = r.get("target_std_m_s2")
        print(f"{r['target']:<16} {dT:>6} {r['rms_m_s2']:>16.3f} {'' if sd is None else f'{sd:.3f}':>17}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
