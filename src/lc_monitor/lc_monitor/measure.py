"""Limit-cycle measurement from a sampled signal, incremental (O(1) per sample) and batch.

Hunting signals are not sinusoids: stick phases are flat, the mean is often offset from the
setpoint and a cycle can be asymmetric. The detector therefore makes no shape assumption:

1. **Two zig-zag extreme detectors.** A running maximum (minimum) is confirmed as a *peak*
   (*trough*) once the signal has retraced from it by more than a hysteresis. The *fine*
   detector uses the noise hysteresis ``h`` (below), so noise never creates an extreme and a
   flat stick phase is one extreme. The *coarse* detector also requires the reversal to be at
   least ``swing_fraction`` (0.3) of the last cycle's peak-to-peak, so the small bumps of a
   waveform with strong harmonics (or the ringing of a slip phase) are not cycles. When the
   fine detector sees 4 reversals without a coarse one, all within a range smaller than the
   coarse hysteresis, the oscillation has become much smaller than the last cycle (a transient
   has ended): the coarse detector is rescaled to that range and restarted from the fine one.
2. **Cycle boundaries** are the upward crossings of the mid-level ``(P + V) / 2`` of the last
   coarse peak ``P`` and the coarse trough ``V`` that follows it, armed when that trough is
   confirmed (a later coarse peak disarms), interpolated linearly between the two samples
   around the crossing. A mid-level crossing lies on the steep slip phase and is timed far
   better than an extreme on a flat plateau; for an exactly periodic signal ``P`` and ``V``
   repeat, so the level repeats and the measured period is exact.
   A swing ``P - V`` between the coarse hysteresis and twice it (0.3-0.6 of the last cycle
   after a larger transient) has its trough confirmed only after the signal passed the
   mid-level: no boundary. A bump of a harmonic-rich wave does that too, but it lies on one
   side of the level its cycle began on, and the wave's next trough is on time. So when such a
   late trough comes more than 1.25 last periods into the cycle in progress and its swing
   straddles the level that cycle began on (or 3 troughs since the last boundary were late),
   the oscillation has shrunk: the coarse detector is rescaled to ``P - V`` and the cycle in
   progress, which spans the lost boundaries, is dropped.
3. **Per-cycle summaries** (start, period, max, min, mean, variance, fundamental) are
   accumulated while the samples arrive, by the trapezoidal rule on the segments between
   samples (a segment cut by a boundary is split at the interpolated crossing), and stored in
   fixed-size deques: memory is bounded and the work per sample is O(1).
4. **The fundamental** ``c_1 = (2/T) ∫ x e^{-iωτ} dτ`` (``τ`` from the cycle start,
   ``ω = 2π/T``) needs the period ``T``, known only at the cycle's end. The detector
   accumulates the moments ``S_m = ∫ x u^m e^{-iω̂τ} dτ`` (``u = τ/T̂``, ``m = 0..8``) at the
   previous cycle's period ``T̂`` and recovers ``c_1`` at the true ``ω`` at the end from the
   Taylor series ``e^{-iδτ} = Σ (-iδT̂ u)^m/m!`` (truncation < 1e-5 for |T/T̂ - 1| < 20 %; cycles
   further off, and the first cycle, carry no harmonic estimate).
   The higher harmonics come from Parseval: ``Σ_{n≥2} |c_n|² = 2 var - |c_1|²``, so
   ``harmonic_ratio = sqrt(Σ_{n≥2}|c_n|²)/|c_1|`` includes *all* harmonics (and noise,
   and the within-cycle part of a drift). The square root amplifies the O(dt³) error of the
   linearly interpolated partial segments at the two boundaries: a pure sine sampled N times
   per cycle reads about 0.034, 0.003, 0.001 at N = 20, 100, 200 (the floor); a waveform with
   real harmonics is accurate to a few 1e-3 absolute (tests).

Hysteresis (documented defaults): ``h = max(hysteresis, noise_factor * σ̂, 3.5 q̂, A_min)``
where ``σ̂`` is a noise estimate from second differences (mean ``|x_k - 2x_{k-1} + x_{k-2}|``
over blocks of 64 samples divided by ``sqrt(12/π)``, the value for white noise; the minimum over
the last 4 blocks, so a transient burst is forgotten within 4 blocks and a flat stick phase does
not inflate it), ``q̂`` the smallest nonzero ``|x_k - x_{k-1}|`` seen (an encoder's count; for
an unquantized signal it soon falls to the tiny steps near an extreme, and costs nothing) and
``A_min = max(min_amplitude, min_relative_amplitude * |x|)``. The count floor is for an encoder
at rest with noise below a count: it flickers between two counts (three at times), the flicker
is sparse, the noise estimate reads about zero, and each flicker would otherwise be a cycle;
3.5 counts cover noise up to about 0.4 counts over 10 s stick phases at 1 kHz (tests); more
noise flickers densely and the noise estimate sees it. Smooth signals need about 20 or more
samples per cycle (the curvature then adds < 0.3 A to ``h``). A limit: over stick phases of
10^4 samples and more the minimum of 4 blocks can read about 0.6 σ, and white noise alone then
makes a few fine reversals, which can rescale the coarse detector to the noise (a stick-slip
wave of 100 σ peak-to-peak at 1 kHz with 10 s stick phases: about 1 run in 12 is missed, with
or without an encoder).

Detection (``detected``): over the last ``cycles`` (K, default 4) completed cycles,

* every cycle amplitude ``>= max(min_amplitude, min_relative_amplitude * |mean|)``
  (defaults 1e-9 and 1e-6: a "cycle" below 1 µm on a 1 m setpoint is numerical convergence),
* ``(max - min)/mean`` of the K amplitudes ``<= amplitude_tolerance`` (0.05),
* ``(max - min)/mean`` of the K periods ``<= period_tolerance`` (0.05),
* ``|slope|`` of ``ln(amplitude)`` versus cycle index ``<= growth_tolerance`` (0.01 per cycle:
  rejects a decaying or growing oscillation),
* the signal is still oscillating: the cycle in progress has lasted less than
  ``stale_factor`` (2) times the mean period.

Early flag for the online monitor (:attr:`LimitCycleDetector.sustained`): the last
``early_cycles`` (2) cycles — or the last one and the swing already seen in the cycle in
progress — agree in amplitude (and period) within ``early_tolerance`` (0.1), are above the
minimum amplitude, and the current cycle is not stale. The first boundary comes about one
period after the onset of a cycle (a peak and a trough must precede it), the first cycle ends
one period later and the peak of the next is confirmed about half a period after that, so the
latency is about 2.5 periods (measured: 2.4-2.6 on a sine and a stick-slip wave). After a much
larger transient the coarse detector first needs 4 fine reversals (about 2 periods) to rescale
(measured: 3.4 periods after a 100x larger transient); after one 1.8-2.9x larger, it rescales
at a late trough, one to three periods in (measured: 2.5-5.5 periods, sine and stick-slip
waves, periods 0.6-1.7x the transient's, centres shifted by up to 1.5 half-swings). A decay
cannot be told from a steady cycle in 1.5 cycles; from the third cycle on a decay faster than
about 5 %/cycle clears the flag, and the full result (K cycles and the trend test) rejects
decays down to 1 %/cycle.
"""

from __future__ import annotations

import cmath
import math
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "DETECTOR_KEYS",
    "MAX_DETECTOR_CYCLES",
    "CycleSummary",
    "LimitCycleDetector",
    "LimitCycleMeasurement",
    "detector_settings",
    "measure_limit_cycle",
]

_TWO_PI = 2.0 * math.pi
_N_MOMENTS = 9  # Taylor terms m = 0..8 for the fundamental at the true period (unrolled)
_MAX_PHASE_MISMATCH = 0.2 * _TWO_PI  # |δ T̂| beyond which c_1 is not estimated
_WHITE_NOISE_D2 = math.sqrt(12.0 / math.pi)  # E|x_k - 2x_{k-1} + x_{k-2}| / σ for white noise
_N_FINE = 4  # fine reversals without a coarse one (all small) that make the coarse one rescale
_QUANT_COUNTS = 3.5  # hysteresis floor in quantization steps (a resting encoder's flicker)
_LATE_PERIODS = 1.25  # a late coarse trough this many last periods into a cycle: rescale
_N_LATE = 3  # ... or this many late troughs since the last boundary, wherever they lie
_INV_FACT = tuple(1.0 / math.factorial(m) for m in range(_N_MOMENTS))


def _sample_std(values: np.ndarray) -> float:
    """Sample standard deviation (ddof 1) without overflow: scaled by the largest magnitude, so a
    diverging loop's amplitudes (1e154 and up, whose squares pass the float range) still give
    their spread instead of a numpy overflow warning and inf."""
    scale = float(np.max(np.abs(values)))
    if scale == 0.0:
        return 0.0
    if not math.isfinite(scale):  # an inf or NaN value: no spread to speak of
        return math.nan
    return scale * float(np.std(values / scale, ddof=1))


@dataclass(frozen=True)
class CycleSummary:
    """One completed cycle (between two consecutive boundaries)."""

    t_start: float
    period: float
    maximum: float
    minimum: float
    mean: float
    variance: float
    fundamental: float
    """``|c_1|``, NaN when not estimated (first cycle, or period far from the previous one)."""

    @property
    def amplitude(self) -> float:
        """Half peak-to-peak over the cycle."""
        return 0.5 * (self.maximum - self.minimum)


@dataclass(frozen=True)
class LimitCycleMeasurement:
    """What the detector measured over the last ``cycles`` completed cycles.

    All values refer to the cycles used (``cycles`` of them, the most recent ones); they are
    reported even when ``detected`` is False (NaN when no cycle completed). ``reason`` says why
    a cycle was not detected ("" when it was).
    """

    detected: bool
    amplitude: float
    """Mean over the cycles of half peak-to-peak [signal units]."""
    peak_to_peak: float
    """``2 * amplitude``."""
    mean: float
    """Time average over the cycles (the offset of the cycle)."""
    period: float
    """Mean period [s]."""
    omega: float
    """``2π / period`` [rad/s]."""
    period_std: float
    """Cycle-to-cycle standard deviation of the period (ddof=1; NaN for one cycle) [s]."""
    omega_std: float
    """Cycle-to-cycle standard deviation of ``2π/T_j`` [rad/s]."""
    cycles: int
    harmonic_ratio: float
    """``sqrt(Σ_{n≥2}|c_n|²)/|c_1|`` from the energies of the cycles that have a fundamental."""
    amplitude_std: float
    """Cycle-to-cycle standard deviation of the amplitude."""
    growth_per_cycle: float
    """Least-squares slope of ln(amplitude) per cycle (negative: decaying)."""
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (NaN/inf become None)."""
        out: dict[str, Any] = {}
        for k, v in asdict(self).items():
            if isinstance(v, float) and not math.isfinite(v):
                v = None
            out[k] = v
        return out


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {name}={_show(value)}")
    try:
        v = float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got {name}={_show(value)}") from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {name}={value!r}")
    return v


#: Largest ``cycles`` / ``early_cycles`` a detector accepts (its history holds that many cycles).
MAX_DETECTOR_CYCLES = 10_000


def _count(name: str, value: int, minimum: int) -> int:
    if (isinstance(value, bool) or not isinstance(value, int | np.integer)
            or not minimum <= value <= MAX_DETECTOR_CYCLES):
        raise ValueError(f"{name} must be an integer in {minimum}..{MAX_DETECTOR_CYCLES}, got "
                         f"{name}={_show(value)}")
    return int(value)


def _show(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (one-line messages)."""
    if isinstance(value, int) and value.bit_length() > 1000:  # repr fails past 4300 digits
        return f"<integer of {value.bit_length()} bits>"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: Settings :class:`LimitCycleDetector` takes; ``cycles`` and ``early_cycles`` are integers.
DETECTOR_KEYS: tuple[str, ...] = (
    "cycles", "amplitude_tolerance", "period_tolerance", "growth_tolerance", "min_amplitude",
    "min_relative_amplitude", "hysteresis", "noise_factor", "early_cycles", "early_tolerance",
    "stale_factor", "swing_fraction",
)
_INT_DETECTOR_KEYS = frozenset({"cycles", "early_cycles"})


def detector_settings(params: Mapping[str, Any]) -> dict[str, Any]:
    """Detector keyword arguments from a monitor section's ``detector.<name>`` (or bare) keys.

    The one conversion of detector parameters (scenario files, ``lcsim analyze``, the monitor
    node): types are checked before conversion; other keys are not detector settings and are
    skipped, except an unknown ``detector.<name>``, which is an error.

    Parameters
    ----------
    params : mapping
        Flat parameter names (``detector.cycles``) or bare detector names (``cycles``).

    Returns
    -------
    dict
        ``{name: value}`` for :class:`LimitCycleDetector` (integers where it wants them; a
        whole float such as ``6.0`` is accepted for an integer setting).

    Raises
    ------
    ValueError
        Naming the key and the value: an unknown ``detector.*`` key, a non-number, a
        fractional count.

    Examples
    --------
    >>> detector_settings({"detector.cycles": 6.0, "joint_name": "j", "hysteresis": 1e-6})
    {'cycles': 6, 'hysteresis': 1e-06}
    """
    out: dict[str, Any] = {}
    for key, val in params.items():
        key = str(key)
        leaf = key[len("detector."):] if key.startswith("detector.") else key
        if leaf not in DETECTOR_KEYS:
            if key.startswith("detector."):
                raise ValueError(f"unknown key {key!r} (known: detector."
                                 f"{', detector.'.join(DETECTOR_KEYS)})")
            continue
        if isinstance(val, bool) or not isinstance(val, int | float | np.integer | np.floating):
            raise ValueError(f"{key} must be a number, got {key}={_show(val)}")
        if leaf in _INT_DETECTOR_KEYS:
            if isinstance(val, float | np.floating) and not (math.isfinite(val)
                                                             and val == int(val)):
                raise ValueError(f"{key} must be an integer, got {key}={_show(val)}")
            out[leaf] = int(val)
        else:
            try:
                out[leaf] = float(val)
            except OverflowError:
                raise ValueError(f"{key} must be finite, got {key}={_show(val)}") from None
    return out


class _ZigZag:
    """Running extreme confirmed once the signal retraces from it by more than ``h``."""

    __slots__ = ("ext", "mode", "run_max", "run_min", "t_max", "t_min", "value")

    def __init__(self) -> None:
        self.mode = 0  # 0 undecided, +1 rising (tracking a max), -1 falling (tracking a min)
        self.ext = self.value = 0.0
        self.run_max = self.run_min = 0.0
        self.t_max = self.t_min = 0.0

    def start(self, t: float, x: float) -> None:
        self.mode = 0
        self.ext = x
        self.run_max = self.run_min = x
        self.t_max = self.t_min = t

    def copy_from(self, other: _ZigZag) -> None:
        self.mode, self.ext, self.value = other.mode, other.ext, other.value
        self.run_max, self.run_min = other.run_max, other.run_min
        self.t_max, self.t_min = other.t_max, other.t_min

    def step(self, t: float, x: float, h: float) -> int:
        """Return +1 when a peak, -1 when a trough is confirmed (its value in ``value``)."""
        mode = self.mode
        if mode == 1:
            if x > self.ext:
                self.ext = x
            elif x < self.ext - h:
                self.value, self.ext, self.mode = self.ext, x, -1
                return 1
            return 0
        if mode == -1:
            if x < self.ext:
                self.ext = x
            elif x > self.ext + h:
                self.value, self.ext, self.mode = self.ext, x, 1
                return -1
            return 0
        if x > self.run_max:
            self.run_max, self.t_max = x, t
        if x < self.run_min:
            self.run_min, self.t_min = x, t
        peak_ok = x < self.run_max - h
        trough_ok = x > self.run_min + h
        if peak_ok and (not trough_ok or self.t_max >= self.t_min):
            self.value, self.ext, self.mode = self.run_max, x, -1
            return 1
        if trough_ok:
            self.value, self.ext, self.mode = self.run_min, x, 1
            return -1
        return 0


class LimitCycleDetector:
    """Incremental limit-cycle detector; see the module docstring for the method.

    Parameters
    ----------
    cycles : int
        K, the number of most recent cycles a detection is judged on (>= 2), default 4.
    amplitude_tolerance, period_tolerance : float
        Allowed relative spread ``(max - min)/mean`` over the K cycles, default 0.05 each.
    growth_tolerance : float
        Allowed ``|d ln(amplitude) / d cycle|``, default 0.01.
    min_amplitude : float
        Absolute minimum amplitude (and hysteresis floor) [signal units], default 1e-9.
    min_relative_amplitude : float
        Minimum amplitude relative to ``|mean|`` (hysteresis floor relative to ``|x|``),
        default 1e-6.
    hysteresis : float
        Fixed lower bound of the hysteresis [signal units], default 0.
    noise_factor : float
        Hysteresis in units of the estimated noise standard deviation, default 10.
    early_cycles : int
        Cycles the early :attr:`sustained` flag looks at (>= 2), default 2.
    early_tolerance : float
        Relative amplitude and period agreement for :attr:`sustained`, default 0.1.
    stale_factor : float
        A cycle in progress longer than this many mean periods means the oscillation
        stopped (> 1), default 2.
    swing_fraction : float
        Minimum reversal of the coarse detector as a fraction of the last cycle's
        peak-to-peak, in [0, 1), default 0.3.

    Raises
    ------
    ValueError
        On a bad configuration value (naming it); from :meth:`update` when time goes back.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0.0, 20.0, 0.01)
    >>> det = LimitCycleDetector()
    >>> for tk, xk in zip(t, 1.0 + 0.2 * np.sin(2 * np.pi * t)):
    ...     det.update(tk, xk)
    >>> r = det.result()
    >>> bool(r.detected), round(r.amplitude, 3), round(r.period, 3)
    (True, 0.2, 1.0)
    """

    def __init__(
        self,
        *,
        cycles: int = 4,
        amplitude_tolerance: float = 0.05,
        period_tolerance: float = 0.05,
        growth_tolerance: float = 0.01,
        min_amplitude: float = 1e-9,
        min_relative_amplitude: float = 1e-6,
        hysteresis: float = 0.0,
        noise_factor: float = 10.0,
        early_cycles: int = 2,
        early_tolerance: float = 0.1,
        stale_factor: float = 2.0,
        swing_fraction: float = 0.3,
    ) -> None:
        self.cycles = _count("cycles", cycles, 2)
        self.amplitude_tolerance = _positive("amplitude_tolerance", amplitude_tolerance)
        self.period_tolerance = _positive("period_tolerance", period_tolerance)
        self.growth_tolerance = _positive("growth_tolerance", growth_tolerance)
        self.min_amplitude = _positive("min_amplitude", min_amplitude, allow_zero=True)
        self.min_relative_amplitude = _positive(
            "min_relative_amplitude", min_relative_amplitude, allow_zero=True
        )
        self.hysteresis = _positive("hysteresis", hysteresis, allow_zero=True)
        self.noise_factor = _positive("noise_factor", noise_factor, allow_zero=True)
        self.early_cycles = _count("early_cycles", early_cycles, 2)
        self.early_tolerance = _positive("early_tolerance", early_tolerance)
        self.stale_factor = _positive("stale_factor", stale_factor)
        self.swing_fraction = _positive("swing_fraction", swing_fraction, allow_zero=True)
        if not self.swing_fraction < 1.0:
            raise ValueError(
                f"swing_fraction must be in [0, 1), got swing_fraction={swing_fraction!r}"
            )
        if stale_factor <= 1.0:
            raise ValueError(f"stale_factor must be > 1, got stale_factor={stale_factor!r}")
        if self.hysteresis == 0.0 and self.noise_factor == 0.0 and self.min_amplitude == 0.0:
            if self.min_relative_amplitude == 0.0:
                raise ValueError(
                    "one of hysteresis, noise_factor, min_amplitude, min_relative_amplitude "
                    "must be > 0 (zero hysteresis turns every rounding wiggle into a cycle), "
                    "got all 0"
                )
        self._noise_block = 64
        # Fixed-size containers: the only ones the detector has.
        self._history: deque[CycleSummary] = deque(maxlen=max(self.cycles, self.early_cycles))
        self._noise_means: deque[float] = deque(maxlen=4)
        self._fine_ext: deque[float] = deque(maxlen=_N_FINE)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything (configuration kept)."""
        self._history.clear()
        self._noise_means.clear()
        self.samples = 0
        """Samples consumed (finite, strictly increasing time)."""
        self.skipped = 0
        """Samples ignored (non-finite value or repeated time stamp)."""
        self.total_cycles = 0
        """Completed cycles since the start (the deques hold only the last ones)."""
        self._t1 = self._x1 = self._x2 = 0.0
        # noise estimate
        self._nb_sum = 0.0
        self._nb_n = 0
        self._quantum = math.inf  # smallest nonzero |x_k - x_{k-1}| seen: the encoder's step
        self._quant_h = 0.0  # _QUANT_COUNTS * _quantum (0 until a sample changed)
        # two zig-zag detectors: fine (noise hysteresis) and coarse (also >= a fraction of the
        # last cycle's peak-to-peak)
        self._fine = _ZigZag()
        self._coarse = _ZigZag()
        self._fine_ext.clear()
        self._fine_since_coarse = 0
        self._fine_last_peak = math.nan
        self._late = 0  # coarse troughs since the boundary confirmed after passing their level
        self._ref_swing = 0.0  # peak-to-peak the coarse hysteresis is relative to
        self._peak = math.nan  # last coarse peak
        self._peak_in_cycle = False  # ... confirmed inside the cycle in progress
        self._level = math.inf  # boundary level (P + V)/2, valid while armed
        self._armed = False
        # current cycle accumulators
        self._active = False
        self._idle_t0 = 0.0  # when the cycle in progress was last dropped
        self._idle_level = 0.0  # ... and the mid-level of the swing that made it drop
        self._c_t0 = 0.0
        self._c_tl = 0.0
        self._c_ref = 0.0
        self._c_max = self._c_min = 0.0
        self._c_i1 = self._c_i2 = 0.0
        self._c_that = 0.0  # T̂ used for the moments (0: none)
        self._c_s: tuple[complex, ...] = (0j,) * _N_MOMENTS
        self._c_g: tuple[complex, ...] = (0j,) * _N_MOMENTS  # y u^m e^{-iω̂τ} at the last point
        self._c_y1 = 0.0
        self._c_swing = 0.0  # peak-to-peak of the cycle in progress once peak+trough seen

    # ------------------------------------------------------------------ per sample
    def _hyst(self, x: float) -> float:
        if self._noise_means:
            sigma = min(self._noise_means) / _WHITE_NOISE_D2
        elif self._nb_n:
            sigma = self._nb_sum / self._nb_n / _WHITE_NOISE_D2
        else:
            sigma = 0.0
        return max(
            self.hysteresis,
            self.noise_factor * sigma,
            self._quant_h,
            self.min_amplitude,
            self.min_relative_amplitude * abs(x),
        )

    def update(self, t: float, x: float) -> None:
        """Consume one sample ``(t, x)``; O(1) work, no allocation that persists.

        Parameters
        ----------
        t : float
            Sample time [s]; must not decrease (a repeated time is skipped).
        x : float
            Signal value; a non-finite value is skipped (counted in :attr:`skipped`).

        Raises
        ------
        ValueError
            If ``t`` is earlier than the previous sample's time.
        """
        t = float(t)
        x = float(x)
        if not (math.isfinite(t) and math.isfinite(x)):
            self.skipped += 1
            return
        n = self.samples
        if n and t <= self._t1:
            if t == self._t1:
                self.skipped += 1
                return
            raise ValueError(f"t must increase, got t={t!r} after t={self._t1!r}")
        self.samples = n + 1
        if n == 0:
            self._t1 = t
            self._x1 = self._x2 = x
            self._fine.start(t, x)
            self._coarse.start(t, x)
            return
        t1, x1 = self._t1, self._x1
        step = abs(x - x1)
        if 0.0 < step < self._quantum:
            self._quantum = step
            self._quant_h = _QUANT_COUNTS * step
        # noise estimate from second differences, block means
        if n >= 2:
            self._nb_sum += abs(x - 2.0 * x1 + self._x2)
            self._nb_n += 1
            if self._nb_n == self._noise_block:
                self._noise_means.append(self._nb_sum / self._nb_n)
                self._nb_sum = 0.0
                self._nb_n = 0
        h = self._hyst(x)

        # fine zig-zag: every reversal larger than the noise hysteresis
        fine = self._fine.step(t, x, h)
        if fine:
            self._fine_ext.append(self._fine.value)
            if fine == 1:
                self._fine_last_peak = self._fine.value
            self._fine_since_coarse += 1
            ext = self._fine_ext
            if self._fine_since_coarse >= _N_FINE and (
                max(ext) - min(ext) < self.swing_fraction * self._ref_swing
            ):
                # Several fine reversals, no coarse one, and all of them within the coarse
                # hysteresis: the oscillation is much smaller than the last cycle (a transient
                # ended). Rescale the coarse detector to them and restart it from the fine one.
                self._ref_swing = max(ext) - min(ext)
                self._coarse.copy_from(self._fine)
                self._peak = self._fine_last_peak
                self._drop_cycle(t)
                self._fine_since_coarse = 0
                # just after a trough the next upward mid-level crossing can already count
                self._armed = fine == -1 and math.isfinite(self._peak)
                if self._armed:
                    self._level = 0.5 * (self._peak + self._fine.value)
        # coarse zig-zag: only reversals of at least swing_fraction of the last cycle
        coarse = self._coarse.step(t, x, max(h, self.swing_fraction * self._ref_swing))
        if coarse:
            self._fine_since_coarse = 0
            if coarse == 1:
                self._peak = self._coarse.value
                self._peak_in_cycle = self._active
                self._armed = False
                if self._active:
                    # the cycle started on the mid-level: twice the rise is its swing so far
                    self._c_swing = 2.0 * (self._peak - self._c_ref)
            elif math.isfinite(self._peak):
                self._level = 0.5 * (self._peak + self._coarse.value)
                self._armed = True
                if x1 >= self._level and self._history:
                    self._late += 1
                    if self._overdue(t):
                        # the oscillation has shrunk (a transient ended): rescale to the swing
                        # just seen; the cycle in progress spans the lost boundaries: dropped
                        self._ref_swing = self._peak - self._coarse.value
                        self._drop_cycle(t)
                if self._active and self._peak_in_cycle:
                    # peak and trough of the cycle in progress: its swing, for `sustained`
                    self._c_swing = self._peak - self._coarse.value

        # cycle boundary: upward crossing of the mid-level of the last coarse peak and trough
        up = self._level
        if self._armed and x1 < up <= x:
            self._armed = False
            self._late = 0
            tb = t1 + (up - x1) / (x - x1) * (t - t1)
            if self._active:
                if tb > self._c_tl:
                    self._accumulate(tb, up)
                self._close(tb)
            self._open(tb, up)
            if t > tb:
                self._accumulate(t, x)
        elif self._active:
            self._accumulate(t, x)

        self._x2 = x1
        self._t1, self._x1 = t, x

    def _overdue(self, t: float) -> bool:
        """Whether a coarse trough confirmed past its mid-level means a lost boundary.

        Such a trough makes no boundary: its swing is below twice the coarse hysteresis. That
        alone is also the bump of a harmonic-rich wave, which lies on one side of the level the
        cycle began on and is followed by an on-time trough within the period. The oscillation
        has shrunk when the cycle in progress (or the time since one was dropped) has outlasted
        the last period by ``_LATE_PERIODS`` and the swing straddles the level it began on (the
        dropped swing's mid-level), or ``_N_LATE`` troughs since the last boundary were late.
        """
        start = self._c_t0 if self._active else self._idle_t0
        if t - start <= _LATE_PERIODS * self._history[-1].period:
            return False
        ref = self._c_ref if self._active else self._idle_level
        return self._peak > ref > self._coarse.value or self._late >= _N_LATE

    def _drop_cycle(self, t: float) -> None:
        """Forget the cycle in progress (it spans lost boundaries) at time ``t``."""
        self._active = False
        self._late = 0
        self._idle_t0 = t
        v = self._coarse.value
        self._idle_level = 0.5 * (self._peak + v) if math.isfinite(self._peak) else v

    def _open(self, t0: float, c: float) -> None:
        self._active = True
        self._c_swing = 0.0
        self._peak_in_cycle = False
        self._c_t0 = t0
        self._c_tl = t0
        self._c_ref = c
        self._c_max = self._c_min = c
        self._c_i1 = self._c_i2 = 0.0
        self._c_y1 = 0.0
        last = self._history[-1] if self._history else None
        self._c_that = last.period if last is not None else 0.0
        self._c_s = (0j,) * _N_MOMENTS
        # at τ = 0: y = c - ref = 0, so all products vanish
        self._c_g = (0j,) * _N_MOMENTS

    def _accumulate(self, t: float, x: float) -> None:
        """Add the segment from the last accumulated point to ``(t, x)`` (trapezoid)."""
        # the segment's left end: the previous sample, or the boundary when just opened
        dt = t - self._c_tl
        y = x - self._c_ref
        y1 = self._c_y1
        half = 0.5 * dt
        self._c_i1 += half * (y1 + y)
        self._c_i2 += half * (y1 * y1 + y * y)
        if x > self._c_max:
            self._c_max = x
        elif x < self._c_min:
            self._c_min = x
        that = self._c_that
        if that > 0.0:
            u = (t - self._c_t0) / that
            # unrolled m = 0..8 (the hot loop of the detector)
            g0 = y * cmath.exp(-1j * _TWO_PI * u)
            g1 = g0 * u
            g2 = g1 * u
            g3 = g2 * u
            g4 = g3 * u
            g5 = g4 * u
            g6 = g5 * u
            g7 = g6 * u
            g8 = g7 * u
            p0, p1, p2, p3, p4, p5, p6, p7, p8 = self._c_g
            s0, s1, s2, s3, s4, s5, s6, s7, s8 = self._c_s
            self._c_s = (
                s0 + half * (p0 + g0), s1 + half * (p1 + g1), s2 + half * (p2 + g2),
                s3 + half * (p3 + g3), s4 + half * (p4 + g4), s5 + half * (p5 + g5),
                s6 + half * (p6 + g6), s7 + half * (p7 + g7), s8 + half * (p8 + g8),
            )  # fmt: skip
            self._c_g = (g0, g1, g2, g3, g4, g5, g6, g7, g8)
        self._c_y1 = y
        self._c_tl = t

    def _close(self, tb: float) -> None:
        period = tb - self._c_t0
        mean_y = self._c_i1 / period
        var = max(self._c_i2 / period - mean_y * mean_y, 0.0)
        fund = math.nan
        that = self._c_that
        if that > 0.0:
            w = -1j * _TWO_PI * (that / period - 1.0)  # -i δ T̂
            if abs(w) <= _MAX_PHASE_MISMATCH:
                acc = 0j
                wm = 1.0 + 0j
                for m in range(_N_MOMENTS):
                    acc += wm * _INV_FACT[m] * self._c_s[m]
                    wm *= w
                fund = abs(2.0 / period * acc)
        self._history.append(
            CycleSummary(
                t_start=self._c_t0,
                period=period,
                maximum=self._c_max,
                minimum=self._c_min,
                mean=self._c_ref + mean_y,
                variance=var,
                fundamental=fund,
            )
        )
        self.total_cycles += 1
        self._active = False
        # the next boundary is timed on the band of the cycle just completed
        self._ref_swing = self._c_max - self._c_min

    # ------------------------------------------------------------------ queries
    @property
    def history(self) -> tuple[CycleSummary, ...]:
        """The most recent completed cycles (at most ``max(cycles, early_cycles)``)."""
        return tuple(self._history)

    def _stale(self, period: float) -> bool:
        """Whether the cycle in progress (or the silence since the last boundary) is too long."""
        if not self._history:
            return True
        last = self._history[-1]
        since = self._t1 - (self._c_t0 if self._active else last.t_start + last.period)
        return since > self.stale_factor * period

    def _min_amp(self, mean: float) -> float:
        return max(self.min_amplitude, self.min_relative_amplitude * abs(mean))

    @property
    def sustained(self) -> bool:
        """Cheap early flag: recent cycles agree and the oscillation goes on; O(early_cycles).

        True when the last ``early_cycles`` completed cycles, or the last ``early_cycles - 1``
        completed cycles together with the swing already seen in the cycle in progress (twice
        its rise from the mid-level once its peak is confirmed, peak minus trough once its
        trough is), agree in amplitude (and the complete ones in period) within
        ``early_tolerance``, are above the minimum amplitude, and the cycle in progress is
        not stale; once three cycles are known, their amplitude must also not have changed by
        more than a factor ``exp(early_tolerance)`` over the last two cycles (so a decay
        faster than about 5 %/cycle stops counting as sustained at the third cycle).
        """
        k = self.early_cycles
        hist = self._history
        if len(hist) < k - 1 or not hist:
            return False
        recent = list(hist)[-k:]
        full = len(recent) == k and self._agree(recent, [])
        partial = self._active and self._c_swing > 0.0 and self._agree(
            recent[-(k - 1) :], [0.5 * self._c_swing]
        )
        if not (full or partial):
            return False
        if len(hist) >= 3:
            # three cycles seen: a clear decay (or growth) is a transient, not a sustained cycle
            a1, a3 = hist[-3].amplitude, hist[-1].amplitude
            if a1 > 0.0 and a3 > 0.0 and abs(math.log(a3 / a1)) > self.early_tolerance:
                return False
        p_mean = sum(c.period for c in recent[-(k - 1) :]) / (k - 1)
        return not self._stale(p_mean)

    def _agree(self, cyc: list[CycleSummary], extra_amps: list[float]) -> bool:
        amps = [c.amplitude for c in cyc] + extra_amps
        a_mean = sum(amps) / len(amps)
        if min(amps) < self._min_amp(cyc[-1].mean):
            return False
        if (max(amps) - min(amps)) > self.early_tolerance * a_mean:
            return False
        if len(cyc) >= 2:
            pers = [c.period for c in cyc]
            if (max(pers) - min(pers)) > self.early_tolerance * sum(pers) / len(pers):
                return False
        return True

    def result(self) -> LimitCycleMeasurement:
        """Measurement over the last ``cycles`` completed cycles; O(cycles)."""
        cyc = list(self._history)[-self.cycles :]
        n = len(cyc)
        nan = math.nan
        if n == 0:
            return LimitCycleMeasurement(
                detected=False, amplitude=nan, peak_to_peak=nan, mean=nan, period=nan,
                omega=nan, period_std=nan, omega_std=nan, cycles=0, harmonic_ratio=nan,
                amplitude_std=nan, growth_per_cycle=nan, reason="no complete cycle",
            )  # fmt: skip
        amps = np.array([c.amplitude for c in cyc])
        pers = np.array([c.period for c in cyc])
        total = float(pers.sum())
        mean = float(sum(c.mean * c.period for c in cyc) / total)
        period = total / n
        amplitude = float(amps.mean())
        omegas = _TWO_PI / pers
        ddof_ok = n >= 2
        period_std = _sample_std(pers) if ddof_ok else nan
        omega_std = _sample_std(omegas) if ddof_ok else nan
        amplitude_std = _sample_std(amps) if ddof_ok else nan
        if ddof_ok and np.all(amps > 0.0):
            idx = np.arange(n, dtype=np.float64)
            growth = float(np.polyfit(idx, np.log(amps), 1)[0])
        else:
            growth = nan
        num = den = 0.0
        for c in cyc:
            if math.isfinite(c.fundamental) and c.fundamental > 0.0:
                f2 = c.fundamental * c.fundamental
                num += max(2.0 * c.variance - f2, 0.0) * c.period
                den += f2 * c.period
        harmonic = math.sqrt(num / den) if den > 0.0 else nan

        reason = ""
        if n < self.cycles:
            reason = f"only {n} of {self.cycles} cycles"
        elif float(amps.min()) < self._min_amp(mean):
            reason = f"amplitude {amps.min():.3g} below minimum {self._min_amp(mean):.3g}"
        elif float(amps.max() - amps.min()) > self.amplitude_tolerance * amplitude:
            reason = f"amplitude spread {(amps.max() - amps.min()) / amplitude:.3g} too large"
        elif float(pers.max() - pers.min()) > self.period_tolerance * period:
            reason = f"period spread {(pers.max() - pers.min()) / period:.3g} too large"
        elif not abs(growth) <= self.growth_tolerance:
            reason = f"amplitude {'decays' if growth < 0 else 'grows'} {abs(growth):.3g}/cycle"
        elif self._stale(period):
            reason = "oscillation stopped (no cycle boundary for > stale_factor periods)"
        return LimitCycleMeasurement(
            detected=reason == "",
            amplitude=amplitude,
            peak_to_peak=2.0 * amplitude,
            mean=mean,
            period=period,
            omega=_TWO_PI / period,
            period_std=period_std,
            omega_std=omega_std,
            cycles=n,
            harmonic_ratio=harmonic,
            amplitude_std=amplitude_std,
            growth_per_cycle=growth,
            reason=reason,
        )

    def update_many(self, t: Iterable[float], x: Iterable[float]) -> None:
        """Feed samples in order; the same as calling :meth:`update` for each pair."""
        for tk, xk in zip(t, x, strict=True):
            self.update(tk, xk)


def measure_limit_cycle(t: ArrayLike, x: ArrayLike, **config: Any) -> LimitCycleMeasurement:
    """Measure the limit cycle of a recorded signal (batch form of :class:`LimitCycleDetector`).

    Feeds the samples one by one into a fresh detector, so the result equals what the
    incremental detector reports after the same samples, exactly.

    Parameters
    ----------
    t, x : array_like
        Sample times [s] (non-decreasing, uniform or not) and values, same length.
    **config
        Keyword configuration of :class:`LimitCycleDetector`.

    Returns
    -------
    LimitCycleMeasurement

    Raises
    ------
    ValueError
        If ``t`` and ``x`` differ in length or are not 1-D, on a bad configuration value, or
        if time decreases.
    """
    ta = np.asarray(t, dtype=np.float64)
    xa = np.asarray(x, dtype=np.float64)
    if ta.ndim != 1 or xa.ndim != 1 or ta.shape != xa.shape:
        raise ValueError(
            f"t and x must be 1-D of equal length, got t.shape={ta.shape}, x.shape={xa.shape}"
        )
    det = LimitCycleDetector(**config)
    det.update_many(ta.tolist(), xa.tolist())
    return det.result()
