"""Hunting or commanded motion: a streaming classifier of the cycles the detector finds.

:class:`~lc_monitor.measure.LimitCycleDetector` finds *any* sustained periodic motion. A joint
doing repetitive work (a commanded sinusoid, a back-and-forth trajectory) is periodic too, and
is not a fault. This module looks for the signature of friction hunting in each cycle:

* **Stick phases.** Under PID a friction limit cycle sticks for a large part of each period:
  the velocity is zero (or a creep far below the slip speed) while the integrator winds up,
  then the joint slips to the other side and sticks again. A smoothly commanded motion has zero
  velocity only at its turning points: a sinusoid spends ``(2/π) asin(ε)`` of its period
  below ``ε`` times its peak speed (1.6 % for ``ε = 0.025``).
* **A constant reference.** When the reference (setpoint) is known, an oscillation of the
  position around a constant reference is a limit cycle of the loop whatever its shape, and a
  position that follows a moving reference is commanded.

The method, cycle by cycle, in sync with the detector's cycles (:meth:`HuntingClassifier.end_cycle`
takes the detector's :class:`~lc_monitor.measure.CycleSummary` when it completes one):

1. **Bins.** Samples are accumulated into bins of ``S`` consecutive samples: count, mean time,
   mean position and the centred second moments of ``(t, x)`` (and of ``(t, v)`` for a
   velocity from ``joint_states``), plus the range of the reference held at each sample. ``S``
   is chosen at each cycle start so the next cycle of the same length has about
   :data:`TARGET_BINS` bins (at least :data:`MIN_SAMPLES_PER_BIN` samples each); when a cycle is
   longer and the bins reach :data:`MAX_BINS`, neighbours are merged in pairs (exact, by the
   parallel-axis rule) and ``S`` doubles. So memory is fixed and the work is O(1) amortised per
   sample; the per-cycle work, O(:data:`MAX_BINS`), is done once per cycle.
2. **Velocity.** Per bin, from ``joint_states`` (its bin mean) when every sample of the cycle has
   one and it is consistent with the positions (the cycle's path length ``∫|v| dt`` within a
   factor ``velocity_tolerance`` of the bin means' ``Σ|Δx̄|``: a driver that fills the field
   with zeros, or reports another unit, is ignored); otherwise the central difference of the
   neighbouring bins' mean positions over their mean times. Averaging over whole bins is what
   keeps quantization (a flat stick phase reads exactly zero; a slow motion crossing encoder
   counts reads its mean speed) and white noise (``σ/√S``) from creating motion; the window, two
   bins (about 1/64 of the period), scales with the cycle: a 30 s cycle is smoothed over
   0.47 s, a 1 s cycle at 200 Hz over its 2 ``MIN_SAMPLES_PER_BIN`` = 8 samples (40 ms).
3. **Noise floor.** The position noise ``σ_x`` is the median over the cycle's bins of the
   residual variance of a straight-line fit inside each bin (flat stick phases read the noise
   exactly; a moving bin adds its curvature, about ``1e-4 A`` for 100 bins per cycle), and the
   velocity noise of each bin follows from it (``σ_x √(1/n_- + 1/n_+) / (t̄_+ - t̄_-)``); for a
   ``joint_states`` velocity the same from the residual of ``v`` in each bin.
4. **Dwell.** A bin dwells when ``|v| < max(dwell_speed · v_peak, speed_noise_factor · σ_v)``,
   ``v_peak`` the cycle's largest bin speed. The evidence: ``dwell_fraction`` (the time in
   dwelling bins over the cycle's time), ``dwell_count`` (dwell phases, runs of dwelling bins
   that last at least ``min_dwell`` of the period: the stick phases, each followed by a slip;
   a run across the cycle's end joins the one at its start), ``longest_dwell`` (fraction of the
   period) and ``noise_ratio`` (``speed_noise_factor · σ_v / v_peak``, how well the speed is
   resolved).
5. **Verdict** (:class:`CycleVerdict`), in this order: with a reference held over the whole cycle,
   ``hunting`` when it moved by at most ``reference_tolerance`` of the cycle's peak-to-peak,
   else ``commanded``. Without one: ``unknown`` when the cycle has fewer than
   :data:`MIN_CYCLE_BINS` bins or ``noise_ratio > max_noise_ratio``; ``hunting`` when
   ``dwell_fraction >= hunting_dwell`` and ``dwell_count >= 1``; ``commanded`` when
   ``dwell_fraction < commanded_dwell``; else ``unknown``.

Defaults and why, from the cycles of ``test/test_hunting.py`` (its rate test prints the
extremes): the shipped hunting loops and a seeded family of PID gains around them, sampled at
200 Hz to 1 kHz and on a jittered wall clock, noise up to 1e-4 rad and quantization to 1e-4 rad
or 2^-16 rev, with and without velocity; commanded sinusoids, sums of sinusoids, trapezoidal and
minimum-jerk back-and-forth cycles of 0.01-1 rad and 1-30 s through the same sensors:

* ``dwell_speed = 0.025``: the friction models' stick phases creep far below it (LuGre's
  presliding at about 1e-3 of the peak slip speed, the paper model's below 1e-2), while a
  sinusoid is below 2.5 % of its peak speed for 1.6 % of its period and minimum-jerk
  back-and-forth, whose speed rises with the square of time from each end, for 7-8 %.
* ``hunting_dwell = 0.3``, ``commanded_dwell = 0.2``: steady hunting cycles dwelled 72-78 %
  (shipped loops) and 48-95 % (gain family) of their period; commanded cycles whose speed is
  resolved at most 12 % (sinusoids, sums, trapezoids) and 21 % (minimum-jerk with pauses of up
  to 2 % of the period at each end). Between the two, ``unknown``.
* ``min_dwell = 0.05``: the longest stick phase of a steady hunting cycle lasted 25-58 % of the
  period (some cycles stick three to five times, for less each); a commanded turning point
  stayed below the dwell speed for at most 6 % (10 % for minimum-jerk with pauses). The count
  is evidence that the dwell is one phase, not scattered bins; the dwell fraction decides.
* ``speed_noise_factor = 3`` (a still bin reads below 3 σ 99.7 % of the time) and
  ``max_noise_ratio = 0.2``: beyond it noise alone makes a small sinusoid dwell 20-30 % of its
  period (26 % at a noise ratio of 0.3), too close to ``hunting_dwell``.
* ``reference_tolerance = 0.1``: a reference moving by less than a tenth of the oscillation did
  not command it; ``velocity_tolerance = 2``: a gross disagreement only (zeros, degrees).

The dwell fraction reads one to two bins low at each sharp stick-slip transition (the central
difference; about 3 % of the period for four transitions) and is otherwise the one of the true
velocity (test: against the simulator's own, within 0.05).

What cannot be told apart without the reference: a commanded motion that *dwells* (pick and
place: move, wait, move back, wait; a trajectory that pauses at its ends) has stick phases and
slips exactly like hunting, and a trapezoidal move even starts and stops as abruptly as a slip.
Without a reference such a cycle is classified ``hunting``; with its reference it is
``commanded`` (the reference moves with it). Conversely a limit cycle without stick phases (a
smooth oscillation from backlash, saturation or a creeping friction), or with short ones, is
``commanded`` or ``unknown`` without the reference and ``hunting`` with a constant one: slow,
heavily damped tunings (unit mass, p about 1, d about 9-12) settle into large friction cycles
that stick for only 17-31 % of the period, like a commanded motion pausing at its ends.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from friction_plant.models import check_finite
from lc_monitor.measure import CycleSummary, LimitCycleDetector, LimitCycleMeasurement

__all__ = [
    "HUNTING_DEFAULTS",
    "HUNTING_KEYS",
    "CycleVerdict",
    "HuntingClassifier",
    "StreamClassification",
    "Verdict",
    "classify_stream",
    "hunting_settings",
]

Verdict = Literal["hunting", "commanded", "unknown"]

#: Bins a cycle of the same length as the last one is cut into.
TARGET_BINS = 128
#: Bins held at most (the current cycle's); reaching it merges neighbours in pairs.
MAX_BINS = 512
#: Smallest bin (samples): the residual variance of a line needs 3, the noise averages over 4.
MIN_SAMPLES_PER_BIN = 4
#: Fewer bins than this in a cycle: its shape is not resolved (``unknown``).
MIN_CYCLE_BINS = 16
#: Classified cycles kept in :attr:`HuntingClassifier.history`.
HISTORY = 8

#: Default settings (see the module docstring for why).
HUNTING_DEFAULTS: dict[str, float] = {
    "dwell_speed": 0.025,
    "speed_noise_factor": 3.0,
    "max_noise_ratio": 0.2,
    "hunting_dwell": 0.3,
    "commanded_dwell": 0.2,
    "min_dwell": 0.05,
    "reference_tolerance": 0.1,
    "velocity_tolerance": 2.0,
}
#: Settings :class:`HuntingClassifier` takes.
HUNTING_KEYS: tuple[str, ...] = tuple(HUNTING_DEFAULTS)
_FRACTIONS = ("dwell_speed", "max_noise_ratio", "hunting_dwell", "commanded_dwell", "min_dwell")


def _validated(settings: Mapping[str, float]) -> dict[str, float]:
    """Full, checked settings (defaults filled in); ValueError naming the key and the value."""
    out = dict(HUNTING_DEFAULTS)
    for key, val in settings.items():
        if key not in HUNTING_DEFAULTS:
            raise ValueError(f"unknown hunting setting {key!r} (known: {', '.join(HUNTING_KEYS)})")
        out[key] = check_finite(key, val)
    for key in _FRACTIONS:
        if not 0.0 < out[key] < 1.0:
            raise ValueError(f"{key} must be in (0, 1), got {key}={out[key]!r}")
    if out["speed_noise_factor"] < 0.0:
        raise ValueError("speed_noise_factor must be >= 0, got "
                         f"speed_noise_factor={out['speed_noise_factor']!r}")
    if not out["reference_tolerance"] > 0.0:
        raise ValueError("reference_tolerance must be > 0, got "
                         f"reference_tolerance={out['reference_tolerance']!r}")
    if not out["velocity_tolerance"] > 1.0:
        raise ValueError("velocity_tolerance must be > 1, got "
                         f"velocity_tolerance={out['velocity_tolerance']!r}")
    if out["commanded_dwell"] > out["hunting_dwell"]:
        raise ValueError("commanded_dwell must be <= hunting_dwell, got "
                         f"commanded_dwell={out['commanded_dwell']!r}, "
                         f"hunting_dwell={out['hunting_dwell']!r}")
    return out


def hunting_settings(params: Mapping[str, Any]) -> dict[str, float]:
    """Classifier keyword arguments from a monitor section's ``hunting.<name>`` (or bare) keys.

    Parameters
    ----------
    params : mapping
        Flat parameter names (``hunting.dwell_speed``) or bare names (``dwell_speed``); other
        keys are skipped, an unknown ``hunting.<name>`` is an error.

    Returns
    -------
    dict
        ``{name: float}`` for :class:`HuntingClassifier`, checked.

    Raises
    ------
    ValueError
        Naming the key and the value: an unknown ``hunting.*`` key, a non-number, a value out of
        its range, ``commanded_dwell > hunting_dwell``.

    Examples
    --------
    >>> hunting_settings({"hunting.hunting_dwell": 0.4, "joint_name": "j"})
    {'hunting_dwell': 0.4}
    >>> hunting_settings({"hunting.dwell_speed": 1.5})
    Traceback (most recent call last):
    ...
    ValueError: hunting.dwell_speed must be in (0, 1), got hunting.dwell_speed=1.5
    """
    out: dict[str, float] = {}
    names: dict[str, str] = {}
    for key, val in params.items():
        key = str(key)
        leaf = key[len("hunting."):] if key.startswith("hunting.") else key
        if leaf not in HUNTING_DEFAULTS:
            if key.startswith("hunting."):
                raise ValueError(f"unknown key {key!r} (known: hunting."
                                 f"{', hunting.'.join(HUNTING_KEYS)})")
            continue
        out[leaf] = check_finite(key, val)
        names[leaf] = key
    try:
        _validated(out)
    except ValueError as err:
        text = str(err)
        for leaf, key in names.items():  # name the keys as the caller spelled them
            text = text.replace(f"{leaf}=", f"{key}=").replace(f"{leaf} must", f"{key} must")
        raise ValueError(text) from None
    return out


@dataclass(frozen=True)
class CycleVerdict:
    """The classification of one detector cycle and its evidence (all numbers, SI units)."""

    t_start: float
    """Start of the cycle [s] (the detector's boundary)."""
    period: float
    """Its length [s]."""
    verdict: Verdict
    reason: str
    """One line: what decided the verdict."""
    dwell_fraction: float
    """Time dwelling (``|v|`` below the dwell threshold) over the cycle's time."""
    dwell_count: int
    """Dwell phases of at least ``min_dwell`` of the period (stick phases)."""
    longest_dwell: float
    """The longest dwell phase as a fraction of the period."""
    peak_speed: float
    """Largest bin speed of the cycle [unit/s]."""
    speed_threshold: float
    """The dwell threshold from the peak speed (without the noise floor) [unit/s]."""
    noise_ratio: float
    """``speed_noise_factor * σ_v / peak_speed`` (median over the bins): speed resolution."""
    velocity_source: Literal["joint_states", "position"]
    """Where the velocity came from."""
    reference_motion: float
    """Range of the reference over the cycle / the cycle's peak-to-peak (NaN: not known)."""
    bins: int
    """Bins the cycle was cut into."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (NaN becomes None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


class HuntingClassifier:
    """Streaming hunting/commanded classifier of detector cycles; see the module docstring.

    Feed every sample the detector takes with :meth:`update`, the reference when one is known
    with :meth:`on_reference`, and call :meth:`end_cycle` with each cycle the detector
    completes (right after the sample that completed it). O(1) amortised work per sample,
    fixed memory.

    Parameters
    ----------
    dwell_speed : float
        Dwell threshold as a fraction of the cycle's peak speed, in (0, 1), default 0.025.
    speed_noise_factor : float
        Dwell threshold floor in velocity noise standard deviations (>= 0), default 3.
    max_noise_ratio : float
        Largest ``speed_noise_factor * σ_v / v_peak`` a dwell verdict is given at, default 0.2.
    hunting_dwell : float
        Dwell fraction from which a cycle with a stick phase is hunting, default 0.3.
    commanded_dwell : float
        Dwell fraction below which a cycle is commanded motion, default 0.2.
    min_dwell : float
        Shortest dwell phase that counts as a stick phase, fraction of the period, default 0.05.
    reference_tolerance : float
        Largest reference range (fraction of the cycle's peak-to-peak) that is constant, 0.1.
    velocity_tolerance : float
        Largest factor between the ``joint_states`` velocity's and the positions' path length
        for that velocity to be used (> 1), default 2.

    Raises
    ------
    ValueError
        On a bad setting (naming it and its value); from :meth:`update` when time goes back.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0.0, 40.0, 0.005)
    >>> x = 0.3 * np.sin(2 * np.pi * t / 5.0)          # a commanded sinusoid
    >>> clf = HuntingClassifier()
    >>> det = LimitCycleDetector()
    >>> for tk, xk in zip(t, x):
    ...     det.update(tk, xk)
    ...     clf.update(tk, xk)
    ...     if det.total_cycles > len(clf.history):
    ...         v = clf.end_cycle(det.history[-1])
    >>> v.verdict, round(v.dwell_fraction, 3)
    ('commanded', 0.016)
    """

    def __init__(self, **settings: float) -> None:
        s = _validated(settings)
        self.settings = s
        self.dwell_speed = s["dwell_speed"]
        self.speed_noise_factor = s["speed_noise_factor"]
        self.max_noise_ratio = s["max_noise_ratio"]
        self.hunting_dwell = s["hunting_dwell"]
        self.commanded_dwell = s["commanded_dwell"]
        self.min_dwell = s["min_dwell"]
        self.reference_tolerance = s["reference_tolerance"]
        self.velocity_tolerance = s["velocity_tolerance"]
        # Fixed-size containers: the bins (at most MAX_BINS, as parallel lists) and the history.
        self._history: deque[CycleVerdict] = deque(maxlen=HISTORY)
        self._bins: list[list[float]] = [[] for _ in range(_NFIELDS)]
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything (settings kept)."""
        self._history.clear()
        for col in self._bins:
            col.clear()
        self.samples = 0
        """Samples consumed (finite, strictly increasing time)."""
        self.skipped = 0
        """Samples ignored (non-finite time or position, repeated time)."""
        self.total_cycles = 0
        """Cycles classified since the start."""
        self._t_last = -math.inf
        self._spb = MIN_SAMPLES_PER_BIN  # samples per bin
        self._ref = math.nan             # the reference held (NaN: none received)
        self._ref_t = -math.inf
        self._open_bin()

    def _open_bin(self) -> None:
        self._n = 0
        self._t0 = self._x0 = 0.0
        self._st = self._sx = self._stt = self._stx = self._sxx = 0.0
        self._nv = 0
        self._sv = self._stv = self._svv = 0.0
        self._r_lo = math.inf
        self._r_hi = -math.inf

    @property
    def history(self) -> tuple[CycleVerdict, ...]:
        """The most recent classified cycles (at most :data:`HISTORY`), oldest first."""
        return tuple(self._history)

    @property
    def verdict(self) -> CycleVerdict | None:
        """The last classified cycle (None before the first)."""
        return self._history[-1] if self._history else None

    @property
    def bins_held(self) -> int:
        """Bins held now (never more than :data:`MAX_BINS`)."""
        return len(self._bins[0])

    # ------------------------------------------------------------------ per sample
    def on_reference(self, t: float, value: float) -> None:
        """Hold a new reference value (setpoint) from now on; ``t`` [s] is its stamp.

        The reference applies to the position samples that come after it (sample-and-hold, as
        a controller holds its last setpoint), so a reference published only when it changes
        works as well as one published with every sample. A non-finite value forgets the
        reference (it is unknown again).

        Raises
        ------
        ValueError
            If ``t`` is earlier than the previous reference's stamp.
        """
        t = float(t)
        if t < self._ref_t:
            raise ValueError(f"reference time must not go back, got t={t!r} after "
                             f"t={self._ref_t!r}")
        self._ref_t = t
        value = float(value)
        self._ref = value if math.isfinite(value) else math.nan

    def update(self, t: float, x: float, v: float = math.nan) -> None:
        """Consume one sample: time [s], position, and velocity (NaN when there is none).

        Raises
        ------
        ValueError
            If ``t`` is earlier than the previous sample's time (a repeated time is skipped).
        """
        t = float(t)
        x = float(x)
        if not (math.isfinite(t) and math.isfinite(x)):
            self.skipped += 1
            return
        if t <= self._t_last:
            if t == self._t_last:
                self.skipped += 1
                return
            raise ValueError(f"t must increase, got t={t!r} after t={self._t_last!r}")
        self._t_last = t
        self.samples += 1
        n = self._n
        if n == 0:
            self._t0, self._x0 = t, x
        dt = t - self._t0
        dx = x - self._x0
        self._st += dt
        self._sx += dx
        self._stt += dt * dt
        self._stx += dt * dx
        self._sxx += dx * dx
        v = float(v)
        if math.isfinite(v):
            self._nv += 1
            self._sv += v
            self._stv += dt * v
            self._svv += v * v
        r = self._ref
        if r == r:  # not NaN
            if r < self._r_lo:
                self._r_lo = r
            if r > self._r_hi:
                self._r_hi = r
        else:
            self._r_lo, self._r_hi = math.nan, math.nan  # a sample without a reference
        self._n = n = n + 1
        if n >= self._spb:
            self._close_bin()

    def _close_bin(self) -> None:
        """Turn the open bin's raw sums into a stored bin (centred moments)."""
        n = self._n
        st, sx = self._st, self._sx
        tm, xm = st / n, sx / n
        row = [
            float(n), self._t0 + tm, self._x0 + xm,
            self._stt - st * tm, self._stx - st * xm, self._sxx - sx * xm,
            float(self._nv), math.nan, 0.0, 0.0,
            self._r_lo if self._r_lo <= self._r_hi else math.nan,
            self._r_hi if self._r_lo <= self._r_hi else math.nan,
        ]
        if self._nv == n:
            vm = self._sv / n
            row[_VM] = vm
            row[_CTV] = self._stv - st * vm
            row[_CVV] = self._svv - self._sv * vm
        for col, val in zip(self._bins, row, strict=True):
            col.append(val)
        self._open_bin()
        if len(self._bins[0]) >= MAX_BINS:
            self._merge_pairs()

    def _merge_pairs(self) -> None:
        """Merge neighbouring bins in pairs (exact moments) and double the bin size."""
        cols = self._bins
        m = len(cols[0])
        merged: list[list[float]] = [[] for _ in range(_NFIELDS)]
        for i in range(0, m - 1, 2):
            row = _merge([c[i] for c in cols], [c[i + 1] for c in cols])
            for col, val in zip(merged, row, strict=True):
                col.append(val)
        if m % 2:
            for col, c in zip(merged, cols, strict=True):
                col.append(c[-1])
        for col, new in zip(cols, merged, strict=True):
            col[:] = new
        self._spb *= 2

    # ------------------------------------------------------------------ per cycle
    def end_cycle(self, cycle: CycleSummary) -> CycleVerdict:
        """Classify the cycle the detector just completed; O(:data:`MAX_BINS`).

        Parameters
        ----------
        cycle : CycleSummary
            The detector's completed cycle (``history[-1]``), right after the sample that
            completed it.

        Returns
        -------
        CycleVerdict
            Also appended to :attr:`history`.
        """
        if self._n:
            self._close_bin()
        t0, t1 = cycle.t_start, cycle.t_start + cycle.period
        cols = self._bins
        tm = cols[_TM]
        m = len(tm)
        lo = 0
        while lo < m and tm[lo] < t0:
            lo += 1
        hi = lo
        while hi < m and tm[hi] < t1:
            hi += 1
        verdict = self._classify(cycle, lo, hi)
        self._history.append(verdict)
        self.total_cycles += 1
        # Keep the cycle's last bin (the next cycle's left neighbour) and what came after it.
        keep = max(hi - 1, 0)
        samples = sum(cols[_N][lo:hi])
        for col in cols:
            del col[:keep]
        self._spb = max(MIN_SAMPLES_PER_BIN, round(samples / TARGET_BINS))
        return verdict

    def _classify(self, cycle: CycleSummary, lo: int, hi: int) -> CycleVerdict:
        cols = self._bins
        nb = hi - lo
        pp = cycle.maximum - cycle.minimum
        nan = math.nan

        def result(verdict: Verdict, reason: str, **kw: Any) -> CycleVerdict:
            base: dict[str, Any] = dict(
                dwell_fraction=nan, dwell_count=0, longest_dwell=nan, peak_speed=nan,
                speed_threshold=nan, noise_ratio=nan, velocity_source="position",
                reference_motion=ref_motion, bins=nb)
            base.update(kw)
            return CycleVerdict(t_start=cycle.t_start, period=cycle.period, verdict=verdict,
                                reason=reason, **base)

        # the reference over the cycle (known only if held at every sample of it)
        r_lo, r_hi = cols[_RLO][lo:hi], cols[_RHI][lo:hi]
        ref_motion = nan
        if nb and pp > 0.0 and all(r == r for r in r_lo):
            ref_motion = (max(r_hi) - min(r_lo)) / pp
        if nb < 3 or (nb < MIN_CYCLE_BINS and ref_motion != ref_motion):
            # too short to estimate anything (also keeps the per-cycle cost of a stream of tiny
            # "cycles", e.g. encoder flicker, at a few list operations)
            if ref_motion == ref_motion:
                return self._by_reference(result, ref_motion)
            return result("unknown", f"cycle resolved in {nb} bins only")
        n = np.asarray(cols[_N][lo:hi])
        tmf = np.asarray(cols[_TM])
        xmf = np.asarray(cols[_XM])
        # neighbours for the central differences (the bins around the cycle when held)
        idx = np.arange(lo, hi)
        left = np.maximum(idx - 1, 0)
        right = np.minimum(idx + 1, len(tmf) - 1)
        d = 0.5 * (tmf[np.minimum(idx + 1, hi - 1)] - tmf[np.maximum(idx - 1, lo)])
        d[0] *= 2.0  # one-sided at the cycle's ends: a full spacing
        d[-1] *= 2.0
        nf = np.asarray(cols[_N])
        sig_x = math.sqrt(_residual_variance(np.asarray(cols[_CTT][lo:hi]),
                                             np.asarray(cols[_CTX][lo:hi]),
                                             np.asarray(cols[_CXX][lo:hi]), n))
        # Central difference over the two neighbours: smooth, and zero only where the motion
        # is (a one-sided difference would also call the bins next to a turning point still,
        # doubling a sinusoid's dwell). A stick-slip transition loses about one bin to it.
        span = tmf[right] - tmf[left]
        v = (xmf[right] - xmf[left]) / span
        sig_v = sig_x * np.sqrt(1.0 / nf[left] + 1.0 / nf[right]) / span
        # the joint_states velocity, when every sample has one and it agrees with the positions
        source: Literal["joint_states", "position"] = "position"
        nv = np.asarray(cols[_NV][lo:hi])
        if np.all(nv == n):
            v_js = np.asarray(cols[_VM][lo:hi])
            path_js = float(np.sum(np.abs(v_js) * d))
            path_x = float(np.sum(np.abs(np.diff(xmf[lo:hi]))))
            tol = self.velocity_tolerance
            if path_x > 0.0 and path_js > 0.0 and 1.0 / tol <= path_js / path_x <= tol:
                var_v = _residual_variance(np.asarray(cols[_CTT][lo:hi]),
                                           np.asarray(cols[_CTV][lo:hi]),
                                           np.asarray(cols[_CVV][lo:hi]), n)
                v, sig_v, source = v_js, math.sqrt(var_v) / np.sqrt(n), "joint_states"
        speed = np.abs(v)
        peak = float(speed.max())
        thr_peak = self.dwell_speed * peak
        floor = self.speed_noise_factor * sig_v
        noise_ratio = float(np.median(floor)) / peak if peak > 0.0 else math.inf
        dwell = speed < np.maximum(thr_peak, floor)
        total = float(d.sum())
        frac = float(d[dwell].sum()) / total
        runs = _runs(dwell, d)
        long_runs = [r for r in runs if r >= self.min_dwell * total]
        longest = max(runs, default=0.0) / total
        evidence = dict(dwell_fraction=frac, dwell_count=len(long_runs), longest_dwell=longest,
                        peak_speed=peak, speed_threshold=thr_peak, noise_ratio=noise_ratio,
                        velocity_source=source)
        pct = f"dwell {100 * frac:.0f}% of the period"
        if ref_motion == ref_motion:
            return self._by_reference(result, ref_motion, **evidence)
        if nb < MIN_CYCLE_BINS:
            return result("unknown", f"cycle resolved in {nb} bins only", **evidence)
        if not noise_ratio <= self.max_noise_ratio:
            return result("unknown", f"speed not resolved: noise floor {100 * noise_ratio:.0f}% "
                          f"of the peak speed, {pct}", **evidence)
        if frac >= self.hunting_dwell and long_runs:
            return result("hunting", f"stick-slip: {len(long_runs)} stick phase"
                          f"{'' if len(long_runs) == 1 else 's'} per cycle, {pct}", **evidence)
        if frac < self.commanded_dwell:
            return result("commanded", pct, **evidence)
        if not long_runs:
            return result("unknown", f"no stick phase, {pct}", **evidence)
        return result("unknown", f"{pct}, between commanded_dwell {self.commanded_dwell:g} and "
                      f"hunting_dwell {self.hunting_dwell:g}", **evidence)

    def _by_reference(self, result: Any, ref_motion: float, **evidence: Any) -> CycleVerdict:
        pct = f"{100 * ref_motion:.0f}%"
        if ref_motion <= self.reference_tolerance:
            return result("hunting", f"oscillation around a constant reference: it moves {pct} "
                          "of the cycle's peak-to-peak", **evidence)
        return result("commanded", f"follows the reference: it moves {pct} of the cycle's "
                      "peak-to-peak", **evidence)


# bin fields (parallel lists)
_N, _TM, _XM, _CTT, _CTX, _CXX, _NV, _VM, _CTV, _CVV, _RLO, _RHI = range(12)
_NFIELDS = 12


def _merge(a: list[float], b: list[float]) -> list[float]:
    """Two neighbouring bins as one: pooled means and centred moments (parallel-axis rule)."""
    na, nb = a[_N], b[_N]
    n = na + nb
    w = na * nb / n
    dt = b[_TM] - a[_TM]
    dx = b[_XM] - a[_XM]
    out = [
        n, a[_TM] + dt * nb / n, a[_XM] + dx * nb / n,
        a[_CTT] + b[_CTT] + w * dt * dt, a[_CTX] + b[_CTX] + w * dt * dx,
        a[_CXX] + b[_CXX] + w * dx * dx,
        a[_NV] + b[_NV], math.nan, 0.0, 0.0,
        min(a[_RLO], b[_RLO]) if a[_RLO] == a[_RLO] and b[_RLO] == b[_RLO] else math.nan,
        max(a[_RHI], b[_RHI]) if a[_RHI] == a[_RHI] and b[_RHI] == b[_RHI] else math.nan,
    ]
    if a[_NV] == na and b[_NV] == nb:
        dv = b[_VM] - a[_VM]
        out[_VM] = a[_VM] + dv * nb / n
        out[_CTV] = a[_CTV] + b[_CTV] + w * dt * dv
        out[_CVV] = a[_CVV] + b[_CVV] + w * dv * dv
    return out


def _residual_variance(ctt: Any, cty: Any, cyy: Any, n: Any) -> float:
    """Median over bins of the residual variance of a line fit ``y(t)`` inside each bin."""
    ok = (n >= 3) & (ctt > 0.0)
    if not np.any(ok):
        return 0.0
    res = (cyy[ok] - cty[ok] ** 2 / ctt[ok]) / (n[ok] - 2.0)
    return max(float(np.median(res)), 0.0)


def _runs(flags: Any, d: Any) -> list[float]:
    """Durations of the runs of True in ``flags`` (weights ``d``); a run across the end joins
    the one at the start (the cycle is periodic)."""
    runs: list[float] = []
    cur = 0.0
    inside = False
    for f, w in zip(flags.tolist(), d.tolist(), strict=True):
        if f:
            cur += w
            inside = True
        elif inside:
            runs.append(cur)
            cur, inside = 0.0, False
    if inside:
        if flags[0] and runs:
            runs[0] += cur
        else:
            runs.append(cur)
    return runs


@dataclass(frozen=True)
class StreamClassification:
    """What :func:`classify_stream` found: the detector's result and the classified cycles."""

    measurement: LimitCycleMeasurement
    sustained: bool
    """The detector's early flag at the end of the stream."""
    verdict: CycleVerdict | None
    """The last classified cycle."""
    cycles: tuple[CycleVerdict, ...]
    """The last :data:`HISTORY` classified cycles."""
    total_cycles: int


def classify_stream(t: ArrayLike, x: ArrayLike, v: ArrayLike | None = None, *,
                    reference: ArrayLike | None = None,
                    detector: Mapping[str, Any] | None = None,
                    **settings: float) -> StreamClassification:
    """Run a detector and a classifier over a recorded stream (what the monitor core does).

    Parameters
    ----------
    t, x : array_like
        Sample times [s] (increasing) and positions, same length.
    v : array_like or None
        Velocities (``joint_states``), NaN where missing; None: none at all.
    reference : array_like or None
        The reference held at each sample (fed before the sample), or None when unknown.
    detector : mapping or None
        :class:`~lc_monitor.measure.LimitCycleDetector` settings.
    **settings
        :class:`HuntingClassifier` settings.

    Returns
    -------
    StreamClassification

    Raises
    ------
    ValueError
        Arrays of different lengths, a bad setting, time going back.
    """
    ta = np.asarray(t, dtype=np.float64)
    xa = np.asarray(x, dtype=np.float64)
    va = np.full_like(xa, math.nan) if v is None else np.asarray(v, dtype=np.float64)
    ra = None if reference is None else np.asarray(reference, dtype=np.float64)
    if not (ta.ndim == xa.ndim == va.ndim == 1 and ta.shape == xa.shape == va.shape) or (
            ra is not None and ra.shape != ta.shape):
        raise ValueError(f"t, x, v and reference must be 1-D of equal length, got t.shape="
                         f"{ta.shape}, x.shape={xa.shape}, v.shape={va.shape}"
                         + ("" if ra is None else f", reference.shape={ra.shape}"))
    det = LimitCycleDetector(**dict(detector or {}))
    clf = HuntingClassifier(**settings)
    rl = ra.tolist() if ra is not None else None
    seen = 0
    for k, (tk, xk, vk) in enumerate(zip(ta.tolist(), xa.tolist(), va.tolist(), strict=True)):
        if rl is not None:
            clf.on_reference(tk, rl[k])
        before = det.samples
        det.update(tk, xk)
        if det.samples == before:
            continue
        clf.update(tk, xk, vk)
        if det.total_cycles != seen:
            seen = det.total_cycles
            clf.end_cycle(det.history[-1])
    return StreamClassification(measurement=det.result(), sustained=det.sustained,
                                verdict=clf.verdict, cycles=clf.history,
                                total_cycles=clf.total_cycles)
