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

Required parameters: a node that needs values no default can stand for (a mass, a gain) checks
what its params file and ``-p`` gave with :func:`missing_parameters` and refuses to start with
:func:`missing_parameters_message` (raised as ``ValueError``: :func:`run_node` prints it as one
line and exits 2), so a file keyed for another node name never starts a loop with zero gains.
"""

from __future__ import annotations

import math
import re
import signal
import sys
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

__all__ = ["WarningThrottle", "ignore_stop_signals", "missing_parameters",
           "missing_parameters_message", "required_joints", "run_node",
           "stop_quietly_while_importing"]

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


def missing_parameters(given: Collection[str], required: Sequence[str],
                       joints: Sequence[str] = ()) -> list[str]:
    """The required parameters a node was not given, in order.

    Parameters
    ----------
    given : collection of str
        The parameter names the params file and ``-p`` gave the node.
    required : sequence of str
        The names it needs (``p``, ``friction.model``).
    joints : sequence of str
        A multi-joint node's joints: each joint ``J`` needs ``J.<name>`` or the shared
        ``<name>``; a missing one is reported as ``J.<name>``.

    Examples
    --------
    >>> missing_parameters({"p", "i"}, ("p", "i", "d"))
    ['d']
    >>> missing_parameters({"d", "elbow.p", "wrist.p"}, ("p", "d"), ("elbow", "base"))
    ['base.p']
    """
    if not joints:
        return [name for name in required if name not in given]
    return [f"{j}.{name}" for j in joints for name in required
            if name not in given and f"{j}.{name}" not in given]


def missing_parameters_message(node: str, missing: Sequence[str], required: Sequence[str],
                               joints: Sequence[str] = ()) -> str:
    """One line saying which required parameters node ``node`` (fully qualified) was not given.

    Examples
    --------
    >>> text = missing_parameters_message("/arm1/pid", ["p", "d"], ("p", "i", "d"))
    >>> text[:66], "/**/pid matches it in any namespace" in text
    ('missing required parameters p, d (required: p, i, d; no default is', True)
    """
    name = node.rsplit("/", 1)[-1]
    need = ", ".join(required)
    if joints:
        need += f", for each joint of joints ({', '.join(joints)}) its own or the shared one"
    return (f"missing required parameters {', '.join(missing)} (required: {need}; no default is "
            f"assumed): give them in the params file, keyed for this node ({node}; /**/{name} "
            "matches it in any namespace), or with -p")


def required_joints(node: str, given: Mapping[str, Any],
                    required: Sequence[str]) -> tuple[str, ...]:
    """The joints a node was started with (its ``joints`` value; ``()`` for one joint), after
    checking it was given every ``required`` parameter.

    Parameters
    ----------
    node : str
        The node's fully qualified name (for the message).
    given : mapping
        The parameters the params file and ``-p`` gave it (name -> rclpy ``Parameter``).
    required : sequence of str
        The names it needs, each per joint for a multi-joint node.

    Raises
    ------
    ValueError
        One line naming the missing parameters (:func:`missing_parameters_message`).
    """
    listed = given.get("joints")
    joints = tuple(str(j) for j in (listed.value or ())) if listed is not None else ()
    missing = missing_parameters(given, required, joints)
    if missing:
        raise ValueError(missing_parameters_message(node, missing, required, joints))
    return joints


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
             spin: Callable[[Any], None], *, cleanup: Callable[[Any], None] | None = None,
             interrupt_callbacks: bool = True) -> None:
    """Initialise rclpy, build the node with ``make()``, ``spin(node)`` until stopped, clean up.

    A stop (SIGINT, SIGTERM, rclpy's shutdown, a context shut down under a call) is not a
    failure: the process then exits 0. A ``ValueError`` while building or running (a bad
    parameters file, a missing required parameter), or rclpy's refusal of a params-file value of
    the wrong type or outside a declared range (``mass: 1`` for a double), prints one line
    ``<name>: error: ...`` and exits 2. ``cleanup(node)`` runs before ``destroy_node`` with
    further signals ignored.

    With ``interrupt_callbacks=False`` SIGINT raises no ``KeyboardInterrupt``: rclpy's own
    handler shuts the context down and the spin ends at its next wait, so a callback is never
    cut off half-way (the recorder: a message written to the file but not yet counted).
    """
    try:
        _run(name, args, make, spin, cleanup, interrupt_callbacks)
    except KeyboardInterrupt:
        # A second SIGINT that lands after the first one's handling began but before the
        # cleanup ignores further signals: the stop was asked for twice, nothing failed.
        pass


def _ignore(signum: int, frame: object) -> None:
    """A Python-level SIGINT handler that does nothing (rclpy's C handler stops the spin)."""


def _run(name: str, args: list[str] | None, make: Callable[[], Any],
         spin: Callable[[Any], None], cleanup: Callable[[Any], None] | None,
         interrupt_callbacks: bool = True) -> None:
    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    from .transport import RCLError

    signal.signal(signal.SIGINT, signal.default_int_handler if interrupt_callbacks else _ignore)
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
    except (ValueError, InvalidParameterTypeException, InvalidParameterValueException) as err:
        text = " ".join(str(err).split())  # one line
        print(f"{name}: error: {text}", flush=True)
        raise SystemExit(2) from None
    finally:
        ignore_stop_signals()
        if node is not None:
            if cleanup is not None:
                cleanup(node)
            node.destroy_node()
        rclpy.try_shutdown()
