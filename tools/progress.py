"""A sweep's progress: flights done, running and failed, and the ETA. On a
terminal a tqdm bar; without one (a log file, CI) one plain line per finished
flight, so nothing is redrawn into a file."""
from __future__ import annotations

import sys
import time


def _eta(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    from tqdm import tqdm
    return tqdm.format_interval(seconds)


class Progress:
    def __init__(self, total: int, skipped: int, capacity: int, label: str = "sweep", stream=None):
        self.total, self.done, self.failed = total, skipped, 0
        self.skipped = skipped
        self.capacity = capacity
        self.label = label
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.bar = None
        if self.stream.isatty():
            from tqdm import tqdm
            tqdm.monitor_interval = 0            # no monitor thread: the local pool forks after this
            self.bar = tqdm(total=total, initial=skipped, desc=label, unit="flight", file=self.stream,
                            dynamic_ncols=True, leave=True)
            self._postfix()
        elif skipped:
            print(f"{label}: {skipped} of {total} flights already complete, skipped", file=self.stream, flush=True)

    def running(self) -> int:
        return min(self.capacity, self.total - self.done)

    def _postfix(self) -> None:
        self.bar.set_postfix_str(f"running {self.running()}, failed {self.failed}")

    def eta_s(self) -> float | None:
        flown = self.done - self.skipped
        if flown <= 0:
            return None
        return (time.monotonic() - self.t0) / flown * (self.total - self.done)

    def point_done(self, rec: dict) -> None:
        self.done += 1
        if rec["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)
            if rec["status"] != "ok":
                self.bar.write(f"{self.label}: {rec['folder']} failed: {rec['error']}", file=self.stream)
            return
        what = "ok" if rec["status"] == "ok" else f"FAILED: {rec['error']}"
        print(f"[{self.done}/{self.total}] done {self.done}, running {self.running()}, failed {self.failed}, "
              f"eta {_eta(self.eta_s())}: {rec['folder']} {what}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
