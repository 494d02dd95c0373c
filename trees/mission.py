"""The mission tree: the six stages of fetch-and-deliver, with recovery, retries and timeouts.

The thesis's procedure (chapter 7, fig. 7.2) as a py_trees tree, composed from the stage
table (:mod:`trees.stages`, one builder per stage)::

    Mission                                  Sequence (memory)
    |- HeadPosture                           hold the head where the servos expect it
    |- 1 InitTracker                         SimTimeout
    |- 2 BaseServo                           SimTimeout
    |- 3 RaiseArm                            SimTimeout
    |- GraspRecovery                         Recovery (retries.grasp): open, back off, retry
    |  `- GraspAttempt                       Sequence (memory)
    |     |- 4 HandServo                     SimTimeout
    |     `- 5 CloseAndLift                  SimTimeout
    `- 6 Deliver                             SimTimeout

Every stage is bounded by a :class:`~trees.timeout.SimTimeout` on simulation time; recoveries
are :class:`~trees.recovery.Recovery` nodes with a retry budget from the configuration. The
leaves receive their modules in :class:`~trees.modules.MissionModules`;
:func:`~trees.modules.unwired_modules` gives placeholders so that the tree can be built and
drawn without a robot.
"""

from __future__ import annotations

import py_trees
from py_trees.composites import Sequence

from core.robot import RobotInterface
from trees.clock import Clock, robot_clock
from trees.config import TreeConfig
from trees.modules import MissionModules, UnwiredModuleError, unwired_modules
from trees.stages import METHODS, RECOVERIES, STAGES, StageContext, build_stage


def build_mission_tree(
    modules: MissionModules,
    config: TreeConfig | None = None,
    clock: Clock | None = None,
    method: str = "pbvs6",
) -> Sequence:
    """The mission tree (see the module docstring); ``clock`` defaults to ``robot.time``.

    ``method`` (:data:`~trees.stages.METHODS`) selects stage 4: the hand servo (pbvs6, pbvs5)
    or the open-loop baseline's reach (plan once from the box pose with the model's IK, move
    without visual feedback; ``modules.open_loop_reach``).
    """
    cfg = config if config is not None else TreeConfig()
    robot: RobotInterface = modules.robot
    ctx = StageContext(modules, cfg, clock if clock is not None else robot_clock(robot), method)
    attempt = Sequence(
        "GraspAttempt",
        memory=True,
        children=[build_stage("hand_servo", ctx), build_stage("close_and_lift", ctx)],
    )
    retreat = Sequence(
        "RetreatForRetry",
        memory=True,
        children=[ctx.set_hand("OpenHandRetry", 0.0), *ctx.play("BackOff", modules.back_off)],
    )
    children = [
        *ctx.play("HeadPosture", modules.look),
        build_stage("init_tracker", ctx),
        build_stage("base_servo", ctx),
        build_stage("raise_arm", ctx),
        ctx.recovery("GraspRecovery", attempt, retreat, "grasp"),
        build_stage("deliver", ctx),
    ]
    return Sequence("Mission", memory=True, children=children)


def leaves(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """The leaves of a tree, depth first."""
    return [node for node in root.iterate() if not node.children]


__all__ = [
    "METHODS",
    "RECOVERIES",
    "STAGES",
    "MissionModules",
    "UnwiredModuleError",
    "build_mission_tree",
    "leaves",
    "unwired_modules",
]
