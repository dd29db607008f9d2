"""JointMonitors without DDS: joints, levels, units, models from a ModelBook, references,
bounded state.

Regression tests of issue 13's monitor defects: a misspelled joint stayed OK "no limit cycle"
with samples = 0, no publisher at all was OK, a stopped stream kept its last WARN for ever,
units were metres whatever the joint.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lc_monitor.app.bench.measure import deep_size
from lc_monitor.measure import measure_limit_cycle
from lc_monitor.monitor.core import NODE_DETECTOR_DEFAULTS, MonitorCore, status_key_values
from lc_monitor.monitor.joint_models import ModelBook
from lc_monitor.monitor.joints import (
    ERROR,
    MAX_LAYOUTS,
    OK,
    STALE,
    WARN,
    JointMonitors,
    parse_joint_types,
    topic_tokens,
    urdf_joint_types,
    watched_joints,
)
from lc_monitor.params import flatten_params
from lc_monitor.scenario import joint_sections, scenario_from_sections

DT_NS = 5_000_000
NAMES = ("shoulder", "elbow_joint", "wrist")


def _wave(k: int) -> tuple[float, float, float]:
    """Sample k of three joints: still, a 1.5 s stick-slip wave of 0.05 (flat at each end for
    40 % of the period: hunting), a slow drift."""
    t = k * DT_NS * 1e-9
    ph = (t / 1.5) % 1.0
    slip = float(np.interp(ph, [0.0, 0.1, 0.5, 0.6, 1.0], [-1.0, 1.0, 1.0, -1.0, -1.0]))
    return 0.3, 1.0 + 0.05 * slip, -0.2 + 1e-3 * t


def _feed(mon: JointMonitors, n: int, *, t0: float = 0.0, names=NAMES, k0: int = 0) -> float:
    """n messages at 200 Hz of receipt time from t0; return the last receipt time."""
    now = t0
    for k in range(k0, k0 + n):
        now = t0 + (k - k0) * 0.005
        mon.on_message(k * DT_NS, names, _wave(k), now)
    return now


def test_each_joint_equals_its_own_core_fed_alone():
    """One decoded message feeds every watched core; each must end exactly where a core fed
    with that joint's samples alone ends (and the batch measurement)."""
    mon = JointMonitors(list(NAMES), detector=NODE_DETECTOR_DEFAULTS)
    now = _feed(mon, 4000)
    by_joint = {s.joint: s for s in mon.statuses(now)}
    for i, joint in enumerate(NAMES):
        alone = MonitorCore(detector=NODE_DETECTOR_DEFAULTS)
        for k in range(4000):
            alone.on_sample(k * DT_NS, _wave(k)[i])
        assert status_key_values(by_joint[joint].status) == status_key_values(alone.status())
    ns = np.arange(4000) * DT_NS
    batch = measure_limit_cycle(ns * 1e-9, np.array([_wave(k)[1] for k in range(4000)]),
                                **NODE_DETECTOR_DEFAULTS)
    assert by_joint["elbow_joint"].status.measured == batch
    assert by_joint["elbow_joint"].level == WARN and by_joint["shoulder"].level == OK


def test_misspelled_joint_is_error_listing_the_joints_present_with_a_close_match():
    mon = JointMonitors(["shoulder", "elbow", "knee"], stale_timeout=1.0)
    now = _feed(mon, 100)
    st = {s.joint: s for s in mon.statuses(now)}
    assert st["shoulder"].level == OK and st["shoulder"].status.samples == 100
    for joint in ("elbow", "knee"):
        assert st[joint].level == ERROR and st[joint].status.samples == 0
        assert st[joint].message.startswith(f"joint {joint!r} not in joint_states (present: "
                                            "shoulder, elbow_joint, wrist")
    assert "did you mean 'elbow_joint'?" in st["elbow"].message
    assert "did you mean" not in st["knee"].message  # nothing close


def test_nothing_received_is_stale_never_ok():
    mon = JointMonitors(["elbow"])
    (st,) = mon.statuses(5.0, publishers=0)
    assert st.level == STALE and st.message == ("no sample yet: nothing received on "
                                                "joint_states (no publisher)")
    (st,) = mon.statuses(5.0, publishers=2)
    assert st.level == STALE and "no publisher" not in st.message
    every = JointMonitors([])
    (st,) = every.statuses(0.0)
    assert st.joint == "" and st.level == STALE and "watching every joint" in st.message


def test_stopped_stream_is_stale_after_the_timeout_with_the_last_values():
    mon = JointMonitors(list(NAMES), detector=NODE_DETECTOR_DEFAULTS, stale_timeout=2.0)
    now = _feed(mon, 4000)
    before = {s.joint: s for s in mon.statuses(now)}
    assert before["elbow_joint"].level == WARN
    within = {s.joint: s.level for s in mon.statuses(now + 1.9)}
    assert within == {j: before[j].level for j in NAMES}
    after = {s.joint: s for s in mon.statuses(now + 2.5)}
    for joint in NAMES:
        assert after[joint].level == STALE
        assert after[joint].message.startswith("no sample for 2.5 s (last: ")
        assert after[joint].key_values() == before[joint].key_values()  # values kept
    # samples again: the data decides again
    _feed(mon, 10, t0=now + 3.0, k0=4000)
    assert {s.joint: s.level for s in mon.statuses(now + 3.05)}["elbow_joint"] == WARN


def test_a_joint_in_the_messages_whose_samples_are_refused_is_stale_saying_why():
    warned: list[str] = []
    mon = JointMonitors(["elbow_joint"], warn=warned.append)
    mon.on_message(DT_NS, NAMES, (0.0, math.nan, 0.0), 0.0)
    (st,) = mon.statuses(0.1)
    assert st.level == STALE and "no usable sample yet" in st.message and "nan" in st.message
    mon.on_message(2 * DT_NS, NAMES, (0.0, 1.0), 0.2)  # two positions for three names
    assert "3 names and 2 positions" in warned[-1]
    mon.on_message(3 * DT_NS, NAMES, (0.0, 1.0, 0.0), 0.3)
    mon.on_message(3 * DT_NS, NAMES, (0.0, 1.0, 0.0), 0.4)  # duplicate stamp
    assert "duplicate stamp" in warned[-1] and mon.core("elbow_joint").samples == 1


def test_every_joint_followed_as_it_appears_and_bounded():
    mon = JointMonitors([], max_joints=4)
    mon.on_message(0, ("a", "b"), (0.0, 0.0), 0.0)
    mon.on_message(DT_NS, ("a", "b", "c"), (0.0, 0.0, 0.0), 0.01)
    assert mon.joints == ("a", "b", "c") and mon.core("c").samples == 1
    for k in range(100):  # a stream of ever new names
        mon.on_message((k + 2) * DT_NS, (f"x{k}",), (0.0,), 0.02 + k * 0.01)
    assert len(mon.joints) == 4 and mon.joints_not_followed == 99
    assert len(mon._layouts) <= MAX_LAYOUTS
    # a joint that left the messages is an ERROR while the others arrive
    mon.on_message(200 * DT_NS, ("a",), (0.0,), 5.0)
    st = {s.joint: s.level for s in mon.statuses(5.0)}
    assert st["a"] == OK and st["b"] == ERROR


def test_state_stays_bounded_over_a_long_six_joint_stream():
    names = tuple(f"j{i}" for i in range(6))
    mon = JointMonitors(list(names), detector=NODE_DETECTOR_DEFAULTS)
    rng = np.random.default_rng(3)
    noise = rng.normal(scale=1e-5, size=1024).tolist()

    def run(k0: int, n: int) -> None:
        for k in range(k0, k0 + n):
            x = 0.05 * math.sin(k * 0.02)
            mon.on_message(k * DT_NS, names, [x + noise[(k + i) % 1024] for i in range(6)],
                           k * 0.005)

    run(0, 20_000)
    early = deep_size(mon)
    later = []
    for k0 in range(20_000, 100_000, 20_000):
        run(k0, 20_000)
        later.append(deep_size(mon))
    # The size wanders by tens of kB (which floats and ints the deques hold, the hunting
    # classifier's bins filling and merging within each cycle); state that grew per sample
    # would add >= 8 bytes x 6 joints x 80 000 messages = 3.8 MB.
    assert max(later) <= 1.5 * early, (early, later)


def test_units_parameter_over_urdf_over_plant_else_unknown():
    urdf = ('<robot name="r"><joint name="a" type="continuous"/><joint name="b" '
            'type="prismatic"/><joint name="c" type="fixed"/>'
            '<transmission name="t"><joint name="a"/></transmission></robot>')
    book = ModelBook(plant_node="/plant")
    mon = JointMonitors(["a", "b", "c", "d"], joint_types={"b": "revolute"}, book=book)
    assert mon.joint_type("a") == (None, "")
    mon.set_urdf(urdf)
    assert [mon.joint_type(j) for j in "abcd"] == [("revolute", "urdf"),
                                                  ("revolute", "parameter"), (None, ""),
                                                  (None, "")]
    # our plant says d's type: its units, even without gains (no model to predict with)
    assert mon.models_changed(book.on_parameters("/plant", {"joint_name": "d",
                                                            "joint_type": "prismatic"})) == ["d"]
    assert mon.joint_type("d") == ("prismatic", "/plant")
    assert mon.core("d").prediction.state == "no_model"
    with pytest.raises(ValueError, match="not well-formed"):
        mon.set_urdf("<robot><joint")
    assert mon.joint_type("a") == ("revolute", "urdf")  # the previous URDF still holds
    # the messages say it
    for k in range(1000):
        mon.on_message(k * DT_NS, ("a", "b", "c", "d"), [math.sin(k / 30)] * 4, k * 0.005)
    msg = {s.joint: s.message for s in mon.statuses(5.0)}
    assert "amplitude 1 rad" in msg["a"] and "(units unknown)" in msg["c"]
    assert "amplitude 1 m," in msg["d"]
    assert {s.joint: s.key_values()["joint_type"] for s in mon.statuses(5.0)} == {
        "a": "revolute", "b": "revolute", "c": "", "d": "prismatic"}


@pytest.mark.parametrize(("text", "word"), [
    ("", "not well-formed"), ("<urdf/>", "root element must be <robot>"),
    ("x" * (17 << 20), "over the"), ("<robot><joint name='a' type='x'></robot>", "XML")])
def test_bad_urdf_is_a_value_error(text, word):
    with pytest.raises(ValueError, match=word):
        urdf_joint_types(text)


def test_joint_types_entries_and_timeouts_checked():
    assert parse_joint_types(["a=prismatic", "b=c=continuous"]) == {
        "a": "prismatic", "b=c": "continuous"}
    for bad, word in (("elbow", "JOINT=TYPE"), ("elbow=fixed", "fixed"), ("=revolute", "JOINT")):
        with pytest.raises(ValueError, match=word):
            parse_joint_types([bad])
    for bad in (0.0, -1.0, math.inf, math.nan, "x"):
        with pytest.raises(ValueError, match="stale_timeout"):
            JointMonitors(["a"], stale_timeout=bad)


def test_watched_joints_joints_win_over_joint_name():
    assert watched_joints(["a", "b"], "c") == ("a", "b")
    assert watched_joints([], "c") == ("c",) and watched_joints([""], "c") == ("c",)
    assert watched_joints([], "") == ()


def test_topic_tokens_are_valid_and_distinct():
    from rclpy.validate_topic_name import validate_topic_name

    names = ["elbow", "wrist-1", "wrist_1", "2nd", "", "a b", "ä", "{x}", "~", "a/b"]
    toks = topic_tokens(names)
    assert len(set(toks.values())) == len(names)
    for tok in toks.values():
        validate_topic_name(f"~/{tok}/measured/amplitude")  # raises when invalid
    assert toks["elbow"] == "elbow"


SHARED = {"mass": 1.0, "joint_type": "revolute", "control_period": 0.005,
          "friction": {"model": "coulomb", "F_c": 0.5}}
GAINS = {"p": 3.0, "i": 1.0, "d": 0.5}


def _scenario(sections: dict, name: str = "x"):
    return scenario_from_sections({k: {"ros__parameters": v} for k, v in sections.items()}, name)


def test_multi_joint_node_parameters_give_each_joint_the_scenario_files_split():
    """The ROS parameter names of a multi-joint plant/pid (<joint>.<key> over shared keys)
    give each joint's core the loop that joint_sections makes of the same scenario."""
    plant = {"joints": ["a", "b"], **SHARED,
             "b": {"mass": 0.3, "friction": {"model": "paper", "F_s": 2.0}}}
    pid = {"joints": ["a", "b"], **GAINS, "setpoint": 0.0, "b": {"p": 9.0}}
    sections = {"plant": {"ros__parameters": plant}, "pid": {"ros__parameters": pid}}
    book = ModelBook(plant_node="/plant", pid_node="/pid")
    mon = JointMonitors(["a", "b"], book=book)
    mon.models_changed(book.on_parameters("/plant", flatten_params(plant)))  # as the services
    mon.models_changed(book.on_parameters("/pid", flatten_params(pid)))      # report them
    for joint in ("a", "b"):
        want = scenario_from_sections(joint_sections(sections, joint), joint)
        _, got = mon.core(joint).prediction_request()
        got = _scenario(got)
        for attr in ("mass", "friction_model", "gains", "control_period", "joint_type"):
            assert getattr(got, attr) == getattr(want, attr), (joint, attr)
        assert dict(got.friction_params) == dict(want.friction_params)  # replaced whole
    assert mon.core("b").prediction_request()[1]["plant"]["friction"] == {
        "model": "paper", "F_s": 2.0}


def test_each_joint_core_gets_its_own_model_and_single_joint_nodes_only_theirs():
    book = ModelBook(plant_node="/plant", pid_node="/pid")
    mon = JointMonitors(["a", "b"], book=book)
    assert {j: mon.core(j).prediction.state for j in "ab"} == {"a": "no_model", "b": "no_model"}
    mon.models_changed(book.on_parameters("/plant", flatten_params(
        {"joints": ["a", "b"], **SHARED, "b": {"mass": 0.3}})))
    mon.models_changed(book.on_parameters("/pid", {"joint_name": "a", **GAINS}))
    req_a = mon.core("a").prediction_request()
    assert req_a[1]["plant"]["mass"] == 1.0 and req_a[1]["pid"]["p"] == 3.0
    # b: mechanics but no gains (the single-joint pid runs a only): no model, said
    assert mon.core("b").prediction_request() is None
    st = mon.core("b").status()
    assert st.predicted.state == "no_model" and "prediction: no model for b (" in st.message
    assert mon.models_changed(book.on_parameters("/pid", {"joint_name": "b"})) == ["a", "b"]
    assert mon.core("a").prediction_request() is None  # a lost its gains
    assert mon.core("a").prediction.state == "no_model"
    assert mon.core("b").prediction_request()[1]["pid"]["p"] == 3.0
    # a joint that appears later gets the model the book has for it
    mon.set_joints(["a", "b", "c"])
    assert mon.core("c").prediction_request() is None
    assert mon.core("c").prediction.reason.startswith("no model for c (")
    assert "c" in book.joints  # the book was told the watched joints


def test_multi_joint_plant_types_each_joint():
    """A multi-joint plant's shared joint_type and a joint's own <joint>.joint_type give each
    joint its units (below the monitor's parameter and the URDF)."""
    book = ModelBook(plant_node="/plant")
    mon = JointMonitors(["a", "b", "c"], book=book)
    mon.models_changed(book.on_parameters("/plant", flatten_params(
        {"joints": ["a", "b"], **SHARED, "b": {"joint_type": "prismatic"}})))
    assert [mon.joint_type(j) for j in "abc"] == [("revolute", "/plant"),
                                                 ("prismatic", "/plant"), (None, "")]
    mon.set_urdf('<robot name="r"><joint name="b" type="continuous"/></robot>')
    assert mon.joint_type("b") == ("revolute", "urdf")


def test_every_joint_followed_gets_its_model_and_the_book_is_told():
    """Watching every joint, a joint that appears in the messages gets its model from the
    file at once, and the book then knows it is watched."""
    book = ModelBook(plant_node="/plant", pid_node="/pid")
    book.on_parameters("/plant", {"joint_name": "b", **flatten_params(SHARED)})
    book.on_parameters("/pid", {"joint_name": "b", **GAINS})
    mon = JointMonitors([], book=book)
    mon.on_message(0, ("a", "b"), (0.0, 0.0), 0.0)
    assert mon.core("b").prediction_request() is not None
    assert mon.core("a").prediction.state == "no_model"
    assert set(book.joints) >= {"a", "b"}


def test_references_held_per_joint_and_logged_for_a_replay():
    """A reference reaches the named joint's core (a constant one makes its cycle hunting,
    whatever the shape); each change of the held value is logged with the stamp after which it
    applies, and replaying that log before the same samples gives the same status."""
    def wave(k: int) -> float:  # a smooth 1.5 s sinusoid: commanded without a reference
        return 1.0 + 0.05 * math.sin(2 * math.pi * k * 0.005 / 1.5)

    mon = JointMonitors(["a", "b"], detector=NODE_DETECTOR_DEFAULTS, log_references=True)
    mon.on_reference(("a", "zz"), (1.0, 5.0))  # before any sample; zz is not watched
    mon.on_reference(("a",), (1.0,))  # the same value: nothing to log
    for k in range(4000):
        mon.on_message(k * DT_NS, ("a", "b"), (wave(k), wave(k)), k * 0.005)
        if k in (1000, 1001):
            mon.on_reference(("b", "a"), (math.nan, 1.0))  # b: none; a: held already
    log = mon.take_reference_log()
    assert log == [("a", -1, 1.0)] and mon.take_reference_log() == []
    st = {s.joint: s.status for s in mon.statuses(20.0)}
    assert st["a"].hunting.verdict == "hunting" and st["a"].level == "WARN"
    assert st["a"].hunting.reason.startswith("oscillation around a constant reference")
    assert st["b"].hunting.verdict == "commanded" and st["b"].level == "OK"
    # a moving reference that follows the motion: commanded, logged sample by sample
    mon2 = JointMonitors(["a"], detector=NODE_DETECTOR_DEFAULTS, log_references=True)
    for k in range(4000):
        mon2.on_reference(("a",), (wave(k),))
        mon2.on_message(k * DT_NS, ("a",), (wave(k),), k * 0.005)
    log2 = mon2.take_reference_log()
    assert len(log2) == 4000 and log2[0] == ("a", -1, wave(0))
    assert [after for _, after, _ in log2[1:4]] == [0, DT_NS, 2 * DT_NS]
    (st2,) = mon2.statuses(20.0)
    assert st2.status.hunting.verdict == "commanded"
    assert st2.status.hunting.reason.startswith("follows the reference")
    # the replay: the log applied before the first sample stamped after it (what analyze does)
    core = MonitorCore(detector=NODE_DETECTOR_DEFAULTS)
    pending = list(log2)
    for k in range(4000):
        while pending and pending[0][1] < k * DT_NS:
            _, after, v = pending.pop(0)
            core.on_reference(after, v)
        core.on_sample(k * DT_NS, wave(k))
    assert status_key_values(core.status()) == status_key_values(st2.status)


def test_a_huge_reference_is_refused_with_a_warning():
    warned: list[str] = []
    mon = JointMonitors(["a"], warn=warned.append, log_references=True)
    mon.on_reference(("a",), (2.0,))
    mon.on_reference(("a",), (1e300,))
    log = mon.take_reference_log()
    assert "beyond" in warned[-1] and log[0] == ("a", -1, 2.0) and math.isnan(log[1][2])
