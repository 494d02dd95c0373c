"""The third-person camera of the mission video: MuJoCo's free camera following the robot.

:class:`FollowCamera` renders the world (:meth:`sim.world.World.render_free`, which never
touches the physics) every ``period`` s of SIMULATION time, when :meth:`FollowCamera.due`
says so. It looks at the base, ``lookat_height`` above the floor, from ``distance`` behind
and to the right of the robot (``azimuth_offset`` off its heading, where the right arm
works) and ``elevation`` above; the heading it follows is low-passed with time constant
``heading_tau`` so that a turn of the base swings the view smoothly:

.. math:: \\bar\\psi_{k+1} = \\bar\\psi_k + \\min(1, \\Delta t / \\tau)\\,
          \\mathrm{wrap}(\\psi_{k+1} - \\bar\\psi_k)

MuJoCo's free camera looks along (cos a cos e, sin a cos e, sin e) for azimuth a and
elevation e [deg], so a = heading looks the way the robot faces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.errors import ConfigError
from sim.world import FreeShot, World


@dataclass(frozen=True)
class FollowCameraConfig:
    """Size, rate and placement of the third-person view."""

    width: int = 480  # [px]
    height: int = 360  # [px]
    # [s] of sim time between frames: 5 per sim second. A frame costs ~30 ms of CPU at any
    # size up to 480x360 on Mesa's software renderer, so this rate keeps the video to about
    # a tenth of a run's wall time
    period: float = 0.2
    distance: float = 2.4  # [m] from the look-at point
    elevation: float = -22.0  # [deg] below the horizontal
    azimuth_offset: float = 40.0  # [deg] off the robot's heading (behind its right arm)
    lookat_height: float = 0.6  # [m] above the floor, at the base
    heading_tau: float = 1.0  # [s] low-pass time constant of the heading followed

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16 or self.width % 8 or self.height % 8:
            raise ConfigError(
                f"video size must be multiples of 8 px, >= 16, got {self.width}x{self.height}"
            )
        for name in ("period", "distance", "heading_tau"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ConfigError(f"video {name} must be > 0, got {value}")


class FollowCamera:
    """Frames of the free camera following the robot, on the sim clock."""

    def __init__(self, world: World, config: FollowCameraConfig | None = None) -> None:
        self.world = world
        self.config = config if config is not None else FollowCameraConfig()
        m = world.model
        self._qadr = [int(m.jnt_qposadr[m.joint(n).id]) for n in ("base_x", "base_y", "base_yaw")]
        self._heading: float | None = None  # [rad] low-passed
        self._t_heading = 0.0
        self._last: float | None = None  # [s] sim time of the last frame

    def due(self) -> bool:
        """True when ``period`` s of sim time have passed since the last frame (or none yet)."""
        return self._last is None or self.world.time - self._last >= self.config.period - 1e-9

    def shot(self) -> FreeShot:
        """The current state and view (:class:`sim.world.FreeShot`), to render here or in
        another process; the frame clock restarts now."""
        c, t = self.config, self.world.time
        x, y, yaw = (float(self.world.data.qpos[a]) for a in self._qadr)
        if self._heading is None:
            self._heading = yaw
        else:
            step = min(1.0, (t - self._t_heading) / c.heading_tau)
            self._heading += step * ((yaw - self._heading + math.pi) % (2 * math.pi) - math.pi)
        self._t_heading = self._last = t
        azimuth = math.degrees(self._heading) + c.azimuth_offset
        lookat = np.array([x, y, c.lookat_height])
        return self.world.free_shot(lookat, (c.distance, azimuth, c.elevation), c.width, c.height)

    def frame(self) -> np.ndarray:
        """(height, width, 3) RGB of the current state, rendered now; the frame clock
        restarts now."""
        return self.world.render_shot(self.shot())
