"""The mission tree: six stages of fetch-and-deliver, with recovery, retries and timeouts.

The thesis's procedure (chapter 7, fig. 7.2) as a py_trees tree. Every stage is bounded by a
:class:`~trees.timeout.SimTimeout` on simulation time; recoveries are
:class:`~trees.recovery.Recovery` nodes with a retry budget from the configuration::

    Mission                                  Sequence (memory)
    |- 1 InitTracker                         SimTimeout
    |  `- FindBox                            Selector: TrackBox, else Search (head + base)
    |- 2 BaseServo                           SimTimeout
    |  `- BaseServoRecovery                  Recovery (retries.base_servo)
    |     |- BaseServoLoop                   Sequence: TrackBox, ServoBase
    |     `- ReacquireBox                    box lost? -> stop (leaves stop), find it again
    |- 3 RaiseArm                            SimTimeout: open the hand, [step back], open-loop
    |                                        arm raise, [step in again]
    |- GraspRecovery                         Recovery (retries.grasp): open, back off, retry
    |  `- GraspAttempt                       Sequence (memory)
    |     |- 4 HandServo                     SimTimeout
    |     |  `- HandServoRecovery            Recovery (retries.hand_servo)
    |     |     |- HandServoLoop             Sequence: TrackBox, TrackHand, ServoHand
    |     |     `- RecoverHandServo          box lost -> wait for the tracker to re-initialise;
    |     |                                  markers lost -> back the hand off into view
    |     `- 5 CloseAndLift                  SimTimeout: close, lift while watching the grasp
    `- 6 Deliver                             SimTimeout
       `- DeliverSeq                         find the person, follow (Recovery retries.follow)
                                             while watching the grasp, present, release

Nodes have unique names, so a status snapshot can be keyed by name
(:func:`trees.report.statuses`). The leaves receive their modules in
:class:`MissionModules`; :func:`unwired_modules` gives placeholders so that the tree can be
built and drawn without a robot (``pepper-task tree``).
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields

import py_trees
from py_trees.common import ParallelPolicy
from py_trees.composites import Parallel, Selector, Sequence
from py_trees.decorators import FailureIsRunning, Inverter

from behaviours.box_tracked import BoxTracked
from behaviours.contracts import (
    BaseServoLaw,
    BoxTracker,
    FollowLaw,
    GraspMonitor,
    HandServoLaw,
    HandTracker,
    Motion,
    PersonTracker,
)
from behaviours.follow_person import FollowPerson
from behaviours.markers_visible import MarkersVisible
from behaviours.monitor_grasp import MonitorGrasp
from behaviours.play_motion import PlayMotion
from behaviours.reach_open_loop import OpenLoopPlanner, ReachOpenLoop
from behaviours.search import Search
from behaviours.servo_base import ServoBase
from behaviours.servo_hand import ServoHand
from behaviours.set_hand import SetHand
from behaviours.track_box import TrackBox
from behaviours.track_hand import TrackHand
from behaviours.track_person import TrackPerson
from core.robot import RobotInterface
from pepper_task.config import TreeConfig
from trees.clock import Clock, robot_clock
from trees.errors import TreeError
from trees.recovery import Recovery
from trees.timeout import SimTimeout

# Stage labels, in mission order (the report lists timeouts and retries under these).
STAGES: tuple[str, ...] = (
    "init_tracker",
    "base_servo",
    "raise_arm",
    "hand_servo",
    "close_and_lift",
    "deliver",
)
# Recovery labels (retry budgets in TreeConfig.retries).
RECOVERIES: tuple[str, ...] = ("base_servo", "hand_servo", "grasp", "follow")


@dataclass(frozen=True)
class MissionModules:
    """Everything the leaves wrap, passed down to them (see behaviours/contracts.py)."""

    robot: RobotInterface
    box_tracker: BoxTracker  # model-based tracker of the box (chapter 5)
    hand_tracker: HandTracker  # roundel tracker of the right hand (chapter 4)
    person_tracker: PersonTracker  # people perception (appendix A.5)
    base_servo: BaseServoLaw  # stage 2: PBVS of the base onto cdMo (section 7.2)
    hand_servo: HandServoLaw  # stage 4: PBVS of base + arm onto the grasp pose (3.1, 7.2)
    follow: FollowLaw  # stage 6: drive to the delivery pose in front of the person
    grasp_monitor: GraspMonitor  # stages 5, 6: the box moves with the hand
    box_search: Motion  # stage 1: turn head and base until the box is in view
    raise_arm: Motion  # stage 3: open loop, brings the hand into the camera view
    lift: Motion  # stage 5: lift the closed hand
    back_off: Motion  # grasp retry: move the open hand back from the box
    hand_into_view: Motion  # markers lost: move the hand back towards the camera view
    person_search: Motion  # stage 6: turn until the person is seen
    present: Motion  # stage 6: hold the box out to the person
    retract: Motion | None = None  # stage 6: bring the empty arm back after the release
    open_loop_reach: OpenLoopPlanner | None = None  # stage 4 of the open-loop baseline
    look: Motion | None = None  # before stage 1: hold the head where the servos expect it
    box_tracker_hand: BoxTracker | None = None  # stage 4: box pose anchored in odometry
    raise_retreat: Motion | None = None  # stage 3: step back from the table before the raise
    raise_return: Motion | None = None  # stage 3: come back with the hand above the table


class UnwiredModuleError(TreeError):
    """A placeholder module was used: the tree was built for drawing only."""


class _Unwired:
    """Stands for a module that is not connected; any use raises UnwiredModuleError."""

    def __init__(self, role: str) -> None:
        self._role = role

    def __getattr__(self, name: str) -> object:
        raise UnwiredModuleError(f"module '{self._role}' is not wired (used '{name}')")

    def __repr__(self) -> str:
        return f"<unwired {self._role}>"


def unwired_modules() -> MissionModules:
    """Placeholders for every required module (optional ones stay None): enough to build and
    draw the tree, not to tick it."""
    required = [f.name for f in fields(MissionModules) if f.default is MISSING]
    return MissionModules(**{name: _Unwired(name) for name in required})  # type: ignore[arg-type]


def build_mission_tree(
    modules: MissionModules,
    config: TreeConfig | None = None,
    clock: Clock | None = None,
    open_loop: bool = False,
) -> Sequence:
    """The mission tree (see the module docstring); ``clock`` defaults to ``robot.time``.

    ``open_loop``: stage 4 is the baseline's reach instead of the hand servo (plan once from
    the box pose with the model's IK, move without visual feedback; ``modules.open_loop_reach``).
    """
    cfg = config if config is not None else TreeConfig()
    m = modules
    clock = clock if clock is not None else robot_clock(m.robot)
    robot, age = m.robot, cfg.camera_timeout
    t, r = cfg.timeouts, cfg.retries

    def track_box(name: str, tracker: BoxTracker | None = None) -> TrackBox:
        return TrackBox(name, robot, tracker or m.box_tracker, max_age=age)

    def track_hand(name: str) -> TrackHand:
        return TrackHand(name, robot, m.hand_tracker, max_age=age)

    def track_person(name: str) -> TrackPerson:
        return TrackPerson(name, robot, m.person_tracker, max_age=age)

    def find_box(suffix: str) -> Selector:
        return Selector(
            f"FindBox{suffix}",
            memory=False,
            children=[
                track_box(f"Box?{suffix}"),
                Search(f"SearchBox{suffix}", robot, m.box_search, target="box"),
            ],
        )

    def find_person(suffix: str) -> Selector:
        return Selector(
            f"FindPerson{suffix}",
            memory=False,
            children=[
                track_person(f"Person?{suffix}"),
                Search(f"SearchPerson{suffix}", robot, m.person_search, target="person"),
            ],
        )

    def watch_grasp(name: str, suffix: str, motion: py_trees.behaviour.Behaviour) -> Parallel:
        return Parallel(
            name,
            policy=ParallelPolicy.SuccessOnSelected(children=[motion], synchronise=False),
            children=[
                motion,
                # the hand hides the box it holds: a lost track is no evidence of a slip,
                # the trackers keep trying and the monitor judges the poses they give
                FailureIsRunning(f"KeepTrackingBox{suffix}", track_box(f"Box?{suffix}")),
                FailureIsRunning(f"KeepTrackingHand{suffix}", track_hand(f"Markers?{suffix}")),
                MonitorGrasp(f"BoxMovesWithHand{suffix}", m.grasp_monitor),
            ],
        )

    # 1: find the box and initialise the tracker
    stage1 = SimTimeout("1 InitTracker", find_box(""), t.init_tracker, clock, "init_tracker")

    # 2: base PBVS; box lost -> (the servo leaf stops the robot) find it again, resume
    stage2 = SimTimeout(
        "2 BaseServo",
        Recovery(
            "BaseServoRecovery",
            child=Sequence(
                "BaseServoLoop",
                memory=False,
                children=[track_box("Box? base"), ServoBase("ServoBase", robot, m.base_servo)],
            ),
            recovery=Sequence(
                "ReacquireBox",
                memory=True,
                children=[
                    Inverter("BoxLost? base", BoxTracked("BoxTracked? base")),
                    find_box(" again"),
                ],
            ),
            num_retries=r.base_servo,
            clock=clock,
            stage="base_servo",
        ),
        t.base_servo,
        clock,
        "base_servo",
    )

    # 3: open the hand, raise the arm open loop into the camera view
    stage3 = SimTimeout(
        "3 RaiseArm",
        Sequence(
            "RaiseArmSeq",
            memory=True,
            children=[
                SetHand("OpenHand", robot, 0.0, cfg.hand_settle_time),
                *(
                    [PlayMotion("StepBack", robot, m.raise_retreat)]
                    if m.raise_retreat is not None
                    else []
                ),
                PlayMotion("RaiseArm", robot, m.raise_arm),
                *(
                    [PlayMotion("StepIn", robot, m.raise_return)]
                    if m.raise_return is not None
                    else []
                ),
            ],
        ),
        t.raise_arm,
        clock,
        "raise_arm",
    )

    # 4: hand PBVS; box lost -> wait for the tracker to re-initialise; markers lost -> back
    # the hand off until the markers are seen again
    stage4 = SimTimeout(
        "4 HandServo",
        Recovery(
            "HandServoRecovery",
            child=Sequence(
                "HandServoLoop",
                memory=False,
                children=[
                    track_box("Box? hand", m.box_tracker_hand),
                    track_hand("Markers? hand"),
                    ServoHand("ServoHand", robot, m.hand_servo),
                ],
            ),
            recovery=Selector(
                "RecoverHandServo",
                memory=True,
                children=[
                    Sequence(
                        "ReinitBox",
                        memory=True,
                        children=[
                            Inverter("BoxLost? hand", BoxTracked("BoxTracked? hand")),
                            SimTimeout(
                                "ReinitBoxTimeout",
                                FailureIsRunning("UntilTracking", track_box("Box? reinit")),
                                t.reinit_tracker,
                                clock,
                                "reinit_tracker",
                            ),
                        ],
                    ),
                    Sequence(
                        "HandIntoView",
                        memory=True,
                        children=[
                            Inverter("MarkersLost?", MarkersVisible("MarkersVisible?")),
                            Selector(
                                "BackHandIntoView",
                                memory=False,
                                children=[
                                    track_hand("Markers? back-off"),
                                    Search(
                                        "BackOffIntoView",
                                        robot,
                                        m.hand_into_view,
                                        target="hand markers",
                                    ),
                                ],
                            ),
                        ],
                    ),
                ],
            ),
            num_retries=r.hand_servo,
            clock=clock,
            stage="hand_servo",
        ),
        t.hand_servo,
        clock,
        "hand_servo",
    )

    if open_loop:
        if modules.open_loop_reach is None:
            raise UnwiredModuleError("open_loop needs modules.open_loop_reach")
        stage4 = SimTimeout(
            "4 HandServo",
            Sequence(
                "OpenLoopReachSeq",
                memory=True,
                children=[
                    FailureIsRunning("BoxPose? open loop", track_box("Box? open loop")),
                    ReachOpenLoop("ReachOpenLoop", robot, modules.open_loop_reach),
                ],
            ),
            t.hand_servo,
            clock,
            "hand_servo",
        )

    # 5: close, lift while verifying by vision that the box moves with the hand
    stage5 = SimTimeout(
        "5 CloseAndLift",
        Sequence(
            "CloseAndLiftSeq",
            memory=True,
            children=[
                SetHand("CloseHand", robot, 1.0, cfg.hand_settle_time),
                watch_grasp("LiftAndVerify", " lift", PlayMotion("Lift", robot, m.lift)),
            ],
        ),
        t.close_and_lift,
        clock,
        "close_and_lift",
    )

    # 4+5 with the grasp retry: open, back off, servo the hand again
    grasp = Recovery(
        "GraspRecovery",
        child=Sequence("GraspAttempt", memory=True, children=[stage4, stage5]),
        recovery=Sequence(
            "RetreatForRetry",
            memory=True,
            children=[
                SetHand("OpenHandRetry", robot, 0.0, cfg.hand_settle_time),
                PlayMotion("BackOff", robot, m.back_off),
            ],
        ),
        num_retries=r.grasp,
        clock=clock,
        stage="grasp",
    )

    # 6: find and follow the person (person lost -> search again, bounded), hand over
    follow: py_trees.behaviour.Behaviour = Recovery(
        "FollowRecovery",
        child=Sequence(
            "FollowLoop",
            memory=False,
            children=[
                track_person("Person? follow"),
                FollowPerson("FollowPerson", robot, m.follow),
            ],
        ),
        recovery=find_person(" again"),
        num_retries=r.follow,
        clock=clock,
        stage="follow",
    )
    if cfg.watch_grasp_while_delivering:
        follow = watch_grasp("FollowAndVerify", " follow", follow)
    stage6 = SimTimeout(
        "6 Deliver",
        Sequence(
            "DeliverSeq",
            memory=True,
            children=[
                find_person(""),
                follow,
                PlayMotion("PresentBox", robot, m.present),
                SetHand("ReleaseBox", robot, 0.0, cfg.hand_settle_time),
                *([PlayMotion("RetractArm", robot, m.retract)] if m.retract is not None else []),
            ],
        ),
        t.deliver,
        clock,
        "deliver",
    )

    first: list[py_trees.behaviour.Behaviour] = []
    if m.look is not None:
        first = [PlayMotion("HeadPosture", robot, m.look)]
    return Sequence(
        "Mission", memory=True, children=[*first, stage1, stage2, stage3, grasp, stage6]
    )


def leaves(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """The leaves of a tree, depth first."""
    return [node for node in root.iterate() if not node.children]


__all__ = [
    "RECOVERIES",
    "STAGES",
    "MissionModules",
    "UnwiredModuleError",
    "build_mission_tree",
    "leaves",
    "unwired_modules",
]
