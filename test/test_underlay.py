"""Our workspace builds over a ros2_control underlay without overriding any of its packages.

ros2_controllers ships a package named ``pid_controller``; ours was named so until it became
``lc_pid`` (folder ``src/pid_controller/`` kept). The stand-in underlay here has that package and a
``ros2_controllers`` package that depends on it (colcon's override check only reports overridden
packages that something in an underlay uses). The check is colcon's own (colcon-override-check, as
in a ROS install); a workspace that does contain a ``pid_controller`` is the positive control.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WARNING = "already built in one or more underlay workspaces"

pytestmark = pytest.mark.skipif(shutil.which("colcon") is None, reason="colcon not installed")


def _package(src: Path, name: str, depends: tuple[str, ...] = ()) -> None:
    pkg = src / name
    (pkg / "resource").mkdir(parents=True)
    (pkg / name).mkdir()
    (pkg / "resource" / name).touch()
    (pkg / name / "__init__.py").touch()
    deps = "".join(f"  <exec_depend>{d}</exec_depend>\n" for d in depends)
    (pkg / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="3">\n'
        f"  <name>{name}</name>\n  <version>4.20.0</version>\n"
        "  <description>stand-in</description>\n"
        '  <maintainer email="x@example.org">x</maintainer>\n  <license>Apache-2.0</license>\n'
        f"{deps}  <export><build_type>ament_python</build_type></export>\n</package>\n")
    (pkg / "setup.py").write_text(
        "from setuptools import setup\n"
        f"setup(name={name!r}, version='4.20.0', packages=[{name!r}], data_files=[\n"
        f"    ('share/ament_index/resource_index/packages', ['resource/{name}']),\n"
        f"    ('share/{name}', ['package.xml'])])\n")


def _colcon_build(ws: Path, env: dict[str, str], *extra: str) -> str:
    proc = subprocess.run(
        ["colcon", "--log-base", str(ws / "log"), "build", "--base-paths", str(ws / "src"),
         "--build-base", str(ws / "build"), "--install-base", str(ws / "install"), *extra],
        cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout + proc.stderr


def _env_over(underlay: Path) -> dict[str, str]:
    # Our own install/ must not be an "underlay" of the overlay built here.
    ours = str(ROOT / "install")
    keep = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
            if p and not p.startswith(ours)]
    names = sorted(p.name for p in underlay.iterdir() if p.is_dir())
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([*(str(underlay / n) for n in names), *keep])
    env["COLCON_PREFIX_PATH"] = str(underlay)
    env.pop("PYTHONPATH", None)
    return env


@pytest.fixture(scope="module")
def underlay(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("underlay")
    _package(ws / "src", "pid_controller")
    _package(ws / "src", "ros2_controllers", depends=("pid_controller",))
    env = dict(os.environ)
    env.pop("COLCON_PREFIX_PATH", None)
    _colcon_build(ws, env)
    return ws / "install"


def test_a_workspace_with_a_pid_controller_package_is_reported_as_overriding(underlay, tmp_path):
    _package(tmp_path / "src", "pid_controller")
    out = _colcon_build(tmp_path, _env_over(underlay))
    assert WARNING in out and "'pid_controller' is in" in out, out


def test_our_workspace_overrides_nothing_and_pid_controller_stays_the_underlays(underlay,
                                                                                tmp_path):
    shutil.copytree(ROOT / "src", tmp_path / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env = _env_over(underlay)
    out = _colcon_build(tmp_path, env)
    assert WARNING not in out, out
    assert {p.name for p in (tmp_path / "install").iterdir() if p.is_dir()} >= {
        "friction_plant", "lc_pid", "lc_monitor"}
    # both workspaces active: each name resolves to its own package
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        [str(tmp_path / "install" / n) for n in ("lc_monitor", "lc_pid", "friction_plant")]
        + [env["AMENT_PREFIX_PATH"]])
    probe = ("from ament_index_python.packages import get_package_prefix as p\n"
             "print(p('pid_controller')); print(p('lc_pid'))")
    res = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == [str(underlay / "pid_controller"),
                                  str(tmp_path / "install" / "lc_pid")]
