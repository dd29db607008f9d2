"""A mass with a friction model, ``m x'' = u - F_f``, integrated for the ``plant`` ROS node.

:mod:`~friction_plant.models` (friction models), :mod:`~friction_plant.kernels` (the compiled
laws they share), :mod:`~friction_plant.plant` (the stepper) import no rclpy;
:mod:`~friction_plant.node` is the ROS node. The names below are imported lazily (the models
compile with numba), so ``import friction_plant.cdr`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "MODEL_NAMES": "friction_plant.models",
    "FrictionModel": "friction_plant.models",
    "make_model": "friction_plant.models",
    "Plant": "friction_plant.plant",
    "PlantParams": "friction_plant.plant",
    "PlantState": "friction_plant.plant",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'friction_plant' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
