"""Inverse kinematics on the controller's model, and open-loop joint motions built on it.

* :func:`solve_ik` -- damped least squares (Levenberg-Marquardt style) on the model:

  .. math:: \\Delta q = J^T (J J^T + \\mu^2 I)^{-1} W e,\\qquad
            e = \\log_6\\big(M(q)^{-1} M_d\\big)

  with ``J`` the LOCAL frame Jacobian (twist of the frame in itself, (v, w)), ``W`` a
  diagonal task weight, steps capped at ``max_step`` and clipped to the joint limits.
  This is the open-loop baseline's planner (the thesis's MoveIt comparison, section 7.3):
  the goal goes through the *model*, so any calibration error of the model lands in the
  result, which is the point of the comparison with the visual servo.
* :class:`JointMove` -- a minimum-jerk joint trajectory ``q(s) = q_0 + (q_1 - q_0)
  (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t / T`` (:class:`servo.trajectory.MinJerkTrajectory`,
  the profile the arm raise plays too), played as velocities plus a proportional
  correction ``kp (q(t) - q_meas)``; the ``Motion`` contract of the leaves.
* :class:`CartesianMove` -- a straight-line move of a frame by ``delta`` [m] along the
  odometry axes (the model's universe), planned once by :func:`solve_ik` and played as a
  :class:`JointMove`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from core.frames import inv, thetau
from core.model import KinematicModel
from servo.errors import ServoError
from servo.trajectory import MinJerkTrajectory


@dataclass(frozen=True)
class IkConfig:
    """Damped least-squares IK settings."""

    iterations: int = 300
    damping: float = 1e-3  # mu [task units]
    weights: tuple[float, ...] = (1.0, 1.0, 1.0, 0.3, 0.3, 0.3)  # (v [m], w [rad]) weights
    tolerance: float = 1e-6  # ||W e|| at which to stop
    max_step: float = 0.3  # [rad] largest joint change per iteration

    def __post_init__(self) -> None:
        if self.iterations < 1 or len(self.weights) != 6:
            raise ServoError(f"ik: need iterations >= 1 and 6 weights, got {self}")
        if not (self.damping >= 0 and self.tolerance > 0 and self.max_step > 0):
            raise ServoError(f"ik: damping >= 0, tolerance > 0, max_step > 0 needed: {self}")


def pose_log(M: np.ndarray) -> np.ndarray:
    """(6,) ``(v, w)`` with ``exp6`` of it equal to ``M`` (SE(3) logarithm).

    .. math:: w = \\theta u,\\quad v = V^{-1}(w) t,\\quad
              V^{-1} = I - \\tfrac12 [w]_\\times + \\Big(\\tfrac{1}{\\theta^2}
              - \\tfrac{1 + \\cos\\theta}{2\\theta \\sin\\theta}\\Big)[w]_\\times^2
    """
    w = thetau(M[:3, :3])
    th = float(np.linalg.norm(w))
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-8:
        Vinv = np.eye(3) - 0.5 * W
    else:
        c = 1.0 / th**2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
        Vinv = np.eye(3) - 0.5 * W + c * (W @ W)
    return np.concatenate([Vinv @ M[:3, 3], w])


def solve_ik(
    model: KinematicModel,
    frame: str,
    odomMd: np.ndarray,
    q0: np.ndarray,
    joints: Sequence[str],
    config: IkConfig | None = None,
) -> tuple[np.ndarray, float]:
    """Move ``joints`` so that ``frame`` reaches ``odomMd`` (odometry frame, the model's
    universe); (q, final ||W e||)."""
    cfg = config or IkConfig()
    q = np.array(q0, dtype=float)
    idx = [model.joint_names.index(j) for j in joints]
    lo, hi, _ = model.limits(joints)
    W = np.diag(cfg.weights)
    err = math.inf
    for _ in range(cfg.iterations):
        e = W @ pose_log(inv(model.frame_pose(frame, q)) @ odomMd)
        err = float(np.linalg.norm(e))
        if err < cfg.tolerance:
            break
        J = W @ model.frame_jacobian(frame, q, joints)  # (6, n) LOCAL
        dq = J.T @ np.linalg.solve(J @ J.T + cfg.damping**2 * np.eye(6), e)
        step = float(np.max(np.abs(dq)))
        if step > cfg.max_step:
            dq *= cfg.max_step / step
        q[idx] = np.clip(q[idx] + dq, lo, hi)
    return q, err


@dataclass(frozen=True)
class MoveCommand:
    """One step of an open-loop motion (satisfies the leaves' ``MotionCommand``)."""

    joint_velocities: Mapping[str, float] = field(default_factory=dict)  # [rad/s]
    base_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (vx, vy [m/s], wz [rad/s])
    done: bool = False


class JointMove:
    """Minimum-jerk move of some joints to a goal that is fixed when the motion starts.

    ``goal(q_start) -> {joint: angle}`` is called on the first step (elapsed 0) so the goal
    may depend on where the arm is. Duration ``T = max(min_duration, 1.875 |dq|_i / (f vmax_i))``
    (1.875 = peak of the minimum-jerk velocity profile, :meth:`MinJerkTrajectory.plan`),
    then ``settle`` seconds of proportional hold; done after that.
    """

    def __init__(
        self,
        joints: Sequence[str],
        vmax: Sequence[float],
        goal: Callable[[Mapping[str, float]], Mapping[str, float]],
        velocity_fraction: float = 0.3,
        min_duration: float = 1.0,  # [s]
        kp: float = 2.0,  # [1/s]
        settle: float = 0.3,  # [s]
    ) -> None:
        self._joints = tuple(joints)
        self.vmax = np.asarray(vmax, dtype=float)
        self.goal = goal
        self.velocity_fraction = velocity_fraction
        self.min_duration = min_duration
        self.kp = kp
        self.settle = settle
        self._plan: MinJerkTrajectory | None = None

    @property
    def joint_names(self) -> Sequence[str]:
        """The moved joints."""
        return self._joints

    @property
    def duration(self) -> float:
        """Duration of the planned move [s] (0 before the first step)."""
        return 0.0 if self._plan is None else self._plan.duration

    def reset(self) -> None:
        """Plan again at the next step."""
        self._plan = None

    def step(self, elapsed: float, q: Mapping[str, float]) -> MoveCommand:
        """Velocities [rad/s] at ``elapsed`` [s]."""
        q_now = np.array([q[j] for j in self._joints])
        if self._plan is None or elapsed <= 0.0:
            target = self.goal(q)
            q1 = np.array([float(target.get(j, q[j])) for j in self._joints])
            self._plan = MinJerkTrajectory.plan(
                q_now, q1, 0.0, self.vmax, self.velocity_fraction, self.min_duration
            )
        plan = self._plan
        if elapsed >= plan.duration + self.settle:
            return MoveCommand(dict.fromkeys(self._joints, 0.0), done=True)
        v = plan.velocity(elapsed) + self.kp * (plan.position(elapsed) - q_now)
        v = np.clip(v, -self.vmax, self.vmax)
        return MoveCommand(dict(zip(self._joints, (float(x) for x in v))))


def posture_move(
    model: KinematicModel,
    posture: Mapping[str, float],
    velocity_fraction: float = 0.3,
    min_duration: float = 1.0,
) -> JointMove:
    """A :class:`JointMove` to a fixed posture (joint -> angle [rad])."""
    joints = tuple(posture)
    _, _, vmax = model.limits(joints)
    fixed = dict(posture)
    return JointMove(joints, vmax, lambda _q: fixed, velocity_fraction, min_duration)


class CartesianMove(JointMove):
    """Move ``frame`` by ``delta`` (3,) [m] along the odometry axes, orientation kept.

    The goal is solved once at the start by :func:`solve_ik` from the measured joints
    (``posture`` gives the other joints the model needs, e.g. head and legs).
    """

    def __init__(
        self,
        model: KinematicModel,
        frame: str,
        delta: Sequence[float],
        joints: Sequence[str],
        posture: Callable[[], Mapping[str, float]] | None = None,
        velocity_fraction: float = 0.3,
        min_duration: float = 1.5,
    ) -> None:
        self.model = model
        self.frame = frame
        self.delta = np.asarray(delta, dtype=float)
        self.posture = posture
        _, _, vmax = model.limits(joints)
        super().__init__(joints, vmax, self._goal, velocity_fraction, min_duration)

    def _goal(self, q: Mapping[str, float]) -> Mapping[str, float]:
        known = set(self.model.joint_names)
        positions = dict(self.posture() if self.posture is not None else {})
        positions.update(q)
        q_model = self.model.q_from({k: v for k, v in positions.items() if k in known})
        odomMd = self.model.frame_pose(self.frame, q_model).copy()
        odomMd[:3, 3] += self.delta
        q_goal, _ = solve_ik(self.model, self.frame, odomMd, q_model, self.joint_names)
        return {j: float(q_goal[self.model.joint_names.index(j)]) for j in self.joint_names}


__all__ = [
    "CartesianMove",
    "IkConfig",
    "JointMove",
    "MoveCommand",
    "pose_log",
    "posture_move",
    "solve_ik",
]
