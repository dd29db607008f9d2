"""When the plant node steps and with what effort: lock-step, real time, watchdog (no rclpy).

:class:`Stepper` is the node's state machine. The node feeds it commands (stamp, joint names,
efforts) and timer ticks; it answers whether a new sample is ready to publish, steps the
:class:`~friction_plant.plant.Plant` of every joint itself (one plant per joint, in
:attr:`NodeConfig.joint_names` order; the joints share the control period and the clock), and
queues what is worth logging in :attr:`Stepper.notices`. Wall time (start-up settling, the
lock-step timeout) comes from an injectable clock, so the whole behaviour is testable without DDS.

Lock-step (``clock_mode = "lockstep"``): sample ``k`` (stamp ``k * control_period``) is published,
the command stamped with exactly that stamp advances the plant one period; any other stamp (a
late answer to a sample already given up on, or one from the future) is ignored. With no such
command within ``lockstep_timeout`` s of wall time the plant advances anyway, holding the last
command. Real time: a wall timer advances the plant; any finite command is taken.

Watchdog (both modes): no fresh finite command for ``command_timeout`` s of *plant* time ->
effort 0 until a command arrives again.

A command carries every joint's effort (one JointState, matched by name, in any order, other
names allowed; an unnamed command carries exactly one effort per joint, in our order). Bad input
is never integrated (each case is ignored whole, with a throttled notice): a command without one
of our joints, with name and effort arrays of different lengths, a non-finite effort or one beyond
:data:`MAX_ABS_COMMAND` for any joint; in lock-step any stamp but the awaited one (duplicates,
old, future, zero); in real time a stamp older than the last command taken. Should a step still
leave a joint's plant with a non-finite state (parameters that overflow, e.g. a huge external
force on a tiny mass), that plant is rebuilt at its last finite position and velocity (state held,
throttled warning), so what is published stays finite.

One ``/clock`` per ROS domain: a lock-step plant owns sim time for every node in its domain, so a
second ``/clock`` writer there (another lock-step plant, a bag replay) makes every sim-time node
see a jumping clock. :func:`check_clock_writers` is the rule the node applies to the graph before
t = 0 and on every timer tick after: it raises :class:`ClockConflict` and the plant stops.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from friction_plant.models import check_finite
from friction_plant.plant import Plant

CLOCK_MODES = ("lockstep", "realtime")
JOINT_TYPES = ("prismatic", "revolute")
STARTUP_SETTLE = 0.3  # s of wall time after matching: both ends of each match have completed
#: Largest command magnitude taken [N or N m]; larger ones are ignored as corrupt (1e12 N moves a
#: 1 kg mass 1e7 m in one 5 ms period: no servo loop sends that).
MAX_ABS_COMMAND = 1e12

Notice = tuple[str, str, bool]
"""``(level, text, throttled)``: level ``"info"`` or ``"warning"``; throttled: may repeat often."""


@dataclass(frozen=True)
class NodeConfig:
    """Node-level settings of the plant (the physics lives in PlantParams and the friction model).

    ``joints`` names the joints of a multi-joint plant in JointState order (each with its own
    plant); empty (the default) means the one joint ``joint_name``. ``x0``, ``v0`` and
    ``joint_type`` describe that single joint: a multi-joint node keeps each joint's own with its
    plant and sets these to its first joint's.

    Raises
    ------
    ValueError
        A non-finite or out-of-range value, an unknown ``clock_mode`` or ``joint_type``, an
        empty ``joint_name``, a ``joints`` list with an empty or repeated name.
    """

    control_period: float
    x0: float
    v0: float
    joint_name: str
    clock_mode: str
    command_timeout: float
    lockstep_timeout: float
    publish_friction: bool
    wait_for_subscribers: int
    end_time: float
    joint_type: str = "prismatic"
    joints: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("control_period", "x0", "v0", "command_timeout", "lockstep_timeout",
                     "end_time"):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        for name in ("joint_name", "clock_mode", "joint_type"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"{name} must be a string, got {name}={getattr(self, name)!r}")
        if not isinstance(self.publish_friction, bool):
            raise ValueError("publish_friction must be true or false, got "
                             f"publish_friction={self.publish_friction!r}")
        if self.control_period <= 0.0:
            raise ValueError(
                f"control_period must be > 0, got control_period={self.control_period}")
        for name in ("command_timeout", "lockstep_timeout", "end_time"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {name}={getattr(self, name)}")
        if self.clock_mode not in CLOCK_MODES:
            raise ValueError(f"clock_mode must be one of {CLOCK_MODES}, "
                             f"got clock_mode={self.clock_mode!r}")
        if self.joint_type not in JOINT_TYPES:
            raise ValueError(f"joint_type must be one of {JOINT_TYPES}, "
                             f"got joint_type={self.joint_type!r}")
        if not self.joint_name:
            raise ValueError(f"joint_name must be non-empty, got joint_name={self.joint_name!r}")
        if self.wait_for_subscribers < 0:
            raise ValueError("wait_for_subscribers must be >= 0, "
                             f"got wait_for_subscribers={self.wait_for_subscribers}")
        if not isinstance(self.joints, tuple | list) or not all(
                isinstance(j, str) and j for j in self.joints):
            raise ValueError(
                f"joints must be a list of non-empty names, got joints={self.joints!r}")
        object.__setattr__(self, "joints", tuple(self.joints))
        if len(set(self.joints)) != len(self.joints):
            raise ValueError(f"joints must not repeat a name, got joints={list(self.joints)!r}")

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints in JointState order: ``joints``, or ``(joint_name,)`` when it is empty."""
        return self.joints or (self.joint_name,)

    @property
    def period_ns(self) -> int:
        """One control period in integer ns (stamps are ``k * period_ns``, as in simulate.py)."""
        return round(self.control_period * 1e9)


class ClockConflict(ValueError):
    """Another node publishes ``/clock`` in the lock-step plant's ROS domain."""


def check_clock_writers(writers: Sequence[str], own: str) -> None:
    """The one-``/clock``-per-domain rule, applied to the ``/clock`` writers the graph shows.

    Parameters
    ----------
    writers : sequence of str
        The fully qualified node name of every ``/clock`` publisher in the domain, our own
        included (one entry per publisher).
    own : str
        Our node's fully qualified name.

    Raises
    ------
    ClockConflict
        If there is any writer but ours, naming them.

    Examples
    --------
    >>> check_clock_writers(["/arm1/plant"], "/arm1/plant")
    >>> try:
    ...     check_clock_writers(["/arm1/plant", "/arm2/plant"], "/arm1/plant")
    ... except ClockConflict as err:
    ...     print(str(err)[:62])
    another node publishes /clock in this ROS domain (/arm2/plant)
    """
    if len(writers) <= 1:
        return
    others = list(writers)
    if own in others:
        others.remove(own)
    raise ClockConflict(
        f"another node publishes /clock in this ROS domain ({', '.join(sorted(others))}): a "
        "lock-step plant must be the only /clock publisher of its domain (run each loop on its "
        "own ROS_DOMAIN_ID; lcsim run leases one per run); the plant stops stepping")


UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
"""The node name the ROS graph gives an endpoint whose node it has not (yet) learned."""
UNKNOWN_WRITER_GRACE = 30.0
"""Seconds a ``/clock`` writer of unknown node may be seen before it counts as a conflict: longer
than Fast DDS's default participant lease (20 s), within which a killed process's announcements
can still reach a new participant of the same domain."""


class ClockWriterCheck:
    """:func:`check_clock_writers` that tolerates, for a while, writers of unknown node.

    A writer the graph names ``_NODE_NAME_UNKNOWN_`` is a participant being discovered, or the
    stale announcement of a process killed on this domain (seen once under load: the lock-step
    plant stopped at t = 0.3 s over such a writer). A named other writer is a conflict at once;
    one of unknown node only when it has been seen for ``grace`` seconds.

    Examples
    --------
    >>> check = ClockWriterCheck(grace=30.0)
    >>> check(["/plant", "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"], "/plant", now=0.0)
    >>> check(["/plant", "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"], "/plant", now=29.0)
    >>> try:
    ...     check(["/plant", "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"], "/plant", now=31.0)
    ... except ClockConflict:
    ...     print("conflict")
    conflict
    """

    def __init__(self, grace: float = UNKNOWN_WRITER_GRACE) -> None:
        self.grace = grace
        self._unknown_since: float | None = None

    def __call__(self, writers: Sequence[str], own: str, *, now: float) -> None:
        """Check ``writers`` (as :func:`check_clock_writers`) at monotonic time ``now``.

        Raises
        ------
        ClockConflict
            A named writer but ours, or one of unknown node seen for ``grace`` seconds.
        """
        named = [w for w in writers if not w.endswith(UNKNOWN_NODE)]
        if len(named) == len(writers):
            self._unknown_since = None
        else:
            if self._unknown_since is None:
                self._unknown_since = now
            if now - self._unknown_since < self.grace:
                writers = named
        check_clock_writers(writers, own)


class Stepper:
    """The plant node's lock-step / real-time / watchdog state machine, for one or more joints.

    Parameters
    ----------
    cfg : NodeConfig
        Read on every step: assign a new one to :attr:`cfg` to change timeouts or ``end_time``
        (its :attr:`~NodeConfig.joint_names` must stay the same).
    plant : Plant or sequence of Plant
        One plant per joint of ``cfg.joint_names``, in that order, each stepped in place; assign
        to :attr:`plants` (or :attr:`plant` for one joint) to swap one between two steps.
    clock : callable
        Wall time in seconds (monotonic), for start-up settling and the lock-step timeout.

    Attributes
    ----------
    k : int
        Index of the sample published last (its stamp is :meth:`stamp_ns`).
    plants : list of Plant
        The joints' plants, in ``cfg.joint_names`` order.
    applied : tuple of float
        Effort per joint applied over the interval that ends at sample ``k`` (0 at the first).
    notices : list of Notice
        What happened that is worth logging; the caller logs and clears it.
    timeouts, rejected_commands : int
        Lock-step timeouts so far; non-finite or out-of-range commands ignored so far.
    non_finite_steps : int
        Joint steps that left a plant non-finite (each undone: the joint's state was held).

    Raises
    ------
    ValueError
        If the number of plants is not the number of joints.

    Examples
    --------
    >>> from friction_plant.models import make_model
    >>> from friction_plant.plant import PlantParams
    >>> cfg = NodeConfig(control_period=0.01, x0=0.0, v0=0.0, joint_name="j",
    ...                  clock_mode="lockstep", command_timeout=0.0, lockstep_timeout=0.5,
    ...                  publish_friction=False, wait_for_subscribers=0, end_time=0.0)
    >>> t = [0.0]
    >>> s = Stepper(cfg, Plant(PlantParams(mass=1.0), make_model("coulomb")), clock=lambda: t[0])
    >>> s.tick(lambda: True), t.__setitem__(0, 0.3), s.tick(lambda: True)  # settle, then t = 0
    (False, None, True)
    >>> s.command(5_000_000, ("j",), [1.0]), s.command(0, ("j",), [1.0]), s.k, s.u_applied
    (False, True, 1, 1.0)
    """

    def __init__(self, cfg: NodeConfig, plant: Plant | Sequence[Plant], *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        plants = [plant] if isinstance(plant, Plant) else list(plant)
        names = cfg.joint_names
        if len(plants) != len(names):
            raise ValueError(f"one plant per joint is needed, got {len(plants)} plants for "
                             f"joints={list(names)!r}")
        self.cfg = cfg
        self.plants = plants
        self._names = names
        self._clock = clock
        self.k = 0
        self.t0_ns = 0                  # stamp of sample 0 (real time: the node's clock)
        self._zero = (0.0,) * len(names)
        self.applied: tuple[float, ...] = self._zero
        self.notices: list[Notice] = []
        self.timeouts = 0
        self.rejected_commands = 0
        self.non_finite_steps = 0
        self.started = False
        self.finished = False
        self._pending_ns: int | None = None  # stamp whose command we wait for (lock-step)
        self._wait_start = 0.0
        self._u_last = self._zero       # last fresh finite command, per joint
        self._last_fresh_t = 0.0        # plant time of the last fresh command
        self._fresh_for_k = False
        self._watchdog_tripped = False
        self._ready_since: float | None = None
        self._wall_start = 0.0
        self._cmd_names: tuple[str, ...] | None = None
        self._cmd_idx: tuple[int, ...] | str = ()
        self._last_cmd_ns: int | None = None  # stamp of the last command taken (real time)
        self._good = [(p.state.x, p.state.v) for p in plants]  # last finite (x, v) per joint

    # ---------------------------------------------------------------- joints
    @property
    def plant(self) -> Plant:
        """The plant of a single-joint stepper (:attr:`plants` holds every joint's)."""
        self._single("plant")
        return self.plants[0]

    @plant.setter
    def plant(self, plant: Plant) -> None:
        self._single("plant")
        self.plants[0] = plant

    @property
    def u_applied(self) -> float:
        """The effort of a single-joint stepper's joint over the interval ending at sample k."""
        self._single("u_applied")
        return self.applied[0]

    def _single(self, what: str) -> None:
        if len(self._names) != 1:
            raise ValueError(f"{what} is for a single-joint stepper, this one has joints "
                             f"{list(self._names)!r} (use plants / applied)")

    # ---------------------------------------------------------------- time
    def stamp_ns(self) -> int:
        """Stamp of sample :attr:`k` in integer ns."""
        return self.t0_ns + self.k * self.cfg.period_ns

    @property
    def plant_time(self) -> float:
        """Plant time of sample :attr:`k` [s]."""
        return self.k * self.cfg.control_period

    def _last_sample(self) -> bool:
        end = self.cfg.end_time
        return end > 0.0 and self.plant_time >= end - 1e-9 * self.cfg.control_period

    # ---------------------------------------------------------------- commands
    def _index(self, names: tuple[str, ...]) -> tuple[int, ...] | str:
        """Where each of our joints is in ``names``, or the first joint missing from it."""
        if not names:
            return tuple(range(len(self._names)))  # unnamed: our order
        for joint in self._names:
            if joint not in names:
                return joint
        return tuple(names.index(joint) for joint in self._names)

    def command(self, ns: int, names: tuple[str, ...], effort: Sequence[float]) -> bool:
        """Take a command stamped ``ns``; return True when the plant stepped (publish sample k).

        The effort of each joint of ``cfg.joint_names`` is taken by name (an unnamed command
        carries one effort per joint, in our order). A command without one of our joints, with
        arrays of different lengths or with a non-finite or huge effort is ignored whole with a
        throttled notice; in lock-step, so is any stamp but the awaited one.
        """
        if names != self._cmd_names:  # cache the indices: the name list rarely changes
            self._cmd_names = names
            self._cmd_idx = self._index(names)
        idx = self._cmd_idx
        if isinstance(idx, str):
            self.notices.append(("warning", f"joint_commands without joint {idx!r}: ignored",
                                 True))
            return False
        if len(effort) != (len(names) or len(idx)):
            self.notices.append((
                "warning", f"joint_commands with {len(names)} names and {len(effort)} efforts: "
                           "ignored", True))
            return False
        us = tuple([float(effort[i]) for i in idx])
        for j, u in enumerate(us):
            if not abs(u) <= MAX_ABS_COMMAND:  # NaN fails too
                self.rejected_commands += 1
                which = f" for joint {self._names[j]!r}" if len(us) > 1 else ""
                text = (f"non-finite command {u!r}{which} ignored" if not math.isfinite(u) else
                        f"command {u!r}{which} beyond +-{MAX_ABS_COMMAND:g} ignored")
                self.notices.append(("warning", text, True))
                return False
        if self.cfg.clock_mode != "lockstep":
            last = self._last_cmd_ns
            if last is not None and ns < last:
                self.notices.append(("warning", "joint_commands stamp went backwards: ignored",
                                     True))
                return False
            self._last_cmd_ns = ns
            self._accept(us)
            return False
        if self._pending_ns is None or ns != self._pending_ns:
            return False  # a late answer to a sample we already gave up on (or not yet due)
        self._accept(us)
        return self._step_lockstep()

    def _accept(self, us: tuple[float, ...]) -> None:
        self._u_last = us
        self._last_fresh_t = self.plant_time
        self._fresh_for_k = True
        if self._watchdog_tripped:
            self.notices.append(("info", "commands resumed", False))
            self._watchdog_tripped = False

    def _effort(self) -> tuple[float, ...]:
        """The efforts for the next step: last fresh command, or 0 when the watchdog trips."""
        stale_for = self.plant_time - self._last_fresh_t
        timeout = self.cfg.command_timeout
        if timeout > 0.0 and not self._fresh_for_k and stale_for >= timeout - 1e-12:
            if not self._watchdog_tripped:
                self.notices.append((
                    "warning",
                    f"no command for {stale_for:.3f} s (command_timeout {timeout} s): effort 0",
                    False))
                self._watchdog_tripped = True
            return self._zero
        return self._u_last

    def _advance(self) -> None:
        us = self._effort()
        period = self.cfg.control_period
        for j, plant in enumerate(self.plants):
            st = plant.step(us[j], period)
            if math.isfinite(st.x) and math.isfinite(st.v) and math.isfinite(st.friction_force):
                self._good[j] = (st.x, st.v)
            else:
                self._hold(j)
        self.applied = us
        self.k += 1
        self._fresh_for_k = False

    def _hold(self, j: int) -> None:
        # The step overflowed: rebuild the joint's plant at its last finite state (friction
        # element virgin there); the parameters were accepted, so the same plant builds again.
        self.non_finite_steps += 1
        old = self.plants[j]
        x, v = self._good[j]
        self.plants[j] = type(old)(old.params, old.friction, x0=x, v0=v)
        which = f"joint {self._names[j]!r}: " if len(self._names) > 1 else ""
        self.notices.append((
            "warning", f"{which}plant state became non-finite (mass {old.params.mass!r}, external "
                       f"force {old.params.external_force!r}): state held at x={x!r}, v={v!r}",
            True))

    # ---------------------------------------------------------------- lock-step
    def _step_lockstep(self) -> bool:
        if self._last_sample():
            self._pending_ns = None
            if not self.finished:
                self.finished = True
                wall = self._clock() - self._wall_start
                self.notices.append((
                    "info",
                    f"end_time {self.cfg.end_time} s reached: {self.k} steps in {wall:.3f} s "
                    f"wall ({self.k / max(wall, 1e-9):.1f} steps/s), {self.timeouts} timeouts",
                    False))
            return False
        self._advance()
        self._pending_ns = self.stamp_ns()
        self._wait_start = self._clock()
        return True

    def tick(self, ready: Callable[[], bool]) -> bool:
        """Lock-step timer tick; return True when sample :attr:`k` is new (publish it).

        Before ``t = 0``: once ``ready()`` (readers and writers matched) has held for
        :data:`STARTUP_SETTLE` s, sample 0 is due. After: advance if the awaited command is
        ``lockstep_timeout`` s late (0 = wait for ever).
        """
        now = self._clock()
        if not self.started:
            if not ready():
                self._ready_since = None
                return False
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since < STARTUP_SETTLE:
                return False
            self.notices.append(("info", "subscribers matched: t = 0", False))
            self.started = True
            self._wall_start = now
            self._pending_ns = self.stamp_ns()
            self._wait_start = now
            return True
        if self._pending_ns is None or self.cfg.lockstep_timeout <= 0.0:
            return False
        if now - self._wait_start < self.cfg.lockstep_timeout:
            return False
        self.timeouts += 1
        self.notices.append((
            "warning", f"no command for sample t = {self.plant_time:.4f} s within "
                       f"{self.cfg.lockstep_timeout} s: holding the last command", True))
        return self._step_lockstep()

    # ---------------------------------------------------------------- real time
    def realtime_tick(self, now_ns: int) -> bool:
        """Wall-timer tick in real-time mode; return True when sample :attr:`k` is new.

        The first tick starts the run at stamp ``now_ns``; each later one advances a period
        until ``end_time``.
        """
        if not self.started:
            self.started = True
            self.t0_ns = now_ns
            return True
        if self._last_sample():
            if not self.finished:
                self.finished = True
                self.notices.append(("info", f"end_time {self.cfg.end_time} s reached", False))
            return False
        self._advance()
        return True
