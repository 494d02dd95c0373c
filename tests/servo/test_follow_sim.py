"""Person following in the MuJoCo world (issue #6): seeded paths, occlusion, loss, absence.

The whole chain runs on rendered depth frames: the mission's own stage-6 modules
(:class:`pepper_task.bench.person.MissionFollower`: the person target
:class:`perception.person_target.PersonTarget`, the hand-over law
:class:`servo.handover.HandoverFollowLaw`, the person search) drive
:class:`sim.robot.SimRobot`; the simulator's truth only measures the outcome.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pepper_task.bench.person import FollowStep, MissionFollower
from servo.follow import FollowConfig
from servo.handover import DeliveryConfig
from servo.kinematics import KinematicModel
from sim.ground_truth import GroundTruth
from sim.person_scenarios import behind_screen_path, screen_hook, use_path
from sim.robot import SimRobot
from sim.world import World, WorldConfig

Z_STAR = FollowConfig().desired_distance_m  # [m] the follow phase's
SAFETY = FollowConfig().safety_distance_m  # [m]
COAST = DeliveryConfig().coast_s  # [s]


def _run(world: World, duration: float, config: DeliveryConfig | None = None):
    """Follow for ``duration`` [s]; returns (steps, times [s], true distances [m], follower)."""
    robot, truth = SimRobot(world), GroundTruth(world)
    follower = MissionFollower(robot, KinematicModel(), config)
    steps: list[FollowStep] = []
    times, dists = [], []
    while robot.time < duration:
        out = follower.step()
        robot.set_joint_velocities(out.joint_velocities)
        robot.set_base_velocity(*out.base_velocity)
        steps.append(out)
        times.append(float(robot.time))
        dists.append(float(np.hypot(*truth.bMp[:2, 3])))
        robot.advance()
    return steps, np.array(times), np.array(dists), follower


def _check_following(steps: list[FollowStep], dists: np.ndarray, follower) -> None:
    statuses = [s.status for s in steps]
    assert not any(s.failed for s in steps), steps[-1].reason
    first = next(i for i, s in enumerate(statuses) if s.endswith(":converged"))
    # once converged, the follow phase keeps Z* within 0.3 m; the approach ends at the
    # hand-over distance (0.75 m of the body centre, the floor point ~0.1 m further)
    after = [d for d, s in zip(dists[first:], statuses[first:]) if s.startswith("follow:")]
    assert all(abs(d - Z_STAR) < 0.3 for d in after), max(abs(np.array(after) - Z_STAR))
    assert statuses[-1] == "approach:converged" and 0.7 <= dists[-1] <= 0.95, dists[-1]
    seen = [d for d, s in zip(dists, steps) if s.observation.status == "visible"]
    assert min(seen) >= SAFETY
    # one person, one track from first sight on
    assert follower.target.target_id == 1 and follower.target.tracker.dropped_track(1) is None


@pytest.mark.parametrize(("scenario", "seed"), [("straight", 1), ("turning", 2), ("stopping", 3)])
def test_follows_seeded_path_within_0p3_m(scenario: str, seed: int) -> None:
    world = World(WorldConfig(seed=seed, person=scenario))
    try:
        duration = max(20.0, world.person_path.duration + 10.0)
        steps, _, dists, follower = _run(world, duration)
        _check_following(steps, dists, follower)
    finally:
        world.close()


def _screen_world(hidden_pause_s: float) -> World:
    world = World(
        WorldConfig(randomize=False, robot_nominal=(0.0, 0.0, math.pi), person="absent"),
        spec_hook=screen_hook(-2.6, -0.4, width=1.0),
    )
    use_path(world, behind_screen_path(hidden_pause_s=hidden_pause_s))
    return world


def _longest(flags: list[bool], dt: float) -> float:
    """[s] the longest run of True."""
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best * dt


def test_reacquires_person_hidden_for_less_than_the_grace_period() -> None:
    world = _screen_world(0.0)
    try:
        steps, _, dists, follower = _run(world, 12.0)
        dt = world.config.control_dt
        # coasting on the prediction for at most the coast time, then searching
        assert _longest([s.status.endswith(":coasting") for s in steps], dt) <= COAST + dt
        first = next(i for i, s in enumerate(steps) if s.observation.seen)
        hidden = _longest([not s.observation.seen for s in steps[first:]], dt)  # [s]
        # hidden behind the screen for over a second, less than the 3 s grace period: the
        # tracker still has the person when they come out, so it is the same track
        assert 1.0 < hidden < 3.0, hidden
        _check_following(steps, dists, follower)
    finally:
        world.close()


def test_person_hidden_beyond_the_grace_period_is_lost_with_a_reason() -> None:
    world = _screen_world(6.0)
    try:
        steps, times, _, follower = _run(world, 10.0)
        dt = world.config.control_dt
        coasting = [s.status.endswith(":coasting") for s in steps]
        assert COAST - 0.2 <= _longest(coasting, dt) <= COAST + dt
        searching = [s for s in steps if s.status == "searching"]
        first = next(i for i, s in enumerate(steps) if s.observation.seen)
        lost = next(i for i, s in enumerate(steps) if s.status == "searching" and i > first)
        assert "person not seen in the newest frame" in steps[lost].reason
        assert "nobody in view" in steps[-1].reason  # the tracker dropped the person
        dropped = follower.target.tracker.dropped_track(1)
        assert dropped is not None and "grace period" in dropped.reason
        assert times[-1] - dropped.last_seen > 3.0
        # the search turns in place; nothing moves the base towards the unseen person
        np.testing.assert_allclose(
            [s.base_velocity for s in searching], [(0.0, 0.0, 0.4)] * len(searching), atol=1e-12
        )
        assert steps[-1].status == "searching"
    finally:
        world.close()


def test_person_never_appearing_is_not_found_with_a_reason() -> None:
    world = World(WorldConfig(seed=4, person="absent"))
    try:
        config = DeliveryConfig(search_turns=0.4)  # 2 pi 0.4 / 0.4 rad/s = 6.28 s of search
        steps, times, _, _ = _run(world, 8.0, config)
        assert {s.status for s in steps} == {"searching", "not_found"}
        first = next(i for i, s in enumerate(steps) if s.status == "not_found")
        assert times[first] == pytest.approx(config.search_duration_s(), abs=0.06)
        assert "nobody in view" in steps[first].reason
        assert all(s.base_velocity == (0.0, 0.0, 0.0) for s in steps if s.failed)
        searching = [s for s in steps if s.status == "searching"]
        np.testing.assert_allclose([s.base_velocity[2] for s in searching], 0.4, atol=1e-12)
    finally:
        world.close()
