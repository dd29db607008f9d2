"""The rclpy side of the controller's hot path, and its only use of rclpy's private API.

:class:`FastPath` takes the messages of one hot subscription through a wait set of its own;
:func:`spin_fast` runs a node with one, giving the executor paced turns for the rest;
:func:`parameter_overrides` is the node's ``--params-file`` / ``-p`` values before declaration.

These definitions are copies of those in ``friction_plant/transport.py`` (``lc_pid``
depends on nothing of ours); ``test/test_transport_copies.py`` keeps them identical.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

# Private: rclpy exports no public name for the exception its C layer raises (e.g. when a
# signal shut the context down between a node's construction and its spin).
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ["FastPath", "RCLError", "parameter_overrides", "spin_fast"]


class FastPath:
    """Take messages of one hot subscription without the executor's per-wait overhead.

    rclpy's executor rebuilds its wait set over every entity (6 parameter services, timers, ...)
    in Python on each wait: ~0.1-0.3 ms, as long as a whole DDS round trip. A lock-step loop waits
    once per step, so the hot subscription gets a wait set of its own; the executor still runs
    everything else (parameter services, timers) between hot messages (:func:`spin_fast`).

    Parameters
    ----------
    node : Node
        The node that owns ``subscription``.
    subscription : Subscription
        The hot subscription (raw or not: ``callback`` gets what its callback would).
    callback : callable
        Called with each message taken.
    """

    def __init__(self, node: Node, subscription: Any, callback: Callable[[Any], None]) -> None:
        # Private: the C extension's WaitSet is the only way to wait on one subscription
        # without the executor (rclpy.wait_set.WaitSet is not exposed for this in Jazzy).
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._ctx = node.context
        handle = self._ctx.handle
        assert handle is not None  # a node's context is initialised (and keeps its handle)
        self._ctx_handle = handle
        self._sub = subscription
        self._cb = callback
        self._ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, handle)

    def poll(self, timeout: float) -> bool:
        """Handle one message if one arrives within ``timeout`` s; return whether one did."""
        sub = self._sub
        # Private: take_message on the C handle, as the executor does, without its bookkeeping.
        with sub.handle:
            info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is None:
                with self._ctx_handle:
                    ws = self._ws
                    ws.clear_entities()
                    ws.add_subscription(sub.handle)
                    ws.wait(int(timeout * 1e9))
                info = sub.handle.take_message(sub.msg_type, sub.raw)
        if info is None:
            return False
        self._cb(info[0])
        return True


def spin_fast(node: Node, fast: FastPath, *, turn: float = 0.02, idle: float = 0.002) -> None:
    """Spin ``node``: the hot subscription via ``fast``, the rest via a normal executor.

    The executor gets a turn every ``turn`` s of wall time while hot messages flow, and after
    ``idle`` s without one, so parameter calls and timers are served within tens of ms. A turn
    costs ~0.2-0.4 ms (the wait set over all of the node's entities is rebuilt in Python): in a
    lock-step loop it sits on the critical path, so it is paced by time, not by message count.
    Returns when the node's context shuts down (also when that happens under a call).
    """
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    poll = fast.poll
    clock = time.monotonic
    try:
        while node.context.ok():
            end = clock() + turn
            while poll(idle) and clock() < end:
                pass
            executor.spin_once(timeout_sec=0.0)
    except RCLError:
        # A signal shut the context down under a wait, take or publish: a stop, not a failure.
        if node.context.ok():
            raise
    finally:
        executor.remove_node(node)
        executor.shutdown()


def parameter_overrides(node: Node) -> Mapping[str, Parameter]:
    """The parameter values given to ``node`` at start-up (params file, ``-p``), by name.

    Includes names the node has not declared (a params file may configure any friction model).
    """
    # Private: rclpy keeps the overrides in Node._parameter_overrides and has no public getter.
    return node._parameter_overrides
