"""Every watched joint's monitor, fed from one decoded ``JointState`` per message (no rclpy).

:class:`JointMonitors` holds one :class:`~lc_monitor.monitor.core.MonitorCore` per joint and is
what the monitor node and ``lcsim analyze`` both run:

- **which joints**: a list (``joints``), or every joint the ``JointState`` messages carry,
  followed as they appear (an empty list), at most ``max_joints``;
- **samples**: :meth:`JointMonitors.on_message` takes one decoded message (stamp, names,
  positions) and its receipt time; the name -> index layout is cached per names tuple (a
  publisher sends the same tuple every time: one dict lookup per message), so a message costs
  one lookup plus one detector update per watched joint;
- **levels** (diagnostic_msgs: OK 0, WARN 1, ERROR 2, STALE 3), by
  :meth:`JointMonitors.statuses`: OK/WARN only with data (the core's verdict on samples
  received within ``stale_timeout`` seconds of receipt time); ERROR when messages arrive but
  none carries the joint (the message lists the joints present and a close match); STALE when
  nothing has arrived yet, or the joint's samples stopped for more than ``stale_timeout`` s
  (its last measured values stay in the key/values);
- **units**: a joint's type comes from ``joint_types`` (``JOINT=TYPE`` entries), else the URDF
  (:meth:`JointMonitors.set_urdf`, ``robot_description``), else the model's mechanics (our
  plant node's ``joint_type``, a model file's), else it is unknown and the messages say so;
- **models**: each joint's core gets its loop model from a
  :class:`~lc_monitor.monitor.joint_models.ModelBook` (a model file, our plant and pid nodes,
  ros2_control controllers): when its core is made, and for the joints
  :meth:`JointMonitors.models_changed` names (the caller feeds the book); the book is told
  which joints are watched (:meth:`ModelBook.watch`);
- **references**: :meth:`JointMonitors.on_reference` holds each named joint's reference in its
  core (hunting around a constant reference, or commanded motion following a moving one). A
  reference applies to the samples consumed after it; with ``log_references`` each change of a
  joint's held reference is logged as ``(joint, after_ns, value)`` (:meth:`take_reference_log`,
  ``after_ns`` the joint's last consumed stamp, -1 before the first), which is all a replay
  needs to apply it at the same place (the node publishes the log; ``lcsim analyze`` replays
  it).

Receipt times are given by the caller (``now``, seconds of a monotonic clock); nothing here
reads a clock.

Example
-------
>>> mon = JointMonitors(["elbow", "wrist"], stale_timeout=1.0)
>>> mon.on_message(0, ("elbow_joint", "wrist"), (0.1, 0.2), now=10.0)
>>> [(s.joint, s.level_name) for s in mon.statuses(now=10.0)]
[('elbow', 'ERROR'), ('wrist', 'OK')]
>>> mon.statuses(now=10.0)[0].message
"joint 'elbow' not in joint_states (present: elbow_joint, wrist; did you mean 'elbow_joint'?)"
>>> [s.level_name for s in mon.statuses(now=12.0)]
['STALE', 'STALE']
"""

from __future__ import annotations

import difflib
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from lc_monitor.monitor.core import (
    MAX_ABS_POSITION,
    MonitorCore,
    MonitorStatus,
    status_key_values,
)
from lc_monitor.monitor.joint_models import ModelBook
from lc_monitor.units import joint_type_of

__all__ = [
    "DEFAULT_STALE_TIMEOUT",
    "ERROR",
    "LEVEL_NAMES",
    "MAX_JOINTS",
    "OK",
    "STALE",
    "WARN",
    "JointMonitors",
    "JointStatus",
    "parse_joint_types",
    "topic_tokens",
    "urdf_joint_types",
    "watched_joints",
]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
"""diagnostic_msgs/DiagnosticStatus levels."""
LEVEL_NAMES: tuple[str, ...] = ("OK", "WARN", "ERROR", "STALE")
DEFAULT_STALE_TIMEOUT = 3.0
"""s of receipt time without a sample before a joint is STALE (the node's ``stale_timeout``)."""
MAX_JOINTS = 64
"""Joints followed at most when watching every joint (a stream of ever new names is bounded)."""
MAX_LAYOUTS = 16
"""Names tuples whose layout is cached (several publishers, each its tuple; bounded)."""
MAX_URDF_BYTES = 16 << 20
MAX_LISTED = 12  # joints named in an ERROR message before "... and N more"
_TOKEN_BAD = re.compile(r"[^A-Za-z0-9_]")


@dataclass(frozen=True)
class JointStatus:
    """One joint's report: the level with its reason, and the core's data-derived status."""

    joint: str
    level: int
    """OK 0, WARN 1 (from the data), ERROR 2, STALE 3 (from receipt times)."""
    message: str
    status: MonitorStatus
    """What the samples and the model say (measured and predicted values, ``samples``)."""
    joint_type_source: str = ""
    """Where the joint type came from: ``parameter``, ``urdf``, the model's mechanics' source
    (``/plant``, a model file's name) or ``""``."""

    @property
    def level_name(self) -> str:
        """``OK``, ``WARN``, ``ERROR`` or ``STALE``."""
        return LEVEL_NAMES[self.level]

    def key_values(self) -> dict[str, str]:
        """The diagnostic key/values (:func:`~lc_monitor.monitor.core.status_key_values`)."""
        return status_key_values(self.status)


class _Joint:
    """A watched joint: its core, when its last sample arrived, why the last one was refused,
    the reference its core holds."""

    __slots__ = ("core", "ignored", "name", "ref", "rx")

    def __init__(self, name: str, core: MonitorCore) -> None:
        self.name = name
        self.core = core
        self.rx: float | None = None
        self.ignored = ""
        self.ref = math.nan  # NaN: none held


def topic_tokens(joints: Iterable[str]) -> dict[str, str]:
    """A topic name token per joint: ``[A-Za-z0-9_]``, not starting with a digit, distinct.

    Other characters become ``_``; a leading digit (or an empty name) gets a ``_`` in front;
    a token already taken gets ``_2``, ``_3``, ... in the order given.

    Examples
    --------
    >>> topic_tokens(["elbow", "wrist-1", "wrist_1", "2nd"])
    {'elbow': 'elbow', 'wrist-1': 'wrist_1', 'wrist_1': 'wrist_1_2', '2nd': '_2nd'}
    """
    out: dict[str, str] = {}
    taken: set[str] = set()
    for joint in joints:
        if joint in out:
            continue
        tok = _TOKEN_BAD.sub("_", joint)
        if not tok or tok[0].isdigit():
            tok = "_" + tok
        base, n = tok, 1
        while tok in taken:
            n += 1
            tok = f"{base}_{n}"
        taken.add(tok)
        out[joint] = tok
    return out


def parse_joint_types(entries: Iterable[str]) -> dict[str, str]:
    """``{joint: type}`` from ``JOINT=TYPE`` entries (the node's ``joint_types`` parameter).

    TYPE is ``prismatic``, ``revolute`` or ``continuous`` (a revolute joint); empty entries
    are skipped (a parameters file writes an empty list as ``[""]``).

    Raises
    ------
    ValueError
        Naming the first bad entry.

    Examples
    --------
    >>> parse_joint_types(["elbow=revolute", "slide=prismatic", ""])
    {'elbow': 'revolute', 'slide': 'prismatic'}
    """
    out: dict[str, str] = {}
    for entry in entries:
        if not entry:
            continue
        joint, sep, kind = str(entry).rpartition("=")
        if not sep or not joint:
            raise ValueError(f"joint_types entries must look like JOINT=TYPE, got {entry!r}")
        if joint_type_of(kind) is None:
            raise ValueError(f"joint_types entry {entry!r}: type must be prismatic, revolute or "
                             f"continuous, got {kind!r}")
        out[joint] = kind
    return out


def urdf_joint_types(text: str) -> dict[str, str]:
    """``{joint: type}`` of a URDF's joints (``robot_description``), with the URDF's names.

    Types are as written (``revolute``, ``continuous``, ``prismatic``, ``fixed``, ...); see
    :func:`lc_monitor.units.joint_type_of` for their units.

    Raises
    ------
    ValueError
        When the text is not XML, too large, or has no ``<robot>`` root.

    Examples
    --------
    >>> urdf_joint_types('<robot name="r"><joint name="a" type="continuous"/>'
    ...                  '<joint name="b" type="prismatic"/></robot>')
    {'a': 'continuous', 'b': 'prismatic'}
    """
    if len(text) > MAX_URDF_BYTES:
        raise ValueError(f"URDF of {len(text)} characters is over the {MAX_URDF_BYTES} limit")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"URDF is not well-formed XML: {err}") from None
    if root.tag != "robot":
        raise ValueError(f"URDF root element must be <robot>, got <{root.tag}>")
    out: dict[str, str] = {}
    for j in root.iter("joint"):
        name, kind = j.get("name"), j.get("type")
        if name and kind:  # a <joint> inside <transmission> has no type: not a joint definition
            out[name] = kind
    return out


def watched_joints(joints: Sequence[str], joint_name: str = "") -> tuple[str, ...]:
    """The joints a monitor watches from its ``joints`` and ``joint_name`` parameters.

    A non-empty ``joints`` list wins (``joint_name`` is then ignored); otherwise a non-empty
    ``joint_name`` is the one-joint shorthand; otherwise ``()``: every joint. Empty entries
    are dropped (a parameters file writes an empty list as ``[""]``), repeats kept once.

    Examples
    --------
    >>> watched_joints([], "joint1"), watched_joints(["a", "b", "a"], "joint1")
    (('joint1',), ('a', 'b'))
    >>> watched_joints([""])
    ()
    """
    listed = tuple(dict.fromkeys(j for j in joints if j))
    if listed:
        return listed
    return (joint_name,) if joint_name else ()


def _did_you_mean(joint: str, present: Sequence[str]) -> str:
    close = difflib.get_close_matches(joint, present, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _listing(names: Sequence[str]) -> str:
    if not names:
        return "none"
    head = ", ".join(names[:MAX_LISTED])
    more = len(names) - MAX_LISTED
    return head + (f" and {more} more" if more > 0 else "")


class JointMonitors:
    """One :class:`MonitorCore` per watched joint; see the module docstring.

    Parameters
    ----------
    joints : sequence of str
        Joints to watch, in this order; empty (or only empty strings): every joint of the
        JointState messages, in the order they appear.
    detector : mapping or None
        :class:`~lc_monitor.measure.LimitCycleDetector` settings for every core.
    hunting : mapping or None
        :class:`~lc_monitor.hunting.HuntingClassifier` settings for every core.
    book : ModelBook or None
        Where each joint's loop model comes from; None: no model is given to the cores (their
        prediction stays ``pending``, "no model given": measurement only).
    log_references : bool
        Keep the log of applied references (:meth:`take_reference_log`; the caller drains it).
    auto_predict : bool
        Passed to every core (True offline: predictions computed on the spot).
    stale_timeout : float
        Seconds of receipt time without a sample before a joint is STALE (> 0).
    joint_types : mapping or None
        ``{joint: type}`` given by the user (overrides the URDF and the plant).
    max_joints : int
        Most joints followed when watching every joint.
    warn : callable or None
        Called with a one-line text for each sample refused (the node throttles its log).
    name : str
        Scenario name for the cores' prediction messages.

    Raises
    ------
    ValueError
        Bad detector or classifier settings, a non-positive timeout, a bad joint type.
    """

    def __init__(self, joints: Sequence[str] = (), *, detector: Mapping[str, Any] | None = None,
                 hunting: Mapping[str, float] | None = None, book: ModelBook | None = None,
                 log_references: bool = False,
                 auto_predict: bool = False, stale_timeout: float = DEFAULT_STALE_TIMEOUT,
                 joint_types: Mapping[str, str] | None = None, max_joints: int = MAX_JOINTS,
                 warn: Callable[[str], None] | None = None, name: str = "online") -> None:
        self._detector = dict(detector or {})
        self._hunting = dict(hunting or {})
        # validate once, before any joint exists
        MonitorCore(detector=self._detector, hunting=self._hunting)
        self.auto_predict = bool(auto_predict)
        self.name = name
        self.max_joints = int(max_joints)
        self._warn = warn
        self.stale_timeout = self.check_timeout(stale_timeout)
        self.book = book
        self._log_refs = bool(log_references)
        self._ref_log: list[tuple[str, int, float]] = []
        self._pending_refs: dict[str, float] = {}  # joints not followed yet (watching every joint)
        self._params: dict[str, str] = {}
        self._urdf: dict[str, str] = {}
        self._joints: dict[str, _Joint] = {}
        self._listed: tuple[str, ...] = ()
        self._layouts: dict[tuple[str, ...], list[Any]] = {}  # names -> [pairs, last receipt]
        self._last_rx: float | None = None
        self._dropped_new = 0  # joints not followed (max_joints reached)
        self._blank = MonitorCore(detector=self._detector, hunting=self._hunting,
                                  auto_predict=False)
        if joint_types:
            self.set_joint_types(joint_types)
        self.set_joints(joints)

    # ---------------------------------------------------------------- configuration
    @staticmethod
    def check_timeout(value: float) -> float:
        """``value`` as a stale timeout, or ValueError naming it (finite and > 0)."""
        try:
            out = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"stale_timeout must be a number, got stale_timeout={value!r}"
                             ) from None
        if not (math.isfinite(out) and out > 0.0):
            raise ValueError(f"stale_timeout must be finite and > 0, got stale_timeout={value!r}")
        return out

    @property
    def watch_all(self) -> bool:
        """Whether every joint of the messages is watched (no list given)."""
        return not self._listed

    @property
    def joints(self) -> tuple[str, ...]:
        """The joints with a core, in report order."""
        return tuple(self._joints)

    def core(self, joint: str) -> MonitorCore:
        """The core of ``joint`` (KeyError if it is not watched)."""
        return self._joints[joint].core

    def set_joints(self, joints: Sequence[str]) -> None:
        """Watch these joints (empty: every joint); cores of joints still watched are kept."""
        listed = tuple(dict.fromkeys(j for j in joints if j))
        self._listed = listed
        old = self._joints
        if listed:
            self._joints = {j: old.get(j) or self._new(j) for j in listed}
        else:  # every joint: keep those seen so far, the others come with the messages
            self._joints = dict(old)
        self._layouts.clear()
        self._watch_book()

    def set_joint_types(self, joint_types: Mapping[str, str]) -> None:
        """The user's ``{joint: type}`` (replaces the previous ones); ValueError on a bad type."""
        for joint, kind in joint_types.items():
            if joint_type_of(kind) is None:
                raise ValueError(f"joint type of {joint!r} must be prismatic, revolute or "
                                 f"continuous, got {kind!r}")
        self._params = dict(joint_types)
        for j in self._joints.values():
            self._apply_type(j)

    def set_urdf(self, text: str) -> dict[str, str]:
        """Take the joint types of a URDF (``robot_description``); return them.

        Raises
        ------
        ValueError
            For a URDF that does not parse (the previous one's types stay).
        """
        types = urdf_joint_types(text)
        self._urdf = types
        for j in self._joints.values():
            self._apply_type(j)
        return types

    def joint_type(self, joint: str) -> tuple[str | None, str]:
        """``(type, source)`` of a watched joint (``(None, "")``: unknown)."""
        return self._joints[joint].core.joint_type

    def models_changed(self, joints: Iterable[str]) -> list[str]:
        """The book's models of ``joints`` changed (what :meth:`ModelBook.on_parameters` and
        the like return): give them to those joints' cores; return the watched joints whose
        status changed, in watch order."""
        changed = set(joints)  # the book reports a set: apply (and log) in watch order
        out = []
        for name, j in self._joints.items():
            if name in changed and self._apply_model(j):
                out.append(name)
        return out

    def _watch_book(self) -> None:
        if self.book is not None:
            self.models_changed(self.book.watch(self._joints))

    # ---------------------------------------------------------------- references
    def on_reference(self, names: Sequence[str], values: Sequence[float]) -> None:
        """References (setpoints) of the named joints, held by their cores from now on.

        A non-finite value forgets the joint's reference (unknown again; a JointState's NaN
        position means "none" in ros2_control); one beyond :data:`MAX_ABS_POSITION` is refused
        with a warning and forgets it too. Joints not watched are skipped (watching every joint:
        kept for when their first sample comes, at most ``max_joints``). Extra values or names
        (arrays of different lengths) are ignored.
        """
        for name, value in zip(names, values, strict=False):
            v = float(value)
            if not math.isfinite(v):
                v = math.nan
            elif not abs(v) <= MAX_ABS_POSITION:
                if self._warn is not None:
                    self._warn(f"reference of {name!r} {value!r} beyond {MAX_ABS_POSITION:g}: "
                               "taken as no reference")
                v = math.nan
            j = self._joints.get(name)
            if j is not None:
                self._hold(j, v)
            elif not self._listed and (name in self._pending_refs
                                       or len(self._pending_refs) < self.max_joints):
                self._pending_refs[name] = v

    def _hold(self, j: _Joint, v: float) -> None:
        if v == j.ref or (v != v and j.ref != j.ref):
            return  # held already: a replay needs no record of it
        j.ref = v
        last = j.core.last_stamp_ns
        after = -1 if last is None else last  # -1: before the first sample (stamps may be 0)
        j.core.on_reference(after, v)
        if self._log_refs:
            self._ref_log.append((j.name, after, v))

    def take_reference_log(self) -> list[tuple[str, int, float]]:
        """The references applied since the last call, ``(joint, after_ns, value)`` in order:
        each applies to the joint's samples stamped after ``after_ns``."""
        out, self._ref_log = self._ref_log, []
        return out

    # ---------------------------------------------------------------- samples
    def follow(self, names: tuple[str, ...]) -> None:
        """Learn a names tuple now (watching every joint: cores for its new joints), before
        its first message; :meth:`on_message` does it by itself otherwise."""
        if names not in self._layouts:
            self._learn(names)

    def on_message(self, stamp_ns: int, names: tuple[str, ...], positions: Sequence[float],
                   now: float, velocities: Sequence[float] = ()) -> None:
        """One decoded JointState received at ``now`` (s): a sample for each watched joint.

        ``velocities`` is the message's velocity array; a joint's velocity is taken when the
        array has an entry for it (else NaN: the hunting classifier then differentiates the
        positions).
        """
        nv = len(velocities)
        entry = self._layouts.get(names)
        if entry is None:
            entry = self._learn(names)
        entry[1] = now
        self._last_rx = now
        if len(positions) != len(names):
            if entry[0]:
                self._refuse(entry[0], f"joint_states with {len(names)} names and "
                                       f"{len(positions)} positions: sample ignored")
            return
        for i, j in entry[0]:
            core = j.core
            x = positions[i]
            why = core.check_sample(stamp_ns, x)
            if why is None:
                try:
                    core.on_sample(stamp_ns, x, velocities[i] if i < nv else math.nan)
                except ValueError as err:
                    why = f"sample ignored: {err}"
                else:
                    j.rx = now
                    continue
            self._refuse(((i, j),), f"joint {j.name!r}: {why}")

    def _refuse(self, pairs: Iterable[tuple[int, _Joint]], why: str) -> None:
        for _, j in pairs:
            j.ignored = why
        if self._warn is not None:
            self._warn(why)

    def _learn(self, names: tuple[str, ...]) -> list[Any]:
        if len(self._layouts) >= MAX_LAYOUTS:
            del self._layouts[next(iter(self._layouts))]  # the oldest layout
        if not self._listed:
            before = len(self._joints)
            for n in names:
                if n not in self._joints:
                    if len(self._joints) >= self.max_joints:
                        self._dropped_new += 1
                        continue
                    self._joints[n] = self._new(n)
            if len(self._joints) != before:
                self._watch_book()
        pairs: list[tuple[int, _Joint]] = []
        taken: set[str] = set()
        for i, n in enumerate(names):
            j = self._joints.get(n)
            if j is not None and n not in taken:  # a repeated name: its first entry counts
                pairs.append((i, j))
                taken.add(n)
        entry: list[Any] = [pairs, None]
        self._layouts[names] = entry
        return entry

    def _new(self, joint: str) -> _Joint:
        j = _Joint(joint, MonitorCore(detector=self._detector, hunting=self._hunting,
                                      auto_predict=self.auto_predict, name=self.name))
        self._apply_type(j)
        self._apply_model(j)
        ref = self._pending_refs.pop(joint, None)
        if ref is not None:
            self._hold(j, ref)
        return j

    def _apply_type(self, j: _Joint) -> None:
        if j.name in self._params:
            j.core.set_joint_type(self._params[j.name], "parameter")
        elif joint_type_of(self._urdf.get(j.name, "")) is not None:
            j.core.set_joint_type(self._urdf[j.name], "urdf")
        else:
            j.core.set_joint_type(None)  # the model's, if it says

    def _apply_model(self, j: _Joint) -> bool:
        if self.book is None:
            return False
        m = self.book.model(j.name)
        return j.core.set_model(m.sections, m.description, joint_type=m.joint_type,
                                source=m.sources.get("mechanics", "model"))

    # ---------------------------------------------------------------- output
    @property
    def received(self) -> bool:
        """Whether any JointState has arrived."""
        return self._last_rx is not None

    @property
    def joints_not_followed(self) -> int:
        """New joints seen after ``max_joints`` were followed (not watched)."""
        return self._dropped_new

    def present(self, now: float) -> list[str]:
        """Joint names of the messages received within ``stale_timeout`` of ``now``."""
        out: dict[str, None] = {}
        for names, entry in self._layouts.items():
            if entry[1] is not None and now - entry[1] <= self.stale_timeout:
                out.update(dict.fromkeys(names))
        return list(out)

    def level_keys(self) -> list[tuple[bool, str]]:
        """Each joint's :meth:`MonitorCore.level_key` (O(1) each: for level-change checks)."""
        return [j.core.level_key() for j in self._joints.values()]

    def statuses(self, now: float, *, publishers: int | None = None,
                 topic: str = "joint_states") -> list[JointStatus]:
        """Every watched joint's :class:`JointStatus` at receipt time ``now`` (s).

        ``publishers`` (the number of publishers on the topic, when the caller knows it) makes
        the "nothing received" message say whether anybody publishes; ``topic`` names the
        topic in the messages. Watching every joint before any joint is known, the one status
        is for the stream (``joint`` empty): STALE, saying what arrived.
        """
        timeout = self.stale_timeout
        recent = self._last_rx is not None and now - self._last_rx <= timeout
        present = self.present(now) if recent else []
        present_set = set(present)
        out = []
        if not self._joints:
            if self._last_rx is None:
                who = " (no publisher)" if publishers == 0 else ""
                msg = f"no sample yet: nothing received on {topic}{who}"
            elif recent:
                msg = f"no joint in {topic}: its messages name no joint"
            else:
                msg = f"no sample yet: no {topic} for {now - self._last_rx:.1f} s"
            return [JointStatus("", STALE, msg + " (watching every joint)",
                                self._blank.status())]
        for j in self._joints.values():
            st = j.core.status()
            kind, source = j.core.joint_type
            if j.rx is not None and now - j.rx <= timeout:
                level, msg = (WARN if st.level == "WARN" else OK), st.message
            elif recent and j.name not in present_set:
                level = ERROR
                msg = (f"joint {j.name!r} not in {topic} (present: {_listing(present)}"
                       f"{_did_you_mean(j.name, present)})")
            elif recent:  # it is in the messages, but its samples are refused
                level = STALE
                since = "yet" if j.rx is None else f"for {now - j.rx:.1f} s"
                msg = f"no usable sample {since}: {j.ignored or 'positions missing'}"
            elif self._last_rx is None:
                level = STALE
                who = " (no publisher)" if publishers == 0 else ""
                msg = f"no sample yet: nothing received on {topic}{who}"
            elif j.rx is None:
                level = STALE
                msg = f"no sample yet: no {topic} for {now - self._last_rx:.1f} s"
            else:
                level = STALE
                msg = f"no sample for {now - j.rx:.1f} s (last: {st.message})"
            out.append(JointStatus(j.name, level, msg, st, source if kind else ""))
        return out
