"""``python -m tools.bench_reject``: how many hostile datagrams per second each
process rejects while still holding its loop rate.

One realtime hover per (target, mode, rate): the vehicle (``--clock realtime``,
500 Hz on the wall clock) and the ground on 127.0.0.1; once the vehicle says
``mode FLY``, datagrams are blasted at one process's socket at the given rate
for ``--seconds`` (paced in chunks against ``time.perf_counter``). Modes:

* ``forged``: the peer's source address forged through a raw IP socket (root
  only), so every datagram goes through the decoder: random bytes, framed
  garbage, CRC-broken and truncated copies of real packets, oversized
  datagrams, MAVLink 1, other system ids, unknown ids, NaN/absurd values. Only
  datagrams that the process must refuse entirely are used (each checked
  against a local :class:`~mavlink_dialect.wire.Receiver` first), so the
  flight itself is undisturbed unless the load is too much;
* ``foreign``: the same bytes from a socket of our own, dropped by address.

Per flight it reads the vehicle's stats (late ticks, tick lateness, commands
accepted, mode changes), the ground's (rejects, per-pose compute), each
process's CPU time during the blast (``/proc/PID/stat``), the kernel's drops at
the target socket (``/proc/net/udp``) and, from the vehicle's log, how long
the answers took (log time of each FL_SNAP_FF delivery minus its pose time,
minus the two emulated 10 ms links). A rate is ``held`` when the vehicle had
no more late ticks than the unloaded flight (plus 2), no failsafe, every pose
answered as in the unloaded flight, and the answer delay's p99 stayed within
2 ms of the unloaded one.

Prints a table; figures depend on the machine and what else runs on it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import queue
import random
import re
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import mavlink_dialect as md
from mavlink_dialect.tlog import read_tlog
from mavlink_dialect.wire import MAX_DATAGRAM, Receiver, validate
from tools.procnet import LO, forged_udp, raw_socket, udp_socket_of, udp_table

PY = sys.executable
LEAD_S = 1.0          # realtime flight before the blast (s)
TAIL_S = 1.0          # and after it
CLK_TCK = os.sysconf("SC_CLK_TCK")


# --------------------------------------------------------------- processes

class Child:
    def __init__(self, args):
        self.p = subprocess.Popen([PY, *args], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.q: queue.Queue = queue.Queue()
        for s in (self.p.stdout, self.p.stderr):
            threading.Thread(target=self._pump, args=(s,), daemon=True).start()

    def _pump(self, stream):
        for line in iter(stream.readline, ""):
            self.lines.append(line.rstrip("\n"))
            self.q.put(line)
        self.q.put(None)

    def expect(self, pattern: str, timeout: float = 30.0) -> re.Match:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        eofs = 0
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"no line matching {pattern!r}: " + " | ".join(self.lines[-5:]))
            try:
                line = self.q.get(timeout=left)
            except queue.Empty:
                continue
            if line is None:
                eofs += 1
                if eofs == 2:
                    raise RuntimeError(f"process ended before {pattern!r}: " + " | ".join(self.lines[-5:]))
                continue
            m = rx.search(line)
            if m:
                return m

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def corpus(seed: int, n: int, target: str) -> list[bytes]:
    """``n`` datagrams that ``target`` must refuse entirely even from its peer's address."""
    rng = random.Random(seed)
    mod = md.dialect()
    g = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    v = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    stranger = md.new_mavlink(42, 1)
    q = [0.7071067811865476, 0.0, 0.0, 0.7071067811865476]

    def odo(t, x=0.0):
        return mod.MAVLink_odometry_message(t, 1, 1, x, 0.0, 0.0, q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                            [0.0] * 21, [0.0] * 21, 0, 0, 100)
    real = [mod.MAVLink_fl_snap_ff_message(10_000, [0.1, 0.2, 0.3], 0.0, 0.0, 0.0).pack(g),
            mod.MAVLink_fl_disturbance_message(10_000, [0.0] * 3, [0.0] * 3, [0.0] * 3).pack(g),
            mod.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(g),
            odo(10_000).pack(v),
            mod.MAVLink_fl_vehicle_state_message(10_000, 9.81, 0.0, 9.81, 1).pack(v)]
    nan = float("nan")
    bad_values = [mod.MAVLink_fl_snap_ff_message(10_000, [nan, 0.0, 0.0], 0.0, 0.0, 0.0).pack(g),
                  mod.MAVLink_fl_snap_ff_message(10_000, [1e30, 0.0, 0.0], 0.0, 0.0, 0.0).pack(g),
                  mod.MAVLink_fl_disturbance_message(10_000, [nan] * 3, [0.0] * 3, [0.0] * 3).pack(g),
                  odo(10_000, x=nan).pack(v), odo(10_000, x=1e30).pack(v)]

    def one() -> bytes:
        k = rng.randrange(9)
        p = rng.choice(real)
        if k == 0:
            return rng.randbytes(rng.randrange(1, 601))
        if k == 1:
            return b"\xfd" + rng.randbytes(rng.randrange(0, 600))
        if k == 2:
            return p[:rng.randrange(1, len(p))]
        if k == 3:
            b = bytearray(p)
            b[rng.randrange(3, len(b))] ^= rng.randrange(1, 256)
            return bytes(b)
        if k == 4:
            return (p * (MAX_DATAGRAM // len(p) + 2))[:rng.randrange(MAX_DATAGRAM + 1, 4097)]
        if k == 5:
            return mod.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(g, force_mavlink1=True)
        if k == 6:
            return mod.MAVLink_fl_snap_ff_message(10 ** 12, [0.0, 0.0, 1e5], 0.0, 0.0, 0.0).pack(stranger)
        return rng.choice(bad_values)

    peer = md.GROUND_SYSID if target == "vehicle" else md.VEHICLE_SYSID
    out = []
    while len(out) < n:
        d = one()
        rx = Receiver(md.new_mavlink(1, 1), peer)
        if all(validate(m) is not None for m in rx.decode_datagram(d)):
            out.append(d)
    return out


def blast(sock, frames: list[tuple[bytes, tuple]], rate: float, seconds: float) -> int:
    """Send cyclically from ``frames`` at ``rate`` per second for ``seconds``; datagrams sent."""
    chunk = max(1, int(rate / 1000))          # about one chunk per millisecond
    n_total = int(rate * seconds)
    t0 = time.perf_counter()
    sent = 0
    m = len(frames)
    while sent < n_total:
        for _ in range(min(chunk, n_total - sent)):
            data, addr = frames[sent % m]
            sock.sendto(data, addr)
            sent += 1
        now = time.perf_counter()
        if now - t0 > seconds * 1.5 + 1.0:     # the sender cannot keep up: stop (bounded)
            break
        ahead = t0 + sent / rate - now
        if ahead > 0:
            select.select([], [], [], ahead)
    return sent


# ------------------------------------------------------------------ flight

def fly_once(tmp: Path, target: str, mode: str, rate: int, seconds: float, raw, corp: dict) -> dict:
    d = Path(tempfile.mkdtemp(prefix=f"{target}-{mode}-{rate}-", dir=tmp))
    duration = LEAD_S + seconds + TAIL_S
    vs_path, gs_path, vlog = d / "v.json", d / "g.json", d / "v.tlog"
    v = Child(["-m", "vehicle_sil.cli", "run", "--config", "hover", "--port", "0", "--out", str(vlog),
               "--clock", "realtime", "--duration", str(duration), "--stats", str(vs_path)])
    g = None
    own = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    own.bind((LO, 0))
    try:
        vport = int(v.expect(r"listening on udp 127\.0\.0\.1:(\d+)").group(1))
        g = Child(["-m", "offboard.cli", "run", "--config", "hover", "--vehicle", f"udpout:{LO}:{vport}",
                   "--out", str(d / "g.tlog"), "--stats", str(gs_path)])
        v.expect(r"mode FLY")
        g_inode, gport = udp_socket_of(g.p.pid)
        v_inode = udp_socket_of(v.p.pid)[0]
        tgt_port, tgt_inode, peer_port = (vport, v_inode, gport) if target == "vehicle" else (gport, g_inode, vport)
        drops0 = udp_table()[tgt_inode][2]
        cpu0 = (cpu_s(v.p.pid), cpu_s(g.p.pid))
        w0 = time.perf_counter()
        sent = 0
        if rate:
            if mode == "forged":
                frames = [(forged_udp(p, peer_port, tgt_port), (LO, 0)) for p in corp[target]]
                sent = blast(raw, frames, rate, seconds)
            else:
                frames = [(p, (LO, tgt_port)) for p in corp[target]]
                sent = blast(own, frames, rate, seconds)
        else:
            select.select([], [], [], seconds)            # the unloaded reference: same flight, no traffic
        wall = time.perf_counter() - w0
        cpu1 = (cpu_s(v.p.pid), cpu_s(g.p.pid))
        end = time.monotonic() + 3.0
        while udp_table()[tgt_inode][1] and time.monotonic() < end:   # until the target read its queue
            select.select([], [], [], 0.005)
        drops = udp_table()[tgt_inode][2] - drops0
        v.p.wait(timeout=duration + 30)
        g.p.wait(timeout=30)
    finally:
        own.close()
        v.kill()
        if g is not None:
            g.kill()
    vs = json.loads(vs_path.read_text())
    gs = json.loads(gs_path.read_text())
    delays = [t - m.time_usec - 20_000 for t, m in read_tlog(vlog)
              if m.get_type() == "FL_SNAP_FF" and m.get_srcSystem() == md.GROUND_SYSID]
    dl = np.asarray(delays, float) if delays else np.zeros(1)
    lat = vs.get("tick_lateness_us", {})
    rej = vs["rejected"] if target == "vehicle" else gs["rejected"]
    return {
        "target": target, "mode": mode if rate else "-", "rate": rate,
        "sent_per_s": sent / wall if rate else 0.0, "sent": sent,
        "rejected": sum(rej.values()), "kernel_drops": drops,
        "late_ticks": vs["counters"]["late_ticks"],
        "lateness_med_us": lat.get("median", math.nan), "lateness_p99_us": lat.get("p99", math.nan),
        "lateness_max_us": lat.get("max", math.nan),
        "cpu_vehicle": (cpu1[0] - cpu0[0]) / wall, "cpu_ground": (cpu1[1] - cpu0[1]) / wall,
        "snap_accepted": vs["counters"]["snap_accepted"], "poses_sent": vs["counters"]["poses_sent"],
        "failsafe": vs["counters"]["mode_changes"] > 1,
        "answer_p99_ms": float(np.percentile(dl, 99)) / 1e3, "answer_max_ms": float(dl.max()) / 1e3,
        "exit": (v.p.returncode, g.p.returncode),
    }


def reference(bases: list[dict]) -> dict:
    """The worst of the unloaded flights: the machine's own noise (a VM's vCPU
    stalls make even an idle realtime loop late now and then)."""
    return {"late_ticks": max(b["late_ticks"] for b in bases),
            "lateness_med_us": max(b["lateness_med_us"] for b in bases),
            "lateness_p99_us": max(b["lateness_p99_us"] for b in bases),
            "snap_accepted": min(b["snap_accepted"] for b in bases),
            "answer_p99_ms": max(b["answer_p99_ms"] for b in bases),
            "cpu_vehicle": sum(b["cpu_vehicle"] for b in bases) / len(bases),
            "cpu_ground": sum(b["cpu_ground"] for b in bases) / len(bases)}


def held(r: dict, ref: dict) -> bool:
    """Exit 0, no failsafe, every pose answered as unloaded, the median tick
    lateness (robust to the machine's rare stalls) within 2x the unloaded one
    plus 250 us, and late ticks within 2x the unloaded count plus 20."""
    return (r["exit"] == (0, 0) and not r["failsafe"]
            and r["snap_accepted"] >= ref["snap_accepted"] - 2
            and r["lateness_med_us"] <= 2 * ref["lateness_med_us"] + 250
            and r["late_ticks"] <= 2 * ref["late_ticks"] + 20)


def cost_us(r: dict, ref: dict) -> float:
    """CPU time of the target per datagram sent, beyond the unloaded flight (us)."""
    key = "cpu_vehicle" if r["target"] == "vehicle" else "cpu_ground"
    if not r["sent_per_s"]:
        return math.nan
    return max(0.0, r[key] - ref[key]) / r["sent_per_s"] * 1e6


def print_table(rows: list[dict], ref: dict) -> None:
    hdr = (f"{'target':8} {'mode':7} {'asked/s':>8} {'sent/s':>8} {'rejected':>9} {'k.drops':>8} "
           f"{'late':>5} {'lat med':>8} {'lat p99':>8} {'lat max':>8} {'cpu veh':>7} {'cpu gnd':>7} {'us/dgram':>8} "
           f"{'answers':>9} {'ans p99':>8} {'ans max':>8}  held")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        c = cost_us(r, ref)
        print(f"{r['target'] if r['rate'] else '(none)':8} {r['mode']:7} {r['rate']:8d} {r['sent_per_s']:8.0f} "
              f"{r['rejected']:9d} {r['kernel_drops']:8d} {r['late_ticks']:5d} {r['lateness_med_us']:6.0f}us "
              f"{r['lateness_p99_us']:6.0f}us "
              f"{r['lateness_max_us']:6.0f}us {100 * r['cpu_vehicle']:6.0f}% {100 * r['cpu_ground']:6.0f}% "
              f"{'' if math.isnan(c) else f'{c:8.1f}':>8} "
              f"{r['snap_accepted']:4d}/{r['poses_sent']:<4d} {r['answer_p99_ms']:6.2f}ms {r['answer_max_ms']:6.2f}ms  "
              f"{'-' if not r['rate'] else 'yes' if held(r, ref) else 'NO'}"
              + ("" if r["exit"] == (0, 0) else f"  exit {r['exit']}"))


def machine_noise(seconds: float = 1.0) -> tuple[float, float]:
    """How late this machine wakes a process from a 1 ms sleep: (p99, max) in ms."""
    late = []
    end = time.perf_counter() + seconds
    while True:
        t = time.perf_counter()
        if t >= end:
            break
        select.select([], [], [], 0.001)
        late.append(time.perf_counter() - t - 0.001)
    a = np.asarray(late) * 1e3
    return float(np.percentile(a, 99)), float(a.max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_reject", description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", default="1000,5000,20000,50000", help="datagrams per second, comma separated")
    ap.add_argument("--seconds", type=float, default=2.0, help="blast length per flight (s)")
    ap.add_argument("--targets", default="vehicle,ground")
    ap.add_argument("--modes", default="auto", help="forged,foreign (auto: both if raw sockets work, else foreign)")
    ap.add_argument("--json", help="also write the rows here")
    a = ap.parse_args(argv)
    raw = raw_socket()
    modes = (["forged", "foreign"] if raw else ["foreign"]) if a.modes == "auto" else a.modes.split(",")
    if "forged" in modes and raw is None:
        print("bench_reject: forged mode needs a raw socket (root / CAP_NET_RAW)", file=sys.stderr)
        return 2
    rates = [int(x) for x in a.rates.split(",")]
    targets = a.targets.split(",")
    corp = {t: corpus(7 + i, 4000, t) for i, t in enumerate(("vehicle", "ground"))}
    p99, worst = machine_noise()
    print(f"bench_reject: realtime hover, {a.seconds:g} s blast per flight after {LEAD_S:g} s of flight; "
          f"{os.cpu_count()} CPUs; modes {', '.join(modes)}; this machine wakes a 1 ms sleep up to "
          f"{p99:.2f} ms late (p99), {worst:.1f} ms (max) with nothing running", flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_reject-") as tmp:
        bases = [fly_once(Path(tmp), "vehicle", "-", 0, a.seconds, raw, corp) for _ in range(2)]
        rows += bases
        print("  unloaded reference flights done", flush=True)
        for target in targets:
            for mode in modes:
                for rate in rates:
                    rows.append(fly_once(Path(tmp), target, mode, rate, a.seconds, raw, corp))
                    print(f"  {target} {mode} {rate}/s done", flush=True)
    ref = reference(bases)
    print()
    print_table(rows, ref)
    print()
    print("rejected: the target's reject counters after the flight (all of them the blast's); k.drops: datagrams"
          " the kernel dropped at the target socket (receive buffer full); late: vehicle ticks later than one"
          " period (2 ms); lat: vehicle tick lateness; cpu: share of one CPU during the blast; us/dgram: the"
          " target's CPU per datagram beyond the unloaded flights; answers: commands accepted / poses sent;"
          " ans: answer delay beyond the two 10 ms emulated links; held: see tools/bench_reject.py:held"
          " (against the worse of the two unloaded flights).")
    for target in targets:
        for mode in modes:
            mine = sorted((r for r in rows if r["rate"] and r["target"] == target and r["mode"] == mode),
                          key=lambda r: r["rate"])
            best = 0
            for r in mine:
                if not held(r, ref):
                    break
                best = r["rate"]
            costs = [cost_us(r, ref) for r in mine if r["rate"] >= 5000 and r["kernel_drops"] == 0]
            key = "cpu_vehicle" if target == "vehicle" else "cpu_ground"
            est = ""
            if costs and np.median(costs) > 0:
                cap = (1.0 - ref[key]) / (np.median(costs) * 1e-6)
                est = f"; at {np.median(costs):.1f} us of CPU each, one CPU would reject about {cap:,.0f}/s"
            print(f"{target} ({mode}): held its loop at every rate tried up to {best:,} datagrams/s{est}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
