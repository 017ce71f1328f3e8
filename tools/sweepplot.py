"""``quadfl sweep plot DIR --x KEY --y FIGURE [--hue KEY]``: a figure of a
sweep's ``results.csv`` against a swept key, the mean over the seeds as a line
and their spread (min to max) as a band, one line per value of ``--hue``."""
from __future__ import annotations

import csv
from pathlib import Path

from configs.schema import ConfigError


def _num(v: str):
    try:
        return float(v)
    except ValueError:
        return None


def series(rows: list[dict], x: str, y: str, hue: str | None) -> dict:
    """``{hue value: [(x value, [y of each seed]), ...]}`` over the complete rows, x in order."""
    out: dict = {}
    for r in rows:
        if r.get("status") != "ok" or r.get(y, "") == "":
            continue
        v = _num(r[y])
        if v is None:
            raise ConfigError(f"--y {y}: not a number ('{r[y]}' in {r['folder']})")
        h = r[hue] if hue else ""
        out.setdefault(h, {}).setdefault(r[x], []).append(v)
    res = {}
    for h, by_x in out.items():
        xs = list(by_x)
        if all(_num(a) is not None for a in xs):
            xs.sort(key=float)
        res[h] = [(a, by_x[a]) for a in xs]
    return res


def plot_sweep(folder: Path, x: str, y: str, hue: str | None = None, png: Path | None = None) -> Path:
    from tools.mplagg import pyplot
    plt = pyplot()
    import numpy as np

    f = Path(folder) / "results.csv"
    if not f.is_file():
        raise ConfigError(f"{folder}: no results.csv (not a sweep's folder?)")
    with f.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys() if rows else []
    for opt, key in (("--x", x), ("--y", y), ("--hue", hue)):
        if key is not None and key not in cols:
            import difflib
            close = difflib.get_close_matches(key, list(cols), n=1)
            raise ConfigError(f"{opt} {key}: not a column of {f}" + (f" (did you mean '{close[0]}'?)" if close else ""))
    data = series(rows, x, y, hue)
    if not data:
        raise ConfigError(f"{f}: no complete flight has {y}")
    numeric = all(_num(a) is not None for pts in data.values() for a, _ in pts)
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    cats = list(dict.fromkeys(a for pts in data.values() for a, _ in pts))
    for h, pts in data.items():
        xs = [float(a) if numeric else cats.index(a) for a, _ in pts]
        mean = [float(np.mean(v)) for _, v in pts]
        lo = [min(v) for _, v in pts]
        hi = [max(v) for _, v in pts]
        label = f"{hue} = {h}" if hue else None
        line, = ax.plot(xs, mean, "o-", label=label)
        ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2)
    if not numeric:
        ax.set_xticks(range(len(cats)), cats)
    n = max(len(v) for pts in data.values() for _, v in pts)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{Path(folder).name}: {y}\nline: the mean over {n} seed(s); band: min to max", fontsize=10)
    ax.grid(alpha=0.3)
    if hue:
        ax.legend()
    png = png or Path(folder) / f"plot_{y}_vs_{x}{'_by_' + hue if hue else ''}.png".replace("/", "_")
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
