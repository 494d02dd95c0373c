"""Scripted walking paths for the simulated person (a mocap body in ``scene.xml``).

A path is a list of waypoints ``(x, y, pause)`` in the world frame [m, m, s]: the person
starts at the first waypoint, walks at constant ``speed`` [m/s] along straight segments, and
stands still for ``pause`` seconds on reaching each waypoint. The heading (yaw) follows the
walking direction and turns at most ``turn_rate`` [rad/s], so a turn on the spot is visible.
After the last waypoint the person stays there. Everything is a pure function of time.

Scenarios (:func:`scripted_path`, drawn from a seeded numpy Generator): ``straight``,
``turning``, ``stopping``, ``leave_and_return``, ``static`` and ``absent`` (parked far away).
The robot starts near the origin facing +x with the table ahead (x ~ 1 m), so paths live
behind and beside the robot (x < 0.3 m), where the robot turns to look for the person.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pepper_task.errors import ConfigError

SCENARIOS: tuple[str, ...] = (
    "straight",
    "turning",
    "stopping",
    "leave_and_return",
    "static",
    "absent",
)
ABSENT_XY: tuple[float, float] = (60.0, 60.0)  # [m] far outside every sensor range


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PersonPath:
    """A piecewise-linear walk with pauses; ``pose(t)`` gives (x [m], y [m], yaw [rad])."""

    waypoints: tuple[tuple[float, float, float], ...]  # (x [m], y [m], pause at it [s])
    speed: float = 0.8  # [m/s] walking speed
    turn_rate: float = 2.0  # [rad/s] heading rate limit
    start_time: float = 0.0  # [s] the walk starts at this simulation time
    initial_yaw: float | None = None  # [rad] heading at the start (default: first segment)

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ConfigError("a person path needs at least one waypoint")
        if not (self.speed > 0 and self.turn_rate > 0):
            raise ConfigError("person speed and turn_rate must be > 0")
        for w in self.waypoints:
            if len(w) != 3 or w[2] < 0 or not all(math.isfinite(v) for v in w):
                raise ConfigError(f"bad waypoint {w}: need (x, y, pause >= 0)")

    @cached_property
    def _timeline(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """Segments (t0, t1, p0, p1): walking when p0 != p1, standing otherwise."""
        out = []
        t = self.start_time
        p = np.array(self.waypoints[0][:2], dtype=float)
        if self.waypoints[0][2] > 0:
            out.append((t, t + self.waypoints[0][2], p, p))
            t += self.waypoints[0][2]
        for x, y, pause in self.waypoints[1:]:
            q = np.array([x, y], dtype=float)
            d = float(np.linalg.norm(q - p))
            if d > 0:
                out.append((t, t + d / self.speed, p, q))
                t += d / self.speed
            if pause > 0:
                out.append((t, t + pause, q, q))
                t += pause
            p = q
        return out

    def _first_heading(self) -> float:
        p0 = self.waypoints[0]
        for w in self.waypoints[1:]:
            if (w[0], w[1]) != (p0[0], p0[1]):
                return math.atan2(w[1] - p0[1], w[0] - p0[0])
        return 0.0 if self.initial_yaw is None else self.initial_yaw

    def position(self, t: float) -> np.ndarray:
        """(2,) position [m] at simulation time ``t`` [s]."""
        p = np.array(self.waypoints[0][:2], dtype=float)
        for t0, t1, p0, p1 in self._timeline:
            if t < t0:
                break
            if t >= t1:
                p = p1
                continue
            return p0 + (p1 - p0) * ((t - t0) / (t1 - t0))
        return p

    def yaw(self, t: float) -> float:
        """Heading [rad]: the walking direction, approached at most ``turn_rate``."""
        yaw = self.initial_yaw if self.initial_yaw is not None else self._first_heading()
        clock = self.start_time
        for t0, t1, p0, p1 in self._timeline:
            if t0 > t:
                break
            # turn towards this segment's heading from t0 on
            if not np.array_equal(p0, p1):
                target = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
                dt = max(0.0, min(t, t1) - max(t0, clock))
                err = _wrap(target - yaw)
                yaw = _wrap(yaw + math.copysign(min(abs(err), self.turn_rate * dt), err))
            clock = min(t, t1)
        return yaw

    def pose(self, t: float) -> tuple[float, float, float]:
        """(x [m], y [m], yaw [rad]) of the person frame p on the floor at time ``t`` [s]."""
        p = self.position(t)
        return float(p[0]), float(p[1]), float(self.yaw(t))

    def speed_at(self, t: float, dt: float = 1e-3) -> float:
        """Walking speed [m/s] at time ``t`` (central difference)."""
        return float(np.linalg.norm(self.position(t + dt) - self.position(t - dt)) / (2 * dt))

    @property
    def duration(self) -> float:
        """Time [s] from ``start_time`` until the person stands still for good."""
        line = self._timeline
        return (line[-1][1] - self.start_time) if line else 0.0


def scripted_path(kind: str, rng: np.random.Generator, start_time: float = 0.0) -> PersonPath:
    """A seeded random path of the given scenario (see the module docstring)."""
    if kind not in SCENARIOS:
        raise ConfigError(f"unknown person scenario {kind!r}; choose from {', '.join(SCENARIOS)}")
    u = rng.uniform
    speed = float(u(0.5, 1.0))
    if kind == "absent":
        return PersonPath(((*ABSENT_XY, 0.0),), speed=speed, start_time=start_time)
    # start behind-left or behind-right of the robot, 2.5-4 m away
    side = 1.0 if rng.random() < 0.5 else -1.0
    x0, y0 = float(u(-3.5, -2.0)), side * float(u(1.0, 2.5))
    if kind == "static":
        x, y = float(u(-2.5, -1.2)), float(u(-0.8, 0.8))
        return PersonPath(((x, y, 0.0),), speed=speed, start_time=start_time, initial_yaw=0.0)
    if kind == "straight":
        x1, y1 = float(u(-2.0, -1.2)), -side * float(u(0.0, 0.6))
        wps = ((x0, y0, float(u(0.0, 2.0))), (x1, y1, 0.0))
    elif kind == "turning":
        xm, ym = float(u(-2.5, -1.5)), side * float(u(0.0, 0.5))
        x1, y1 = float(u(-2.2, -1.2)), -side * float(u(0.8, 1.6))
        wps = ((x0, y0, 0.0), (xm, ym, 0.0), (x1, y1, 0.0))
    elif kind == "stopping":
        xm, ym = float(u(-2.8, -2.0)), side * float(u(0.2, 0.8))
        x1, y1 = float(u(-2.0, -1.3)), -side * float(u(0.0, 0.5))
        wps = ((x0, y0, 0.0), (xm, ym, float(u(2.0, 5.0))), (x1, y1, 0.0))
    else:  # leave_and_return: walk out of view (behind a far corner), wait, come back
        xm, ym = float(u(-2.2, -1.5)), side * float(u(0.0, 0.5))
        xo, yo = float(u(-6.0, -5.0)), side * float(u(5.0, 6.0))
        x1, y1 = float(u(-2.0, -1.3)), -side * float(u(0.0, 0.5))
        wps = (
            (x0, y0, 0.0),
            (xm, ym, float(u(1.0, 2.0))),
            (xo, yo, float(u(3.0, 6.0))),
            (x1, y1, 0.0),
        )
    return PersonPath(wps, speed=speed, start_time=start_time)
