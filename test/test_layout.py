"""The tree keeps the rules docs/ARCHITECTURE.md states: every module listed, no import circles,
no private names across modules, no node importing a node, rclpy only where ROS plumbing lives.

The imports are read from the source (ast), function-level (lazy) imports included: a lazy import
circle is still a circle.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGES = ("friction_plant", "lc_pid", "lc_monitor")

# Modules that may import rclpy when they are imported: the nodes, the transport modules, and the
# parts of the app that start or talk to ROS graphs.
RCLPY_AT_IMPORT = {
    "friction_plant.node", "friction_plant.transport",
    "lc_pid.node", "lc_pid.transport",
    "lc_monitor.monitor.node", "lc_monitor.recording.node",
    # the monitor's parameter clients and /parameter_events subscription for its model book
    "lc_monitor.monitor.model_feed",
    # lcsim param / lcsim echo: any node's parameter services, any topic
    "lc_monitor.app.ros_tools",
}
# Private rclpy API (needed for speed on the hot path) is confined to one module per package.
PRIVATE_RCLPY = re.compile(r"rclpy\._|rclpy\.impl\b|implementation_singleton|_parameter_overrides"
                           r"|_rclpy_pybind11|take_message|\._parameters\b")
PRIVATE_RCLPY_ALLOWED = {"friction_plant.transport", "lc_pid.transport"}


def _modules() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        base = SRC / pkg
        for path in sorted((base / pkg).rglob("*.py")):
            rel = path.relative_to(base).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(importer: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = importer.split(".")
    if not _is_package(importer):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _imports(name: str) -> list[tuple[str, list[str], bool]]:
    """``(module, imported names, at module level)`` for every import statement of a module."""
    tree = ast.parse(MODULES[name].read_text())
    top = {id(n) for n in tree.body}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                found.append((a.name, [], id(node) in top))
        elif isinstance(node, ast.ImportFrom):
            found.append((_resolve(name, node), [a.name for a in node.names], id(node) in top))
    return found


def _edges(name: str) -> set[str]:
    """Project modules ``name`` imports (``from pkg import mod`` counts as importing ``mod``)."""
    out = set()
    for mod, names, _ in _imports(name):
        if mod not in MODULES:
            continue
        subs = [f"{mod}.{n}" for n in names if f"{mod}.{n}" in MODULES]
        out.update(subs or [mod])
    out.discard(name)
    return out


def _listed_modules(text: str) -> set[str]:
    """Paths (relative to src/) of the modules in the Layout section's tree: a name ending in
    ``/`` opens a folder below the folder of smaller indentation; ``*.py`` names are its files."""
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    listed: set[str] = set()
    folders: list[tuple[int, str]] = []
    for line in block.splitlines():
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        names = re.split(r"\s{2,}", line.strip(), maxsplit=1)[0]
        while folders and folders[-1][0] >= indent:
            folders.pop()
        here = folders[-1][1] if folders else ""
        if names.endswith("/"):
            folders.append((indent, here + names))
        else:
            listed.update(here + n for n in re.findall(r"[A-Za-z_]+\.py", names))
    return listed


def test_every_module_is_in_the_architecture_layout() -> None:
    listed = _listed_modules((ROOT / "docs" / "ARCHITECTURE.md").read_text())
    missing = [str(p.relative_to(SRC)) for p in MODULES.values()
               if str(p.relative_to(SRC)) not in listed]
    assert not missing, f"modules missing from docs/ARCHITECTURE.md's layout: {missing}"
    stale = sorted(p for p in listed if not (SRC / p).exists())
    assert not stale, f"docs/ARCHITECTURE.md lists modules that do not exist: {stale}"


def test_no_import_circles() -> None:
    graph = {m: _edges(m) for m in MODULES}
    # a package's __init__ re-exporting its submodules is not a circle with them
    for m in MODULES:
        if _is_package(m):
            graph[m] = {e for e in graph[m] if not e.startswith(m + ".")}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import circles: {cycles}"


def test_no_module_imports_another_modules_private_names() -> None:
    bad = [f"{m} imports {name} from {mod}"
           for m in MODULES for mod, names, _ in _imports(m)
           if mod in MODULES and mod != m
           for name in names if name.startswith("_") and f"{mod}.{name}" not in MODULES]
    assert not bad, bad


def test_no_module_imports_a_node_module() -> None:
    # a node is an entry point, never a library: shared code lives in the core or transport
    nodes = {m for m in MODULES if m.rsplit(".", 1)[-1] == "node"}
    bad = [f"{m} imports {e}" for m in MODULES for e in _edges(m) if e in nodes]
    assert not bad, bad


def test_rclpy_only_where_ros_plumbing_lives() -> None:
    bad = [m for m in MODULES if m not in RCLPY_AT_IMPORT
           and any(mod.split(".")[0] == "rclpy" and top for mod, _, top in _imports(m))]
    assert not bad, f"modules importing rclpy at import time: {bad}"


def test_private_rclpy_api_is_confined_to_the_transport_modules() -> None:
    bad = [m for m, path in MODULES.items()
           if m not in PRIVATE_RCLPY_ALLOWED and PRIVATE_RCLPY.search(path.read_text())]
    assert not bad, f"private rclpy API outside the transport modules: {bad}"


@pytest.mark.parametrize("pkg", sorted(m for m in MODULES if _is_package(m)))
def test_packages_declare_their_public_api(pkg: str) -> None:
    tree = ast.parse(MODULES[pkg].read_text())
    names = {t.id for n in tree.body if isinstance(n, ast.Assign | ast.AnnAssign)
             for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
             if isinstance(t, ast.Name)}
    assert "__all__" in names, f"{pkg}/__init__.py has no __all__"
