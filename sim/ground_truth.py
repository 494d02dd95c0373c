"""Evaluation-only access to the simulator's true poses.

Controllers and perception never get this object: they see the robot only through
:class:`core.robot.RobotInterface`. Tests, benchmarks and scripted helpers use
``GroundTruth(world)`` to measure errors against the truth.

Poses are (4, 4) arrays ``aMb`` (see :mod:`core.frames`): ``w`` world, ``b`` base_footprint,
``c`` CameraBottom optical frame (z forward, x right, y down), ``h`` the roundel plate on the
right hand, ``g`` the r_gripper site, ``o`` the box (centre, axes along its edges), ``p`` the
person (on the floor, x along the walking direction).
"""

from __future__ import annotations

import numpy as np

from core.errors import ConfigError
from core.frames import inv, make_pose
from sim.world import World

SITES = {
    "b": "base_footprint",
    "t": "torso",
    "c": "CameraBottom_optical",
    "c_top": "CameraTop_optical",
    "c_depth": "CameraDepth_optical",
    "e": "r_wrist",
    "g": "r_gripper",
    "h": "r_hand_markers",
}


class GroundTruth:
    """True poses of the simulated world (read-only; evaluation only)."""

    def __init__(self, world: World) -> None:
        self.world = world
        m = world.model
        self._site = {k: m.site(v).id for k, v in SITES.items()}
        self._box = m.body("box").id
        self._person = m.body("person").id

    def _site_pose(self, key: str) -> np.ndarray:
        d = self.world.data
        i = self._site[key]
        return make_pose(d.site_xmat[i].reshape(3, 3).copy(), d.site_xpos[i].copy())

    def site_pose(self, site: str) -> np.ndarray:
        """``wM<site>`` of any MJCF site by name."""
        try:
            i = self.world.model.site(site).id
        except KeyError:
            raise ConfigError(f"unknown site {site!r}") from None
        d = self.world.data
        return make_pose(d.site_xmat[i].reshape(3, 3).copy(), d.site_xpos[i].copy())

    def wM(self, frame: str) -> np.ndarray:
        """Pose in the world of a frame letter: b, t, c, c_top, c_depth, e, g, h, o, p."""
        d = self.world.data
        if frame == "o":
            return make_pose(d.xmat[self._box].reshape(3, 3).copy(), d.xpos[self._box].copy())
        if frame == "p":
            return make_pose(d.xmat[self._person].reshape(3, 3).copy(), d.xpos[self._person].copy())
        if frame not in self._site:
            raise ConfigError(f"unknown frame {frame!r}")
        return self._site_pose(frame)

    def relative(self, a: str, b: str) -> np.ndarray:
        """``aMb`` between two frame letters (e.g. ``relative("c", "h")`` is cMh)."""
        return inv(self.wM(a)) @ self.wM(b)

    @property
    def wMo(self) -> np.ndarray:
        """Box pose in the world."""
        return self.wM("o")

    @property
    def wMh(self) -> np.ndarray:
        """Hand (roundel plate) pose in the world."""
        return self.wM("h")

    @property
    def wMc(self) -> np.ndarray:
        """Bottom camera optical frame in the world."""
        return self.wM("c")

    @property
    def cMo(self) -> np.ndarray:
        """Box in the bottom camera frame."""
        return self.relative("c", "o")

    @property
    def cMh(self) -> np.ndarray:
        """Hand plate in the bottom camera frame."""
        return self.relative("c", "h")

    @property
    def bMp(self) -> np.ndarray:
        """Person in the base frame."""
        return self.relative("b", "p")

    def box_height_above_table(self) -> float:
        """Height [m] of the box's bottom face above the table top (0 when standing on it)."""
        from sim.world import BOX_HALF, TABLE_TOP_Z

        return float(self.wMo[2, 3] - BOX_HALF[2] - TABLE_TOP_Z)

    def box_velocity(self) -> np.ndarray:
        """(6,) box twist (v, w) in the world [m/s, rad/s]."""
        m, d = self.world.model, self.world.data
        adr = m.jnt_dofadr[m.joint("box_free").id]
        qv = d.qvel[adr : adr + 6]
        return np.concatenate([qv[:3], d.xmat[self._box].reshape(3, 3) @ qv[3:]])
