"""Feeds a :class:`~lc_monitor.monitor.joint_models.ModelBook` from ROS (plumbing only).

For every node the book names (:attr:`ModelBook.sources`: ros2_control controllers, our
``plant`` and ``pid`` nodes) a :class:`ModelFeed` reads all parameters over the node's parameter
services once they are reachable (``list_parameters`` then ``get_parameters``), and follows
``/parameter_events`` filtered by node name after that. Events that arrive while a node's
parameters are being fetched are replayed, in order, after the fetched snapshot, so a change made
during the fetch is not lost; events of a node not yet fetched are dropped (the fetch reads its
current values). A node with a parameter declared without a value (rclpy's service then answers
a whole ``get_parameters`` with nothing) is asked for each parameter alone.

The owner (the monitor node) calls :meth:`ModelFeed.poll` from a timer and gets
the joints whose model changed.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from lc_monitor.monitor.joint_models import ModelBook

__all__ = ["EVENTS_QOS", "ModelFeed"]

#: ``/parameter_events`` subscription: reliable, deep enough for a controller's start-up burst
#: (each declared parameter is one event).
EVENTS_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)


class ModelFeed:
    """Reads the book's source nodes' parameters and follows their changes.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the parameter clients and the ``/parameter_events`` subscription.
    book : ModelBook
        The book to feed; its :attr:`~ModelBook.sources` are fully qualified node names.
    """

    def __init__(self, node: Node, book: ModelBook) -> None:
        self._book = book
        self._clients = {name: AsyncParameterClient(node, name) for name in book.sources}
        self._state = dict.fromkeys(self._clients, "waiting")   # -> fetching -> read
        self._during_fetch: dict[str, list[tuple[dict[str, Any], list[str]]]] = {}
        self._changed: set[str] = set()
        self._sub = node.create_subscription(ParameterEvent, "/parameter_events",
                                             self._on_event, EVENTS_QOS)

    def poll(self) -> frozenset[str]:
        """Start fetching every source that became reachable; return the joints whose model
        changed since the last call."""
        for name, client in self._clients.items():
            if self._state[name] == "waiting" and client.services_are_ready():
                self._fetch(name)
        changed, self._changed = frozenset(self._changed), set()
        return changed

    def state(self, name: str) -> str:
        """``waiting`` (not reachable yet), ``fetching`` or ``read`` for a source node."""
        return self._state[name]

    def _on_event(self, msg: ParameterEvent) -> None:
        state = self._state.get(msg.node)
        if state is None or state == "waiting":
            return  # not ours, or not fetched yet (the fetch reads the current values)
        params = {p.name: parameter_value_to_python(p.value)
                  for p in [*msg.new_parameters, *msg.changed_parameters]}
        deleted = [p.name for p in msg.deleted_parameters]
        if state == "fetching":
            self._during_fetch[msg.node].append((params, deleted))
        else:
            self._changed |= self._book.on_parameters(msg.node, params, deleted)

    def _fetch(self, name: str) -> None:
        client = self._clients[name]
        self._state[name] = "fetching"
        self._during_fetch[name] = []

        def failed() -> None:  # the node went away mid-fetch: try again when it is back
            self._state[name] = "waiting"
            self._during_fetch.pop(name, None)

        def done(values: dict[str, Any]) -> None:
            self._changed |= self._book.on_parameters(name, values)
            for params, deleted in self._during_fetch.pop(name, []):
                self._changed |= self._book.on_parameters(name, params, deleted)
            self._state[name] = "read"

        def got_values(names: list[str], fut: Any) -> None:
            res = fut.result()
            if res is None:
                failed()
                return
            if len(res.values) == len(names):
                done({n: parameter_value_to_python(v)
                      for n, v in zip(names, res.values, strict=True)})
                return
            # One parameter declared without a value empties the whole answer of rclpy's
            # get_parameters service: ask for each name alone, skipping the ones without one.
            # One request at a time: a burst overflows the client's response history (depth
            # 10, services default) and the answers beyond it are lost.
            answers: dict[str, Any] = {}
            left = list(reversed(names))

            def got_one(n: str, f: Any) -> None:
                one = f.result()
                if one is not None and len(one.values) == 1:
                    answers[n] = parameter_value_to_python(one.values[0])
                ask_next()

            def ask_next() -> None:
                if not left:
                    done(answers)
                    return
                n = left.pop()
                client.get_parameters([n], callback=lambda f: got_one(n, f))

            ask_next()

        def got_names(fut: Any) -> None:
            res = fut.result()
            if res is None:
                failed()
                return
            names = list(res.result.names)
            client.get_parameters(names, callback=lambda f: got_values(names, f))

        client.list_parameters(callback=got_names)
