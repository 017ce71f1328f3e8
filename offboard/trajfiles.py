"""Reading a trajectory kind's file (``trajectory.file``): a CSV of named
columns, or a YAML file of waypoints. Every problem is a ValueError of one
line naming the file and the row: ``FILE:LINE: ...`` (the line of the file,
the header being line 1) for a CSV, ``FILE: waypoints[k] ...`` for YAML.

The path comes in absolute (configs/schema.py resolves it against the YAML
that names it). A CSV is UTF-8 text: a header of column names, then one row
of numbers a line; blank lines and lines starting with ``#`` are skipped;
every value must be a finite number.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from configs.schema import parse_yaml


def _read_text(path: str | Path, what: str) -> str:
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"trajectory.file {p}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"trajectory.file {p}: is a folder, not a {what}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{p}: not UTF-8 text ({e.reason}): not a {what}") from None
    except OSError as e:
        raise ValueError(f"trajectory.file {p}: cannot read it ({e.strerror or e})") from None


def read_csv(path: str | Path, required: tuple[str, ...], optional: tuple[str, ...] = (),
             what: str = "CSV") -> tuple[dict[str, np.ndarray], list[int]]:
    """The columns of a CSV by name, as float arrays (the optional ones only
    when the header has them), and each data row's line number.

    The header must name every ``required`` column and nothing but those and
    the ``optional`` ones, in any order."""
    p = Path(path)
    text = _read_text(p, what)
    names: list[str] | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    known = (*required, *optional)
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        fields = [x.strip() for x in next(csv.reader([raw]))]
        if names is None:
            names = fields
            header = ",".join(names)
            for n in names:
                if n not in known:
                    opt = f" and optionally {', '.join(optional)}" if optional else ""
                    raise ValueError(f"{p}:{lineno}: unknown column {n!r} in the header {header!r} "
                                     f"(the columns: {', '.join(required)}{opt})")
                if names.count(n) > 1:
                    raise ValueError(f"{p}:{lineno}: column {n!r} appears twice in the header {header!r}")
            for n in required:
                if n not in names:
                    raise ValueError(f"{p}:{lineno}: no column {n!r}: the header {header!r} must name "
                                     f"{', '.join(required)}" + (f" (and optionally {', '.join(optional)})"
                                                                 if optional else ""))
            continue
        if len(fields) != len(names):
            raise ValueError(f"{p}:{lineno}: {len(fields)} values, but the header has {len(names)} "
                             f"columns ({','.join(names)})")
        row = []
        for n, x in zip(names, fields):
            try:
                v = float(x)
            except ValueError:
                raise ValueError(f"{p}:{lineno}: column {n}: {x!r} is not a number") from None
            if not math.isfinite(v):
                raise ValueError(f"{p}:{lineno}: column {n} is {x}: every value must be a finite number")
            row.append(v)
        rows.append(row)
        lines.append(lineno)
    if names is None:
        raise ValueError(f"{p}: empty: expected a header naming {', '.join(required)}")
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return {n: data[:, i] for i, n in enumerate(names)}, lines


def check_increasing(t: np.ndarray, labels: list[str], after: tuple[float, str] | None = None) -> None:
    """Times that increase strictly, row by row; ``after``: ``(t0, what)``, a
    time the first must be later than. ``labels``: each row's name (``FILE:LINE``)."""
    if after is not None and len(t) and not t[0] > after[0]:
        raise ValueError(f"{labels[0]}: t = {t[0]:g} s is not after {after[1]} = {after[0]:g} s")
    for k in range(1, len(t)):
        if not t[k] > t[k - 1]:
            raise ValueError(f"{labels[k]}: t = {t[k]:g} s does not increase on the row before "
                             f"({labels[k - 1]}: t = {t[k - 1]:g} s)")


WAYPOINT_YAML_KEYS = ("waypoints", "times")


def read_waypoints(path: str | Path):
    """``(rows, times, labels, time_labels)`` of a waypoints file: a YAML
    file (``waypoints: [[x, y, z, yaw], ...]`` and optionally ``times: [...]``)
    or a CSV (header ``x,y,z,yaw`` and optionally ``t``, the times). ``times``
    is None when the file gives none; ``labels`` name each row for messages."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        cols, lines = read_csv(p, ("x", "y", "z", "yaw"), ("t",), what="waypoints CSV")
        labels = [f"{p}:{n}" for n in lines]
        if not lines:
            raise ValueError(f"{p}: no waypoint rows after the header: a path needs at least one waypoint "
                             f"besides the start")
        rows = np.column_stack([cols[c] for c in ("x", "y", "z", "yaw")])
        times = cols.get("t")
        return [tuple(r) for r in rows], None if times is None else list(times), labels, labels
    text = _read_text(p, "waypoints YAML file")
    data = parse_yaml(text, p, ValueError)
    if not isinstance(data, dict) or "waypoints" not in data:
        raise ValueError(f"{p}: a waypoints file is a YAML mapping with 'waypoints: [[x, y, z, yaw], ...]' "
                         f"(and optionally 'times: [...]')")
    for k in data:
        if k not in WAYPOINT_YAML_KEYS:
            raise ValueError(f"{p}: unknown key {k!r} (a waypoints file has {', '.join(WAYPOINT_YAML_KEYS)})")
    wp = data["waypoints"]
    if not isinstance(wp, list) or not wp:
        raise ValueError(f"{p}: waypoints must be a list of at least one row [x, y, z, yaw], got {wp!r}")
    rows = []
    for k, r in enumerate(wp):
        rows.append(_numbers(r, f"{p}: waypoints[{k}]", n=4))
    labels = [f"{p}: waypoints[{k}]" for k in range(len(rows))]
    times = data.get("times")
    if times is None:
        return rows, None, labels, labels
    times = _numbers(times, f"{p}: times")
    if len(times) != len(rows):
        raise ValueError(f"{p}: times has {len(times)} entries for {len(rows)} waypoints")
    return rows, list(times), labels, [f"{p}: times[{k}]" for k in range(len(times))]


def _numbers(v, what: str, n: int | None = None) -> tuple[float, ...]:
    shape = f"{n} numbers (x, y, z, yaw)" if n else "a list of numbers"
    if not isinstance(v, (list, tuple)) or (n is not None and len(v) != n) or not v:
        raise ValueError(f"{what} must be {shape}, got {v!r}")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ValueError(f"{what} must be {shape}, got {v!r}")
        if not math.isfinite(x):
            raise ValueError(f"{what} is {x}: every value must be a finite number")
        out.append(float(x))
    return tuple(out)
