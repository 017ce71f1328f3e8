"""The layout's promises, read off the source (no import needed):

- each package imports only what its README says it may (the ground never the
  vehicle, nor the vehicle the ground: the ground must fly real hardware
  unchanged; the wire contract nothing of ours);
- no import cycle among our modules, function-level imports included;
- the pure maths imports no socket, clock, thread, process or wire, however
  deep: every module it pulls in, transitively, is checked.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mavlink_dialect", "configs", "vehicle_sil", "offboard", "tools")

# package -> the packages of ours it may import; the process front ends (cli.py)
# may also use the front end's plumbing (tools.cli) and its liveness check (tools.procnet)
MAY_IMPORT = {
    "mavlink_dialect": set(),
    "configs": {"mavlink_dialect"},
    "vehicle_sil": {"mavlink_dialect", "configs"},
    "offboard": {"mavlink_dialect", "configs"},
    "tools": {"mavlink_dialect", "configs", "vehicle_sil", "offboard"},
}
FRONT_END_EXTRA = {"tools", "tools.cli", "tools.procnet"}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


MODULES = {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).glob("*.py"))}


def imports_of(path: Path, top_level_only: bool = False) -> set[str]:
    """Modules ``path`` imports (absolute names; relative imports resolved).
    ``top_level_only``: only those run when the module is imported (not inside
    functions or classes' methods)."""
    tree = ast.parse(path.read_text())
    me = module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    nodes = tree.body if top_level_only else ast.walk(tree)
    out = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module
            out.add(mod)
            for a in node.names:                     # from package import module
                if f"{mod}.{a.name}" in MODULES:
                    out.add(f"{mod}.{a.name}")
    return out


def ours(names: set[str]) -> set[str]:
    """Our modules among ``names``, with the package ``__init__`` each one's import runs."""
    out = set()
    for n in names:
        parts = n.split(".")
        for i in range(1, len(parts) + 1):
            m = ".".join(parts[:i])
            if m in MODULES:
                out.add(m)
    return out


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_packages_import_only_what_they_may(mod):
    pkg = mod.split(".")[0]
    allowed = MAY_IMPORT[pkg] | {pkg}
    extra = FRONT_END_EXTRA if mod.endswith(".cli") else set()
    bad = sorted(m for m in ours(imports_of(MODULES[mod])) if m.split(".")[0] not in allowed and m not in extra)
    assert not bad, f"{mod} imports {bad}; {pkg} may import only {sorted(MAY_IMPORT[pkg])}"


def test_no_import_cycle():
    graph = {m: ours(imports_of(p)) - {m} for m, p in MODULES.items()}
    # a package's __init__ is imported by its modules' imports; an edge from it to them is a cycle
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


PURE = ["vehicle_sil.law", "vehicle_sil.onboard", "vehicle_sil.dynamics", "vehicle_sil.sensors",
        "vehicle_sil.link", "vehicle_sil.link_config", "vehicle_sil.wind", "vehicle_sil.attitude",
        "vehicle_sil.seeds", "vehicle_sil.floor", "vehicle_sil.land_detector", "vehicle_sil.tick",
        "offboard.trajectory", "offboard.feedforward", "offboard.disturbance",
        "offboard.controller", "offboard.pose_source", "offboard.issgpr", "offboard.l1",
        "offboard.cascade", "offboard.hyperparams", "offboard.minsnap", "offboard.kinds", "offboard.flatness",
        "offboard.waypoints", "offboard.samples", "offboard.trajfiles", "offboard.shapes",
        "mavlink_dialect.frames", "mavlink_dialect.linebudget", "mavlink_dialect.differencing",
        "vehicle_sil.mocap"]
FORBIDDEN = {"socket", "time", "select", "pymavlink", "datetime", "threading", "subprocess", "asyncio",
             "selectors", "signal", "multiprocessing"}


def pulled_in(mod: str) -> set[str]:
    """Every module of ours that importing ``mod`` runs, ``mod`` included."""
    seen, todo = set(), [mod]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo += ours(imports_of(MODULES[m], top_level_only=True)) | ours({m})
    return seen


@pytest.mark.parametrize("mod", PURE)
def test_pure_modules_touch_no_socket_clock_or_wire_transitively(mod):
    for m in sorted(pulled_in(mod)):
        found = {n.split(".")[0] for n in imports_of(MODULES[m], top_level_only=True)} & FORBIDDEN
        assert not found, f"{mod} pulls in {m}, which imports {sorted(found)}"


def test_the_walk_sees_through_imports():
    """The transitive walk is not vacuous: the node modules are found impure
    through what they import, and the pure list names real modules."""
    assert set(PURE) <= set(MODULES)
    assert "vehicle_sil.onboard" in pulled_in("vehicle_sil.node")
    node_imports = {n.split(".")[0] for m in pulled_in("vehicle_sil.node")
                    for n in imports_of(MODULES[m], top_level_only=True)}
    assert {"socket", "time", "select"} <= node_imports


def test_every_package_readme_says_what_it_may_import():
    for pkg in PACKAGES:
        text = (ROOT / pkg / "README.md").read_text()
        assert "may import" in text, f"{pkg}/README.md does not say what the package may import"
        for dep in MAY_IMPORT[pkg]:
            assert f"`{dep}`" in text, f"{pkg}/README.md does not name `{dep}` among what it may import"
