"""The open-loop baseline of stage 4 (thesis 7.3): plan the arm goal once by IK, then move blind.

:class:`OpenLoopReach` is the ``OpenLoopPlanner`` and ``Motion`` of the baseline's reach leaf.

Frames (``aMb``, core/frames.py): b base_footprint, c bottom camera optical frame, h hand
roundel plate, hd desired hand pose, o box.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from core.model import ARM_JOINTS, CAMERA_FRAME, HAND_FRAME, KinematicModel, model_q
from core.robot import RobotInterface
from servo.ik import JointMove, MoveCommand, solve_ik

#: IK start postures of the arm (ARM_JOINTS order, [rad]) tried before the measured one.
IK_SEEDS: tuple[tuple[float, ...] | None, ...] = (
    (1.1, -0.05, 1.6, 0.95, -1.55),
    (0.5, -0.2, 1.3, 1.0, -1.0),
    None,  # the measured arm
)


class OpenLoopReach:
    """The open-loop baseline (thesis 7.3, MoveIt as it would run on our robot).

    ``plan(cMo)``: the box in the base frame ``bMo = bMc(q) cMo`` (the camera through the
    miscalibrated model at the measured joints, the base at the model origin), the hand goal
    ``bMhd = bMo oMhd``, joint goal by damped least-squares IK (:func:`servo.ik.solve_ik`,
    the best of :data:`IK_SEEDS`); the arm then moves without visual feedback (a
    :class:`~servo.ik.JointMove`).
    """

    def __init__(self, model: KinematicModel, oMhd: np.ndarray, robot: RobotInterface) -> None:
        self.model = model
        self.oMhd = oMhd
        self.robot = robot
        _, _, vmax = model.limits(ARM_JOINTS)
        self.goal: dict[str, float] | None = None
        self.ik_error = float("nan")
        self.move = JointMove(ARM_JOINTS, vmax, self._goal, velocity_fraction=0.3)

    def plan(self, cMo: np.ndarray) -> None:
        """Solve the arm goal once from the measured box pose."""
        q = model_q(self.robot, self.model)
        bMo = self.model.frame_pose(CAMERA_FRAME, q) @ np.asarray(cMo, dtype=float)
        bMhd = bMo @ self.oMhd
        best = None
        for seed in IK_SEEDS:
            q0 = q.copy()
            if seed is not None:
                for j, v in zip(ARM_JOINTS, seed):
                    q0[self.model.joint_names.index(j)] = v
            qg, err = solve_ik(self.model, HAND_FRAME, bMhd, q0, ARM_JOINTS)
            if best is None or err < best[1]:
                best = (qg, err)
        qg, self.ik_error = best  # type: ignore[misc]
        self.goal = {j: float(qg[self.model.joint_names.index(j)]) for j in ARM_JOINTS}
        self.move.reset()

    def _goal(self, q: Mapping[str, float]) -> Mapping[str, float]:
        return self.goal if self.goal is not None else dict(q)

    @property
    def joint_names(self) -> Sequence[str]:
        """The arm."""
        return ARM_JOINTS

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """Play the planned move (nothing before :meth:`plan`)."""
        if self.goal is None:
            return MoveCommand(dict.fromkeys(ARM_JOINTS, 0.0), done=True)
        return self.move.step(elapsed, q)
