"""``python -m tools.bench_framer``: what the serial transport's MAVLink stream
framer (mavlink_dialect/transport.py) costs per frame, on a clean line and on
a damaged one, fed in the chunk sizes a non-blocking read returns. Prints
figures; no test times anything."""
from __future__ import annotations

import argparse
import random
import timeit

import mavlink_dialect as md
from mavlink_dialect.transport import StreamFramer, message_table


def _downlink(mod, n: int) -> list[bytes]:
    """What the vehicle sends per pose: FL_VEHICLE_STATE and ODOMETRY (33 + 245 B)."""
    mav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    out = []
    for k in range(n):
        out.append(md.pack(mod.MAVLink_fl_vehicle_state_message(k, 9.8, 0.1, 9.8, 1), mav))
        out.append(md.pack(mod.MAVLink_odometry_message(
            k, 1, 1, 0.1, 0.2, -1.0, [1.0, 0.0, 0.0, 0.0], 0.01, 0.02, 0.03, 0.1, 0.2, 0.3,
            [2.5e-7] * 21, [2.5e-5] * 21, 0, mod.MAV_ESTIMATOR_TYPE_MOCAP, 100), mav))
    return out


def _uplink(mod, n: int) -> list[bytes]:
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    return [md.pack(mod.MAVLink_fl_snap_ff_message(k, [0.5, -1.0, 2.0], 0.25, -0.125, 1.5), mav) for k in range(n)]


def _damage(data: bytes, per_byte: float, seed: int = 1) -> bytes:
    rng = random.Random(seed)
    out = bytearray()
    for b in data:
        r = rng.random()
        if r < per_byte / 2:
            continue                                   # dropped
        if r < per_byte:
            b ^= 1 << rng.randrange(8)                 # flipped
        out.append(b)
    return bytes(out)


def measure(table: dict, data: bytes, chunk: int, repeat: int) -> tuple[float, int, dict]:
    def run():
        fr = StreamFramer(table)
        n = 0
        for i in range(0, len(data), chunk):
            n += len(fr.feed(data[i:i + chunk]))
        run.frames, run.drops = n, fr.drops.as_dict()
    times = timeit.repeat(run, number=1, repeat=repeat)
    return min(times), run.frames, run.drops


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench_framer", description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=2000, help="frames per stream (default 2000)")
    ap.add_argument("--repeat", type=int, default=5, help="repeats, the best taken (default 5)")
    args = ap.parse_args(argv)
    mod = md.dialect()
    table = message_table(mod)
    print("stream framer (mavlink_dialect/transport.py), best of", args.repeat, "repeats")
    print(f"   {'stream':34s} {'chunk':>6s} {'frames':>7s} {'us/frame':>9s} {'ns/byte':>8s}  drops")
    for name, frames in (("downlink (33 + 245 B per pose)", _downlink(mod, args.frames // 2)),
                         ("uplink FL_SNAP_FF (36 B)", _uplink(mod, args.frames))):
        clean = b"".join(frames)
        for label, data in (("clean", clean), ("damaged 1e-3/byte", _damage(clean, 1e-3))):
            for chunk in (64, 4096):
                t, n, drops = measure(table, data, chunk, args.repeat)
                bad = {k: v for k, v in drops.items() if v}
                print(f"   {name + ', ' + label:34.34s} {chunk:6d} {n:7d} {t / max(n, 1) * 1e6:9.2f} "
                      f"{t / len(data) * 1e9:8.1f}  {bad or '-'}")
    print("   (the CRC is mavlink_dialect.crc.crc16: fastcrc's C loop when installed, else Python byte by byte)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
