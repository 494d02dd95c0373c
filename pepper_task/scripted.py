"""Scripted (ground-truth) motions: inverse kinematics and a physical grasp of the box.

These helpers cheat on purpose (they read :class:`sim.ground_truth.GroundTruth`): tests and
benchmarks use them to put the robot in known situations (hand in view, hand around the box)
and to check that the physics of grasping works. Controllers never use this module.

Grasp geometry (the hand of ``pepper.xml``): the palm's underside is 2.4 cm above the
``r_gripper`` site along its z axis; fingers (front, +x) and thumb (heel, -x) close along x.
The top grasp puts the palm on the box's top face, hand horizontal, pointing away from the
robot: ``oMg`` = rotation about z onto a box face normal, translation ``(0, 0, 0.027)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from core.frames import inv, make_pose
from servo.kinematics import BASE_JOINTS, RIGHT_ARM, KinematicModel
from servo.motion_config import GraspConfig
from sim.ground_truth import GroundTruth
from sim.robot import SimRobot

#: [m] r_gripper above the box centre in the top grasp (the controller's figure, one default)
GRIPPER_ABOVE_BOX_CENTRE = GraspConfig().gripper_above_box_centre
ARM_AND_BASE: tuple[str, ...] = BASE_JOINTS + RIGHT_ARM


def measured_q(robot: SimRobot, km: KinematicModel) -> np.ndarray:
    """Model configuration from the robot's encoders and odometry."""
    names = [n for n in km.joint_names if n not in BASE_JOINTS]
    pos = dict(zip(names, robot.joint_positions(names)))
    x, y, yaw = robot.base_odometry()
    pos.update(base_x=x, base_y=y, base_yaw=yaw)
    return km.q_from(pos)


def solve_ik(
    km: KinematicModel,
    frame: str,
    wMd: np.ndarray,
    q0: np.ndarray,
    joints: Sequence[str] = RIGHT_ARM,
    iters: int = 300,
    damping: float = 1e-3,
    weights: Sequence[float] = (1.0, 1.0, 1.0, 0.3, 0.3, 0.3),
    tol: float = 1e-6,
) -> tuple[np.ndarray, float]:
    """Damped least-squares IK of ``frame`` to the pose ``wMd``; returns (q, final error norm).

    .. math:: \\Delta q = J^T (J J^T + \\mu^2 I)^{-1} e,\\quad e = \\log_6(M(q)^{-1} M_d)

    Only ``joints`` move; the result is clipped to the joint limits.
    """
    q = np.array(q0, dtype=float)
    idx = [km.index(j) for j in joints]
    lo, hi, _ = km.limits(joints)
    W = np.diag(weights)
    err = np.inf
    for _ in range(iters):
        M = km.frame_pose(frame, q)
        e = np.asarray(pin.log6(pin.SE3(inv(M) @ wMd)).vector)
        err = float(np.linalg.norm(W @ e))
        if err < tol:
            break
        J = W @ km.frame_jacobian(frame, q, joints)
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), W @ e)
        step = float(np.max(np.abs(dq)))
        if step > 0.3:
            dq *= 0.3 / step
        q[idx] = np.clip(q[idx] + dq, lo, hi)
    return q, err


def top_grasp_pose(wMo: np.ndarray, approach_from: np.ndarray) -> np.ndarray:
    """``wMg`` of the top grasp: hand horizontal, pointing along the box face normal closest to
    the direction from ``approach_from`` (3,) [m] to the box, palm on the box's top face."""
    R = wMo[:3, :3]
    d = wMo[:3, 3] - np.asarray(approach_from, dtype=float)
    d[2] = 0.0
    d /= max(float(np.linalg.norm(d)), 1e-9)
    candidates = [R[:, 0], -R[:, 0], R[:, 1], -R[:, 1]]
    x = max(candidates, key=lambda c: float(c @ d))
    z = R[:, 2]
    y = np.cross(z, x)
    return make_pose(np.column_stack([x, y, z]), wMo[:3, 3] + GRIPPER_ABOVE_BOX_CENTRE * z)


def _offset(wM: np.ndarray, dz_world: float) -> np.ndarray:
    out = wM.copy()
    out[2, 3] += dz_world
    return out


@dataclass(frozen=True)
class GraspResult:
    """Outcome of :func:`scripted_grasp`."""

    lift_height: float  # [m] box bottom above the table top at the end
    min_height_while_held: float  # [m] lowest box height during the hold phase
    gripper_error: float  # [m] r_gripper vs its target when the hand closed
    duration: float  # [s] simulation time used


def follow_pose(
    robot: SimRobot,
    km: KinematicModel,
    wMg_from: np.ndarray,
    wMg_to: np.ndarray,
    duration: float,
    joints: Sequence[str] = RIGHT_ARM,
    gain: float = 0.6,
    settle: float = 0.5,
) -> None:
    """Move ``r_gripper`` on a straight line (linear position, geodesic rotation) in
    ``duration`` [s] of simulation time by joint velocity commands (IK per control step),
    then keep servoing on the final pose for ``settle`` [s]."""
    dt = robot.control_dt
    steps = max(1, math.ceil(duration / dt))
    delta = pin.log6(pin.SE3(inv(wMg_from) @ wMg_to)).vector
    q_cmd = measured_q(robot, km)
    idx = [km.index(j) for j in joints]
    _, _, vmax = km.limits(joints)
    for k in range(1, steps + 1):
        s = k / steps
        s = s * s * (3 - 2 * s)  # smooth start and stop
        wMk = wMg_from @ np.asarray(pin.exp6(pin.Motion(delta * s)).homogeneous)
        q_meas = measured_q(robot, km)
        q_cmd, _ = solve_ik(km, "r_gripper", wMk, q_cmd, joints, iters=30)
        v = (q_cmd[idx] - q_meas[idx]) / dt * gain
        v = np.clip(v, -0.5 * vmax, 0.5 * vmax)
        robot.set_joint_velocities(dict(zip(joints, v)))
        robot.advance()
    for _ in range(round(settle / dt)):  # converge on the final pose
        q_meas = measured_q(robot, km)
        q_cmd, _ = solve_ik(km, "r_gripper", wMg_to, q_cmd, joints, iters=30)
        v = np.clip((q_cmd[idx] - q_meas[idx]) / dt * gain, -0.5 * vmax, 0.5 * vmax)
        robot.set_joint_velocities(dict(zip(joints, v)))
        robot.advance()
    robot.stop()


ARM_SEEDS: tuple[tuple[float, ...], ...] = (
    (1.1, -0.05, 1.6, 0.95, -1.55),
    (1.2, -0.25, 1.2, 1.2, -1.15),
    (0.8, -0.1, 1.57, 1.2, -1.57),
    (0.5, -0.3, 1.5, 0.8, 0.0),
)


def grasp_configuration(
    km: KinematicModel,
    q_now: np.ndarray,
    wMg: np.ndarray,
    move_base: bool,
    box_in_base: Sequence[float] = (0.23, -0.17),
) -> tuple[np.ndarray, float]:
    """IK for the grasp pose from a few seeds; with ``move_base`` the base joins the solve,
    seeded so that the box sits at ``box_in_base`` (x, y) [m] in front-right of the robot."""
    joints = ARM_AND_BASE if move_base else RIGHT_ARM
    best_q, best_e = q_now, np.inf
    for arm in ARM_SEEDS:
        seed = q_now.copy()
        for j, v in zip(RIGHT_ARM, arm):
            seed[km.index(j)] = v
        if move_base:
            d = wMg[:2, 3] - q_now[[km.index("base_x"), km.index("base_y")]]
            yaw = math.atan2(d[1], d[0])
            c, s = math.cos(yaw), math.sin(yaw)
            bx, by = box_in_base
            seed[km.index("base_x")] = wMg[0, 3] - (c * bx - s * by)
            seed[km.index("base_y")] = wMg[1, 3] - (s * bx + c * by)
            seed[km.index("base_yaw")] = yaw
        q, e = solve_ik(km, "r_gripper", wMg, seed, joints, iters=400)
        if e < best_e:
            best_q, best_e = q, e
        if e < 1e-5:
            break
    return best_q, best_e


def scripted_grasp(
    robot: SimRobot,
    gt: GroundTruth,
    km: KinematicModel | None = None,
    lift: float = 0.10,
    hold: float = 2.0,
    place_base: bool = True,
) -> GraspResult:
    """Grasp the box from the top with ground truth + IK, close the hand, lift, hold.

    1. solve the grasp IK (with ``place_base`` the base joins it and is teleported there);
    2. teleport the arm to a pre-grasp 5 cm above the grasp pose (hand open);
    3. descend to the grasp pose in 1.5 s by joint velocity commands;
    4. close the hand (1.0 s), lift by ``lift`` in 1.5 s, hold ``hold`` seconds.
    """
    km = km if km is not None else KinematicModel()
    t_start = robot.time
    robot.set_hand(0.0)
    robot.advance()
    q_now = measured_q(robot, km)
    wMg = top_grasp_pose(gt.wMo, gt.wM("b")[:3, 3])
    q_grasp, _ = grasp_configuration(km, q_now, wMg, move_base=place_base)
    if place_base:
        robot.teleport({j: q_grasp[km.index(j)] for j in BASE_JOINTS})
    q_pre, _ = solve_ik(km, "r_gripper", _offset(wMg, 0.05), q_grasp, RIGHT_ARM)
    if _ > 1e-4:
        q_pre, _ = grasp_configuration(km, q_grasp, _offset(wMg, 0.05), move_base=False)
    robot.teleport({j: q_pre[km.index(j)] for j in RIGHT_ARM})
    for _ in range(10):
        robot.advance()
    follow_pose(robot, km, km.frame_pose("r_gripper", measured_q(robot, km)), wMg, 1.5)
    for _ in range(6):
        robot.advance()
    g_err = float(np.linalg.norm(gt.wM("g")[:3, 3] - wMg[:3, 3]))
    robot.set_hand(1.0)
    for _ in range(round(1.0 / robot.control_dt)):
        robot.advance()
    here = km.frame_pose("r_gripper", measured_q(robot, km))
    follow_pose(robot, km, here, _offset(here, lift), 1.5)
    heights = []
    for _ in range(round(hold / robot.control_dt)):
        robot.advance()
        heights.append(gt.box_height_above_table())
    return GraspResult(
        lift_height=gt.box_height_above_table(),
        min_height_while_held=float(min(heights)) if heights else gt.box_height_above_table(),
        gripper_error=g_err,
        duration=robot.time - t_start,
    )
