"""``offboard replay RUN_DIR/offboard.tlog``: feed a recorded downlink into a
fresh ground process and compare what it sends with what was recorded.

The recorded downlink is every packet the vehicle sent that the ground logged
(ODOMETRY, FL_VEHICLE_STATE, HEARTBEAT, STATUSTEXT), in log order; the fresh
ground (the same :class:`~offboard.node.GroundNode` logic, its socket
replaced by a list) answers them; its answers are compared, message for
message, with the ground's recorded transmissions in their decoded fields
(sequence numbers and signatures differ by nature, and the start-up handshake
is not part of the flight). In lockstep they match exactly; a difference is
reported by time and field.
"""
from __future__ import annotations

import math
from pathlib import Path

import mavlink_dialect as md
from mavlink_dialect.transport import NullTransport
from configs.recording import GROUND_LOG, RecordingError, load_recording

_FLIGHT = ("FL_SNAP_FF", "FL_DISTURBANCE", "FL_ATTITUDE_TARGET", "HEARTBEAT")


ReplayError = RecordingError


def _fields(msg) -> dict:
    d = msg.to_dict()
    d.pop("mavpackettype", None)
    return d


def _same(a, b) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def replay_ground(tlog: Path, config: Path | None = None) -> dict:
    from offboard.node import GroundNode
    cfg, records = load_recording(tlog, config, expect=GROUND_LOG)
    if not records:
        raise ReplayError(f"{tlog}: no MAVLink records of our dialect (not a tlog, or another dialect)")
    downlink = [(t, m) for t, m in records if m.get_srcSystem() in (md.VEHICLE_SYSID, md.MOCAP_SYSID)]
    recorded = [(t, m) for t, m in records
                if (m.get_srcSystem(), m.get_srcComponent()) in md.GROUND_IDS     # today's, or a recording's from before
                and m.get_type() in _FLIGHT]
    if not any(m.get_type() == "ODOMETRY" for _, m in downlink):
        raise ReplayError(f"{tlog}: holds no ODOMETRY from the vehicle: not a ground log of this project")
    node = GroundNode(cfg, NullTransport(), None, "/dev/null")
    node.replayed = []
    for _, msg in downlink:
        if msg.get_type() == "FL_HELLO":
            continue
        node._on_message(msg)
        if node.done:
            break
    fresh = [(t, m) for t, m in node.replayed if m.get_type() in _FLIGHT]
    # the handshake's heartbeats are stamped 0 and depend on wall time: drop them on both sides
    rec = [(t, m) for t, m in recorded if t > 0]
    new = [(t, m) for t, m in fresh if t > 0]
    diffs = []
    for k, ((t1, a), (t2, b)) in enumerate(zip(rec, new)):
        if a.get_type() != b.get_type() or t1 != t2:
            diffs.append({"index": k, "t_us": t1, "field": "type/time",
                          "recorded": f"{a.get_type()}@{t1}", "replayed": f"{b.get_type()}@{t2}"})
            continue
        fa, fb = _fields(a), _fields(b)
        for key in fa:
            if not _same(fa[key], fb.get(key)):
                diffs.append({"index": k, "t_us": t1, "type": a.get_type(), "field": key,
                              "recorded": fa[key], "replayed": fb.get(key)})
    if len(rec) != len(new):
        diffs.append({"index": min(len(rec), len(new)), "field": "count",
                      "recorded": len(rec), "replayed": len(new)})
    node.tlog.close()
    return {"recorded": len(rec), "replayed": len(new), "differences": diffs,
            "poses": node.counts["poses"]}


def main_replay(tlog: str, config: str | None = None) -> int:
    r = replay_ground(Path(tlog), Path(config) if config else None)
    d = r["differences"]
    print(f"offboard replay: {r['poses']} poses fed in; {r['replayed']} messages sent, "
          f"{r['recorded']} recorded; {len(d)} differences")
    for x in d[:20]:
        where = f"t = {x['t_us'] / 1e6:.6f} s" if "t_us" in x else ""
        print(f"  {where} {x.get('type', '')} {x['field']}: recorded {x['recorded']!r}, replayed {x['replayed']!r}")
    if len(d) > 20:
        print(f"  ... and {len(d) - 20} more")
    return 0 if not d else 1
