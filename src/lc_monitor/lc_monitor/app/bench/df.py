"""Benchmarks of the describing-function area: our numerical DF against python-control's.

For the ``paper`` model (the paper's parameters, tau = 0.002) and LuGre (the ``paper-lugre``
parameters) over 200 amplitudes at one frequency, in the same run:

* ours: :func:`lc_monitor.describing.numerical_df` asked for the target itself, ``rtol = 1e-6``
  (default panels);
* python-control: ``control.describing_function`` at its default (100 samples per period, one
  warm-up cycle at the smallest amplitude, state carried from one amplitude to the next) on the
  same friction model wrapped as a ``DescribingFunctionNonlinearity`` (one ``step`` per sample,
  velocity from the sample spacing);
* the reference: the stepping engine (``method="step"``) at ``rtol = 1e-10`` with 128 panels,
  itself checked against independent truths at a few amplitudes: for LuGre, scipy's Radau
  (``rtol = 1e-12``, split at the reversals); for the paper model,
  :func:`lc_monitor.paper_audit.event_driven` (branch as a function of x, located saturation, Radau
  on the lag), and with tau = 0 the closed form. For LuGre the timed run uses the default
  ``method="auto"`` (the affine fixed point), so the reference is a second method.

Reported: times, worst relative errors against the reference, and ``ratio`` = python-control's
time / ours, target >= 20 with our error <= 1e-6.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

N_AMPLITUDES = 200
OMEGA = 0.4
TARGET_RATIO = 20.0
TARGET_ERROR = 1e-6


def _wrap(model: Any, omega: float, num_points: int = 100):
    import control as ct

    dt = 2 * np.pi / num_points / omega

    class Wrapped(ct.DescribingFunctionNonlinearity):
        def __init__(self) -> None:
            super().__init__()
            self.state = model.initial_state(1)
            self.x_prev = 0.0

        def _isstatic(self) -> bool:
            return False

        def __call__(self, x: float) -> float:
            v = (x - self.x_prev) / dt
            self.x_prev = x
            f = model.step(self.state, np.array([x]), np.array([v]), dt)
            return float(f[0])

    return Wrapped()


def _compare(name: str, params: dict[str, float]) -> dict[str, Any]:
    import control as ct

    from friction_plant.models import make_model
    from lc_monitor.describing import numerical_df

    model = make_model(name, **params)
    A = np.geomspace(2e-4, 0.5, N_AMPLITUDES)
    numerical_df(model, A[:2], OMEGA)  # compile outside the timing
    t0 = time.perf_counter()
    ref = numerical_df(model, A, OMEGA, rtol=1e-10, panels=128, method="step").N
    t_ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours = numerical_df(model, A, OMEGA, rtol=TARGET_ERROR).N
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    pc = ct.describing_function(_wrap(model, OMEGA), A)
    t_pc = time.perf_counter() - t0
    err_ours = float(np.max(np.abs(ours / ref - 1)))
    err_pc = float(np.max(np.abs(pc / ref - 1)))
    ratio = t_pc / t_ours
    return {
        "name": f"df_{name}_200_amplitudes",
        "target": f">= {TARGET_RATIO:g}x faster than python-control at <= {TARGET_ERROR:g} error",
        "ours_s": t_ours, "python_control_s": t_pc, "reference_s": t_ref,
        "ours_max_rel_error": err_ours, "python_control_max_rel_error": err_pc,
        "python_control_median_rel_error": float(np.median(np.abs(pc / ref - 1))),
        "ratio": ratio, "met": bool(ratio >= TARGET_RATIO and err_ours <= TARGET_ERROR),
        "_reference": ref, "_amplitudes": A,
    }


def bench_paper() -> dict[str, Any]:
    """Paper model, the paper's parameters (tau = 0.002), w = 0.4 rad/s."""
    from lc_monitor.paper_audit import PAPER_PARAMS

    out = _compare("paper", dict(PAPER_PARAMS))
    # independent check of the engine on the same model with tau = 0 (closed form exists)
    from friction_plant.models import make_model
    from lc_monitor.describing import numerical_df
    from lc_monitor.paper_audit import closed_form

    p = dict(PAPER_PARAMS, tau=0.0)
    A = np.geomspace(2e-4, 0.5, N_AMPLITUDES)
    n = numerical_df(make_model("paper", **p), A, OMEGA, rtol=TARGET_ERROR).N
    c = closed_form(A, OMEGA, F_s=p["F_s"], F_c=p["F_c"], Z_b=p["Z_b"], v_s=p["v_s"],
                    sigma=p["sigma"])
    out["tau0_ours_vs_closed_form_max_rel_error"] = float(np.max(np.abs(n / c - 1)))
    from lc_monitor.paper_audit import event_driven

    ref, A = out.pop("_reference"), out.pop("_amplitudes")
    keys = ("F_s", "F_c", "Z_b", "v_s", "sigma", "tau")
    idx = [int(np.searchsorted(A, a)) for a in (0.005, 0.05, 0.5 - 1e-12)]
    ev = np.array([event_driven(float(A[i]), OMEGA, **{k: PAPER_PARAMS[k] for k in keys})
                   for i in idx])
    out["reference_vs_event_driven_max_rel_error"] = float(np.max(np.abs(ref[idx] / ev - 1)))
    return out


def lugre_radau_df(params: dict[str, float], A: float, omega: float,
                   rtol: float = 1e-12) -> complex:
    """LuGre's DF by scipy's Radau on the z-ODE plus the two Fourier integrals (independent)."""
    from scipy.integrate import solve_ivp

    s0, s1, s2 = params["sigma0"], params["sigma1"], params["sigma2"]
    F_c, F_s, v_s = params["F_c"], params["F_s"], params["v_s"]
    delta = params.get("delta", 2.0)

    def rhs(t: float, y: np.ndarray) -> list[float]:
        v = A * omega * np.cos(omega * t)
        g = F_c + (F_s - F_c) * np.exp(-abs(v / v_s) ** delta)
        zd = v - s0 * abs(v) * y[0] / g
        F = s0 * y[0] + s1 * zd + s2 * v
        return [zd, F * np.sin(omega * t), F * np.cos(omega * t)]

    T = 2 * np.pi / omega
    z = 0.0
    prev = None
    N = 0j
    for k in range(200):
        y = np.array([z, 0.0, 0.0])
        for a, b in ((0.0, 0.25), (0.25, 0.75), (0.75, 1.0)):  # |v| has kinks at reversals
            y = solve_ivp(rhs, ((k + a) * T, (k + b) * T), y, method="Radau", rtol=rtol,
                          atol=1e-4 * rtol * max(A, 1e-12)).y[:, -1]
        z = float(y[0])
        N = complex(y[1], y[2]) * omega / (np.pi * A)
        if prev is not None and abs(N / prev - 1) < 0.1 * rtol:
            break
        prev = N
    return N


def bench_lugre() -> dict[str, Any]:
    """LuGre with the paper-lugre parameters, w = 0.4 rad/s."""
    from lc_monitor.scenario import load_scenario

    params = dict(load_scenario("paper-lugre").friction_params)
    out = _compare("lugre", params)
    ref, A = out.pop("_reference"), out.pop("_amplitudes")
    idx = [0, len(A) // 2, len(A) - 1]
    radau = np.array([lugre_radau_df(params, float(A[i]), OMEGA) for i in idx])
    out["reference_vs_radau_max_rel_error"] = float(np.max(np.abs(ref[idx] / radau - 1)))
    return out


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [bench_paper, bench_lugre]
