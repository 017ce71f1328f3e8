"""The sweep engine: a definition expanded into points, each point an ordinary
run folder, flown by a backend (``tools/backends.py``), resumable, gathered
into one table.

- A *definition* (``DIR/sweep.json``) is what the user asked for: the
  scenario's content, the grid, the seeds, the fixed ``--set`` overrides, the
  clock; an experiment's definition is its own (its name and arguments). One
  folder holds one definition: a different one is refused.
- A *point* is one flight. Its id is a short hash of its definition (the
  scenario's text, the fixed overrides, the swept values, the seed, the
  clock), never of the resolved configuration (which holds paths), so the same
  point lands in the same folder on any machine (Hydra numbers its jobs by
  position; Ray Tune names trials by a counter and a parameter string: here
  the name is the content). A sweep's points fly into ``DIR/runs/<id>/``, an
  experiment's into the folders its figures read (``OUT/fl``, ...).
- A point is *complete* when its ``summary.json`` exists (written atomically
  by ``tools/flight.py``). Run again, the same command skips complete points
  and re-flies the rest (interrupted or failed): like ``Tuner.restore`` with
  ``restart_errored``, but from the folders themselves, so a killed driver
  loses nothing that finished.
- ``DIR/results.csv``: one row per point, in the definition's order, rebuilt
  from the folders after every flight (written atomically): the swept keys
  and the seed, every figure of the run's ``summary.json`` flattened to
  dotted columns (the union over all rows), the status, the wall time, the
  error and the tail of stderr of a failed point, the provenance.
"""
from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from configs.schema import ConfigError, load_config, merge_overrides, resolve_paths, resolve_scenario

ID_LEN = 12


@dataclass(frozen=True)
class Point:
    id: str
    scenario: str                  # a shipped name or a path, as flown
    folder: str                    # relative to the sweep's folder
    values: dict                   # the swept keys (dotted) and "seed" -> this point's values
    overrides: dict                # every override the flight gets (nested)
    paths: dict = field(default_factory=dict)   # dotted key -> a path relative to the sweep's folder
    clock: str = "lockstep"
    plot: bool = False


def point_id(definition: dict) -> str:
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LEN]


def nest(flat: dict) -> dict:
    """``{"link.loss": 0.1}`` -> ``{"link": {"loss": 0.1}}``."""
    out: dict = {}
    for key, v in flat.items():
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--grid {key}: '{p}' is set twice")
        node[parts[-1]] = v
    return out


def flatten(d, prefix: str = "") -> dict:
    """Nested mappings to dotted keys; lists and other values are leaves."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


# ------------------------------------------------------------ the grid ---

def parse_values(key: str, raw: str) -> list:
    """``0,10,20`` (scalars, each read as YAML) or a YAML flow list
    ``[[1,2,3],[4,5,6]]`` (anything)."""
    raw = raw.strip()
    if not raw:
        raise ConfigError(f"--grid {key}: no values")
    if raw.startswith("["):
        try:
            vals = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--grid {key}: cannot read '{raw}' as a YAML list") from None
        if not isinstance(vals, list):
            raise ConfigError(f"--grid {key}: '{raw}' is not a list")
    else:
        vals = []
        for part in raw.split(","):
            if not part.strip():
                raise ConfigError(f"--grid {key}: an empty value in '{raw}'")
            try:
                v = yaml.safe_load(part)
            except yaml.YAMLError:
                raise ConfigError(f"--grid {key}: cannot read value '{part}'") from None
            if isinstance(v, str) and re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", v.strip()):
                v = float(v)                     # YAML 1.1 reads 1e-3 as a string
            if isinstance(v, (dict, list)):
                raise ConfigError(f"--grid {key}: '{part}' is not a scalar; write the values as a YAML flow "
                                  f"list: {key}=[...]")
            vals.append(v)
    if not vals:
        raise ConfigError(f"--grid {key}: no values")
    if len({json.dumps(v, sort_keys=True) for v in vals}) != len(vals):
        raise ConfigError(f"--grid {key}: a value is given twice in '{raw}'")
    return vals


def parse_grid(items: list[str]) -> dict:
    grid: dict = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key or not re.fullmatch(r"[A-Za-z0-9_.]+", key):
            raise ConfigError(f"--grid expects KEY=VALUES (e.g. link.uplink_latency_ms=0,10,20), got '{item}'")
        if key == "seed":
            raise ConfigError("--grid seed: give the seeds with --seeds")
        if key in grid:
            raise ConfigError(f"--grid {key}: given twice")
        grid[key] = parse_values(key, raw)
    return grid


def load_grid_file(path: Path) -> dict:
    """A YAML mapping of keys (dotted, or nested mappings) to lists of values."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"--grid-file {path}: {e.strerror}") from None
    except yaml.YAMLError:
        raise ConfigError(f"--grid-file {path}: not valid YAML") from None
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"--grid-file {path}: must be a mapping of keys to lists of values")
    grid = {}
    for key, vals in flatten(data).items():
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"--grid-file {path}: {key}: expects a list of values, got {vals!r}")
        grid[key] = vals
    return grid


def parse_seeds(raw: str) -> list[int]:
    """``1,2``, ``1-20`` or a mix (``1-3,7``), in the order given, each once."""
    seeds: list[int] = []
    for part in str(raw).split(","):
        part = part.strip()
        m = re.fullmatch(r"(-?\d+)(?:-(-?\d+))?", part)
        if not m:
            raise ConfigError(f"--seeds expects integers and ranges like 1,2 or 1-20, got '{raw}'")
        a, b = int(m[1]), int(m[2] if m[2] is not None else m[1])
        if b < a:
            raise ConfigError(f"--seeds: the range '{part}' runs backwards")
        for s in range(a, b + 1):
            if s in seeds:
                raise ConfigError(f"--seeds: seed {s} is given twice")
            seeds.append(s)
    return seeds


def scenario_text(scenario: str) -> str:
    return resolve_scenario(scenario).read_text()


def _known_key(cfg_tree: dict, key: str) -> bool:
    node = cfg_tree
    for p in key.split("."):
        if not isinstance(node, dict) or p not in node:
            return False
        node = node[p]
    return True


def definition(scenario: str, grid: dict, seeds: list[int], fixed: dict, clock: str = "lockstep",
               plot: bool = False) -> dict:
    """A sweep's definition, checked: the scenario exists and every swept key is a
    real key (one line naming it otherwise). A value out of range is left for
    its point, which fails as a row of its own."""
    from configs.schema import to_dict
    text = scenario_text(scenario)
    base = load_config(scenario, fixed)             # the fixed overrides must hold on their own
    tree = to_dict(base)                            # the trajectory kind's keys sit flat, as a scenario writes them
    for key, vals in grid.items():
        if not _known_key(tree, key):
            try:
                load_config(scenario, merge_overrides(fixed, nest({key: vals[0]})))
            except ConfigError as e:
                raise ConfigError(f"--grid {key}: {e}") from None
    if not seeds:
        raise ConfigError("--seeds: no seed")
    return {"kind": "sweep", "scenario": scenario, "scenario_sha256": hashlib.sha256(text.encode()).hexdigest(),
            "grid": grid, "seeds": seeds, "set": fixed, "clock": clock, "plot": plot}


def expand(defn: dict) -> list[list[Point]]:
    """The Cartesian product of the grid (in the keys' order) and the seeds,
    each point a chain of its own."""
    keys = list(defn["grid"])
    fixed = defn["set"]
    run_over = resolve_paths(fixed, Path.cwd())     # --set paths: relative to where the sweep was started
    chains = []
    for combo in itertools.product(*(defn["grid"][k] for k in keys)):
        for seed in defn["seeds"]:
            values = dict(zip(keys, combo))
            pid = point_id({"scenario": defn["scenario_sha256"], "set": fixed, "values": values, "seed": seed,
                            "clock": defn["clock"]})
            over = merge_overrides(merge_overrides(run_over, nest(values)), {"seed": seed})
            chains.append([Point(pid, defn["scenario"], f"runs/{pid}", {**values, "seed": seed}, over,
                                 clock=defn["clock"], plot=defn.get("plot", False))])
    return chains


# ------------------------------------------------------ the sweep folder ---

def open_dir(out: Path, defn: dict, points: list[Point], overwrite: bool = False) -> bool:
    """Make ``out`` the folder of ``defn``: new, or resumed when its
    ``sweep.json`` holds the same definition (True). A different definition, or
    a folder that is not a sweep's, is refused in one line; ``overwrite``
    empties a sweep's or a run's folder first."""
    from tools.flight import FlyError, prepare_out
    f = out / "sweep.json"
    if f.is_file() and not overwrite:
        try:
            old = json.loads(f.read_text())["definition"]
        except (ValueError, KeyError):
            raise FlyError(f"--out {out}: its sweep.json is unreadable; pick a new folder, or --overwrite") from None
        if _canon(old) != _canon(defn):
            diff = sorted(k for k in set(old) | set(defn) if _canon(old.get(k)) != _canon(defn.get(k)))
            raise FlyError(f"--out {out} holds a sweep of another definition (differs in: {', '.join(diff)}); "
                           f"pick a new folder, or pass --overwrite to empty it first")
        return True
    if f.is_file():
        import shutil
        shutil.rmtree(out)
    else:
        prepare_out(out, overwrite)
    _atomic_write(f, json.dumps({"definition": defn,
                                 "points": [{"id": p.id, "folder": p.folder, "values": p.values} for p in points]},
                                indent=1, default=str))
    return False


def _canon(x) -> str:
    return json.dumps(x, sort_keys=True, default=str)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def complete(out: Path, p: Point) -> bool:
    return (out / p.folder / "summary.json").is_file()


# ------------------------------------------------------------ the table ---

FIRST = ("id", "folder", "status")
LAST = ("wall_s", "host", "commit", "python", "error", "stderr_tail")


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def row(out: Path, p: Point) -> dict:
    """A point's row, from its folder alone."""
    r = {"id": p.id, "folder": p.folder, **{k: _cell(v) for k, v in p.values.items()}}
    folder = out / p.folder
    rec = {}
    if (folder / "point.json").is_file():
        try:
            rec = json.loads((folder / "point.json").read_text())
        except ValueError:
            rec = {}
    if (folder / "summary.json").is_file():
        s = json.loads((folder / "summary.json").read_text())
        r.update({k: _cell(v) for k, v in flatten(s.get("figures", {})).items()})
        prov = s.get("provenance", {})
        r.update(status="ok", wall_s=_cell(rec.get("wall_s", s["run"].get("wall_s_total"))),
                 host=rec.get("host", ""), commit=prov.get("commit") or "", python=prov.get("python", ""))
    elif rec:
        r.update(status=rec.get("status", "failed"), wall_s=_cell(rec.get("wall_s")), host=rec.get("host", ""),
                 error=rec.get("error", ""), stderr_tail=rec.get("stderr_tail", ""))
    else:
        r.update(status="pending")
    return r


def write_results(out: Path, points: list[Point]) -> list[dict]:
    rows = [row(out, p) for p in points]
    keys = list(dict.fromkeys(k for p in points for k in p.values))
    figs = list(dict.fromkeys(k for r in rows for k in r if k not in FIRST and k not in LAST and k not in keys))
    cols = list(FIRST) + keys + figs + list(LAST)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, restval="", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    _atomic_write(out / "results.csv", buf.getvalue())
    return rows


# ------------------------------------------------------------ the engine ---

def run(out: Path, defn: dict, chains: list[list[Point]], backend, overwrite: bool = False,
        timeout_s: float | None = None, label: str = "sweep", progress: bool = True) -> list[dict]:
    """Fly every incomplete point of ``chains`` into ``out`` (opened for
    ``defn``), the table kept up to date; the rows, in the definition's order.

    The ``flight.png`` of each point with ``plot``: on this machine's backend
    drawn once the flights are done, every complete one that lacks it, on all
    the cores (:func:`draw_flight_pngs`; a flight drawing its own held the
    next one back, on one core); on a cluster's, by each flight where it
    flies, and here those still missing."""
    from dataclasses import replace

    from tools.backends import LocalPool
    from tools.progress import Progress

    points = [p for c in chains for p in c]
    if len({p.folder for p in points}) != len(points):
        raise ConfigError("two points of the sweep would share a folder (a value given twice?)")
    open_dir(out, defn, points, overwrite)
    figures = [p for p in points if p.plot]
    if isinstance(backend, LocalPool):
        chains = [[replace(p, plot=False) for p in c] for c in chains]
    tasks = []
    for c in chains:
        todo = [i for i, p in enumerate(c) if not complete(out, p)]
        if not todo:
            continue
        first = todo[0]                        # a chain resumes after its last complete point
        inputs = {}
        for p in c[first:]:
            for rel in p.paths.values():
                f = out / rel
                if f.is_file() and any(rel.startswith(q.folder + "/") for q in c[:first]):
                    inputs[rel] = f.read_bytes()
        tasks.append((c[first:], inputs))
    n_todo = sum(len(t[0]) for t in tasks)
    write_results(out, points)
    bar = Progress(len(points), len(points) - n_todo, backend.capacity, label) if progress else None
    try:
        def done(pts, recs):
            write_results(out, points)
            for rec in recs:
                if bar:
                    bar.point_done(rec)
        backend.run(tasks, out, timeout_s, done)
    finally:
        if bar:
            bar.close()
    rows = write_results(out, points)
    todo = [out / p.folder for p in figures if complete(out, p) and not (out / p.folder / "flight.png").is_file()]
    if todo and progress:
        print(f"{label}: drawing {len(todo)} run figure(s) (flight.png)", file=sys.stderr, flush=True)
    draw_flight_pngs(todo)
    return rows


def failed_line(rows: list[dict]) -> str | None:
    bad = [r for r in rows if r["status"] != "ok"]
    if not bad:
        return None
    return (f"{len(bad)} of {len(rows)} flights failed (status failed in results.csv), the first "
            f"{bad[0]['folder']}: {bad[0].get('error', '')}")


# ------------------------------------------------------ the command line ---

def add_commands(sub) -> None:
    from tools.backends import add_backend_options
    s = sub.add_parser("sweep", help="fly a scenario over a grid of values and seeds into one folder and table; "
                       "'quadfl sweep plot DIR' draws it",
                       description="quadfl sweep SCENARIO --grid KEY=VALUES ... flies the Cartesian product of "
                       "the grid and the seeds, each point a run folder DIR/runs/<id>/, the table DIR/results.csv; "
                       "the same command again resumes it. quadfl sweep plot DIR --x KEY --y FIGURE [--hue KEY] "
                       "draws a figure's mean and spread over the seeds.")
    s.add_argument("scenario", help="scenario YAML, by path or shipped name; or 'plot' to draw a sweep")
    s.add_argument("dir", nargs="?", type=Path, help="plot: the sweep's folder")
    s.add_argument("--grid", action="append", default=[], metavar="KEY=VALUES",
                   help="a swept key and its values: a comma list (link.uplink.loss=0,0.1) or a YAML flow list "
                        "(control.k1=[[1,2,3],[4,5,6]]); repeatable")
    s.add_argument("--grid-file", type=Path, help="a YAML mapping of keys to lists of values (larger designs)")
    s.add_argument("--seeds", default="1", help="seeds: 1,2 or 1-20 (default 1)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key in every point")
    s.add_argument("--duration", type=float, help="s, overrides the scenario's duration in every point")
    s.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep (default, reproducible) or realtime")
    s.add_argument("--out", type=Path, help="the sweep's folder (default: a new runs/sweep-<scenario>-<time>); "
                   "the same command on it again resumes")
    s.add_argument("--overwrite", action="store_true", help="empty the --out folder first")
    s.add_argument("--plots", action="store_true", help="draw each run's flight.png too (about a second of CPU a "
                   "run, drawn once the flights are done, on every core)")
    s.add_argument("--x", help="plot: the key along x")
    s.add_argument("--y", help="plot: the figure (a results.csv column) along y")
    s.add_argument("--hue", help="plot: a key drawn as one line per value")
    add_backend_options(s)


def run_command(args) -> int:
    from tools.cli import parse_set
    from tools.flight import default_out

    if args.scenario == "plot":
        from tools.sweepplot import plot_sweep
        if args.dir is None or not args.x or not args.y:
            raise ConfigError("quadfl sweep plot DIR --x KEY --y FIGURE [--hue KEY]")
        png = plot_sweep(args.dir, args.x, args.y, args.hue)
        print(f"figure: {png}")
        return 0
    if args.dir is not None:
        raise ConfigError(f"quadfl sweep SCENARIO takes no second argument ('{args.dir}'); the folder is --out")
    grid = load_grid_file(args.grid_file) if args.grid_file else {}
    for k, v in parse_grid(args.grid).items():
        if k in grid:
            raise ConfigError(f"--grid {k}: also in --grid-file")
        grid[k] = v
    if not grid:
        raise ConfigError("quadfl sweep needs at least one --grid KEY=VALUES (or --grid-file)")
    fixed = parse_set(args.set)
    if args.duration is not None:
        fixed["duration"] = args.duration
    defn = definition(args.scenario, grid, parse_seeds(args.seeds), fixed, args.clock, args.plots)
    chains = expand(defn)
    from tools.backends import make_backend
    backend = make_backend(args)
    out = args.out or default_out(f"sweep-{Path(args.scenario).stem}")
    try:
        rows = run(out, defn, chains, backend, overwrite=args.overwrite, timeout_s=args.timeout)
    finally:
        getattr(backend, "close", lambda: None)()
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"sweep: {ok} of {len(rows)} flights complete; table {out / 'results.csv'}, definition {out / 'sweep.json'}")
    line = failed_line(rows)
    if line:
        import sys
        print(f"quadfl: {line}", file=sys.stderr)
        return 1
    return 0


# ---------------------------------------------------------- experiments ---

def experiment_point(name: str, scenario: str, folder: str, values: dict, overrides: dict, clock: str,
                     paths: dict | None = None, plot: bool = False) -> Point:
    """One flight of an experiment, into the folder its tables and figures read
    (its ``flight.png`` only if ``plot``: :func:`run_experiment`'s ``plots``)."""
    pid = point_id({"experiment": name, "scenario": hashlib.sha256(scenario_text(scenario).encode()).hexdigest(),
                    "folder": folder, "overrides": overrides, "paths": paths or {}, "clock": clock})
    return Point(pid, scenario, folder, values, overrides, dict(paths or {}), clock, plot)


def run_experiment(out: Path, name: str, arguments: dict, chains: list[list[Point]], backend=None,
                   timeout_s: float | None = None, progress: bool = True, plots: bool = False) -> list[dict]:
    """Fly an experiment's chains with the engine (resumable, ``results.csv``);
    a failed flight ends the experiment in one line (its table needs them all)
    once the others have flown. ``plots``: each run's ``flight.png`` too
    (``quadfl experiment --plots``; about a second a run, which is why an
    experiment's own figures do without them), drawn as :func:`run` draws
    them, also those missing from runs already complete. Not part of the
    definition: the same experiment resumes with or without."""
    from dataclasses import replace

    from tools.backends import LocalPool
    from tools.flight import FlyError
    chains = [[replace(p, plot=bool(plots)) for p in c] for c in chains]
    defn = {"kind": f"experiment {name}", **arguments,
            "points": [p.id for c in chains for p in c]}
    rows = run(out, defn, chains, backend or LocalPool(1), timeout_s=timeout_s, label=name, progress=progress)
    line = failed_line(rows)
    if line:
        raise FlyError(f"{name}: {line}; the same command again re-flies them")
    return rows


def draw_flight_pngs(folders: list[Path], workers: int | None = None) -> None:
    """Draw the ``flight.png`` of each complete run folder, ``workers``
    processes at once (default: every core); FlyError naming the first that
    could not be drawn, once all were tried."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from tools.flight import FlyError, draw_flight_png
    from tools.mplagg import pyplot
    if not folders:
        return
    workers = min(len(folders), workers or os.cpu_count() or 1)
    failed = []
    if workers == 1:
        for f in folders:
            try:
                draw_flight_png(f)
            except Exception as e:  # noqa: BLE001 - named in the one line below
                failed.append((f, e))
    else:
        # fork: the drawing processes start with this one's imports, matplotlib's among them
        # (the driver has no thread of its own once its flights are done: tools/progress.py)
        pyplot()
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as ex:
            futs = [(f, ex.submit(draw_flight_png, f)) for f in folders]
            for f, fut in futs:
                e = fut.exception()
                if e is not None:
                    failed.append((f, e))
    if failed:
        f, e = failed[0]
        raise FlyError(f"{len(failed)} of {len(folders)} run figures could not be drawn; first {f}: "
                       f"{type(e).__name__}: {e}")
