"""In-process closed loop: the same plant and PID core objects the ROS nodes use.

This is the reference a lock-step ROS run must reproduce sample for sample. Sample ``k`` is taken
at ``t_k = k * T`` (stamps ``k * round(T * 1e9)`` ns, ``T`` the control period):

1. the plant state ``(x_k, v_k)`` is measured (what the plant node publishes in ``joint_states``);
2. the PID computes ``u_k = pid.update(r, x_k, dt_k, measurement_rate=v_k)`` with
   ``dt_k = (ns_k - ns_{k-1}) * 1e-9`` and ``dt_0 = 0`` (so ``u_0`` is the PID's initial
   command, 0);
3. the plant advances by ``T`` with ``u_k`` held (zero-order hold), using its internal substep.

The friction force reported for sample ``k`` is the one at ``t_k`` (before the step).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from lc_monitor.scenario import MAX_ARRAY_BYTES, MAX_SUBSTEPS, Scenario

#: Bytes of time series per sample (t, stamp, x, v, u, friction, reference and a float copy the
#: measurement takes).
BYTES_PER_SAMPLE = 8 * 8
#: Seconds of wall time between progress lines when stderr is not a terminal.
PROGRESS_EVERY = 15.0


@dataclass(frozen=True)
class SimResult:
    """Time series of one closed-loop run (all arrays of equal length, SI units)."""

    t: NDArray[np.float64]
    """Sample times [s]."""
    stamp_ns: NDArray[np.int64]
    """Sample stamps [ns], as the ROS run stamps them."""
    x: NDArray[np.float64]
    """Position [m]."""
    v: NDArray[np.float64]
    """Velocity [m/s]."""
    u: NDArray[np.float64]
    """Control force computed from sample k and held over [t_k, t_k+1) [N]."""
    friction: NDArray[np.float64]
    """Friction force at t_k [N]."""
    reference: NDArray[np.float64]
    """Setpoint [m]."""
    scenario: Scenario
    wall_time: float
    """Wall-clock seconds the run took."""
    final_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    """``(plant.get_state_vector(), pid.get_state())`` after the last step: a ``start`` that
    continues this run."""


def n_samples(duration: float, control_period: float) -> int:
    """Number of samples ``k = 0..N-1`` covering ``[0, duration]``."""
    return int(np.floor(duration / control_period + 1e-9)) + 1


def simulation_cost(scenario: Scenario, duration: float) -> tuple[int, int, int]:
    """Estimated cost of :func:`simulate`: ``(samples, substeps, bytes)``.

    Raises
    ------
    ValueError
        If it exceeds the work budget (:data:`lc_monitor.scenario.MAX_SUBSTEPS` substeps,
        :data:`lc_monitor.scenario.MAX_ARRAY_BYTES` of arrays), with the estimate.
    """
    period = scenario.control_period
    samples = n_samples(duration, period)
    per_period = max(1, math.ceil(period / scenario.plant_params().substep - 1e-9))
    substeps = samples * per_period
    nbytes = samples * BYTES_PER_SAMPLE
    if nbytes > MAX_ARRAY_BYTES:
        raise ValueError(
            f"the simulation is refused: duration {duration:g} s at plant.control_period="
            f"{period:g} s is {samples:.3g} samples, {nbytes / 2**30:.3g} GiB of arrays "
            f"(limit {MAX_ARRAY_BYTES / 2**30:g} GiB)"
        )
    if substeps > MAX_SUBSTEPS:
        raise ValueError(
            f"the simulation is refused: duration {duration:g} s at plant.substep="
            f"{scenario.plant_params().substep:g} s is {substeps:.3g} substeps "
            f"(limit {MAX_SUBSTEPS:.3g})"
        )
    return samples, substeps, nbytes


def simulate(
    scenario: Scenario,
    duration: float | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
    start: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> SimResult:
    """Simulate the scenario's plant + PID loop in-process.

    Parameters
    ----------
    scenario
        The scenario (plant, friction, PID, setpoint, control period).
    duration
        Simulated seconds; default the scenario's ``duration``.
    progress
        Called now and then as ``progress(t, duration)``; see :func:`stderr_progress`.
    start
        ``(plant state vector, PID state)`` to start from instead of the scenario's initial
        state (e.g. another run's :attr:`SimResult.final_state`: new gains switched on while
        the loop hunts); time restarts at 0 and the first sample's ``dt = 0`` holds the
        PID's last command.

    Returns
    -------
    SimResult

    Raises
    ------
    ValueError
        If ``duration`` is not finite and positive, or the run is over the work budget
        (:func:`simulation_cost`), before any work; if the loop diverges (a non-finite state
        or command), when it does.
    """
    duration = scenario.duration if duration is None else float(duration)
    if not np.isfinite(duration) or duration <= 0.0:
        raise ValueError(f"duration must be finite and > 0, got duration={duration}")
    period = scenario.control_period
    period_ns = scenario.control_period_ns
    n, _, _ = simulation_cost(scenario, duration)

    plant = scenario.make_plant()
    pid = scenario.make_pid()
    if start is not None:
        plant.set_state_vector(start[0])
        pid.set_state(start[1])
    setpoint = scenario.setpoint
    stamps = np.arange(n, dtype=np.int64) * period_ns
    x = np.empty(n)
    v = np.empty(n)
    u = np.empty(n)
    f = np.empty(n)

    start = time.perf_counter()
    every = max(1, n // 100)
    prev_ns = 0
    state = plant.state
    for k in range(n):
        ns = int(stamps[k])
        dt = (ns - prev_ns) * 1e-9
        prev_ns = ns
        x[k] = state.x
        v[k] = state.v
        f[k] = state.friction_force
        u[k] = pid.update(setpoint, state.x, dt, measurement_rate=state.v)
        if not (math.isfinite(u[k]) and math.isfinite(state.x) and math.isfinite(state.v)):
            raise ValueError(
                f"the closed loop diverged at t = {k * period:.6g} s (x = {state.x:.3g}, "
                f"v = {state.v:.3g}, u = {u[k]:.3g}): the gains are unstable at "
                f"plant.control_period={period:g} s"
            )
        state = plant.step(u[k], period)
        if progress is not None and k % every == 0:
            progress(k * period, duration)
    wall = time.perf_counter() - start
    if progress is not None:
        progress(duration, duration)
    return SimResult(
        t=cast(NDArray[np.float64], stamps * 1e-9),  # int64 * float: float64
        stamp_ns=stamps,
        x=x,
        v=v,
        u=u,
        friction=f,
        reference=np.full(n, setpoint),
        scenario=scenario,
        wall_time=wall,
        final_state=(plant.get_state_vector(), pid.get_state()),
    )


def stderr_progress() -> Callable[[float, float], None]:
    """A progress callback for stderr: a one-line bar on a terminal; otherwise one line every
    :data:`PROGRESS_EVERY` s of wall time (none for a run shorter than that)."""
    if not sys.stderr.isatty():
        lines = stderr_lines()

        def line(t: float, total: float) -> None:
            if t < total:
                lines(f"simulating: t = {t:.6g} / {total:.6g} s")

        return line

    def report(t: float, total: float) -> None:
        frac = min(1.0, t / total) if total > 0 else 1.0
        end = "\n" if frac >= 1.0 else ""
        sys.stderr.write(f"\r  simulating: t = {t:8.2f} / {total:.2f} s  [{frac:4.0%}]{end}")
        sys.stderr.flush()

    return report


def stderr_lines(every: float | None = None) -> Callable[[str], None]:
    """A progress sink for long computations: writes ``lcsim: <text>`` to stderr at most once
    per ``every`` s of wall time (default :data:`PROGRESS_EVERY`), the first after ``every`` s
    (short runs stay silent)."""
    every = PROGRESS_EVERY if every is None else float(every)
    last = [time.monotonic()]

    def write(text: str) -> None:
        now = time.monotonic()
        if now - last[0] >= every:
            last[0] = now
            sys.stderr.write(f"lcsim: {text}\n")
            sys.stderr.flush()

    return write


def plot_simulation(result: SimResult, path: str, measurement: Any = None,
                    orbit: Any = None) -> None:
    """Write a PNG of x, v, u and friction versus time plus the friction–displacement loop.

    Parameters
    ----------
    result
        The run.
    path
        The PNG to write.
    measurement
        Its :class:`lc_monitor.measure.LimitCycleMeasurement`: when a cycle was detected, its
        band (mean ± amplitude) and one period are marked on the position plot.
    orbit
        The loop's :class:`lc_monitor.orbit.OrbitResult`: when found, its extremes are drawn
        over the zoomed cycle (the prediction beside the measurement).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lc_monitor.plotting import label

    u = result.scenario.units
    fig = plt.figure(figsize=(11, 9), constrained_layout=True)
    grid = fig.add_gridspec(4, 2, width_ratios=(2.2, 1))
    series = (
        (label("position x", u.position), result.x),
        (label("velocity v", u.velocity), result.v),
        (label("control u", u.force), result.u),
        (label("friction F", u.force), result.friction),
    )
    first = None
    for row, (text, y) in enumerate(series):
        ax = fig.add_subplot(grid[row, 0], sharex=first)
        first = first or ax
        ax.plot(result.t, y, lw=0.8)
        if row == 0:
            ax.plot(result.t, result.reference, "k--", lw=0.6, label="setpoint")
            _band(ax, measurement, u.position)
            ax.legend(loc="lower right", fontsize=8)
        ax.set_ylabel(text)
        ax.grid(alpha=0.3)
    assert first is not None  # series is not empty
    first.set_title(f"scenario '{result.scenario.name}'")
    ax.set_xlabel(label("time t", "s"))
    detected = measurement is not None and getattr(measurement, "detected", False)
    if detected:  # the cycle is small beside the transient: its last periods, zoomed
        zoom = fig.add_subplot(grid[:2, 1])
        _zoom_cycle(zoom, result, measurement, u.position, orbit)
    loop = fig.add_subplot(grid[2:, 1] if detected else grid[:, 1])
    half = len(result.t) // 2  # the steady part shows the cycle, not the transient
    loop.plot(result.x[half:], result.friction[half:], lw=0.7)
    loop.set_xlabel(label("position x", u.position))
    loop.set_ylabel(label("friction F", u.force))
    loop.set_title("friction vs position, 2nd half")
    loop.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _band(ax: Any, lc: Any, unit: str) -> None:
    """The measured cycle's band, mean ± amplitude, labelled with the amplitude."""
    if lc is None or not getattr(lc, "detected", False):
        return
    xu = f" {unit}" if unit else ""
    ax.axhspan(lc.mean - lc.amplitude, lc.mean + lc.amplitude, color="tab:red", alpha=0.12,
               label=f"measured cycle: mean ± A, A = {lc.amplitude:.4g}{xu}")


def _zoom_cycle(ax: Any, result: SimResult, lc: Any, unit: str, orbit: Any = None) -> None:
    """The last 2.5 periods of the position with the measured band and one period marked,
    and the exact orbit's extremes when one was found."""
    from lc_monitor.plotting import label

    A, mean, T = float(lc.amplitude), float(lc.mean), float(lc.period)
    t, x = result.t, result.x
    keep = t >= t[-1] - 2.5 * T
    ax.plot(t[keep], x[keep], lw=0.9)
    _band(ax, lc, unit)
    found = orbit is not None and getattr(orbit, "found", False)
    if found:
        xu = f" {unit}" if unit else ""
        for k, y in enumerate((orbit.x_max, orbit.x_min)):
            ax.axhline(y, color="k", ls="--", lw=0.9,
                       label=(f"predicted (exact orbit): A = {orbit.amplitude:.4g}{xu}, "
                              f"T = {orbit.period:.4g} s") if k == 0 else None)
    ax.set_ylim(mean - 2.2 * A, mean + 2.2 * A)
    # one period from the last peak that has a full period after it
    window = (t >= t[-1] - 2.2 * T) & (t <= t[-1] - 1.05 * T)
    if np.any(window):
        k = int(np.flatnonzero(window)[np.argmax(x[window])])
        t0, y = float(t[k]), mean + 1.5 * A
        ax.annotate("", (t0, y), xytext=(t0 + T, y),
                    arrowprops={"arrowstyle": "<->", "color": "tab:red", "lw": 1.0})
        ax.text(t0 + T / 2, y + 0.1 * A, f"T = {T:.4g} s", color="tab:red", ha="center",
                va="bottom", fontsize=9)
    ax.set_xlabel(label("time t", "s"))
    ax.set_ylabel(label("position x", unit))
    ax.set_title("measured and predicted cycle, zoomed" if found else "measured cycle, zoomed")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
