"""Where a sweep's flights run: one small interface, two backends.

A *task* is a chain of points (``tools.sweep.Point``) flown in order in one
place: one point for an ordinary sweep, a strategy's trials for R3 (each trial
starts from the model the previous one saved). :func:`run_chain` flies a chain
into a root folder and returns one record per point; a backend runs many chains
at once and hands each chain's records to the driver as it finishes:

- :class:`LocalPool`: a pool of ``--workers`` processes on this machine, each
  flying into the sweep's folder directly;
- :class:`RayBackend`: each chain a Ray task asking ``num_cpus=2`` (a flight
  is two processes, and both run on the task's node: they talk over loopback).
  The task flies into a temporary folder on its node and returns each run
  folder as bytes (a tar), which the driver unpacks into its own folder, so no
  storage need be shared. The code is not shipped: every node runs the same
  install of the project (the records carry the commit they flew, and the
  driver refuses records of another one).

A killed driver takes its flights with it: a pool worker gets SIGTERM when its
parent dies (PR_SET_PDEATHSIG) and stops its flight as Ctrl-C would; a flight's
two processes get SIGKILL when the process that started them dies
(``tools/flight.py``), whatever killed it.
"""
from __future__ import annotations

import io
import json
import os
import shutil
import signal
import socket
import sys
import tarfile
import tempfile
import threading
import time
import traceback
from pathlib import Path

BACKENDS = ("local", "ray")
STDERR_TAIL_LINES = 12


class Stopped(BaseException):
    """A pool worker told to stop (its driver died, or stopped the sweep)."""


_flying = False          # a pool worker is inside run_chain: stop its flight before leaving


def _raise_stopped(signum, frame):
    if not _flying:
        os._exit(143)        # idle: nothing to stop
    raise Stopped


def _pool_worker_init() -> None:
    # Ctrl-C at the terminal reaches the driver too, which stops the workers itself. A handler,
    # not SIG_IGN: an ignored SIGINT would be inherited by the flight's processes, which then
    # could not be stopped by the SIGINT that closes their logs
    signal.signal(signal.SIGINT, lambda signum, frame: None)
    signal.signal(signal.SIGTERM, _raise_stopped)
    from tools import forkstart
    try:
        forkstart.set_death_signal(signal.SIGTERM)
    except (OSError, AttributeError):      # no prctl (not Linux): the driver stops its workers itself
        pass
    if os.getppid() == 1:                # the driver died before the line above
        os._exit(143)
    forkstart.preload()                  # each flight's processes forked from here (tools/forkstart.py)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def _tail(text: str, n: int = STDERR_TAIL_LINES) -> str:
    return "\n".join(text.strip().splitlines()[-n:])


def fly_point(p, root: Path, timeout_s: float | None) -> dict:
    """Fly one point into ``root / p.folder`` (emptied first: an interrupted
    flight's leftovers); its record (also written as ``point.json``)."""
    from configs.schema import ConfigError, merge_overrides
    from tools.flight import FlyError, fly

    folder = root / p.folder
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    over = dict(p.overrides)
    for key, rel in p.paths.items():              # carried files: relative to the sweep's folder
        node = {}
        top = node
        parts = key.split(".")
        for k in parts[:-1]:
            node = node.setdefault(k, {})
        node[parts[-1]] = str(root / rel)
        over = merge_overrides(over, top)
    rec = {"id": p.id, "folder": p.folder, "status": "ok", "error": "", "stderr_tail": "",
           "host": socket.gethostname()}
    t0 = time.perf_counter()
    main = threading.current_thread() is threading.main_thread()
    old = None
    if timeout_s and main:
        old = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        fly(p.scenario, folder, p.clock, over, quiet=True, plot=p.plot)
    except _Timeout:
        rec.update(status="failed", error=f"timed out after {timeout_s:g} s (--timeout)")
    except (FlyError, ConfigError) as e:
        rec.update(status="failed", error=str(e), stderr_tail=_tail("\n".join(getattr(e, "stderr_tail", []))))
    except Exception as e:  # noqa: BLE001 - a crash of one point is that point's row, not the sweep's end
        rec.update(status="failed", error=f"{type(e).__name__}: {e}", stderr_tail=_tail(traceback.format_exc()))
    finally:
        if old is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    rec["wall_s"] = round(time.perf_counter() - t0, 3)
    if rec["status"] == "ok" and not (folder / "summary.json").exists():
        rec.update(status="failed", error="the flight ended without its summary.json")
    _write_json(folder / "point.json", rec)
    return rec


def run_chain(points, root: Path, inputs: dict | None = None, timeout_s: float | None = None,
              pack: bool = False, pool_worker: bool = False) -> list[dict]:
    """Fly ``points`` in order into ``root``; one record each. ``inputs``
    (relative path -> bytes) are files the chain starts from (the model a
    completed earlier trial saved). After a failed point, the rest of its chain
    fails unflown (it would start from a state that does not exist). ``pack``:
    each record carries its run folder as a tar (``tar``)."""
    for rel, data in (inputs or {}).items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(data)
    global _flying
    out = []
    broken = None
    _flying = pool_worker
    try:
        for p in points:
            if broken is not None:
                rec = {"id": p.id, "folder": p.folder, "status": "failed", "wall_s": 0.0, "stderr_tail": "",
                       "error": f"not flown: an earlier point of its chain failed ({broken})",
                       "host": socket.gethostname()}
            else:
                rec = fly_point(p, root, timeout_s)
                if rec["status"] != "ok":
                    broken = p.folder
            if pack:
                rec["tar"] = pack_folder(root / p.folder) if (root / p.folder).exists() else None
            out.append(rec)
    except Stopped:
        if pool_worker:
            os._exit(143)            # the flight's processes are stopped (fly's cleanup); nothing to return
        raise
    finally:
        _flying = False
    return out


def pack_folder(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tf:
        for f in sorted(folder.iterdir()):
            tf.add(f, arcname=f.name)
    return buf.getvalue()


def unpack_folder(data: bytes, dest: Path) -> None:
    """A run folder from its tar, into ``dest`` atomically: unpacked beside it,
    then renamed into place (a half-unpacked folder is never ``dest``)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tf:
        tf.extractall(tmp, filter="data")
    if dest.exists():
        shutil.rmtree(dest)
    os.replace(tmp, dest)


# ------------------------------------------------------------ backends ---

class LocalPool:
    """``workers`` processes on this machine; each chain flies into ``root``."""

    name = "local"

    def __init__(self, workers: int):
        self.workers = workers
        self.capacity = workers

    def run(self, tasks, root: Path, timeout_s, on_done) -> None:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        if not tasks:
            return
        # fork: the workers start with the driver's imports, and no resource-tracker process (spawn's)
        # outlives a killed driver; the driver has no thread of its own when it forks (tools/progress.py)
        ex = ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)), mp_context=mp.get_context("fork"),
                                 initializer=_pool_worker_init)
        try:
            futs = {ex.submit(run_chain, pts, root, inputs, timeout_s, False, True): pts for pts, inputs in tasks}
            pending = set(futs)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    on_done(futs[f], f.result())
        except BaseException:
            for proc in list(getattr(ex, "_processes", {}).values()):   # each stops its flight, then exits
                if proc.is_alive():
                    proc.terminate()
            ex.shutdown(wait=True, cancel_futures=True)
            raise
        ex.shutdown(wait=True)


def _ray_chain(points, inputs, timeout_s):
    root = Path(tempfile.mkdtemp(prefix="quadfl-sweep-"))
    try:
        recs = run_chain(points, root, inputs, timeout_s, pack=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    from tools.provenance import commit
    for r in recs:
        r["worker_commit"] = commit()
    return recs


class RayBackend:
    """Each chain a Ray task of ``num_cpus=2``. ``address``: ``auto`` or
    ``HOST:PORT`` joins a running cluster; ``None`` starts a local Ray of
    ``num_cpus`` CPUs bound to 127.0.0.1 only, without its dashboard."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        from configs.schema import ConfigError
        try:
            if address is None:
                # Ray 2.61 turns _node_ip_address="127.0.0.1" into the host's outward address and
                # binds its servers to every interface unless clusters are off: then all is loopback
                os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
            import ray
        except ImportError:
            raise ConfigError("--backend ray needs Ray: pip install 'quadfl[ray]'") from None
        self.ray = ray
        self.started = not ray.is_initialized()
        if self.started:
            kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=True, logging_level="warning")
            if address is None:
                n = num_cpus or max(2, os.cpu_count() or 2)
                kw.update(num_cpus=n, _node_ip_address="127.0.0.1")
            else:
                kw.update(address=address)
                kw.pop("include_dashboard")
            try:
                ray.init(**kw)
            except ConnectionError as e:
                raise ConfigError(f"--address {address}: cannot reach a Ray cluster ({e})") from None
        cpus = int(ray.cluster_resources().get("CPU", 2))
        self.capacity = max(1, cpus // 2)
        self.task = ray.remote(num_cpus=2, max_retries=0)(_ray_chain)

    def run(self, tasks, root: Path, timeout_s, on_done) -> None:
        from tools.provenance import commit
        mine = commit()
        ray = self.ray
        refs = {self.task.remote(pts, inputs, timeout_s): pts for pts, inputs in tasks}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    pts = refs[ref]
                    try:
                        recs = ray.get(ref)
                    except ray.exceptions.RayError as e:           # the task itself died (node lost, ...)
                        recs = [{"id": p.id, "folder": p.folder, "status": "failed", "wall_s": 0.0, "host": "",
                                 "error": f"the Ray task failed: {type(e).__name__}",
                                 "stderr_tail": _tail(str(e))} for p in pts]
                    for r in recs:
                        wc = r.pop("worker_commit", mine)
                        if wc != mine:
                            r.update(status="failed", tar=None,
                                     error=f"flown by commit {wc} on {r.get('host')}, not this one ({mine}): "
                                           f"install the same commit on every node")
                        data = r.pop("tar", None)
                        if data is not None:
                            unpack_folder(data, root / r["folder"])
                    on_done(pts, recs)
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()


def default_workers() -> int:
    """The local pool's size unless ``--workers`` says otherwise: one per core
    (tools/bench.py measures it: each flight's two processes mostly wait on each
    other in lockstep, so a flight keeps about one core busy)."""
    return max(1, os.cpu_count() or 1)


def add_backend_options(ap) -> None:
    g = ap.add_argument_group("where the flights run")
    g.add_argument("--workers", type=int, metavar="N",
                   help=f"local backend: flights at once (default: one per core, here {default_workers()})")
    g.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local: a pool of processes on this machine (default); ray: each flight (or chain "
                        "of trials) a Ray task of 2 CPUs")
    g.add_argument("--address", metavar="auto|HOST:PORT",
                   help="ray: the cluster to join (auto: the one 'ray start' made here); unset, a local Ray "
                        "on 127.0.0.1")
    g.add_argument("--timeout", type=float, metavar="S",
                   help="s of wall time after which a flight counts as hung and fails (default: none)")


def make_backend(args):
    from configs.schema import ConfigError
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    if args.timeout is not None and not args.timeout > 0:
        raise ConfigError(f"--timeout must be > 0, got {args.timeout}")
    if args.backend == "ray":
        if args.workers is not None and args.address is not None:
            raise ConfigError("--workers sizes a local Ray only; a cluster's size is its own")
        return RayBackend(args.address, num_cpus=2 * args.workers if args.workers else None)
    if args.address is not None:
        raise ConfigError("--address is for --backend ray")
    return LocalPool(args.workers or default_workers())


if __name__ == "__main__":  # pragma: no cover
    sys.exit("tools.backends is a library: quadfl sweep uses it")
