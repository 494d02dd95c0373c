"""What the mission's leaves wrap: :class:`MissionModules`, and placeholders to draw the tree.

The leaves receive their modules here (contracts in ``behaviours/contracts.py``);
``pepper_task/wiring.py`` builds them for a robot, :func:`unwired_modules` gives placeholders
so that the tree can be built and drawn without one.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields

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
from behaviours.reach_open_loop import OpenLoopPlanner
from core.robot import RobotInterface
from trees.errors import TreeError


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


def unwired_modules(optional: bool = True) -> MissionModules:
    """Placeholders for every module: enough to build and draw the tree, not to tick it.

    ``optional`` False leaves the optional modules None (the tree without their nodes).
    """
    names = [f.name for f in fields(MissionModules) if optional or f.default is MISSING]
    return MissionModules(**{name: _Unwired(name) for name in names})  # type: ignore[arg-type]


__all__ = ["MissionModules", "UnwiredModuleError", "unwired_modules"]
