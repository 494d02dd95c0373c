"""core.frames: planar poses, pose interpolation, SO(3) log and exp."""

from __future__ import annotations

import math

import numpy as np

from core.frames import exp_rot, interpolate_pose, inv, make_pose, planar_pose, pose_error, thetau


def test_planar_pose_is_a_rotation_about_z_and_composes_like_odometry() -> None:
    rng = np.random.default_rng(0)
    for _ in range(10):
        x, y, yaw = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)
        M = planar_pose(x, y, yaw)
        np.testing.assert_allclose(M, make_pose(exp_rot([0.0, 0.0, yaw]), [x, y, 0.0]), atol=1e-12)
        # a step (dx, dy, dyaw) in the moving frame: the odometry update
        dx, dy, dyaw = rng.uniform(-0.5, 0.5, 3)
        x1 = x + dx * math.cos(yaw) - dy * math.sin(yaw)
        y1 = y + dx * math.sin(yaw) + dy * math.cos(yaw)
        np.testing.assert_allclose(
            M @ planar_pose(dx, dy, dyaw), planar_pose(x1, y1, yaw + dyaw), atol=1e-12
        )


def test_interpolate_pose_ends_and_midpoint() -> None:
    A = planar_pose(0.2, -0.1, 0.3)
    B = make_pose(exp_rot([0.1, -0.2, 0.9]), [0.5, 0.4, 0.2])
    np.testing.assert_allclose(interpolate_pose(A, B, 0.0), A, atol=1e-12)
    np.testing.assert_allclose(interpolate_pose(A, B, 1.0), B, atol=1e-12)
    M = interpolate_pose(A, B, 0.5)
    _, r_a = pose_error(M, A)
    _, r_b = pose_error(inv(M) @ B, np.eye(4))
    assert abs(r_a - r_b) < 1e-9 and r_a > 0.1  # halfway in rotation
    np.testing.assert_allclose(M[:3, 3], 0.5 * (A[:3, 3] + B[:3, 3]), atol=1e-12)


def test_log_and_exp_agree_with_pinocchio_to_the_last_bit() -> None:
    """core.frames' SO(3) log/exp (no Pinocchio) give Pinocchio's log3/exp3 bit for bit, from
    tiny to near-pi rotations and on slightly non-orthogonal matrices (as products of poses
    are): the servo's errors are the same on either."""
    import pinocchio as pin

    rng = np.random.default_rng(3)
    magnitudes = (0.0, 1e-9, 1e-6, 5e-5, 2e-4, 1e-3, 0.1, 1.0, 3.0, math.pi - 1e-3, math.pi - 1e-6)
    for magnitude in magnitudes:
        for _ in range(300):
            u = rng.normal(size=3)
            w = magnitude * u / np.linalg.norm(u)
            assert np.array_equal(exp_rot(w), pin.exp3(w))
            R = pin.exp3(w) + rng.normal(size=(3, 3)) * 1e-12 * rng.integers(0, 2)
            assert np.array_equal(thetau(R), pin.log3(R)), (magnitude, R)
            np.testing.assert_allclose(exp_rot(thetau(R)), R, rtol=0, atol=1e-9)
    assert np.array_equal(thetau(np.diag([1.0, -1.0, -1.0])), pin.log3(np.diag([1.0, -1.0, -1.0])))
