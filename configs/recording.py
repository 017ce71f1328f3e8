"""A recorded run as both replay tools read it: its telemetry log and the
resolved configuration it was flown with (``config.yaml`` beside the log).

The input files the run read (the trajectory's file, link traces) are named
absolutely in ``config.yaml``, and copied into the run folder with their
sha256 in ``summary.json`` (``run.inputs``); a replay reads the copies, so a
run folder replays anywhere, whatever became of the originals."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import mavlink_dialect as md
from configs.schema import Config, ConfigError, input_files, load_config
from mavlink_dialect.tlog import TlogError, read_tlog

VEHICLE_LOG = "vehicle"     # vehicle.tlog: the link as the vehicle saw it, and SIM_TRUTH
GROUND_LOG = "ground"       # offboard.tlog: the link as the ground saw it, and the tracked reference

# what each replay is called and which log it takes
_REPLAY = {VEHICLE_LOG: ("vehicle-sil replay", "vehicle.tlog"),
           GROUND_LOG: ("offboard replay", "offboard.tlog")}


class RecordingError(ValueError):
    """A recording that cannot be replayed, worded as one line."""


def log_kind(records) -> str | None:
    """Whose log ``records`` are: :data:`VEHICLE_LOG` (it holds ``SIM_TRUTH``),
    :data:`GROUND_LOG` (it holds the ground's log-only reference,
    ``POSITION_TARGET_LOCAL_NED``), or None (neither: not a run's log)."""
    for _, m in records:
        if m.get_srcComponent() == md.TRUTH_COMPID:
            if m.get_srcSystem() == md.VEHICLE_SYSID:
                return VEHICLE_LOG
            if m.get_srcSystem() in md.GROUND_SYSIDS:
                return GROUND_LOG
    return None


def load_recording(tlog: str | Path, config: str | Path | None = None,
                   expect: str | None = None) -> tuple[Config, list]:
    """``(cfg, records)`` of a run's tlog; ``records`` as ``read_tlog`` yields them.

    ``config``: the run's configuration (default: ``config.yaml`` beside the
    log). ``expect``: :data:`VEHICLE_LOG` or :data:`GROUND_LOG`, the log this
    replay takes; the other one is refused with the right file and command."""
    tlog = Path(tlog)
    if not tlog.is_file():
        raise RecordingError(f"{tlog}: no such file")
    try:
        records = list(read_tlog(tlog))
    except TlogError as e:
        raise RecordingError(str(e)) from None
    kind = log_kind(records)
    if expect is not None and kind is not None and kind != expect:
        cmd, name = _REPLAY[expect]
        other_cmd, _ = _REPLAY[kind]
        what = "the vehicle's log (it holds SIM_TRUTH)" if kind == VEHICLE_LOG else \
            "the ground's log (it holds the tracked reference, no SIM_TRUTH)"
        raise RecordingError(f"{tlog} is {what}: {cmd} takes {tlog.parent / name}; "
                             f"replay this one with {other_cmd}")
    if config is None:
        cfg_path = tlog.parent / "config.yaml"
        if not cfg_path.is_file():
            raise RecordingError(f"replay needs the run's configuration: no config.yaml beside {tlog} "
                                 f"(give the one it was flown with: --config PATH)")
    else:
        cfg_path = Path(config)
        if not cfg_path.is_file() and (cfg_path.suffix or cfg_path.parent != Path(".")):
            raise RecordingError(f"--config {config}: no such file (the run's config.yaml, or a shipped "
                                 f"scenario's name)")
    try:
        cfg = load_config(cfg_path)
        copies = copied_inputs(tlog.parent, cfg)
        if copies:
            cfg = load_config(cfg_path, copies)
    except ConfigError as e:
        raise RecordingError(f"replay needs the run's configuration: {e}") from None
    return cfg, records


def copied_inputs(run_dir: Path, cfg: Config) -> dict:
    """Overrides pointing each input file of ``cfg`` at its copy in
    ``run_dir`` (``summary.json``'s ``run.inputs``: the key, the path the run
    read, the copy's name, its sha256), for the keys whose path is the one the
    run read; a copy whose content is not the recorded one is refused."""
    try:
        inputs = json.loads((run_dir / "summary.json").read_text())["run"]["inputs"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}                          # no summary (a run by hand, or cut short): the paths as named
    named = dict(input_files(cfg))
    over: dict = {}
    for e in inputs if isinstance(inputs, list) else []:
        if not isinstance(e, dict) or not e.get("copied_as") or named.get(e.get("key")) != e.get("path"):
            continue
        copy = run_dir / e["copied_as"]
        if not copy.is_file():
            continue
        if hashlib.sha256(copy.read_bytes()).hexdigest() != e.get("sha256"):
            raise RecordingError(f"{copy}: not the file the run read ({e['key']}): its sha256 differs from "
                                 f"the one summary.json records")
        node = over
        *parents, last = e["key"].split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = str(copy.resolve())
    return over
