"""Sub-commands of ``lcsim``, one module each; see :mod:`lc_monitor.app.cli`.

Each module exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``;
:mod:`~lc_monitor.app.commands._common` holds the argument helpers and output formatting they
share.
"""

from __future__ import annotations

__all__: list[str] = []
