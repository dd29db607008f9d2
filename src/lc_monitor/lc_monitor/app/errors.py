"""The one user-facing error class of ``lcsim``.

It lives apart from :mod:`lc_monitor.app.cli` so that it is the same class however the CLI is
started: run as ``python -m lc_monitor.app.cli`` the cli module is ``__main__``, and a class
defined there would not be the one the sub-commands raise.
"""

from __future__ import annotations

__all__ = ["CliError"]


class CliError(Exception):
    """A user-facing error: printed as one line, exit code 2."""
