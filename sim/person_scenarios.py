"""Extra person-following scenarios: occluding screens, room walls and paths that use them.

:mod:`sim.person`'s scripted paths start behind the robot and are followed in open space, so
the person never leaves the depth camera's view while being followed (the robot keeps up).
To test reacquisition after a short disappearance (issue #6) this module adds, through
``World(spec_hook=...)``, visual-only boxes (no collision: ``contype = conaffinity = 0``):

- :func:`screen_hook`: a free-standing screen the person walks behind;
- :func:`walls_hook`: four room walls (false-positive tests: a wall is not a person).

:func:`behind_screen_path` walks the person across the robot's view behind a screen, pausing
behind it for ``hidden_pause_s`` [s]; :func:`use_path` puts any :class:`PersonPath` into a
:class:`World` in place of the seeded one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import mujoco

from sim.person import PersonPath
from sim.world import World

Box = tuple[tuple[float, float, float], tuple[float, float, float], float]  # centre, half, yaw


def boxes_hook(boxes: Sequence[Box], rgba: Sequence[float] = (0.7, 0.7, 0.68, 1.0)) -> Callable:
    """Spec hook adding visual-only boxes ``(centre (3,) [m], half sizes (3,) [m], yaw [rad])``."""

    def hook(spec: mujoco.MjSpec) -> None:
        for centre, half, yaw in boxes:
            spec.worldbody.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=list(half),
                pos=list(centre),
                quat=[math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)],
                contype=0,
                conaffinity=0,
                rgba=list(rgba),
            )

    return hook


def screen_hook(
    x: float, y: float, yaw: float = 0.0, width: float = 1.2, height: float = 2.0
) -> Callable:
    """A 0.04 m thick screen centred at (x, y) [m] on the floor, its face normal at ``yaw``."""
    return boxes_hook([((x, y, height / 2.0), (0.02, width / 2.0, height / 2.0), yaw)])


def walls_hook(half_x: float = 4.0, half_y: float = 4.0, height: float = 2.5) -> Callable:
    """Four 0.1 m thick walls enclosing ``|x| <= half_x``, ``|y| <= half_y`` [m]."""
    h = height / 2.0
    return boxes_hook(
        [
            ((half_x + 0.05, 0.0, h), (0.05, half_y + 0.1, h), 0.0),
            ((-half_x - 0.05, 0.0, h), (0.05, half_y + 0.1, h), 0.0),
            ((0.0, half_y + 0.05, h), (half_x + 0.1, 0.05, h), 0.0),
            ((0.0, -half_y - 0.05, h), (half_x + 0.1, 0.05, h), 0.0),
        ]
    )


def behind_screen_path(
    line_x: float = -3.0,
    y_start: float = 1.0,
    y_end: float = -1.6,
    screen_y: float = -0.4,
    hidden_pause_s: float = 0.0,
    start_pause_s: float = 0.5,
    speed: float = 0.8,
) -> PersonPath:
    """Stand at (line_x, y_start), then walk along y to y_end, pausing behind the screen.

    World frame [m]; with the robot at the origin facing -x and a screen on ``x = line_x + 0.4``
    around ``screen_y``, the person disappears behind it and comes out on the other side.
    """
    return PersonPath(
        (
            (line_x, y_start, start_pause_s),
            (line_x, screen_y, hidden_pause_s),
            (line_x, y_end, 0.0),
        ),
        speed=speed,
    )


def use_path(world: World, path: PersonPath) -> None:
    """Make ``path`` the person's path of ``world`` from now on (after construction/reset)."""
    world.use_person_path(path)
    mujoco.mj_kinematics(world.model, world.data)
