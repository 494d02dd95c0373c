"""Follow servo safety (issue #6): back away from, and step aside of, a person walking at it.

Pure kinematics (no MuJoCo): the closest-approach prediction, the evasion direction of
servo/follow.py's module docstring, and a closed loop in which a point person walks straight
through the robot's position faster than the base can reverse.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from servo.follow import FollowConfig, FollowServo, retreat_only

SAFETY = FollowConfig().safety_distance_m  # [m]
S = FollowConfig().max_linear_mps  # [m/s]


def test_closest_approach_of_a_straight_walk() -> None:
    servo = FollowServo()
    # walking along y = 0.4 towards -x at 1 m/s from x = 1.5: passes at 0.4 m after 1.5 s
    assert servo.closest_approach(np.array([1.5, 0.4]), np.array([-1.0, 0.0])) == pytest.approx(
        0.4, abs=1e-12
    )
    # the horizon (2 s) ends first: from x = 3.0 it is at x = 1.0 then
    assert servo.closest_approach(np.array([3.0, 0.4]), np.array([-1.0, 0.0])) == pytest.approx(
        math.hypot(1.0, 0.4), abs=1e-12
    )
    # walking away: the closest point is now
    assert servo.closest_approach(np.array([1.0, 0.0]), np.array([0.5, 0.0])) == pytest.approx(
        1.0, abs=1e-12
    )


@pytest.mark.parametrize("vp", [0.8, 1.0])
def test_evasion_direction_maximises_the_passing_distance(vp: float) -> None:
    servo = FollowServo()
    p = np.array([1.2, 0.05])  # the robot is 0.05 m right of the walker's line (walking -x)
    w = np.array([-vp, 0.0])
    out = servo.step(p, w)
    assert out.status == "evading" and out.reason
    v = np.array(out.base_velocity[:2])
    a = min(S * S / vp, vp, S)  # [m/s] along the walking direction
    np.testing.assert_allclose(v, [-a, -math.sqrt(S * S - a * a)], atol=1e-12)
    assert float(v @ p) <= 0.0  # never towards the person
    np.testing.assert_allclose(np.linalg.norm(v), S, rtol=1e-12)
    assert out.base_velocity[2] == pytest.approx(1.5 * math.atan2(0.05, 1.2), abs=1e-12)
    # for s < |w| the relative velocity makes the largest angle with the line: sin = s / |w|
    r = w - v
    if S < vp:
        np.testing.assert_allclose(abs(r[1]) / np.linalg.norm(r), S / vp, rtol=1e-9)


def test_no_evasion_when_the_nominal_law_keeps_the_distance() -> None:
    servo = FollowServo()
    # a slow walker (0.3 m/s) towards the robot: the feed-forward reverses at the same speed
    out = servo.step(np.array([1.2, 0.0]), np.array([-0.3, 0.0]))
    assert out.status in ("following", "converged")
    np.testing.assert_allclose(out.base_velocity, (-0.3, 0.0, 0.0), atol=1e-12)
    # a still person at 0.8 m: the ordinary law backs off to Z*, no evasion
    still = servo.step(np.array([0.8, 0.0]), np.zeros(2))
    assert still.status == "following" and -S <= still.base_velocity[0] < 0.0
    assert still.base_velocity[1] == 0.0


def test_person_behind_walking_at_the_robot_is_evaded() -> None:
    servo = FollowServo()
    out = servo.step(np.array([-1.0, 0.0]), np.array([0.9, 0.0]))  # behind, nominal: turning
    assert out.status == "evading"
    v = np.array(out.base_velocity[:2])
    assert v[0] > 0.0 and abs(v[1]) > 0.0 and float(v @ [-1.0, 0.0]) <= 0.0


def _walk_through(vp: float, offset: float, dt: float = 0.05, acc: float = 1.0) -> float:
    """A point person walks along y = offset through x = 0 at ``vp`` [m/s], starting 4 m ahead
    of a robot that follows with the servo (omnidirectional base, acceleration ``acc``
    [m/s^2], rotation included); returns the smallest distance [m]."""
    servo = FollowServo()
    pose = np.zeros(3)  # robot (x, y, yaw) in the world [m, m, rad]
    vel = np.zeros(3)  # applied base twist
    p_w, w_w = np.array([4.0, offset]), np.array([-vp, 0.0])
    d_min = math.inf
    for _ in range(int(12.0 / dt)):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        R = np.array([[c, -s], [s, c]])
        p_b, w_b = R.T @ (p_w - pose[:2]), R.T @ w_w
        cmd = np.array(servo.step(p_b, w_b).base_velocity)
        dv = cmd[:2] - vel[:2]
        n = float(np.linalg.norm(dv))
        vel[:2] += dv * min(1.0, acc * dt / n) if n > 0 else 0.0
        vel[2] += float(np.clip(cmd[2] - vel[2], -3.0 * dt, 3.0 * dt))
        pose[:2] += R @ vel[:2] * dt
        pose[2] += vel[2] * dt
        p_w = p_w + w_w * dt
        d_min = min(d_min, float(np.linalg.norm(p_w - pose[:2])))
    return d_min


@pytest.mark.parametrize("vp", [0.5, 0.75, 1.0])
@pytest.mark.parametrize("offset", [0.0, 0.3, -0.5])
def test_walker_passing_through_the_robot_keeps_the_safety_distance(
    vp: float, offset: float
) -> None:
    d_min = _walk_through(vp, offset)
    assert d_min >= SAFETY, (vp, offset, d_min)


def test_config_rejects_bad_evasion_settings() -> None:
    with pytest.raises(ConfigError):
        FollowConfig(evade_horizon_s=0.0)
    with pytest.raises(ConfigError):
        FollowConfig(evade_margin_m=-0.1)


def test_evasion_keeps_its_side_while_the_offset_flips_and_forgets_it_after() -> None:
    servo = FollowServo()
    w = np.array([-1.0, 0.0])  # walking at the robot along -x
    first = servo.step(np.array([1.2, -0.02]), w)  # robot 2 cm right of the walker's line
    assert first.status == "evading" and first.base_velocity[1] > 0.3  # steps further: +y
    for k, y in enumerate([0.02, -0.01, 0.03, 0.01]):  # noise flips the offset's sign
        out = servo.step(np.array([1.1 - 0.1 * k, y]), w)
        assert out.status in ("evading", "too_close")
        assert out.base_velocity[1] > 0.3, (k, out.base_velocity)  # same side
        assert float(np.array(out.base_velocity[:2]) @ [1.1 - 0.1 * k, y]) <= 0.0
    calm = servo.step(np.array([2.5, 0.0]), np.array([0.0, 0.0]))  # nobody approaching
    assert calm.status in ("following", "converged")
    again = servo.step(np.array([1.2, 0.02]), w)  # a new evasion takes the new offset's side
    assert again.base_velocity[1] < -0.3
    # the robot is at -p from the person; the left of a walker heading -x is -y
    assert FollowServo.offset_side(np.array([1.0, -0.5]), w) == -1.0  # robot at +y: right
    assert FollowServo.offset_side(np.array([1.0, 0.5]), w) == 1.0
    assert FollowServo.offset_side(np.array([1.0, 0.0]), w) == 1.0  # on the line: left


def test_retreat_only_never_moves_towards_the_person() -> None:
    p = np.array([1.0, 0.5, 0.0])  # [m] predicted person, base frame
    assert retreat_only((-0.2, 0.1, 0.3), p) == (-0.2, 0.1, 0.3)  # v . p = -0.15 < 0: away
    assert retreat_only((0.2, 0.0, -0.3), p) == (0.0, 0.0, -0.3)  # towards: rotation only
    assert retreat_only((0.1, -0.2, 0.4), p) == (0.0, 0.0, 0.4)  # v . p = 0: not away
