"""What a new user types and sees: help on every flag without markup,
``--version`` on every command, ``quadfl scenarios``, the commands' error
prefixes, and Ctrl-C at any moment as one line (tools/cli.py, tools/launch.py,
the three front ends)."""
import argparse
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from configs.schema import scenario_description, shipped_scenarios
from tools.provenance import version

PY = sys.executable
REPO = Path(__file__).resolve().parents[1]
PROGS = {"quadfl": "tools.quadfl", "vehicle-sil": "vehicle_sil.cli", "offboard": "offboard.cli"}
LAUNCHER = {"quadfl": "quadfl", "vehicle-sil": "vehicle_sil", "offboard": "offboard"}


def parsers():
    from offboard.cli import build_parser as offboard_parser
    from tools.quadfl import build_parser as quadfl_parser
    from vehicle_sil.cli import build_parser as vehicle_parser
    return {"quadfl": quadfl_parser(), "vehicle-sil": vehicle_parser(), "offboard": offboard_parser()}


def walk(parser: argparse.ArgumentParser):
    """``parser`` and every subcommand's parser under it, depth first."""
    yield parser
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub in a.choices.values():
                yield from walk(sub)


def run(*args, timeout=60, **kw):
    return subprocess.run([PY, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=kw.pop("cwd", REPO), **kw)


# ------------------------------------------------------------------ help --

def test_every_flag_of_every_command_has_help():
    missing = []
    for prog, top in parsers().items():
        for p in walk(top):
            for a in p._actions:
                if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                    continue
                if not (a.help and a.help.strip()) or a.help == argparse.SUPPRESS:
                    missing.append(f"{p.prog} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, f"no help text: {missing}"


def test_help_is_plain_text():
    for prog, top in parsers().items():
        for p in walk(top):
            text = p.format_help()
            for mark in ("``", ":func:", ":class:", ":mod:", ":data:"):
                assert mark not in text, f"{p.prog} --help shows markup {mark!r}"
    p = run("-m", "tools.quadfl", "--help")
    assert p.returncode == 0 and "quadfl fly SCENARIO" in p.stdout and "scenarios" in p.stdout


# --------------------------------------------------------------- version --

@pytest.mark.parametrize("prog", sorted(PROGS))
def test_version_on_every_command(prog):
    p = run("-m", PROGS[prog], "--version")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 1, p.stdout
    v = version("quadfl")
    expected = re.escape(f"{prog} {v}") if v else re.escape(prog) + r" \(version unknown[^)]*\)"
    assert re.fullmatch(expected + r"( \(commit [0-9a-f]{7,40}(\+dirty)?\))?", lines[0]), lines[0]
    if (REPO / ".git").exists():
        assert "(commit " in lines[0]


def test_version_on_every_subcommand():
    """``quadfl fly --version`` too, not only ``quadfl --version``: a
    subcommand's required arguments do not stand in its way."""
    missing = [p.prog for top in parsers().values() for p in walk(top)
               if "--version" not in p._option_string_actions]
    assert not missing, f"no --version: {missing}"
    for prog, args in (("quadfl", ["fly", "--version"]), ("quadfl", ["traj", "check", "--version"]),
                       ("vehicle-sil", ["run", "--version"]), ("offboard", ["replay", "--version"])):
        p = run("-m", PROGS[prog], *args)
        assert p.returncode == 0 and p.stderr == "", (args, p.stderr)
        assert len(p.stdout.splitlines()) == 1 and p.stdout.startswith(f"{prog} "), (args, p.stdout)


# ------------------------------------------------------------- scenarios --

def test_quadfl_scenarios_lists_each_shipped_scenario_with_its_description():
    p = run("-m", "tools.quadfl", "scenarios")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    names = shipped_scenarios()
    assert [l.split()[0] for l in lines] == names
    for name, line in zip(names, lines):
        desc = scenario_description(name)
        assert desc and line.endswith(desc), (name, line)
        # the first comment line is a description on its own: a sentence that fits a terminal line
        assert desc.endswith(".") and len(line) <= 100, line


def test_scenario_description_is_the_first_comment_line(tmp_path, monkeypatch):
    import configs.schema as schema
    (tmp_path / "x.yaml").write_text("\n# First line.\n# second\nduration: 1\n")
    (tmp_path / "y.yaml").write_text("duration: 1  # not a header\n")
    monkeypatch.setattr(schema, "SCENARIO_DIR", tmp_path)
    assert schema.scenario_description("x") == "First line."
    assert schema.scenario_description("y") == ""


# ---------------------------------------------------------------- errors --

def one_line(p, prog):
    lines = p.stderr.splitlines()
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: "), p.stderr
    assert "Traceback" not in p.stderr
    return lines[0]


def test_every_front_end_error_carries_its_prefix(tmp_path):
    missing = tmp_path / "missing"          # (quadfl plot, link-trace, log dump: tests/test_logtools.py)
    assert "did you mean 'r1_step'" in one_line(run("-m", "tools.quadfl", "fly", "r1step"), "quadfl")
    line = one_line(run("-m", "tools.quadfl", "fly", "r1_step", "--set", "trajectory.targt=1"), "quadfl")
    assert line == "quadfl: unknown config key 'trajectory.targt' (did you mean 'trajectory.target'?)"
    one_line(run("-m", "vehicle_sil.cli", "run", "--config", "r1stp", "--port", "0", "--out",
                 str(tmp_path / "v.tlog")), "vehicle-sil")
    one_line(run("-m", "offboard.cli", "run", "--config", "r1stp", "--vehicle", "udpout:127.0.0.1:9",
                 "--out", str(tmp_path / "g.tlog")), "offboard")
    one_line(run("-m", "offboard.cli", "replay", str(missing / "offboard.tlog")), "offboard")
    one_line(run("-m", "vehicle_sil.cli", "replay", str(missing / "vehicle.tlog")), "vehicle-sil")


# ---------------------------------------------------------------- Ctrl-C --
# A terminal's Ctrl-C sends SIGINT to the whole foreground process group: each
# command is started in its own group and the group is signalled, at moments
# that fall in the interpreter's start, the imports (numpy, scipy, the
# dialect), the set-up and the run.

DELAYS = (0.0, 0.05, 0.15, 0.3, 0.6)


def commands(tmp: Path) -> dict:
    return {
        "quadfl": ["fly", "r1_step", "--duration", "2", "--overwrite", "--out", str(tmp / "run")],
        "vehicle-sil": ["run", "--config", "r1_step", "--port", "0", "--out", str(tmp / "v.tlog")],
        "offboard": ["run", "--config", "r1_step", "--vehicle", "udpout:127.0.0.1:9",
                     "--out", str(tmp / "g.tlog")],
    }


def interrupt(argv, delay, wait_for: str | None = None):
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                         start_new_session=True)
    try:
        if wait_for is not None:
            line = p.stdout.readline()
            assert wait_for in line, line
        time.sleep(delay)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return p.returncode, err


def in_interpreter_start(err: str) -> bool:
    """The interpreter's own start-up was interrupted, before the first line of
    ours ran: its encodings or site import (the first ~30 ms, ``Fatal Python
    error: init...``), or runpy's or the console-script wrapper's import of our
    package. Python prints its own traceback then, none of whose frames is ours
    but for the lines before the handler (:func:`in_prologue`); no program can
    catch that. A traceback with any other frame of ours is not this."""
    if "Traceback" not in err and "Fatal Python error" not in err:
        return False
    ours = tuple(str(REPO / pkg) + os.sep for pkg in ("tools", "offboard", "vehicle_sil", "configs",
                                                       "mavlink_dialect"))
    return all(in_prologue(f, int(n)) for f, n in re.findall(r'File "([^"]+)", line (\d+)', err)
               if f.startswith(ours))


def in_prologue(path: str, lineno: int) -> bool:
    """Line ``lineno`` of ``path`` comes before its Ctrl-C handler is in place
    (the ``_signal.signal(...)`` call at the top of a front end). A signal that
    came during the import of the module is raised at its first line: Python
    runs handlers between bytecodes, and the module's first is its first."""
    lines = Path(path).read_text().splitlines()
    where = [i + 1 for i, line in enumerate(lines) if "_signal.signal(_signal.SIGINT" in line]
    return bool(where) and lineno <= where[0]


def check_interrupted(prog, code, err, what, delay=None):
    lines = err.splitlines()
    if in_interpreter_start(err):
        # the interpreter's own start-up (site, runpy), before any of our code: it usually
        # ends within 50 ms, but on a loaded machine it was seen still running at 50 ms.
        # (Python ends an uncaught KeyboardInterrupt by SIGINT: exit -2.)
        return
    if code == -signal.SIGINT:
        # killed by the signal before the interpreter took it over (the first
        # milliseconds): nothing printed, as for any program
        assert lines == [], f"{what}: {err}"
        return
    assert "Traceback" not in err, f"{what}:\n{err}"
    assert code == 130, f"{what}: exit {code}\n{err}"
    said = [l for l in lines if "interrupted" in l]
    assert len(said) == 1 and said[0].startswith(f"{prog}: interrupted"), f"{what}:\n{err}"
    if prog != "quadfl":
        # one line: the process's own, after the ground's 'waiting for' line if it got that far
        # (a flight prints its progress before it, see below)
        assert [l for l in lines if not l.startswith("offboard: waiting for the vehicle at ")] == said, \
            f"{what}:\n{err}"


@pytest.mark.parametrize("style", ["python -m", "console script"])
@pytest.mark.parametrize("prog", sorted(PROGS))
def test_ctrl_c_at_any_moment_is_one_line(prog, style, tmp_path):
    args = commands(tmp_path)[prog]
    if style == "python -m":
        argv = [PY, "-m", PROGS[prog], *args]
    else:                   # what pip's console-script wrapper runs (pyproject.toml [project.scripts])
        # (the wrapper's sys.argv[0] is the script's path, ending in the command's name, from the start)
        argv = [PY, "-c", f"import sys; sys.argv[0] = {prog!r}; from tools.launch import {LAUNCHER[prog]} as f; "
                          f"sys.exit(f())", *args]
    for delay in DELAYS:
        code, err = interrupt(argv, delay)
        check_interrupted(prog, code, err, f"{style} {prog}, SIGINT after {delay} s", delay)


@pytest.mark.parametrize("prog", ["vehicle-sil", "offboard"])
def test_ctrl_c_of_a_waiting_process_is_one_line(prog, tmp_path):
    """Set up and waiting for its peer: the node's own line, exit 130."""
    args = commands(tmp_path)[prog]
    code, err = interrupt([PY, "-m", PROGS[prog], *args], 1.5)
    check_interrupted(prog, code, err, f"{prog} waiting")


def test_ctrl_c_of_a_flight_ends_with_quadfl_interrupted(tmp_path):
    """``quadfl fly`` mid-flight: no traceback from any of the three processes,
    and one 'interrupted' line, quadfl's. (The two children's own lines,
    ``...: interrupted; logs are complete``, repeat it: tools/flight.py keeps
    them out of the terminal.) Paced at real time, so that both interrupts land
    in the flight's loop whatever the machine's speed: unpaced, its 2 s came to
    an end within 2 s of wall time once the start-up was fast enough."""
    args = ["fly", "r1_step", "--duration", "4", "--speed", "1", "--overwrite", "--out"]
    for delay in (1.2, 2.0):
        code, err = interrupt([PY, "-m", "tools.quadfl", *args, str(tmp_path / f"run{delay}")], delay)
        check_interrupted("quadfl", code, err, f"quadfl fly, SIGINT after {delay} s")
        lines = err.splitlines()
        assert all(l.split(":")[0] in PROGS for l in lines), err


def test_a_process_started_with_sigint_ignored_keeps_it_ignored(tmp_path):
    """As Python itself does (nohup, a script's ``cmd &``): the front ends take
    Ctrl-C only when it is theirs to take."""
    args = commands(tmp_path)["vehicle-sil"]
    cmd = " ".join(shlex.quote(a) for a in [PY, "-m", PROGS["vehicle-sil"], *args])
    p = subprocess.Popen(["bash", "-c", f"trap '' INT; exec {cmd}"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert "listening on udp" in p.stdout.readline()
        p.send_signal(signal.SIGINT)
        with pytest.raises(subprocess.TimeoutExpired):
            p.wait(timeout=1.0)
    finally:
        p.kill()
        p.wait()


def test_a_flight_started_with_sigint_ignored_still_stops_its_children(tmp_path):
    """``nohup quadfl fly ...``: quadfl keeps SIGINT ignored, but SIGINT is also
    how it stops its own children, so they start with it at its default. A ground
    that dies before its hello (its --gcs port is taken) must end the vehicle at
    once (exit 130, its stats written); with SIGINT inherited ignored the vehicle
    waited for its backstop (seen: the flight hung)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        cmd = " ".join(shlex.quote(a) for a in [PY, "-m", "tools.quadfl", "fly", "hover", "--duration", "2",
                                                 "--gcs", f"udpin:127.0.0.1:{port}", "--quiet",
                                                 "--out", str(tmp_path / "run")])
        p = subprocess.Popen(["bash", "-c", f"trap '' INT; exec {cmd}"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=REPO)
        try:
            out, err = p.communicate(timeout=120)     # a backstop against the hang, not a wait
        finally:
            p.kill()
    assert p.returncode == 2, (out, err)
    assert "Address already in use" in err and "vehicle exit 130" in err, err
    assert (tmp_path / "run" / "vehicle_stats.json").is_file()

@pytest.mark.parametrize("made_of_it", ["raise ImportError('initialization failed')", "return 0"])
def test_an_interrupt_a_library_turned_into_something_else_still_ends_as_interrupted(made_of_it):
    """scipy's highspy, interrupted in its C init mid-import, raised
    ``ImportError: initialization failed`` (an 'internal error', exit 70), and
    where an ``except ImportError`` fallback swallowed it the flight flew on to
    its end (exit 0); both were seen under load. Either way: 130, one line."""
    code = ("import os, signal, sys\n"
            "from tools.cli import run_main\n"
            "def main():\n"
            "    try:\n"
            "        os.kill(os.getpid(), signal.SIGINT)\n"
            "        for _ in range(10**7): pass\n"
            "    except KeyboardInterrupt:\n"
            f"        {made_of_it}\n"
            "    print('went on')\n"
            "    return 0\n"
            "run_main('prog', main)\n")
    p = run("-c", code)
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert p.stderr.splitlines() == ["prog: interrupted"], p.stderr
    assert p.stdout == ""


def test_a_stop_a_library_swallowed_is_repeated(monkeypatch):
    """tools.flight._stop_children: a flight's process whose first SIGINT was
    swallowed (a library's ``except ImportError`` around a C extension's
    interrupted init) gets it again after the grace, and ends by it (130), not
    by the backstop's kill. Seen on CI: a Ctrl-C of quadfl fly that hung."""
    from tools import flight
    monkeypatch.setattr(flight, "STOP_GRACE_S", 0.2)
    monkeypatch.setattr(flight, "STOP_REPEAT_S", 0.2)
    code = ("import os, signal, sys, time\n"
            "n = [0]\n"
            "def h(s, f):\n"
            "    n[0] += 1\n"
            "    if n[0] == 2:\n"
            "        os._exit(130)\n"
            "signal.signal(signal.SIGINT, h)\n"
            "print('ready', flush=True)\n"
            "while True:\n"
            "    time.sleep(1)\n")
    p = subprocess.Popen([PY, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        flight._stop_children([p], backstop_s=60.0)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == 130


def test_the_vehicle_stops_if_its_kernel_load_swallowed_an_interrupt(tmp_path):
    """An interrupt during the kernel load that came out as an ImportError (taken
    for "no numba") must not leave the vehicle waiting for a ground's hello."""
    from configs.schema import load_config
    from tools.cli import open_link
    from vehicle_sil.node import VehicleNode
    cfg = load_config("hover")
    link = open_link("udpin:127.0.0.1:0", "--link", cfg, listen=True)
    node = VehicleNode(cfg, link, str(tmp_path / "v.tlog"), interrupted=lambda: True)
    try:
        assert node.run() == 130            # as interrupted, at once: no hello waited for
    finally:
        link.close()


def test_our_interrupt_inside_a_callback_prints_no_traceback(capsys, monkeypatch):
    """A Ctrl-C raised where it cannot propagate (a ctypes callback: llvmlite's, during
    numba's cache load, seen on CI; here a __del__) makes Python print "Exception ignored
    ... Traceback". run_main's hook keeps it quiet once the interrupt is ours (remembered,
    acted on after), and prints anything else as Python does."""
    import tools.cli as cli

    class Raises:
        def __init__(self, exc):
            self.exc = exc

        def __del__(self):
            raise self.exc

    monkeypatch.setattr(sys, "unraisablehook", cli._quiet_unraisable)
    monkeypatch.setattr(cli, "_interrupt_raised", True)
    Raises(KeyboardInterrupt())
    assert capsys.readouterr().err == ""
    Raises(ValueError("a real one"))
    assert "a real one" in capsys.readouterr().err
    monkeypatch.setattr(cli, "_interrupt_raised", False)
    Raises(KeyboardInterrupt())
    assert "KeyboardInterrupt" in capsys.readouterr().err
