"""Follow servo: interaction matrix, decay rate, limits, safety, closed loop behind a walker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from perception.people_tracker import PeopleTracker
from servo.follow import FollowConfig, FollowServo


def _features(p_b: np.ndarray, z_star: float = 1.2) -> np.ndarray:
    return np.array([-p_b[1] / p_b[0], math.log(p_b[0] / z_star)])


def _person_in_base(p_w: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Person at ``p_w`` (2,) seen from a base at (x, y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = p_w - pose[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], 0.0])


def _integrate(pose: np.ndarray, u: tuple[float, float, float], dt: float) -> np.ndarray:
    """Exact unicycle-with-lateral integration of a constant base twist over ``dt``."""
    vx, vy, wz = u
    n = 20
    for _ in range(n):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + np.array([c * vx - s * vy, s * vx + c * vy, wz]) * (dt / n)
    return pose


@pytest.mark.parametrize("p", [(2.0, 0.3), (1.0, -0.4), (3.0, 1.0)])
def test_interaction_matrix_matches_finite_differences(p: tuple[float, float]) -> None:
    servo = FollowServo()
    p_b = np.array([p[0], p[1], 0.0])
    x, Z = -p[1] / p[0], p[0]
    L = servo.interaction_matrix(x, Z)
    h = 1e-6
    for j in range(3):
        u = np.zeros(3)
        u[j] = 1.0
        pose = _integrate(np.zeros(3), tuple(u), h)
        s1 = _features(_person_in_base(p_b[:2], pose))
        np.testing.assert_allclose((s1 - _features(p_b)) / h, L[:, j], atol=1e-5)


def test_feedforward_term_matches_finite_differences() -> None:
    cfg = FollowConfig(gain_zero=1.0, gain_inf=1.0)
    servo = FollowServo(cfg)
    p_b = np.array([1.4, 0.1, 0.0])  # near Z*: the twist stays inside the limits
    w = np.array([0.15, -0.1, 0.0])
    with_ff = np.array(servo.step(p_b, w).base_velocity)
    without = np.array(servo.step(p_b).base_velocity)
    # s' = L u + ds/dt = -lambda e in both cases: L (u_ff - u) = -ds/dt
    L = servo.interaction_matrix(-p_b[1] / p_b[0], p_b[0])
    h = 1e-6
    dsdt = (_features(p_b + h * w) - _features(p_b)) / h
    np.testing.assert_allclose(L @ (with_ff - without), -dsdt, atol=1e-5)


def test_error_decays_at_the_gain_rate() -> None:
    lam = 0.8
    servo = FollowServo(FollowConfig(gain_zero=lam, gain_inf=lam))
    person = np.array([1.45, 0.12])
    pose = np.zeros(3)
    dt = 0.01
    e0 = _features(_person_in_base(person, pose))
    for k in range(1, 301):
        cmd = servo.step(_person_in_base(person, pose))
        assert max(abs(cmd.base_velocity[0]), abs(cmd.base_velocity[2])) < 0.55  # unsaturated
        pose = _integrate(pose, cmd.base_velocity, dt)
        if k % 50 == 0:
            e = _features(_person_in_base(person, pose))
            np.testing.assert_allclose(e, e0 * math.exp(-lam * k * dt), atol=2e-3, rtol=0.02)
    final = servo.step(_person_in_base(person, pose))
    assert final.converged and final.t_norm < 0.05


def test_adaptive_gain_values() -> None:
    cfg = FollowConfig()
    assert cfg.gain(0.0) == pytest.approx(1.0)
    assert cfg.gain(10.0) == pytest.approx(0.8, abs=1e-9)
    h = 1e-7
    assert (cfg.gain(h) - cfg.gain(0.0)) / h == pytest.approx(-7.0, rel=1e-3)


def test_limits_safety_turning_and_invalid_input() -> None:
    servo = FollowServo()
    far = servo.step(np.array([4.0, 0.8, 0.0]))
    vx, vy, wz = far.base_velocity
    assert math.hypot(vx, vy) == pytest.approx(0.55, rel=1e-9) or abs(wz) == pytest.approx(2.0)
    assert math.hypot(vx, vy) <= 0.55 + 1e-12 and abs(wz) <= 2.0 + 1e-12
    assert vx > 0 and wz > 0 and vy == 0.0
    assert far.status == "following" and far.distance_error_m == pytest.approx(
        math.hypot(4, 0.8) - 1.2
    )

    close = servo.step(np.array([0.5, 0.1, 0.0]))  # nearer than 0.6 m: backs straight away
    assert close.status == "too_close"
    p_hat = np.array([0.5, 0.1]) / math.hypot(0.5, 0.1)
    np.testing.assert_allclose(close.base_velocity[:2], -0.55 * p_hat, atol=1e-12)
    stop = FollowServo(FollowConfig(allow_reverse=False)).step(np.array([0.5, 0.1, 0.0]))
    assert stop.status == "too_close" and stop.base_velocity == (0.0, 0.0, 0.0)

    behind = servo.step(np.array([-1.0, 1.0, 0.0]))
    assert behind.status == "turning" and behind.base_velocity[:2] == (0.0, 0.0)
    assert behind.base_velocity[2] == pytest.approx(2.0)  # clipped 1.5 * 3pi/4
    right = servo.step(np.array([0.5, -1.5, 0.0]))
    assert right.status == "turning" and right.base_velocity[2] < 0.0

    bad = servo.step(np.array([np.nan, 1.0, 0.0]))
    assert bad.status == "invalid" and bad.base_velocity == (0.0, 0.0, 0.0) and bad.reason
    pose = np.eye(4)
    pose[:3, 3] = (2.0, 0.0, 0.0)
    assert servo.step(pose).base_velocity[0] > 0.0  # a (4, 4) bMp is accepted
    assert servo.step(pose).joint_velocities == {}

    near = FollowServo(FollowConfig(allow_reverse=False)).step(np.array([0.9, 0.0, 0.0]))
    assert near.base_velocity == (0.0, 0.0, 0.0)
    back = FollowServo().step(np.array([0.9, 0.0, 0.0]))
    assert back.base_velocity[0] < 0.0

    lateral = FollowServo(FollowConfig(use_lateral=True)).step(np.array([2.0, 0.5, 0.0]))
    assert lateral.base_velocity[1] > 0.0
    with pytest.raises(ConfigError):
        FollowConfig(safety_distance_m=1.5)


def _walk(t: float) -> np.ndarray:
    """A walker: 2 m ahead, straight at 0.4 m/s for 6 s, a left arc, a stop at t = 20 s."""
    v = 0.4
    if t < 6.0:
        return np.array([2.0 + v * t, 0.0])
    start = np.array([2.0 + v * 6.0, 0.0])
    r = 2.0
    phi = min(v * (t - 6.0) / r, v * 14.0 / r)  # arc until the stop
    return start + r * np.array([math.sin(phi), 1.0 - math.cos(phi)])


@pytest.mark.parametrize("noisy", [False, True])
def test_closed_loop_follows_a_walker(noisy: bool) -> None:
    """Integrate the base twist at 20 Hz behind a walking person (perception at 20 Hz)."""
    rng = np.random.default_rng(42)
    servo = FollowServo()
    tracker = PeopleTracker()
    pose = np.zeros(3)
    dt = 0.05
    distances, errs_after = [], []
    for k in range(int(30.0 / dt)):
        t = k * dt
        p_w = _walk(t)
        if noisy:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            odomMb = np.eye(4)
            odomMb[:2, :2] = [[c, -s], [s, c]]
            odomMb[:2, 3] = pose[:2]
            sigma = tracker.config.meas_std_m  # [m] as noisy as the filter assumes
            meas = _person_in_base(p_w, pose) + np.append(rng.normal(0.0, sigma, 2), 0.0)
            tracker.update([meas], t, odomMb)
            target = tracker.select_target(1, odomMb)
            if target is None:
                pose = _integrate(pose, (0.0, 0.0, 0.0), dt)
                continue
            cmd = servo.step(target.position_in_base(odomMb), target.velocity_in_base(odomMb))
        else:
            w = (_walk(t + 1e-3) - p_w) / 1e-3
            c, s = math.cos(pose[2]), math.sin(pose[2])
            w_b = np.array([c * w[0] + s * w[1], -s * w[0] + c * w[1], 0.0])
            cmd = servo.step(_person_in_base(p_w, pose), w_b)
        pose = _integrate(pose, cmd.base_velocity, dt)
        d = float(np.linalg.norm(_walk(t + dt) - pose[:2]))
        distances.append(d)
        if t > 4.0:
            errs_after.append(abs(d - 1.2))
    assert min(distances) > 0.6  # never closer than the safety distance
    assert max(errs_after) < 0.3  # within 0.3 m of Z* once converged (after 4 s)
    assert np.mean(errs_after[-100:]) < 0.05  # settled at Z* behind the stopped person


def test_never_translates_towards_a_person_nearer_than_z_star() -> None:
    """Turning towards an off-axis person nearer than Z*, the depth-feature law would drive
    forward (dZ/dt = -vx + wz py); the servo removes the translation towards the person, and
    leaves the command alone beyond Z*."""
    cfg = FollowConfig()
    servo = FollowServo(cfg)
    p = np.array([0.66, 0.52])  # [m] 0.84 m < Z* = 1.2 m, 38 deg off the heading
    walk = np.array([0.0, 1.0])  # [m/s] walking across, to the robot's left
    nominal = servo._nominal(float(p[0]), float(p[1]), walk)
    assert nominal.base_velocity[0] > 0.5  # the feed-forward alone drives forward, at them
    cmd = servo.step(p, walk)
    v = np.array(cmd.base_velocity[:2])
    assert float(v @ p) / np.linalg.norm(p) <= 1e-12
    assert cmd.base_velocity[2] == pytest.approx(nominal.base_velocity[2])  # still turns
    far = np.array([2.0, 0.3])  # beyond Z*: the law's command unchanged
    free = FollowServo(cfg)
    assert (
        free.step(far, np.zeros(2)).base_velocity
        == free._nominal(2.0, 0.3, np.zeros(2)).base_velocity
    )
    lateral = FollowServo(FollowConfig(use_lateral=True))
    v_lat = np.array(lateral.step(p, walk).base_velocity[:2])
    assert float(v_lat @ p) / np.linalg.norm(p) <= 1e-9
