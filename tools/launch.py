"""The console scripts of pyproject.toml (``quadfl``, ``vehicle-sil``,
``offboard``). Each takes over Ctrl-C before it imports its front end, whose
imports (numpy, scipy, matplotlib, the generated dialect) take a good part of
a second: a Ctrl-C during them ends the process with one line, not a
traceback. ``python -m`` of a front end does the same at the top of its module."""
from __future__ import annotations

import _signal  # builtin: no path finder to ask (an import of ours costs milliseconds)
import os
import sys

if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
    # one line until the front end's own handler (tools.cli) takes over, below
    _prog = os.path.basename(sys.argv[0]) or "quadfl"
    _signal.signal(_signal.SIGINT, lambda s, f: (os.write(2, f"{_prog}: interrupted\n".encode()), os._exit(130)))

from tools.cli import quiet_interrupts  # noqa: E402


def quadfl() -> None:
    quiet_interrupts("quadfl")
    from tools.quadfl import entry
    entry()


def vehicle_sil() -> None:
    quiet_interrupts("vehicle-sil")
    from vehicle_sil.cli import entry
    entry()


def offboard() -> None:
    quiet_interrupts("offboard")
    from offboard.cli import entry
    entry()
