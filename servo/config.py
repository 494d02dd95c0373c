"""Frozen configuration of the servo laws, with the thesis's values as defaults.

Every dataclass validates itself in ``__post_init__`` and raises
:class:`core.errors.ConfigError` with one clear line. :meth:`ServoConfig.from_mapping`
builds the whole tree from a plain mapping (a parsed TOML table), keyed by field name.

Units: gains in 1/s, velocities in rad/s (revolute joints) or m/s (base translation),
distances in m, angles in rad.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import ConfigError
from core.model import ARM_JOINTS, BASE_JOINTS


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise ConfigError(message)


def _finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


GAIN_SEMANTICS = ("monotone", "visp")


@dataclass(frozen=True)
class AdaptiveGainConfig:
    """Adaptive gain of eq. 3.5, ``lambda(x) = a exp(-b x) + c`` (ViSP ``vpAdaptiveGain``).

    ``a = gain_at_zero - gain_at_infinity``, ``c = gain_at_infinity`` and ``b`` from the slope
    at zero. ``semantics`` says what ``b`` is when ``a < 0`` (gain growing with the error,
    as every one of the thesis's settings has): ``"visp"`` keeps ViSP's ``b = slope / a``
    (negative, so the gain falls without bound and turns negative for large x);
    ``"monotone"`` (default) uses ``b = slope / |a|`` so the gain rises monotonically from
    ``gain_at_zero`` to ``gain_at_infinity`` with ``|lambda'(0)| = slope``. Both agree when
    ``a >= 0``. See :mod:`servo.gain`.

    Defaults: the final arm PBVS of thesis section 3.1 (lambda_0 0.02, lambda_inf 0.07,
    lambda'_0 3).
    """

    gain_at_zero: float = 0.02  # lambda_0 [1/s], thesis section 3.1
    gain_at_infinity: float = 0.07  # lambda_inf [1/s], thesis section 3.1
    slope_at_zero: float = 3.0  # lambda'_0 [1/s per unit of x], thesis section 3.1
    semantics: str = "monotone"

    def __post_init__(self) -> None:
        _require(
            _finite(self.gain_at_zero, self.gain_at_infinity, self.slope_at_zero),
            f"adaptive gain parameters must be finite: {self}",
        )
        _require(
            self.gain_at_zero >= 0 and self.gain_at_infinity >= 0,
            f"adaptive gain: gains must be >= 0, got lambda_0={self.gain_at_zero}, "
            f"lambda_inf={self.gain_at_infinity}",
        )
        _require(
            self.slope_at_zero >= 0,
            f"adaptive gain: slope_at_zero must be >= 0, got {self.slope_at_zero}",
        )
        _require(
            self.semantics in GAIN_SEMANTICS,
            f"adaptive gain: semantics must be one of {GAIN_SEMANTICS}, got {self.semantics!r}",
        )

    @classmethod
    def constant(cls, value: float) -> AdaptiveGainConfig:
        """A constant gain ``lambda(x) = value`` (ViSP ``initFromConstant``)."""
        return cls(gain_at_zero=value, gain_at_infinity=value, slope_at_zero=0.0)

    @classmethod
    def visp_default(cls) -> AdaptiveGainConfig:
        """ViSP's ``vpAdaptiveGain()``: lambda(0) 1.666, lambda(inf) 0.1666, slope 1.666."""
        return cls(gain_at_zero=1.666, gain_at_infinity=0.1666, slope_at_zero=1.666)


class ServoDofs(str, enum.Enum):
    """Which velocity DOF the hand servo drives (thesis chapter 7).

    ``ARM``: the five right-arm joints (section 7.1). ``ARM_BASE_YAW``: the arm plus the
    base's rotation about the vertical (section 7.2, the final system; the thesis says only
    "one base DOF". Yaw is chosen because the five-joint arm lacks an *orientation* DOF -- its
    wrist has one axis instead of three -- and the base rotation is the only base motion
    that rotates the hand; a base translation only duplicates what the shoulder and elbow
    already do; the thesis's 5-DOF failure is an orientation one, RWristYaw never converging,
    figure 7.9). ``ARM_BASE_X`` (arm plus forward motion) is offered for comparison.
    ``ARM_BASE``: the arm plus the whole planar base (vx, vy, wz).
    """

    ARM = "arm"
    ARM_BASE_YAW = "arm+base_yaw"
    ARM_BASE_X = "arm+base_x"
    ARM_BASE = "arm+base"

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names in the order of the servo's velocity vector."""
        if self is ServoDofs.ARM:
            return ARM_JOINTS
        if self is ServoDofs.ARM_BASE_YAW:
            return (*ARM_JOINTS, "base_yaw")
        if self is ServoDofs.ARM_BASE_X:
            return (*ARM_JOINTS, "base_x")
        return (*ARM_JOINTS, *BASE_JOINTS)


PROJECTORS = ("classical", "large")


@dataclass(frozen=True)
class DampingConfig:
    """Damped least squares near singularities (Nakamura; Maciejewski and Klein).

    ``rho^2 = (1 - (sigma_min / sigma_threshold)^2) max_damping^2`` when the smallest singular
    value ``sigma_min`` is below ``sigma_threshold``, else 0.
    """

    sigma_threshold: float = 0.03  # [task units per joint unit]; ~ 3 cm/rad for the arm
    max_damping: float = 0.05  # rho_max [same units]

    def __post_init__(self) -> None:
        _require(
            _finite(self.sigma_threshold, self.max_damping)
            and self.sigma_threshold >= 0
            and self.max_damping >= 0,
            f"damping parameters must be finite and >= 0: {self}",
        )


@dataclass(frozen=True)
class LargeProjectorConfig:
    """Switch of the large projection operator (Marey and Chaumette 2010, ViSP values).

    ``sig(||e||) = 1 / (1 + exp(-12 (||e|| - e0) / (e1 - e0) + 6))`` on ``[e0, e1]``, 0 below,
    1 above; ``P = sig P_||e|| + (1 - sig) (I - J+ J)``.
    """

    e0: float = 0.1  # ||e|| below which P is the classical projector [task units]
    e1: float = 0.7  # ||e|| above which P is the norm projector [task units]

    def __post_init__(self) -> None:
        _require(
            _finite(self.e0, self.e1) and 0 <= self.e0 < self.e1,
            f"large projector: need 0 <= e0 < e1, got e0={self.e0}, e1={self.e1}",
        )


@dataclass(frozen=True)
class JointLimitAvoidanceConfig:
    """Joint-limit avoidance secondary task (Marey and Chaumette 2010b, ViSP's defaults).

    A joint is left alone inside ``[qmin + rho D, qmax - rho D]`` (``D = qmax - qmin``); beyond
    that the avoidance fades in with a sigmoid and is fully on ``rho * rho1 * D`` further.
    ``lambda_tune`` makes the avoidance a bit stronger than the primary motion it cancels.
    ``hard_margin`` is the last resort: a joint is never commanded past ``limit - margin``.
    """

    enabled: bool = True
    rho: float = 0.1  # safe-zone margin, fraction of the range (ViSP default)
    rho1: float = 0.3  # activation width, fraction of rho * range (ViSP default)
    lambda_tune: float = 0.7  # ViSP default
    hard_margin: float = 0.005  # [rad or m]

    def __post_init__(self) -> None:
        _require(
            0.0 <= self.rho <= 0.5 and 0.0 < self.rho1 <= 1.0 and 0.0 <= self.lambda_tune <= 1.0,
            f"joint-limit avoidance: need rho in [0, 0.5], rho1 in (0, 1], lambda_tune in "
            f"[0, 1], got {self}",
        )
        _require(
            _finite(self.hard_margin) and self.hard_margin >= 0,
            f"joint-limit avoidance: hard_margin must be >= 0, got {self.hard_margin}",
        )


@dataclass(frozen=True)
class JointServoConfig:
    """The joint-space PBVS of eq. 2.13 for the hand (thesis sections 3.1, 7.1, 7.2)."""

    dofs: ServoDofs = ServoDofs.ARM_BASE_YAW  # the final 6-DOF system, thesis section 7.2
    gain: AdaptiveGainConfig = field(default_factory=AdaptiveGainConfig)  # thesis 3.1
    continuity: bool = True  # ViSP computeControlLaw(t): no velocity jump at the start
    mu: float = 4.0  # [1/s] decay of the continuity term (ViSP default)
    projector: str = "large"  # "classical" (I - J+ J) or "large" (Marey-Chaumette 2010)
    large_projector: LargeProjectorConfig = field(default_factory=LargeProjectorConfig)
    damping: DampingConfig = field(default_factory=DampingConfig)
    joint_limits: JointLimitAvoidanceConfig = field(default_factory=JointLimitAvoidanceConfig)
    velocity_fraction: float = 1.0  # share of each joint's vmax the servo may command
    dt: float = 0.05  # [s] control period: 20 Hz, thesis section 7.2

    def __post_init__(self) -> None:
        _require(isinstance(self.dofs, ServoDofs), f"dofs must be a ServoDofs, got {self.dofs!r}")
        _require(
            self.projector in PROJECTORS,
            f"projector must be one of {PROJECTORS}, got {self.projector!r}",
        )
        _require(_finite(self.mu) and self.mu > 0, f"mu must be > 0, got {self.mu}")
        _require(
            _finite(self.velocity_fraction) and 0 < self.velocity_fraction <= 1,
            f"velocity_fraction must be in (0, 1], got {self.velocity_fraction}",
        )
        _require(_finite(self.dt) and self.dt > 0, f"dt must be > 0, got {self.dt}")

    @property
    def joints(self) -> tuple[str, ...]:
        """The servoed joints, in the order of the velocity vector."""
        return self.dofs.joints


#: Thesis appendix A.2.3, ``cMdbox``: desired pose of the box in the camera for the base
#: servo (row-major 4x4; about 0.40 m in front of the camera).
THESIS_CDMO: tuple[float, ...] = (
    -0.8081692083, 0.5869575788, -0.04840796853, 0.041674,
    0.2710923161, 0.2977708672, -0.9153368051, -0.004123,
    -0.5228493922, -0.7528700494, -0.3997689355, 0.40209,
    0.0, 0.0, 0.0, 1.0,
)  # fmt: skip


#: OUR desired box pose in the bottom camera for the base servo (stage 2), row-major 4x4.
#: Derived from the simulated top grasp (pepper_task/scripted.py's ``top_grasp_pose`` and its
#: damped least-squares IK over base + arm, nominal world), seeded with the shoulder rolled
#: out (-0.3 rad) so the grasp posture ``GRASP_ARM_POSTURE`` keeps every arm joint >= 0.35 rad
#: from its limits (``grasp_configuration``'s default seed lands 0.07 rad from the
#: RShoulderRoll limit, where a base residual of 1 cm makes the grasp unreachable): box centre
#: at (0.283, -0.231) m in ``base_footprint``, box yaw -1.5 deg. This is ``cMo`` there with
#: the head at :data:`DEFAULT_HEAD_POSTURE`: the box centre images at pixel (187, 151) and
#: the hand plate at the grasp at (195, 114).
SIM_CDMO: tuple[float, ...] = (
    -0.465202, -0.885205, 0.0, 0.048832,
    -0.568999, 0.299026, -0.766044, 0.037981,
    0.678106, -0.356365, -0.642788, 0.423896,
    0.0, 0.0, 0.0, 1.0,
)  # fmt: skip

#: Desired pose of the hand roundel plate in the box frame for the top grasp, row-major 4x4:
#: ``oMhd = oMg gMh`` with ``oMg`` the scripted top grasp (palm on the top face, hand along
#: the box x axis, gripper 2.7 cm above the box centre; pepper_task/scripted.py) and ``gMh``
#: the plate
#: on the back of the hand (1 cm behind and 5.1 cm above ``r_gripper``; sim/assets/pepper.xml).
#: The scripted grasp closes the hand at this pose.
SIM_OMHD: tuple[float, ...] = (
    1.0, 0.0, 0.0, -0.010,
    0.0, 1.0, 0.0, 0.0,
    0.0, 0.0, 1.0, 0.078,
    0.0, 0.0, 0.0, 1.0,
)  # fmt: skip

#: Head held during the base and hand servo (HeadYaw turned 0.5 rad to the right, where the
#: box and the grasping hand are): with it both stay well inside the 320x240 image at the
#: grasp (thesis figure 7.2 keeps the head still while servoing).
DEFAULT_HEAD_POSTURE: tuple[tuple[str, float], ...] = (("HeadYaw", -0.5), ("HeadPitch", 0.0))

#: Arm angles of the top grasp at the ``SIM_CDMO`` base placement (pepper_task/scripted.py
#: IK) [rad].
GRASP_ARM_POSTURE: tuple[tuple[str, float], ...] = (
    ("RShoulderPitch", 0.7485),
    ("RShoulderRoll", -0.3604),
    ("RElbowYaw", 1.1635),
    ("RElbowRoll", 0.6614),
    ("RWristYaw", -0.9926),
)


#: Our hand gain (lambda_0, lambda_inf, lambda'_0) [1/s]: the gain FALLS from 1.2 near the goal
#: to 0.5 far from it (``x = ||J# e||_inf`` [rad]), so the large initial error does not
#: saturate the joints while the last millimetres decay at 1.2/s; measured by
#: ``pepper-task bench servo`` in the MuJoCo world (the thesis gains need 30+ s, table 7.1).
TUNED_HAND_GAIN = AdaptiveGainConfig(1.2, 0.5, 3.0)
#: Our base gain [1/s] (``pepper-task bench servo``); the thesis's (0.02, 0.03, 3) of
#: section 7.2 takes ~150 s from 0.5 m.
TUNED_BASE_GAIN = AdaptiveGainConfig(1.0, 0.5, 3.0)


def _pose_from_flat(values: tuple[float, ...], name: str) -> np.ndarray:
    M = np.asarray(values, dtype=float)
    _require(M.shape == (16,) and np.all(np.isfinite(M)), f"{name} must be 16 finite numbers")
    M = M.reshape(4, 4)
    _require(np.allclose(M[3], [0, 0, 0, 1]), f"{name}: last row must be 0 0 0 1")
    U, _, Vt = np.linalg.svd(M[:3, :3])
    R = U @ Vt
    _require(
        np.linalg.det(R) > 0 and np.allclose(R, M[:3, :3], atol=1e-6),
        f"{name}: rotation part is not a rotation",
    )
    M[:3, :3] = R  # re-orthonormalised: the thesis prints ten digits
    return M


@dataclass(frozen=True)
class BaseServoConfig:
    """Eye-in-hand PBVS of the base towards the box (thesis section 7.2, appendix A.2.3)."""

    gain: AdaptiveGainConfig = field(
        default_factory=lambda: AdaptiveGainConfig(0.02, 0.03, 3.0)  # thesis section 7.2
    )
    max_linear: float = 0.55  # [m/s] Pepper's base speed limit
    max_angular: float = 2.0  # [rad/s] Pepper's base yaw-rate limit
    continuity: bool = True
    mu: float = 4.0  # [1/s]
    damping: DampingConfig = field(default_factory=DampingConfig)
    # row-major 4x4: our robot/box (SIM_CDMO, from the simulated top grasp); the thesis's
    # own robot/box value of appendix A.2.3 is THESIS_CDMO
    cdMo: tuple[float, ...] = SIM_CDMO

    def __post_init__(self) -> None:
        _require(
            _finite(self.max_linear, self.max_angular)
            and self.max_linear > 0
            and self.max_angular > 0,
            f"base speed limits must be > 0, got {self.max_linear}, {self.max_angular}",
        )
        _require(_finite(self.mu) and self.mu > 0, f"mu must be > 0, got {self.mu}")
        _pose_from_flat(tuple(self.cdMo), "cdMo")

    @property
    def cdMo_matrix(self) -> np.ndarray:
        """(4, 4) desired box pose in the camera."""
        return _pose_from_flat(tuple(self.cdMo), "cdMo")


@dataclass(frozen=True)
class StopConfig:
    """Convergence thresholds on ||t|| and theta of the servo error (thesis table 7.1).

    Defaults: the lambda_inf = 0.07 row (4 mm, 3 deg). ``hold_ticks`` consecutive ticks
    must be inside before the servo is declared converged (noise robustness).
    """

    translation: float = 0.004  # [m], table 7.1
    rotation: float = math.radians(3.0)  # [rad], table 7.1
    hold_ticks: int = 1

    def __post_init__(self) -> None:
        _require(
            _finite(self.translation, self.rotation) and self.translation > 0 and self.rotation > 0,
            f"stop thresholds must be > 0, got {self.translation} m, {self.rotation} rad",
        )
        _require(self.hold_ticks >= 1, f"hold_ticks must be >= 1, got {self.hold_ticks}")


#: The raise posture (thesis figure 7.2, step 3) for OUR top grasp: with the base at
#: ``SIM_CDMO`` (nominal world) it puts the hand plate 0.4 cm behind, 2.8 cm beside and 5.4 cm
#: above its grasp pose ``SIM_OMHD`` (IK towards 3 cm behind / 7 cm above on servo.kinematics'
#: exact model; the 5-joint arm cannot match position and orientation at once), in view at
#: pixel (219, 75). From there the hand PBVS comes down onto the box from above.
DEFAULT_RAISE_POSTURE: tuple[tuple[str, float], ...] = (
    ("RShoulderPitch", 0.525),
    ("RShoulderRoll", -0.638),
    ("RElbowYaw", 0.677),
    ("RElbowRoll", 0.767),
    ("RWristYaw", -0.455),
)


@dataclass(frozen=True)
class ArmRaiseConfig:
    """Open-loop minimum-jerk move of the arm into the camera's view (figure 7.2, step 3)."""

    posture: tuple[tuple[str, float], ...] = DEFAULT_RAISE_POSTURE  # (joint, angle [rad])
    velocity_fraction: float = 0.3  # peak speed as a share of each joint's vmax
    min_duration: float = 1.5  # [s]
    kp: float = 1.0  # [1/s] tracking correction on the sampled position

    def __post_init__(self) -> None:
        names = [n for n, _ in self.posture]
        _require(len(names) == len(set(names)), f"posture has repeated joints: {names}")
        _require(all(_finite(v) for _, v in self.posture), "posture angles must be finite")
        _require(
            _finite(self.velocity_fraction) and 0 < self.velocity_fraction <= 1,
            f"velocity_fraction must be in (0, 1], got {self.velocity_fraction}",
        )
        _require(
            _finite(self.min_duration) and self.min_duration > 0,
            f"min_duration must be > 0, got {self.min_duration}",
        )
        _require(_finite(self.kp) and self.kp >= 0, f"kp must be >= 0, got {self.kp}")

    @property
    def posture_dict(self) -> dict[str, float]:
        """The target posture as a dict."""
        return dict(self.posture)


@dataclass(frozen=True)
class ServoConfig:
    """Everything the servo package is configured with."""

    hand: JointServoConfig = field(default_factory=JointServoConfig)
    hand_stop: StopConfig = field(default_factory=StopConfig)
    base: BaseServoConfig = field(default_factory=BaseServoConfig)
    base_stop: StopConfig = field(
        default_factory=lambda: StopConfig(translation=0.01, rotation=math.radians(2.0))
    )
    arm_raise: ArmRaiseConfig = field(default_factory=ArmRaiseConfig)
    # desired hand plate pose in the box frame, row-major 4x4 (SIM_OMHD: the top grasp)
    oMhd: tuple[float, ...] = SIM_OMHD
    # head joints held during the base and hand servo [rad]
    head_posture: tuple[tuple[str, float], ...] = DEFAULT_HEAD_POSTURE

    def __post_init__(self) -> None:
        _pose_from_flat(tuple(self.oMhd), "oMhd")
        names = [n for n, _ in self.head_posture]
        _require(len(names) == len(set(names)), f"head_posture has repeated joints: {names}")
        _require(all(_finite(v) for _, v in self.head_posture), "head angles must be finite")

    @property
    def oMhd_matrix(self) -> np.ndarray:
        """(4, 4) desired hand plate pose in the box frame."""
        return _pose_from_flat(tuple(self.oMhd), "oMhd")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> ServoConfig:
        """Build from a nested mapping (e.g. a TOML ``[servo]`` table); unknown keys are errors."""
        return _from_mapping(cls, data, "servo")


def _from_mapping(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{where}] must be a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"[{where}] unknown keys {unknown}; allowed: {sorted(fields)}")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        kwargs[name] = _convert(hints[name], value, f"{where}.{name}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"[{where}] {exc}") from exc


def _convert(tp: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return _from_mapping(tp, value, where)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError as exc:
            raise ConfigError(f"{where}: {value!r} is not one of {[m.value for m in tp]}") from exc
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, Mapping) and args and typing.get_origin(args[0]) is tuple:
            return tuple((str(k), float(v)) for k, v in value.items())  # posture table
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        inner = args[0] if args else Any
        return tuple(_convert(inner, v, where) for v in value)
    if origin in (typing.Union, types.UnionType):
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value
