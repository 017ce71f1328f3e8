"""``python -m tools.bench_issgpr [--quick]``: what one ISSGPR sample costs.

Prints figures, never asserts them (timings depend on the machine and on what
else runs on it). For N = 50, 100, 200, 500 random frequencies (d = 6 inputs,
the paper's ``xi = (p, v)``; 3 outputs) it times, with ``timeit.repeat``, the
median over the repeats of the time per call of

* one ``update(xi, y)`` (rank-one Cholesky update plus the weight solves),
* one ``predict(xi, xi_dot, xi_ddot)`` (``f_e`` with both time derivatives),
* the two together: the ground's per-pose cost of learning and predicting,

then fits the growth exponent ``k`` of ``t ~ N^k`` (least-squares slope in
log-log), over all N and over N >= 100 (at N = 50 fixed per-call overheads of
numpy/scipy dominate, flattening the curve). The update is O(N^2) in
arithmetic, so ``k`` tends to 2 once the O(N^2) work dominates the overheads.

``number`` is chosen so that one repeat takes about ``TARGET_S``; the model is
warmed up with 200 samples first and keeps learning during the timing (a new
sample each call, so no call is a repeat of the last one). The N = 50 figure
is set against the per-sample target of issue 15, 30 us for one update and
one predict.

Then the learner's path as the ground takes it, per pose: a
``LearnedDisturbance`` with the scenario's learner settings (r3_weave: pv
features, N = 50; r3_yaw: pv_yaw) fed a synthetic flight of the scenario's
trajectory at the pose rate (100 Hz), through a known smooth acceleration
error field (thrust, attitude and body rates that fly it), timing each pose's
``train`` (the training pair, ``ISSGPR.update``) and ``predict_at`` (``f_e``
and its chained derivatives): the medians over the poses of three flights,
in-process (no messages, no law). Last, unless ``--quick``, what loading the
compiled kernels costs a fresh process: importing numba, and the first model
(which loads the kernels) with an empty cache (compiling) and with a warm one
(a cached start), each in its own interpreter (``offboard.issgpr.kernel_info``
says how many kernels the cache served).

Runs against an older offboard too (``cd OLD && python NEW/tools/bench_issgpr.py``):
what it lacks (the kernels' information) is skipped.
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

import numpy as np
import scipy

from offboard import issgpr
from offboard.issgpr import ISSGPR

SIZES = (50, 100, 200, 500)
REPEAT = 7
TARGET_S = 0.2
QUICK_REPEAT = 5
QUICK_TARGET_S = 0.05
TARGET_US = 30.0         # issue 15: one update plus one predict at N = 50
GROUND_SCENARIOS = ("r3_weave", "r3_yaw")
GROUND_FLIGHTS = 3


def _time_per_call(fn, repeat: int, target_s: float) -> float:
    """Median over ``repeat`` repeats of the time per call, ``number`` calibrated to ``target_s``."""
    number = 1
    while True:
        t = timeit.timeit(fn, number=number)
        if t >= target_s / 5 or number >= 1 << 20:
            break
        number *= 2
    number = max(1, int(number * target_s / max(t, 1e-9)))
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number


def _slope(ns, ts) -> float:
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def bench(sizes=SIZES, repeat: int = REPEAT, target_s: float = TARGET_S) -> list[dict]:
    rng = np.random.default_rng(0)
    pool = 4096
    X = rng.uniform(-2.0, 2.0, (pool, 6))
    Y = rng.standard_normal((pool, 3))
    Xd, Xdd = rng.standard_normal((pool, 6)), rng.standard_normal((pool, 6))
    rows = []
    for n in sizes:
        m = ISSGPR(n_features=n, length_scales=(1.0, 1.0, 1.0, 2.0, 2.0, 2.0), sigma_n=0.1, seed=1)
        m.update(X[:200], Y[:200])
        k = [0]

        def upd():
            i = k[0] = (k[0] + 1) % pool
            m.update(X[i], Y[i])

        def pred():
            i = k[0] = (k[0] + 1) % pool
            m.predict(X[i], Xd[i], Xdd[i])

        def both():
            i = k[0] = (k[0] + 1) % pool
            m.update(X[i], Y[i])
            m.predict(X[i], Xd[i], Xdd[i])

        rows.append({"N": n, "update_s": _time_per_call(upd, repeat, target_s),
                     "predict_s": _time_per_call(pred, repeat, target_s),
                     "both_s": _time_per_call(both, repeat, target_s)})
    return rows


# ------------------------------------------------- the ground's learner path ---

def _field(p, v) -> np.ndarray:
    """A smooth acceleration error [m/s^2] of position and velocity (the weave's kind)."""
    return np.array([0.6 * math.sin(p[1]) + 0.3 * v[0], 0.4 * math.cos(p[0]) - 0.2 * v[1],
                     -0.3 + 0.25 * math.sin(p[2] - 1.5) + 0.1 * v[2]])


def _attitude(z, psi) -> np.ndarray:
    """Body to world rotation with body z axis ``z`` and heading ``psi``."""
    xc = np.array([math.cos(psi), math.sin(psi), 0.0])
    y = np.cross(z, xc)
    y /= np.linalg.norm(y)
    return np.column_stack((np.cross(y, z), y, z))


def _quat(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd: the largest component first)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    i = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        s = 2 * math.sqrt(1 + tr)
        q = (s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    elif i == 1:
        s = 2 * math.sqrt(1 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ((R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s)
    elif i == 2:
        s = 2 * math.sqrt(1 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s)
    else:
        s = 2 * math.sqrt(1 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4)
    return np.array(q)


def ground_poses(scenario: str, rate_hz: float = 100.0):
    """``(cfg, poses)``: the scenario's trajectory flown through :func:`_field`
    at ``rate_hz``, each pose ``(t, p, v, q, u, u_dot, omega_b, psi_ddot)``
    (eq. ``eq:acc``: ``u z = a - g - f``; rates by central differences, 1 ms)."""
    from configs.schema import load_config
    from offboard.kinds import make_trajectory
    cfg = load_config(scenario)
    traj = make_trajectory(cfg.trajectory)
    g = np.array([0.0, 0.0, -cfg.control.gravity])
    h = 1e-3

    def thrust(t):
        r = traj.sample(t)
        T = r.a_w - g - _field(r.p_w, r.v_w)
        return r, T, _attitude(T / np.linalg.norm(T), r.psi)

    poses = []
    for k in range(round(cfg.duration * rate_hz)):
        t = k / rate_hz
        r, T, R = thrust(t)
        _, Tp, Rp = thrust(t + h)
        _, Tm, Rm = thrust(t - h)
        S = R.T @ (Rp - Rm) / (2 * h)                       # [omega_b]x
        omega_b = np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2
        u_dot = (np.linalg.norm(Tp) - np.linalg.norm(Tm)) / (2 * h)
        poses.append((t, r.p_w.copy(), r.v_w.copy(), _quat(R), float(np.linalg.norm(T)), float(u_dot),
                      omega_b, float(r.psi_ddot)))
    return cfg, poses


def fly_learner(cfg, poses):
    """One synthetic flight through a fresh ``LearnedDisturbance``: ``(learner,
    train_s, predict_at_s)``, the seconds of each pose's two calls."""
    from offboard.disturbance import LearnedDisturbance
    ld = LearnedDisturbance(cfg.learner, cfg.control.gravity)
    pc = time.perf_counter
    tr, pr = np.empty(len(poses)), np.empty(len(poses))
    for i, (t, p, v, q, u, u_dot, omega_b, psi_ddot) in enumerate(poses):
        t0 = pc()
        ld.train(t, p, v, q, u)
        t1 = pc()
        ld.predict_at(t, p, v, q, u, u_dot, omega_b=omega_b, psi_ddot=psi_ddot)
        tr[i], pr[i] = t1 - t0, pc() - t1
    return ld, tr, pr


def bench_ground(scenarios=GROUND_SCENARIOS, flights: int = GROUND_FLIGHTS) -> list[dict]:
    rows = []
    for sc in scenarios:
        cfg, poses = ground_poses(sc)
        tr, pr = [], []
        for _ in range(flights):
            ld, a, b = fly_learner(cfg, poses)
            tr.append(a)
            pr.append(b)
        tr, pr = np.concatenate(tr), np.concatenate(pr)
        _, _, fdd = ld.predict()
        rows.append({"scenario": sc, "features": cfg.learner.features, "N": cfg.learner.n_features,
                     "poses": len(poses), "trained": ld.trained, "train_us": float(np.median(tr) * 1e6),
                     "predict_at_us": float(np.median(pr) * 1e6), "pose_us": float(np.median(tr + pr) * 1e6),
                     "pose_p99_us": float(np.percentile(tr + pr, 99) * 1e6),
                     "last_f_ddot": [float(x) for x in fdd]})
    return rows


# -------------------------------------------------------------- start-up ---

_STARTUP = """
import json, sys, time
t0 = time.perf_counter()
from offboard import issgpr
t1 = time.perf_counter()
import numba
t2 = time.perf_counter()
issgpr.ISSGPR()                   # the first model loads the kernels: compiles, or reads the cache
t3 = time.perf_counter()
info = issgpr.kernel_info()
from offboard import _issgpr_numba      # numba is imported by now
info.update(module_s=t1 - t0, import_s=t2 - t1, build_s=t3 - t2, kernels=len(_issgpr_numba.KERNELS))
print(json.dumps(info))
"""


def bench_startup() -> list[dict] | None:
    """Loading the kernels in fresh interpreters with an empty, then a warm,
    cache folder (``NUMBA_CACHE_DIR`` set to a new temporary one): a first run
    and a cached start. None if this offboard has no kernels."""
    if not hasattr(issgpr, "kernel_info"):
        return None
    here = os.path.dirname(os.path.dirname(os.path.abspath(issgpr.__file__)))
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=here)
        env.pop("QUADFL_NO_NUMBA", None)
        for label in ("first run (empty cache: compiles)", "cached start", "cached start"):
            out = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True, text=True,
                                 check=True, cwd=here)
            rows.append(dict(json.loads(out.stdout.strip().splitlines()[-1]), label=label))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer, shorter repeats; no start-up figures")
    args = ap.parse_args(argv)
    repeat, target = (QUICK_REPEAT, QUICK_TARGET_S) if args.quick else (REPEAT, TARGET_S)
    print(f"ISSGPR per-sample cost: python {platform.python_version()}, numpy {np.__version__}, "
          f"scipy {scipy.__version__}, {os.cpu_count()} CPUs, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    if hasattr(issgpr, "kernel_info"):
        ki = issgpr.kernel_info()
        print(f"path: {ki['backend']}" + (f" ({ki['reason']})" if ki.get("reason") else "")
              + (f", cache {ki['cache_dir']}" if ki.get("cache_dir") else ""))
    else:
        print("path: numpy (this offboard has no compiled kernels)")
    print(f"d = 6 inputs, 3 outputs; median of {repeat} repeats (timeit.repeat), ~{target} s each")
    rows = bench(repeat=repeat, target_s=target)
    print(f"{'N':>5} {'2N':>5} {'update [us]':>12} {'predict+d [us]':>15} {'update+predict [us]':>20}")
    for r in rows:
        print(f"{r['N']:>5} {2 * r['N']:>5} {r['update_s'] * 1e6:>12.1f} {r['predict_s'] * 1e6:>15.1f} "
              f"{r['both_s'] * 1e6:>20.1f}")
    ns = [r["N"] for r in rows]
    for key, label in (("update_s", "update"), ("predict_s", "predict"), ("both_s", "update+predict")):
        ts = [r[key] for r in rows]
        big = [(n, t) for n, t in zip(ns, ts) if n >= 100]
        print(f"growth exponent k (t ~ N^k), {label:>14}: {_slope(ns, ts):.2f} over N = {ns[0]}..{ns[-1]}, "
              f"{_slope(*zip(*big)):.2f} over N = {big[0][0]}..{big[-1][0]}")
    if 50 in ns:
        t50 = rows[ns.index(50)]["both_s"] * 1e6
        print(f"N = 50: update + predict = {t50:.1f} us = {t50 / TARGET_US:.0%} of the {TARGET_US:.0f} us "
              f"target -> {'under' if t50 <= TARGET_US else 'NOT under'} (median)")
    print("\nthe ground's learner path per pose (LearnedDisturbance.train + predict_at, in-process, "
          f"synthetic flights at 100 Hz, median of {GROUND_FLIGHTS} flights' poses)")
    print(f"{'scenario':>10} {'features':>8} {'N':>4} {'poses':>6} {'train [us]':>11} "
          f"{'predict_at [us]':>16} {'per pose [us]':>14} {'p99 [us]':>9}")
    for g in bench_ground():
        print(f"{g['scenario']:>10} {g['features']:>8} {g['N']:>4} {g['poses']:>6} {g['train_us']:>11.1f} "
              f"{g['predict_at_us']:>16.1f} {g['pose_us']:>14.1f} {g['pose_p99_us']:>9.1f}")
    if not args.quick:
        st = bench_startup()
        if st:
            print("\nloading the compiled kernels in a fresh interpreter "
                  "(NUMBA_CACHE_DIR: a new temporary folder)")
            for r in st:
                if not r["backend"].startswith("numba"):
                    print(f"   {r['label']}: {r['backend']} ({r.get('reason')})")
                    continue
                print(f"   {r['label']:<34} import numba {r['import_s']:.2f} s, first model (the kernels) "
                      f"{r['build_s']:.2f} s, {r['from_cache']} of {r.get('kernels', '?')} from the cache "
                      f"(import offboard.issgpr, numpy and scipy: {r['module_s']:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
