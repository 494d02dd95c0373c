"""Wire the mission's modules for a robot: :class:`trees.mission.MissionModules` from the settings.

The algorithms live in :mod:`perception` and :mod:`servo`; this module only builds them, once
each, and hands them to the tree's leaves (contracts in ``behaviours/contracts.py``):

===================== =========================================================================
stage                 modules (package)
===================== =========================================================================
1, 2                  box tracker (given), box search :class:`~servo.motions.TurnSearch`,
                      base law :class:`~servo.laws.BaseLaw` (servo)
3                     arm raise :class:`~servo.laws.ArmRaiseMotion`, step back / in
                      :class:`~servo.motions.BaseTranslate` (servo)
4                     hand tracker (given), hand law :class:`~servo.laws.HandLaw` (servo), box
                      pose anchored in odometry :class:`~perception.box_anchor.
                      AnchoredBoxTracker` (perception), open-loop baseline
                      :class:`~servo.open_loop.OpenLoopReach` (servo)
5                     grasp check :class:`~perception.grasp_check.VisionGraspMonitor`
                      (perception), lift and back-off :class:`~servo.ik.CartesianMove` (servo)
6                     person target :class:`~perception.person_target.PersonTarget`
                      (perception), hand-over law :class:`~servo.handover.HandoverFollowLaw`,
                      person search :class:`~servo.motions.GazeTurnSearch`, present and
                      retract (servo), release check :class:`~perception.release_check.
                      ReleaseCheck` (perception) run by :class:`~servo.motions.ConfirmedRetract`
===================== =========================================================================

Nothing here reads the simulator's truth: every pose comes from a tracker, every transform
between robot frames from the controller's own kinematic model.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from core.model import ARM_JOINTS, GRIPPER_FRAME, KinematicModel, body_posture
from core.robot import RobotInterface
from pepper_task.config import Config
from perception.box_anchor import AnchoredBoxTracker
from perception.grasp_check import VisionGraspMonitor
from perception.person_target import PersonTarget
from perception.release_check import ReleaseCheck
from servo.config import JointServoConfig, ServoConfig, ServoDofs
from servo.handover import DeliveryConfig, HandoverFollowLaw
from servo.ik import CartesianMove, JointMove, posture_move
from servo.laws import ArmRaiseMotion, BaseLaw, HandLaw
from servo.motion_config import MotionsConfig, PostureMoveConfig
from servo.motions import BaseTranslate, ConfirmedRetract, GazeTurnSearch, TurnSearch
from servo.open_loop import OpenLoopReach
from trees.mission import MissionModules


@dataclass(frozen=True)
class Settings:
    """What the wiring reads of the configuration, each section built once."""

    servo: ServoConfig
    delivery: DeliveryConfig
    motions: MotionsConfig
    method: str = "pbvs6"  # hand stage: pbvs6, pbvs5 or openloop

    @classmethod
    def of(cls, config: Config, method: str = "pbvs6") -> Settings:
        """The settings of a loaded configuration."""
        return cls(config.servo, config.delivery.delivery_config(), config.motions, method)


@dataclass(frozen=True)
class Trackers:
    """The trackers the mission is given (real ones, or the labelled truth test mode's)."""

    box: Any  # contract BoxTracker, bottom camera; keeps ``last``
    hand: Any  # contract HandTracker, bottom camera; keeps ``last``
    release_box: Any = None  # a BoxTracker of the release camera; None: plain retract


@dataclass(frozen=True)
class DeliveryModules:
    """The stage-6 modules (the :class:`MissionModules` fields of the same names)."""

    person_tracker: PersonTarget
    follow: HandoverFollowLaw
    person_search: GazeTurnSearch
    present: JointMove
    retract: JointMove | ConfirmedRetract
    release_check: ReleaseCheck | None  # what the retract runs (None: plain retract)


@dataclass(frozen=True)
class Mission:
    """The mission's modules plus the pieces the run reports on."""

    modules: MissionModules
    box: Any  # the box tracker (its ``last`` observation goes into the video)
    hand: Any  # the hand tracker (idem)
    delivery: DeliveryModules  # stage 6 (the release check among them)
    settings: Settings


def hand_servo_config(servo: ServoConfig, method: str) -> JointServoConfig:
    """The hand servo of ``method``: pbvs6 = arm + base yaw (thesis 7.2), pbvs5 = arm only."""
    dofs = ServoDofs.ARM if method == "pbvs5" else ServoDofs.ARM_BASE_YAW
    return servo.hand if servo.hand.dofs == dofs else replace(servo.hand, dofs=dofs)


def _posture_move(model: KinematicModel, move: PostureMoveConfig) -> JointMove:
    return posture_move(model, move.posture_dict, move.velocity_fraction, move.min_duration)


def build_delivery(
    robot: RobotInterface,
    model: KinematicModel,
    config: DeliveryConfig,
    motions: MotionsConfig,
    release_box: Any = None,
) -> DeliveryModules:
    """Every stage-6 module, wired to ``robot`` and the controller's ``model``.

    ``release_box`` (contract ``BoxTracker``, with ``reset()``): with it the retract confirms
    the release by vision (:class:`~perception.release_check.ReleaseCheck`); without it the
    retract is a plain posture move.
    """
    person = PersonTarget(robot, model, config.coast_s)
    search = GazeTurnSearch(
        config.search_wz_rps,
        config.search_duration_s(),
        dict(config.gaze),
        config.gaze_gain,
        config.gaze_max_rps,
    )
    retract: JointMove | ConfirmedRetract = _posture_move(model, motions.retract)
    check = None
    if release_box is not None:
        check = ReleaseCheck(robot, model, release_box, config)
        retract = ConfirmedRetract(retract, check, config)
    law = HandoverFollowLaw(person, config)
    return DeliveryModules(
        person, law, search, _posture_move(model, motions.present), retract, check
    )


def build_mission(
    robot: RobotInterface, model: KinematicModel, settings: Settings, trackers: Trackers
) -> Mission:
    """Every module of the mission, wired to ``robot`` (see the module docstring)."""
    servo, motions = settings.servo, settings.motions
    clock = lambda: robot.time  # noqa: E731 - simulation time for the laws' task clock
    oMhd = servo.oMhd_matrix
    head = dict(servo.head_posture)
    posture = {**body_posture(robot), **head}
    stage6 = build_delivery(robot, model, settings.delivery, motions, trackers.release_box)
    clearance = motions.raise_clearance

    def cartesian(offset: tuple[float, float, float]) -> CartesianMove:
        return CartesianMove(model, GRIPPER_FRAME, offset, ARM_JOINTS, lambda: body_posture(robot))

    modules = MissionModules(
        robot=robot,
        box_tracker=trackers.box,
        hand_tracker=trackers.hand,
        person_tracker=stage6.person_tracker,
        base_servo=BaseLaw.from_model(model, posture, servo.base, servo.base_stop, clock),
        hand_servo=HandLaw(
            model, oMhd, hand_servo_config(servo, settings.method), servo.hand_stop, clock
        ),
        follow=stage6.follow,
        grasp_monitor=VisionGraspMonitor(oMhd=oMhd, box=trackers.box),
        box_search=TurnSearch(motions.box_search),
        raise_arm=ArmRaiseMotion.from_model(model, servo.arm_raise),
        lift=cartesian(motions.lift_offset),
        back_off=cartesian(motions.back_off_offset),
        hand_into_view=posture_move(model, servo.arm_raise.posture_dict),
        person_search=stage6.person_search,
        present=stage6.present,
        retract=stage6.retract,
        open_loop_reach=OpenLoopReach(model, oMhd, robot),
        look=posture_move(model, head, 0.3, 1.0) if head else None,
        box_tracker_hand=AnchoredBoxTracker(trackers.box, robot, model),
        raise_retreat=BaseTranslate(robot, -clearance) if clearance > 0 else None,
        raise_return=BaseTranslate(robot, clearance) if clearance > 0 else None,
    )
    return Mission(modules, trackers.box, trackers.hand, stage6, settings)


def with_scripted_grasp_reference(mission: Mission) -> MissionModules:
    """The modules with a grasp check whose reference is the first pose pair it compares
    (a grasp made by a set-up script, not by the hand servo's ``oMhd``)."""
    monitor = VisionGraspMonitor(oMhd=None, box=mission.box)
    return replace(mission.modules, grasp_monitor=monitor)


__all__ = [
    "DeliveryModules",
    "Mission",
    "Settings",
    "Trackers",
    "build_delivery",
    "build_mission",
    "hand_servo_config",
    "with_scripted_grasp_reference",
]
