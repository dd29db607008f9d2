"""The paper's describing function (placeholder, being written)."""

from __future__ import annotations

import numpy as np


def eq23_printed(A, *, F_s: float, Z_b: float, out_of_range: str = "raise"):
    """Eq. 23 exactly as printed (A > Z_b)."""
    A = np.asarray(A, dtype=float)
    r = np.sqrt(np.clip(1.0 - Z_b**2 / A**2, 0.0, None))
    X = r - np.sqrt(32.0) * Z_b * np.sin(A * np.pi * r / (4.0 * Z_b)) / (A * np.pi)
    N = 4 * F_s * Z_b / (A**2 * np.pi) + 1j * 4 * F_s / (A**2 * np.pi) * X
    return np.where(A > Z_b, N, np.nan)
