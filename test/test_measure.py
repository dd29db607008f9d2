"""Tests of the limit-cycle measurement on synthetic signals with known answers.

Truths are independent of the detector: closed-form amplitudes/periods, dense evaluation of the
waveform for half peak-to-peak, and an FFT of one densely sampled period for the harmonic ratio.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lc_monitor.app.bench.measure import deep_size
from lc_monitor.measure import LimitCycleDetector, LimitCycleMeasurement, measure_limit_cycle

TWO_PI = 2.0 * math.pi
KEYS = {
    "detected", "amplitude", "peak_to_peak", "mean", "period", "omega", "period_std",
    "omega_std", "cycles", "harmonic_ratio",
}  # fmt: skip


def fft_harmonic_ratio(wave, n: int = 1 << 15) -> float:
    """sqrt(sum_{n>=2}|c_n|^2)/|c_1| of one period of ``wave(phase in [0,1))`` by FFT."""
    ph = np.arange(n) / n
    c = np.fft.rfft(wave(ph)) / n
    return float(np.sqrt(np.sum(np.abs(c[2:]) ** 2)) / np.abs(c[1]))


def dense_half_p2p(wave, n: int = 1 << 18) -> float:
    y = wave(np.arange(n) / n)
    return 0.5 * float(y.max() - y.min())


def harmonic_wave(a1: float, a2: float, a3: float, offset: float):
    def w(ph):
        th = TWO_PI * np.asarray(ph)
        return offset + a1 * np.sin(th) + a2 * np.sin(2 * th + 0.7) + a3 * np.sin(3 * th - 1.1)

    return w


def trapezoid_wave(lo: float, hi: float, fr: tuple[float, float, float, float]):
    """Periodic piecewise-linear wave: rise, high plateau, fall, low plateau (fractions)."""
    r, top, f, _ = fr
    xp = [0.0, r, r + top, r + top + f, 1.0]
    yp = [lo, hi, hi, lo, lo]

    def w(ph):
        return np.interp(np.mod(ph, 1.0), xp, yp)

    return w


def sample(wave, period: float, t: np.ndarray) -> np.ndarray:
    return wave(t / period)


# ----------------------------------------------------------------------------- periodic signals


@pytest.mark.parametrize(
    ("a2", "a3"), [(0.0, 0.0), (0.2, 0.0), (0.3, 0.1), (0.05, 0.4), (0.0, 0.8)]
)  # fmt: skip
def test_sine_plus_harmonics(a2: float, a3: float) -> None:
    period, offset = 2.5, 0.3
    wave = harmonic_wave(1.0, a2, a3, offset)
    t = np.arange(0.0, 12 * period, period / 200)
    r = measure_limit_cycle(t, sample(wave, period, t))
    assert r.detected, r.reason
    assert r.cycles == 4
    assert r.period == pytest.approx(period, rel=1e-6)
    assert r.omega == pytest.approx(TWO_PI / period, rel=1e-6)
    assert r.period_std < 1e-6 * period
    assert r.amplitude == pytest.approx(dense_half_p2p(wave), rel=2e-3)
    assert r.peak_to_peak == 2.0 * r.amplitude
    assert r.mean == pytest.approx(offset, abs=1e-6)
    truth = math.hypot(a2, a3)  # |c_n| of sin components are their amplitudes
    assert truth == pytest.approx(fft_harmonic_ratio(wave), abs=1e-9)
    assert r.harmonic_ratio == pytest.approx(truth, abs=2e-3)


def test_seeded_noise() -> None:
    period, sigma = 1.0, 0.01
    rng = np.random.default_rng(12345)
    t = np.arange(0.0, 15.0, 0.005)
    x = 2.0 + np.sin(TWO_PI * t) + rng.normal(0.0, sigma, t.size)
    r = measure_limit_cycle(t, x)
    assert r.detected, r.reason
    # half p2p is biased up by the extreme noise samples near the peaks: at most ~ 4 sigma
    assert 1.0 - sigma < r.amplitude < 1.0 + 4 * sigma
    assert r.period == pytest.approx(period, rel=2e-3)
    assert r.period_std < 5e-3
    assert r.mean == pytest.approx(2.0, abs=3 * sigma)
    # noise energy over the fundamental's: sqrt(2) sigma / A, plus the rounding floor
    assert r.harmonic_ratio == pytest.approx(math.sqrt(2.0) * sigma, abs=0.01)


def test_slow_drift() -> None:
    period, rate = 1.0, 0.002  # drift of 0.2 % of the amplitude per period
    t = np.arange(0.0, 12.0, 0.01)
    x = np.sin(TWO_PI * t) + rate * t
    r = measure_limit_cycle(t, x)
    assert r.detected, r.reason
    assert r.period == pytest.approx(period, rel=1e-4)
    assert r.amplitude == pytest.approx(1.0, rel=2e-3)
    # mean over the last 4 cycles = the drift line at their centre
    det = LimitCycleDetector()
    det.update_many(t, x)
    hist = det.history[-4:]
    centre = 0.5 * (hist[0].t_start + hist[-1].t_start + hist[-1].period)
    assert r.mean == pytest.approx(rate * centre, abs=1e-3)


def test_non_uniform_sampling_seeded_jitter() -> None:
    period = 0.8
    wave = harmonic_wave(0.5, 0.1, 0.05, -1.0)
    rng = np.random.default_rng(7)
    dt = rng.uniform(0.5, 1.5, 3000) * (period / 150)
    t = np.cumsum(dt)
    r = measure_limit_cycle(t, sample(wave, period, t))
    assert r.detected, r.reason
    assert r.period == pytest.approx(period, rel=1e-4)
    assert r.amplitude == pytest.approx(dense_half_p2p(wave), rel=5e-3)
    assert r.harmonic_ratio == pytest.approx(fft_harmonic_ratio(wave), abs=5e-3)


@pytest.mark.parametrize(
    ("fractions", "lo", "hi"),
    [
        ((0.1, 0.4, 0.1, 0.4), 0.95, 1.05),  # symmetric stick-slip: long stick plateaus
        ((0.05, 0.6, 0.15, 0.2), 0.9, 1.2),  # asymmetric, mean offset from the mid-level
        ((0.9, 0.0, 0.1, 0.0), -0.5, 0.5),  # sawtooth: slow rise, fast drop
        ((0.02, 0.0, 0.98, 0.0), 0.0, 2.0),  # reverse sawtooth
    ],
)
def test_stick_slip_like_waves(fractions, lo: float, hi: float) -> None:
    period = 3.0
    wave = trapezoid_wave(lo, hi, fractions)
    t = np.arange(0.0, 10 * period + 0.1, period / 400) + 0.123  # not aligned with the kinks
    r = measure_limit_cycle(t, sample(wave, period, t))
    assert r.detected, r.reason
    assert r.period == pytest.approx(period, rel=1e-6)
    # exact on plateaus; a sharp extreme can fall between samples: at most one step's rise
    ramp = min(f for f in (fractions[0], fractions[2]) if f > 0)
    exact_top = fractions[1] > 0 and fractions[3] > 0
    step_rise = (hi - lo) / ramp / 400
    assert r.amplitude == pytest.approx(0.5 * (hi - lo), abs=1e-12 if exact_top else step_rise)
    ph = np.arange(1 << 16) / (1 << 16)
    assert r.mean == pytest.approx(float(wave(ph).mean()), abs=1e-4 * (hi - lo))
    assert r.harmonic_ratio == pytest.approx(fft_harmonic_ratio(wave), rel=1e-2)


# ----------------------------------------------------------------------------- not a cycle


@pytest.mark.parametrize(("decay", "why"), [(0.05, "spread"), (0.015, "decays")])
def test_exponentially_decaying_oscillation_is_not_detected(decay: float, why: str) -> None:
    """decay = ln-amplitude loss per cycle; 1.5 %/cycle passes the spread test, not the trend."""
    t = np.arange(0.0, 30.0, 0.01)
    x = 1.0 + 0.3 * np.exp(-decay * t) * np.sin(TWO_PI * t)
    r = measure_limit_cycle(t, x)
    assert not r.detected
    assert why in r.reason
    assert r.growth_per_cycle == pytest.approx(-decay, rel=0.05)
    assert r.period == pytest.approx(1.0, rel=1e-3)
    det = LimitCycleDetector()
    det.update_many(t, x)
    assert det.sustained is (decay < 0.05)  # the early flag drops decays > ~5 %/cycle
    # the same signal without decay is detected: the decay is what rejects it
    assert measure_limit_cycle(t, 1.0 + 0.3 * np.sin(TWO_PI * t)).detected


@pytest.mark.parametrize("level", [0.0, 1.0, -3.5])
def test_constant_is_not_detected(level: float) -> None:
    t = np.arange(0.0, 50.0, 0.01)
    r = measure_limit_cycle(t, np.full_like(t, level))
    assert not r.detected and r.cycles == 0
    assert math.isnan(r.amplitude) and math.isnan(r.period)


def test_rounding_noise_and_tiny_convergence_are_not_cycles() -> None:
    t = np.arange(0.0, 50.0, 0.01)
    rng = np.random.default_rng(0)
    x = 1.0 + 2e-16 * rng.integers(-2, 3, t.size)  # rounding-level chatter around 1
    assert not measure_limit_cycle(t, x).detected
    tiny = 1.0 + 1e-8 * np.sin(TWO_PI * t)  # a "cycle" of 10 nm on a 1 m position
    assert not measure_limit_cycle(t, tiny).detected
    # it is the minimum amplitude that rejects it
    r = measure_limit_cycle(t, tiny, min_amplitude=1e-12, min_relative_amplitude=0.0)
    assert r.detected and r.amplitude == pytest.approx(1e-8, rel=1e-3)


def test_oscillation_that_stops_is_not_sustained() -> None:
    t = np.arange(0.0, 30.0, 0.01)
    x = np.where(t < 10.0, np.sin(TWO_PI * t), 0.0)
    det = LimitCycleDetector()
    seen = False
    for tk, xk in zip(t, x, strict=True):
        det.update(tk, xk)
        seen |= det.sustained
    assert seen
    assert not det.sustained
    r = det.result()
    assert not r.detected and "stopped" in r.reason


# ----------------------------------------------------------------------------- early flag


@pytest.mark.parametrize("shape", ["sine", "stick_slip"])
def test_sustained_within_three_periods_of_onset(shape: str) -> None:
    period, onset = 2.0, 7.3
    wave = (
        harmonic_wave(0.05, 0.0, 0.0, 0.0)
        if shape == "sine"
        else trapezoid_wave(-0.05, 0.05, (0.1, 0.4, 0.1, 0.4))
    )
    t = np.arange(0.0, 40.0, 0.005)
    x = 1.0 + np.where(t >= onset, wave((t - onset) / period) - wave(0.0), 0.0)
    det = LimitCycleDetector()
    first = None
    for tk, xk in zip(t, x, strict=True):
        det.update(tk, xk)
        if first is None and det.sustained:
            first = tk
    assert first is not None and first - onset <= 3.0 * period
    print(f"latency {(first - onset) / period:.3f} periods")
    assert det.result().detected and det.sustained


def test_small_cycle_after_large_transient_is_found() -> None:
    """A decaying 1 m transient followed by a 1 mm hunting cycle (the coarse rescale)."""
    period = 1.0
    t = np.arange(0.0, 60.0, 0.005)
    transient = np.where(t < 10.0, np.exp(-0.5 * t) * np.cos(TWO_PI * t / 1.7), 0.0)
    onset = 12.0
    cycle = np.where(t >= onset, 1e-3 * np.sin(TWO_PI * (t - onset) / period), 0.0)
    x = 1.0 + transient + cycle
    det = LimitCycleDetector()
    first = None
    for tk, xk in zip(t, x, strict=True):
        det.update(tk, xk)
        if first is None and det.sustained:
            first = tk
    assert first is not None and first - onset <= 5.0 * period  # + 2 periods to rescale
    r = det.result()
    assert r.detected
    assert r.amplitude == pytest.approx(1e-3, rel=1e-3)
    assert r.period == pytest.approx(period, rel=1e-4)


@pytest.mark.parametrize("shape", ["sine", "stick_slip"])
@pytest.mark.parametrize("ratio", [0.35, 0.45, 0.55])
@pytest.mark.parametrize(("period_ratio", "shift"), [(0.6, 0.0), (1.0, 0.0), (1.7, 0.0),
                                                     (1.0, 1.5)])
def test_cycle_after_a_transient_two_to_three_times_larger_is_found(
        shape: str, ratio: float, period_ratio: float, shift: float) -> None:
    """Two transient cycles, then a steady cycle of ``ratio`` their swing (between the coarse
    hysteresis, 0.3, and twice it: each trough is confirmed past its mid-level), of
    ``period_ratio`` their period, its centre shifted by ``shift`` of its half-swing."""
    wave = (harmonic_wave(1.0, 0.0, 0.0, 0.0) if shape == "sine"
            else trapezoid_wave(-1.0, 1.0, (0.1, 0.4, 0.1, 0.4)))
    period, onset = 2.0, 2 * 2.0 / period_ratio
    t = np.arange(0.0, onset + 30 * period, period / 200)
    x = 1.0 + np.where(t < onset, wave(t * period_ratio / period),
                       ratio * (shift + wave((t - onset) / period)))
    det = LimitCycleDetector()
    first = None
    for tk, xk in zip(t, x, strict=True):
        det.update(tk, xk)
        if first is None and tk > onset and det.sustained:
            first = tk
    assert first is not None
    print(f"latency {(first - onset) / period:.3f} periods")
    assert first - onset <= 6.0 * period
    r = det.result()
    assert r.detected, r.reason
    assert r.period == pytest.approx(period, rel=1e-4)
    assert r.amplitude == pytest.approx(ratio * dense_half_p2p(wave), rel=1e-3)


# ----------------------------------------------------------------------------- quantization


@pytest.mark.parametrize("noise", [0.0, 0.05, 0.2, 0.4])
@pytest.mark.parametrize("offset", [0.0, 0.25, 0.5])
def test_quantized_stick_slip_with_noise_below_a_count(noise: float, offset: float) -> None:
    """A 100-count stick-slip wave at 1 kHz with 10 s stick phases, noise ``noise`` counts,
    quantized, resting ``offset`` counts from a count centre (0.5: on an edge, where it
    flickers between two counts) and creeping by 0.6 counts over each stick phase: the
    flicker is no cycle, the stick-slip cycle is found (the hysteresis floor of a few counts)."""
    q, period = 1e-4, 24.0
    rng = np.random.default_rng(int(100 * noise + 10 * offset))
    t = np.arange(0.0, 200.0, 1e-3)
    corners = [0.0, 2 / 24, 12 / 24, 14 / 24, 1.0]
    ph = np.mod(t / period, 1.0)
    x = (1.0 + np.interp(ph, corners, [0.0, 100 * q, 100 * q, 0.0, 0.0])
         + 0.6 * q * np.interp(ph, corners, [1.0, 0.0, 1.0, 0.0, 1.0])
         + offset * q + noise * q * rng.normal(size=t.size))
    x = np.round(x / q) * q
    det = LimitCycleDetector()
    det.update_many(t.tolist(), x.tolist())
    r = det.result()
    assert r.detected, r.reason
    assert det.total_cycles <= t[-1] / period
    assert r.period == pytest.approx(period, rel=1e-3)
    # the extremes of 10^4 noise samples (4.5 sigma) and a count at each end, and the creep
    assert r.peak_to_peak == pytest.approx(100 * q, abs=(9 * noise + 1.6) * q)


@pytest.mark.parametrize("noise", [0.1, 0.2, 0.3])
@pytest.mark.parametrize("offset", [0.1, 0.25, 0.4, 0.5])
def test_encoder_flicker_at_rest_is_no_cycle(noise: float, offset: float) -> None:
    """A 16-bit encoder at rest ``offset`` counts from a count centre with noise of ``noise``
    counts flickers between two counts (three at times): no cycle at all."""
    q = 2.0 * math.pi / 2**16
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 100.0, 1e-3)
    x = np.round((round(0.4 / q) + offset) + noise * rng.normal(size=t.size)) * q
    assert np.unique(x).size >= 2  # it flickers
    det = LimitCycleDetector()
    det.update_many(t.tolist(), x.tolist())
    assert det.total_cycles == 0 and not det.sustained


# ----------------------------------------------------------------------------- exactness, memory


def test_incremental_equals_batch_exactly() -> None:
    rng = np.random.default_rng(99)
    t = np.cumsum(rng.uniform(0.002, 0.008, 6000))
    x = np.sign(np.sin(TWO_PI * t / 1.3)) * 0.1 + rng.normal(0, 0.002, t.size)
    batch = measure_limit_cycle(t, x, cycles=3)
    det = LimitCycleDetector(cycles=3)
    i = 0
    while i < t.size:  # random chunk sizes, values fed as numpy scalars
        j = min(t.size, i + int(rng.integers(1, 500)))
        for k in range(i, j):
            det.update(t[k], x[k])
        i = j
        det.result()  # querying in between changes nothing
    inc = det.result()
    assert inc == batch
    assert batch.cycles == 3 and batch.detected
    # prefixes too: what the monitor sees online at sample n is the batch answer for t[:n]
    det2 = LimitCycleDetector(cycles=3)
    for n in (1000, 3777):
        det2.update_many(t[det2.samples : n], x[det2.samples : n])
        assert det2.result() == measure_limit_cycle(t[:n], x[:n], cycles=3)


def test_memory_is_bounded_on_a_long_stream() -> None:
    """The detector's reachable memory is the same after 5e4 and after 3e5 samples."""
    det = LimitCycleDetector()
    rng = np.random.default_rng(5)

    def feed(k0: int, k1: int) -> None:
        k = np.arange(k0, k1)
        t = k * 0.001
        x = 1.0 + 0.01 * np.sin(TWO_PI * t / 0.37) + 1e-5 * rng.normal(size=k.size)
        det.update_many(t.tolist(), x.tolist())

    feed(0, 50_000)
    size0 = deep_size(det)
    lens0 = (len(det._history), len(det._noise_means), len(det._fine_ext))
    feed(50_000, 300_000)
    assert det.samples == 300_000
    assert det.total_cycles > 700
    assert (len(det._history), len(det._noise_means), len(det._fine_ext)) == lens0
    assert lens0 == (det.cycles, det._noise_means.maxlen, det._fine_ext.maxlen)
    assert deep_size(det) <= size0 + 512  # object sharing varies by a few floats; no growth
    assert det.result().detected


# ----------------------------------------------------------------------------- API, validation


def test_to_dict_is_json_safe_with_required_keys() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    for x in (np.sin(TWO_PI * t), np.zeros_like(t)):
        d = measure_limit_cycle(t, x).to_dict()
        assert KEYS <= set(d)
        json.dumps(d, allow_nan=False)
        assert isinstance(d["detected"], bool) and isinstance(d["cycles"], int)
    assert isinstance(measure_limit_cycle(t, np.sin(t)), LimitCycleMeasurement)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"cycles": 1}, "cycles=1"),
        ({"cycles": 2.5}, "cycles=2.5"),
        ({"amplitude_tolerance": 0.0}, "amplitude_tolerance=0.0"),
        ({"period_tolerance": -1.0}, "period_tolerance=-1.0"),
        ({"growth_tolerance": math.nan}, "growth_tolerance=nan"),
        ({"min_amplitude": -1e-9}, "min_amplitude=-1e-09"),
        ({"noise_factor": math.inf}, "noise_factor=inf"),
        ({"stale_factor": 1.0}, "stale_factor=1.0"),
        ({"swing_fraction": 1.0}, "swing_fraction=1.0"),
        ({"early_cycles": 1}, "early_cycles=1"),
    ],
)
def test_bad_config_raises_naming_it(kwargs: dict, needle: str) -> None:
    with pytest.raises(ValueError, match=needle.replace("+", r"\+")):
        LimitCycleDetector(**kwargs)
    with pytest.raises(TypeError):
        LimitCycleDetector(bogus=1)  # type: ignore[call-arg]


def test_bad_samples() -> None:
    det = LimitCycleDetector()
    det.update(0.0, 1.0)
    det.update(0.01, math.nan)
    det.update(0.01, 1.0)
    det.update(0.01, 2.0)  # repeated stamp: skipped
    assert det.samples == 2 and det.skipped == 2
    with pytest.raises(ValueError, match="t must increase"):
        det.update(0.005, 1.0)
    with pytest.raises(ValueError, match="equal length"):
        measure_limit_cycle([0.0, 1.0], [1.0])


@pytest.mark.parametrize("scale", [1.0, 1e-200, 1e152, 1e300])
def test_cycle_spread_of_a_diverging_loop_does_not_overflow(scale) -> None:
    # issue 16: amplitudes past 1e154 overflowed numpy's std (a RuntimeWarning, then inf)
    import statistics
    import warnings

    from lc_monitor.measure import _sample_std

    values = np.array([1.0, 6.3, 40.5, 256.7]) * scale
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        got = _sample_std(values)
    # the truth: statistics.stdev works in exact fractions
    assert got == pytest.approx(statistics.stdev(values.tolist()), rel=1e-12)
