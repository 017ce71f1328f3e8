"""A serial cable in the SIL: two pseudo-terminal pairs whose masters are
relayed by a thread, so that a process on one slave path talks to a process
on the other as over a null-modem cable. Both slaves are put in raw mode
(``tty.setraw``: no echo, no line discipline, every byte passes).

A pseudo-terminal ignores baud: the serial transport paces its own writes
(mavlink_dialect/transport.py). The relay can damage the line on purpose
(``flip``: probability a byte has one bit flipped; ``drop``: probability a
byte is lost), seeded, and counts what it did: the hostile-line test."""
from __future__ import annotations

import os
import random
import select
import threading
import tty


class PtyRelay:
    """``with PtyRelay() as r:`` ... ``r.paths`` (the two slave paths) ...

    The relay keeps its own slave descriptors open for its lifetime, so that a
    master never reads EIO before (or between) a process opening its side."""

    def __init__(self, flip: float = 0.0, drop: float = 0.0, seed: int = 0):
        self.flip = flip
        self.drop = drop
        self.rng = random.Random(seed)
        self.masters: list[int] = []
        self.slaves: list[int] = []
        self.paths: list[str] = []
        for _ in range(2):
            m, s = os.openpty()
            tty.setraw(s)
            tty.setraw(m)
            os.set_blocking(m, False)
            self.masters.append(m)
            self.slaves.append(s)
            self.paths.append(os.ttyname(s))
        self.bytes = [0, 0]          # relayed a -> b, b -> a
        self.flipped = [0, 0]
        self.dropped = [0, 0]
        self._stop_r, self._stop_w = os.pipe()
        self._thread = threading.Thread(target=self._run, name="pty-relay", daemon=True)

    def start(self) -> PtyRelay:
        self._thread.start()
        return self

    def __enter__(self) -> PtyRelay:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def _damage(self, data: bytes, k: int) -> bytes:
        if not self.flip and not self.drop:
            return data
        rnd = self.rng.random
        out = bytearray()
        for b in data:
            if self.drop and rnd() < self.drop:
                self.dropped[k] += 1
                continue
            if self.flip and rnd() < self.flip:
                b ^= 1 << self.rng.randrange(8)
                self.flipped[k] += 1
            out.append(b)
        return bytes(out)

    def _run(self) -> None:
        a, b = self.masters
        pending = {a: bytearray(), b: bytearray()}       # bytes waiting to be written to that master
        other = {a: b, b: a}
        while True:
            wfds = [fd for fd, q in pending.items() if q]
            r, w, _ = select.select([a, b, self._stop_r], wfds, [], 1.0)
            if self._stop_r in r:
                return
            for fd in r:
                try:
                    data = os.read(fd, 65536)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:          # EIO: no process on that side just now
                    continue
                if data:
                    k = 0 if fd == a else 1
                    self.bytes[k] += len(data)
                    pending[other[fd]] += self._damage(data, k)
            for fd in w:
                q = pending[fd]
                try:
                    n = os.write(fd, q)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    q.clear()
                    continue
                del q[:n]

    def stats(self) -> dict:
        return {"paths": list(self.paths), "bytes": {"a_to_b": self.bytes[0], "b_to_a": self.bytes[1]},
                "flipped": {"a_to_b": self.flipped[0], "b_to_a": self.flipped[1]},
                "dropped": {"a_to_b": self.dropped[0], "b_to_a": self.dropped[1]}}

    def close(self) -> None:
        if self._thread.is_alive():
            os.write(self._stop_w, b"x")
            self._thread.join(timeout=5)
        for fd in self.masters + self.slaves + [self._stop_r, self._stop_w]:
            try:
                os.close(fd)
            except OSError:
                pass
        self.masters, self.slaves = [], []


def main(argv=None) -> int:
    """``python -m tools.ptyrelay [--flip P] [--drop P] [--seed N]``: a damaging
    serial cable for two processes started by hand (README, "Serial radio").
    Prints the two paths, relays until Ctrl-C, then says what it did."""
    import argparse
    import threading

    ap = argparse.ArgumentParser(prog="ptyrelay", description="Two pseudo-terminals relayed as a null-modem "
                                 "cable, optionally damaging the bytes: for a vehicle-sil and an offboard "
                                 "started by hand on serial:PATH:BAUD endpoints. Runs until Ctrl-C.")
    ap.add_argument("--flip", type=float, default=0.0, help="probability that a byte gets one bit flipped")
    ap.add_argument("--drop", type=float, default=0.0, help="probability that a byte is lost")
    ap.add_argument("--seed", type=int, default=0, help="seed of the damage")
    args = ap.parse_args(argv)
    for name in ("flip", "drop"):
        v = getattr(args, name)
        if not 0.0 <= v < 1.0:
            ap.error(f"--{name} must be a probability in [0, 1), got {v}")
    relay = PtyRelay(args.flip, args.drop, args.seed).start()
    try:
        print(f"ptyrelay: {relay.paths[0]} <-> {relay.paths[1]} (flip {args.flip:g}, drop {args.drop:g} "
              f"per byte); Ctrl-C ends it", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            s = relay.stats()
            print(f"ptyrelay: interrupted; relayed {s['bytes']['a_to_b']} + {s['bytes']['b_to_a']} bytes, "
                  f"flipped {s['flipped']['a_to_b']} + {s['flipped']['b_to_a']}, "
                  f"dropped {s['dropped']['a_to_b']} + {s['dropped']['b_to_a']} (first path to second + back)",
                  flush=True)
            return 130
    finally:
        relay.close()
    return 0


if __name__ == "__main__":
    from tools.cli import run_main
    run_main("ptyrelay", main)
