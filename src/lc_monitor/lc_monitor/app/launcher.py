"""Process launcher behind ``lcsim run``, the DDS tests and the ROS benchmark.

Three pieces, all free of rclpy:

- :class:`DomainLease` allocates a ``ROS_DOMAIN_ID`` no other run on this host is using: one
  ``flock``-ed lock file per id. The lock dies with the process that holds it, so a crashed run
  never leaks an id; a :class:`ProcessGroup` given the lease passes the lock to its children,
  so the id stays taken until the last of them is gone too.
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` does *not* separate two runs on one host
  (measured, see ROS-NOTES), distinct domain ids do.
- :func:`resolve_executable` finds an executable the way ``ros2 run`` does: the package prefix
  from the ament index plus ``lib/<pkg>/<exe>``.
- :class:`ProcessGroup` starts node processes, each in its own session (so a Ctrl-C in the
  terminal reaches only us, and we decide how to stop them), and stops them by SIGINT to each
  process group, escalating to SIGTERM and SIGKILL, and reaps every child (PID 1 here does not).
  On Linux each child also gets SIGTERM from the kernel when we die without stopping it
  (SIGKILL, the OOM killer): ``PR_SET_PDEATHSIG``, set by a tiny exec shim
  (:data:`DIE_WITH_PARENT_SHIM`), so a killed run leaves no orphaned nodes on its domain.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

# Fast DDS computes its UDP ports from the domain id; ids above 101 collide with the ephemeral
# range on Linux. 0 is the default everyone else uses, so we never hand it out.
DOMAIN_MIN = 1
DOMAIN_MAX = 101
# Queue depth for joint_states readers that must not lose a sample (reliable, keep-last).
STATE_QOS_DEPTH = 10000
# Lock-step back-pressure: the plant's keep-all writers hold at most this many samples not yet
# acknowledged by every reader (Fast DDS resource limit; its default is 5000). The controller's
# joint_commands writer is keep-last 100: a command it overwrote before the recorder received it
# (e.g. the recorder's shared-memory port overflowed while it was starved) cannot be repaired.
# The plant stops when 64 of its samples are unacknowledged, so the controller gets no new state
# and has sent at most ~65 commands the recorder may lack: all still in its history of 100.
# Measured (2-core machine, loaded, alternating runs): 32 cost ~15-25 % of the loop rate, 64 is
# within the noise of Fast DDS's default (1142/1186 vs 1111/1306 steps/s).
PLANT_WRITER_BUDGET = 64
PROFILES_ENV = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def plant_profiles_env(folder: str | Path) -> dict[str, str]:
    """Write the lock-step plant's Fast DDS profile into ``folder``; its environment variables.

    One default writer profile: resource limits :data:`PLANT_WRITER_BUDGET` (rmw_fastrtps
    overrides only the ROS QoS policies of it, so the limits stay). For the plant process only.
    """
    b = PLANT_WRITER_BUDGET
    xml = ('<?xml version="1.0" encoding="UTF-8" ?><profiles xmlns="http://www.eprosima.com/'
           'XMLSchemas/fastRTPS_Profiles"><data_writer profile_name="lcsim_plant_writer" '
           'is_default_profile="true"><topic><resourceLimitsQos>'
           f"<max_samples>{b}</max_samples><max_instances>1</max_instances>"
           f"<max_samples_per_instance>{b}</max_samples_per_instance>"
           f"<allocated_samples>{b}</allocated_samples></resourceLimitsQos></topic>"
           "</data_writer></profiles>")
    path = Path(folder) / "fastdds-plant.xml"
    path.write_text(xml)
    return {name: str(path) for name in PROFILES_ENV}


def lock_dir() -> Path:
    """Directory holding one lock file per ROS domain id (shared by every user of the host)."""
    default = Path(tempfile.gettempdir()) / "lcsim-domains"
    path = Path(os.environ.get("LCSIM_DOMAIN_LOCK_DIR", default))
    path.mkdir(parents=True, exist_ok=True)
    return path


class DomainLease:
    """Exclusive use of one ``ROS_DOMAIN_ID`` on this host while the lease is held.

    Parameters
    ----------
    domain_id : int or None
        A specific id to take (``ValueError`` if it is outside 0..232), or None to pick a free one
        in ``DOMAIN_MIN..DOMAIN_MAX`` at random (seeded by ``seed`` if given).
    wait : bool
        For a specific id held by someone else: wait for it (True) or raise (False).
    seed : int or None
        Seed for the order in which free ids are tried.

    Raises
    ------
    ValueError
        Bad ``domain_id``.
    RuntimeError
        No free id (or the requested id is busy and ``wait`` is False).

    Example
    -------
    >>> with DomainLease() as lease:
    ...     env = {**os.environ, "ROS_DOMAIN_ID": str(lease.domain_id)}
    ...     DOMAIN_MIN <= lease.domain_id <= DOMAIN_MAX
    True
    """

    def __init__(self, domain_id: int | None = None, *, wait: bool = False,
                 seed: int | None = None) -> None:
        self._fd: int | None = None
        self.domain_id: int = -1
        if domain_id is not None:
            if isinstance(domain_id, bool) or not isinstance(domain_id, int) \
                    or not 0 <= domain_id <= 232:
                raise ValueError(f"domain_id must be an integer in 0..232, got {domain_id!r}")
            if not self._try(domain_id, blocking=wait):
                raise RuntimeError(f"ROS_DOMAIN_ID {domain_id} is in use by another lcsim run")
            return
        ids = list(range(DOMAIN_MIN, DOMAIN_MAX + 1))
        # Random order: concurrent starters rarely contend for the same lock.
        random.Random(seed if seed is not None else os.getpid() ^ time.monotonic_ns()).shuffle(ids)
        for candidate in ids:
            if self._try(candidate, blocking=False):
                return
        raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX}")

    def _try(self, domain_id: int, *, blocking: bool) -> bool:
        fd = os.open(lock_dir() / f"domain-{domain_id}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if blocking else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                return False
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        self.domain_id = domain_id
        return True

    def release(self) -> None:
        """Give the id back (idempotent)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    @property
    def held(self) -> bool:
        """True while the lease is held."""
        return self._fd is not None

    def fileno(self) -> int:
        """The locked file's descriptor (``ValueError`` once released).

        ``flock`` locks belong to the open file, so a child that inherits this descriptor holds
        the lock with us: it is freed when the last holder closes it or dies.
        """
        if self._fd is None:
            raise ValueError("the lease was released")
        return self._fd

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:
        self.release()


def ament_prefixes() -> list[str]:
    """The prefixes on ``AMENT_PREFIX_PATH``, in search order."""
    return [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def package_prefix(package: str) -> Path:
    """The install prefix of ``package`` from the ament index (like ``get_package_prefix``).

    Raises
    ------
    ValueError
        The package is not in the ament index of any prefix on ``AMENT_PREFIX_PATH``.
    """
    for prefix in ament_prefixes():
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            return Path(prefix)
    raise ValueError(
        f"package must be in the ament index, got package={package!r} "
        f"(AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r}; source setup.sh)")


def resolve_executable(package: str, executable: str) -> Path:
    """Resolve ``ros2 run PACKAGE EXECUTABLE``: ``<prefix>/lib/<package>/<executable>``.

    Raises
    ------
    ValueError
        Unknown package, or no such executable file in it.
    """
    path = package_prefix(package) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise ValueError(f"executable must exist in lib/{package}, got executable={executable!r} "
                         f"({path} is missing or not executable; run `make build`)")
    return path


def has_executable(package: str, executable: str) -> bool:
    """True if :func:`resolve_executable` would succeed."""
    try:
        resolve_executable(package, executable)
    except ValueError:
        return False
    return True


@dataclass
class NodeProcess:
    """One started OS process and where its output goes."""

    name: str
    argv: list[str]
    popen: subprocess.Popen[bytes]
    log_path: Path | None
    _log: IO[bytes] | None = field(default=None, repr=False)

    @property
    def pid(self) -> int:
        """OS process id (also its process group id: each runs in its own session)."""
        return self.popen.pid

    def alive(self) -> bool:
        """True while the process has not exited."""
        return self.popen.poll() is None

    def returncode(self) -> int | None:
        """Exit code, None while running (negative: killed by that signal)."""
        return self.popen.poll()


#: Run as ``python -I -S -c SHIM PARENT_PID ARGV...`` in place of ``ARGV``: ask the kernel for
#: SIGTERM when our parent dies (``prctl(PR_SET_PDEATHSIG)``; kept across ``execve`` of a
#: non-setuid file), give up at once if the parent died before that took effect (we were then
#: reparented: ``getppid()`` differs), reset what Python's start-up ignores and Popen's
#: ``restore_signals`` had reset (SIGPIPE, SIGXFSZ: ignored dispositions survive ``execve``),
#: then become ``ARGV`` (same pid: it stays the leader of its session). An exec shim, not
#: ``preexec_fn``: that runs Python in a forked copy of a process that has threads (the run's
#: DDS participant), which Popen documents as unsafe (a lock held by another thread at fork
#: time deadlocks the child), and it rules out Popen's vfork. ``-S``: no site, so no ``.pth``
#: re-exec of the venv's Python; the shim needs the standard library only.
DIE_WITH_PARENT_SHIM = (
    "import ctypes, os, signal, sys\n"
    "ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)\n"  # 1: PR_SET_PDEATHSIG
    "if os.getppid() != int(sys.argv[1]):\n"
    "    os._exit(1)\n"
    "signal.signal(signal.SIGPIPE, signal.SIG_DFL)\n"
    "signal.signal(signal.SIGXFSZ, signal.SIG_DFL)\n"
    "try:\n"
    "    os.execvp(sys.argv[2], sys.argv[2:])\n"
    "except OSError as err:\n"
    "    print(f'lcsim launcher: cannot execute {sys.argv[2]!r}: {err}', file=sys.stderr)\n"
    "    os._exit(127)\n"
)


def _die_with_parent(argv: list[str], env: Mapping[str, str]) -> list[str]:
    """``argv`` wrapped in :data:`DIE_WITH_PARENT_SHIM` where that is safe, else ``argv``.

    Only on Linux (``PR_SET_PDEATHSIG`` is Linux's; macOS and others have no such request, a
    watcher process would be needed: there a killed run still orphans its nodes) and only from
    the main thread: the signal fires when the *thread* that forked the child exits, so a child
    started from a short-lived thread would be stopped when that thread ends. Python's main
    thread lives until the interpreter exits.
    """
    if not sys.platform.startswith("linux") \
            or threading.current_thread() is not threading.main_thread():
        return argv
    # Popen raises for a missing executable; keep that (the shim could only log it).
    if shutil.which(argv[0], path=env.get("PATH", os.defpath)) is None:
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", argv[0])
    return [sys.executable, "-I", "-S", "-c", DIE_WITH_PARENT_SHIM, str(os.getpid()), *argv]


def _signal_group(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)


class ProcessGroup:
    """Start ROS node processes on one domain and stop all of them cleanly.

    Parameters
    ----------
    domain_id : int
        ``ROS_DOMAIN_ID`` for every process.
    log_dir : path or None
        Where each process's stdout+stderr go (``<name>.log``); None: inherit ours.
    env : mapping or None
        Extra environment variables.
    lease : DomainLease or None
        The lease of ``domain_id``: every child inherits its lock (:meth:`DomainLease.fileno`),
        so no other run can take the id while any of them lives, also after we died without
        stopping them (the children then still take their SIGTERM handling to exit).

    Notes
    -----
    Each child gets ``start_new_session=True``, so it is the leader of its own process group and
    ``os.killpg(pid, SIGINT)`` reaches it and any children it spawns; rclpy turns SIGINT into a
    clean shutdown (no ``/dev/shm`` leftovers, unlike SIGKILL).

    On Linux, a child started from the main thread gets SIGTERM from the kernel when this
    process dies without :meth:`stop` (``PR_SET_PDEATHSIG``, :data:`DIE_WITH_PARENT_SHIM`); the
    nodes shut down on SIGTERM as on SIGINT (the recorder finishes its bag). Call :meth:`start`
    from the main thread: the request is tied to the thread that forks, so from any other
    thread it is not made (the child is then stopped only by :meth:`stop`). It reaches the
    child itself, not its group: a node's own children are its business (the monitor's worker
    asks for the same signal itself).
    """

    def __init__(self, domain_id: int, *, log_dir: str | Path | None = None,
                 env: Mapping[str, str] | None = None,
                 lease: DomainLease | None = None) -> None:
        self.domain_id = domain_id
        self.lease = lease
        self.log_dir = Path(log_dir) if log_dir is not None else None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ)
        self.env.update(env or {})
        self.env["ROS_DOMAIN_ID"] = str(domain_id)
        # Our children must talk to each other only: drop a localhost-only setting that would not
        # isolate anyway, and keep every child's logs beside ours.
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        self.processes: list[NodeProcess] = []

    def start(self, name: str, argv: Sequence[str],
              env: Mapping[str, str] | None = None) -> NodeProcess:
        """Start ``argv`` as process ``name`` in its own session (``env``: extra variables).

        On Linux, from the main thread, the process also dies (SIGTERM) with us (class notes).
        """
        full_env = {**self.env, **(env or {})}
        command = _die_with_parent(list(argv), full_env)  # before the log is opened: may raise
        log_path = None
        out: IO[bytes] | int | None = None
        log = None
        if self.log_dir is not None:
            log_path = self.log_dir / f"{name}.log"
            log = open(log_path, "ab")  # closed in stop()
            out = log
        popen = subprocess.Popen(
            command, env=full_env, stdin=subprocess.DEVNULL, stdout=out,
            stderr=subprocess.STDOUT if out is not None else None, start_new_session=True,
            pass_fds=(self.lease.fileno(),) if self.lease is not None else ())
        proc = NodeProcess(name, list(argv), popen, log_path, log)
        self.processes.append(proc)
        return proc

    def start_node(self, name: str, package: str, executable: str,
                   ros_args: Sequence[str] = (),
                   env: Mapping[str, str] | None = None) -> NodeProcess:
        """Start ``ros2 run package executable --ros-args ...`` resolved via the ament index."""
        exe = resolve_executable(package, executable)
        argv = [str(exe)]
        if ros_args:
            argv += ["--ros-args", *ros_args]
        return self.start(name, argv, env)

    def start_python(self, name: str, args: Sequence[str]) -> NodeProcess:
        """Start ``python args...`` with our interpreter (helpers such as the ping-pong echo)."""
        return self.start(name, [sys.executable, *args])

    def stop_one(self, proc: NodeProcess, *, grace: float = 5.0) -> int | None:
        """Stop one process: SIGINT its group, then SIGTERM, then SIGKILL; reap; return code."""
        steps = ((signal.SIGINT, grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0))
        for sig, wait in steps:
            if proc.popen.poll() is not None:
                break
            _signal_group(proc.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.popen.wait(timeout=wait)
        # The leader may be gone while something it spawned still holds the group.
        _signal_group(proc.pid, signal.SIGKILL)
        rc = proc.popen.wait()
        if proc._log is not None:
            proc._log.close()
            proc._log = None
        return rc

    def stop(self, *, grace: float = 5.0) -> dict[str, int | None]:
        """Stop every process (SIGINT to all groups at once, then escalate); return exit codes."""
        live = [p for p in self.processes if p.popen.poll() is None]
        for p in live:
            _signal_group(p.pid, signal.SIGINT)
        deadline = time.monotonic() + grace
        for p in live:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
        codes = {}
        for p in self.processes:
            codes[p.name] = self.stop_one(p, grace=0.0)
        return codes

    def __iter__(self) -> Iterator[NodeProcess]:
        return iter(self.processes)

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def params_file(sections: Mapping[str, Mapping[str, object]], path: str | Path) -> Path:
    """Write a ROS 2 ``--params-file`` from ``{node: {param: value}}`` (nested dicts allowed).

    A bare node name is written as the wildcard key ``/**/NAME`` (the node in any namespace).
    """
    import yaml  # local: only the launcher writes parameter files

    doc = {(node if node.startswith("/") else f"/**/{node}"): {"ros__parameters": dict(values)}
           for node, values in sections.items()}
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def node_sections(sections: Mapping[str, Any], *, duration: float | None = None,
                  realtime: bool = False, subscribers: int = 2,
                  extra: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, dict]:
    """The per-node parameters of a run: the scenario's sections plus run settings.

    Parameters
    ----------
    sections : mapping
        ``Scenario.sections`` (``{node: {"ros__parameters": {...}}}``).
    duration : float or None
        Sim seconds to run (the plant's ``end_time``); None runs until stopped.
    realtime : bool
        Wall-clock mode instead of lock-step (then nobody uses sim time).
    subscribers : int
        ``joint_states`` readers the lock-step plant waits for before ``t = 0``.
    extra : mapping or None
        More ``{node: {param: value}}`` to merge in (e.g. the recorder's section).

    Raises
    ------
    ValueError
        ``duration`` not positive and finite, ``subscribers`` negative, or the plant or pid
        section lacks a parameter its node requires (:func:`missing_node_parameters`): the node
        would refuse to start.
    """
    import copy
    import math

    if duration is not None and not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be finite and > 0, got duration={duration}")
    if subscribers < 0:
        raise ValueError(f"subscribers must be >= 0, got subscribers={subscribers}")
    out: dict[str, dict] = {}
    for node in ("plant", "pid", "monitor"):
        body = sections.get(node, {})
        out[node] = copy.deepcopy(dict(body.get("ros__parameters", {})))
    missing = missing_node_parameters(sections)
    if missing:
        raise ValueError(f"the scenario lacks {', '.join(missing)}: its nodes require them "
                         "(plant: mass, friction.model; pid: p, i, d, setpoint; per joint, its "
                         "own or the shared one) and would refuse to start")
    sim = not realtime
    out["plant"].update(clock_mode="realtime" if realtime else "lockstep",
                        wait_for_subscribers=int(subscribers), use_sim_time=False,
                        end_time=float(duration) if duration is not None else 0.0)
    out["pid"]["use_sim_time"] = sim
    out["monitor"]["use_sim_time"] = sim
    for node, values in (extra or {}).items():
        out.setdefault(node, {}).update(values)
    return out


def missing_node_parameters(sections: Mapping[str, Any]) -> list[str]:
    """What the plant and pid nodes require that these scenario sections do not give.

    The nodes refuse to start without them (``friction_plant.plant.REQUIRED_PARAMETERS``,
    ``lc_pid.pid.REQUIRED_PARAMETERS``, per joint of a section's ``joints``); names come back as
    ``section.name`` (``pid.elbow.i``).
    """
    from friction_plant.lifecycle import missing_parameters
    from friction_plant.plant import REQUIRED_PARAMETERS as PLANT_REQUIRED
    from lc_monitor.params import flatten_params
    from lc_pid.pid import REQUIRED_PARAMETERS as PID_REQUIRED

    out: list[str] = []
    for node, required in (("plant", PLANT_REQUIRED), ("pid", PID_REQUIRED)):
        params = dict(sections.get(node, {}).get("ros__parameters", {}))
        joints = [str(j) for j in params.get("joints") or ()]
        given = set(flatten_params(params))
        out += [f"{node}.{name}" for name in missing_parameters(given, required, joints)]
    return out
