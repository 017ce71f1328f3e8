"""A recorded run as both replay tools read it: its telemetry log and the
resolved configuration it was flown with (``config.yaml`` beside the log)."""
from __future__ import annotations

from pathlib import Path

from configs.schema import Config, ConfigError, load_config
from mavlink_dialect.tlog import TlogError, read_tlog


class RecordingError(ValueError):
    """A recording that cannot be replayed, worded as one line."""


def load_recording(tlog: str | Path, config: str | Path | None = None) -> tuple[Config, list]:
    """``(cfg, records)`` of a run's tlog; ``records`` as ``read_tlog`` yields them."""
    tlog = Path(tlog)
    if not tlog.is_file():
        raise RecordingError(f"{tlog}: no such file")
    cfg_path = Path(config) if config else tlog.parent / "config.yaml"
    try:
        cfg = load_config(cfg_path)
    except ConfigError as e:
        raise RecordingError(f"replay needs the run's configuration: {e}") from None
    try:
        records = list(read_tlog(tlog))
    except TlogError as e:
        raise RecordingError(str(e)) from None
    return cfg, records
