"""Friction and inertia of a joint from a recording of its position and applied effort.

No rclpy. The data of a hunting PID loop have two kinds of phases, and each gives what it can:

* **Stick** (``v ≈ 0`` while the integral ramps the command): the mass starts to slide when
  ``|u|`` reaches the breakaway force, so ``F_s`` is bracketed by the commands of the last two
  samples before each breakaway (only slow ramps count: a step in ``u`` brackets nothing).
* **Slip** (``m ẍ = u - F(v)``): first a linear least-squares fit of ``m, F_c, σ2`` on the
  integrated equation ``m Δv = Σ u dt - Σ F(v) dt`` over the samples inside slip phases (the
  Stribeck term evaluated with the breakaway ``F_s`` and a trial ``v_s``), then an
  **output-error** refinement of ``m, F_c, F_s, v_s, σ2``: each slip window is simulated from
  rest with the recorded effort (a compiled kernel with the plant's own static-friction
  stepping), and the simulated positions are fitted to the measured ones. Output error does not
  differentiate noisy positions twice and sees the onset timing (``F_s``) and the stopping point
  (``F_c``, ``m``) directly; the linear fit only starts it.

Uncertainties: a seeded bootstrap over the slip windows (windows are the independent units:
the residuals inside one are strongly correlated, so a Jacobian over samples would be far too
optimistic), joined with the range the parameters take as ``F_s`` moves across the step of
recorded commands it lies in (the onsets do not locate it inside the step, and ``m`` moves by
about 3x ``F_s``'s relative shift, so a bootstrap at one ``F_s`` misses the truth).
Fit quality: the NRMSE of the positions on the held-out last quarter of the windows, simulated
with the parameters fitted on the first three quarters.

What these data cannot give is said, not guessed. ``v_s`` trades off against ``F_s`` (both shape
the first milliseconds of a slip), so its interval is a profile likelihood (``v_s`` moved over a
log grid, ``m, F_c, σ2`` refitted, ``F_s`` re-chosen within its interval), joined with its
range across ``F_s``'s step as above. ``v_s`` is "not
identifiable from these data" when that interval reaches beyond a factor 2 either way, when the
Stribeck transient (``m v_s² / 2(F_s - F_c)``) is below the position resolution and no velocity
is recorded, or at its search bound. ``--model lugre``
fits the sliding parameters (m, F_c, F_s, sigma2) well on LuGre data, but its ``v_s``, ``σ0``
and ``σ1`` absorb the bristle state assumed at each window's start (truth tests: 7x, 13x and
1/10 of the truth with tight bootstraps), so they are reported as not determined; their fit
values are written so that the scenario runs, and say so.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from friction_plant.kernels import Y_SIZE, Y_X, plant_advance

__all__ = [
    "IDENT_MODELS",
    "Estimate",
    "IdentificationResult",
    "closed_loop_check",
    "identified_sections",
    "identify",
]

IDENT_MODELS: tuple[str, ...] = ("auto", "coulomb", "stribeck", "lugre")
_STICK_RUN = 8       # samples: a stick phase is at least this long
_SLIP_RUN = 10       # samples: a slip phase is at least this long
_LEAD = 20           # samples of the stick phase simulated before each breakaway (static)
_TAIL = 20           # samples of the next stick phase simulated after each slip
_MAX_HOLD = 4.5      # sample periods a command is held across dropped samples
_RAMP = 0.02         # a breakaway counts if u changed by less than this fraction in its sample


@dataclass(frozen=True)
class Estimate:
    """One identified parameter.

    ``value`` is None when the data do not determine it (``reason`` says why); ``std`` and
    ``ci95`` come from the bootstrap over slip windows.
    """

    name: str
    value: float | None
    std: float | None = None
    ci95: tuple[float, float] | None = None
    unit: str = ""
    identifiable: bool = True
    reason: str = ""
    method: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON)."""
        return {"value": self.value, "std": self.std,
                "ci95": list(self.ci95) if self.ci95 else None, "unit": self.unit,
                "identifiable": self.identifiable, "reason": self.reason or None,
                "method": self.method}


@dataclass(frozen=True)
class IdentificationResult:
    """What :func:`identify` found: estimates, the friction model to write, the fit quality."""

    model: str                                   # the written friction model
    estimates: dict[str, Estimate]
    mass: float
    friction: dict[str, float]                   # the written friction parameters
    nrmse_holdout: float
    nrmse_fit: float
    windows: int
    breakaways: int
    samples: int
    velocity_source: str
    position_resolution: float
    assumed: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    wall_time: float = 0.0
    # For plots (not in to_dict): the held-out windows as (t, measured x, x simulated with the
    # parameters fitted on the other windows), and the (|u| before, |u| at) breakaway brackets.
    holdout_curves: list[tuple[NDArray[np.float64], NDArray[np.float64],
                               NDArray[np.float64]]] = field(default_factory=list, repr=False)
    breakaway_brackets: list[tuple[float, float]] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON)."""
        return {
            "model": self.model,
            "parameters": {k: e.to_dict() for k, e in self.estimates.items()},
            "scenario_values": {"mass": self.mass, "friction": {"model": self.model,
                                                                **self.friction}},
            "fit": {"nrmse_holdout": self.nrmse_holdout, "nrmse_fit": self.nrmse_fit,
                    "holdout": "last quarter of the slip windows, fitted on the rest",
                    "windows": self.windows, "breakaways": self.breakaways},
            "samples": self.samples,
            "velocity_source": self.velocity_source,
            "position_resolution": self.position_resolution,
            "assumed": self.assumed,
            "notes": self.notes,
            "wall_time": self.wall_time,
        }


# -- the compiled output-error simulator ----------------------------------------------------
@njit(cache=True)
def _simulate_windows(kind: int, p: NDArray[np.float64], brk: float, m: float,
                      starts: NDArray[np.int64], ends: NDArray[np.int64],
                      x0: NDArray[np.float64], s0: NDArray[np.float64], u: NDArray[np.float64],
                      dt: NDArray[np.float64], nsub: int, out: NDArray[np.float64]) -> None:
    """Positions of each window ``[starts[w], ends[w])`` simulated from rest at ``x0[w]`` (friction
    state ``s0[w]``) with ``u[k]`` held over ``dt[k]``, by the plant's own compiled substep
    (:func:`friction_plant.kernels.plant_advance`); written one window after the other into
    ``out`` (windows may overlap in time)."""
    y = np.zeros(Y_SIZE)
    j = 0
    for w in range(starts.size):
        y[:] = 0.0
        y[Y_X] = x0[w]
        fs = s0[w].copy()
        for k in range(starts[w], ends[w]):
            out[j] = y[Y_X]
            j += 1
            plant_advance(kind, p, brk, fs, y, u[k], 0.0, m, dt[k] / nsub, nsub)


# -- data preparation -----------------------------------------------------------------------
def _noise_floor(x: NDArray[np.float64]) -> float:
    """Position noise (or quantization) std from second differences: robust (median) so the
    slip phases' curvature does not count."""
    d2 = np.abs(np.diff(x, 2))
    if d2.size == 0:
        return 0.0
    return float(np.median(d2) / 0.6745 / math.sqrt(6.0))


def _quantum(x: NDArray[np.float64]) -> float:
    """The encoder step if the positions are quantized (0 if not)."""
    d = np.abs(np.diff(x))
    d = d[d > 0]
    if d.size < 10:
        return 0.0
    q = float(np.min(d))
    ratio = d / q
    return q if np.mean(np.abs(ratio - np.round(ratio)) < 1e-3) > 0.99 else 0.0


def _velocity(t: NDArray[np.float64], x: NDArray[np.float64], dt: float
              ) -> tuple[NDArray[np.float64], float]:
    """A smoothing differentiator: Savitzky-Golay (quadratic, 11 samples) first derivative, and
    the std of its output for white position noise of unit std (its gain)."""
    from scipy.signal import savgol_coeffs, savgol_filter

    win = 11 if x.size >= 11 else (x.size // 2) * 2 - 1
    if win < 3:
        return np.gradient(x, t), math.sqrt(0.5) / dt
    v = savgol_filter(x, win, 2, deriv=1, delta=dt, mode="interp")
    gain = float(np.sqrt(np.sum(savgol_coeffs(win, 2, deriv=1, delta=dt) ** 2)))
    return np.asarray(v, dtype=np.float64), gain


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, end) of the runs of True in mask."""
    m = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


@dataclass
class _Phases:
    windows: list[tuple[int, int, int]]   # (sim start, breakaway sample, end)
    breakaway: list[tuple[float, float]]  # (|u| before, |u| at) the breakaway sample
    slip_samples: NDArray[np.bool_]


def _onset(x: NDArray[np.float64], v: NDArray[np.float64], b: int, end: int,
           onset_v: float | None, onset_x: float) -> int | None:
    """The first sample after the stick phase ending near ``b`` that has left it: recorded
    velocity above ``onset_v``, or the position off its rest level by more than ``onset_x``.
    The search starts 8 samples before ``b``: a smoothed velocity rises before the onset."""
    s = max(b - 8, 0)
    if onset_v is not None:
        moved = np.flatnonzero(np.abs(v[s:end]) > onset_v)
    else:
        ref = float(np.median(x[max(b - 15, 0):s + 1]))
        moved = np.flatnonzero(np.abs(x[s:end] - ref) > onset_x)
    return int(s + moved[0]) if moved.size else None


def _phases(x: NDArray[np.float64], v: NDArray[np.float64], u: NDArray[np.float64],
            gap: NDArray[np.bool_], v_noise: float, onset_v: float | None,
            onset_x: float) -> _Phases:
    vpk = float(np.percentile(np.abs(v), 99.0)) if v.size else 0.0
    thr = max(0.02 * vpk, 4.0 * v_noise)
    still = np.abs(v) < thr
    sticks = [(a, b) for a, b in _runs(still) if b - a >= _STICK_RUN]
    windows: list[tuple[int, int, int]] = []
    breakaway: list[tuple[float, float]] = []
    slip = np.zeros(x.size, dtype=bool)
    gaps = np.flatnonzero(gap)
    for (a, b), (c, _d) in itertools.pairwise(sticks):
        if c - b < _SLIP_RUN:
            continue
        k = b - 1                                    # last stick sample: u[k] broke it away
        start = a
        end = min(c + _TAIL, _d)
        inside = gaps[(gaps >= start) & (gaps < end)]
        if inside.size:
            continue                                 # a hole in the record: u unknown there
        windows.append((start, k, end))
        slip[b + 1:c - 1] = True
        # The onset: the first sample the mass has left its rest position by more than the
        # noise (recorded velocities: the first one above their noise) -- u over the sample
        # before it broke the stick, so F_s lies between the two commands before the onset.
        kb = _onset(x, v, b, c, onset_v, onset_x)
        if kb is not None and kb >= a + 2 and kb - 2 >= b - 15:
            lo, hi = abs(float(u[kb - 2])), abs(float(u[kb - 1]))
            if abs(hi - lo) < _RAMP * hi:
                breakaway.append((lo, hi))
    return _Phases(windows, breakaway, slip)


# -- fitting --------------------------------------------------------------------------------
_LOG = ("v_s", "sigma0", "sigma1")   # positive scale parameters, fitted as logarithms


def _friction_params(model: str, q: Mapping[str, float]) -> dict[str, float]:
    """The friction model's parameters of a full parameter set (F_c kept <= F_s)."""
    fc = q["F_c"]
    if model == "coulomb":
        return {"F_c": fc, "sigma": q["sigma2"]}
    fs = max(q["F_s"], fc)
    if model == "stribeck":
        return {"F_c": fc, "F_s": fs, "v_s": q["v_s"], "sigma": q["sigma2"]}
    return {"F_c": fc, "F_s": fs, "v_s": q["v_s"], "sigma2": q["sigma2"],
            "sigma0": q["sigma0"], "sigma1": q["sigma1"]}


class _Problem:
    """The output-error residuals of one friction model over a set of windows."""

    def __init__(self, model: str, x: NDArray[np.float64], u: NDArray[np.float64],
                 dt: NDArray[np.float64], windows: Sequence[tuple[int, int, int]],
                 nsub: int) -> None:
        self.model = model
        self.x, self.u, self.dt, self.nsub = x, u, dt, nsub
        # Static models start at rest _LEAD samples before the onset; LuGre's bristles creep
        # through the whole stick phase, so it starts just after the stick phase begins.
        lead = _LEAD if model != "lugre" else 10**9
        self.starts = np.array([max(w[0] + 3, w[1] - lead) for w in windows], dtype=np.int64)
        self.ends = np.array([w[2] for w in windows], dtype=np.int64)
        self.x0 = np.array([float(np.mean(x[s:s + 5])) for s in self.starts])
        self.idx = np.concatenate([np.arange(s, e) for s, e in zip(self.starts, self.ends,
                                                                  strict=True)])
        self.out = np.zeros(self.idx.size)

    def simulate(self, q: Mapping[str, float]) -> NDArray[np.float64]:
        from friction_plant.models import make_model

        fm = make_model(self.model, **_friction_params(self.model, q))
        s0 = fm.initial_state(self.starts.size)
        if self.model == "lugre":
            # At rest the bristles hold the applied force: z = u / sigma0 (within F_s).
            hold = np.clip(self.u[self.starts], -fm.params["F_s"], fm.params["F_s"])
            s0[:, 0] = hold / fm.params["sigma0"]
        _simulate_windows(fm.kind, fm.kernel_params, float(fm.breakaway_force), float(q["m"]),
                          self.starts, self.ends, self.x0, s0, self.u, self.dt, self.nsub,
                          self.out)
        return self.out

    def residual(self, q: Mapping[str, float]) -> NDArray[np.float64]:
        return self.simulate(q) - self.x[self.idx]

    def cost(self, q: Mapping[str, float]) -> float:
        return float(np.sum(self.residual(q) ** 2))

    def nrmse(self, q: Mapping[str, float]) -> float:
        y = self.x[self.idx] - np.repeat(self.x0, self.ends - self.starts)
        r = self.residual(q)
        return float(np.linalg.norm(r) / max(np.linalg.norm(y), 1e-300))


def _unpack(p: NDArray[np.float64], free: Sequence[str], fixed: Mapping[str, float]
            ) -> dict[str, float]:
    q = dict(fixed)
    for name, val in zip(free, p, strict=True):
        q[name] = float(np.exp(val)) if name in _LOG else float(val)
    return q


def _pack(q: Mapping[str, float], free: Sequence[str]) -> NDArray[np.float64]:
    return np.array([math.log(q[n]) if n in _LOG else q[n] for n in free])


def _fit(prob: _Problem, free: Sequence[str], fixed: Mapping[str, float],
         q0: Mapping[str, float], max_nfev: int) -> dict[str, float]:
    """Least-squares output error over ``free`` from ``q0``; the full parameter set."""
    from scipy.optimize import least_squares

    lo = np.array([math.log(1e-7) if n in _LOG else (1e-9 if n == "m" else 0.0) for n in free])
    hi = np.array([math.log(1e12) if n in _LOG else np.inf for n in free])
    p0 = np.clip(_pack(q0, free), lo + 1e-9, hi - 1e-9)
    scale = np.array([1.0 if n in _LOG else max(abs(v), 1e-3) for n, v in zip(free, p0,
                                                                            strict=True)])
    res = least_squares(lambda p: prob.residual(_unpack(p, free, fixed)), p0, bounds=(lo, hi),
                        x_scale=scale, diff_step=1e-4, max_nfev=max_nfev, method="trf")
    return _unpack(np.asarray(res.x), free, fixed)


def _linear_start(x: NDArray[np.float64], v: NDArray[np.float64], u: NDArray[np.float64],
                  dt: NDArray[np.float64], slip: NDArray[np.bool_], fs: float, vs: float,
                  chunk: int = 10) -> tuple[float, float, float]:
    """m, F_c, sigma2 from ``m Δv + Σ F dt = Σ u dt`` over chunks of slip samples."""
    rows, rhs = [], []
    for a, b in _runs(slip):
        for s in range(a, b - chunk, chunk):
            e = s + chunk
            vv = v[s:e]
            w = dt[s:e]
            d = np.sign(vv)
            strib = d * np.exp(-((vv / vs) ** 2))
            # unknowns m, F_c, sigma2; (F_s - F_c) * strib = F_s strib - F_c strib
            rows.append([v[e] - v[s], float(np.sum((d - strib) * w)), float(np.sum(vv * w))])
            rhs.append(float(np.sum(u[s:e] * w)) - fs * float(np.sum(strib * w)))
    if len(rows) < 3:
        raise ValueError("the recording has too few slip samples to identify the joint "
                         f"({len(rows)} chunks of {chunk} samples)")
    sol, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    m, fc, sig = (float(s) for s in sol)
    return max(m, 1e-6), max(fc, 0.0), max(sig, 0.0)


_PROFILE = (0.5, 0.71, 1.41, 2.0)   # factors of a scale parameter's profile grid
_F95 = 3.84       # F(1, large) at 95 %: a cost rise of this many window scatters is significant
_SPAN = 2.0       # a 95 % interval reaching beyond this factor either way: not identifiable
# The profile interval is statistical only, and sharp (< 0.1 % wide on the test records): F_s
# is chosen within a step of the staircase its cost is (the onset moves only when F_s crosses a
# recorded command), and v_s makes up for where in the step the truth lies. The range of v_s
# over the step (fits near its two ends) is joined to it, as for m, F_c and sigma2.


def _profile_interval(prob: _Problem, q: Mapping[str, float], name: str, rest: Sequence[str],
                      choices: Mapping[str, Sequence[float]], j0: float, scale: float
                      ) -> tuple[float, float, bool, bool]:
    """Profile-likelihood 95 % interval of the scale parameter ``name``: moved by the factors
    of ``_PROFILE``, ``rest`` refitted and each parameter of ``choices`` set to the best of its
    candidate values at every point. Returns (lo, hi, lo_open, hi_open): a side is open when
    the cost does not rise by ``_F95`` scatters within the grid (the bound is then the grid's
    end); between grid points the F statistic is interpolated linearly in log(value), which
    widens a convex profile's interval (the safe side)."""
    combos = [dict(zip(choices, c, strict=True)) for c in itertools.product(*choices.values())]
    stat: dict[float, float] = {1.0: 0.0}
    for factor in _PROFILE:
        best = math.inf
        for combo in combos:
            moved = {**combo, name: q[name] * factor}
            best = min(best, prob.cost(_fit(prob, rest, moved, q | moved, 8)))
        stat[factor] = max((best - j0) / scale, 0.0)
    v0 = q[name]

    def side(factors: Sequence[float]) -> tuple[float, bool]:
        prev_f, prev_s = 1.0, 0.0
        for f in factors:
            s = stat[f]
            if s >= _F95:
                w = (_F95 - prev_s) / (s - prev_s)
                return v0 * math.exp(math.log(prev_f) + w * (math.log(f) - math.log(prev_f))), False
            prev_f, prev_s = f, s
        return v0 * factors[-1], True

    lo, lo_open = side(sorted((f for f in _PROFILE if f < 1.0), reverse=True))
    hi, hi_open = side(sorted(f for f in _PROFILE if f > 1.0))
    return lo, hi, lo_open, hi_open


def identify(
    t: Sequence[float] | NDArray[np.float64],
    x: Sequence[float] | NDArray[np.float64],
    u: Sequence[float] | NDArray[np.float64],
    v: Sequence[float] | NDArray[np.float64] | None = None,
    *,
    model: str = "auto",
    bootstrap: int = 10,
    seed: int = 0,
    substeps: int = 12,
) -> IdentificationResult:
    """Identify mass/inertia and friction from sampled position, (velocity) and applied effort.

    Parameters
    ----------
    t, x, u : array_like
        Sample times [s], positions [m or rad] and the effort applied from each sample to the
        next (the command held over the control period) [N or N·m].
    v : array_like, optional
        Recorded velocities; without them a Savitzky-Golay differentiator of ``x`` is used.
    model : {"auto", "coulomb", "stribeck", "lugre"}
        The friction model written: ``auto`` = ``stribeck`` (the static curve the slip phases
        determine); ``lugre`` adds the pre-sliding parameters (written, reported undetermined).
    bootstrap : int
        Bootstrap resamplings of the slip windows (0: no uncertainties).
    seed : int
        Seed of the bootstrap.
    substeps : int
        Simulator substeps per sample (12: the fitted positions move by < 1e-4 relative from 12
        to 25 on the benchmark record, v_s by 15 %: see docs/identify.md).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ValueError
        Unknown model, arrays of different lengths or too short, no slip phases.

    Examples
    --------
    >>> import numpy as np
    >>> identify([0.0, 0.1], [0.0, 0.0], [0.0, 0.0], model="gms")
    Traceback (most recent call last):
    ...
    ValueError: model must be one of auto, coulomb, stribeck, lugre, got model='gms'
    """
    import time

    wall0 = time.perf_counter()
    if model not in IDENT_MODELS:
        raise ValueError(f"model must be one of {', '.join(IDENT_MODELS)}, got model={model!r}")
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if not (t.shape == x.shape == u.shape) or t.ndim != 1:
        raise ValueError(f"t, x and u must be 1-D of one length, got {t.shape}, {x.shape}, "
                         f"{u.shape}")
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(u)
    if v is not None and not np.isfinite(np.asarray(v, dtype=np.float64)).any():
        v = None   # a velocity field of NaN (not measured): differentiate the positions
    if v is not None:
        v = np.asarray(v, dtype=np.float64)
        if v.shape != t.shape:
            raise ValueError(f"v must have the shape of t, got {v.shape} and {t.shape}")
        ok &= np.isfinite(v)
    t, x, u = t[ok], x[ok], u[ok]
    if t.size < 100:
        raise ValueError(f"the recording is too short to identify the joint: {t.size} samples "
                         "(at least 100)")
    dts = np.diff(t)
    period = float(np.median(dts))
    if not period > 0:
        raise ValueError(f"sample times must increase, median interval {period}")
    dt = np.append(dts, period)
    # A few dropped samples: the last command is held across the hole (its true commands are
    # unknown, and close to it: u ramps slowly or follows the motion). Longer holes split the
    # record: no window is simulated across them.
    gap = dt > _MAX_HOLD * period
    dt = np.where(gap, period, dt)
    noise = _noise_floor(x)
    q = _quantum(x)
    resolution = max(noise, q)
    if v is None:
        vel, gain = _velocity(t, x, period)
        v_noise = gain * max(noise, q / math.sqrt(12.0))
        vsrc = "Savitzky-Golay derivative of the positions (11 samples, quadratic)"
    else:
        vel = v[ok]
        v_noise = float(np.median(np.abs(np.diff(vel, 2)))) / 0.6745 / math.sqrt(6.0)
        vsrc = "recorded"
    vpk = float(np.percentile(np.abs(vel), 99.0))
    onset_v = None if v is None else max(4.0 * v_noise, 1e-7 * vpk)
    ph = _phases(x, vel, u, gap, v_noise, onset_v, 3.0 * resolution)
    if len(ph.windows) < 2:
        raise ValueError(f"the recording has {len(ph.windows)} complete slip phase(s) between "
                         "stick phases; identification needs at least 2 (a hunting or "
                         "stick-slip record)")
    notes: list[str] = []
    written = "stribeck" if model == "auto" else model
    # Breakaway: F_s lies between the commands of the last two samples before each onset.
    if ph.breakaway:
        br = np.array(ph.breakaway)
        fs0 = float(np.median(br.mean(axis=1)))
    else:
        fs0 = float(np.median([abs(u[w[1]]) for w in ph.windows]))
        notes.append("no slow breakaway ramp: F_s started from the commands at the onsets")
    m0, fc0, sig0 = _linear_start(x, vel, u, dt, ph.slip_samples, fs0, 1e-3)
    q: dict[str, float] = {"m": m0, "F_c": min(fc0, fs0), "F_s": fs0, "v_s": 1e-3,
                           "sigma2": sig0}
    n_win = len(ph.windows)
    n_hold = max(1, n_win // 4)

    def problem(name: str, windows: Sequence[tuple[int, int, int]]) -> _Problem:
        return _Problem(name, x, u, dt, windows, substeps)

    static = "coulomb" if written == "coulomb" else "stribeck"
    full = problem(static, ph.windows)
    fs_ci: tuple[float, float] | None = None
    fs_spread: float | None = None
    step_ends: list[dict[str, float]] = []   # fits with F_s near the ends of its step
    if static == "coulomb":
        free, fixed = ["m", "F_c", "sigma2"], {}
    else:
        free = ["m", "F_c", "v_s", "sigma2"]
        # v_s: the output error is nearly flat in it for fast slips; start from a grid's best.
        grid = np.geomspace(1e-5, 1e-1, 9)
        q["v_s"] = float(grid[int(np.argmin([full.cost(q | {"v_s": float(g)})
                                                for g in grid]))])
        # F_s profile: an onset is seen a sample or more late (the Stribeck peak makes the first
        # samples of a slip slow), so the breakaway brackets sit at or above F_s; and the cost
        # is a staircase in F_s (the onset moves only when F_s crosses a recorded command), so
        # F_s is scanned, the others fitted at each value. The 95 % interval treats the windows
        # as the independent units (F test on the cost, one parameter).
        grid_fs = fs0 * np.linspace(0.97, 1.005, 8)
        prof, q_at = [], []
        for i, f in enumerate(grid_fs):   # warm starts: each point starts at the last
            q = _fit(full, free, {"F_s": float(f)}, q | {"F_s": float(f)}, 30 if i == 0 else 10)
            q_at.append(q)
            prof.append(full.cost(q))
        j = int(np.argmin(prof))
        step = float(grid_fs[1] - grid_fs[0])
        fs_best = float(grid_fs[j])
        if 0 < j < len(prof) - 1:   # parabola through the minimum and its neighbours
            den = prof[j - 1] - 2.0 * prof[j] + prof[j + 1]
            if den > 0:
                fs_best += 0.5 * (prof[j - 1] - prof[j + 1]) / den * step
        else:
            # Not extended: F_s 3 % below every breakaway bracket would contradict them (a
            # static model cannot move while |u| < F_s); a creeping model is the likelier cause.
            notes.append(f"F_s at the edge of its scan [{grid_fs[0]:.4g}, {grid_fs[-1]:.4g}], "
                         "3 % below the breakaway brackets: the record creeps before breakaway "
                         "(a dynamic model such as lugre may fit it; try --model lugre)")
        # The scan's points are 0.5 % apart, but the cost's steps are the recorded commands
        # around the onsets (about 0.7 % apart here): a point in the wrong step is made up for
        # by v_s and m (on noise-free Stribeck data F_s = 1.4993 gave v_s +16 %, 1.5 the truth
        # to 0.1 %). So the steps between the scan's neighbours of the best are tried too, at
        # the midpoints between consecutive breakaway commands (v_s then -7 % on the noisy
        # record, m +0.2 %: the merged steps below trade accuracy for time). (Not before a LuGre
        # fit: its
        # breakaway is smooth in F_s, which it fits freely from this start.)
        q_best = q_at[j]
        if 0 < j < len(prof) - 1 and ph.breakaway and written == "stribeck":
            cmds = np.unique(np.array(ph.breakaway).ravel())
            cmds = cmds[(cmds > grid_fs[j - 1]) & (cmds < grid_fs[j + 1])]
            merged: list[float] = []   # steps narrower than 2e-4 F_s: one step
            for c in cmds.tolist():
                if not merged or c - merged[-1] > 2e-4 * fs0:
                    merged.append(c)
            mids = [0.5 * (a + b) for a, b in itertools.pairwise(merged)]
            # screened by short fits, the two best fitted as the scan's points are
            short = sorted((full.cost(_fit(full, free, {"F_s": f}, q_at[j] | {"F_s": f}, 3)), f)
                           for f in mids)
            for _c, f in short[:2]:
                qf = _fit(full, free, {"F_s": f}, q_at[j] | {"F_s": f}, 10)
                cf = full.cost(qf)
                if cf < prof[j]:
                    prof[j], q_best, fs_best = cf, qf, f
            # Inside its step F_s is not located by the onsets, and m, F_c, sigma2 (and
            # v_s) trade against where in the step it is put: m moves by about 3x F_s's
            # relative shift on the test records, so an interval that holds F_s at the step's
            # midpoint misses the truth (m [1.0011, 1.0030], truth 1). Fits near both ends of
            # the step give how far the others move; their intervals cover that range.
            k = int(np.searchsorted(merged, fs_best))
            if 0 < k < len(merged):
                a, b = merged[k - 1], merged[k]
                for f in (a + 0.05 * (b - a), b - 0.05 * (b - a)):
                    step_ends.append(_fit(full, free, {"F_s": f}, q_best | {"F_s": f}, 10))
                # the cost is not flat inside the step (the Stribeck peak acts after the
                # onset): an end may fit better than the midpoint (it did, nearer the truth)
                for qe in step_ends:
                    ce = full.cost(qe)
                    if ce < prof[j]:
                        prof[j], q_best, fs_best = ce, qe, qe["F_s"]
        scale_fs = prof[j] / max(n_win - len(free) - 1, 1)
        inside = grid_fs[(np.array(prof) - prof[j]) / scale_fs <= 3.84]
        fs_ci = (float(inside.min()) - step / 2, float(inside.max()) + step / 2)
        fs_spread = 0.5 * (fs_ci[1] - fs_ci[0]) / 1.96
        fixed = {"F_s": fs_best}
        q = q_best | fixed
    if written == "lugre":
        # The static fit starts the dynamic one; LuGre's breakaway is smooth in F_s (the
        # bristles creep), so F_s is fitted with the rest.
        free, fixed = ["m", "F_c", "F_s", "v_s", "sigma2", "sigma0", "sigma1"], {}
        # a static fit pinned at its v_s bound is no start for LuGre's Stribeck curve
        q["v_s"] = min(max(q["v_s"], 1e-4), 1e-2)
        q["sigma0"] = q["F_s"] / max(resolution, 1e-6)
        q["sigma1"] = math.sqrt(q["sigma0"] * q["m"])
        full = problem("lugre", ph.windows)
    train = problem(written, ph.windows[: n_win - n_hold])
    hold = problem(written, ph.windows[n_win - n_hold:])
    q_train = _fit(train, free, fixed, q, 100)
    nrmse_hold = hold.nrmse(q_train)
    sim_hold = hold.simulate(q_train).copy()
    curves, pos = [], 0
    for a, b in zip(hold.starts, hold.ends, strict=True):
        curves.append((t[a:b].copy(), x[a:b].copy(), sim_hold[pos:pos + b - a]))
        pos += b - a
    q = _fit(full, free, fixed, q_train, 100)
    rng = np.random.default_rng(seed)
    boots: list[dict[str, float]] = []
    for _ in range(bootstrap):
        pick = rng.integers(0, n_win, n_win)
        boots.append(_fit(problem(written, [ph.windows[i] for i in pick]), free, fixed, q, 10))
    nrmse_fit = full.nrmse(q)
    # v_s: its bootstrap above holds F_s at the profile's best, but the two trade off (both
    # shape the first milliseconds of a slip), so that interval is far too narrow (it missed
    # the truth on the test records). Its interval is a profile likelihood instead: v_s moved
    # over a log grid, m, F_c, sigma2 refitted and F_s re-chosen from its scan's points inside
    # its interval at each value; the 95 % bounds where the cost rises by the F threshold over
    # the scatter between windows (as for F_s).
    j0 = full.cost(q)
    scale = j0 / max(n_win - len(free) - 1, 1)
    profiles: dict[str, tuple[float, float, bool, bool]] = {}
    if written == "stribeck":
        fs_cands = [float(f) for f in grid_fs[(np.array(prof) - prof[j]) / scale_fs <= 3.84]]
        fs_cands = sorted(set(fs_cands) | {q["F_s"]} | {e["F_s"] for e in step_ends})
        profiles["v_s"] = _profile_interval(full, q, "v_s", ["m", "F_c", "sigma2"],
                                            {"F_s": fs_cands}, j0, scale)
    est = _estimates(written, q, boots, free, ph, resolution, fs_spread, fs_ci, profiles,
                     v_recorded=vsrc == "recorded", step_ends=step_ends)
    friction = _friction_params(written, q)
    assumed: dict[str, str] = {}
    for name, e in est.items():
        if not e.identifiable:
            assumed[name] = "the best fit is written, but the data do not determine it"
    return IdentificationResult(
        model=written, estimates=est, mass=float(q["m"]), friction=friction,
        nrmse_holdout=nrmse_hold, nrmse_fit=nrmse_fit, windows=n_win,
        breakaways=len(ph.breakaway), samples=int(t.size), velocity_source=vsrc,
        position_resolution=resolution, assumed=assumed, notes=notes,
        wall_time=time.perf_counter() - wall0, holdout_curves=curves,
        breakaway_brackets=list(ph.breakaway))


_UNITS = {"m": "kg (kg·m² revolute)", "F_c": "N (N·m)", "F_s": "N (N·m)", "v_s": "m/s (rad/s)",
          "sigma2": "N·s/m (N·m·s/rad)", "sigma0": "N/m (N·m/rad)",
          "sigma1": "N·s/m (N·m·s/rad)"}
_SPREAD = 0.5   # a bootstrap spread above half the value: not determined by the data


def _estimates(model: str, q: Mapping[str, float], boots: Sequence[Mapping[str, float]],
               free: Sequence[str], ph: _Phases, resolution: float, fs_spread: float | None,
               fs_ci: tuple[float, float] | None,
               profiles: Mapping[str, tuple[float, float, bool, bool]],
               v_recorded: bool = True,
               step_ends: Sequence[Mapping[str, float]] = ()) -> dict[str, Estimate]:
    names = ["m", "F_c", "sigma2"]
    if model != "coulomb":
        names[2:2] = ["F_s", "v_s"]
    if model == "lugre":
        names += ["sigma0", "sigma1"]
    out: dict[str, Estimate] = {}
    for n in names:
        val = float(q[n])
        std = ci = None
        if n in free and len(boots) > 1:
            col = np.array([b[n] for b in boots])
            std = float(np.std(col, ddof=1))
            ci = (float(np.percentile(col, 2.5)), float(np.percentile(col, 97.5)))
        method = "output error over slip windows, bootstrap over windows"
        if ci is not None and std is not None and step_ends and n in free:
            # the range over F_s's step joins the bootstrap's (treated as uniform in std)
            ends = [float(e[n]) for e in step_ends]
            ci = (min(ci[0], *ends), max(ci[1], *ends))
            std = math.hypot(std, (max(ends) - min(ends)) / math.sqrt(12.0))
            method += ", joined with the range as F_s moves across its step"
        if n == "F_s" and n not in free:
            method = (f"breakaway brackets of {len(ph.breakaway)} slip onsets, then the output "
                      "error's profile (the others refitted), F test over windows")
            std, ci = fs_spread, fs_ci
        if n in profiles:
            lo, hi, lo_open, hi_open = profiles[n]
            if step_ends:
                ends = [float(e[n]) for e in step_ends]
                lo, hi = min(lo, *ends), max(hi, *ends)
            ci = (lo, hi)
            std = val * (math.log(hi) - math.log(lo)) / (2.0 * 1.96)   # log-normal equivalent
            method = ("output error over slip windows; 95 % profile-likelihood interval (the "
                      "others refitted, F_s re-chosen), F test over windows")
            if lo_open or hi_open or lo < val / _SPAN or hi > val * _SPAN:
                span = (f"[{lo:.3g}{' or below' if lo_open else ''}, "
                        f"{hi:.3g}{' or above' if hi_open else ''}]")
                out[n] = Estimate(n, None, std, ci, _UNITS[n], False,
                                  f"its 95 % interval {span} (the others refitted) reaches "
                                  f"beyond a factor {_SPAN:g} of the best fit {val:.3g}: the "
                                  "other parameters absorb it", method)
                continue
            # The Stribeck transient (|v| up to v_s after breakaway, at the acceleration the
            # friction drop allows) moves the joint by about m v_s^2 / (2 (F_s - F_c)). Below
            # the position resolution and without recorded velocity, only the timing of a few
            # samples carries v_s, and the window model's bias dominates it (+78 % on the
            # quantized position-only truth record before the F_s steps were refined, +14 %
            # after, each with a sharp profile).
            drop = max(q["F_s"] - q["F_c"], 1e-12)
            transient = q["m"] * val**2 / (2.0 * drop)
            if not v_recorded and transient < resolution:
                out[n] = Estimate(n, None, std, ci, _UNITS[n], False,
                                  f"the Stribeck transient moves the joint by about "
                                  f"{transient:.2g} (m v_s^2 / 2(F_s - F_c)), below the position "
                                  f"resolution {resolution:.2g}, and no velocity is recorded: "
                                  f"the fit value {val:.3g} is set by sample timing, not by the "
                                  "motion", method)
                continue
        if std is not None and std > _SPREAD * abs(val) and n not in ("sigma2",):
            reason = (f"bootstrap spread {std:.3g} is more than half the value {val:.3g}: "
                      "the positions barely depend on it")
            if n in ("sigma0", "sigma1"):
                reason += (f"; pre-sliding (bristle) motion is below the position resolution "
                           f"{resolution:.2g} and the sample period")
            out[n] = Estimate(n, None, std, ci, _UNITS[n], False, reason, method)
            continue
        if model == "lugre" and n in ("v_s", "sigma0", "sigma1"):
            # Known from truth tests: on noise-free canudas1995 (LuGre) data these come out
            # 7x, 13x and 1/10 of the truth with tight bootstraps while m, F_c, F_s and sigma2
            # are within 0.6 %: they absorb the assumed bristle state at each window's start.
            why = (f"not determined by this method (fit value {val:.3g} written, not "
                   "a physical estimate): each slip window starts from an assumed "
                   "bristle state, and these parameters absorb that assumption; the "
                   "pre-sliding motion needs a dedicated experiment")
            if n == "sigma0" and val > 0:
                pre = q["F_s"] / val   # bristle deflection at breakaway
                if pre < 10.0 * resolution:
                    why += (f" (and the pre-slide F_s/sigma0 = {pre:.2g} is within 10x the "
                            f"position resolution {resolution:.2g}: the encoder barely sees it)")
            out[n] = Estimate(n, None, std, ci, _UNITS[n], False, why, method)
            continue
        if n in _LOG and val <= 1.01e-7:
            out[n] = Estimate(n, None, std, ci, _UNITS[n], False,
                              f"at the lower end of its search range ({val:.3g}): the data ask "
                              "for no such effect (a static curve cannot follow this record)",
                              method)
            continue
        out[n] = Estimate(n, val, std, ci, _UNITS[n], True, "", method)
    return out


# -- scenario and closed-loop check ---------------------------------------------------------
def identified_sections(result: IdentificationResult, base: Mapping[str, Any] | None, *,
                        control_period: float, joint_name: str) -> dict[str, Any]:
    """Single-joint scenario sections with the identified plant; the controller from ``base``
    (the bag's stored scenario) when given."""
    import copy

    sections: dict[str, Any] = copy.deepcopy(dict(base)) if base else {}
    plant = sections.setdefault("plant", {}).setdefault("ros__parameters", {})
    plant.setdefault("control_period", control_period)
    plant.setdefault("joint_name", joint_name)
    plant["mass"] = result.mass
    plant["friction"] = {"model": result.model, **result.friction}
    cli = sections.setdefault("lcsim", {}).setdefault("ros__parameters", {})
    cli["description"] = (f"identified by lcsim identify from {result.samples} samples "
                          f"({result.model} friction)")
    return sections


def closed_loop_check(scenario: Any, t: NDArray[np.float64], x: NDArray[np.float64]
                      ) -> dict[str, Any]:
    """The identified loop's exact orbit beside the cycle measured in the recording."""
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.orbit import find_orbit

    lc = measure_limit_cycle(t, x)
    orbit = find_orbit(scenario, waveform_points=0)
    out: dict[str, Any] = {
        "measured": {"detected": lc.detected, "amplitude": lc.amplitude, "period": lc.period},
        "predicted": {"found": orbit.found, "amplitude": orbit.amplitude,
                      "period": orbit.period, "stable": orbit.stable if orbit.found else None,
                      "reason": orbit.reason or None},
    }
    if lc.detected and orbit.found:
        out["amplitude_rel_error"] = float(orbit.amplitude / lc.amplitude - 1.0)
        out["period_rel_error"] = float(orbit.period / lc.period - 1.0)
    return out
