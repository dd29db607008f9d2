"""Isolation fixtures for tests that start real DDS nodes.

Each test gets its own ``ROS_DOMAIN_ID`` (a :class:`lc_monitor.app.launcher.DomainLease`, the same
flock-ed lock files ``lcsim run`` uses, so tests and runs on this host never share a domain), a
:class:`ProcessGroup` whose processes are stopped (SIGINT to each group, escalation, reaping) even
when the test fails, and an rclpy context of its own for the test's observer nodes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from lc_monitor.app.launcher import DomainLease, ProcessGroup, params_file


class DdsEnv:
    """One isolated DDS world: a domain id, child processes, and in-test rclpy nodes."""

    def __init__(self, lease: DomainLease, tmp: Path) -> None:
        self.lease = lease
        self.domain_id = lease.domain_id
        self.tmp = tmp
        self.group = ProcessGroup(self.domain_id, log_dir=tmp / "logs",
                                  env={"ROS_LOG_DIR": str(tmp / "roslog")})
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []

    def node(self, name: str, **kwargs: Any) -> Node:
        """An rclpy node in this test's context, spun by :meth:`spin_until`."""
        n = Node(name, context=self.context, **kwargs)
        self.nodes.append(n)
        self.executor.add_node(n)
        return n

    def params(self, sections: dict[str, dict], name: str = "params.yaml") -> Path:
        """Write a ``--params-file`` for ``{node: {param: value}}``."""
        return params_file(sections, self.tmp / name)

    def start(self, node: str, package: str, exe: str, params: Path | None = None,
              extra: tuple[str, ...] = ()) -> Any:
        """Start an installed node executable with the params file (``ros2 run`` style)."""
        args: list[str] = []
        if params is not None:
            args += ["--params-file", str(params)]
        args += list(extra)
        return self.group.start_node(node, package, exe, args)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin the test's nodes until ``predicate()`` or ``timeout`` wall seconds; return it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        """Spin the test's nodes for ``seconds`` of wall time."""
        self.spin_until(lambda: False, seconds)

    def log_of(self, proc: Any) -> str:
        """What a child process has written to its log so far."""
        path = proc.log_path
        return path.read_text(errors="replace") if path is not None and path.exists() else ""

    def logs(self) -> str:
        """All child logs, for assertion messages."""
        out = []
        for p in self.group.processes:
            if p.log_path is not None and p.log_path.exists():
                out.append(f"--- {p.name} (rc={p.returncode()}) ---\n"
                           + p.log_path.read_text(errors="replace")[-3000:])
        return "\n".join(out)

    def close(self) -> None:
        self.group.stop(grace=5.0)
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        self.lease.release()


@pytest.fixture
def dds(tmp_path: Path) -> Iterator[DdsEnv]:
    """An isolated DDS environment, torn down (processes reaped, id released) on any outcome."""
    lease = DomainLease()
    env = DdsEnv(lease, tmp_path)
    try:
        yield env
    finally:
        env.close()
