"""The Examples sections of the core modules' docstrings run as tests."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import friction_plant
import lc_monitor
import lc_pid

# Node modules import rclpy and do ROS plumbing; their examples are the DDS tests.
SKIP = {"node", "__main__"}


def _modules_with_examples() -> list[str]:
    names = []
    finder = doctest.DocTestFinder()
    for pkg in (friction_plant, lc_pid, lc_monitor):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if info.name.rsplit(".", 1)[-1] in SKIP:
                continue
            module = importlib.import_module(info.name)
            runnable = [ex for t in finder.find(module) for ex in t.examples
                        if not ex.options.get(doctest.SKIP)]
            if runnable:
                names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("name", _modules_with_examples())
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(name)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in doctest.DocTestFinder().find(module):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.attempted > 0
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"
