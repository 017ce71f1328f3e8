"""The README's commands run as written: every line of its ```sh blocks, in
order, in one fresh shell (no virtual environment active, no PYTHONPATH), in a
fresh clone of this checkout's HEAD (so commit first: what is not committed is
not in the clone), starting with the README's own install line.

Markers at the end of a line's comment (the README says what they mean):
``[slow]`` lines are not run (minutes each: the experiments, the whole test
suite, which would run this test again); of the two processes started by hand,
the ``[terminal 1]`` line runs in the background and the ``[terminal 2]`` line
in the foreground, and both must end well. The slow lines are still checked
cheaply: each of our commands among them must parse with its real parser.

The run is marked ``readme`` (``pytest -m readme`` runs just it, ``-m "not
readme"`` leaves it out). It installs into the clone's own .venv, as a user's
first command does: ~1 min of pip from the registry or its cache, then ~2 min
of flights.
"""
import os
import re
import shlex
import subprocess
from importlib.util import find_spec
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MARKERS = {"slow", "terminal 1", "terminal 2"}
EXAMPLE_PORT = "14560"          # the two-terminal example's port in README.md
OURS = {"quadfl", "vehicle-sil", "offboard"}


def sh_lines(text: str) -> list[tuple[int, str]]:
    """``(line number, line)`` of every non-blank line of the ```sh blocks, in order."""
    out, inside = [], False
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip().startswith("```"):
            inside = (not inside) and line.strip() == "```sh"
            continue
        if inside and line.strip():
            out.append((n, line))
    return out


def marker(line: str) -> str | None:
    """The marker at the end of a line's comment (``[slow]``, ...), or None."""
    if "#" not in line:
        return None
    m = re.search(r"\[([a-z0-9 ]+)\]\s*$", line.split("#", 1)[1])
    return m.group(1) if m else None


def parser_of(cmd: str):
    if cmd == "quadfl":
        from tools.quadfl import build_parser
    elif cmd == "vehicle-sil":
        from vehicle_sil.cli import build_parser
    else:
        from offboard.cli import build_parser
    return build_parser()


def test_readme_markers_and_slow_lines_parse():
    lines = sh_lines(README.read_text())
    assert len(lines) > 20
    marks = [marker(l) for _, l in lines]
    assert set(marks) - {None} <= MARKERS, set(marks)
    assert marks.count("terminal 1") == marks.count("terminal 2") == 1
    assert marks.index("terminal 1") < marks.index("terminal 2")
    assert "bash tools/quickstart.sh demo" in lines[0][1]          # the install comes first
    for n, line in lines:
        if marker(line) != "slow":
            continue
        words = shlex.split(line, comments=True)
        if words[0] in OURS:
            try:
                parser_of(words[0]).parse_args(words[1:])
            except SystemExit:
                pytest.fail(f"README.md:{n}: {line.strip()!r} does not parse")
        elif words[:2] == ["python", "-m"]:
            assert find_spec(words[2]) is not None, f"README.md:{n}: no module {words[2]}"
        elif words[0] == "bash":
            assert (REPO / words[1]).is_file(), f"README.md:{n}: no {words[1]}"


def free_port() -> int:
    """A UDP port the OS says is free now (bound to port 0, read back, closed)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def script(lines: list[tuple[int, str]], port: int) -> str:
    """The README's lines as one shell script. The two-terminal pair's fixed
    example port becomes a free one; the first terminal's line runs in the
    background, and the second needs no wait for it: the ground says hello
    until the vehicle answers (the README's "in either order")."""
    out = ["set -eo pipefail", "bg=()"]
    for n, line in lines:
        mark = marker(line)
        if mark == "slow":
            out.append(f"echo {shlex.quote(f'--- README.md:{n}: skipped [slow]: {line.strip()}')}")
            continue
        out.append(f"echo {shlex.quote(f'--- README.md:{n}: {line.strip()}')}")
        cmd = line.split(" #", 1)[0].rstrip() if mark else line
        if mark in ("terminal 1", "terminal 2"):
            assert EXAMPLE_PORT in cmd, f"README.md:{n}: the two-terminal example uses port {EXAMPLE_PORT}"
            cmd = cmd.replace(EXAMPLE_PORT, str(port))
        if mark == "terminal 1":
            out.append(f"{cmd} &")
            out.append("bg+=($!)")
        else:
            out.append(cmd)
            if mark == "terminal 2":
                out.append('for p in "${bg[@]}"; do wait "$p"; done; bg=()')
    out.append("echo '--- README.md: all run'")
    return "\n".join(out) + "\n"


def fresh_shell_env() -> dict:
    """This environment less what an activated venv or a test run adds."""
    drop = {"VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "QUADFL_VENV", "QUADFL_DEBUG",
            "PYTHONDONTWRITEBYTECODE"}
    env = {k: v for k, v in os.environ.items() if k not in drop and not k.startswith("PYTEST")}
    env["PATH"] = ":".join(p for p in env.get("PATH", "/usr/bin:/bin").split(":")
                           if p and not (Path(p).parent / "pyvenv.cfg").exists())
    return env


@pytest.mark.readme
def test_readme_commands_run_as_written_in_a_fresh_clone(tmp_path):
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout: nothing to clone")
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "-uno", "--", "README.md"],
                           capture_output=True, text=True).stdout.strip()
    clone = tmp_path / "quadfl"
    subprocess.run(["git", "clone", "-q", "--no-checkout", str(REPO), str(clone)], check=True, timeout=120)
    subprocess.run(["git", "-C", str(clone), "checkout", "-q", head], check=True, timeout=120)
    lines = sh_lines((clone / "README.md").read_text())
    (tmp_path / "readme.sh").write_text(script(lines, free_port()))
    p = subprocess.run(["bash", "--noprofile", "--norc", str(tmp_path / "readme.sh")], cwd=clone,
                       env=fresh_shell_env(), capture_output=True, text=True, timeout=1200)
    out = p.stdout + p.stderr
    print(out)                          # shown with pytest -rP
    ran = [l for l in p.stdout.splitlines() if l.startswith("--- README.md:")]
    note = " (README.md has uncommitted changes: the clone has HEAD's)" if dirty else ""
    assert p.returncode == 0, (f"README.md: the shell stopped (exit {p.returncode}) after "
                               f"{ran[-1] if ran else 'nothing'}{note}\n" + out[-6000:])
    assert ran[-1] == "--- README.md: all run", out[-3000:]
    assert "Traceback" not in out, out[-6000:]
    assert (clone / "runs" / "demo" / "flight.png").is_file()
    assert (clone / "runs" / "mine" / "summary.json").is_file()


def test_the_readme_shows_the_mavsdk_session_as_shipped():
    """The README's ```python block is ``tools.mavsdk_session.session``'s own
    calls, line for line and in order, so the shown script cannot drift from
    the one the interop test flies."""
    import inspect

    from tools.mavsdk_session import session
    text = README.read_text()
    block = text.split("```python\n", 1)[1].split("```", 1)[0]
    shown = [line.strip() for line in block.splitlines() if line.strip()]
    body = [line.strip() for line in inspect.getsource(session).splitlines()]
    at = [body.index(line) for line in shown]          # ValueError: a line the script does not have
    assert at == sorted(at) and len(shown) >= 10
