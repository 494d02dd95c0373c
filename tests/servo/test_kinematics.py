"""KinematicModel: FK against the URDF figures, Jacobians against finite differences."""

import numpy as np
import pinocchio as pin
import pytest

from core.frames import inv
from servo.kinematics import BASE_JOINTS, RIGHT_ARM, CalibrationError, KinematicModel

FRAMES = ("r_wrist", "r_gripper", "r_hand_markers", "CameraBottom_optical", "torso")

# Neutral-pose poses in base_footprint, computed once from the qibullet URDF with
# pinocchio.buildModelFromUrdf (the URDF itself is not shipped with the project).
URDF_NEUTRAL = {
    "torso": ([-0.00002, 0.0, 0.681], np.eye(3)),
    "r_wrist": (
        [0.272333, -0.16474, 0.930415],
        [[0.987688, 0.0, -0.156434], [0.0, 1.0, 0.0], [0.156434, 0.0, 0.987688]],
    ),
    "CameraBottom_optical": (
        [0.0546, 0.0, 1.05167],
        [[0.0, -0.642788, 0.766044], [-1.0, 0.0, 0.0], [0.0, -0.766044, -0.642788]],
    ),
    "CameraTop_optical": ([0.04799, 0.0, 1.15274], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]),
    "CameraDepth_optical": ([0.01336, 0.039, 1.1093], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]),
}
URDF_R_GRIPPER_NEUTRAL = [0.344291, -0.16474, 0.923564]  # translation only (we keep r_wrist axes)
# URDF r_wrist at RShoulderPitch 0.3, RShoulderRoll -0.4, RElbowYaw 1.2, RElbowRoll 0.8,
# RWristYaw -0.5, HeadYaw 0.2, HeadPitch 0.1
URDF_Q2 = dict(
    RShoulderPitch=0.3,
    RShoulderRoll=-0.4,
    RElbowYaw=1.2,
    RElbowRoll=0.8,
    RWristYaw=-0.5,
    HeadYaw=0.2,
    HeadPitch=0.1,
)
URDF_Q2_POSES = {
    "r_wrist": (
        [0.22251, -0.232291, 0.941287],
        [
            [0.837533, -0.266472, -0.477002],
            [0.01218, 0.881901, -0.471277],
            [0.54625, 0.388901, 0.741867],
        ],
    ),
    "CameraBottom_optical": (
        [0.058344, 0.019534, 1.042115],
        [
            [0.198669, -0.70178, 0.684131],
            [-0.980067, -0.142258, 0.13868],
            [0.0, -0.698046, -0.716053],
        ],
    ),
}


@pytest.fixture(scope="module")
def km() -> KinematicModel:
    return KinematicModel()


def test_joint_names_and_base_first(km):
    assert km.joint_names[:3] == BASE_JOINTS
    assert set(RIGHT_ARM) <= set(km.joint_names)
    q = km.q_from({"RElbowRoll": 0.5, "base_yaw": 0.1})
    assert q.shape == (km.nq,)
    assert q[km.index("RElbowRoll")] == 0.5 and np.count_nonzero(q) == 2


@pytest.mark.parametrize("frame", list(URDF_NEUTRAL))
def test_neutral_pose_matches_urdf_figures(km, frame):
    t, R = URDF_NEUTRAL[frame]
    M = km.frame_pose(frame, km.q_from({}))
    np.testing.assert_allclose(M[:3, 3], t, atol=2e-6)
    np.testing.assert_allclose(M[:3, :3], R, atol=2e-6)


def test_gripper_and_bent_arm_match_urdf(km):
    M = km.frame_pose("r_gripper", km.q_from({}))
    np.testing.assert_allclose(M[:3, 3], URDF_R_GRIPPER_NEUTRAL, atol=2e-6)
    q = km.q_from(URDF_Q2)
    for frame, (t, R) in URDF_Q2_POSES.items():
        M = km.frame_pose(frame, q)
        np.testing.assert_allclose(M[:3, 3], t, atol=2e-6)
        np.testing.assert_allclose(M[:3, :3], R, atol=2e-6)


def test_relative_pose_is_consistent(km):
    q = km.q_from(URDF_Q2 | {"base_x": 0.3, "base_yaw": 0.7})
    cMh = km.relative_pose("CameraBottom_optical", "r_hand_markers", q)
    expected = inv(km.frame_pose("CameraBottom_optical", q)) @ km.frame_pose("r_hand_markers", q)
    np.testing.assert_allclose(cMh, expected, atol=1e-12)


def _fd_jacobian(model, frame, q, joints, eps=1e-6):
    M0 = pin.SE3(model.frame_pose(frame, q))
    cols = []
    for j in joints:
        dq = np.zeros_like(q)
        dq[model.index(j)] = eps
        Mp = pin.SE3(model.frame_pose(frame, q + dq))
        Mm = pin.SE3(model.frame_pose(frame, q - dq))
        cols.append(
            (pin.log6(M0.inverse() * Mp).vector - pin.log6(M0.inverse() * Mm).vector) / (2 * eps)
        )
    return np.column_stack(cols)


@pytest.mark.parametrize("calibrated", [False, True])
def test_frame_jacobian_matches_finite_differences(calibrated):
    rng = np.random.default_rng(11)
    cal = CalibrationError.sample(rng, 1.0) if calibrated else None
    model = KinematicModel(cal)
    joints = BASE_JOINTS + RIGHT_ARM + ("HeadYaw", "HeadPitch")
    lo, hi, _ = model.limits(joints)
    for _ in range(5):
        q = model.q_from({j: rng.uniform(max(a, -2), min(b, 2)) for j, a, b in zip(joints, lo, hi)})
        for frame in ("r_hand_markers", "CameraBottom_optical", "r_gripper"):
            J = model.frame_jacobian(frame, q, joints)
            np.testing.assert_allclose(J, _fd_jacobian(model, frame, q, joints), atol=1e-6)


def test_base_columns_are_world_velocities(km):
    q = km.q_from({"base_yaw": 0.9, "RShoulderPitch": 0.4})
    J = km.frame_jacobian("base_footprint", q, BASE_JOINTS)
    c, s = np.cos(0.9), np.sin(0.9)
    # world x velocity seen in the rotated base frame
    np.testing.assert_allclose(J[:3, 0], [c, -s, 0.0], atol=1e-12)
    np.testing.assert_allclose(J[:3, 1], [s, c, 0.0], atol=1e-12)
    np.testing.assert_allclose(J[3:, 2], [0.0, 0.0, 1.0], atol=1e-12)


def test_calibration_error_sizes_and_determinism():
    exact = KinematicModel()
    q = exact.q_from({"RShoulderPitch": 0.2, "RElbowRoll": 0.9, "RElbowYaw": 1.0})
    errs = []
    for seed in range(10):
        cal = CalibrationError.sample(np.random.default_rng(seed), 1.0)
        assert cal == CalibrationError.sample(np.random.default_rng(seed), 1.0)
        model = KinematicModel(cal)
        a = exact.relative_pose("CameraBottom_optical", "r_hand_markers", q)
        b = model.relative_pose("CameraBottom_optical", "r_hand_markers", q)
        errs.append(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    # a few mm to a few cm at the hand, never zero, never absurd
    assert 0.003 < float(np.median(errs)) < 0.05
    zero = KinematicModel(CalibrationError.sample(np.random.default_rng(0), 0.0))
    np.testing.assert_allclose(
        zero.frame_pose("r_hand_markers", q), exact.frame_pose("r_hand_markers", q), atol=1e-14
    )


def test_limits(km):
    lo, hi, vmax = km.limits(["base_x", "base_yaw", "RShoulderRoll", "RWristYaw"])
    assert lo[0] == -np.inf and hi[1] == np.inf
    np.testing.assert_allclose(vmax, [0.55, 2.0, 9.22756, 17.3835])
    np.testing.assert_allclose([lo[2], hi[2]], [-1.56207, -0.00872665])
