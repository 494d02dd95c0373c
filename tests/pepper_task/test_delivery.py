"""Stage 6 (issues #6, #7): follow the person, approach to hand-over distance, hand the box over.

The stage-6 modules as pepper_task/wiring.py builds them (their unit tests:
tests/servo/test_handover.py, tests/perception/test_release_check.py), in the stage-6 subtree
(the same leaves as trees/mission.py's "6 Deliver") in the MuJoCo world, starting from a box
lifted by pepper_task/scripted.py's scripted grasp. The simulator's truth sets the scene up and
measures the outcome; every module under test runs on rendered depth/camera frames, except
the release check's box tracker, which is the labelled truth test mode (top camera).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviours.common import reset_blackboard
from pepper_task.config import TreeConfig
from pepper_task.scripted import scripted_grasp
from pepper_task.truth_perception import TruthBoxTracker
from pepper_task.wiring import DeliveryModules, build_delivery
from perception.release_check import ReleaseNotConfirmed
from servo.handover import DeliveryConfig
from servo.kinematics import CalibrationError, KinematicModel
from servo.motion_config import DEFAULT_HEAD_POSTURE, MotionsConfig
from servo.motions import ConfirmedRetract
from sim.ground_truth import GroundTruth
from sim.handover import PersonHandover
from sim.person import PersonPath
from sim.person_scenarios import use_path
from sim.robot import SimRobot
from sim.world import World, WorldConfig
from trees.clock import robot_clock
from trees.modules import unwired_modules
from trees.runner import run_tree
from trees.stages import StageContext, build_stage
from trees.timeout import SimTimeout


def deliver_subtree(robot: SimRobot, m: DeliveryModules, cfg: TreeConfig) -> SimTimeout:
    """The mission's "6 Deliver", built alone from the stage table on the stage-6 modules."""
    modules = replace(
        unwired_modules(),
        robot=robot,
        person_tracker=m.person_tracker,
        follow=m.follow,
        person_search=m.person_search,
        present=m.present,
        retract=m.retract,
    )
    return build_stage("deliver", StageContext(modules, cfg, robot_clock(robot)))


def _run_delivery(
    world: World, config: DeliveryConfig | None = None, max_time: float = 60.0
) -> dict:
    """Scripted grasp, head turned to the box as in the mission, then stage 6."""
    robot, truth = SimRobot(world), GroundTruth(world)
    handover = PersonHandover(world)
    grasp = scripted_grasp(robot, truth)
    assert grasp.lift_height > 0.08  # the box is lifted (set-up, not under test)
    robot.teleport(dict(DEFAULT_HEAD_POSTURE))  # where stages 1-5 leave the head
    model = KinematicModel(CalibrationError.sample(np.random.default_rng([world.config.seed, 11])))
    cfg = config if config is not None else DeliveryConfig()
    modules = build_delivery(robot, model, cfg, MotionsConfig(), TruthBoxTracker(truth, "c_top"))
    reset_blackboard()
    root = deliver_subtree(robot, modules, TreeConfig())
    root.setup_with_descendants()
    dists: list[float] = []
    t0 = robot.time
    outcome = run_tree(
        root,
        robot,
        20.0,
        max_time,
        lambda tree, tick: dists.append(float(np.hypot(*truth.bMp[:2, 3]))),
    )
    py_trees.blackboard.Blackboard.clear()
    return {
        "outcome": outcome,
        "taken": handover.taken,
        "box_z": float(truth.wMo[2, 3]),
        "box_person": handover.box_distance(),
        "min_d": min(dists),
        "final_d": dists[-1],
        "duration": robot.time - t0,
        "evidence": modules.retract.evidence,  # type: ignore[union-attr]
    }


@pytest.mark.parametrize(("scenario", "seed"), [("static", 5), ("stopping", 1)])
def test_box_ends_with_the_person(scenario: str, seed: int) -> None:
    world = World(WorldConfig(seed=seed, person=scenario))
    try:
        r = _run_delivery(world)
    finally:
        world.close()
    assert r["outcome"].status == Status.SUCCESS, r["outcome"].reason
    assert r["taken"] and r["box_z"] > 0.9  # held by the person at 1.0 m, not on the floor
    np.testing.assert_allclose(r["box_person"], 0.30, atol=0.01)
    # hand-over distance 0.75 m of the body centre; the floor point lies ~0.1 m further
    assert 0.7 <= r["final_d"] <= 0.95, r["final_d"]
    assert r["min_d"] >= DeliveryConfig().handover_safety_m
    assert r["evidence"].verdict == "confirmed"


def test_person_never_appearing_fails_with_a_reason() -> None:
    world = World(WorldConfig(seed=2, person="absent"))
    try:
        r = _run_delivery(world, DeliveryConfig(search_turns=0.5))
    finally:
        world.close()
    assert r["outcome"].status == Status.FAILURE
    assert "SearchPerson: person not found after searching for 7.9" in r["outcome"].reason
    assert not r["taken"]
    assert r["box_z"] > 0.8  # still in the hand: nothing was released


def test_person_lost_beyond_the_grace_period_fails_with_a_reason() -> None:
    # stands 2 m behind the robot for 4 s after the grasp, then runs off at 3 m/s (beyond the
    # base's 0.55 m/s): reported lost after the coast time, the search finds nobody
    world = World(WorldConfig(seed=3, person="absent"))
    try:
        grasp_end = 8.5  # [s] sim time the scripted grasp takes, ~7.9 s
        use_path(
            world,
            PersonPath(((-2.0, 0.0, grasp_end + 6.0), (-2.0, 40.0, 0.0)), speed=3.0),
        )
        r = _run_delivery(world, DeliveryConfig(search_turns=0.5), max_time=90.0)
    finally:
        world.close()
    outcome = r["outcome"]
    assert outcome.status == Status.FAILURE
    assert "FollowRecovery: recovery failed (SearchPerson again: person not found" in (
        outcome.reason
    ), outcome.reason
    assert "Person? follow: lost" in outcome.reason
    assert r["min_d"] >= DeliveryConfig().follow.safety_distance_m
    assert not r["taken"] and r["box_z"] > 0.8


def test_modules_fit_the_leaf_contracts() -> None:
    from behaviours.contracts import FollowLaw, Motion, PersonTracker

    world = World(WorldConfig(seed=0, person="static"))
    try:
        robot = SimRobot(world)
        m = build_delivery(robot, KinematicModel(), DeliveryConfig(), MotionsConfig())
        checked = build_delivery(
            robot,
            KinematicModel(),
            DeliveryConfig(),
            MotionsConfig(),
            TruthBoxTracker(None, "c_top"),  # type: ignore[arg-type]
        )
    finally:
        world.close()
    assert isinstance(m.person_tracker, PersonTracker) and isinstance(m.follow, FollowLaw)
    for motion in (m.person_search, m.present, m.retract, checked.retract):
        assert isinstance(motion, Motion)
    assert not isinstance(m.retract, ConfirmedRetract)  # no box tracker: plain retract
    assert m.release_check is None
    assert isinstance(checked.retract, ConfirmedRetract) and checked.release_check is not None
    assert m.person_tracker.coast_s == DeliveryConfig().coast_s == 1.5
    assert ReleaseNotConfirmed.__mro__[1].__name__ == "PerceptionError"
