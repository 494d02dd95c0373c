"""Issue #13 item 6: a leaf resets the module it wraps in ``initialise()``, so a retry starts
clean (py_trees ``Retry.initialise``: "Reset the currently registered number of attempts").

The hand law's continuity term ``lambda e1(0) exp(-mu (t - t0))`` (servo/joint_servo.py)
cancels the primary velocity at the first step of a task. A retried ServoHand (the tree's
Recovery ticks it afresh after the markers were lost) must take a new ``e1(0)`` and ``t0``:
its first command is then that of a freshly built law at the same measurements and time,
not the old task's decayed term added to the new error. A reset at the first activation of a
freshly built law changes nothing (the mission's first run of every leaf is unchanged).
"""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from tree_fakes import FakeMotion, FakeRobot, FakeServo, ModelRobot

from behaviours import keys
from behaviours.follow_person import FollowPerson
from behaviours.markers_visible import MarkersVisible
from behaviours.play_motion import PlayMotion
from behaviours.servo_base import ServoBase
from behaviours.servo_hand import ServoHand
from core.frames import make_pose
from core.model import CAMERA_FRAME, HAND_FRAME
from servo.ik import posture_move
from servo.kinematics import KinematicModel
from servo.laws import ArmRaiseMotion, BaseLaw, HandLaw
from trees.recovery import Recovery

#: Arm raised in front of the bottom camera (near the mission's raise posture) [rad].
START = {
    "RShoulderPitch": 0.35,
    "RShoulderRoll": -0.25,
    "RElbowYaw": 1.2,
    "RElbowRoll": 0.9,
    "RWristYaw": 0.3,
    "HeadPitch": 0.35,
}
#: The grasp pose the hand servos to: 6 cm off the hand's start in x, 3 cm in z [m].
GOAL_OFFSET = (0.06, 0.0, 0.03)


@pytest.fixture(scope="module")
def model() -> KinematicModel:
    return KinematicModel()


def _scene(model: KinematicModel) -> tuple[np.ndarray, np.ndarray]:
    """``(oMhd, cMo)``: hand plate at ``oMhd`` in the box = the start hand pose moved."""
    oMhd = make_pose(np.eye(3), [0.0, 0.0, 0.05])
    cMh0 = model.relative_pose(CAMERA_FRAME, HAND_FRAME, model.q_from(START))
    cMhd = cMh0 @ make_pose(np.eye(3), GOAL_OFFSET)
    return oMhd, cMhd @ np.linalg.inv(oMhd)


def _measure(board, model: KinematicModel, robot: ModelRobot, cMo: np.ndarray, seen: bool):
    q = model.q_from({k: v for k, v in robot.q.items() if k in model.joint_names})
    cMh = model.relative_pose(CAMERA_FRAME, HAND_FRAME, q)
    board.set(keys.BOX_STATUS, "tracking")
    board.set(keys.BOX_CMO, cMo)
    board.set(keys.HAND_STATUS, "tracking" if seen else "lost")
    board.set(keys.HAND_CMH, cMh)
    return cMh


def test_retried_hand_servo_starts_with_a_fresh_continuity_term(board, model) -> None:
    """HandServoRecovery's pattern: markers lost for 4 ticks, recovered, ServoHand retried."""
    oMhd, cMo = _scene(model)
    robot = ModelRobot(model, START)
    law = HandLaw(model, oMhd, clock=lambda: robot.time)
    servo = ServoHand("ServoHand", robot, law)
    tree = Recovery(
        "HandServoRecovery",
        child=py_trees.composites.Sequence(
            "HandServoLoop", memory=False, children=[MarkersVisible("Markers?"), servo]
        ),
        recovery=py_trees.decorators.FailureIsRunning(
            "UntilMarkersSeen", MarkersVisible("MarkersVisible?")
        ),
        num_retries=1,
        clock=lambda: robot.time,
    )
    tree.setup_with_descendants()
    for tick in range(15):
        cMh = _measure(board, model, robot, cMo, seen=not 10 <= tick < 14)
        tree.tick_once()
        if tick < 14:
            robot.advance()
    assert [e.time for e in tree.events] == [pytest.approx(0.7)]  # retried at tick 14
    assert servo.status == Status.RUNNING and servo.steps == 1

    # the continuity term's start state is the retry's, not the first activation's (t0 = 0)
    joint = law.servo.servo
    fresh = HandLaw(model, oMhd, clock=lambda: robot.time)
    q = {j: robot.q[j] for j in fresh.joint_names}
    out = fresh.step(cMo, cMh, q)
    assert joint._t0 == pytest.approx(0.7, abs=1e-12)  # [s]
    np.testing.assert_allclose(joint._e1_0, fresh.servo.servo._e1_0, rtol=0, atol=1e-12)
    # ... so the retried leaf's first command is the fresh law's, to the last digit
    names = sorted(out.joint_velocities)
    applied = [robot.joint_cmd[j] for j in names]
    np.testing.assert_allclose(applied, [out.joint_velocities[j] for j in names], atol=1e-12)
    np.testing.assert_allclose(robot.base_cmd, out.base_velocity, atol=1e-12)
    # at t0 the continuity term cancels the primary task: what is left is P g, small
    assert max(abs(v) for v in applied) < 0.2 * float(np.max(np.abs(joint._e1_0)))


def test_retried_base_servo_starts_with_a_fresh_continuity_term(board, model) -> None:
    """ServoBase initialised a second time (by hand): u1(0) and t0 of the new activation."""
    robot = ModelRobot(model, START)
    law = BaseLaw.from_model(model, START, clock=lambda: robot.time)
    leaf = ServoBase("ServoBase", robot, law)
    leaf.setup()
    cdMo = law.servo.cdMo
    far = cdMo @ make_pose(np.eye(3), [0.08, 0.02, 0.05])
    near = cdMo @ make_pose(np.eye(3), [0.03, -0.01, 0.02])
    for cMo in (far, far, far):
        board.set(keys.BOX_STATUS, "tracking")
        board.set(keys.BOX_CMO, cMo)
        leaf.tick_once()
        robot.advance()
    leaf.stop(Status.FAILURE)  # the box was lost; the Recovery will tick the leaf afresh
    robot.advance()
    board.set(keys.BOX_CMO, near)
    leaf.tick_once()  # initialise() then the first step of the retry, at t = 0.2 s
    fresh = BaseLaw.from_model(model, START, clock=lambda: robot.time)
    out = fresh.step(near)
    assert law.servo._t0 == pytest.approx(0.2, abs=1e-12)  # [s]
    np.testing.assert_allclose(law.servo._u1_0, fresh.servo._u1_0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.base_cmd, out.base_velocity, atol=1e-12)
    np.testing.assert_allclose(robot.base_cmd, 0.0, atol=1e-12)  # u = -lam u1 + lam u1(0)


def test_reset_of_a_freshly_built_law_changes_nothing(model) -> None:
    """The mission's first activation of every leaf: initialise() resets a fresh module."""
    oMhd, cMo = _scene(model)
    laws = [HandLaw(model, oMhd) for _ in range(2)]
    laws[1].reset()
    q0 = model.q_from(START)
    cMh = model.relative_pose(CAMERA_FRAME, HAND_FRAME, q0)
    for _ in range(3):
        a, b = (law.step(cMo, cMh, dict(START)) for law in laws)
        assert a == b  # every field, bit for bit
    bases = [BaseLaw.from_model(model, START) for _ in range(2)]
    bases[1].reset()
    far = bases[0].servo.cdMo @ make_pose(np.eye(3), [0.08, 0.02, 0.05])
    for _ in range(3):
        a, b = (law.step(far) for law in bases)
        assert a == b
    raises = [ArmRaiseMotion.from_model(model) for _ in range(2)]
    raises[1].reset()
    moves = [posture_move(model, {"RShoulderPitch": 0.2, "RElbowRoll": 0.5}) for _ in range(2)]
    moves[1].reset()
    for motions in (raises, moves):
        q = {j: START.get(j, 0.0) for j in motions[0].joint_names}
        for elapsed in (0.0, 0.35, 1.0):
            a, b = (m.step(elapsed, q) for m in motions)
            assert a == b


class ResettableMotion(FakeMotion):
    resets: int = 0

    def reset(self) -> None:
        self.resets += 1


def test_leaves_reset_their_module_on_every_activation(board) -> None:
    """FollowPerson and PlayMotion reset their module once per activation (optional there)."""
    robot = FakeRobot()
    follow_law = FakeServo(converge_after=None)
    follow = FollowPerson("FollowPerson", robot, follow_law)
    motion = ResettableMotion(duration=10.0)
    play = PlayMotion("PlayMotion", robot, motion)
    board.set(keys.PERSON_STATUS, "visible")
    board.set(keys.PERSON_CMP, np.eye(4))
    for leaf in (follow, play):
        leaf.setup()
        for _ in range(2):  # two activations of two ticks each
            leaf.tick_once()
            leaf.tick_once()
            leaf.stop(Status.INVALID)
    assert follow_law.resets == 2 and len(follow_law.calls) == 4
    assert motion.resets == 2 and len(motion.elapsed) == 4
    # a module without reset() still fits (stateless motions, search patterns)
    plain = PlayMotion("Plain", robot, FakeMotion(duration=10.0))
    plain.setup()
    plain.tick_once()
    assert plain.status == Status.RUNNING
