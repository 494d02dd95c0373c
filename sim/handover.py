"""The simulated person takes the box: a physics hook that hands the box over.

The scene's person is a mocap body without arms that can grasp, so a handover is modelled:
once the robot's right hand is open (``RHand`` above ``open_above``, NAOqi 1 = open) while
the box is within ``reach`` [m] (horizontal distance from the person's vertical axis) and
above ``min_height`` [m], the person holds it: from then on, before every physics step, the
box is put ``hold_offset`` (x forward, z up, in the person's frame p) in front of the
person, at rest. ``taken_at`` records the simulation time. Evaluation reads ``taken``
(success = the box ends with the person, not on the floor).

Used by ``pepper-task run``; controllers never see it (it is part of the simulated world).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.world import World


@dataclass(frozen=True)
class HandoverConfig:
    """When and where the simulated person takes the box."""

    reach: float = 0.95  # [m] from the person's axis: arm outstretched plus a lean forward
    min_height: float = 0.5  # [m] box centre above the floor
    open_above: float = 0.5  # RHand angle (1 open, 0 closed) above which the hand lets go
    hold_offset: tuple[float, float] = (0.30, 1.0)  # (x [m] in front, z [m]) in the person frame


class PersonHandover:
    """Pre-step hook of the world: the person takes the box when it is released in reach."""

    def __init__(self, world: World, config: HandoverConfig | None = None) -> None:
        self.world = world
        self.config = config or HandoverConfig()
        m = world.model
        self._hand_qadr = int(m.jnt_qposadr[m.joint("RHand").id])
        self._box_qadr = int(m.jnt_qposadr[m.joint("box_free").id])
        self._box_vadr = int(m.jnt_dofadr[m.joint("box_free").id])
        self.taken_at: float | None = None
        world.add_pre_step(self._pre_step)

    @property
    def taken(self) -> bool:
        """True once the person holds the box."""
        return self.taken_at is not None

    def box_distance(self) -> float:
        """Horizontal distance [m] of the box centre from the person's axis."""
        d = self.world.data
        box = d.qpos[self._box_qadr : self._box_qadr + 3]
        person = d.mocap_pos[self.world.person_mocap]
        return float(math.hypot(box[0] - person[0], box[1] - person[1]))

    def _pre_step(self, world: World) -> None:
        d = world.data
        c = self.config
        if self.taken_at is None:
            box_z = float(d.qpos[self._box_qadr + 2])
            hand_open = float(d.qpos[self._hand_qadr]) > c.open_above
            if hand_open and box_z > c.min_height and self.box_distance() <= c.reach:
                self.taken_at = world.time
            else:
                return
        x, y, _ = world.person_pose()
        q = d.mocap_quat[world.person_mocap]
        yaw = 2.0 * math.atan2(float(q[3]), float(q[0]))
        fx, fz = c.hold_offset
        p = np.array([x + fx * math.cos(yaw), y + fx * math.sin(yaw), fz])
        world.set_box_pose(p, yaw)
