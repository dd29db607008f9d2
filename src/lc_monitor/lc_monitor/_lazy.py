"""Lazy public names for the package ``__init__`` files (PEP 562).

``import lc_monitor`` must stay cheap for the nodes: the numerical modules pull in numba, scipy
and python-control, so a name is imported from its module only when it is first used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for a package whose name ``n`` lives in module ``exports[n]``.

    Raises
    ------
    AttributeError
        From the returned ``__getattr__``, for a name that is not exported.
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module), name)

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__
