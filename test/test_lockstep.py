"""friction_plant.lockstep: the plant node's state machine, driven by plain Python (no DDS)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from friction_plant.lockstep import STARTUP_SETTLE, NodeConfig, Stepper
from friction_plant.models import make_model
from friction_plant.plant import Plant, PlantParams

PERIOD = 0.005
PERIOD_NS = 5_000_000


class WallClock:
    """A settable monotonic clock."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _plant() -> Plant:
    return Plant(PlantParams(mass=1.0), make_model("coulomb", F_c=0.5))


def _cfg(**kw) -> NodeConfig:
    base = dict(control_period=PERIOD, x0=0.0, v0=0.0, joint_name="joint1",
                clock_mode="lockstep", command_timeout=0.0, lockstep_timeout=0.5,
                publish_friction=True, wait_for_subscribers=1, end_time=0.0)
    base.update(kw)
    return NodeConfig(**base)


def _started(cfg: NodeConfig) -> tuple[Stepper, WallClock]:
    clock = WallClock()
    s = Stepper(cfg, _plant(), clock=clock)
    assert s.tick(lambda: True) is False
    clock.t += STARTUP_SETTLE + 1e-9
    assert s.tick(lambda: True) is True
    s.notices.clear()
    return s, clock


def _texts(s: Stepper) -> list[str]:
    out = [n[1] for n in s.notices]
    s.notices.clear()
    return out


def test_start_waits_for_matching_to_hold_for_the_settle_time() -> None:
    clock = WallClock()
    s = Stepper(_cfg(), _plant(), clock=clock)
    ready = [False]
    assert not s.tick(lambda: ready[0])
    ready[0] = True
    assert not s.tick(lambda: ready[0])
    clock.t += STARTUP_SETTLE / 2
    ready[0] = False  # a match lost restarts the settle time
    assert not s.tick(lambda: ready[0])
    ready[0] = True
    assert not s.tick(lambda: ready[0])
    clock.t += STARTUP_SETTLE * 0.99
    assert not s.tick(lambda: ready[0]) and not s.started
    clock.t += STARTUP_SETTLE * 0.02
    assert s.tick(lambda: ready[0]) and s.started
    assert (s.k, s.stamp_ns(), s.u_applied) == (0, 0, 0.0)
    assert _texts(s) == ["subscribers matched: t = 0"]


def test_only_the_awaited_stamp_advances_and_the_plant_integrates_those_efforts() -> None:
    s, _ = _started(_cfg())
    ref = _plant()
    efforts = [1.0, 2.0, -0.5, 0.75]
    for k, u in enumerate(efforts):
        assert not s.command((k + 1) * PERIOD_NS, ("joint1",), [9.0])   # from the future
        if k:
            assert not s.command((k - 1) * PERIOD_NS, ("joint1",), [9.0])  # late answer
        assert s.k == k
        assert s.command(k * PERIOD_NS, ("joint1",), [u])
        assert not s.command(k * PERIOD_NS, ("joint1",), [9.0])  # a duplicate: now stale
        ref.step(u, PERIOD)
        assert (s.k, s.stamp_ns(), s.u_applied) == (k + 1, (k + 1) * PERIOD_NS, u)
        assert s.plant.get_state_vector().tolist() == ref.get_state_vector().tolist()
    assert s.notices == []


def test_joint_selection_and_bad_commands_are_ignored_with_a_notice() -> None:
    s, _ = _started(_cfg())
    assert not s.command(0, ("other",), [1.0])
    assert not s.command(0, ("other", "joint1"), [1.0])  # no effort for our joint
    assert not s.command(0, ("joint1",), [math.nan])
    assert not s.command(0, ("joint1",), [math.inf])
    assert s.rejected_commands == 2 and s.k == 0
    assert _texts(s) == ["joint_commands without joint 'joint1': ignored",
                         "joint_commands with 2 names and 1 efforts: ignored",
                         "non-finite command nan ignored", "non-finite command inf ignored"]
    assert all(n[2] for n in s.notices)  # throttled kinds
    assert s.command(0, (), [1.5]) and s.u_applied == 1.5  # an unnamed command: its only entry
    assert s.command(PERIOD_NS, ("a", "joint1"), [7.0, 2.5]) and s.u_applied == 2.5


@pytest.mark.parametrize(("names", "effort", "word"), [
    ((), [], "0 names and 0 efforts"),
    ((), [1.0, 2.0], "0 names and 2 efforts"),
    (("joint1",), [], "1 names and 0 efforts"),
    (("joint1", "b"), [1.0], "2 names and 1 efforts"),
    (tuple(f"j{i}" for i in range(100)), [1.0] * 100, "without joint 'joint1'"),
    (("joint1",), [1e308], "beyond"),
    (("joint1",), [-2e12], "beyond"),
    (("joint1",), [-math.inf], "non-finite"),
])
def test_malformed_commands_are_never_integrated(names: tuple, effort: list, word: str) -> None:
    s, _ = _started(_cfg())
    before = s.plant.get_state_vector().tolist()
    assert not s.command(0, names, effort)
    assert s.k == 0 and s.plant.get_state_vector().tolist() == before
    (text,) = _texts(s)
    assert word in text, text
    assert s.command(0, ("joint1",), [1.0])  # the next good command still advances


def test_lockstep_ignores_duplicate_backwards_zero_and_future_stamps() -> None:
    s, _ = _started(_cfg())
    assert s.command(0, ("joint1",), [1.0]) and s.k == 1
    for ns in (0, 0, -PERIOD_NS, 7 * PERIOD_NS):  # duplicate, zero, backwards, future
        assert not s.command(ns, ("joint1",), [50.0])
    assert s.k == 1 and s.u_applied == 1.0
    assert s.command(PERIOD_NS, ("joint1",), [2.0]) and s.u_applied == 2.0


def test_a_step_that_overflows_holds_the_last_finite_state() -> None:
    # a tiny mass under a huge external force: finite parameters, an overflowing step
    plant = Plant(PlantParams(mass=1e-300, external_force=1e300), make_model("coulomb", F_c=0.5))
    cfg = _cfg(wait_for_subscribers=0)
    clock = WallClock()
    s = Stepper(cfg, plant, clock=clock)
    s.tick(lambda: True)
    clock.t += STARTUP_SETTLE + 1e-9
    assert s.tick(lambda: True)
    for k in range(3):
        s.command(k * PERIOD_NS, ("joint1",), [0.0])
    st = s.plant.state
    assert s.k == 3 and s.non_finite_steps >= 1
    assert math.isfinite(st.x) and math.isfinite(st.v) and math.isfinite(st.friction_force)
    assert any("non-finite" in t for t in _texts(s))


def test_lockstep_timeout_holds_the_last_command_and_counts() -> None:
    s, clock = _started(_cfg(lockstep_timeout=0.02))
    assert s.command(0, ("joint1",), [1.25])
    clock.t += 0.019
    assert not s.tick(lambda: True)
    clock.t += 0.002
    assert s.tick(lambda: True)
    assert (s.k, s.u_applied, s.timeouts) == (2, 1.25, 1)
    assert _texts(s) == ["no command for sample t = 0.0050 s within 0.02 s: holding the last "
                         "command"]
    assert not s.command(PERIOD_NS, ("joint1",), [3.0])  # the answer came too late
    assert s.command(2 * PERIOD_NS, ("joint1",), [3.0]) and s.u_applied == 3.0


def test_lockstep_timeout_zero_waits_for_ever() -> None:
    s, clock = _started(_cfg(lockstep_timeout=0.0))
    clock.t += 1e6
    assert not s.tick(lambda: True) and s.k == 0


def test_watchdog_zeroes_effort_after_command_timeout_of_plant_time_and_restart_resumes() -> None:
    # The controller dies after sample 3: the plant keeps advancing on lock-step timeouts.
    s, clock = _started(_cfg(command_timeout=0.05, lockstep_timeout=0.02))
    for k in range(4):
        assert s.command(k * PERIOD_NS, ("joint1",), [2.0])
    applied = []
    for _ in range(15):
        clock.t += 0.021  # wall time only paces the timeouts; the watchdog counts plant time
        assert s.tick(lambda: True)
        applied.append(s.u_applied)
    # last fresh command at sample 3 (plant time 0.015): held while plant time - 0.015 < 0.05,
    # i.e. for the steps from samples 4..12 (9 of them, plus the answered step from 3), then 0
    assert applied == [2.0] * 9 + [0.0] * 6
    texts = _texts(s)
    assert sum("effort 0" in t for t in texts) == 1, texts  # once, not every sample
    assert "no command for 0.050 s (command_timeout 0.05 s): effort 0" in texts
    # the controller restarts: it answers the sample being waited for
    k = s.k
    assert s.command(k * PERIOD_NS, ("joint1",), [-1.0])
    assert s.u_applied == -1.0 and s.k == k + 1
    assert _texts(s) == ["commands resumed"]


def test_watchdog_off_holds_the_last_command_for_ever() -> None:
    s, clock = _started(_cfg(command_timeout=0.0, lockstep_timeout=0.02))
    assert s.command(0, ("joint1",), [2.0])
    for _ in range(100):
        clock.t += 0.021
        assert s.tick(lambda: True)
    assert s.u_applied == 2.0


def test_end_time_stops_after_its_sample_and_reports_the_rate() -> None:
    s, clock = _started(_cfg(end_time=4 * PERIOD))
    for k in range(4):
        clock.t += 0.5
        assert s.command(k * PERIOD_NS, ("joint1",), [1.0])
    assert not s.command(4 * PERIOD_NS, ("joint1",), [1.0])  # sample 4 is the last
    assert s.k == 4 and s.finished
    assert _texts(s) == ["end_time 0.02 s reached: 4 steps in 2.000 s wall (2.0 steps/s), "
                         "0 timeouts"]
    clock.t += 10.0
    assert not s.tick(lambda: True) and not s.command(4 * PERIOD_NS, ("joint1",), [1.0])
    assert s.notices == []


def test_config_swap_between_steps_takes_effect() -> None:
    s, clock = _started(_cfg(lockstep_timeout=0.5))
    s.cfg = replace(s.cfg, lockstep_timeout=0.01)
    clock.t += 0.011
    assert s.tick(lambda: True) and s.timeouts == 1


def test_realtime_takes_any_finite_command_and_advances_on_ticks() -> None:
    s = Stepper(_cfg(clock_mode="realtime", command_timeout=0.02), _plant(), clock=WallClock())
    assert s.realtime_tick(1_234_000_000)
    assert s.stamp_ns() == 1_234_000_000
    assert not s.command(42, ("joint1",), [1.5])  # taken, but the timer advances
    assert s.realtime_tick(0) and s.u_applied == 1.5 and s.stamp_ns() == 1_239_000_000
    for _ in range(3):
        assert s.realtime_tick(0)
    assert s.u_applied == 1.5  # plant time since the command: 0.015 < 0.02
    assert s.realtime_tick(0) and s.u_applied == 0.0
    assert any("effort 0" in t for t in _texts(s))


def test_realtime_ignores_commands_stamped_before_the_last_one_taken() -> None:
    s = Stepper(_cfg(clock_mode="realtime"), _plant(), clock=WallClock())
    assert s.realtime_tick(1_000_000_000)
    s.command(2_000_000_000, ("joint1",), [1.5])
    s.command(2_000_000_000, ("joint1",), [2.5])  # a duplicate stamp is a repeat: taken
    s.command(0, ("joint1",), [9.0])              # zero / backwards: ignored
    assert _texts(s) == ["joint_commands stamp went backwards: ignored"]
    assert s.realtime_tick(0) and s.u_applied == 2.5


@pytest.mark.parametrize(("change", "word"), [
    ({"joint_type": "spherical"}, "joint_type"),
    ({"clock_mode": "sometimes"}, "clock_mode"),
    ({"control_period": 0.0}, "control_period"),
    ({"command_timeout": -1.0}, "command_timeout"),
    ({"joint_name": ""}, "joint_name"),
    ({"x0": math.nan}, "x0"),
])
def test_node_config_rejects_bad_values_with_the_name(change: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        _cfg(**change)


def test_node_config_joint_types() -> None:
    assert _cfg().joint_type == "prismatic"
    assert _cfg(joint_type="revolute").joint_type == "revolute"


# ---------------------------------------------------------------- several joints
JOINTS = ("shoulder", "elbow", "wrist")


def _joint_plants() -> list[Plant]:
    # each joint its own mass and friction law
    return [Plant(PlantParams(mass=2.0), make_model("lugre")),
            Plant(PlantParams(mass=0.5), make_model("coulomb", F_c=0.3)),
            Plant(PlantParams(mass=0.1, external_force=-0.2), make_model("stribeck"))]


def _started_joints(**kw) -> tuple[Stepper, WallClock]:
    clock = WallClock()
    s = Stepper(_cfg(joints=JOINTS, **kw), _joint_plants(), clock=clock)
    s.tick(lambda: True)
    clock.t += STARTUP_SETTLE + 1e-9
    assert s.tick(lambda: True)
    s.notices.clear()
    return s, clock


def test_each_joint_integrates_its_own_effort_exactly_as_a_lone_plant() -> None:
    s, _ = _started_joints()
    refs = _joint_plants()
    # commands name the joints in another order (and carry a joint that is not ours)
    order = ("wrist", "other", "shoulder", "elbow")
    for k in range(30):
        u = {"shoulder": 2.0 * math.sin(0.3 * k), "elbow": 0.4, "wrist": -0.1 * k, "other": 9.0}
        assert s.command(k * PERIOD_NS, order, [u[j] for j in order])
        for plant, joint in zip(refs, JOINTS, strict=True):
            plant.step(u[joint], PERIOD)
        assert s.applied == tuple(u[j] for j in JOINTS)
    for got, ref in zip(s.plants, refs, strict=True):
        assert got.get_state_vector().tolist() == ref.get_state_vector().tolist()
    assert s.notices == []
    with pytest.raises(ValueError, match="single-joint"):
        _ = s.u_applied


@pytest.mark.parametrize(("names", "effort", "word"), [
    (("shoulder", "elbow"), [1.0, 2.0], "without joint 'wrist'"),
    (("shoulder", "elbow", "wrist"), [1.0, 2.0], "3 names and 2 efforts"),
    ((), [1.0, 2.0], "0 names and 2 efforts"),
    (("shoulder", "elbow", "wrist"), [1.0, math.nan, 2.0], "nan for joint 'elbow'"),
    (("shoulder", "elbow", "wrist"), [1.0, 0.0, 2e12], "2000000000000.0 for joint 'wrist'"),
])
def test_a_command_bad_for_one_joint_is_ignored_for_every_joint(names, effort, word) -> None:
    s, _ = _started_joints()
    before = [p.get_state_vector().tolist() for p in s.plants]
    assert not s.command(0, names, effort)
    assert s.k == 0 and [p.get_state_vector().tolist() for p in s.plants] == before
    (text,) = _texts(s)
    assert word in text, text
    assert s.command(0, (), [1.0, 2.0, 3.0]) and s.applied == (1.0, 2.0, 3.0)  # unnamed: our order


def test_watchdog_and_timeouts_hold_or_zero_every_joint() -> None:
    s, clock = _started_joints(command_timeout=0.02, lockstep_timeout=0.01)
    assert s.command(0, JOINTS, [1.0, 2.0, 3.0])
    applied = []
    for _ in range(6):
        clock.t += 0.011
        assert s.tick(lambda: True)
        applied.append(s.applied)
    # held while plant time since the last command < 0.02 s (samples 1..3), then all zero
    assert applied == [(1.0, 2.0, 3.0)] * 3 + [(0.0, 0.0, 0.0)] * 3


def test_one_joint_that_overflows_is_held_the_others_step_on() -> None:
    plants = _joint_plants()
    plants[1] = Plant(PlantParams(mass=1e-300, external_force=1e300), make_model("coulomb"))
    clock = WallClock()
    s = Stepper(_cfg(joints=JOINTS, wait_for_subscribers=0), plants, clock=clock)
    s.tick(lambda: True)
    clock.t += STARTUP_SETTLE + 1e-9
    assert s.tick(lambda: True)
    ref = _joint_plants()[0]
    for k in range(3):
        assert s.command(k * PERIOD_NS, JOINTS, [1.0, 0.0, 0.0])
        ref.step(1.0, PERIOD)
    assert s.non_finite_steps >= 1
    assert all(math.isfinite(p.state.x) for p in s.plants)
    assert s.plants[0].get_state_vector().tolist() == ref.get_state_vector().tolist()
    assert any("joint 'elbow': plant state became non-finite" in t for t in _texts(s))


def test_a_stepper_needs_one_plant_per_joint_and_distinct_joints() -> None:
    with pytest.raises(ValueError, match="one plant per joint"):
        Stepper(_cfg(joints=JOINTS), _joint_plants()[:2])
    with pytest.raises(ValueError, match="repeat"):
        _cfg(joints=("a", "a"))
    assert _cfg(joints=JOINTS).joint_names == JOINTS and _cfg().joint_names == ("joint1",)


def test_the_clock_rule_refuses_any_other_clock_writer() -> None:
    from friction_plant.lockstep import ClockConflict, check_clock_writers

    check_clock_writers([], "/plant")                         # not discovered yet
    check_clock_writers(["/arm1/plant"], "/arm1/plant")       # only ours
    with pytest.raises(ClockConflict, match=r"\(/arm2/plant\)"):
        check_clock_writers(["/arm2/plant", "/arm1/plant"], "/arm1/plant")
    with pytest.raises(ClockConflict, match=r"\(/plant\)"):   # another node of our name
        check_clock_writers(["/plant", "/plant"], "/plant")
    assert issubclass(ClockConflict, ValueError)              # run_node: one line, exit 2


def test_a_clock_writer_of_unknown_node_is_a_conflict_only_when_it_stays() -> None:
    """A writer the graph cannot name yet (being discovered, or a killed process's stale
    announcement) is tolerated for the grace period; a named one never is."""
    from friction_plant.lockstep import ClockConflict, ClockWriterCheck

    unknown = "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"
    check = ClockWriterCheck(grace=30.0)
    check(["/plant", unknown], "/plant", now=100.0)
    check(["/plant", unknown], "/plant", now=129.9)
    check(["/plant"], "/plant", now=130.0)                    # gone: the grace starts again
    check(["/plant", unknown], "/plant", now=140.0)
    check(["/plant", unknown], "/plant", now=169.9)
    with pytest.raises(ClockConflict, match="_NODE_NAME_UNKNOWN_"):
        check(["/plant", unknown], "/plant", now=170.0)
    with pytest.raises(ClockConflict, match=r"\(/arm2/plant\)"):   # named: at once
        ClockWriterCheck()(["/plant", "/arm2/plant", unknown], "/plant", now=0.0)
