"""A recorded run as both replay tools read it: its telemetry log and the
resolved configuration it was flown with (``config.yaml`` beside the log)."""
from __future__ import annotations

from pathlib import Path

import mavlink_dialect as md
from configs.schema import Config, ConfigError, load_config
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
            if m.get_srcSystem() == md.GROUND_SYSID:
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
    except ConfigError as e:
        raise RecordingError(f"replay needs the run's configuration: {e}") from None
    return cfg, records
