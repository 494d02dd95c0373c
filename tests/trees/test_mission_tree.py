"""The mission tree on scripted fakes: stage order, recovery, faults, timeouts, safety.

Every scenario asserts the set of RUNNING leaves at every tick (``phases``), that every
RUNNING composite or decorator has a RUNNING child at every tick, the outcome and the
retries per stage, and that the robot was at zero velocity at every tick where no
commanding leaf ran (after each leaf ended, failed or was pre-empted).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mission_harness import Record, run_mission
from py_trees.common import Status
from py_trees.decorators import FailureIsRunning
from tree_fakes import (
    BOX_INITIALISING,
    BOX_LOST,
    BOX_NAN,
    BOX_NOT_IN_VIEW,
    BOX_TRACKING,
    HAND_LOST,
    HAND_TRACKING,
    PERSON_LOST,
    PERSON_VISIBLE,
    FakeGraspMonitor,
    FakeRobot,
    Fakes,
    FakeServo,
    make_fakes,
)

from core.errors import ConfigError
from trees.config import StageRetries, StageTimeouts, TreeConfig
from trees.mission import STAGES, build_mission_tree, unwired_modules
from trees.runner import advances_per_tick
from trees.stages import StageContext, build_stage, stage

R, S, F, I = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID

# The nominal mission with the fakes of make_fakes(): (RUNNING leaves, ticks)
NOMINAL = [
    (("ServoBase",), 9),  # law converges at its 10th call
    (("OpenHand",), 20),  # settle 1.0 s at 20 Hz
    (("RaiseArm",), 20),  # 1.0 s motion
    (("ServoHand",), 9),
    (("CloseHand",), 20),
    (("BoxMovesWithHand lift", "Lift"), 20),
    (("BoxMovesWithHand follow", "FollowPerson"), 9),
    (("PresentBox",), 10),
    (("ReleaseBox",), 20),
    ((), 1),  # the tick on which the mission succeeds
]


def check_common(record: Record) -> None:
    """Invariants of every tick of every scenario."""
    assert record.unsafe_ticks == []  # robot stopped whenever no commanding leaf runs
    np.testing.assert_allclose(np.diff(record.times), 0.05, atol=1e-9)  # 20 Hz sim time
    # FailureIsRunning keeps waiting on a failed child: the one RUNNING node without one
    nodes = [n for n in record.root.iterate() if not isinstance(n, FailureIsRunning)]
    for row in record.rows:
        for node in nodes:
            if node.children and row[node.name] == R:
                assert any(row[c.name] == R for c in node.children), node.name


def test_nominal_mission_runs_the_six_stages_in_order() -> None:
    record = run_mission(make_fakes())
    check_common(record)
    out = record.outcome
    assert out.status == S and out.succeeded and out.reason == ""
    assert record.phases() == NOMINAL
    assert out.ticks == 138
    np.testing.assert_allclose(out.time, 137 * 0.05, atol=1e-9)
    assert out.retries == {"base_servo": 0, "hand_servo": 0, "grasp": 0, "follow": 0}
    assert set(out.timeouts.values()) == {0}
    # each stage succeeds on the tick its last leaf does
    done = {
        "1 InitTracker": 0,
        "2 BaseServo": 9,
        "3 RaiseArm": 49,
        "4 HandServo": 58,
        "5 CloseAndLift": 98,
        "GraspRecovery": 98,
        "6 Deliver": 137,
    }
    assert {name: record.first_tick(name, S) for name in done} == done
    final = record.rows[-1]
    assert [final[n] for n in done] == [S] * len(done)
    assert final["Mission"] == S
    assert final["RecoverHandServo"] == I and final["RetreatForRetry"] == I  # never used


def test_box_not_in_view_searches_then_initialises() -> None:
    fakes = make_fakes()
    fakes.box.set_return(BOX_NOT_IN_VIEW)
    fakes.box.schedule(1.0, BOX_INITIALISING)
    fakes.box.schedule(1.5, BOX_TRACKING)
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == S
    assert record.phases()[:3] == [
        (("SearchBox",), 20),  # t = 0 ... 0.95: turning head and base
        (("Box?",), 10),  # t = 1.0 ... 1.45: tracker initialising, robot still
        (("ServoBase",), 9),
    ]
    assert record.rows[20]["SearchBox"] == I  # pre-empted by the tracker leaf
    assert record.outcome.retries["base_servo"] == 0


def test_tracker_lost_during_base_servo_stops_reinitialises_resumes() -> None:
    fakes = make_fakes()
    fakes.box.schedule(0.2, BOX_LOST)
    fakes.box.schedule(0.6, BOX_INITIALISING)
    fakes.box.schedule(0.8, BOX_TRACKING)
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == S
    assert record.phases()[:4] == [
        (("ServoBase",), 4),  # t = 0 ... 0.15
        (("SearchBox again",), 8),  # t = 0.2 ... 0.55: lost -> stop, search
        (("Box? again",), 4),  # t = 0.6 ... 0.75: re-initialising
        (("ServoBase",), 5),  # resumed at t = 0.85, the law's 10th call converges at 1.05
    ]
    assert record.outcome.retries["base_servo"] == 1
    (event,) = record.outcome.events
    assert event.stage == "base_servo" and event.cause == "Box? base: lost: features lost"
    np.testing.assert_allclose(event.time, 0.8, atol=1e-9)
    assert len(fakes.base_servo.calls) == 10


def test_nan_pose_fails_cleanly() -> None:
    fakes = make_fakes()
    fakes.box.schedule(0.2, BOX_NAN)  # from then on every pose has NaNs
    record = run_mission(fakes)
    check_common(record)
    out = record.outcome
    assert out.status == F
    assert record.phases() == [
        (("ServoBase",), 4),
        (("SearchBox again",), 80),  # the 4 s search pattern, then exhausted
        ((), 1),
    ]
    assert len(fakes.base_servo.calls) == 4  # the NaN pose never reached the law
    assert "2 BaseServo" in out.reason
    assert "box not found after searching for 4.00 s" in out.reason
    assert record.rows[-1]["Mission"] == F and record.rows[-1]["3 RaiseArm"] == I
    assert fakes.robot.is_stopped()


def test_markers_lost_backs_the_hand_off_into_view() -> None:
    fakes = make_fakes()
    fakes.hand.schedule(2.6, HAND_LOST)  # stage 4 starts at t = 2.45
    fakes.hand.schedule(3.0, HAND_TRACKING)
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == S
    assert record.phases()[3:6] == [
        (("ServoHand",), 3),  # t = 2.45 ... 2.55
        (("BackOffIntoView",), 8),  # t = 2.6 ... 2.95 until the markers are seen again
        (("ServoHand",), 6),  # from t = 3.05; its 10th call converges
    ]
    assert record.outcome.retries == {"base_servo": 0, "hand_servo": 1, "grasp": 0, "follow": 0}
    assert record.outcome.events[0].cause.startswith("Markers? hand: lost: 2 roundels found")


def test_box_lost_during_hand_servo_waits_for_reinitialisation() -> None:
    fakes = make_fakes()
    fakes.box.schedule(2.6, BOX_LOST)
    fakes.box.schedule(2.8, BOX_INITIALISING)
    fakes.box.schedule(3.0, BOX_TRACKING)
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == S
    assert record.phases()[3:6] == [
        (("ServoHand",), 3),
        ((), 4),  # t = 2.6 ... 2.75: lost, robot stopped, tracker fed
        (("Box? reinit",), 4),  # t = 2.8 ... 2.95: initialising
    ]
    assert record.outcome.retries["hand_servo"] == 1
    first = record.first_tick("ReinitBox", R)
    row = record.rows[first]
    assert (row["Box? hand"], row["ServoHand"], row["HandIntoView"]) == (F, I, I)  # pre-empted


def test_grasp_slip_opens_backs_off_and_retries_the_hand_servo() -> None:
    fakes = make_fakes()
    fakes.monitor = FakeGraspMonitor(fakes.robot, slip_at=[4.2, None, None])  # lift at 3.9
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == S
    phases = record.phases()
    assert phases[5:10] == [
        (("BoxMovesWithHand lift", "Lift"), 6),  # t = 3.9 ... 4.15, slip seen at 4.2
        (("OpenHandRetry",), 20),
        (("BackOff",), 10),
        (("CloseHand",), 20),  # the hand servo converges at once (its error is already small)
        (("BoxMovesWithHand lift", "Lift"), 20),
    ]
    assert record.outcome.retries == {"base_servo": 0, "hand_servo": 0, "grasp": 1, "follow": 0}
    assert "BoxMovesWithHand lift: grasp lost: hMo moved by 40 mm" in record.outcome.events[0].cause
    assert fakes.robot.hand_commands == [0.0, 1.0, 0.0, 1.0, 0.0]


def test_grasp_retries_are_bounded() -> None:
    fakes = make_fakes()
    fakes.monitor = FakeGraspMonitor(fakes.robot, slip_at=[0.0])  # always slips
    cfg = TreeConfig(retries=StageRetries(grasp=2))
    record = run_mission(fakes, cfg)
    check_common(record)
    out = record.outcome
    assert out.status == F and out.retries["grasp"] == 2
    assert "GraspRecovery: gave up after 2 retries" in out.reason
    assert fakes.robot.hand_commands == [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]


def test_person_never_appears_fails_cleanly() -> None:
    fakes = make_fakes()
    fakes.person.set_return(PERSON_LOST)
    record = run_mission(fakes)
    check_common(record)
    out = record.outcome
    assert out.status == F
    assert record.phases()[-2:] == [(("SearchPerson",), 80), ((), 1)]
    assert "person not found after searching for 4.00 s" in out.reason
    assert "6 Deliver" in out.reason
    assert fakes.robot.hand_commands == [0.0, 1.0]  # never released
    assert fakes.robot.is_stopped()


def test_person_lost_during_follow_searches_and_resumes() -> None:
    fakes = make_fakes()
    fakes.person.schedule(5.0, PERSON_LOST)  # following starts at t = 4.9
    fakes.person.schedule(5.4, PERSON_VISIBLE)
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == S
    assert record.phases()[6:9] == [
        (("BoxMovesWithHand follow", "FollowPerson"), 2),
        (("BoxMovesWithHand follow", "SearchPerson again"), 8),
        (("BoxMovesWithHand follow", "FollowPerson"), 7),
    ]
    assert record.outcome.retries["follow"] == 1


def test_person_lost_for_good_fails_after_the_search() -> None:
    fakes = make_fakes()
    fakes.person.schedule(5.0, PERSON_LOST)
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == F
    assert "person not found" in record.outcome.reason


def test_box_dropped_while_delivering_fails_the_mission() -> None:
    fakes = make_fakes()
    fakes.monitor = FakeGraspMonitor(fakes.robot, slip_at=[None, 5.1])
    record = run_mission(fakes)
    check_common(record)
    assert record.outcome.status == F
    assert "BoxMovesWithHand follow: grasp lost" in record.outcome.reason


def test_stage_timeout_on_sim_time() -> None:
    fakes = make_fakes()
    fakes.hand_servo = FakeServo(converge_after=None, joints=fakes.hand_servo.joint_names)
    cfg = TreeConfig(timeouts=StageTimeouts(hand_servo=2.0), retries=StageRetries(grasp=1))
    record = run_mission(fakes, cfg)
    check_common(record)
    out = record.outcome
    assert out.status == F
    assert out.timeouts["hand_servo"] == 2 and out.retries["grasp"] == 1
    assert "4 HandServo: timed out after 2.00 s over 2 attempts" in out.reason
    phases = record.phases()
    assert phases[3] == (("ServoHand",), 40)  # 2.0 s at 20 Hz, then stopped
    # the budget is the stage's, its retries included: the retry finds none left
    assert phases[4:6] == [(("OpenHandRetry",), 20), (("BackOff",), 10)]
    assert all("ServoHand" not in leaves for leaves, _ in phases[6:])


def test_stage_budget_counts_across_grasp_retries() -> None:
    """``[tree] hand_servo = 2`` bounds stage 4 over every grasp retry (issue 16: each retry
    restarted the budget, 4 attempts took 4 x 2 s)."""
    fakes = make_fakes()
    fakes.hand_servo = FakeServo(converge_after=None, joints=fakes.hand_servo.joint_names)
    cfg = TreeConfig(timeouts=StageTimeouts(hand_servo=2.0), retries=StageRetries(grasp=3))
    record = run_mission(fakes, cfg)
    running = [
        t for t, row in zip(record.times, record.rows) if row["4 HandServo"] == Status.RUNNING
    ]
    dt = 1.0 / cfg.tick_rate_hz
    np.testing.assert_allclose(len(running) * dt, 2.0, atol=1e-9)  # 40 ticks in all
    assert record.outcome.status == F and record.outcome.retries["grasp"] == 3


def test_unwatched_delivery_and_tick_rate() -> None:
    fakes = make_fakes()
    cfg = TreeConfig(tick_rate_hz=10.0, watch_grasp_while_delivering=False)
    record = run_mission(fakes, cfg)
    assert record.outcome.status == S and record.unsafe_ticks == []
    np.testing.assert_allclose(np.diff(record.times), 0.1, atol=1e-9)  # 2 control steps a tick
    assert "FollowAndVerify" not in record.rows[0]
    assert (("FollowPerson",), 9) in record.phases()
    with pytest.raises(ConfigError, match="whole fraction"):
        advances_per_tick(FakeRobot(control_dt=0.05), 30.0)


def test_tree_structure() -> None:
    root = build_mission_tree(unwired_modules(), TreeConfig(watch_grasp_while_delivering=True))
    names = [n.name for n in root.iterate()]
    # 70 + KeepTracking{Box,Hand} lift/follow + the optional HeadPosture, StepBack, StepIn,
    # RetractArm (wired in every run, so drawn too)
    assert len(names) == len(set(names)) == 78
    # the default (unwatched delivery): no FollowAndVerify parallel, its trackers and monitor
    unwatched = [n.name for n in build_mission_tree(unwired_modules()).iterate()]
    assert set(names) - set(unwatched) == {
        "FollowAndVerify",
        "KeepTrackingBox follow",
        "Box? follow",
        "KeepTrackingHand follow",
        "Markers? follow",
        "BoxMovesWithHand follow",
    }
    assert len(unwatched) == 72
    assert len(list(build_mission_tree(unwired_modules(optional=False)).iterate())) == 68
    assert [c.name for c in root.children] == [
        "HeadPosture",
        "1 InitTracker",
        "2 BaseServo",
        "3 RaiseArm",
        "GraspRecovery",
        "6 Deliver",
    ]
    stages = {getattr(n, "stage", None) for n in root.iterate()} - {None}
    assert set(STAGES) <= stages
    # the tree is built from the configuration
    cfg = TreeConfig(timeouts=dataclasses.replace(StageTimeouts(), base_servo=12.5))
    root = build_mission_tree(unwired_modules(), cfg)
    assert next(n for n in root.iterate() if n.name == "2 BaseServo").duration == 12.5


def _stall(fakes: Fakes, stage: str) -> None:
    """Keep the leaf of ``stage`` RUNNING for ever."""
    if stage == "init_tracker":
        fakes.box.set_return(BOX_NOT_IN_VIEW)
        fakes.box_search.duration = 1e6  # [s] the search never ends
    elif stage == "base_servo":
        fakes.base_servo.converge_after = None
    elif stage == "raise_arm":
        fakes.raise_arm.duration = 1e6
    elif stage == "hand_servo":
        fakes.hand_servo.converge_after = None
    elif stage == "close_and_lift":
        fakes.lift.duration = 1e6
    else:
        fakes.follow.converge_after = None


# stage -> (its node, the leaf kept RUNNING, tick at which the stage starts in NOMINAL)
STALLED = {
    "init_tracker": ("1 InitTracker", "SearchBox", 0),
    "base_servo": ("2 BaseServo", "ServoBase", 0),
    "raise_arm": ("3 RaiseArm", "RaiseArm", 9),
    "hand_servo": ("4 HandServo", "ServoHand", 49),
    "close_and_lift": ("5 CloseAndLift", "Lift", 58),
    "deliver": ("6 Deliver", "FollowPerson", 98),
}


@pytest.mark.parametrize("stage", STAGES)
def test_each_stage_times_out_on_sim_time_and_stops_the_robot(stage: str) -> None:
    """The stage's leaf stays RUNNING past a 2.5 s budget: that stage fails with the
    timeout's reason on the tick its budget ends, no later stage runs, robot stopped."""
    fakes = make_fakes()
    _stall(fakes, stage)
    budget = 2.5  # [s] = 50 ticks at 20 Hz
    cfg = TreeConfig(
        timeouts=dataclasses.replace(StageTimeouts(), **{stage: budget}),
        retries=StageRetries(grasp=0),
        watch_grasp_while_delivering=True,
    )
    record = run_mission(fakes, cfg)
    check_common(record)
    node, leaf, start = STALLED[stage]
    out = record.outcome
    assert out.status == F and not out.succeeded
    assert out.timeouts[stage] == 1
    assert {k: v for k, v in out.timeouts.items() if k != stage} == dict.fromkeys(
        set(out.timeouts) - {stage}, 0
    )
    assert f"{node}: timed out after {budget:.2f} s" in out.reason
    failed = record.first_tick(node, F)
    # the stage started on tick `start`; the budget is 50 ticks of sim time
    np.testing.assert_allclose(record.times[failed] - record.times[start], budget, atol=1e-9)
    assert record.rows[failed - 1][leaf] == R  # kept running until the budget ran out
    assert record.rows[-1][leaf] in (I, F)  # pre-empted by the timeout
    assert record.rows[-1]["Mission"] == F
    later = [n for n, *_ in STALLED.values()][STAGES.index(stage) + 1 :]
    assert all(record.rows[-1][n] == I for n in later)
    assert fakes.robot.is_stopped()
    if stage in ("close_and_lift", "deliver"):
        assert fakes.robot.hand_commands == [0.0, 1.0]  # closed, never released


@pytest.mark.parametrize("label", STAGES)
def test_each_stage_builds_alone_as_in_the_mission(label: str) -> None:
    """A stage built alone from the stage table is the mission's subtree of that stage: the
    same nodes in the same order, under its SimTimeout with the configured budget."""
    cfg = TreeConfig(timeouts=dataclasses.replace(StageTimeouts(), **{label: 7.25}))
    ctx = StageContext(unwired_modules(), cfg, clock=lambda: 0.0)
    alone = build_stage(label, ctx)
    node = stage(label).node
    assert alone.name == node and alone.duration == 7.25
    mission = build_mission_tree(unwired_modules(), cfg, clock=lambda: 0.0)
    inside = next(n for n in mission.iterate() if n.name == node)
    assert [n.name for n in alone.iterate()] == [n.name for n in inside.iterate()]
    assert [type(n) for n in alone.iterate()] == [type(n) for n in inside.iterate()]


def test_open_loop_method_replaces_only_the_hand_stage() -> None:
    def outside_and_inside_stage4(method: str) -> tuple[list[str], list[str]]:
        root = build_mission_tree(unwired_modules(), method=method)
        stage4 = next(n for n in root.iterate() if n.name == "4 HandServo")
        inside = [n.name for n in stage4.iterate()]
        return [n.name for n in root.iterate() if n.name not in inside], inside

    closed_rest, closed4 = outside_and_inside_stage4("pbvs6")
    open_rest, open4 = outside_and_inside_stage4("openloop")
    assert "ServoHand" in closed4 and "ServoHand" not in open4
    assert open4 == [
        "Box? open loop",
        "BoxPose? open loop",
        "ReachOpenLoop",
        "OpenLoopReachSeq",
        "4 HandServo",
    ]
    assert closed_rest == open_rest and len(closed_rest) == 72 - len(closed4)
    with pytest.raises(ConfigError, match="method must be one of"):
        build_mission_tree(unwired_modules(), method="pbvs7")
