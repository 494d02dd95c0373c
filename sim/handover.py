"""The simulated person takes the box: a physics hook that hands the box over.

The scene's person is a mocap body without arms that can grasp, so a handover is modelled:
once the robot's right hand is open (``RHand`` above ``open_above``, NAOqi 1 = open) while
the box is within ``reach`` [m] (horizontal distance from the person's vertical axis), above
``min_height`` [m], and was in the gripper just before (in contact with a geom of the right
hand within the last ``held_within`` [s]), the person holds it: from then on, before every
physics step, the box is put ``hold_offset`` (x forward, z up, in the person's frame p) in
front of the person, at rest. ``taken_at`` records the simulation time, ``taken_distance``
the box's distance from the person's axis when they took it; ``refused`` the first release
the person did not accept, and why. Evaluation reads ``taken`` (success = the box ends with
the person, not on the floor).

Used by ``pepper-task run``; controllers never see it (it is part of the simulated world).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.world import World


@dataclass(frozen=True)
class HandoverConfig:
    """When and where the simulated person takes the box."""

    # [m] from the person's axis. Our estimate: an adult's forward grip reach is ~0.6-0.7 m
    # from the shoulder (Pheasant and Haslegrave, Bodyspace, 3rd ed., forward grip reach:
    # 5th-percentile woman to 50th-percentile man, measured from the back, less ~0.1 m of
    # half chest depth), plus ~0.1 m of lean; the mission presents the box 0.45-0.55 m away
    # (robot 0.75 m from the person). Was 0.95 m (an arm outstretched plus a long lean).
    reach: float = 0.75
    min_height: float = 0.5  # [m] box centre above the floor
    open_above: float = 0.5  # RHand angle (1 open, 0 closed) above which the hand lets go
    held_within: float = 0.5  # [s] the box touched the hand this recently: it was in the gripper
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
        self._box_geom = int(m.geom("box").id)
        # per geom id: on the right hand; the table or the floor (a box resting on them is
        # not in the gripper)
        hand = _subtree_geoms(m, int(m.geom_bodyid[m.geom("r_palm").id]))
        support = _subtree_geoms(m, int(m.body("table").id))
        self._is_hand = [g in hand for g in range(m.ngeom)]
        self._is_support = [int(m.geom_bodyid[g]) == 0 or g in support for g in range(m.ngeom)]
        self.taken_at: float | None = None
        self.taken_distance: float | None = None  # [m] from the person's axis when taken
        self.held_at: float | None = None  # [s] last time the box touched the right hand
        self.refused: str | None = None  # why the first release in the open was not accepted
        self._was_open = True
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

    def box_in_hand(self) -> bool:
        """The box touches the right hand (palm, fingers, thumb) and not the table or floor.

        Called before every physics step, on the contact pairs as a Python list (~3 us for
        the few contacts of a step): numpy's per-call overhead on the (ncon, 2) array cost
        ~35 us a step, and a loop over ``data.contact[i]`` ~30 us (issue #17)."""
        d = self.world.data
        if d.ncon == 0:
            return False
        box, is_hand, is_support = self._box_geom, self._is_hand, self._is_support
        touches_hand = False
        for a, b in d.contact.geom.tolist():
            if a == box:
                other = b
            elif b == box:
                other = a
            else:
                continue
            if is_support[other]:
                return False
            touches_hand = touches_hand or is_hand[other]
        return touches_hand

    def _pre_step(self, world: World) -> None:
        d = world.data
        c = self.config
        if self.taken_at is None:
            if self.box_in_hand():
                self.held_at = world.time
            hand_open = float(d.qpos[self._hand_qadr]) > c.open_above
            opened, self._was_open = hand_open and not self._was_open, hand_open
            if not hand_open:
                return
            box_z = float(d.qpos[self._box_qadr + 2])
            dist = self.box_distance()
            held = self.held_at is not None and world.time - self.held_at <= c.held_within
            if held and box_z > c.min_height and dist <= c.reach:
                self.taken_at, self.taken_distance = world.time, dist
            else:
                if opened and held and self.refused is None and box_z > c.min_height:
                    self.refused = f"released {dist:.2f} m from the person (reach {c.reach} m)"
                return
        x, y, _ = world.person_pose()
        q = d.mocap_quat[world.person_mocap]
        yaw = 2.0 * math.atan2(float(q[3]), float(q[0]))
        fx, fz = c.hold_offset
        p = np.array([x + fx * math.cos(yaw), y + fx * math.sin(yaw), fz])
        world.set_box_pose(p, yaw)


def _subtree_geoms(m: mujoco.MjModel, root: int) -> frozenset[int]:
    """Ids of the geoms on body ``root`` and its descendants."""
    bodies = {root}
    for b in range(root + 1, m.nbody):  # MuJoCo orders bodies parents first
        if int(m.body_parentid[b]) in bodies:
            bodies.add(b)
    return frozenset(g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in bodies)
