"""Pure-rclpy stand-ins for ``ros2 param`` and ``ros2 topic echo``: ``lcsim param``, ``echo``.

PyPI has no ros2cli; these talk to any node over the standard ``rcl_interfaces`` parameter
services and subscribe to any topic whose message package is installed. Values are typed like
``ros2 param set`` (the text is read as YAML: ``5`` an integer, ``5.0`` a double, ``true`` a bool,
``[1.0, 2.0]`` a double array, anything else a string), with one convenience: an integer given for
a parameter the node declared as a double is sent as that double (``ros2 param set /pid p 5`` is
refused by the node, ``lcsim param set /pid p 5`` sets 5.0).
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Iterator
from typing import Any, TextIO

import rclpy
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from lc_monitor.params import did_you_mean

__all__ = ["PARAMETER_TYPE_NAMES", "Graph", "NodeNotFound", "echo", "format_value",
           "get_parameters", "list_parameters", "message_to_plain", "parse_value",
           "set_parameter"]

PARAMETER_TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: "not set", ParameterType.PARAMETER_BOOL: "boolean",
    ParameterType.PARAMETER_INTEGER: "integer", ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string", ParameterType.PARAMETER_BYTE_ARRAY: "byte array",
    ParameterType.PARAMETER_BOOL_ARRAY: "boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}


class NodeNotFound(LookupError):
    """A node or topic did not appear within the timeout (the message lists what did)."""


def parse_value(text: str) -> Any:
    """A parameter value from its command-line text, typed as ``ros2 param set`` types it.

    Raises
    ------
    ValueError
        A list mixing types (ROS arrays hold one type).

    Examples
    --------
    >>> parse_value("5.0"), parse_value("5"), parse_value("true"), parse_value("lugre")
    (5.0, 5, True, 'lugre')
    >>> parse_value("[1, 2.5]")
    Traceback (most recent call last):
    ...
    ValueError: value [1, 2.5] mixes types: a ROS array holds one type
    """
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text  # ros2 param set sends unparsable text as a string too
    if isinstance(value, bool | int | float):
        return value
    if isinstance(value, list) and value:
        kinds = {type(v) for v in value}
        if len(kinds) == 1 and kinds <= {bool, int, float, str}:
            return value
        raise ValueError(f"value {text} mixes types: a ROS array holds one type")
    return text


def format_value(value: Any) -> str:
    """A parameter value as ``lcsim param get`` prints it."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def message_to_plain(msg: Any) -> Any:
    """A ROS message as nested dicts and lists (field order kept), like ``ros2 topic echo``."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: message_to_plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, bytes):  # byte and char fields (e.g. DiagnosticStatus.level)
        return list(msg) if len(msg) != 1 else msg[0]
    if isinstance(msg, list | tuple) or hasattr(msg, "tolist"):
        return [message_to_plain(v) for v in (msg.tolist() if hasattr(msg, "tolist") else msg)]
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)
    return msg


def _fq(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def _close(word: str, names: list[str]) -> str:
    """The CLI's suggestion (:func:`lc_monitor.params.did_you_mean`) with a separating space."""
    hint = did_you_mean(word, names)
    return f"{hint} " if hint else ""


class Graph:
    """One rclpy node in a context of its own, on one domain; use as a context manager."""

    def __init__(self, domain_id: int | None = None) -> None:
        self.context = Context()
        kwargs = {} if domain_id is None else {"domain_id": domain_id}
        rclpy.init(context=self.context, **kwargs)
        self.node = Node(f"lcsim_cli_{id(self):x}", context=self.context,
                         start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut the context down (twice is harmless)."""
        if self.context.ok():
            self.executor.remove_node(self.node)
            self.node.destroy_node()
            self.executor.shutdown()
            rclpy.try_shutdown(context=self.context)

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``done()`` or ``timeout`` wall seconds; return ``done()``."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def node_names(self) -> list[str]:
        """Fully qualified names of the nodes seen (ours excluded)."""
        me = self.node.get_fully_qualified_name()
        names = (f"{ns.rstrip('/')}/{n}" for n, ns in self.node.get_node_names_and_namespaces())
        return sorted(n for n in set(names) if n != me and not n.startswith("/lcsim_cli_"))

    def parameter_client(self, node_name: str, timeout: float) -> AsyncParameterClient:
        """A parameter client of ``node_name`` once its services answer.

        Raises
        ------
        NodeNotFound
            Its parameter services did not appear within ``timeout`` (names the nodes seen).
        """
        name = _fq(node_name)
        client = AsyncParameterClient(self.node, name)
        if not self.spin_until(client.services_are_ready, timeout):
            seen = self.node_names()
            raise NodeNotFound(
                f"node {name} not found within {timeout:g} s on ROS_DOMAIN_ID "
                f"{self.context.get_domain_id()}: {_close(name, seen)}"
                f"nodes seen: {', '.join(seen) or 'none'}")
        return client

    def call(self, future: Any, what: str, timeout: float) -> Any:
        """The result of a service call future, or TimeoutError naming ``what``."""
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(f"{what}: no answer within {timeout:g} s")
        return future.result()

    def topic_type(self, topic: str, timeout: float) -> str:
        """The type of ``topic`` once it has a publisher.

        Raises
        ------
        NodeNotFound
            No publisher within ``timeout`` (names the topics seen).
        """
        topic = _fq(topic)
        found: list[str] = []

        def seen() -> bool:
            found[:] = [t for n, ts in self.node.get_topic_names_and_types() if n == topic
                        for t in ts]
            return bool(found) and self.node.count_publishers(topic) > 0

        if not self.spin_until(seen, timeout):
            topics = sorted(n for n, _ in self.node.get_topic_names_and_types())
            raise NodeNotFound(
                f"topic {topic} has no publisher within {timeout:g} s on ROS_DOMAIN_ID "
                f"{self.context.get_domain_id()}: {_close(topic, topics)}"
                f"topics seen: {', '.join(topics) or 'none'}")
        if len(set(found)) > 1:
            raise ValueError(f"topic {topic} has several types: {', '.join(sorted(set(found)))}")
        return found[0]

    def subscribe(self, topic: str, type_name: str) -> Iterator[Any]:
        """Messages of ``topic`` as they arrive (a generator; spins while it waits).

        The QoS is the publishers' (reliable and transient local only when every publisher
        offers it), as ``ros2 topic echo`` chooses it, so latched topics deliver their last
        message and best-effort publishers are heard.

        Raises
        ------
        ValueError
            The message type is not installed here.
        """
        topic = _fq(topic)
        try:
            pkg, sub, cls_name = type_name.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.{sub}"), cls_name)
        except (ImportError, AttributeError, ValueError):
            raise ValueError(f"topic {topic}: message type {type_name} is not installed "
                             "here") from None
        infos = self.node.get_publishers_info_by_topic(topic)
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = bool(infos) and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        qos = QoSProfile(
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        inbox: list[Any] = []
        sub_ = self.node.create_subscription(cls, topic, inbox.append, qos)
        try:
            while True:
                self.executor.spin_once(timeout_sec=0.1)
                while inbox:
                    yield inbox.pop(0)
        finally:
            self.node.destroy_subscription(sub_)


def get_parameters(g: Graph, node_name: str, names: list[str], timeout: float) -> dict[str, Any]:
    """``{name: value}`` of ``node_name``'s parameters (None: not set / undeclared)."""
    client = g.parameter_client(node_name, timeout)
    res = g.call(client.get_parameters(names), f"get_parameters of {node_name}", timeout)
    return {n: Parameter.from_parameter_msg(_as_param(n, v)).value
            if v.type != ParameterType.PARAMETER_NOT_SET else None
            for n, v in zip(names, res.values, strict=True)}


def _as_param(name: str, value: Any) -> Any:
    from rcl_interfaces.msg import Parameter as ParameterMsg

    return ParameterMsg(name=name, value=value)


def list_parameters(g: Graph, node_name: str, timeout: float) -> list[str]:
    """Every parameter name of ``node_name``, sorted."""
    client = g.parameter_client(node_name, timeout)
    res = g.call(client.list_parameters(), f"list_parameters of {node_name}", timeout)
    return sorted(res.result.names)


def _describe(g: Graph, client: AsyncParameterClient, node_name: str, names: list[str],
              timeout: float) -> list[Any]:
    """The node's ``ParameterDescriptor`` of each name."""
    res = g.call(client.describe_parameters(names), f"describe_parameters of {node_name}",
                 timeout)
    return list(res.descriptors)


def set_parameter(g: Graph, node_name: str, name: str, value: Any,
                  timeout: float) -> tuple[bool, str, Any]:
    """Set one parameter; ``(successful, the node's reason, the value sent)``."""
    client = g.parameter_client(node_name, timeout)
    (desc,) = _describe(g, client, node_name, [name], timeout)
    if desc.type == ParameterType.PARAMETER_DOUBLE and type(value) is int:
        value = float(value)  # 5 for a double: what the user means
    elif (desc.type == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(value, list)
          and all(type(v) is int for v in value)):
        value = [float(v) for v in value]
    param = Parameter(name, value=value)
    res = g.call(client.set_parameters([param]), f"set_parameters of {node_name}", timeout)
    (r,) = res.results
    return bool(r.successful), str(r.reason), value


def echo(g: Graph, topic: str, *, count: int | None, timeout: float, out: TextIO) -> int:
    """Print ``count`` messages of ``topic`` (None: until interrupted) as YAML documents."""
    type_name = g.topic_type(topic, timeout)
    n = 0
    for msg in g.subscribe(topic, type_name):
        out.write(yaml.safe_dump(message_to_plain(msg), sort_keys=False,
                                 default_flow_style=False, allow_unicode=True))
        out.write("---\n")
        out.flush()
        n += 1
        if count is not None and n >= count:
            break
    return n
