"""A sweep worker's flights started by fork from a process that has already
imported both nodes and loaded their compiled kernels.

A flight is two OS processes. Started as ``python -m vehicle_sil.cli`` and
``python -m offboard.cli``, each pays the interpreter's start, the imports
(numpy, pymavlink's generated dialect) and numba's import and cache load
before it flies: about 0.7 s of the ground's start is on every flight's
critical path, most of a short R3 trial. A pool worker flies many flights
(``tools/backends.py``), so it pays that once (:func:`preload`) and then
forks each of a flight's processes (:func:`start`): the child runs the same
``main`` the command line runs, with the same arguments, in its own process
group, killed with the worker (PR_SET_PDEATHSIG), with its stdout and stderr
on pipes, exactly as ``tools/flight.py`` starts them with ``subprocess``.
The two are still two processes talking MAVLink over UDP; nothing in a
flight's maths differs (``tests/test_forkstart.py`` checks SIM_TRUTH bit for bit).

Both ways of starting a child arm the same death signal (:func:`arm_death_signal`).

Only a process that called :func:`preload` forks (a sweep's pool worker: one
thread, nothing of its own open). A single ``quadfl fly`` gains nothing by it
(it would pay the same imports before forking) and starts its processes as
before; so does a Ray worker (many threads: fork is not safe there).
"""
from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import threading
import time

#: the command line's modules a child may run, and the name each says its errors with
_MAINS = {"vehicle_sil.cli": "vehicle-sil", "offboard.cli": "offboard"}

_ready = False


def preload() -> None:
    """Import what both nodes import and load their compiled kernels (numba's
    cache: ``vehicle_sil/kernels.py``, ``offboard/issgpr.py``); from now on
    :func:`ready`, and all of it frozen (``gc.freeze``). Nothing here reads a
    configuration or opens a socket."""
    global _ready
    import mavlink_dialect as md
    import offboard.cli
    import offboard.node  # noqa: F401
    import vehicle_sil.cli
    import vehicle_sil.node  # noqa: F401
    from offboard import issgpr
    from vehicle_sil import kernels
    md.dialect()
    kernels.load()
    issgpr._kernels()
    # what the flights inherit, out of the collector's reach: each child's own collection at its
    # start (the nodes' run) then walks only what it made, and touches no inherited page
    gc.collect()
    gc.freeze()
    _ready = True


def ready() -> bool:
    """Whether this process preloaded, so that :func:`start` may fork it."""
    return _ready


_prctl = None
PR_SET_PDEATHSIG = 1


def set_death_signal(sig: int) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies
    (PR_SET_PDEATHSIG, Linux). Imports nothing once :func:`arm_death_signal`
    has looked ``prctl`` up; ``OSError`` or ``AttributeError`` where there is none."""
    if _prctl is None:
        arm_death_signal()
    _prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)


def die_with_parent() -> None:
    """In a flight's child before exec: SIGKILL when the process that started it dies
    (PR_SET_PDEATHSIG, Linux), however it died; a killed sweep leaves no flight behind.
    The function is looked up in the parent (:func:`arm_death_signal`): the child of
    a threaded process must not import between fork and exec (the import lock).

    SIGINT goes back to its default: it is how this front end stops a flight
    (``tools/flight.py``: ``_supervise``, ``_stop_children``), and a child that inherited it
    ignored (``nohup quadfl ...``, a script's ``quadfl ... &``) would not stop;
    a vehicle waiting for a ground that died before its hello then waited for the
    backstop. The children are in their own process group, so a terminal's Ctrl-C
    still reaches only this front end, which keeps what it inherited."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    set_death_signal(signal.SIGKILL)


def arm_death_signal():
    global _prctl
    if _prctl is None:
        import ctypes
        _prctl = ctypes.CDLL(None).prctl
    return die_with_parent


class ForkedChild:
    """What ``tools/flight.py`` uses of ``subprocess.Popen`` (``pid``,
    ``stdout``, ``stderr``, ``returncode``, ``poll``, ``wait``,
    ``send_signal``, ``kill``) for a forked child. As Popen does, one lock
    guards the reaping, so a thread blocked in :meth:`wait` and another
    polling never reap the child twice."""

    def __init__(self, pid: int, args: list[str], stdout, stderr):
        self.pid = pid
        self.args = args
        self.stdout = stdout
        self.stderr = stderr
        self.returncode: int | None = None
        self._lock = threading.Lock()

    def _reap(self, flags: int) -> None:
        try:
            pid, status = os.waitpid(self.pid, flags)
        except ChildProcessError:          # reaped by someone else (it cannot be: ours only)
            pid, status = self.pid, 255 << 8
        if pid == self.pid:
            self.returncode = os.waitstatus_to_exitcode(status)

    def poll(self) -> int | None:
        if self.returncode is None and self._lock.acquire(False):
            try:
                if self.returncode is None:
                    self._reap(os.WNOHANG)
            finally:
                self._lock.release()
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if timeout is None:
            with self._lock:
                if self.returncode is None:
                    self._reap(0)
            return self.returncode
        end = time.monotonic() + timeout
        delay = 0.0005
        while self.poll() is None:         # as Popen.wait(timeout): a poll, growing pauses
            left = end - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(min(delay, left, 0.05))
            delay *= 2
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


_STOPS = {signal.SIGINT, signal.SIGTERM}


def start(cmd: list[str], env: dict, children: list | None = None) -> ForkedChild:
    """``cmd`` (``[python, "-m", MODULE, *args]``, as ``tools/flight.py``
    builds it) run in a forked child: its ``main(args)`` through the same
    ``run_main`` as the command line, so errors, Ctrl-C and exit codes are
    the command line's. ``env`` becomes the child's environment. The child is
    appended to ``children`` (the list the caller stops on an error) before a
    stop (SIGINT, SIGTERM: the pool worker's Stopped) can land, so that one
    coming while it forks finds the child there; the child ends at once if
    this process died before its death signal was armed."""
    if not _ready:
        raise RuntimeError("forkstart.start before preload")
    if len(cmd) < 3 or cmd[1] != "-m" or cmd[2] not in _MAINS:
        raise ValueError(f"forkstart cannot start {cmd[:3]}")
    module, args = cmd[2], cmd[3:]
    out_r, out_w = os.pipe()
    err_r, err_w = os.pipe()
    parent = os.getpid()
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)
    try:
        pid = os.fork()
        if pid == 0:                                # the child: never returns
            code = 1
            try:
                os.close(out_r)
                os.close(err_r)
                code = _child(module, args, env, out_w, err_w, parent, old_mask)
            finally:
                os._exit(code)
        os.close(out_w)
        os.close(err_w)
        child = ForkedChild(pid, cmd, os.fdopen(out_r, "r"), os.fdopen(err_r, "r"))
        if children is not None:
            children.append(child)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    return child


def _child(module: str, args: list[str], env: dict, out_w: int, err_w: int, parent: int, mask) -> int:
    os.setpgid(0, 0)                                # its own process group, as process_group=0
    arm_death_signal()()                            # SIGINT to default; SIGKILL with the worker
    for sig in (signal.SIGTERM, signal.SIGALRM, signal.SIGCHLD):
        signal.signal(sig, signal.SIG_DFL)          # the pool worker's own handlers
    if os.getppid() != parent:                      # the worker died before the death signal was armed
        return 143
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    os.dup2(out_w, 1)
    os.dup2(err_w, 2)
    os.close(out_w)
    os.close(err_w)
    # fresh stream objects: a thread of the parent may have held the old ones' locks at the fork
    sys.stdout = open(1, "w", closefd=False)                # noqa: SIM115 - the process's own, to its end
    sys.stderr = open(2, "w", buffering=1, closefd=False)   # noqa: SIM115
    if env is not os.environ:
        os.environ.clear()
        os.environ.update(env)
    mod = sys.modules.get(module) or __import__(module, fromlist=["main"])
    from tools import cli
    cli._interrupt_raised = False
    sys.argv = [mod.__file__, *args]
    try:
        cli.run_main(_MAINS[module], lambda: mod.main(args), mod._user_errors)
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except Exception:  # noqa: BLE001, S110 - a closed pipe: nothing more to say
            pass
    return code
