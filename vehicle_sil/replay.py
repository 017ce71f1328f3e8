"""``vehicle-sil replay RUN_DIR/vehicle.tlog``: feed a recorded uplink into a
fresh vehicle and check that it flies the same flight.

The vehicle's log holds every uplink packet at the time the link delivered it
to the law; the fresh vehicle (the same :class:`~vehicle_sil.node.VehicleNode`,
with a socket that carries nothing) gets exactly those packets at exactly
those times, with the run's configuration and seed, so its ``SIM_TRUTH`` must
match the recording record for record. The link model is not consulted: what
it decided is already in the log.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import mavlink_dialect as md
from configs.recording import VEHICLE_LOG, RecordingError, load_recording
from mavlink_dialect.tlog import read_tlog
from mavlink_dialect.transport import NullTransport


ReplayError = RecordingError


def replay_vehicle(tlog: Path, config: Path | None = None, out: Path | None = None) -> dict:
    from vehicle_sil.node import VehicleNode
    cfg, records = load_recording(tlog, config, expect=VEHICLE_LOG)
    truth = [m.get_msgbuf() for _, m in records if m.get_type() == "SIM_TRUTH"]
    if not truth:
        raise ReplayError(f"{tlog}: no SIM_TRUTH records (not a vehicle log of this project, or another dialect)")
    uplink = [(t, m) for t, m in records if m.get_srcSystem() in md.GROUND_SYSIDS and t > 0]
    flown_s = max(t for t, m in records if m.get_type() == "SIM_TRUTH") / 1e6
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory()
        out = Path(tmp.name) / "replay.tlog"
    node = VehicleNode(cfg, NullTransport(), str(out))
    node.replaying = True
    node.peer = None
    for t, m in uplink:
        node.up_line.push(t, (bytes(m.get_msgbuf()), m))
    node.n_ticks = min(node.n_ticks, int(round(flown_s * 1e6 / node.tick_us)) + 1)
    node.run()
    fresh = [m.get_msgbuf() for _, m in read_tlog(out) if m.get_type() == "SIM_TRUTH"]
    first = next((k for k, (a, b) in enumerate(zip(truth, fresh)) if a != b), None)
    if tmp is not None:
        tmp.cleanup()
    return {"recorded": len(truth), "replayed": len(fresh), "uplink_packets": len(uplink),
            "first_difference": first,
            "identical": first is None and len(truth) == len(fresh)}


def main_replay(tlog: str, config: str | None = None, out: str | None = None) -> int:
    r = replay_vehicle(Path(tlog), Path(config) if config else None, Path(out) if out else None)
    print(f"vehicle-sil replay: {r['uplink_packets']} uplink packets fed in; SIM_TRUTH {r['replayed']} records "
          f"replayed, {r['recorded']} recorded: "
          + ("identical" if r["identical"] else
             (f"first difference at record {r['first_difference']} (t = {r['first_difference'] * 0.002:.3f} s)"
              if r["first_difference"] is not None else "different lengths")))
    return 0 if r["identical"] else 1
