"""Unit strings of a loop's quantities (light: no numerics, importable by the monitor node).

A prismatic joint is in m, N, kg; a revolute one in rad, N·m, kg·m² (the plant's equations are
the same); a textbook ``lcsim.linear_plant`` loop is dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["JOINT_TYPES", "Units"]

JOINT_TYPES: tuple[str, ...] = ("prismatic", "revolute")


@dataclass(frozen=True)
class Units:
    """Unit strings of position, velocity, force and mass (SI; empty: dimensionless)."""

    position: str
    velocity: str
    force: str
    mass: str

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

    def suffix(self, quantity: str) -> str:
        """``" <unit>"`` of ``quantity`` (``position``, ``velocity``, ``force``, ``mass``), or
        ``""`` when dimensionless: append it to a number."""
        u = str(getattr(self, quantity))
        return f" {u}" if u else ""
