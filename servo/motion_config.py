"""Mission geometry and motions: the figures of OUR simulated scene, robot and grasp.

Every figure here comes from the MuJoCo world (``sim/assets``) or from the scripted top
grasp (``pepper_task/scripted.py``), not from the thesis; each says where. The servo laws'
configuration (:mod:`servo.config`) takes the desired poses and the raise posture from here
as its defaults; :class:`MotionsConfig` (the ``[motions]`` table of the configuration file)
holds the open-loop moves between the servo stages: lift, back-off, the step back before the
raise, the box search, and the hand-over postures.

Frames as in :mod:`core.frames`: ``cdMo`` desired box pose in the camera, ``oMhd`` desired
hand (roundel plate) pose in the box frame. Postures are ``((joint, angle [rad]), ...)``,
keyed by joint name. Offsets are (3,) [m] in the kinematic model's base axes (x forward,
z up).

Only the standard library and :mod:`core` are imported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from core.errors import require

#: A posture: ``((joint name, angle [rad]), ...)``; a table keyed by joint name in the TOML.
Posture = tuple[tuple[str, float], ...]


def check_posture(posture: Posture, key: str) -> None:
    """Joint names unique, angles finite (``ConfigError`` naming ``key`` otherwise)."""
    names = [n for n, _ in posture]
    require(len(names) == len(set(names)), key, f"repeated joints: {names}")
    require(all(math.isfinite(v) for _, v in posture), key, "angles must be finite")


def _check_offset(offset: tuple[float, float, float], key: str) -> None:
    require(all(math.isfinite(v) for v in offset), key, f"must be finite, got {list(offset)}")


# --------------------------------------------------------------------------------------------
# the grasp: where the base and the hand end up (desired poses of the servos)
# --------------------------------------------------------------------------------------------

#: OUR desired box pose in the bottom camera for the base servo (stage 2), row-major 4x4.
#: Derived from the simulated top grasp (pepper_task/scripted.py's ``top_grasp_pose`` and its
#: damped least-squares IK over base + arm, nominal world), seeded with the shoulder rolled
#: out (-0.3 rad) so the grasp posture ``GRASP_ARM_POSTURE`` keeps every arm joint >= 0.35 rad
#: from its limits (``grasp_configuration``'s default seed lands 0.07 rad from the
#: RShoulderRoll limit, where a base residual of 1 cm makes the grasp unreachable): box centre
#: at (0.283, -0.231) m in ``base_footprint``, box yaw -1.5 deg. This is ``cMo`` there with
#: the head at :data:`DEFAULT_HEAD_POSTURE`: the box centre images at pixel (187, 151) and
#: the hand plate at the grasp at (195, 114). (The thesis's own value, for its robot and box,
#: is :data:`servo.config.THESIS_CDMO`.)
SIM_CDMO: tuple[float, ...] = (
    -0.465202, -0.885205, 0.0, 0.048832,
    -0.568999, 0.299026, -0.766044, 0.037981,
    0.678106, -0.356365, -0.642788, 0.423896,
    0.0, 0.0, 0.0, 1.0,
)  # fmt: skip

#: Desired pose of the hand roundel plate in the box frame for the top grasp, row-major 4x4:
#: ``oMhd = oMg gMh`` with ``oMg`` the scripted top grasp (palm on the top face, hand along
#: the box x axis, gripper :attr:`GraspConfig.gripper_above_box_centre` = 2.7 cm above the box
#: centre; pepper_task/scripted.py) and ``gMh`` the plate on the back of the hand (1 cm behind
#: and 5.1 cm above ``r_gripper``; sim/assets/pepper.xml). The scripted grasp closes the hand
#: at this pose.
SIM_OMHD: tuple[float, ...] = (
    1.0, 0.0, 0.0, -0.010,
    0.0, 1.0, 0.0, 0.0,
    0.0, 0.0, 1.0, 0.078,
    0.0, 0.0, 0.0, 1.0,
)  # fmt: skip

#: Head held during the base and hand servo (HeadYaw turned 0.5 rad to the right, where the
#: box and the grasping hand are): with it both stay well inside the 320x240 image at the
#: grasp (thesis figure 7.2 keeps the head still while servoing).
DEFAULT_HEAD_POSTURE: Posture = (("HeadYaw", -0.5), ("HeadPitch", 0.0))

#: The raise posture (thesis figure 7.2, step 3) for OUR top grasp: with the base at
#: ``SIM_CDMO`` (nominal world) it puts the hand plate 0.4 cm behind, 2.8 cm beside and 5.4 cm
#: above its grasp pose ``SIM_OMHD`` (IK towards 3 cm behind / 7 cm above on servo.kinematics'
#: exact model; the 5-joint arm cannot match position and orientation at once), in view at
#: pixel (219, 75). From there the hand PBVS comes down onto the box from above.
DEFAULT_RAISE_POSTURE: Posture = (
    ("RShoulderPitch", 0.525),
    ("RShoulderRoll", -0.638),
    ("RElbowYaw", 0.677),
    ("RElbowRoll", 0.767),
    ("RWristYaw", -0.455),
)

#: Arm angles of the top grasp at the ``SIM_CDMO`` base placement (pepper_task/scripted.py
#: IK) [rad]. A reference figure (the table-clearance and grasp tests start from it); the
#: mission reaches the grasp by servoing and never commands it.
GRASP_ARM_POSTURE: Posture = (
    ("RShoulderPitch", 0.7485),
    ("RShoulderRoll", -0.3604),
    ("RElbowYaw", 1.1635),
    ("RElbowRoll", 0.6614),
    ("RWristYaw", -0.9926),
)


@dataclass(frozen=True)
class GraspConfig:
    """Geometry of the top grasp (sim/assets: the box and the hand)."""

    # [m] r_gripper above the box centre, palm on the top face (sim/assets geometry; the
    # figure in SIM_OMHD's z and in pepper_task/scripted.py's scripted grasp)
    gripper_above_box_centre: float = 0.027

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.gripper_above_box_centre),
            "gripper_above_box_centre",
            f"must be finite, got {self.gripper_above_box_centre}",
        )


# --------------------------------------------------------------------------------------------
# the open-loop moves between the servo stages
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PostureMoveConfig:
    """A minimum-jerk move to a fixed posture (``servo.ik.posture_move``)."""

    posture: Posture  # (joint, angle [rad])
    velocity_fraction: float  # peak speed as a share of each joint's vmax
    min_duration: float  # [s]

    def __post_init__(self) -> None:
        check_posture(self.posture, "posture")
        require(
            math.isfinite(self.velocity_fraction) and 0 < self.velocity_fraction <= 1,
            "velocity_fraction",
            f"must be in (0, 1], got {self.velocity_fraction}",
        )
        require(
            math.isfinite(self.min_duration) and self.min_duration > 0,
            "min_duration",
            f"must be > 0 s, got {self.min_duration}",
        )

    @property
    def posture_dict(self) -> dict[str, float]:
        """The target posture as a dict."""
        return dict(self.posture)


@dataclass(frozen=True)
class MotionsConfig:
    """The open-loop moves of the mission (all measured in the MuJoCo world, none thesis)."""

    # [m] gripper offset of the lift after closing (stage 5), base axes: 10 cm up, enough to
    # clear the table (robosuite's lift criterion asks 5 cm; pepper-task bench servo lifts 10)
    lift_offset: tuple[float, float, float] = (0.0, 0.0, 0.10)
    # [m] gripper offset of the back-off before a grasp retry: 3 cm back, 6 cm up, so the
    # open hand leaves the box and its roundels come back into the bottom camera's view
    back_off_offset: tuple[float, float, float] = (-0.03, 0.0, 0.06)
    # [m] step back before raising the arm (stage 3): at the base servo's goal the hanging
    # right hand is under the table top's edge (MuJoCo world, seeds 0-9: the direct raise
    # sweeps the wrist 13-17 cm under the table top); 0.3 m back, every raise path clears it.
    # 0 disables the step back.
    raise_clearance: float = 0.30
    # box search (stage 1): base turns in place, ((wz [rad/s], duration [s]), ...): 0.9 rad
    # left, 1.8 rad right, back to the start heading
    box_search: tuple[tuple[float, float], ...] = ((0.3, 3.0), (-0.3, 6.0), (0.3, 3.0))
    # stage 6: arm held out in front of the robot at chest height for the hand-over (box
    # kept upright)
    present: PostureMoveConfig = field(
        default_factory=lambda: PostureMoveConfig(
            (("RShoulderPitch", 0.25), ("RShoulderRoll", -0.15), ("RElbowRoll", 0.35)),
            velocity_fraction=0.2,
            min_duration=2.0,
        )
    )
    # stage 6: arm back at the side after the hand-over
    retract: PostureMoveConfig = field(
        default_factory=lambda: PostureMoveConfig(
            (
                ("RShoulderPitch", 1.5),
                ("RShoulderRoll", -0.15),
                ("RElbowYaw", 1.2),
                ("RElbowRoll", 0.5),
                ("RWristYaw", 0.0),
            ),
            velocity_fraction=0.3,
            min_duration=1.5,
        )
    )
    grasp: GraspConfig = field(default_factory=GraspConfig)

    def __post_init__(self) -> None:
        _check_offset(self.lift_offset, "lift_offset")
        _check_offset(self.back_off_offset, "back_off_offset")
        require(
            math.isfinite(self.raise_clearance) and self.raise_clearance >= 0,
            "raise_clearance",
            f"must be >= 0 m, got {self.raise_clearance}",
        )
        require(len(self.box_search) > 0, "box_search", "need at least one segment")
        require(
            all(math.isfinite(w) and math.isfinite(d) and d > 0 for w, d in self.box_search),
            "box_search",
            f"need finite (wz, duration > 0) segments, got {[list(s) for s in self.box_search]}",
        )
