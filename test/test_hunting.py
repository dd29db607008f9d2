"""The hunting classifier against streams whose truth is known from how they were generated.

Hunting: the simulator's friction loops under a constant setpoint (the shipped canudas1995 and
paper scenarios, the Coulomb loop with stiction, and seeded gain variations around them), at the
simulator's rate or resampled at 200 Hz on a jittered wall clock; commanded: sinusoids, sums of
sinusoids, trapezoidal and minimum-jerk back-and-forth cycles (0.01-1 rad, 1-30 s). Both measured
through the same sensors: additive noise and encoder quantization (1e-4 rad, 2^-16 rev), with and
without a velocity field. Every random choice is seeded.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from lc_monitor.app.bench.measure import deep_size
from lc_monitor.hunting import (
    HISTORY,
    HUNTING_DEFAULTS,
    MAX_BINS,
    HuntingClassifier,
    classify_stream,
    hunting_settings,
)
from lc_monitor.measure import LimitCycleDetector
from lc_monitor.monitor.core import MonitorCore
from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import simulate

#: Wall-clock epoch of the resampled streams [s] (JointStates stamped with the robot's clock).
WALL_EPOCH = 1.7e9
#: Encoder resolutions [rad]: 1e-4 rad and a 16-bit encoder (2^-16 rev).
ENCODERS = (1e-4, 2.0 * math.pi / 2**16)
DWELL_SPEED = HUNTING_DEFAULTS["dwell_speed"]


# ------------------------------------------------------------------------------ stream makers
@dataclass(frozen=True)
class Sensor:
    """How a stream is measured: additive noise, quantization, a velocity field."""

    noise: float = 0.0           # position noise std [rad]
    quantum: float = 0.0         # encoder resolution [rad], 0: none
    velocity: bool = False       # joint_states carries a velocity
    velocity_noise: float = 0.0  # its noise std [rad/s]

    def with_velocity(self) -> Sensor:
        return Sensor(self.noise, self.quantum, True, 2e-3 if self.noise else 0.0)

    def label(self) -> str:
        return f"noise={self.noise:g} q={self.quantum:.3g} v={'yes' if self.velocity else 'no'}"


SENSORS = (
    Sensor(),
    Sensor(noise=2e-5, quantum=ENCODERS[0]),
    Sensor(noise=1e-4, quantum=ENCODERS[1]),
)


@dataclass(frozen=True)
class Stream:
    """One generated stream and what it was generated from."""

    name: str
    truth: str                       # "hunting" or "commanded"
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    v: NDArray[np.float64] | None
    reference: NDArray[np.float64]   # the setpoint / the commanded trajectory
    sensor: Sensor


def _measure(x: NDArray[np.float64], v: NDArray[np.float64], sensor: Sensor,
             rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Noise, then quantization, of the position; the (noisy) velocity or None."""
    xm = x + sensor.noise * rng.normal(size=x.size) if sensor.noise else x.copy()
    if sensor.quantum:
        xm = np.round(xm / sensor.quantum) * sensor.quantum
    if not sensor.velocity:
        return xm, None
    return xm, v + sensor.velocity_noise * rng.normal(size=v.size)


def wall_clock(duration: float, rate: float, rng: np.random.Generator,
               jitter: float = 2e-4) -> NDArray[np.float64]:
    """Sample times [s] from 0 of a ``rate`` Hz stream stamped by a jittery wall clock."""
    n = int(duration * rate)
    t = np.maximum.accumulate(np.arange(n) / rate + jitter * rng.standard_normal(n))
    return t[np.concatenate([[True], np.diff(t) > 1e-6])]


#: The hunting loops' bases: the shipped scenarios, and the Coulomb loop with stiction added
#: (coulomb-pid.yaml as shipped has F_s = F_c and converges: test_pure_coulomb_loop_converges).
HUNTING_BASES = {
    "canudas1995": (),
    "paper": (),
    "coulomb-pid": ("friction.model=stribeck", "friction.F_s=1.5"),
}


def gain_family(per_base: int = 5, seed: int = 9) -> list[tuple[str, tuple[str, ...]]]:
    """Seeded PID gains around each base (unit mass): p in [1, 10], i in [2, 12], d in [1, 12]
    with the linear loop stable (``1.05 i < d p < 3 i``); the Coulomb base also draws F_s.

    Kept: the draws whose noise-free simulation still oscillates steadily at the end
    (:func:`sustained_oscillation`, the truth); the others settle or are still changing.
    """
    rng = np.random.default_rng(seed)
    out: list[tuple[str, tuple[str, ...]]] = []
    for base, ov in HUNTING_BASES.items():
        kept = 0
        while kept < per_base:
            p, i, d = rng.uniform(1.0, 10.0), rng.uniform(2.0, 12.0), rng.uniform(1.0, 12.0)
            if not 1.05 * i < d * p < 3.0 * i:
                continue
            extra = (f"pid.p={p:.3g}", f"pid.i={i:.3g}", f"pid.d={d:.3g}")
            if base == "coulomb-pid":
                extra += (f"friction.F_s={rng.uniform(1.2, 2.0):.3g}",)
            t, x, _, _ = simulated(base, ov + extra, 200.0)
            if sustained_oscillation(t, x):
                out.append((base, ov + extra))
                kept += 1
    return out


HUNT_DURATION = 160.0  # s of simulated loop per stream


@functools.lru_cache(maxsize=64)
def simulated(base: str, overrides: tuple[str, ...], rate: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """``(t, x, v, setpoint)`` of a loop simulated at ``rate`` Hz (cached across tests)."""
    sc = load_scenario(base, [*overrides, f"plant.control_period={1.0 / rate}"])
    r = simulate(sc, duration=HUNT_DURATION)
    return r.t, r.x, r.v, float(sc.setpoint)


def sustained_oscillation(t: NDArray[np.float64], x: NDArray[np.float64]) -> bool:
    """The truth of a simulated loop from its noise-free state: over the last quarter of the run
    the position still swings by more than 1 mm, as much as over the quarter before (5 %)."""
    q, h = t[-1] - 0.25 * (t[-1] - t[0]), t[-1] - 0.5 * (t[-1] - t[0])
    last, before = np.ptp(x[t >= q]), np.ptp(x[(t >= h) & (t < q)])
    return bool(last > 1e-3 and abs(last / before - 1.0) < 0.05)


def steady_cycle(t: NDArray[np.float64], x: NDArray[np.float64]) -> tuple[float, float]:
    """``(period, peak_to_peak)`` of a noise-free loop over the second half of the run: the mean
    interval between upward crossings of the mid-level of its extremes, and their distance."""
    late = t > 0.5 * t[-1]
    hi, lo = float(x[late].max()), float(x[late].min())
    mid = 0.5 * (hi + lo)
    up = np.flatnonzero(late[1:] & (x[:-1] < mid) & (x[1:] >= mid))
    return float(np.diff(t[up]).mean()), hi - lo


def hunting_stream(base: str, overrides: tuple[str, ...], *, rate: float,
                   resample: float | None, sensor: Sensor, seed: int) -> Stream:
    """A simulated hunting loop at the simulator's rate, or resampled on a wall clock."""
    rng = np.random.default_rng(seed)
    t, x, v, sp = simulated(base, overrides, rate)
    if resample is not None:
        tw = wall_clock(float(t[-1]), resample, rng)
        t, x, v = tw + WALL_EPOCH, np.interp(tw, t, x), np.interp(tw, t, v)
    xm, vm = _measure(x, v, sensor, rng)
    how = f"{resample:g} Hz wall clock" if resample else f"{rate:g} Hz"
    return Stream(f"{base} {' '.join(overrides)} @ {how}, {sensor.label()}", "hunting", t, xm,
                  vm, np.full(t.size, sp), sensor)


def _min_jerk(s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def _trapezoid(s: NDArray[np.float64], f: float
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Trapezoidal velocity on s in [0, 1], accelerating over a fraction f at each end."""
    vmax = 1.0 / (1.0 - f)
    a = vmax / f
    pos = np.where(s < f, 0.5 * a * s**2, np.where(s < 1 - f, 0.5 * a * f**2 + vmax * (s - f),
                                                   1.0 - 0.5 * a * (1.0 - s) ** 2))
    vel = np.where(s < f, a * s, np.where(s < 1 - f, vmax, a * (1.0 - s)))
    return pos, vel


def point_to_point(t: NDArray[np.float64], period: float, distance: float, kind: str,
                   dwell: float, accel: float = 0.3
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Back and forth: move ``distance`` (min-jerk or trapezoid), wait ``dwell`` (fraction of
    the period), move back, wait; position and velocity."""
    ph = np.mod(t / period, 1.0)
    move = 0.5 - dwell
    x = np.zeros_like(t)
    v = np.zeros_like(t)
    for start, sign in ((0.0, 1.0), (0.5, -1.0)):
        s = (ph - start) / move
        inside = (s >= 0) & (s <= 1)
        done = ph - start > move
        prof = _min_jerk if kind == "minjerk" else functools.partial(_trapezoid, f=accel)
        p, dp = prof(np.clip(s, 0.0, 1.0))
        x += sign * np.where(inside, p, np.where(done, 1.0, 0.0))
        v += np.where(inside, sign * dp / (move * period), 0.0)
    return distance * x, distance * v


COMMANDED_KINDS = ("sine", "sines", "trapezoid", "minjerk")


def commanded_stream(kind: str, *, rate: float, sensor: Sensor, seed: int,
                     cycles: float = 6.0) -> Stream:
    """A commanded periodic motion of 0.01-1 rad, 1-30 s (log-uniform), random offset and shape;
    at 200 Hz on a jittered wall clock, at other rates uniformly."""
    rng = np.random.default_rng(seed)
    amp = float(np.exp(rng.uniform(math.log(0.01), 0.0)))
    period = float(np.exp(rng.uniform(0.0, math.log(30.0))))
    duration = max(cycles * period, 10.0)
    t = wall_clock(duration, rate, rng) + WALL_EPOCH if rate == 200.0 else \
        np.arange(int(duration * rate)) / rate
    tt = t - t[0]
    w = 2 * math.pi / period
    ph = rng.uniform(0, 2 * math.pi)
    if kind in ("sine", "sines"):
        x, v = amp * np.sin(w * tt + ph), amp * w * np.cos(w * tt + ph)
        name = f"{kind} A={amp:.3g} T={period:.3g}"
        if kind == "sines":  # 1-3 harmonics of up to 0.3/n of the fundamental
            for n in rng.choice([2, 3, 4, 5], size=int(rng.integers(1, 4)), replace=False):
                a, phn = amp * float(rng.uniform(0.0, 0.3)) / n, rng.uniform(0, 2 * math.pi)
                x, v = x + a * np.sin(n * w * tt + phn), v + a * n * w * np.cos(n * w * tt + phn)
                name += f" +{a / amp:.2f}@{n}"
    else:  # back and forth, pausing at most 2 % of the period at each end
        dwell, accel = float(rng.uniform(0.0, 0.02)), float(rng.uniform(0.1, 0.4))
        x, v = point_to_point(tt + ph / w, period, 2 * amp, kind, dwell, accel)
        x -= amp
        name = f"{kind} A={amp:.3g} T={period:.3g} pause={dwell:.3f}"
    x += float(rng.uniform(-1.0, 1.0))
    xm, vm = _measure(x, v, sensor, rng)
    return Stream(f"{name} @ {rate:g} Hz, {sensor.label()}", "commanded", t, xm, vm, x, sensor)


def run(stream: Stream, *, reference: bool = False, **settings: float):
    """The default detector and the classifier over a stream (nothing set for its encoder)."""
    return classify_stream(stream.t, stream.x, stream.v,
                           reference=stream.reference if reference else None, **settings)


def true_dwell(t: NDArray[np.float64], v: NDArray[np.float64], t0: float, t1: float) -> float:
    """Fraction of [t0, t1) with the noise-free velocity below the dwell speed (by time)."""
    sel = (t >= t0) & (t < t1)
    speed = np.abs(v[sel])
    dt = np.diff(t[sel], append=t1)
    return float(dt[speed < DWELL_SPEED * speed.max()].sum() / dt.sum())


# ------------------------------------------------------------------------------ settings
@pytest.mark.parametrize(("params", "match"), [
    ({"hunting.dwell_speed": 0.0}, r"hunting\.dwell_speed must be in \(0, 1\), got "
                                   r"hunting\.dwell_speed=0\.0"),
    ({"hunting.hunting_dwell": "x"}, r"hunting\.hunting_dwell must be a number, got "
                                     r"hunting\.hunting_dwell='x'"),
    ({"hunting.commanded_dwell": 0.5}, r"commanded_dwell must be <= hunting_dwell, got "
                                       r"hunting\.commanded_dwell=0\.5, hunting_dwell=0\.3"),
    ({"hunting.velocity_tolerance": 1.0}, r"hunting\.velocity_tolerance must be > 1"),
    ({"hunting.speed_noise_factor": -1}, r"hunting\.speed_noise_factor must be >= 0"),
    ({"hunting.min_dwell": math.inf}, r"hunting\.min_dwell must be finite"),
    ({"hunting.no_such": 1.0}, r"unknown key 'hunting\.no_such'"),
    ({"reference_tolerance": True}, r"reference_tolerance must be a number, got "
                                    r"reference_tolerance=True"),
])
def test_settings_are_checked_naming_the_key_and_the_value(params, match) -> None:
    with pytest.raises(ValueError, match=match):
        hunting_settings(params)


def test_settings_read_and_reach_the_classifier() -> None:
    cfg = hunting_settings({"hunting.hunting_dwell": 0.5, "max_noise_ratio": 0.3,
                            "joint_name": "j", "detector.cycles": 4})
    assert cfg == {"hunting_dwell": 0.5, "max_noise_ratio": 0.3}
    clf = HuntingClassifier(**cfg)
    assert clf.hunting_dwell == 0.5 and clf.dwell_speed == DWELL_SPEED
    with pytest.raises(ValueError, match="unknown hunting setting 'dwell'"):
        HuntingClassifier(dwell=0.1)
    with pytest.raises(ValueError, match="dwell_speed must be in"):
        MonitorCore(hunting={"dwell_speed": 2.0})


def test_time_going_back_raises_and_bad_samples_are_skipped() -> None:
    clf = HuntingClassifier()
    clf.update(1.0, 0.0)
    clf.update(1.0, 0.1)        # repeated time
    clf.update(2.0, math.nan)   # non-finite position
    clf.update(3.0, 0.2, math.nan)
    assert clf.samples == 2 and clf.skipped == 2
    with pytest.raises(ValueError, match="t must increase"):
        clf.update(0.5, 0.0)
    clf.on_reference(5.0, 1.0)
    with pytest.raises(ValueError, match="reference time must not go back"):
        clf.on_reference(4.0, 1.0)


# ------------------------------------------------------------------------------ closed forms
@pytest.mark.parametrize("dwell_speed", [0.025, 0.05, 0.1, 0.2])
def test_sine_dwell_fraction_is_the_closed_form(dwell_speed: float) -> None:
    """A sinusoid is below eps of its peak speed for (2/pi) asin(eps) of its period."""
    t = np.arange(0.0, 60.0, 0.005)
    x = 0.3 * np.sin(2 * np.pi * t / 7.0)
    res = classify_stream(t, x, dwell_speed=dwell_speed)
    expected = 2 / np.pi * np.arcsin(dwell_speed)
    for c in res.cycles[1:]:
        assert c.dwell_fraction == pytest.approx(expected, abs=1.5 / c.bins), (c, expected)
        assert c.verdict == ("commanded" if expected < 0.2 else "unknown")
        assert c.peak_speed == pytest.approx(0.3 * 2 * np.pi / 7.0, rel=1e-3)


def test_stick_slip_wave_dwell_and_stick_phases_match_the_generator() -> None:
    """A wave with stick plateaus of known length: the dwell fraction (low by the central
    difference's one to two bins at each of the four transitions) and two stick phases."""
    t = np.arange(0.0, 100.0, 0.005)
    for stick in (0.2, 0.3, 0.45):  # each plateau's fraction of the period
        ph = np.mod(t / 9.0, 1.0)
        slip = 0.5 - stick
        x = np.interp(ph, [0.0, slip, 0.5, 0.5 + slip, 1.0], [-0.02, 0.02, 0.02, -0.02, -0.02])
        res = classify_stream(t, x)
        c = res.verdict
        assert c is not None and c.verdict == "hunting" and c.dwell_count == 2
        assert 2 * stick - 6.0 / c.bins <= c.dwell_fraction <= 2 * stick
        assert stick - 3.0 / c.bins <= c.longest_dwell <= stick


# ------------------------------------------------------------------------------ the simulator
@pytest.mark.parametrize("base", list(HUNTING_BASES))
@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_shipped_hunting_loops_are_hunting_with_the_true_dwell(base: str, rate: float) -> None:
    """The shipped hunting scenarios, at the simulator's rate and resampled at 200 Hz on a wall
    clock, through every sensor, with and without velocity: every classified cycle is hunting
    with two stick phases, and its dwell fraction is the one of the simulator's own noise-free
    velocity over the same cycle (within the smoothing at the four transitions)."""
    ov = HUNTING_BASES[base]
    t_true, _, v_true, _ = simulated(base, ov, rate)
    for k, sensor in enumerate([*SENSORS, *(s.with_velocity() for s in SENSORS)]):
        for resample in (None, 200.0):
            if rate == 1000.0 and resample is None and k not in (2, 4):
                continue  # 1 kHz streams are long: the noisiest without and one with velocity
            s = hunting_stream(base, ov, rate=rate, resample=resample, sensor=sensor,
                               seed=100 + k)
            res = run(s)
            steady = [c for c in res.cycles if c.t_start - (WALL_EPOCH if resample else 0)
                      > 40.0]  # after the start-up transient
            assert len(steady) >= 2, s.name
            for c in steady:
                t0 = c.t_start - (WALL_EPOCH if resample else 0.0)
                truth = true_dwell(t_true, v_true, t0, t0 + c.period)
                assert c.verdict == "hunting" and c.dwell_count == 2, (s.name, c)
                assert c.dwell_fraction == pytest.approx(truth, abs=0.05), (s.name, c, truth)
                assert c.velocity_source == ("joint_states" if sensor.velocity else "position")


def test_pure_coulomb_loop_converges_and_is_never_warned() -> None:
    """coulomb-pid as shipped (F_s = F_c): the slips shrink and the sticks grow until the loop
    rests; no sustained cycle, level OK, whatever the few cycles of the transient look like."""
    sim = simulate(load_scenario("coulomb-pid"), 120.0)
    assert np.ptp(sim.x[sim.t > 60.0]) < 0.1 * np.ptp(sim.x[(sim.t > 10) & (sim.t < 60)])
    core = MonitorCore(auto_predict=False)
    for k, (ns, xk, vk) in enumerate(zip(sim.stamp_ns.tolist(), sim.x.tolist(), sim.v.tolist(),
                                         strict=True)):
        core.on_sample(ns, xk, vk)
        if k % 200 == 0:
            assert core.status().level == "OK", core.status().message
    st = core.status()
    assert st.level == "OK" and not st.detected and st.message.startswith("no limit cycle")


# ------------------------------------------------------------------------------ rates
def rate_streams() -> list[Stream]:
    """The population the rates are measured on (seeded; see the module docstring).

    Commanded: 40 streams of each kind, the sensors in turn, a velocity field in every other
    triple, every fourth at 1 kHz (the rest at 200 Hz on a wall clock). Hunting: the shipped
    loops and the gain family, each through the three sensors at the simulator's rate and
    resampled at 200 Hz on a wall clock (a velocity field in turn); one loop in three is
    simulated at 1 kHz, the others at 200 Hz.
    """
    streams: list[Stream] = []
    seed = 1000
    for kind in COMMANDED_KINDS:
        for k in range(40):
            seed += 1
            sensor = SENSORS[k % 3]
            if (k // 3) % 2:
                sensor = sensor.with_velocity()
            rate = 1000.0 if k % 4 == 3 else 200.0
            streams.append(commanded_stream(kind, rate=rate, sensor=sensor, seed=seed))
    loops = [(b, ov, "shipped") for b, ov in HUNTING_BASES.items()]
    loops += [(b, ov, "family") for b, ov in gain_family()]
    for j, (base, ov, group) in enumerate(loops):
        rate = 1000.0 if j % 3 == 1 else 200.0
        for i, sensor in enumerate(SENSORS):
            for resample in (None, 200.0):
                seed += 1
                sen = sensor.with_velocity() if (i + (resample is None)) % 2 else sensor
                s = hunting_stream(base, ov, rate=rate, resample=resample, sensor=sen, seed=seed)
                streams.append(Stream(f"[{group}] {s.name}", s.truth, s.t, s.x, s.v,
                                      s.reference, s.sensor))
    return streams


# Bounds on the rates over the population (the test prints what it measures), every stream
# through the default detector. Measured: no false positive, no miss (0 of 90 family streams
# end without a WARN; 31 did before the detector rescaled after a start-up swing 2-3x larger,
# test_hunting_after_a_large_transient_is_detected). A family loop counts 6 streams: the
# end-to-end bound lets a few streams go, not a whole loop.
MAX_FALSE_POSITIVE_RATE = 0.01  # commanded streams with any cycle classified hunting
MAX_SHIPPED_MISS_RATE = 0.0     # shipped hunting loops without a WARN at the end
MAX_FAMILY_CLASSIFIER_MISS_RATE = 0.05  # family streams sustained but not hunting at the end
MAX_FAMILY_MISS_RATE = 0.05     # family streams without a WARN at the end (detector included)


@pytest.mark.slow
def test_false_positive_and_miss_rates_over_generated_streams() -> None:
    """False positives (commanded motion flagged hunting) and misses (hunting not flagged) over
    a few hundred generated streams, printed; the monitor flags a stream when the detector
    sustains a cycle and the last classified cycle is hunting (its WARN)."""
    streams = rate_streams()
    fp: list[str] = []
    fp_warn: list[str] = []
    counts = {"shipped": [0, 0, 0, 0], "family": [0, 0, 0, 0]}  # streams, sustained, clf, miss
    missed: list[str] = []
    dwell_cmd: list[tuple[float, str]] = []
    dwell_hunt: list[tuple[float, str]] = []
    for s in streams:
        res = run(s)
        last = res.verdict
        warn = res.sustained and last is not None and last.verdict == "hunting"
        if s.truth == "commanded":
            dwell_cmd += [(c.dwell_fraction, s.name) for c in res.cycles
                          if c.noise_ratio <= HUNTING_DEFAULTS["max_noise_ratio"]]
            if any(c.verdict == "hunting" for c in res.cycles):
                fp.append(s.name)
            if warn:
                fp_warn.append(s.name)
            continue
        group = counts["shipped" if s.name.startswith("[shipped]") else "family"]
        group[0] += 1
        steady = [c for c in res.cycles if c.t_start - s.t[0] > 40.0]
        dwell_hunt += [(c.dwell_fraction, s.name) for c in steady]
        if res.sustained:
            group[1] += 1
            group[2] += not warn
        if not warn:
            group[3] += 1
            missed.append(f"{s.name}: sustained={res.sustained}, last: "
                          f"{'-' if last is None else f'{last.verdict} ({last.reason})'}")
    n_cmd = len(streams) - sum(g[0] for g in counts.values())
    lines = [f"commanded streams: {n_cmd}; any cycle classified hunting: {len(fp)} "
             f"({len(fp) / n_cmd:.1%}); WARN at the end: {len(fp_warn)}"]
    for name, (n, sus, clf, miss) in counts.items():
        lines.append(f"hunting streams, {name} loops: {n}; sustained: {sus}; sustained but "
                     f"not hunting: {clf} ({clf / max(sus, 1):.1%}); no WARN at the end: "
                     f"{miss} ({miss / n:.1%})")
    hi, lo = max(dwell_cmd), min(dwell_hunt)
    lines += [f"dwell fraction: commanded (speed resolved) at most {hi[0]:.3f} ({hi[1]}); "
              f"hunting (steady cycles) at least {lo[0]:.3f} ({lo[1]})",
              *(f"  false positive: {n}" for n in fp), *(f"  missed: {n}" for n in missed)]
    print("\n".join(["", "hunting classifier rates:", *lines]))
    shipped, family = counts["shipped"], counts["family"]
    assert len(fp) <= MAX_FALSE_POSITIVE_RATE * n_cmd, lines
    assert shipped[3] <= MAX_SHIPPED_MISS_RATE * shipped[0], lines
    assert family[2] <= MAX_FAMILY_CLASSIFIER_MISS_RATE * family[1], lines
    assert family[3] <= MAX_FAMILY_MISS_RATE * family[0], lines
    assert len(streams) >= 250


# ------------------------------------------------------------------------------ the reference
def test_dwelling_commanded_motion_is_told_apart_only_by_its_reference() -> None:
    """Pick and place (move, wait 30 % of the period, move back, wait): without the reference it
    has the stick-slip signature (documented: it cannot be told apart), with it it is
    commanded, for both move profiles."""
    t = np.arange(0.0, 80.0, 0.005)
    for kind in ("minjerk", "trapezoid"):
        x, _ = point_to_point(t, 8.0, 0.5, kind, dwell=0.3)
        alone = classify_stream(t, x)
        assert alone.sustained and alone.verdict is not None
        assert alone.verdict.verdict == "hunting" and alone.verdict.dwell_count == 2
        assert alone.verdict.dwell_fraction >= 0.55
        known = classify_stream(t, x, reference=x)
        assert known.verdict is not None and known.verdict.verdict == "commanded"
        assert known.verdict.reference_motion == pytest.approx(1.0)


def test_smooth_cycle_around_a_constant_reference_is_hunting() -> None:
    """A limit cycle without stick phases (a sinusoid, as from backlash or a saturation) is
    commanded-looking alone; around a constant reference it is a limit cycle of the loop."""
    t = np.arange(0.0, 60.0, 0.005)
    x = 1.0 + 0.01 * np.sin(2 * np.pi * t / 4.0)
    assert classify_stream(t, x).verdict.verdict == "commanded"
    held = classify_stream(t, x, reference=np.full(t.size, 1.0))
    assert held.verdict.verdict == "hunting" and held.verdict.reference_motion == 0.0
    # a reference that wiggles by 20 % of the cycle did command part of it
    wiggle = 1.0 + 0.002 * np.sin(2 * np.pi * t / 4.0)
    assert classify_stream(t, x, reference=wiggle).verdict.verdict == "commanded"


def test_a_reference_published_once_is_held() -> None:
    """A setpoint published only when it changes (once, here) holds for all later samples; a
    classifier that never got one does not invent it."""
    t_true, x, _, sp = simulated("paper", (), 200.0)
    clf = HuntingClassifier()
    det = LimitCycleDetector()
    clf.on_reference(0.0, sp)
    for tk, xk in zip(t_true.tolist(), x.tolist(), strict=True):
        det.update(tk, xk)
        clf.update(tk, xk)
        if det.total_cycles > clf.total_cycles:
            clf.end_cycle(det.history[-1])
    assert clf.total_cycles >= 4
    assert all(c.verdict == "hunting" and c.reference_motion == 0.0 for c in clf.history)
    assert all(math.isnan(c.reference_motion) for c in classify_stream(t_true, x).cycles)


def test_hunting_with_short_stick_phases_needs_the_reference() -> None:
    """A slow, heavily damped tuning (paper model, p=1.13, i=7.82, d=8.57) settles after some
    500 s into a large friction limit cycle that sticks for only 17 % of its period: without the
    reference it looks like commanded motion (documented limit), around the constant setpoint it
    is hunting."""
    sc = load_scenario("paper", ["pid.p=1.13", "pid.i=7.82", "pid.d=8.57"])
    sim = simulate(sc, duration=800.0)
    late = sim.t > 600.0
    assert abs(np.ptp(sim.x[late]) / np.ptp(sim.x[(sim.t > 400) & (sim.t <= 600)]) - 1) < 0.01
    alone = classify_stream(sim.t, sim.x, sim.v)
    assert alone.sustained and alone.verdict.verdict == "commanded"
    assert alone.verdict.dwell_fraction == pytest.approx(
        true_dwell(sim.t, sim.v, alone.verdict.t_start, alone.verdict.t_start
                   + alone.verdict.period), abs=0.02)
    known = classify_stream(sim.t, sim.x, sim.v, reference=sim.reference)
    assert known.verdict.verdict == "hunting" and known.verdict.reference_motion == 0.0


def test_sine_tracked_through_a_friction_loop_is_commanded() -> None:
    """The real case behind the issue: a joint with friction commanded along a sinusoid by a
    stiff PID sticks briefly at each reversal; it is commanded with and without the reference."""
    for name, ov in (("canudas1995", ["pid.p=400", "pid.i=2000", "pid.d=40"]),
                     ("coulomb-pid", ["friction.model=stribeck", "friction.F_s=1.5",
                                      "pid.p=400", "pid.i=2000", "pid.d=40"])):
        for amp, period in ((0.3, 20.0), (0.05, 5.0)):
            sc = load_scenario(name, ov)
            plant, pid = sc.make_plant(), sc.make_pid()
            dt = sc.control_period
            t = np.arange(int(5 * period / dt)) * dt
            ref = 1.0 + amp * np.sin(2 * np.pi * t / period)
            x, v = np.empty(t.size), np.empty(t.size)
            for k in range(t.size):
                st = plant.state
                x[k], v[k] = st.x, st.v
                plant.step(pid.update(ref[k], st.x, dt if k else 0.0, measurement_rate=st.v),
                           dt)
            assert np.abs(ref - x)[t.size // 2:].max() < 0.15 * amp  # it tracks
            for r in (None, ref):
                res = classify_stream(t, x, v, reference=r)
                assert res.sustained and res.verdict.verdict == "commanded", (name, amp, r)


# ------------------------------------------------------------------------------ velocity field
def test_a_velocity_field_that_disagrees_with_the_positions_is_ignored() -> None:
    """Drivers that fill velocity with zeros, or publish it in another unit, must not make a
    commanded sinusoid look stuck: the classifier falls back on the positions."""
    t = np.arange(0.0, 60.0, 0.005)
    w = 2 * np.pi / 6.0
    x, v = 0.2 * np.sin(w * t), 0.2 * w * np.cos(w * t)
    for field, source in ((v, "joint_states"), (np.zeros_like(t), "position"),
                          (np.degrees(v), "position"), (0.7 * v, "joint_states")):
        c = classify_stream(t, x, field).verdict
        assert c.verdict == "commanded" and c.velocity_source == source, (source, c)


def test_hunting_on_a_flickering_encoder_with_a_two_count_hysteresis() -> None:
    """Noise well below one count (2e-5 rad on 1e-4 rad counts): a stick phase resting near a
    count edge flickers between two counts. With the detector's hysteresis set to two counts
    (a configuration for a known encoder) the hunting is found as without the encoder."""
    s = hunting_stream("canudas1995", (), rate=200.0, resample=None, sensor=SENSORS[1], seed=7)
    res = classify_stream(s.t, s.x, detector={"hysteresis": 2.0 * s.sensor.quantum})
    assert res.sustained and res.verdict is not None and res.verdict.verdict == "hunting"
    period, _ = steady_cycle(*simulated("canudas1995", (), 200.0)[:2])
    assert res.measurement.period == pytest.approx(period, rel=0.01)


@pytest.mark.parametrize("sensor", SENSORS[1:], ids=lambda s: s.label())
def test_hunting_on_a_flickering_encoder_with_the_default_detector(sensor: Sensor) -> None:
    """The same streams with nothing configured: the detector's hysteresis floor of a few
    quantization steps (estimated from the samples) keeps the flicker from being cycles, so the
    hunting cycle is the noise-free loop's, and the flicker of the stick phases makes none."""
    s = hunting_stream("canudas1995", (), rate=200.0, resample=None, sensor=sensor, seed=7)
    res = classify_stream(s.t, s.x)
    assert res.sustained and res.verdict is not None and res.verdict.verdict == "hunting"
    period, swing = steady_cycle(*simulated("canudas1995", (), 200.0)[:2])
    assert res.measurement.period == pytest.approx(period, rel=0.01)
    # no cycle of the flicker: no more cycles than the run holds, each of the loop's swing
    # (within the noise's extremes and a count at each end)
    det = LimitCycleDetector()
    det.update_many(s.t.tolist(), s.x.tolist())
    assert det.total_cycles <= (s.t[-1] - s.t[0]) / period
    for c in det.history:
        assert c.maximum - c.minimum == pytest.approx(swing,
                                                      abs=8 * sensor.noise + 2 * sensor.quantum)


def test_hunting_after_a_large_transient_is_detected() -> None:
    """canudas1995 with p=2.51, i=4.66, d=8.41: a clean 22 s stick-slip cycle of 0.13 m
    peak-to-peak after a 0.39 m start-up cycle (noise-free, 1 kHz): its swing is 0.34 of the
    last cycle the detector completed, between the coarse hysteresis (0.3) and twice it, so
    each trough is confirmed past the mid-level; the detector rescales and finds it. Truth:
    the simulation's own late extremes and upward crossings of their mid-level."""
    t, x, _, _ = simulated("canudas1995", ("pid.p=2.51", "pid.i=4.66", "pid.d=8.41"), 1000.0)
    assert sustained_oscillation(t, x)
    period, swing = steady_cycle(t, x)
    res = classify_stream(t, x)
    assert res.sustained and res.verdict is not None and res.verdict.verdict == "hunting"
    m = res.measurement
    assert m.detected, m.reason
    # the loop still converges: its first cycle after the rescale is 0.4 % shorter
    assert m.period == pytest.approx(period, rel=5e-3)
    assert m.peak_to_peak == pytest.approx(swing, rel=5e-3)
    # the case of the defect, not an easier one: the first cycle the detector completes (the
    # start-up's) swings 2-3x as far as the steady cycle
    first = LimitCycleDetector()
    first.update_many(t[t < 30.0].tolist(), x[t < 30.0].tolist())
    assert 0.3 < swing / (first.history[0].maximum - first.history[0].minimum) < 0.6


# ------------------------------------------------------------------------------ bounded, exact
def test_memory_is_bounded_on_a_long_stream() -> None:
    """1.2e6 samples of a noisy stick-slip wave (2.7 s cycles, 1 kHz), then 1e6 samples of rest
    with no cycle at all: the bins never exceed MAX_BINS, and the state at every cycle end is the
    same size once the history is full."""
    rng = np.random.default_rng(7)
    n = 1_200_000
    t = np.arange(n) * 1e-3
    ph = np.mod(t / 2.7, 1.0)
    x = (np.interp(ph, [0.0, 0.1, 0.5, 0.6, 1.0], [-0.01, 0.01, 0.01, -0.01, -0.01])
         + 2e-5 * rng.normal(size=n)).tolist()
    tl = t.tolist()
    det = LimitCycleDetector()
    clf = HuntingClassifier()
    sizes: dict[int, list[int]] = {}  # bins held after a cycle end -> state sizes
    most = 0
    for k in range(n):
        det.update(tl[k], x[k])
        clf.update(tl[k], x[k])
        if det.total_cycles > clf.total_cycles:
            clf.end_cycle(det.history[-1])
            if clf.total_cycles > HISTORY and clf.total_cycles % 50 == 0:
                sizes.setdefault(clf.bins_held, []).append(deep_size(clf))
        if k % 997 == 0:
            most = max(most, clf.bins_held)
    assert clf.total_cycles > 400 and len(clf.history) == HISTORY
    assert all(c.verdict == "hunting" for c in clf.history)
    assert most <= MAX_BINS
    # after a cycle end the classifier holds the cycle's last bin and what came after it (one or
    # two bins): the same size for the same bins, however long it has run
    assert set(sizes) <= {1, 2} and sum(map(len, sizes.values())) >= 8, sizes
    for same in sizes.values():  # list over-allocation varies by a few slots; no growth
        half = len(same) // 2
        assert max(same[half:]) <= max(same[:half]) and max(same) - min(same) <= 1024, sizes
    rest = t[-1] + 1e-3 * np.arange(1, 1_000_001)
    for tk in rest.tolist():
        clf.update(tk, 0.0)
        most = max(most, clf.bins_held)
    assert most <= MAX_BINS and clf.samples == n + 1_000_000
    # bounded by a full bin table (12 floats of 24 bytes and their list slots per bin)
    assert deep_size(clf) <= max(map(max, sizes.values())) + MAX_BINS * 12 * 32


def test_same_samples_same_verdicts_and_key_values() -> None:
    """What lcsim analyze relies on: a replay of the same samples gives the same evidence."""
    from lc_monitor.monitor.core import status_key_values

    s = hunting_stream("paper", (), rate=200.0, resample=200.0, sensor=SENSORS[2].with_velocity(),
                       seed=5)
    kvs = []
    for _ in range(2):
        core = MonitorCore(auto_predict=False)
        for tk, xk, vk in zip((s.t * 1e9).astype(np.int64).tolist(), s.x.tolist(),
                              s.v.tolist(), strict=True):
            core.on_sample(tk, xk, vk)
        kvs.append(status_key_values(core.status()))
    assert kvs[0] == kvs[1] and kvs[0]["hunting_verdict"] == "hunting"
    assert kvs[0]["hunting_velocity_source"] == "joint_states"
