"""The top grasp: the desired hand-plate pose in the box frame, from the model.

Frames (``aMb``, core/frames.py): o box, g ``r_gripper``, h hand roundel plate, hd desired
hand pose.
"""

from __future__ import annotations

import numpy as np

from core.frames import make_pose
from core.model import GRIPPER_FRAME, HAND_FRAME, KinematicModel
from servo.motion_config import GraspConfig


def top_grasp_oMhd(model: KinematicModel, grasp: GraspConfig | None = None) -> np.ndarray:
    """Desired hand-plate pose in the box frame for the top grasp, from the model.

    ``oMg`` puts ``r_gripper`` ``grasp.gripper_above_box_centre`` (2.7 cm) above the box
    centre, hand axes along the box's (x forward along the box's +x face normal, z up);
    ``gMh`` is the plate on the hand, rigid, from the model: ``oMhd = oMg gMh`` (on the exact
    model this is the configuration's ``servo.motion_config.SIM_OMHD`` to 0.1 mm).
    """
    above = (grasp or GraspConfig()).gripper_above_box_centre  # [m]
    oMg = make_pose(np.eye(3), [0.0, 0.0, above])
    gMh = model.relative_pose(GRIPPER_FRAME, HAND_FRAME, model.q_from({}))
    return oMg @ gMh
