"""What every node executable shares: a quiet start and stop, and throttled warnings.

Start and stop: quietly, whenever SIGINT or SIGTERM arrives.

A terminal's Ctrl-C under a launcher reaches a node twice, and a signal can land while the node
is still importing (rclpy, numba: seconds on a loaded machine), while it is built, while it spins
or while it cleans up. Every one of these ends the process with status 0 and no traceback. Every
node module of the project (``lc_pid`` keeps an identical copy of this file, as it
depends on nothing of ours) calls :func:`stop_quietly_while_importing` before its heavy imports
and uses :func:`run_node` as its ``main``. rclpy is imported inside the functions, so the module
itself is light.

Warnings: rclpy throttles per call site, but one call site logs texts that carry changing values
(stamps, times, efforts); :class:`WarningThrottle` throttles per kind of text instead.
"""

from __future__ import annotations

import math
import re
import signal
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["WarningThrottle", "ignore_stop_signals", "run_node", "stop_quietly_while_importing"]

_NUMBER = re.compile(r"[-+]?(?:\d[\d_]*\.?\d*(?:e[-+]?\d+)?|nan|inf)\b")


class WarningThrottle:
    """Let a warning through at most once per ``period`` seconds per kind of text.

    The kind is the text with its numbers taken out, so ``"t = 1.5 s"`` and ``"t = 2.0 s"`` are
    one kind.

    Examples
    --------
    >>> w = WarningThrottle(2.0)
    >>> w.due("stamp 5 ignored", now=10.0), w.due("stamp 6 ignored", now=11.0)
    (True, False)
    >>> w.due("stamp 7 ignored", now=12.0), w.due("another text", now=12.0)
    (True, True)
    """

    def __init__(self, period: float) -> None:
        self.period = float(period)
        self._last: dict[str, float] = {}

    def due(self, text: str, *, now: float) -> bool:
        """Whether ``text`` may be logged at time ``now`` (s); if so, its kind's time is reset."""
        kind = _NUMBER.sub("#", text)
        if now - self._last.get(kind, -math.inf) < self.period:
            return False
        self._last[kind] = now
        return True


def _exit_quietly(signum: int, frame: object) -> None:
    sys.exit(0)


def stop_quietly_while_importing() -> None:
    """Make SIGINT and SIGTERM end the process with status 0 until :func:`run_node` takes over."""
    signal.signal(signal.SIGINT, _exit_quietly)
    signal.signal(signal.SIGTERM, _exit_quietly)


def ignore_stop_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on: the node is shutting down.

    A terminal plus a launcher send SIGINT twice; a second one during cleanup must not raise a
    ``KeyboardInterrupt`` out of ``destroy_node``.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def run_node(name: str, args: list[str] | None, make: Callable[[], Any],
             spin: Callable[[Any], None], *, cleanup: Callable[[Any], None] | None = None) -> None:
    """Initialise rclpy, build the node with ``make()``, ``spin(node)`` until stopped, clean up.

    A stop (SIGINT, SIGTERM, rclpy's shutdown, a context shut down under a call) is not a
    failure: the process then exits 0. A ``ValueError`` while building or running (a bad
    parameters file) prints one line ``<name>: error: ...`` and exits 2. ``cleanup(node)`` runs
    before ``destroy_node`` with further signals ignored.
    """
    try:
        _run(name, args, make, spin, cleanup)
    except KeyboardInterrupt:
        # A second SIGINT that lands after the first one's handling began but before the
        # cleanup ignores further signals: the stop was asked for twice, nothing failed.
        pass


def _run(name: str, args: list[str] | None, make: Callable[[], Any],
         spin: Callable[[Any], None], cleanup: Callable[[Any], None] | None) -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from .transport import RCLError

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    rclpy.init(args=args)
    node = None
    try:
        node = make()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # A SIGINT/SIGTERM shut the context down under a call (construction, wait, publish):
        # a stop request, not a failure.
        if rclpy.ok():
            raise
    except ValueError as err:
        print(f"{name}: error: {err}", flush=True)
        raise SystemExit(2) from None
    finally:
        ignore_stop_signals()
        if node is not None:
            if cleanup is not None:
                cleanup(node)
            node.destroy_node()
        rclpy.try_shutdown()
