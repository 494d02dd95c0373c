"""Person following in the MuJoCo world (issue #6): seeded paths, occlusion, loss, absence.

The whole chain runs on rendered depth frames: :class:`pepper_task.person_follower.
PersonFollower` (detector -> tracker -> follow servo) drives :class:`sim.robot.SimRobot`;
the simulator's truth only measures the outcome.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pepper_task.person_follower import PersonFollower, PersonFollowerConfig
from servo.follow import FollowConfig
from sim.ground_truth import GroundTruth
from sim.person_scenarios import behind_screen_path, screen_hook, use_path
from sim.robot import SimRobot
from sim.world import World, WorldConfig

Z_STAR = FollowConfig().desired_distance_m  # [m]
SAFETY = FollowConfig().safety_distance_m  # [m]


def _run(world: World, duration: float, follower_config: PersonFollowerConfig | None = None):
    """Follow for ``duration`` [s]; returns (steps, true distances [m]) per control step."""
    robot, truth = SimRobot(world), GroundTruth(world)
    follower = PersonFollower(robot, config=follower_config)
    steps, dists = [], []
    while robot.time < duration:
        out = follower.step(truth.relative("b", "c_depth"))
        robot.set_base_velocity(*out.base_velocity)
        steps.append(out)
        dists.append(float(np.hypot(*truth.bMp[:2, 3])))
        robot.advance()
    return steps, np.array(dists)


def _check_following(steps, dists) -> None:
    statuses = [s.status for s in steps]
    assert not any(s.failed for s in steps), steps[-1].reason
    first = statuses.index("converged")  # the servo converged at some point
    after = dists[first:]
    assert np.max(np.abs(after - Z_STAR)) < 0.3, np.max(np.abs(after - Z_STAR))
    following = [d for d, s in zip(dists, steps) if s.target_id is not None]
    assert min(following) >= SAFETY
    ids = {s.target_id for s in steps if s.target_id is not None}
    assert len(ids) == 1  # one person, one track from first sight on


@pytest.mark.parametrize(("scenario", "seed"), [("straight", 1), ("turning", 2), ("stopping", 3)])
def test_follows_seeded_path_within_0p3_m(scenario: str, seed: int) -> None:
    world = World(WorldConfig(seed=seed, person=scenario))
    try:
        duration = max(20.0, world.person_path.duration + 10.0)
        steps, dists = _run(world, duration)
        _check_following(steps, dists)
    finally:
        world.close()


def _screen_world(hidden_pause_s: float) -> World:
    world = World(
        WorldConfig(randomize=False, robot_nominal=(0.0, 0.0, math.pi), person="absent"),
        spec_hook=screen_hook(-2.6, -0.4, width=1.0),
    )
    use_path(world, behind_screen_path(hidden_pause_s=hidden_pause_s))
    return world


def test_reacquires_person_hidden_for_less_than_the_grace_period() -> None:
    world = _screen_world(0.0)
    try:
        steps, dists = _run(world, 12.0)
        runs, run = [], 0  # lengths of the coasting streaks [control steps]
        for s in steps:
            run = run + 1 if s.status == "coasting" else 0
            runs.append(run)
        hidden = max(runs) * world.config.control_dt  # [s]
        # hidden behind the screen for over a second, less than the 3 s grace period
        assert 1.0 < hidden < 3.0, hidden
        _check_following(steps, dists)
        assert steps[-1].status == "converged"
    finally:
        world.close()


def test_person_hidden_beyond_the_grace_period_is_lost_with_a_reason() -> None:
    world = _screen_world(6.0)
    try:
        steps, _ = _run(world, 10.0)
        lost = [s for s in steps if s.status == "lost"]
        assert lost, steps[-1].reason
        assert "grace period" in lost[0].reason and lost[0].target_id == 1
        assert all(s.base_velocity == (0.0, 0.0, 0.0) for s in lost)
        assert steps[-1].status == "lost"  # terminal until reset
    finally:
        world.close()


def test_person_never_appearing_is_not_found_with_a_reason() -> None:
    world = World(WorldConfig(seed=4, person="absent"))
    try:
        steps, _ = _run(world, 8.0, PersonFollowerConfig(search_timeout_s=6.0))
        assert {s.status for s in steps} == {"searching", "not_found"}
        first = next(s for s in steps if s.status == "not_found")
        assert first.stamp == pytest.approx(6.05, abs=0.06)
        assert "nobody found" in first.reason and "no_person" in first.reason
        assert all(s.base_velocity == (0.0, 0.0, 0.0) for s in steps if s.failed)
        searching = [s for s in steps if s.status == "searching"]
        np.testing.assert_allclose([s.base_velocity[2] for s in searching], 0.6, atol=1e-12)
    finally:
        world.close()
