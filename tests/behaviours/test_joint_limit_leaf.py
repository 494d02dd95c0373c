"""Issue #7, a joint near its limit: the ServoHand leaf on the REAL hand law (Pinocchio
model, joint servo with the hard position clamp) and a fake robot that integrates the
commanded joint velocities. RElbowRoll starts 0.04 rad below its upper limit.

* goal beyond the limit (reaching it needs RElbowRoll = upper + 0.3 rad): the leaf keeps
  servoing, RElbowRoll never passes the limit, and halting the leaf stops the robot;
* goal inside the limit (RElbowRoll = upper - 0.02 rad): the leaf converges (SUCCESS), the
  joint stays inside its range on every tick and the robot is left stopped.

The camera (head) does not move and the 5-DOF arm law (pbvs5) does not move the base, so
the measured poses are ``cMo`` fixed and ``cMh = FK(camera, hand markers, q)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status
from tree_fakes import FakeRobot, ModelRobot

from behaviours import keys
from behaviours.common import reset_blackboard
from behaviours.servo_hand import ServoHand
from core.model import ARM_JOINTS, CAMERA_FRAME, HAND_FRAME
from pepper_task.config import Config
from pepper_task.wiring import hand_servo_config
from servo.grasp import top_grasp_oMhd
from servo.kinematics import KinematicModel
from servo.laws import HandLaw

ELBOW = "RElbowRoll"


@pytest.fixture(scope="module")
def model() -> KinematicModel:
    return KinematicModel()


def _posture(model: KinematicModel, elbow: float) -> dict[str, float]:
    raised = dict(Config().servo.arm_raise.posture_dict)
    raised[ELBOW] = elbow
    return {k: float(v) for k, v in raised.items() if k in model.joint_names}


def _run(
    model: KinematicModel, goal_elbow: float, ticks: int
) -> tuple[list[Status], list[float], ModelRobot, ServoHand]:
    _, upper, _ = model.limits([ELBOW])
    servo = Config().servo
    oMhd = top_grasp_oMhd(model)
    goal = _posture(model, goal_elbow)
    start = dict(goal)
    start[ELBOW] = float(upper[0]) - 0.04  # [rad] within 0.05 rad of the limit
    start["RShoulderPitch"] += 0.05  # [rad] so that the servo has to move the other joints too
    robot = ModelRobot(model, start)
    law = HandLaw(
        model, oMhd, hand_servo_config(servo, "pbvs5"), servo.hand_stop, lambda: robot.time
    )
    # the box where the hand plate is at oMhd in the goal posture: cMo = cMh* hdMo
    cMh_goal = model.relative_pose(CAMERA_FRAME, HAND_FRAME, model.q_from(goal))
    cMo = cMh_goal @ np.linalg.inv(oMhd)

    reset_blackboard()
    board = py_trees.blackboard.Client(name="test-writer")
    for key in keys.ALL_KEYS:
        board.register_key(key, access=Access.WRITE)
    leaf = ServoHand("ServoHand", robot, law)
    leaf.setup()
    law.reset()
    statuses: list[Status] = []
    elbow: list[float] = []
    for _ in range(ticks):
        q = model.q_from({k: v for k, v in robot.q.items() if k in model.joint_names})
        board.set(keys.BOX_STATUS, "tracking")
        board.set(keys.BOX_CMO, cMo)
        board.set(keys.HAND_STATUS, "tracking")
        board.set(keys.HAND_CMH, model.relative_pose(CAMERA_FRAME, HAND_FRAME, q))
        leaf.tick_once()
        statuses.append(leaf.status)
        robot.advance()
        elbow.append(robot.q[ELBOW])
        if leaf.status != Status.RUNNING:
            break
    return statuses, elbow, robot, leaf


def _arm_moving(robot: FakeRobot, names: Sequence[str] = ARM_JOINTS) -> bool:
    return any(robot.joint_cmd.get(n, 0.0) != 0.0 for n in names)


def test_goal_past_the_elbow_limit_is_never_commanded_past_it(model: KinematicModel) -> None:
    _, upper, _ = model.limits([ELBOW])
    statuses, elbow, robot, leaf = _run(model, float(upper[0]) + 0.3, ticks=200)  # 10 s
    assert Status.SUCCESS not in statuses  # the goal is out of reach: no false convergence
    assert max(elbow) <= float(upper[0]) + 1e-9  # [rad] the hard clamp holds every tick
    assert max(elbow) > float(upper[0]) - 0.01  # it pushed from 0.04 rad to the limit
    if statuses[-1] == Status.RUNNING:
        assert _arm_moving(robot) or robot.is_stopped()
        leaf.stop(Status.INVALID)  # pre-empted, as a timeout would
    assert robot.is_stopped()


def test_goal_just_inside_the_elbow_limit_converges_within_range(model: KinematicModel) -> None:
    lower, upper, _ = model.limits([ELBOW])
    statuses, elbow, robot, leaf = _run(model, float(upper[0]) - 0.02, ticks=600)  # 30 s
    assert statuses[-1] == Status.SUCCESS, leaf.feedback_message
    assert max(elbow) <= float(upper[0]) + 1e-9
    assert min(elbow) >= float(lower[0])
    np.testing.assert_allclose(elbow[-1], float(upper[0]) - 0.02, atol=0.02)  # [rad]
    assert robot.is_stopped()
