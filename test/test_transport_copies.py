"""lc_pid keeps copies of friction_plant's transport code (it depends on nothing of ours).

``cdr.py`` and ``lifecycle.py`` are copied whole: the files must be identical.
``lc_pid/transport.py`` holds only the definitions the controller uses: each must be
identical to friction_plant's.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PLANT = SRC / "friction_plant" / "friction_plant"
PID = SRC / "pid_controller" / "lc_pid"


def _definitions(path: Path) -> dict[str, str]:
    text = path.read_text()
    tree = ast.parse(text)
    out = {}
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            segment = ast.get_source_segment(text, node)
            assert segment is not None
            out[node.name] = segment
    return out


@pytest.mark.parametrize("name", ["cdr.py", "lifecycle.py"])
def test_whole_file_copies_are_identical(name: str) -> None:
    assert (PID / name).read_bytes() == (PLANT / name).read_bytes(), (
        f"edit src/friction_plant/friction_plant/{name}, then copy it to lc_pid")


def test_transport_copy_definitions_are_identical() -> None:
    plant, pid = _definitions(PLANT / "transport.py"), _definitions(PID / "transport.py")
    assert set(pid) == {"FastPath", "spin_fast", "parameter_overrides"}
    for name, text in pid.items():
        assert text == plant[name], f"lc_pid/transport.py: {name} differs"

