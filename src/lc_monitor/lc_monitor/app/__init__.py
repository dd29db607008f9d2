"""The application layer: the ``lcsim`` command line and what only it uses.

* :mod:`~lc_monitor.app.cli`: the dispatcher; one module per sub-command in
  :mod:`~lc_monitor.app.commands`; :mod:`~lc_monitor.app.errors`: :class:`CliError`;
* :mod:`~lc_monitor.app.launcher`: the process launcher behind ``lcsim run``;
* :mod:`~lc_monitor.app.report` and :mod:`~lc_monitor.app.bag_report`: HTML reports;
* :mod:`~lc_monitor.app.bench`: the benchmarks behind ``lcsim bench``.
"""

from __future__ import annotations

__all__ = ["bench", "cli", "commands", "errors", "launcher", "report"]
