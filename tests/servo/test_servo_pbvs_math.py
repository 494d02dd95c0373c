"""PBVS error, interaction matrix (finite differences) and the closed-form twin."""

import numpy as np
import pinocchio as pin
import pytest

from core.frames import exp_rot, inv, make_pose, skew, thetau
from servo.pbvs import (
    camera_pose_error,
    hand_pose_error,
    interaction_matrix,
    l_thetau,
    pbvs_twist,
    pbvs_twist_closed_form,
    pose_to_error,
)


def _random_pose(rng: np.random.Generator, max_angle: float = 2.5) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return make_pose(exp_rot(axis * rng.uniform(0.05, max_angle)), rng.normal(scale=0.3, size=3))


def _thesis_l_thetau(tu: np.ndarray) -> np.ndarray:
    """Eq. 3.4 as printed, with -theta/2."""
    theta = np.linalg.norm(tu)
    u = tu / theta
    S = skew(u)
    c = 1 - np.sinc(theta / np.pi) / np.sinc(theta / (2 * np.pi)) ** 2
    return np.eye(3) - theta / 2 * S + c * S @ S


def test_l_thetau_matches_finite_differences_of_body_rotation() -> None:
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(20):
        R0 = _random_pose(rng, 3.0)[:3, :3]
        w = rng.normal(size=3)
        # hdRh(t) = R0 exp(t [w]x): w is the hand's angular velocity in the hand frame
        fd = (thetau(R0 @ exp_rot(w * h)) - thetau(R0 @ exp_rot(-w * h))) / (2 * h)
        np.testing.assert_allclose(l_thetau(thetau(R0)) @ w, fd, rtol=0, atol=1e-7)


def test_thesis_sign_is_for_the_inverse_rotation() -> None:
    """-theta/2 (as printed in eq. 3.4) fails for theta u(hdRh) but holds for theta u(hRhd)."""
    rng = np.random.default_rng(2)
    h = 1e-6
    R0 = _random_pose(rng, 2.0)[:3, :3]
    w = np.array([0.3, -0.5, 0.8])
    tu = thetau(R0)
    fd = (thetau(R0 @ exp_rot(w * h)) - thetau(R0 @ exp_rot(-w * h))) / (2 * h)
    assert np.linalg.norm(_thesis_l_thetau(tu) @ w - fd) > 0.1
    # theta u of the inverse rotation hRhd = R0^T, same body velocity, derivative = -L' w
    fd_inv = (thetau((R0 @ exp_rot(w * h)).T) - thetau((R0 @ exp_rot(-w * h)).T)) / (2 * h)
    np.testing.assert_allclose(-_thesis_l_thetau(thetau(R0.T)) @ w, fd_inv, atol=1e-7)


def test_l_thetau_small_angle_and_fixed_axis() -> None:
    np.testing.assert_allclose(l_thetau(np.zeros(3)), np.eye(3), atol=1e-15)
    tu = np.array([1e-6, -2e-6, 3e-6])
    np.testing.assert_allclose(l_thetau(tu), np.eye(3) + 0.5 * skew(tu), atol=1e-12)
    tu = np.array([0.4, -1.1, 0.7])
    np.testing.assert_allclose(l_thetau(tu) @ tu, tu, atol=1e-14)  # L theta u = theta u


def test_interaction_matrix_matches_finite_differences_of_se3_error() -> None:
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(10):
        M0 = _random_pose(rng)
        xi = rng.normal(size=6)  # twist (v, w) of the moving frame in itself
        plus = M0 @ pin.exp6(xi * h).homogeneous
        minus = M0 @ pin.exp6(-xi * h).homogeneous
        fd = (pose_to_error(plus) - pose_to_error(minus)) / (2 * h)
        np.testing.assert_allclose(interaction_matrix(M0) @ xi, fd, atol=1e-7)


def test_pbvs_twist_equals_closed_form_twin() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        M = _random_pose(rng, 3.0)
        lam = rng.uniform(0.01, 2.0)
        np.testing.assert_allclose(
            pbvs_twist(M, lam), pbvs_twist_closed_form(M, lam), rtol=1e-10, atol=1e-12
        )


def test_closed_form_gives_exponential_error_decay() -> None:
    """e_dot = L v = -lambda e under the law, for every component."""
    rng = np.random.default_rng(5)
    M = _random_pose(rng, 2.0)
    lam = 0.7
    edot = interaction_matrix(M) @ pbvs_twist_closed_form(M, lam)
    np.testing.assert_allclose(edot, -lam * pose_to_error(M), atol=1e-12)


def test_hand_and_camera_errors_follow_eq_3_2() -> None:
    rng = np.random.default_rng(6)
    cMo, oMhd, cMh, cdMo = (_random_pose(rng) for _ in range(4))
    hdMh = hand_pose_error(cMo, oMhd, cMh)
    np.testing.assert_allclose(hdMh, inv(oMhd) @ inv(cMo) @ cMh, atol=1e-12)
    np.testing.assert_allclose(
        hand_pose_error(cMo, oMhd, cMo @ oMhd), np.eye(4), atol=1e-12
    )  # hand at its goal -> identity
    np.testing.assert_allclose(camera_pose_error(cdMo, cdMo), np.eye(4), atol=1e-12)
    e = pose_to_error(hdMh)
    np.testing.assert_allclose(e[:3], hdMh[:3, 3])
    np.testing.assert_allclose(exp_rot(e[3:]), hdMh[:3, :3], atol=1e-12)


def test_bad_pose_shape_is_a_servo_error() -> None:
    from servo.errors import ServoError

    with pytest.raises(ServoError):
        pose_to_error(np.eye(3))
