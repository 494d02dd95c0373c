"""One mission, built and wired but not ticked: the seeded world, the robot, the controller's
model, its modules and the tree (:func:`build_setup`).

``pepper-task run`` ticks what :func:`build_setup` builds; ``pepper-task tree`` draws it; the
benchmarks build their worlds with :func:`make_world` and their controllers' calibration with
:func:`controller_calibration`, so that a trial is the mission ``run`` would have run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from pepper_task.config import Config, WorldSection

if TYPE_CHECKING:
    from servo.kinematics import CalibrationError


def release_box_tracker(delivery: Any, perception: str, truth: Any) -> Any:
    """The box tracker of the retract's release check (:class:`perception.release_check.
    ReleaseCheck`): a second :class:`perception.box_tracker.BoxTracker` for the
    ``release_camera`` images, or the labelled truth test mode's tracker of that camera.

    The check reads the box's position only (it compares where the box and the hand went),
    so its tracker re-detects on a jump of the position (``max_jump_translation``), not of
    the orientation: the box the person holds, half hidden by the opening hand, jumped
    9-34 deg between frames and was re-detected on most frames of the look phase (seed 3:
    11 initialisations of ~200-500 ms before two sightings; 5 without the rotation gate;
    seeds 0-3: 27 -> 12, every release confirmed; issue #17)."""
    if perception == "truth":
        from pepper_task.truth_perception import TruthBoxTracker

        return TruthBoxTracker(truth, "c_top" if delivery.release_camera == "CameraTop" else "c")
    from perception.box_tracker import BoxTracker, BoxTrackerConfig

    return BoxTracker(config=BoxTrackerConfig(max_jump_rotation=math.pi))


def make_world(world: WorldSection, seed: int, **overrides: object) -> Any:
    """The seeded :class:`sim.world.World` of episode ``seed`` for the ``[world]`` section.

    The box, light and person come from :meth:`WorldSection.world_config`; the robot's start
    pose is drawn relative to the placed box (:meth:`WorldSection.robot_start`) and applied
    as the base joints' initial values (``WorldConfig.initial_joints``), then the episode is
    reset so that t = 0 starts there. The cameras render with the true intrinsics of the
    episode's calibration error (:func:`controller_calibration`), the robot reports the
    nominal ones.
    """
    from dataclasses import replace

    from sim.camera_intrinsics import apply_calibration
    from sim.world import INTRINSICS, World

    config = world.world_config(seed, **overrides)
    sim_world = World(config)
    # the real cameras differ from the nominal intrinsics the robot reports (issue #14)
    apply_calibration(sim_world, controller_calibration(seed, world.calibration_scale), INTRINSICS)
    if getattr(config, "robot_placement", None) == "relative":
        return sim_world
    start = world.robot_start(seed, sim_world.episode.box_xyyaw)
    sim_world.config = replace(config, initial_joints={**config.initial_joints, **start})
    sim_world.reset()
    return sim_world


def controller_robot(sim_robot: Any, config: Config, seed: int) -> tuple[Any, dict[str, float]]:
    """The robot the controller commands, over ``sim_robot`` (a :class:`sim.robot.SimRobot`):
    seen through the realism models unless the profile is ideal (and the episode's physics
    drawn: :func:`sim.realism.apply_physical_effects`), every base command under the safety
    layer (:class:`servo.safety.SafeRobot`) when ``[safety] enabled``. Returns the robot and
    the physics drawn (empty under "ideal"). ``pepper-task run`` and the benches use it."""
    robot: Any = sim_robot
    physics: dict[str, float] = {}
    if not config.realism.is_ideal:  # the controller sees the robot through the models
        from sim.realism import RealisticRobot, apply_physical_effects

        robot = RealisticRobot(robot, config.realism, seed)
        physics = apply_physical_effects(sim_robot.world, config.realism, seed)
    if config.safety.enabled:
        from servo.safety import SafeRobot

        robot = SafeRobot(robot, config.safety)
    return robot, physics


def controller_calibration(seed: int, scale: float) -> CalibrationError:
    """The calibration error of the controller's model in the mission of ``seed``.

    One seeded draw (its own stream, independent of the world's), shared by ``pepper-task run``
    and the benchmarks so that a trial's controller is the one the mission would have.
    """
    from servo.kinematics import CalibrationError

    return CalibrationError.sample(np.random.default_rng([seed, 11]), scale)


@dataclass
class MissionSetup:
    """One mission, built and wired, not yet ticked."""

    world: Any  # sim.world.World (None on a robot: ``run --robot``)
    # what the controller commands: SimRobot [+ RealisticRobot] [+ SafeRobot], or
    # pepper_task.naoqi.robot.NaoqiRobot
    robot: Any
    truth: Any  # sim.ground_truth.GroundTruth: evaluation (and the truth test mode) only; None
    handover: Any  # sim.handover.PersonHandover: the person takes a released box; None
    model: Any  # servo.kinematics.KinematicModel: the controller's own, miscalibrated
    mission: Any  # pepper_task.wiring's wired modules (trackers, laws, motions)
    root: Any  # the mission tree
    # the episode's physics drawn by the realism profile (box mass, friction, grip, arm
    # stiffness: sim.realism.apply_physical_effects); empty under "ideal"
    physics: dict[str, float] = field(default_factory=dict)

    @property
    def oMhd(self) -> np.ndarray:
        """(4, 4) the desired hand pose in the box frame (the hand servo's goal)."""
        return self.mission.modules.hand_servo.servo.oMhd


def _trackers(perception: str, robot: Any, truth: Any, hand_markers: str) -> tuple[Any, Any]:
    """The box and hand trackers: real perception (the hand tracker of the plate's
    ``hand_markers``), or the labelled truth TEST MODE."""
    if perception == "truth":
        from pepper_task.truth_perception import TruthBoxTracker, TruthHandTracker

        return TruthBoxTracker(truth), TruthHandTracker(truth)
    from perception.box_tracker import BoxTracker

    return BoxTracker(), hand_tracker(hand_markers, robot.camera_intrinsics("CameraBottom"))


def hand_tracker(hand_markers: str, intrinsics: Any) -> Any:
    """The hand tracker of the plate's ``hand_markers`` (``[world] hand_markers``)."""
    from perception.hand_tracker import HandTracker
    from perception.qr_hand_tracker import ArucoHandTracker, QrHandTracker

    trackers = {"roundels": HandTracker, "qr": QrHandTracker, "aruco": ArucoHandTracker}
    return trackers[hand_markers](intrinsics)


def build_setup(
    config: Config,
    seed: int,
    method: str = "pbvs6",
    perception: str = "real",
    world_overrides: Mapping[str, Any] | None = None,
) -> MissionSetup:
    """The seeded world, the robot, the controller's model, its modules and the tree."""
    from sim.ground_truth import GroundTruth
    from sim.handover import PersonHandover
    from sim.robot import SimRobot

    world = make_world(config.world, seed, **dict(world_overrides or {}))
    robot, physics = controller_robot(SimRobot(world), config, seed)
    truth = GroundTruth(world)
    handover = PersonHandover(world)
    setup = MissionSetup(world, robot, truth, handover, None, None, None, physics)
    return _wired(config, seed, method, perception, setup)


def build_robot_setup(config: Config, seed: int, robot: Any, method: str = "pbvs6") -> MissionSetup:
    """The mission on a robot without a simulator behind it (``pepper-task run --robot``):
    real perception, the controller's model of ``seed`` (``[world] calibration_scale``; 0 on
    a real robot, whose own errors are real), no world, no truth, no hand-over."""
    setup = MissionSetup(None, robot, None, None, None, None, None)
    return _wired(config, seed, method, "real", setup)


def _wired(
    config: Config, seed: int, method: str, perception: str, setup: MissionSetup
) -> MissionSetup:
    """``setup`` with the controller's model, its modules and the tree (built and set up)."""
    from behaviours.common import reset_blackboard
    from pepper_task.wiring import Settings, Trackers, build_mission
    from servo.kinematics import KinematicModel
    from trees.mission import build_mission_tree

    robot, truth = setup.robot, setup.truth
    model = KinematicModel(controller_calibration(seed, config.world.calibration_scale))
    box_tracker, hand_tracker = _trackers(perception, robot, truth, config.world.hand_markers)
    # the retract confirms the release by vision with a box tracker of its own on the
    # release camera (the person holds the box up ahead)
    settings = Settings.of(config, method)
    release = release_box_tracker(settings.delivery, perception, truth)
    mission = build_mission(robot, model, settings, Trackers(box_tracker, hand_tracker, release))
    reset_blackboard()
    root = build_mission_tree(mission.modules, config.tree, method=method)
    root.setup_with_descendants()
    setup.model, setup.mission, setup.root = model, mission, root
    return setup
