"""The ``lcsim`` command line as a new user meets it (issue 16): version, scenarios, suggestions,
usage on a bad option, output paths checked first, an example per command, orbit's convergence
verdict, and a README that names every option of every command."""

from __future__ import annotations

import importlib
import json
import re
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from lc_monitor.app import cli
from lc_monitor.app.ros_tools import message_to_plain, parse_value

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "src" / "lc_monitor" / "config"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = cli.main(argv)
    except SystemExit as stop:  # argparse's exits (usage errors, --help, --version)
        rc = int(stop.code or 0)
    out = capsys.readouterr()
    return rc, out.out, out.err


# --- version ---------------------------------------------------------------------------------

def test_version_is_the_packages_version(capsys) -> None:
    # the truth: setup.py and package.xml, read as text (they must agree: one version)
    setup_py = (ROOT / "src" / "lc_monitor" / "setup.py").read_text()
    from_setup = re.search(r'version="([^"]+)"', setup_py).group(1)
    from_xml = ET.parse(ROOT / "src" / "lc_monitor" / "package.xml").getroot().findtext("version")
    assert from_setup == from_xml
    rc, out, _ = _run(["--version"], capsys)
    assert rc == 0 and out.strip() == f"lcsim {from_setup}"


# --- scenarios -------------------------------------------------------------------------------

def test_scenarios_lists_every_shipped_file_with_its_description(capsys) -> None:
    rc, out, _ = _run(["scenarios", "--json"], capsys)
    assert rc == 0
    rows = {r["name"]: r for r in json.loads(out)}
    files = sorted(CONFIG.glob("*.yaml"))
    assert sorted(rows) == sorted(f.stem for f in files)
    for f in files:
        data = yaml.safe_load(f.read_text())
        cli_sec = data["lcsim"]["ros__parameters"]
        row = rows[f.stem]
        assert row["description"] == cli_sec["description"]
        assert Path(row["path"]).resolve() == f.resolve()
        plant = next(v for k, v in data.items() if k.endswith("plant"))["ros__parameters"]
        if "linear_plant" in cli_sec:
            assert row["kind"] == "textbook" and "textbook" in row["description"].lower()
        elif "joints" in plant:
            assert row["kind"] == f"{len(plant['joints'])} joints"
            assert row["joints"] == plant["joints"]
        else:
            assert row["kind"] == "loop"
    rc, out, _ = _run(["scenarios"], capsys)
    assert rc == 0 and all(f.stem in out for f in files)


# --- suggestions -----------------------------------------------------------------------------

def _options(command: str) -> list[str]:
    return [s.split()[0].rstrip(",") for s, _ in cli.command_options()[command]
            if s.startswith("--")]


@pytest.mark.parametrize("command", cli.COMMANDS)
def test_a_mistyped_option_gets_the_subcommands_usage_and_a_suggestion(command, capsys) -> None:
    for option in _options(command):
        if len(option) < 7:
            continue
        typo = option[:4] + option[5:]  # one letter dropped (--duraton for --duration)
        if typo in _options(command):
            continue
        rc, _, err = _run([command, typo], capsys)
        assert rc == 2
        lines = err.strip().splitlines()
        assert lines[0].startswith(f"usage: lcsim {command} "), err
        (error,) = [ln for ln in lines if "error:" in ln]
        assert error.startswith(f"lcsim {command}: error: ") and typo in error
        assert f"did you mean {option}" in error or f"or {option}?" in error, (option, error)


def test_abbreviations_are_refused_with_the_full_option_suggested(capsys) -> None:
    rc, _, err = _run(["simulate", "--scenario", "paper", "--dur", "3"], capsys)
    assert rc == 2 and "did you mean --duration?" in err


def test_a_mistyped_command_is_suggested(capsys) -> None:
    rc, _, err = _run(["simulat"], capsys)
    assert rc == 2 and "did you mean simulate?" in err


@pytest.mark.parametrize("name", sorted(p.stem for p in CONFIG.glob("*.yaml")))
def test_mistyped_scenario_names_suggest_the_shipped_one(name, capsys) -> None:
    typos = {name + name[-1], name[:-1] + "x" if len(name) > 4 else name + "s"}
    if "-" in name:
        typos.add(name.replace("-", "_"))  # paper_lugre
    for typo in typos:
        rc, _, err = _run(["orbit", "--scenario", typo], capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1
        assert f"did you mean {name}?" in err, (typo, err)


@pytest.mark.parametrize("key", ["p", "i", "d", "setpoint", "u_clamp_max", "derivative_on"])
def test_mistyped_override_keys_suggest_the_key(key, capsys) -> None:
    rc, _, err = _run(["orbit", "--scenario", "paper", "--set", f"pid.{key}{key[-1]}=3"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"did you mean pid.{key}?" in err, err


def test_mistyped_friction_parameter_and_joint_are_suggested(capsys) -> None:
    rc, _, err = _run(["orbit", "--scenario", "paper", "--set", "friction.F_ss=1"], capsys)
    assert rc == 2 and "did you mean F_s?" in err
    rc, _, err = _run(["orbit", "--scenario", "arm", "--joint", "elbw"], capsys)
    assert rc == 2 and "did you mean elbow?" in err


# --- outputs checked before the work ---------------------------------------------------------

def _argv(command: str, option: str, path: Path) -> list[str]:
    base = {"analyze": ["BAG"], "identify": ["BAG"],
            "continue": ["--scenario", "paper", "--param", "pid.i", "--to", "3"],
            "map": ["--scenario", "paper", "--vary", "pid.i=1:2:2"]}.get(
                command, ["--scenario", "paper"])
    return [command, *base, option, str(path)]


CASES = [(c, "--" + d.replace("_", "-"), kind) for c, outs in cli.OUTPUTS.items()
         for d, kind in outs]


@pytest.mark.parametrize(("command", "option", "kind"), CASES)
def test_unwritable_outputs_are_refused_before_any_work(command, option, kind, tmp_path,
                                                        capsys, monkeypatch) -> None:
    module = importlib.import_module(
        f"lc_monitor.app.commands.{cli.MODULES.get(command, command)}")

    def must_not_run(args: object) -> int:
        raise AssertionError(f"lcsim {command} started its work with a bad {option}")

    monkeypatch.setattr(module, "run", must_not_run)
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for bad in (tmp_path / "missing" / "out.png" if kind == "file" else blocker,
                blocker / "sub" / "x.png"):
        rc, _, err = _run(_argv(command, option, bad), capsys)
        assert rc == 2, err
        (line,) = err.strip().splitlines()
        assert line.startswith(f"lcsim {command}: error: {option} {bad}:"), line
    # a writable place passes the check (the command then runs: here, the stand-in)
    good = tmp_path / "new" / "x.png" if kind == "folder" else tmp_path / "x.png"
    with pytest.raises(AssertionError, match="started its work"):
        cli.main(_argv(command, option, good))


def test_check_output_names_why_nothing_can_be_written() -> None:
    # /proc refuses new files even to root, whatever its permission bits say
    with pytest.raises(cli.CliError, match=r"^--plot /proc/x.png: cannot write into /proc"):
        cli.check_output("--plot", "/proc/x.png", "file")


# --- help ------------------------------------------------------------------------------------

@pytest.mark.parametrize("command", cli.COMMANDS)
def test_every_help_has_examples_that_parse(command, capsys) -> None:
    rc, out, _ = _run([command, "--help"], capsys)
    assert rc == 0
    examples = out.split("examples:\n", 1)[1].splitlines()
    examples = [e.split("#")[0].strip() for e in examples if e.strip().startswith("lcsim ")]
    assert examples, out
    parser = cli.build_parser()
    for e in examples:
        argv = shlex.split(e)[1:]
        args, extras = parser.parse_known_args(argv)  # the example is a valid command line
        assert args.command == command and not extras, e


# --- README ----------------------------------------------------------------------------------

def test_readme_names_every_option_of_every_command() -> None:
    text = (ROOT / "README.md").read_text()
    begin = "<!-- lcsim options: generated by tools/cli_reference.py --write; do not edit -->"
    assert begin in text, "README has no options list: python tools/cli_reference.py --write"
    block = text.split(begin, 1)[1].split("<!-- end of lcsim options -->", 1)[0]
    parts = re.split(r"^\*\*`lcsim (\w+)`\*\*", block, flags=re.M)
    documented = {parts[i]: parts[i + 1] for i in range(1, len(parts), 2)}
    missing = [f"lcsim {c} {o}" for c, rows in cli.command_options().items()
               for o in (s.split()[0].rstrip(",") for s, _ in rows)
               if f"`{o}" not in documented.get(c, "")]
    assert not missing, f"README misses {missing}: run python tools/cli_reference.py --write"
    assert "`--version`" in block


# --- orbit: the verdict on convergence -------------------------------------------------------

@pytest.mark.parametrize("tol", [1e-9, 1e-15])
def test_orbit_says_converged_exactly_when_the_residual_meets_tol(tol, capsys) -> None:
    argv = ["orbit", "--scenario", "canudas1995", "--tol", str(tol)]
    rc, out, _ = _run([*argv, "--json"], capsys)
    assert rc == 0
    res = json.loads(out)
    assert res["tol"] == tol and res["accept_tol"] == 1e-5
    assert res["converged"] == (res["residual"] <= tol)
    rc, out, _ = _run(argv, capsys)
    printed = float(re.search(r"residual ([0-9.e+-]+),", out).group(1))
    if printed <= tol:
        assert "  converged: residual" in out and f"<= tol {tol:g}" in out
    else:
        assert f"not converged to tol {tol:g}" in out
        assert res["found"] == (res["residual"] <= res["accept_tol"])


# --- ros_tools without a graph ---------------------------------------------------------------

@pytest.mark.parametrize("text", ["5.0", "5", "-3", "true", "False", "lugre", "[1.0, 2.5]",
                                  "[1, 2]", "[a, b]", "1e-9", "'5'", "{a: 1}"])
def test_param_values_are_typed_as_yaml_types_them(text) -> None:
    # the truth: YAML's own reading; a scalar keeps its type, anything else is the text
    y = yaml.safe_load(text)
    expected = y if isinstance(y, bool | int | float) or isinstance(y, list) else text
    assert parse_value(text) == expected and type(parse_value(text)) is type(expected)


def test_message_to_plain_keeps_every_field() -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.frame_id = "f"
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name="/monitor: joint1",
                                   values=[KeyValue(key="amplitude", value="0.07")])]
    plain = message_to_plain(msg)
    assert plain["header"]["frame_id"] == "f"
    (st,) = plain["status"]
    assert st["level"] == 1 and st["name"] == "/monitor: joint1"
    assert st["values"] == [{"key": "amplitude", "value": "0.07"}]
    assert list(st) == list(DiagnosticStatus.get_fields_and_field_types())


def test_an_os_error_on_a_users_path_is_one_line_without_errno(tmp_path, capsys,
                                                               monkeypatch) -> None:
    import lc_monitor.app.commands.demo as demo

    target = tmp_path / "missing" / "x.png"

    def write(args: object) -> int:
        target.write_text("x")  # what a late write into a vanished folder raises
        return 0

    monkeypatch.setattr(demo, "run", write)
    rc, _, err = _run(["demo"], capsys)
    assert rc == 2
    assert err.strip() == f"lcsim demo: error: {target}: No such file or directory"



# --- tools/ros-tools-venv.sh refuses bad arguments before building anything ------------------

@pytest.mark.parametrize(("args", "needle"), [
    ([], "usage:"),
    (["--ros2cli", "/nonexistent"], "--ros2cli needs --rosidl-runtime-py"),
    (["--ros2cli", "/nonexistent", "--rosidl-runtime-py", "/nonexistent"], "not a folder"),
    (["--bogus"], "unknown option --bogus"),
])
def test_ros_tools_script_refuses_bad_arguments(args, needle, tmp_path) -> None:
    import subprocess

    r = subprocess.run(["bash", str(ROOT / "tools" / "ros-tools-venv.sh"), *args],
                       capture_output=True, text=True, timeout=60, check=False,
                       cwd=tmp_path)
    assert r.returncode == 2 and needle in r.stderr, r.stderr
