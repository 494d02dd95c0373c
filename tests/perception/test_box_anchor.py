"""The box pose anchored in the odometry frame (perception/box_anchor.py), on fakes."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from core.frames import exp_rot, interpolate_pose, inv, make_pose, pose_error
from core.model import BASE_FRAME, CAMERA_FRAME
from perception.box_anchor import AnchoredBoxTracker
from servo.kinematics import KinematicModel


def _parked_robot() -> SimpleNamespace:
    """Just enough of a robot: time, odometry ``odo`` (x, y, yaw), joint angles (all zero)."""
    robot = SimpleNamespace(time=0.0, odo=np.zeros(3))
    robot.base_odometry = lambda: robot.odo.copy()
    robot.joint_positions = lambda names: np.zeros(len(names))
    return robot


@dataclass
class Obs:
    status: str
    cMo: np.ndarray | None
    quality: float
    reason: str = ""


class ScriptedTracker:
    """A box tracker returning ``next`` (contract BoxTracker)."""

    def __init__(self) -> None:
        self.next: Obs = Obs("lost", None, 0.0)

    def track(self, image: object, intrinsics: object, stamp: float) -> Obs:
        return self.next

    def reset(self) -> None:
        pass


def test_anchored_box_tracker_predicts_through_the_robot_motion() -> None:
    """Trusted frames fix odomMo; low-quality frames are replaced by the prediction
    ``odomMc(t)^-1 odomMo``, exact for a static box and an exact model."""
    model = KinematicModel()
    robot = _parked_robot()
    inner = ScriptedTracker()
    anchored = AnchoredBoxTracker(inner, robot, model)  # type: ignore[arg-type]
    odomMo = make_pose(exp_rot(np.array([0.0, 0.0, 0.3])), [0.6, -0.2, 0.75])
    bMc = model.relative_pose(BASE_FRAME, CAMERA_FRAME, model.q_from({}))
    rng = np.random.default_rng(4)

    def odomMc() -> np.ndarray:
        x, y, yaw = robot.odo
        return make_pose(exp_rot(np.array([0.0, 0.0, yaw])), [x, y, 0.0]) @ bMc

    # three trusted frames with 1 mm noise
    for _ in range(3):
        noisy = odomMo.copy()
        noisy[:3, 3] += rng.normal(0.0, 0.001, 3)
        inner.next = Obs("tracking", inv(odomMc()) @ noisy, 0.95)
        out = anchored.track(None, None, robot.time)  # type: ignore[arg-type]
        robot.time += 0.05
    assert anchored.count == 3
    # the base turns 0.2 rad; the tracker now reports a 4 cm wrong pose at quality 0.6
    robot.odo = np.array([0.0, 0.0, 0.2])
    wrong = odomMo.copy()
    wrong[:3, 3] += [0.04, 0.0, 0.0]
    inner.next = Obs("tracking", inv(odomMc()) @ wrong, 0.6)
    robot.time += 0.05
    out = anchored.track(None, None, robot.time)  # type: ignore[arg-type]
    t_err, r_err = pose_error(out.cMo, inv(odomMc()) @ odomMo)
    assert out.status == "tracking"
    assert t_err < 0.002 and r_err < 1e-9
    # a trusted frame 5 cm away from the anchor is a jump: not averaged in
    inner.next = Obs("tracking", inv(odomMc()) @ make_pose(np.eye(3), [0.65, -0.2, 0.75]), 0.95)
    robot.time += 0.05
    anchored.track(None, None, robot.time)  # type: ignore[arg-type]
    assert anchored.count == 3
    # not asked for 1 s: the anchor is dropped, the tracker's own observation comes through
    robot.time += 1.0
    inner.next = Obs("lost", None, 0.0)
    out = anchored.track(None, None, robot.time)  # type: ignore[arg-type]
    assert anchored.anchor is None and out.status == "lost"


def test_the_anchor_moves_the_geodesic_fraction_towards_each_trusted_pose() -> None:
    """The running mean's step (core.frames.interpolate_pose, which replaced the anchor's own
    blend): translation linear, rotation along the geodesic."""
    A = make_pose(exp_rot(np.array([0.1, 0.0, 0.0])), [0.0, 0.0, 0.0])
    B = make_pose(exp_rot(np.array([0.5, 0.0, 0.0])), [1.0, 2.0, 3.0])
    M = interpolate_pose(A, B, 0.25)
    np.testing.assert_allclose(M[:3, 3], [0.25, 0.5, 0.75], atol=1e-12)
    np.testing.assert_allclose(pose_error(A, M)[1], 0.1, atol=1e-9)
