"""Sub-commands of ``lcsim``; see :mod:`lc_monitor.app.cli`."""
