"""Stage 6 (issues #6, #7): follow the person, approach to hand-over distance, hand the box over.

Unit tests of the hand-over law and the release check on fakes, then the stage-6 subtree
(the same leaves as trees/mission.py's "6 Deliver") in the MuJoCo world, starting from a box
lifted by pepper_task/scripted.py's scripted grasp. The simulator's truth sets the scene up and
measures the outcome; every module under test runs on rendered depth/camera frames, except
the release check's box tracker, which is the labelled truth test mode (top camera).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from py_trees.composites import Selector, Sequence

from behaviours.common import reset_blackboard
from behaviours.follow_person import FollowPerson
from behaviours.play_motion import PlayMotion
from behaviours.search import Search
from behaviours.set_hand import SetHand
from behaviours.track_person import TrackPerson
from core.errors import ConfigError
from core.frames import make_pose
from pepper_task.config import TreeConfig
from pepper_task.delivery import (
    ConfirmedRetract,
    DeliveryConfig,
    DeliveryModules,
    DeliveryPersonObservation,
    HandoverFollowLaw,
    ReleaseEvidence,
    ReleaseNotConfirmed,
    build_delivery_modules,
    head_velocities,
)
from pepper_task.scripted import scripted_grasp
from pepper_task.truth_perception import TruthBoxObservation, _in_view
from servo.config import DEFAULT_HEAD_POSTURE
from servo.kinematics import CalibrationError, KinematicModel
from sim.ground_truth import GroundTruth
from sim.handover import PersonHandover
from sim.person import PersonPath
from sim.person_scenarios import use_path
from sim.robot import SimRobot
from sim.world import World, WorldConfig
from trees.clock import robot_clock
from trees.recovery import Recovery
from trees.runner import run_tree
from trees.timeout import SimTimeout

# ------------------------------------------------------------------------------- unit


class _FakeRobot:
    def __init__(self, head: tuple[float, float] = (0.0, 0.0)) -> None:
        self.q = {"HeadYaw": head[0], "HeadPitch": head[1]}
        self.time = 0.0

    def joint_positions(self, names):
        return np.array([self.q[n] for n in names])


class _FakePerson:
    """Stands for DeliveryPersonTracker: ``camera_in_base`` = identity, so cMp = bMp."""

    def __init__(self, robot: _FakeRobot) -> None:
        self.robot = robot
        self.last = DeliveryPersonObservation("lost", None, "")

    def camera_in_base(self, frame: str) -> np.ndarray:
        return np.eye(4)

    def see(self, x: float, y: float, zone: int, still: bool, seen: bool = True) -> np.ndarray:
        bMp = make_pose(np.eye(3), [x, y, 0.0])
        self.last = DeliveryPersonObservation(
            "visible", bMp, "", 0.0, zone, still, bMp, np.zeros(2), seen, 0.0 if seen else 1.0
        )
        return bMp


def test_config_rejects_bad_handover_distances() -> None:
    with pytest.raises(ConfigError):
        DeliveryConfig(handover_distance_m=0.5, handover_safety_m=0.6)
    with pytest.raises(ConfigError):
        DeliveryConfig(handover_distance_m=1.5)  # beyond the follow Z* = 1.2 m
    with pytest.raises(ConfigError):
        DeliveryConfig(gaze=(("RElbowYaw", 0.0),))
    approach = DeliveryConfig().approach_config()
    assert approach.desired_distance_m == 0.75 and approach.safety_distance_m == 0.5
    assert approach.max_linear_mps == 0.25


def test_head_velocities_are_proportional_and_clipped() -> None:
    v = head_velocities(
        {"HeadYaw": -0.5, "HeadPitch": 0.0}, {"HeadYaw": 0.0, "HeadPitch": -0.1}, gain=2.0, vmax=0.8
    )
    np.testing.assert_allclose([v["HeadYaw"], v["HeadPitch"]], [0.8, -0.2], atol=1e-12)


def test_law_follows_at_z_star_then_approaches_when_still_in_zone_1() -> None:
    robot = _FakeRobot()
    person = _FakePerson(robot)
    law = HandoverFollowLaw(person)  # type: ignore[arg-type]
    # walking, 1.0 m ahead: the follow phase keeps Z* = 1.2 m, so it backs off (vx < 0)
    out = law.step(person.see(1.0, 0.0, zone=1, still=False))
    assert law.phase == "follow" and out.base_velocity[0] < 0.0 and not out.converged
    # still in zone 1: the approach phase (Z* = 0.75 m) drives forward, speed capped
    out = law.step(person.see(1.0, 0.0, zone=1, still=True))
    assert law.phase == "approach"
    lam = DeliveryConfig().follow.gain(abs(math.log(1.0 / 0.75)))
    vx = min(lam * math.log(1.0 / 0.75) * 1.0, 0.25)  # vx = lambda log(Z/Z*) Z, capped [m/s]
    np.testing.assert_allclose(out.base_velocity, (vx, 0.0, 0.0), atol=1e-9)
    # at the hand-over distance, facing the person: converged, zero twist
    out = law.step(person.see(0.76, 0.0, zone=1, still=True))
    assert out.converged and out.base_velocity == (0.0, 0.0, 0.0)
    # the person walks off: back to following at Z*
    law.step(person.see(1.0, 0.0, zone=1, still=False))
    assert law.phase == "follow"


def test_law_never_drives_towards_a_person_not_seen_now() -> None:
    robot = _FakeRobot()
    person = _FakePerson(robot)
    law = HandoverFollowLaw(person)  # type: ignore[arg-type]
    law.step(person.see(1.0, 0.0, zone=1, still=True))
    assert law.phase == "approach"
    seen = law.step(person.see(1.0, 0.3, zone=1, still=True))
    coast = law.step(person.see(1.0, 0.3, zone=1, still=False, seen=False))
    assert seen.base_velocity[0] > 0.05  # seen: approaches
    assert coast.base_velocity[0] == 0.0 and coast.base_velocity[1] == 0.0  # coasting: no
    assert coast.base_velocity[2] > 0.1  # ... but turns towards the predicted bearing
    assert not coast.converged


def test_law_turns_the_head_towards_the_person() -> None:
    robot = _FakeRobot(head=(-0.5, 0.0))  # head turned to the box (servo.config default)
    person = _FakePerson(robot)
    law = HandoverFollowLaw(person)  # type: ignore[arg-type]
    out = law.step(person.see(1.5, 1.5 * math.tan(0.2), zone=1, still=False))
    # HeadYaw* = bearing 0.2 rad: 2.0 * (0.2 + 0.5) = 1.4 -> clipped to 0.8 rad/s
    np.testing.assert_allclose(out.joint_velocities["HeadYaw"], 0.8, atol=1e-9)
    np.testing.assert_allclose(out.joint_velocities["HeadPitch"], -0.2, atol=1e-9)


def _evidence(gripper: list[list[float]], box: list[list[float]]) -> ReleaseEvidence:
    return ReleaseEvidence([np.array(g) for g in gripper], [np.array(o) for o in box], 10)


def _check(evidence: ReleaseEvidence) -> str:
    check = ConfirmedRetract.__new__(ConfirmedRetract)
    check.config = DeliveryConfig()
    check.evidence = evidence
    return check.verdict()


def test_release_verdict_from_box_and_gripper_motion() -> None:
    g = [[0.30, -0.16, 0.79], [0.30, -0.16, 0.79], [0.10, -0.16, 0.56], [0.10, -0.16, 0.56]]
    stays = [[0.60, -0.18, 0.99]] * 4
    assert _check(_evidence(g, stays)) == ""
    follows = [[p[0] + 0.3, p[1], p[2] + 0.2] for p in g]  # rigidly with the hand
    assert "box moved 30.5 cm with the hand (30.5 cm)" in _check(_evidence(g, follows))
    # a box estimate drifting 6 cm over the hand's 30.5 cm: released (< half the hand's motion)
    drifts = [[0.60, -0.18, 0.99]] * 2 + [[0.66, -0.18, 0.99]] * 2
    assert _check(_evidence(g, drifts)) == ""
    # 0.6 of the hand's motion: it followed (more than half)
    part = [list(np.array(stays[0]) + 0.6 * (np.array(p) - np.array(g[0]))) for p in g]
    assert "box moved 18.3 cm with the hand (30.5 cm)" in _check(_evidence(g, part))
    assert "seen in 3 of 10 frames" in _check(_evidence(g[:3], stays[:3]))
    assert "moved only 0.0 cm" in _check(_evidence([g[0]] * 4, stays))


# ------------------------------------------------------------------------------- MuJoCo


class _TopCameraTruthBox:
    """Labelled test mode: the true box pose in the top camera when it is in view."""

    def __init__(self, truth: GroundTruth) -> None:
        self.truth = truth

    def process(self, image, intrinsics, stamp):
        cMo = self.truth.relative("c_top", "o")
        if not _in_view(cMo, intrinsics):
            return TruthBoxObservation("not_in_view", None, 0.0, "box outside the image", stamp)
        return TruthBoxObservation("tracking", cMo, 1.0, "", stamp)

    def reset(self) -> None:
        """Nothing to forget."""


def deliver_subtree(robot: SimRobot, m: DeliveryModules, cfg: TreeConfig) -> SimTimeout:
    """trees/mission.py's "6 Deliver" without the grasp watch (the same leaves)."""
    clock = robot_clock(robot)
    age, r = cfg.camera_timeout, cfg.retries

    def find_person(suffix: str) -> Selector:
        return Selector(
            f"FindPerson{suffix}",
            memory=False,
            children=[
                TrackPerson(f"Person?{suffix}", robot, m.person_tracker, max_age=age),
                Search(f"SearchPerson{suffix}", robot, m.person_search, target="person"),
            ],
        )

    follow = Recovery(
        "FollowRecovery",
        child=Sequence(
            "FollowLoop",
            memory=False,
            children=[
                TrackPerson("Person? follow", robot, m.person_tracker, max_age=age),
                FollowPerson("FollowPerson", robot, m.follow),
            ],
        ),
        recovery=find_person(" again"),
        num_retries=r.follow,
        clock=clock,
        stage="follow",
    )
    seq = Sequence(
        "DeliverSeq",
        memory=True,
        children=[
            find_person(""),
            follow,
            PlayMotion("PresentBox", robot, m.present),
            SetHand("ReleaseBox", robot, 0.0, cfg.hand_settle_time),
            PlayMotion("RetractArm", robot, m.retract),
        ],
    )
    return SimTimeout("6 Deliver", seq, cfg.timeouts.deliver, clock, "deliver")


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
    modules = build_delivery_modules(robot, model, _TopCameraTruthBox(truth), config)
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
        m = build_delivery_modules(robot, KinematicModel())
        plain = replace(m.config)
    finally:
        world.close()
    assert isinstance(m.person_tracker, PersonTracker) and isinstance(m.follow, FollowLaw)
    for motion in (m.person_search, m.present, m.retract):
        assert isinstance(motion, Motion)
    assert not isinstance(m.retract, ConfirmedRetract)  # no box tracker: plain retract
    assert plain == DeliveryConfig()
    assert ReleaseNotConfirmed.__mro__[1].__name__ == "PepperTaskError"
