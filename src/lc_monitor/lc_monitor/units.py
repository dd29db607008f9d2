"""Unit strings of a loop's quantities (light: no numerics, importable by the monitor node).

A prismatic joint is in m, N, kg; a revolute one in rad, N·m, kg·m² (the plant's equations are
the same); a textbook ``lcsim.linear_plant`` loop is dimensionless. A joint whose type nobody
told the monitor has unknown units (:meth:`Units.unknown`): it says so rather than guess metres.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["JOINT_TYPES", "Units", "joint_type_of"]

JOINT_TYPES: tuple[str, ...] = ("prismatic", "revolute")
#: Joint types as URDF (and the monitor's ``joint_types`` parameter) name them, by their units.
_UNITS_OF_TYPE = {"prismatic": "prismatic", "revolute": "revolute", "continuous": "revolute"}


def joint_type_of(text: str) -> str | None:
    """The units-bearing joint type (``prismatic`` or ``revolute``) of a URDF joint type.

    ``continuous`` is a revolute joint without limits; ``fixed``, ``floating``, ``planar`` (and
    anything else) have no single position unit: None.

    Examples
    --------
    >>> joint_type_of("continuous"), joint_type_of("fixed")
    ('revolute', None)
    """
    return _UNITS_OF_TYPE.get(text)


@dataclass(frozen=True)
class Units:
    """Unit strings of position, velocity, force and mass (SI; empty: dimensionless)."""

    position: str
    velocity: str
    force: str
    mass: str
    known: bool = True
    """False: a joint of unknown type (:meth:`unknown`); :meth:`suffix` says so."""

    @staticmethod
    def unknown() -> Units:
        """The units of a joint whose type is not known (printed as "units unknown")."""
        return Units("", "", "", "", known=False)

    @staticmethod
    def of(joint_type: str | None) -> Units:
        """The units of a ``joint_type`` (``None``: a dimensionless textbook loop).

        Examples
        --------
        >>> Units.of("revolute").position
        'rad'
        """
        if joint_type is None:
            return Units("", "", "", "")
        if joint_type == "revolute":
            return Units("rad", "rad/s", "N·m", "kg·m²")
        return Units("m", "m/s", "N", "kg")

    def of_key(self, key: str) -> str:
        """The unit of a scenario key's value, for an axis label (``pid.i``: ``N/(m·s)``);
        ``"-"`` for a ratio key (``plant.friction.F_s/F_c``), ``"scenario units"`` when the
        key or the loop's units are not known.

        Examples
        --------
        >>> Units.of("prismatic").of_key("pid.d"), Units.of("revolute").of_key("plant.mass")
        ('N·s/m', 'kg·m²')
        """
        if "/" in key.rsplit(".", 1)[-1]:
            return "-"
        x, v, f, m = self.position, self.velocity, self.force, self.mass
        if not (self.known and x):
            return "scenario units"
        key = key if not key.startswith("friction.") else f"plant.{key}"
        table = {"pid.p": f"{f}/{x}", "pid.i": f"{f}/({x}·s)", "pid.d": f"{f}·s/{x}",
                 "pid.setpoint": x, "plant.mass": m, "plant.external_force": f,
                 "plant.friction.F_s": f, "plant.friction.F_c": f, "plant.friction.v_s": v,
                 "plant.friction.sigma0": f"{f}/{x}", "plant.friction.sigma1": f"{f}·s/{x}",
                 "plant.friction.sigma2": f"{f}·s/{x}", "plant.friction.sigma": f"{f}·s/{x}",
                 "pid.integrator_dead_band": x, "pid.friction_feedforward": f,
                 "pid.feedforward_velocity_dead_zone": v}
        return table.get(key, "scenario units")

    def suffix(self, quantity: str) -> str:
        """``" <unit>"`` of ``quantity`` (``position``, ``velocity``, ``force``, ``mass``),
        ``""`` when dimensionless, ``" (units unknown)"`` when unknown: append it to a number.

        Examples
        --------
        >>> "0.5" + Units.of("revolute").suffix("force"), "0.5" + Units.unknown().suffix("force")
        ('0.5 N·m', '0.5 (units unknown)')
        """
        if not self.known:
            return " (units unknown)"
        u = str(getattr(self, quantity))
        return f" {u}" if u else ""
