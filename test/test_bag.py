"""Bag reading and ``lcsim analyze``: foreign bags, damaged files, user errors, online matching."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap_ros2.writer import Writer as Ros2Writer
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from lc_monitor.app.cli import main as lcsim
from lc_monitor.monitor import offline as an
from lc_monitor.params import flatten_params
from lc_monitor.recording.reader import open_bag
from lc_monitor.recording.writer import BagRecorder, message_definition

ROBOT_EPOCH = 1_700_000_000_000_000_000
A_ELBOW, F_ELBOW, MEAN_ELBOW = 0.02, 0.8, 0.5  # rad, Hz, rad
RATE = 100.0  # Hz


def foreign_bag(path: Path, seconds: float = 20.0) -> Path:
    """A bag as a robot would write it with the mcap-ros2-support writer: several joints,
    wall-clock stamps, no metadata.yaml, no QoS metadata, no scenario."""
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        schema = w.register_msgdef("sensor_msgs/msg/JointState",
                                   message_definition("sensor_msgs/msg/JointState"))
        for k in range(int(seconds * RATE)):
            t = k / RATE
            ns = ROBOT_EPOCH + round(t * 1e9)
            elbow = MEAN_ELBOW + A_ELBOW * math.sin(2 * math.pi * F_ELBOW * t)
            msg = {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                           "frame_id": ""},
                "name": ["base", "elbow", "wrist"],
                "position": [0.1, elbow, -0.3 + 1e-3 * t],
                "velocity": [0.0, 2 * math.pi * F_ELBOW * A_ELBOW
                             * math.cos(2 * math.pi * F_ELBOW * t), 1e-3],
                "effort": [1.0, 2.0, 3.0],
            }
            w.write_message("/robot/joint_states", schema, msg, log_time=ns + 1000)
        w.finish()
    return path


def measured(d: dict, key: str):
    """A measured value from an analysis dict, whatever nesting the core uses."""
    flat = flatten_params(d["offline"])
    for cand in (f"measured_{key}", f"measured.{key}", f"measurement.{key}", key):
        if cand in flat:
            return flat[cand]
    raise KeyError(key)


def test_foreign_bag_measured_against_the_sine(tmp_path: Path) -> None:
    path = foreign_bag(tmp_path / "robot.mcap")
    res = an.analyze_bag(path, topic="/robot/joint_states", joint="elbow")
    assert res.samples == 2000 and res.scenario_name is None
    assert res.first_stamp_ns == ROBOT_EPOCH  # header stamps, not the receive times
    d = res.to_dict()
    assert measured(d, "detected") in (True, "True", "true")
    assert measured(d, "amplitude") == pytest.approx(A_ELBOW, rel=5e-3)
    assert measured(d, "period") == pytest.approx(1 / F_ELBOW, rel=1e-3)
    # Joint by name, not by index: the drifting wrist has no cycle.
    wrist = an.analyze_bag(path, topic="/robot/joint_states", joint="wrist").to_dict()
    assert measured(wrist, "detected") in (False, "False", "false")
    # The only JointState topic is found without --topic; the first joint is the default.
    assert an.analyze_bag(path).joint == "base"


def test_foreign_bag_via_cli_json_and_report(tmp_path: Path, capsys) -> None:
    import json

    path = foreign_bag(tmp_path / "robot.mcap", seconds=12.0)
    rc = lcsim(["analyze", str(path), "--joint", "elbow", "--json",
                "--report", str(tmp_path / "rep")])
    out = capsys.readouterr().out
    assert rc == 0
    d = json.loads(out)
    assert d["joint"] == "elbow" and d["samples"] == 1200
    assert measured(d, "period") == pytest.approx(1 / F_ELBOW, rel=1e-3)
    html = (tmp_path / "rep" / "index.html").read_text()
    for png in ("timeseries.png", "phase.png", "spectrum.png"):
        assert png in html and (tmp_path / "rep" / png).stat().st_size > 1000


def our_bag(folder: Path, n: int = 400) -> Path:
    with BagRecorder(folder, chunk_size=2048) as rec:
        cid = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(n):
            m = JointState(name=["joint1"], position=[math.sin(k / 10)], velocity=[0.0],
                           effort=[0.0])
            m.header.stamp = Time(sec=k // 100, nanosec=(k % 100) * 10_000_000)
            rec.write(cid, serialize_message(m), k * 10_000_000)
    return folder


def _flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    for i in range(offset, offset + 16):
        data[i] ^= 0xA5
    path.write_bytes(bytes(data))


def _chunk_middle(path: Path) -> int:
    with open(path, "rb") as f:
        idx = make_reader(f).get_summary().chunk_indexes[1]
    return idx.chunk_start_offset + idx.chunk_length // 2


def damaged(tmp_path: Path, kind: str) -> Path:
    src = our_bag(tmp_path / "good") / "good_0.mcap"
    out = tmp_path / f"{kind}.mcap"
    if kind == "empty":
        out.write_bytes(b"")
    elif kind == "text":
        out.write_text("plant:\n  ros__parameters: {}\n")
    elif kind == "truncated":
        data = src.read_bytes()
        out.write_bytes(data[: int(len(data) * 0.6)])
    elif kind == "corrupted":
        shutil.copy(src, out)
        _flip(out, _chunk_middle(out))
    elif kind == "header-only":
        out.write_bytes(src.read_bytes()[:8])
    return out


@pytest.mark.parametrize(
    ("kind", "word"),
    [("empty", "empty"), ("text", "not an MCAP"), ("truncated", "truncated"),
     ("corrupted", "corrupted"), ("header-only", "truncated")],
)
def test_damaged_files_exit_2_with_one_line(tmp_path: Path, capsys, kind: str, word: str) -> None:
    path = damaged(tmp_path, kind)
    rc = lcsim(["analyze", str(path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("lcsim analyze: error:") and word in err
    assert "Traceback" not in err


def test_truncated_file_recovers_the_finished_chunks(tmp_path: Path) -> None:
    path = damaged(tmp_path, "truncated")
    bag = open_bag(path, recover=True)
    full = open_bag(tmp_path / "good")
    got = [m.data for m in bag.messages()]
    want = [m.data for m in full.messages()]
    assert 0 < len(got) < len(want) and got == want[: len(got)]
    assert lcsim(["analyze", str(path), "--recover"]) == 0


@pytest.mark.parametrize(
    ("argv", "word"),
    [(["--topic", "/nope"], "'/nope' is not in bag"),
     (["--joint", "knee"], "joint 'knee' is not in /joint_states"),
     (["--scenario", "no-such-scenario"], "no-such-scenario")],
)
def test_user_errors_exit_2(tmp_path: Path, capsys, argv: list[str], word: str) -> None:
    folder = our_bag(tmp_path / "b")
    rc = lcsim(["analyze", str(folder), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and word in err, err


def test_bad_folders_exit_2(tmp_path: Path, capsys) -> None:
    folder = our_bag(tmp_path / "b")
    meta = folder / "metadata.yaml"
    cases = []
    cases.append(tmp_path / "missing")
    (tmp_path / "nobag").mkdir()
    cases.append(tmp_path / "nobag")
    sq = tmp_path / "sqlite"
    sq.mkdir()
    (sq / "metadata.yaml").write_text(meta.read_text().replace("storage_identifier: mcap",
                                                               "storage_identifier: sqlite3"))
    cases.append(sq)
    bad = tmp_path / "badyaml"
    bad.mkdir()
    (bad / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    cases.append(bad)
    for path in cases:
        rc = lcsim(["analyze", str(path)])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, (path, err)


def test_real_entry_point_no_traceback_no_hang(tmp_path: Path) -> None:
    path = damaged(tmp_path, "corrupted")
    exe = shutil.which("lcsim") or ""
    argv = [exe] if exe else [sys.executable, "-m", "lc_monitor.app.cli"]
    proc = subprocess.run([*argv, "analyze", str(path)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def _diag(core, stamp_ns: int, tamper: bool = False, shift_ns: int = 0) -> DiagnosticArray:
    from lc_monitor.monitor.core import status_key_values

    status = core.status()
    values = status_key_values(status)
    level = DiagnosticStatus.WARN if status.level == "WARN" else DiagnosticStatus.OK  # as the node
    if tamper:  # change one published measured value
        values["measured_mean"] = "12345.0"
    if shift_ns:  # the status says another sample was the last
        values["last_stamp_ns"] = str(int(values["last_stamp_ns"]) + shift_ns)
    st = DiagnosticStatus(name="lc_monitor: joint1", message="x", hardware_id="joint1", level=level,
                          values=[KeyValue(key=k, value=v) for k, v in values.items()])
    # A second monitor, watching another joint, publishes in the same array: not ours.
    other = dict(values, measured_mean="999.0", detected="true")
    st2 = DiagnosticStatus(name="lc_monitor: joint9", message="y", hardware_id="joint9",
                           values=[KeyValue(key=k, value=v) for k, v in other.items()])
    arr = DiagnosticArray(status=[st, st2])
    arr.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return arr


def fake_predict(sections, name="online", revision=-1):
    """A fast stand-in for the DF prediction: a different cycle for every gain p."""
    from lc_monitor.monitor.core import Prediction

    p = float(sections["pid"]["p"])
    return Prediction(state="ok", amplitude=1e-3 * p, omega=2.0 + p, period=6.28 / (2.0 + p),
                      stable=True, reliable=True, method="fake", count=1, revision=revision)


def _stick_slip_unit(cycles):
    """A unit stick-slip wave at phase ``cycles`` (periods): flat at -1 and +1 for 40 % of the
    period each, a slip between (the monitor warns only for a cycle with stick phases)."""
    return np.interp(np.mod(cycles, 1.0), [0.0, 0.1, 0.5, 0.6, 1.0], [-1, 1, 1, -1, -1])


def _our_nodes_book(sections: dict):
    """The model book of a monitor beside our plant and pid nodes started with these scenario
    sections, after it fetched their parameters: the sections' values plus what the nodes
    declare besides (the plant's joint_type, a single-joint node's joint_name)."""
    from lc_monitor.monitor.joint_models import ModelBook

    book = ModelBook(plant_node="/plant", pid_node="/pid")
    plant = flatten_params(sections["plant"]["ros__parameters"])
    pid = flatten_params(sections["pid"]["ros__parameters"])
    plant.setdefault("joint_type", "prismatic")
    if "joints" not in plant:
        plant.setdefault("joint_name", "joint1")
        pid.setdefault("joint_name", "joint1")
    book.on_parameters("/plant", plant)
    book.on_parameters("/pid", pid)
    return book


def _bag_with_online_statuses(folder: Path, tamper: bool = False,
                              shift_ns: int = 0) -> tuple[Path, int]:
    """Our own bag as a run records it: the scenario, JointStates, a gain change on
    /parameter_events, and the statuses of a monitor core run the way the node runs it (its
    detector defaults, parameters of plant and pid only, predictions arriving 150 samples after
    they are asked for, as from the node's worker process)."""
    from lc_monitor.monitor.core import NODE_DETECTOR_DEFAULTS
    from lc_monitor.monitor.joints import JointMonitors
    from lc_monitor.scenario import load_scenario

    scen = load_scenario("paper")
    book = _our_nodes_book(scen.sections)
    mon = JointMonitors(["joint1"], detector=NODE_DETECTOR_DEFAULTS, book=book)
    core = mon.core("joint1")
    x = 1.0 + 0.01 * _stick_slip_unit(1.3 * np.arange(0, 12.0, 0.005))
    published = 0
    asked: tuple[int, tuple] | None = None
    with BagRecorder(folder, scenario_yaml=scen.to_yaml()) as rec:
        js = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        dg = rec.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        pe = rec.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
        for k, xk in enumerate(x):
            ns = k * 5_000_000
            m = JointState(name=["joint1"], position=[float(xk)], velocity=[0.0], effort=[0.0])
            m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            rec.write(js, serialize_message(m), ns)
            core.on_sample(ns, float(xk))
            if k == 1000:
                ev = ParameterEvent(node="/pid", changed_parameters=[
                    Parameter(name="p", value=ParameterValue(type=3, double_value=4.0))])
                rec.write(pe, serialize_message(ev), ns + 1)
                mon.models_changed(book.on_parameters("/pid", {"p": 4.0}))
            req = core.prediction_request()
            if req is not None and asked is None:
                asked = (k, req)
            if asked is not None and k - asked[0] >= 150:
                core.set_prediction(fake_predict(asked[1][1], revision=asked[1][0]))
                asked = None
            if k % 100 == 99:
                published += 1
                bad = tamper and published == 15
                rec.write(dg, serialize_message(_diag(core, ns, bad, shift_ns)), ns + 2)
    return folder, published


def test_offline_matches_online_statuses_by_samples(tmp_path: Path, monkeypatch) -> None:
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, published = _bag_with_online_statuses(tmp_path / "own")
    res = an.analyze_bag(folder)
    assert res.scenario_source == "bag" and res.parameter_changes == 1
    assert res.online_statuses == published and res.compared == published
    assert res.equal is True, res.mismatches[:3]
    assert res.unmatched == 0
    # The first status went out before the first prediction, one after the change carried the
    # old prediction: neither is a difference, both are counted.
    assert res.pending_predictions == 1 and res.stale_predictions == 1
    assert res.offline["predicted"]["amplitude"] == pytest.approx(4e-3)


def test_a_changed_online_value_is_reported(tmp_path: Path, capsys, monkeypatch) -> None:
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, _ = _bag_with_online_statuses(tmp_path / "own", tamper=True)
    rc = lcsim(["analyze", str(folder)])
    out = capsys.readouterr().out
    assert rc == 1 and "1 differences" in out and "measured_mean" in out


def test_parameter_values_decode() -> None:
    class V:
        def __init__(self, **kw):
            self.__dict__.update(kw)

    assert an.parameter_value(V(type=3, double_value=2.5)) == 2.5
    assert an.parameter_value(V(type=4, string_value="none")) == "none"
    assert an.parameter_value(V(type=8, double_array_value=(1.0, 2.0))) == [1.0, 2.0]
    assert an.parameter_value(V(type=0)) is None


def test_replay_schedule_and_bad_input() -> None:
    from lc_monitor.recording.replay import wall_offset

    assert wall_offset(3_000_000_000, 1_000_000_000, 2.0) == pytest.approx(1.0)
    assert wall_offset(500, 1_000, 1.0) == 0.0  # before the start: at once
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="rate"):
            wall_offset(0, 0, bad)


@pytest.mark.parametrize("kind", ["empty", "text", "truncated"])
def test_replay_of_a_bad_bag_exits_2_before_ros(tmp_path: Path, capsys, kind: str) -> None:
    rc = lcsim(["replay", str(damaged(tmp_path, kind))])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("lcsim replay: error:")




def test_no_predict_compares_measurements_only(tmp_path: Path, capsys, monkeypatch) -> None:
    """The online statuses carry predictions; --no-predict computes none offline, so only the
    measured values are compared: a complete bag is equal (exit 0), a changed measured value
    is still found (exit 1)."""
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, published = _bag_with_online_statuses(tmp_path / "own")
    assert lcsim(["analyze", str(folder), "--no-predict", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["compared"] == published and d["offline_equals_online"] is True
    assert d["offline"]["predicted"]["state"] != "ok"  # really no prediction offline
    folder, _ = _bag_with_online_statuses(tmp_path / "bad", tamper=True)
    assert lcsim(["analyze", str(folder), "--no-predict", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert [m for m in d["mismatches"] if "measured_mean" in m] == d["mismatches"]
    assert len(d["mismatches"]) == 1


def test_json_counts_agree_when_stamps_differ(tmp_path: Path, capsys, monkeypatch) -> None:
    """Statuses whose last stamp is not the offline one at that sample count are compared and
    different: compared, mismatches and offline_equals_online agree."""
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, published = _bag_with_online_statuses(tmp_path / "own", shift_ns=5_000_000)
    assert lcsim(["analyze", str(folder), "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["compared"] == published == len(d["mismatches"])
    assert d["offline_equals_online"] is False and d["unmatched_online_statuses"] == 0


def _gap_bag(folder: Path, gap: range) -> Path:
    with BagRecorder(folder) as rec:
        js = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(2000):
            if k in gap:
                continue
            ns = k * 5_000_000
            m = JointState(name=["joint1"], position=[0.01 * math.sin(k / 40)],
                           velocity=[0.0], effort=[0.0])
            m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            rec.write(js, serialize_message(m), ns)
    return folder


def test_gaps_reported_and_never_drawn_across(tmp_path: Path, capsys, monkeypatch) -> None:
    import matplotlib.axes

    folder = _gap_bag(tmp_path / "gap", range(700, 900))
    drawn: list[np.ndarray] = []
    real_plot = matplotlib.axes.Axes.plot

    def plot(self, *args, **kw):
        drawn.append(np.asarray(args[0], dtype=float))
        return real_plot(self, *args, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "plot", plot)
    assert lcsim(["analyze", str(folder), "--json", "--report", str(tmp_path / "rep")]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["gaps"] == 1 and d["longest_gap_s"] == pytest.approx(201 * 0.005)
    assert d["complete"] is False and d["samples"] == 1800
    t = drawn[0]  # the time series: one NaN, right after the last sample before the gap
    assert np.isnan(t).sum() == 1 and t[700] != t[700] and t[699] == pytest.approx(699 * 0.005)
    assert t[701] == pytest.approx(900 * 0.005)
    assert "1 gaps in the sample stamps" in (tmp_path / "rep" / "index.html").read_text()


def test_report_onto_a_file_exits_2(tmp_path: Path, capsys) -> None:
    folder = _gap_bag(tmp_path / "b", range(0))
    target = tmp_path / "taken.html"
    target.write_text("x")
    assert lcsim(["analyze", str(folder), "--report", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--report" in err[0] and "not a folder" in err[0]
    assert lcsim(["analyze", str(folder)]) == 0  # complete, nothing online to compare


# -- every joint of a bag (issue 13)
ARM = ("joint1", "joint2", "joint3")


def _arm_sections() -> dict:
    """A multi-joint scenario (the shared format) from the paper scenario: joint2 heavier and
    with its own p."""
    from lc_monitor.scenario import load_scenario

    paper = load_scenario("paper").sections
    plant = dict(paper["plant"]["ros__parameters"], joints=list(ARM[:2]))
    plant.pop("joint_name", None)
    plant["joint2"] = {"mass": 2.0}
    pid = dict(paper["pid"]["ros__parameters"], joints=list(ARM[:2]))
    pid.pop("joint_name", None)
    pid["joint2"] = {"p": 9.0}
    return {"plant": {"ros__parameters": plant}, "pid": {"ros__parameters": pid},
            "monitor": {"ros__parameters": {"joints": []}},
            "lcsim": {"ros__parameters": {"duration": 10.0}}}


def _arm_bag(folder: Path, *, tamper_joint: str | None = None, topic: str = "/joint_states",
             node: str = "/monitor") -> tuple[Path, dict[str, int]]:
    """A recording of a multi-joint monitor as the node runs it: JointMonitors over a 3-joint
    JointState (joint1 hunting, joint2 still, joint3 slow), watching joint1, joint2 and a
    misspelled 'joint_3'; statuses per joint every 100 messages with their receipt-time levels,
    the last ones after the stream stopped (STALE); the multi-joint scenario stored."""
    from lc_monitor.monitor.core import NODE_DETECTOR_DEFAULTS
    from lc_monitor.monitor.joints import JointMonitors

    sections = _arm_sections()
    mon = JointMonitors(["joint1", "joint2", "joint_3"], detector=NODE_DETECTOR_DEFAULTS,
                        stale_timeout=1.0, book=_our_nodes_book(sections))
    published: dict[str, int] = {}
    levels = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
              DiagnosticStatus.STALE)

    def publish(rec, dg, now_ns: int) -> None:
        for j in mon.joints:  # the node's worker: predictions arrive at once here
            req = mon.core(j).prediction_request()
            if req is not None:
                mon.core(j).set_prediction(fake_predict(req[1], revision=req[0]))
        arr = DiagnosticArray()
        for st in mon.statuses(now_ns * 1e-9):
            values = st.key_values()
            if st.joint == tamper_joint and published.get(st.joint, 0) == 3:
                values["measured_mean"] = "12345.0"
            arr.status.append(DiagnosticStatus(
                level=levels[st.level], name=f"{node}: {st.joint}", message=st.message,
                hardware_id=st.joint, values=[KeyValue(key=k, value=v)
                                              for k, v in values.items()]))
            published[st.joint] = published.get(st.joint, 0) + 1
        rec.write(dg, serialize_message(arr), now_ns)

    text = yaml.safe_dump(sections)
    with BagRecorder(folder, scenario_yaml=text) as rec:
        js = rec.add_topic(topic, "sensor_msgs/msg/JointState")
        cmd = rec.add_topic(topic.replace("joint_states", "joint_commands"),
                            "sensor_msgs/msg/JointState")
        dg = rec.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for k in range(2400):
            ns = 1_000_000_000 + k * 5_000_000
            t = k * 0.005
            pos = [1.0 + 0.01 * _stick_slip_unit(1.3 * t), 0.5, 0.1 * t]
            m = JointState(name=list(ARM), position=pos, velocity=[0.0] * 3, effort=[0.0] * 3)
            m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            rec.write(js, serialize_message(m), ns)
            rec.write(cmd, serialize_message(m), ns + 1)
            mon.on_message(ns, tuple(ARM), pos, ns * 1e-9)
            if k % 100 == 99:
                publish(rec, dg, ns + 2)
        for extra in (2, 3):  # the robot stopped: STALE statuses, values of the last samples
            publish(rec, dg, ns + extra * 1_000_000_000)
    return folder, published


def test_every_joint_analysed_against_its_own_statuses(tmp_path: Path, capsys,
                                                       monkeypatch) -> None:
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, published = _arm_bag(tmp_path / "arm")
    assert lcsim(["analyze", str(folder), "--json", "--report", str(tmp_path / "rep")]) == 0
    d = json.loads(capsys.readouterr().out)
    html = (tmp_path / "rep" / "index.html").read_text()
    for j in ARM:  # a section per joint, its figures prefixed by the joint
        assert f"<h2>{j}</h2>" in html and (tmp_path / "rep" / f"{j}-timeseries.png").exists()
    assert "joint_3" in html and "not in /joint_states" in html
    assert d["topic"] == "/joint_states"  # /joint_commands is a JointState too
    assert set(d["joints"]) == set(ARM) and d["joints_equal"] is True
    for j in ("joint1", "joint2"):
        r = d["joints"][j]
        assert r["compared"] == published[j] and r["offline_equals_online"] is True
        assert r["online_levels"]["STALE"] == 2 and r["online_levels_not_compared"] == 2
    # each joint's model is its own (the multi-joint scenario split as the node splits it)
    assert d["joints"]["joint1"]["offline"]["predicted"]["amplitude"] == pytest.approx(3e-3)
    assert d["joints"]["joint2"]["offline"]["predicted"]["amplitude"] == pytest.approx(9e-3)
    assert d["joints"]["joint1"]["offline"]["level"] == "WARN"
    assert d["joints"]["joint2"]["offline"]["level"] == "OK"
    # joint3 was not watched online; the misspelled joint only has (ERROR) statuses online
    assert d["joints"]["joint3"]["online_statuses"] == 0
    miss = d["online_only_joints"]["joint_3"]
    assert miss["statuses"] == published["joint_3"] and miss["level"] == "STALE"
    assert lcsim(["analyze", str(folder)]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith("  joint")}
    assert set(rows) == {"joint", "joint1", "joint2", "joint3", "joint_3"}
    assert "WARN" in rows["joint1"] and " m, " in rows["joint1"] and "yes" in rows["joint1"]
    assert "not in /joint_states" in rows["joint_3"]


def test_a_difference_in_one_joint_fails_the_bag(tmp_path: Path, capsys, monkeypatch) -> None:
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, _ = _arm_bag(tmp_path / "arm", tamper_joint="joint2")
    assert lcsim(["analyze", str(folder)]) == 1
    out = capsys.readouterr().out
    assert "online monitor, joint2: 1 differences" in out and "measured_mean" in out
    assert lcsim(["analyze", str(folder), "--joint", "joint1"]) == 0  # that joint is equal
    capsys.readouterr()


def test_namespaced_topic_found_and_several_listed(tmp_path: Path, capsys,
                                                   monkeypatch) -> None:
    from lc_monitor.monitor import core as monitor_core

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    folder, _ = _arm_bag(tmp_path / "ns", topic="/arm1/joint_states", node="/arm1/monitor")
    assert lcsim(["analyze", str(folder), "--json", "--no-predict"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["topic"] == "/arm1/joint_states" and d["joints_equal"] is True
    two = tmp_path / "two"
    with BagRecorder(two) as rec:
        for name in ("/arm1/joint_states", "/arm2/joint_states"):
            cid = rec.add_topic(name, "sensor_msgs/msg/JointState")
            rec.write(cid, serialize_message(JointState(name=["a"], position=[0.0],
                                                        velocity=[0.0], effort=[0.0])), 1)
    assert lcsim(["analyze", str(two)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/arm1/joint_states, /arm2/joint_states" in err
    assert "--topic" in err


# -- references (issue 13 item 6)
def _reference_bag(folder: Path) -> Path:
    """A robot's bag with its joints' references, no monitor: ``wrist`` dwells at each end of
    a commanded back-and-forth (its reference moves with it), ``roll`` oscillates smoothly
    around a constant reference; the references on /reference_states (JointState) and roll's on
    /setpoint (Float64) too."""
    from std_msgs.msg import Float64

    with BagRecorder(folder) as rec:
        js = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        refs = rec.add_topic("/reference_states", "sensor_msgs/msg/JointState")
        sp = rec.add_topic("/setpoint", "std_msgs/msg/Float64")
        rec.write(sp, serialize_message(Float64(data=0.2)), ROBOT_EPOCH - 1)
        for k in range(4000):
            ns = ROBOT_EPOCH + k * 5_000_000
            t = k * 0.005
            wrist = 0.4 + 0.25 * float(_stick_slip_unit(t / 1.5))
            roll = 0.2 + 0.01 * math.sin(2 * math.pi * t / 1.5)
            stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            r = JointState(name=["wrist", "roll"], position=[wrist, 0.2], velocity=[0.0] * 2,
                           effort=[0.0] * 2)
            r.header.stamp = stamp
            rec.write(refs, serialize_message(r), ns)
            m = JointState(name=["wrist", "roll"], position=[wrist, roll],
                           velocity=[math.nan] * 2, effort=[0.0] * 2)
            m.header.stamp = stamp
            rec.write(js, serialize_message(m), ns + 1)
    return folder


def test_a_recorded_reference_topic_is_replayed(tmp_path: Path, capsys) -> None:
    """Only the references tell these two right: without them the dwelling commanded wrist
    warns and the smoothly hunting roll is OK; replaying /reference_states (by joint name) or
    /setpoint (Float64, the analysed joint) gives the verdicts the references define."""
    folder = _reference_bag(tmp_path / "refs")
    plain = an.analyze_joints(folder, predict=False)
    assert {j: r.offline["level"] for j, r in plain.joints.items()} == {
        "wrist": "WARN", "roll": "OK"}
    assert plain.topic == "/joint_states" and plain.joints["roll"].reference is None
    got = an.analyze_joints(folder, predict=False, reference_topic="/reference_states")
    for joint, (level, why) in {"wrist": ("OK", "follows the reference"),
                                "roll": ("WARN", "oscillation around a constant")}.items():
        r = got.joints[joint]
        assert r.offline["level"] == level, (joint, r.offline["hunting"])
        assert r.offline["hunting"]["reason"].startswith(why)
        assert r.reference == "/reference_states" and r.references == 4000
    one = an.analyze_bag(folder, joint="roll", predict=False, reference_topic="setpoint")
    assert one.offline["level"] == "WARN" and one.reference == "/setpoint"
    assert lcsim(["analyze", str(folder), "--json", "--no-predict", "--reference",
                  "/reference_states"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["joints"]["wrist"]["offline"]["level"] == "OK"
    assert lcsim(["analyze", str(folder), "--reference", "/nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_a_given_scenario_replaces_what_our_nodes_declared_but_not_later_changes(
        tmp_path: Path, monkeypatch) -> None:
    """--scenario stands for the loop the nodes were started with: their recorded declarations
    (new parameters at start-up) do not undo it, a recorded change still applies; neither is
    counted as a change unless it is one."""
    from lc_monitor.monitor import core as monitor_core
    from lc_monitor.scenario import load_scenario

    monkeypatch.setattr(monitor_core, "predict_sections", fake_predict)
    scen = load_scenario("paper")
    folder = tmp_path / "decl"
    with BagRecorder(folder, scenario_yaml=scen.to_yaml()) as rec:
        js = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        pe = rec.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
        decl = ParameterEvent(node="/pid", new_parameters=[
            Parameter(name="p", value=ParameterValue(type=3, double_value=3.0)),
            Parameter(name="joint_name", value=ParameterValue(type=4, string_value="joint1"))])
        rec.write(pe, serialize_message(decl), 1)
        for k in range(400):
            ns = 10 + k * 5_000_000
            m = JointState(name=["joint1"], position=[0.0], velocity=[0.0], effort=[0.0])
            m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            rec.write(js, serialize_message(m), ns)
            if k == 200:
                ev = ParameterEvent(node="/pid", changed_parameters=[
                    Parameter(name="i", value=ParameterValue(type=3, double_value=5.0))])
                rec.write(pe, serialize_message(ev), ns + 1)
    stored = an.analyze_bag(folder)
    assert stored.parameter_changes == 1 and "gains p=3, i=5, d=6" in stored.model
    given = an.analyze_bag(folder, scenario=load_scenario("paper", ["pid.p=7"]))
    assert given.parameter_changes == 1 and "gains p=7, i=5, d=6" in given.model, given.model
    assert given.offline["predicted"]["amplitude"] == pytest.approx(7e-3)
