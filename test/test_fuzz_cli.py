"""Fuzzing ``lcsim simulate/predict/orbit`` (and ``identify``) with bad inputs (issue 12).

Every outcome must be a sensible result (exit 0, output on stdout) or exit 2 with exactly one
stderr line ``lcsim <cmd>: error: ...`` naming the problem: no traceback, no hang. The CLI runs
in-process (:func:`lc_monitor.app.cli.main`, stdout/stderr captured); each call is timed and one
over :data:`CALL_LIMIT` seconds fails, and pytest-timeout stops a test that hangs outright.

Two parts:

* regression cases from the issue (each once traceback or hang, or a message without the key),
  run against the real work budget;
* hypothesis over keys (every known scenario key plus unknown ones), value types (numbers, huge,
  tiny, negative, nan/inf strings, maps, lists, strings, empty, YAML tricks) and magnitudes, plus a
  corpus of malformed YAML files written here. The fuzzed runs lower the work budget
  (:data:`FUZZ_SUBSTEPS`, :data:`FUZZ_PERIOD_SUBSTEPS`) so that an accepted but legitimately
  expensive input (a valid tiny substep) is refused within a few seconds instead of running for
  the minutes the real budget allows: what is fuzzed is that every input ends in a result or a
  clean refusal, at a scale a test can afford.

Hypothesis is derandomized (fixed examples, ``deadline=None``); the summary test at the end
prints how many cases ran and how they ended.
"""

from __future__ import annotations

import contextlib
import io
import json
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lc_monitor import orbit as orbit_mod
from lc_monitor import simulate as simulate_mod
from lc_monitor.app.cli import main

CALL_LIMIT = 20.0
"""Seconds one CLI call may take (a slower one counts as a hang)."""
FUZZ_SUBSTEPS = 30_000_000
"""Work budget of the fuzzed runs, substeps (the real one is 2e9)."""
FUZZ_PERIOD_SUBSTEPS = 3_000_000
"""Per-period budget of the fuzzed orbit searches (the real one is 2e8)."""

OUTCOMES: Counter[str] = Counter()

PLANT_KEYS = [
    "plant.mass", "plant.control_period", "plant.substep", "plant.external_force", "plant.x0",
    "plant.v0", "plant.joint_name", "plant.joint_type", "plant.clock_mode",
    "plant.command_timeout", "plant.lockstep_timeout", "plant.publish_friction",
]
FRICTION_KEYS = [
    "friction.model", "friction.F_s", "friction.F_c", "friction.Z_b", "friction.v_s",
    "friction.sigma", "friction.tau", "friction.max_depth", "friction.sigma0", "friction.sigma1",
    "friction.sigma2", "friction.delta", "friction.N", "friction.C", "friction.Dv",
    "friction.exponent", "friction.k_0", "friction.alpha_0", "plant.friction.F_s",
]
PID_KEYS = [
    "pid.p", "pid.i", "pid.d", "pid.u_clamp_min", "pid.u_clamp_max", "pid.antiwindup_strategy",
    "pid.tracking_time_constant", "pid.derivative_on", "pid.derivative_filter_time_constant",
    "pid.setpoint", "pid.joint_name",
]
OTHER_KEYS = [
    "monitor.joint_name", "monitor.detector.cycles", "monitor.detector.hysteresis",
    "monitor.detector.swing_fraction", "monitor.detector.stale_factor", "lcsim.duration",
    "lcsim.description", "lcsim.linear_plant", "lcsim.nonlinearity", "lcsim.box",
]
UNKNOWN_KEYS = [
    "pid.q", "plant.foo", "nosuch.p", "friction.bogus", "monitor.detector.bogus", "lcsim.box.omega",
    "pid", ".p", "pid.", "", "pid..p", "plant.friction", "plant.friction.a.b", "PID.P",
]
KEYS = PLANT_KEYS + FRICTION_KEYS + PID_KEYS + OTHER_KEYS + UNKNOWN_KEYS

TRICKY_VALUES = [
    "", "abc", "{a: 1}", "[1, 2]", "[]", "{}", "true", "false", "null", "~", "'1.0'", "9" * 400,
    "-" + "9" * 400, "1_000", "0x10", "0o17", "1e+9", "1.0e+6", "1e-9", "1.0e-308", "5e-324",
    "1.0e+300", "-1.0e+300", ".nan", ".inf", "-.inf", "nan", "inf", "-0", "0", "-1", "[[[[1]]]]",
    "!!binary aGVsbG8=", "!!python/object:os.system ls", "&a [1, *a]", "*a", "[unclosed",
    "{amplitude: 1}", "{amplitude: [1, 2], omega: [1, 2]}", "{amplitude: [2, 1], omega: [1, 2]}",
    "{num: [1], den: [1, 1]}", "{num: [1], den: [0, 1]}", "{num: [a], den: [1]}",
    "{model: coulomb, F_c: 1}", "{model: [1]}", "paper", "lugre", "gms", "coulomb", "karnopp",
    "dahl", "stribeck", "back_calculation", "error", "revolute", "helical", "realtime",
    "2020-01-01", "1:30", "'\\x00'", "\"\\u2603\"", "- 1\n- 2", "a: b\nc: d", "\t1", "1 # c",
]
numbers = st.one_of(
    st.integers(min_value=-10**6, max_value=10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.builds(lambda m, e: f"{m}.5e{e}", st.integers(-9, 9), st.integers(-330, 330)),
)
values = st.one_of(st.sampled_from(TRICKY_VALUES), numbers)
override = st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), values) | st.sampled_from(
    ["pid.p", "=", "==", "pid.p==1", " = ", "friction.model=lugre"])
overrides = st.lists(override, min_size=1, max_size=3)


@contextlib.contextmanager
def fuzz_budget() -> Iterator[None]:
    """Lower the work budget where simulate and orbit read it (see the module docstring)."""
    saved = (simulate_mod.MAX_SUBSTEPS, orbit_mod.MAX_SUBSTEPS, orbit_mod.MAX_PERIOD_SUBSTEPS)
    simulate_mod.MAX_SUBSTEPS = orbit_mod.MAX_SUBSTEPS = FUZZ_SUBSTEPS
    orbit_mod.MAX_PERIOD_SUBSTEPS = FUZZ_PERIOD_SUBSTEPS
    try:
        yield
    finally:
        (simulate_mod.MAX_SUBSTEPS, orbit_mod.MAX_SUBSTEPS,
         orbit_mod.MAX_PERIOD_SUBSTEPS) = saved


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """Run ``lcsim argv`` in-process; return (exit code, stdout, stderr); time-limited."""
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse
            code = int(stop.code or 0)
        except BaseException:
            OUTCOMES["traceback"] += 1
            raise
    took = time.perf_counter() - t0
    if took > CALL_LIMIT:
        OUTCOMES["hang"] += 1
        pytest.fail(f"lcsim {' '.join(argv)[:300]} took {took:.1f} s (> {CALL_LIMIT} s)")
    return code, out.getvalue(), err.getvalue()


def check_outcome(argv: list[str], names: list[str] | None = None) -> tuple[int, str]:
    """Run and assert a sensible result or one clean error line; returns (code, message).

    ``names``: words of which the error line must contain at least one (the key or its leaf).
    """
    cmd = argv[0]
    code, out, err = run_cli(argv)
    if code == 0:
        OUTCOMES["sensible result"] += 1
        assert out.strip(), f"exit 0 without output: {argv}"
        if "--json" in argv:
            json.loads(out)
        assert "Traceback" not in err
        return code, ""
    lines = err.strip().splitlines()
    assert code == 2, f"exit {code} for {argv}: {err[-2000:]}"
    assert len(lines) == 1, f"{len(lines)} stderr lines for {argv}: {err[-2000:]}"
    assert lines[0].startswith(f"lcsim {cmd}: error: "), lines[0]
    msg = lines[0][len(f"lcsim {cmd}: error: "):]
    assert msg and len(msg) < 1000, msg
    if names is not None:
        assert any(n in msg for n in names if n), f"{msg!r} names none of {names}"
    OUTCOMES["clean error"] += 1
    return code, msg


def _names(items: list[str]) -> list[str]:
    """What an error about these overrides may name: the key, its leaf, or a refused budget."""
    out = ["refused", "override", "substep", "control_period", "unknown"]
    for item in items:
        key = item.split("=", 1)[0].strip()
        out += [key, key.rsplit(".", 1)[-1]]
        if key.startswith("friction."):
            out += ["plant.friction", "friction model"]
        if key.startswith(("lcsim.", "monitor.")):
            out.append(key.split(".")[0])
    return out


# ------------------------------------------------------------------- regressions from issue 12
@pytest.mark.timeout(120)
@pytest.mark.parametrize(("argv", "names"), [
    (["simulate", "--set", "pid.tracking_time_constant={a: 1}"], ["pid.tracking_time_constant",
                                                                  "{'a': 1.0}"]),
    (["simulate", "--set", "lcsim.box={amplitude: 1}"], ["lcsim.box.amplitude"]),
    (["simulate", "--set", "plant.x0=" + "9" * 400], ["plant.x0"]),
    (["simulate", "--set", "plant.substep=1.0e-308"], ["plant.substep", "1e-308"]),
    (["simulate", "--set", "lcsim.duration=1.0e+9"], ["refused: duration 1e+09 s", "GiB"]),
    (["simulate", "--set", "plant.control_period=1.0e+6"], ["refused", "1e+10 substeps"]),
    (["simulate", "--set", "plant.substep=1.0e-9"], ["refused", "2e+11 substeps"]),
    (["orbit", "--set", "plant.substep=1.0e-9"], ["refused", "2e+11 substeps"]),
    (["simulate", "--set", "pid.p=abc"], ["pid.p must be a number, got pid.p='abc'"]),
    (["predict", "--set", "pid.p=abc"], ["pid.p must be a number, got pid.p='abc'"]),
    (["orbit", "--set", "pid.p=[1, 2]"], ["pid.p must be a number, got pid.p=[1, 2]"]),
    (["simulate", "--set", "plant.mass=true"], ["plant.mass must be a number"]),
    (["simulate", "--set", "friction.F_s={}"], ["plant.friction.F_s must be a number"]),
    (["simulate", "--set", "monitor.detector.cycles=1.5"], ["detector.cycles", "1.5"]),
    (["simulate", "--set", "plant.clock_mode=[1]"], ["plant.clock_mode"]),
    (["simulate", "--scenario", "x" * 300], ["unknown scenario"]),
    (["simulate", "--scenario", "x" * 300 + ".yaml"], ["File name too long"]),
])
def test_issue_12_bad_inputs_end_in_one_clean_line(argv: list[str], names: list[str]) -> None:
    if "--scenario" not in argv:
        argv = [argv[0], "--scenario", "paper", *argv[1:]]
    code, _ = check_outcome(argv, names)
    assert code == 2


@pytest.mark.timeout(120)
@pytest.mark.timeout(120)
@pytest.mark.parametrize("cmd", ["analyze", "identify"])
@pytest.mark.parametrize("bag", ["b" * 300, "b/" * 3000])
def test_over_long_bag_path_is_one_clean_line(cmd: str, bag: str) -> None:
    """A BAG path the file system refuses (ENAMETOOLONG): one line naming it, exit 2."""
    code, msg = check_outcome([cmd, bag], ["File name too long"])
    assert code == 2 and ("bbbb" in msg or "b/b/" in msg)


@pytest.mark.timeout(120)
def test_issue_12_cases_that_have_an_answer() -> None:
    # the huge breakaway displacement made predict overflow; it is a (silly) valid loop
    code, _ = check_outcome(["predict", "--scenario", "paper", "--json", "--set",
                             "friction.Z_b=1.0e+300"])
    assert code == 0
    # pid.p=1000: the stick-slip map predicts a 1871 s period, longer than the 200 s horizon;
    # the search says so at once instead of integrating 7494 s per Newton step
    code, out, _ = run_cli(["orbit", "--scenario", "paper", "--json", "--set", "pid.p=1_000"])
    assert code == 0
    res = json.loads(out)
    assert not res["found"] and "longer than the 200 s" in res["reason"], res["reason"]
    # pid.d=12286: the stick-slip map's scan would take hours; it is refused, the rest answers
    code, out, _ = run_cli(["predict", "--scenario", "paper", "--json", "--input", "position",
                            "--set", "pid.d=12286"])
    assert code == 0
    assert "stick-slip map is refused" in json.loads(out)["stick_slip"]["reason"]
    # 1e-3 is a number (YAML 1.2, as ROS reads it), not the string '1e-3'
    code, out, _ = run_cli(["simulate", "--scenario", "paper", "--duration", "1", "--json",
                            "--set", "plant.substep=1e-5"])
    assert code == 0 and json.loads(out)["parameters"]["plant.substep"] == 1e-5


def _corpus(tmp: Path) -> list[tuple[str, Path | str]]:
    files: dict[str, bytes | str] = {
        "deep-5000.yaml": "a: " + "[" * 5000 + "]" * 5000 + "\n",
        "deep-map.yaml": "".join(f"{' ' * i}k{i}:\n" for i in range(200)) + " " * 200 + "x: 1\n",
        "billion-laughs.yaml": 'l1: &a1 ["l","l","l","l","l","l","l","l","l"]\n' + "".join(
            f"l{i}: &a{i} [{','.join([f'*a{i - 1}'] * 9)}]\n" for i in range(2, 10)),
        "laughs-in-plant.yaml": "plant:\n  ros__parameters:\n    friction: &f {model: paper}\n"
        "    x0: &x [" + ",".join(["1"] * 50) + "]\n    v0: [" + ",".join(["*x"] * 50) + "]\n",
        "broken.yaml": "plant: [unclosed\n",
        "tabs.yaml": "plant:\n\tros__parameters: {}\n",
        "empty.yaml": "",
        "null.yaml": "~\n",
        "list.yaml": "- plant\n- pid\n",
        "scalar.yaml": "42\n",
        "section-list.yaml": "plant: [1, 2]\n",
        "params-list.yaml": "plant:\n  ros__parameters: [1, 2]\n",
        "friction-list.yaml": "plant:\n  ros__parameters:\n    friction: [paper]\n",
        "friction-no-model.yaml": "plant:\n  ros__parameters:\n    friction: {F_s: 1}\n",
        "int-keys.yaml": "plant:\n  ros__parameters:\n    1: 2\n    friction: {model: paper}\n",
        "unknown-section.yaml": "robot:\n  ros__parameters: {a: 1}\n",
        "binary.yaml": bytes(range(256)) * 64,
        "nul.yaml": "plant:\n  ros__parameters: {mass: \x00}\n",
        "huge.yaml": "plant:\n  ros__parameters:\n    description: '" + "x" * (2 << 20) + "'\n",
        "many-keys.yaml": "pid:\n  ros__parameters:\n" + "".join(
            f"    k{i}: {i}\n" for i in range(20000)),
        "unhashable.yaml": "plant:\n  ros__parameters:\n    ? [a]\n    : 1\n",
        "python-tag.yaml": "plant: !!python/object/apply:os.system [ls]\n",
        "minimal.yaml": "plant:\n  ros__parameters:\n    friction: {model: coulomb}\n",
        "exp-floats.yaml": "plant:\n  ros__parameters:\n    substep: 1e-5\n    friction:\n"
        "      model: lugre\n      sigma0: 1e5\npid:\n  ros__parameters: {p: 3, i: 1e0}\n",
    }
    out: list[tuple[str, Path | str]] = []
    for name, body in files.items():
        path = tmp / name
        if isinstance(body, bytes):
            path.write_bytes(body)
        else:
            path.write_text(body)
        out.append((name, path))
    (tmp / "a-directory.yaml").mkdir()
    out += [("directory", tmp / "a-directory.yaml"), ("missing", tmp / "missing.yaml"),
            ("long name", "y" * 300), ("dots", "../paper"), ("slash", "/"), ("dev-null",
                                                                           "/dev/null")]
    return out


@pytest.mark.timeout(300)
def test_malformed_scenario_files(tmp_path: Path) -> None:
    sensible = {"minimal.yaml", "exp-floats.yaml"}
    for name, path in _corpus(tmp_path):
        code, _ = check_outcome(["simulate", "--scenario", str(path), "--duration", "1"])
        assert (code == 0) == (name in sensible), (name, code)


@pytest.mark.timeout(600)
@settings(max_examples=500, derandomize=True, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
@given(items=overrides)
def test_fuzz_simulate_overrides(items: list[str]) -> None:
    argv = ["simulate", "--scenario", "paper", "--duration", "2"]
    argv += [f"--set={item}" for item in items]
    with fuzz_budget():
        check_outcome(argv, _names(items) if len(items) == 1 else None)


@pytest.mark.timeout(600)
@settings(max_examples=40, derandomize=True, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
@given(items=overrides, scenario=st.sampled_from(["paper-lugre", "coulomb-pid"]))
def test_fuzz_orbit_overrides(items: list[str], scenario: str) -> None:
    argv = ["orbit", "--scenario", scenario, "--json", *[f"--set={item}" for item in items]]
    with fuzz_budget():
        check_outcome(argv, _names(items) if len(items) == 1 else None)


@pytest.mark.timeout(600)
@settings(max_examples=15, derandomize=True, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
@given(items=overrides, scenario=st.sampled_from(["textbook-saturation", "coulomb-pid"]))
def test_fuzz_predict_overrides(items: list[str], scenario: str) -> None:
    argv = ["predict", "--scenario", scenario, "--json", "--input", "position"]
    argv += [f"--set={item}" for item in items]
    with fuzz_budget():
        check_outcome(argv, _names(items) if len(items) == 1 else None)


@pytest.mark.timeout(300)
def test_identify_bad_inputs(tmp_path: Path) -> None:
    """lcsim identify: malformed files and folders as BAG, bad options, a bag without slips."""
    from lc_monitor.recording.synthetic import synthetic_bag

    for _name, path in _corpus(tmp_path):
        code, _ = check_outcome(["identify", str(path)])
        assert code == 2
    check_outcome(["identify", str(tmp_path / "missing.yaml"), "--bootstrap", "-1"],
                  ["--bootstrap"])
    # a loop that converges (Coulomb friction, no Stribeck dip): nothing to identify from
    bag = synthetic_bag(tmp_path / "converges", scenario="coulomb-pid", duration=10.0)
    code, _ = check_outcome(["identify", str(bag), "--json"], ["slip phase"])
    assert code == 2


def test_fuzz_summary(capsys: pytest.CaptureFixture[str]) -> None:
    """Runs last: how the cases ended (``pytest -s`` shows it)."""
    total = sum(OUTCOMES.values())
    with capsys.disabled():
        print(f"\nfuzz_cli: {total} cases: {OUTCOMES['clean error']} clean errors, "
              f"{OUTCOMES['sensible result']} sensible results, "
              f"{OUTCOMES['traceback']} tracebacks, "
              f"{OUTCOMES['hang']} hangs")
    assert OUTCOMES["hang"] == 0 and OUTCOMES["traceback"] == 0
