"""Per-joint loop models from the parameters of our ``plant`` and ``pid`` nodes (no rclpy).

The monitor node learns its loop model from the parameter services and ``/parameter_events``
of the plant and the controller. :class:`NodeModels` keeps what each of them reported (merged,
flat dotted names) and says which parameters describe which joint:

- a **multi-joint** node (a non-empty ``joints`` list, per-joint values ``<joint>.<key>`` over
  shared keys: the shared scenario format) describes each listed joint by
  :func:`lc_monitor.scenario.joint_sections`, the same split the scenario files get;
- a **single-joint** node describes its ``joint_name`` (the nodes' default ``joint1`` when it
  reports none) and no other joint.

This is the one place that maps node parameters to joints; a model from elsewhere (a model
file, ros2_control gains) can replace it behind the same two calls, :meth:`NodeModels.update`
and :meth:`NodeModels.for_joint`.

Example
-------
>>> models = NodeModels()
>>> models.update("pid", {"joints": ["a", "b"], "p": 1.0, "b.p": 3.0})
>>> models.for_joint("pid", "b")["p"], models.for_joint("pid", "a")["p"]
(3.0, 1.0)
>>> models.update("plant", {"joint_name": "a", "mass": 2.0})
>>> models.for_joint("plant", "a")["mass"], models.for_joint("plant", "b")
(2.0, None)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from lc_monitor.params import flatten_params, nest_params

__all__ = ["ROLES", "NodeModels"]

ROLES: tuple[str, ...] = ("plant", "pid")
"""The nodes whose parameters make a joint's loop model, by role."""
DEFAULT_JOINT = "joint1"  # the plant's and the controller's joint_name default


class NodeModels:
    """What the plant and the controller nodes reported, split per joint (see the module)."""

    def __init__(self) -> None:
        self._flat: dict[str, dict[str, Any]] = {role: {} for role in ROLES}

    def update(self, role: str, params: Mapping[str, Any]) -> None:
        """Merge parameters (flat dotted or nested names) the ``role`` node reported.

        Raises
        ------
        ValueError
            For a role not in :data:`ROLES`.
        """
        if role not in self._flat:
            raise ValueError(f"role must be one of {', '.join(ROLES)}, got role={role!r}")
        self._flat[role].update(flatten_params(params))

    def joints_of(self, role: str) -> tuple[str, ...]:
        """The joints the ``role`` node describes (``()`` before it reported anything)."""
        flat = self._flat[role]
        if not flat:
            return ()
        listed = _listed(flat)
        if listed:
            return listed
        name = flat.get("joint_name", DEFAULT_JOINT)
        return (str(name),) if name else ()

    def for_joint(self, role: str, joint: str) -> dict[str, Any] | None:
        """The ``role`` node's parameters of ``joint`` (flat; None: it does not describe it).

        A multi-joint node's values come out as a single-joint node's would
        (:func:`~lc_monitor.scenario.joint_sections`: the joint's subsection over the shared
        keys, ``joint_name`` set to the joint).
        """
        if joint not in self.joints_of(role):
            return None
        flat = self._flat[role]
        listed = _listed(flat)
        if not listed:
            return dict(flat)
        from lc_monitor.scenario import JOINTS_KEY, joint_sections

        body = nest_params({k: v for k, v in flat.items() if k != JOINTS_KEY})
        body[JOINTS_KEY] = list(listed)
        # joint_sections reads the joint list from the plant section; a pid alone is given one
        sections: dict[str, Any] = {"plant": {"ros__parameters": {JOINTS_KEY: list(listed)}}}
        sections[role] = {"ros__parameters": body}
        out = joint_sections(sections, joint)[role]["ros__parameters"]
        return flatten_params(out)


def _listed(flat: Mapping[str, Any]) -> tuple[str, ...]:
    """A multi-joint node's ``joints`` (empty entries, as params files write "none", dropped)."""
    joints = flat.get("joints")
    if not isinstance(joints, list | tuple):
        return ()
    return tuple(str(j) for j in joints if j)
