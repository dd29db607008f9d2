"""Continuation of the hunting orbit (lc_monitor.continuation) against independent truths: the
fold against the hunting boundary located by bisection on long forward simulations of the same
loop, stable branch points against a fresh find_orbit, the unstable companion's fixed point and
multiplier by a second (central-difference) Jacobian; the CLI's JSON schema and its one-line
errors.

The scenarios run at plant.substep = 5e-4 s (the continuation and the simulations alike, so
both see the same loop; the folds move by < 3e-4 from the 1e-4 s default) to keep the file's
runtime modest.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest

from friction_plant import kernels
from lc_monitor.app import cli
from lc_monitor.continuation import BIFURCATION_KINDS, ParameterFamily, continue_orbit
from lc_monitor.orbit import ClosedLoop, ReturnMap, find_orbit
from lc_monitor.scenario import load_scenario

FAST = "plant.substep=0.0005"
# (scenario, key, start, to): the start hunts; `to` is past the fold
CASES = {
    "canudas1995": ("canudas1995", "pid.i", 20.5, 21.5),
    "paper-lugre": ("paper-lugre", "pid.i", 19.3, 20.3),
}
CHUNK = 40.0  # s of simulation per amplitude sample (about ten hunting periods)
MAX_TIME = 30000.0  # s: the longest judging run (thousands of periods)
BIG = 5.0  # m: an amplitude no hunting cycle of these loops reaches (diverged)
# Settled: the amplitude stays within a relative band of SETTLED over WINDOW chunks (1000 s,
# about 250 periods). The fixed-substep integrator snaps sticking and reversals to substeps, so
# even the converged cycle's amplitude jitters by ~3e-6 from cycle to cycle.
SETTLED = 2e-5
WINDOW = 25


def _scenario(name: str, key: str, value: float, *extra: str):
    return load_scenario(name, [FAST, f"{key}={value!r}", *extra])


@functools.cache
def _branch(case: str):
    name, key, start, to = CASES[case]
    # from 1 cm below the setpoint: the start orbit is then the attractor, the hunting cycle
    # (find_orbit's map seed can land on the unstable companion near the fold)
    return continue_orbit(_scenario(name, key, start, "plant.x0=0.99"), key, to, max_points=150)


def _hunts(name: str, key: str, value: float) -> tuple[bool, float]:
    """Forward simulation of the continuous loop from 1 cm below the setpoint: True when the
    amplitude settles (within SETTLED over WINDOW chunks), False when it grows past BIG.
    A run that does neither within MAX_TIME fails the test (it would be a guess)."""
    sc = _scenario(name, key, value, "plant.x0=0.99")
    loop = ClosedLoop(sc)
    st = loop.initial_state()
    amps: list[float] = []
    while st.t < MAX_TIME:
        r = loop.run(st, CHUNK)
        a = 0.5 * (r["xmax"] - r["xmin"])
        if not math.isfinite(a) or a > BIG:
            return False, st.t
        amps.append(a)
        if len(amps) >= WINDOW and max(amps[-WINDOW:]) - min(amps[-WINDOW:]) <= SETTLED * a:
            return True, st.t
    raise AssertionError(f"{name} {key}={value}: neither settled nor diverged in {MAX_TIME} s")


def _bisect(name: str, key: str, lo: float, hi: float, width: float) -> tuple[float, float]:
    """The hunting boundary between lo (hunts) and hi (does not), to `width`."""
    assert _hunts(name, key, lo)[0], f"{key}={lo} should hunt"
    assert not _hunts(name, key, hi)[0], f"{key}={hi} should not hunt"
    while hi - lo > width:
        mid = 0.5 * (lo + hi)
        if _hunts(name, key, mid)[0]:
            lo = mid
        else:
            hi = mid
    return lo, hi


@pytest.mark.parametrize("case", sorted(CASES))
def test_fold_agrees_with_bisection_on_long_simulations(case: str) -> None:
    name, key, start, to = CASES[case]
    br = _branch(case)
    assert br.folds, br.end_reason
    # the hunting boundary: the last fold, beyond which no cycle exists
    fold = max(br.folds, key=lambda b: b.value)
    assert fold.refined and start < fold.value < to
    lo, hi = _bisect(name, key, start, to, width=0.01)
    # within the simulations' resolution: the final bracket, widened by one bracket on the
    # diverging side for the slow passage past the fold's ghost (bias towards larger values)
    assert lo - 1e-9 <= fold.value <= hi + (hi - lo), (fold.value, lo, hi)
    # at the fold a multiplier is +1 and a stable and an unstable cycle meet
    fp = next(p for p in br.points if p.refined == "fold" and p.value == fold.value)
    assert min(abs(m - 1.0) for m in fp.multipliers) < 2e-2
    k = br.points.index(fp)
    assert br.points[k - 1].stable != br.points[k + 1].stable


@pytest.mark.parametrize("case", sorted(CASES))
def test_stable_points_agree_with_find_orbit(case: str) -> None:
    name, key, _, _ = CASES[case]
    br = _branch(case)
    first_fold = min(b.value for b in br.folds)
    # before any fold, where the stable cycle is the only one (find_orbit cannot pick another)
    stable = [p for p in br.points if p.stable and p.value < first_fold - 0.1]
    assert len(stable) >= 3
    for p in (stable[1], stable[len(stable) // 2]):
        # seeded by a simulation from near the setpoint: the attractor, i.e. the stable cycle
        orb = find_orbit(_scenario(name, key, p.value, "plant.x0=0.99"), tol=1e-9,
                         waveform_points=0, seed="simulation")
        assert orb.found, orb.reason
        assert p.period == pytest.approx(orb.period, rel=1e-6)
        # the extremes are substep samples, taken from another section by find_orbit: at this
        # substep they jitter by ~3e-6 of the amplitude (seen cycle to cycle in a long run)
        assert p.amplitude == pytest.approx(orb.amplitude, rel=1e-5)
        assert p.max_abs_multiplier == pytest.approx(orb.max_multiplier, abs=1e-3)


@pytest.mark.parametrize("case", sorted(CASES))
def test_unstable_point_is_a_fixed_point_with_a_multiplier_outside(case: str) -> None:
    name, key, _, _ = CASES[case]
    br = _branch(case)
    # the unstable companion, clear of the folds (where a multiplier is near +1)
    unstable = [p for p in br.points if not p.stable and p.max_abs_multiplier > 1.01]
    assert unstable, "no unstable point on the branch"
    p = unstable[len(unstable) // 2]
    loop = ClosedLoop(_scenario(name, key, p.value))
    q = np.array(list(p.section_state.values()))
    assert tuple(p.section_state) == ("v", "I", "z")  # LuGre: the continuous unknowns
    tmpl = loop.initial_state()
    tmpl.y[kernels.Y_X] = p.section_level
    tmpl.y[kernels.Y_V], tmpl.c[0], tmpl.fs[0] = q
    pm = ReturnMap(loop, tmpl, p.section_level, p.period)
    r = pm(q)
    S = pm.layout.scales
    # a genuine fixed point of the return map, and the same orbit
    assert np.max(np.abs(r["q"] - q) / S) < 1e-6
    assert r["period"] == pytest.approx(p.period, rel=1e-6)
    # its Jacobian by central differences (a second method), with a multiplier > 1
    J = np.empty((q.size, q.size))
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = 1e-5 * S[j]
        J[:, j] = (pm(q + dq)["q"] - pm(q - dq)["q"]) / (2 * dq[j])
    mu = max(abs(m) for m in np.linalg.eigvals(J))
    assert mu > 1.005
    assert mu == pytest.approx(p.max_abs_multiplier, rel=1e-2)
    assert not p.stable


def test_discrete_memory_is_tracked_and_no_fold_is_claimed() -> None:
    # the paper model's reversal memory: discrete events on every orbit, a piecewise-smooth map
    br = continue_orbit(load_scenario("paper"), "pid.i", 4.6, max_points=4)
    assert br.points and all(p.events > 0 for p in br.points)
    assert all(p.stable for p in br.points) and not br.folds
    ev = {p.events for p in br.points}
    assert ("grazing" in {b.kind for b in br.bifurcations}) == (len(ev) > 1)


def test_setpoint_continuation_is_translation_invariant() -> None:
    # friction and PID see only x - r and its derivatives: moving the setpoint moves the orbit
    # (and the section with it) without changing its shape, so the branch is flat
    br = continue_orbit(load_scenario("canudas1995", [FAST]), "pid.setpoint", 1.5, max_points=8)
    assert br.end == "reached" and br.points[-1].value == 1.5
    a0, t0 = br.points[0].amplitude, br.points[0].period
    for p in br.points:
        assert p.amplitude == pytest.approx(a0, rel=1e-7)
        assert p.period == pytest.approx(t0, rel=1e-7)
        assert p.section_level - p.value == pytest.approx(br.points[0].section_level - 1.0)
    assert not br.bifurcations


def test_family_sets_any_scalar_key() -> None:
    sc = load_scenario("canudas1995", [FAST])
    fam = ParameterFamily(sc, "friction.F_s")
    assert fam.key == "plant.friction.F_s" and fam.start == 1.5
    assert fam.scenario(1.7).friction_params["F_s"] == 1.7
    assert fam.scenario(1e-5 + 1.0).friction_params["F_s"] == 1.00001
    assert ParameterFamily(sc, "plant.mass").scenario(2.5).mass == 2.5


def test_cli_json_schema_and_plot(tmp_path, capsys) -> None:
    plot = tmp_path / "branch.png"
    rc = cli.main(["continue", "--scenario", "canudas1995", "--set", FAST, "--set", "pid.i=21",
                   "--param", "pid.i", "--to", "21.3", "--max-points", "40", "--json",
                   "--plot", str(plot)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["parameter"] == "pid.i" and out["start"] == 21.0 and out["to"] == 21.3
    assert out["branch"]
    for p in out["branch"]:
        assert {"value", "amplitude", "period", "max_abs_multiplier", "stable"} <= set(p)
        assert isinstance(p["stable"], bool)
        assert p["stable"] == (p["max_abs_multiplier"] < 1.0)
        assert p["amplitude"] > 0 and p["period"] > 0
    kinds = {b["kind"] for b in out["bifurcations"]}
    assert "fold" in kinds and kinds <= set(BIFURCATION_KINDS)
    for b in out["bifurcations"]:
        assert {"kind", "value", "description"} <= set(b)
    assert out["end"] in ("reached", "left", "lost", "max_points", "budget")
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("argv", "names"), [
    (["--param", "pid.nope", "--to", "1"], "pid.nope"),
    (["--param", "nope", "--to", "1"], "nope"),
    (["--param", "pid.antiwindup_strategy", "--to", "1"], "pid.antiwindup_strategy"),
    (["--param", "plant.control_period", "--to", "0.01"], "plant.control_period"),
    (["--param", "pid.i", "--to", "abc"], "--to"),
    (["--param", "pid.i", "--to", "nan"], "--to"),
    (["--param", "pid.i", "--to", "4"], "--to"),
    (["--param", "friction.F_c", "--to", "2"], "F_c"),
    (["--param", "pid.i", "--to", "5", "--plot", "out.txt"], "--plot"),
])
def test_cli_bad_param_or_target_is_one_line(argv: list[str], names: str, capsys) -> None:
    rc = cli.main(["continue", "--scenario", "canudas1995", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lcsim continue: error:"), err
    assert names in lines[0]
