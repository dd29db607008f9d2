"""``ros2 run`` resolution and the launch file (no DDS traffic; lives with the node tests)."""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

from lc_monitor.app.launch_spec import loop_node_specs
from lc_monitor.app.launcher import package_prefix, resolve_executable

ROOT = Path(__file__).resolve().parents[2]


def _entry_points() -> list[tuple[str, str]]:
    """(package, executable) for every console script declared in the setup.py files."""
    out = []
    for setup in sorted(ROOT.glob("src/*/setup.py")):
        # the ament name is package.xml's, not the folder's (src/pid_controller holds lc_pid)
        pkg = re.search(r"<name>(\w+)</name>", (setup.parent / "package.xml").read_text())[1]
        for exe in re.findall(r'"(\w+)\s*=\s*[\w.]+:\w+"', setup.read_text()):
            out.append((pkg, exe))
    return out


def test_entry_points_found():
    names = {exe for _, exe in _entry_points()}
    assert {"plant", "pid", "monitor", "recorder", "lcsim"} <= names


@pytest.mark.parametrize(("package", "executable"), _entry_points())
def test_ament_prefix_plus_lib_pkg_exe_is_executable(package, executable):
    # two independent lookups of the prefix: ours and ament_index_python's
    prefix = get_package_prefix(package)
    assert Path(prefix) == package_prefix(package)
    path = Path(prefix) / "lib" / package / executable
    assert path.is_file() and os.access(path, os.X_OK), path
    assert resolve_executable(package, executable) == path


def test_unknown_executable_is_a_value_error_naming_it():
    with pytest.raises(ValueError, match="no_such_exe"):
        resolve_executable("friction_plant", "no_such_exe")
    with pytest.raises(ValueError, match="no_such_pkg"):
        package_prefix("no_such_pkg")


def test_launch_file_is_installed_and_starts_resolvable_executables():
    # The file itself runs under real launch in test_launch_real.py (skipped without launch);
    # here: it is installed, compiles, and what it starts (its specs) resolves like `ros2 run`.
    share = Path(get_package_share_directory("lc_monitor"))
    path = share / "launch" / "limit_cycle.launch.py"
    assert path.is_file(), "launch file not installed (make build)"
    tree = ast.parse(path.read_text(), str(path))
    compile(tree, str(path), "exec")
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
               for n in tree.body)
    assert "loop_node_specs" in path.read_text()
    specs = loop_node_specs(share / "config" / "paper.yaml", record=True)
    assert {(s.package, s.executable) for s in specs} == {
        ("friction_plant", "plant"), ("lc_pid", "pid"), ("lc_monitor", "monitor"),
        ("lc_monitor", "recorder")}
    for s in specs:
        resolve_executable(s.package, s.executable)
    # the default scenario it loads is an installed config file
    default = re.search(r'"scenario", default_value="([\w-]+)"', path.read_text())
    assert default and (share / "config" / f"{default.group(1)}.yaml").is_file()
