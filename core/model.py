"""The kinematic model the servo laws are typed against.

``servo/kinematics.py`` implements it from Pepper's description with Pinocchio; the unit
tests use a small hand-built stand-in. The controller's model is deliberately *its own*
(it may be miscalibrated with respect to the simulator): that is the thesis's premise,
the poses come from vision and only the Jacobian comes from the model.

Frame names the servo uses (see :mod:`core.frames` for the letters):

========================= ===== ==============================================
``CameraBottom_optical``  c     bottom camera optical frame (z forward)
``r_hand_markers``        h     roundel plate on the back of the right hand
``r_wrist``               e     RWristYaw frame
``torso``                 t     torso
``base_footprint``        b     base on the floor (x forward, z up)
========================= ===== ==============================================
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

CAMERA_FRAME = "CameraBottom_optical"
HAND_FRAME = "r_hand_markers"
WRIST_FRAME = "r_wrist"
TORSO_FRAME = "torso"
BASE_FRAME = "base_footprint"

#: The right arm's five joints (thesis section 6.1, figure 6.3), shoulder to wrist.
ARM_JOINTS: tuple[str, ...] = (
    "RShoulderPitch",
    "RShoulderRoll",
    "RElbowYaw",
    "RElbowRoll",
    "RWristYaw",
)
#: The base's three velocity DOF: the twist (vx, vy, wz) of ``base_footprint`` in itself.
BASE_JOINTS: tuple[str, ...] = ("base_x", "base_y", "base_yaw")


def read_velocity_limits(mjcf_path: Path) -> dict[str, float]:
    """``vmax_<joint>`` custom numerics of the MJCF [rad/s or m/s] by joint name."""
    root = ET.parse(mjcf_path).getroot()
    out: dict[str, float] = {}
    for numeric in root.iter("numeric"):
        name = numeric.get("name", "")
        if name.startswith("vmax_"):
            out[name[len("vmax_") :]] = float(numeric.get("data", "nan").split()[0])
    return out


@runtime_checkable
class KinematicModel(Protocol):
    """What the servo needs from a robot model (Pinocchio-backed in production)."""

    joint_names: tuple[str, ...]  # every velocity DOF by name, incl. the base's

    def q_from(self, positions: Mapping[str, float]) -> np.ndarray:
        """Configuration vector (nq,) from named joint positions [rad, m]."""

    def frame_pose(self, frame: str, q: np.ndarray) -> np.ndarray:
        """(4, 4) pose of ``frame`` in the model's odometry/world frame."""

    def relative_pose(self, a: str, b: str, q: np.ndarray) -> np.ndarray:
        """(4, 4) ``aMb``: pose of frame ``b`` in frame ``a``."""

    def frame_jacobian(self, frame: str, q: np.ndarray, joints: Sequence[str]) -> np.ndarray:
        """(6, len(joints)) LOCAL Jacobian: twist (v, w) of ``frame`` expressed in ``frame``."""

    def limits(self, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lower, upper, vmax) per joint [rad or m, rad or m, rad/s or m/s]."""
