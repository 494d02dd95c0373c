"""The simulation clock as the tree sees it: a callable returning the time [s]."""

from __future__ import annotations

from collections.abc import Callable

from core.robot import RobotInterface

Clock = Callable[[], float]  # () -> simulation time [s]; never wall time


def robot_clock(robot: RobotInterface) -> Clock:
    """A clock that reads ``robot.time`` (simulation time on the simulator)."""
    return lambda: float(robot.time)
