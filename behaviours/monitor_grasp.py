"""Leaf: verify by vision that the box moves with the hand (stages 5 and 6)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import check_contract, finite_pose, read, register, write
from behaviours.contracts import GraspMonitor
from core.errors import PepperTaskError


class MonitorGrasp(py_trees.behaviour.Behaviour):
    """Watch the grasp while the arm lifts or the robot walks; FAILURE when the box slips.

    The thesis has no tactile sensing ("the hand only has the ability to open and close"),
    so the grasp is verified by vision: the box must move with the hand, i.e. the
    relative pose hMo stays what it was when the hand closed (the wrapped
    :class:`~behaviours.contracts.GraspMonitor` does the comparison). ``initialise()``
    resets the monitor, so the first observation of an activation is the reference.

    A monitor, not a condition: it never returns SUCCESS. It sits in a parallel next to the
    motion (SuccessOnSelected on the motion) and next to the TrackBox / TrackHand leaves that
    refresh the poses. Status: RUNNING while holding, or while a pose is momentarily
    unavailable (the reference is kept); FAILURE when the monitor reports a slip or raises a
    :class:`PepperTaskError`. It commands nothing.

    Blackboard: READ ``/box/status``, ``/box/cMo``, ``/hand/status``, ``/hand/cMh``;
    WRITE ``/grasp/holding``, ``/grasp/reason``.
    """

    def __init__(self, name: str, monitor: GraspMonitor) -> None:
        super().__init__(name)
        self.monitor = monitor
        self.bb = register(
            self,
            read=(keys.BOX_STATUS, keys.BOX_CMO, keys.HAND_STATUS, keys.HAND_CMH),
            write=(keys.GRASP_HOLDING, keys.GRASP_REASON),
        )
        self.checks = 0  # pose pairs compared since initialise()

    def setup(self, **kwargs: object) -> None:
        """Check that the monitor fits :class:`~behaviours.contracts.GraspMonitor`."""
        check_contract(self.monitor, GraspMonitor, self.name)

    def initialise(self) -> None:
        """Forget the reference: the next pose pair becomes it."""
        self.monitor.reset()
        self.checks = 0

    def update(self) -> Status:
        """Compare the current box and hand poses with the reference."""
        cMo, cMh = read(self.bb, keys.BOX_CMO), read(self.bb, keys.HAND_CMH)
        box_ok = read(self.bb, keys.BOX_STATUS) == "tracking" and finite_pose(cMo)
        hand_ok = read(self.bb, keys.HAND_STATUS) == "tracking" and finite_pose(cMh)
        if not (box_ok and hand_ok):
            self.feedback_message = "waiting for box and hand poses"
            return Status.RUNNING
        try:
            check = self.monitor.check(cMo, cMh)
            holding, reason = bool(check.holding), str(check.reason)
        except PepperTaskError as exc:
            holding, reason = False, f"grasp monitor error: {exc}"
        self.checks += 1
        write(self.bb, {keys.GRASP_HOLDING: holding, keys.GRASP_REASON: reason})
        if holding:
            self.feedback_message = f"box moves with the hand ({self.checks} checks)"
            return Status.RUNNING
        self.feedback_message = f"grasp lost: {reason}"
        return Status.FAILURE
