"""A world as unkind as Pepper: sensor, odometry and actuation models (issue #14).

:class:`RealismProfile` holds every figure, in two presets: ``"ideal"`` (exact data: what the
unit tests need) and ``"pepper"`` (the robot the thesis ran on). :class:`RealisticRobot`
applies it as a thin layer between the simulator and the controller: it wraps a
:class:`sim.robot.SimRobot` behind the same :class:`core.robot.RobotInterface`, so the
controller sees noisy images, noisy depth, drifting odometry and quantised encoders, and its
commands reach the joints through deadband, lag and backlash. The simulator (and
``sim.ground_truth``) stay the truth.

The models, and where they act:

- **RGB noise** (``camera_frame``): per pixel ``sigma^2 = read^2 + I / gain_e`` [DN^2]
  (shot noise: Poisson in electrons, ``gain_e`` electrons per DN; read noise: Gaussian).
- **Motion blur** (``camera_frame``): a line kernel along the image-plane motion of the
  camera during the exposure, ``(du, dv) = f (w_y, w_x) T_exp`` (rotation, MuJoCo camera
  axes) plus the translation across the view at a reference depth ``blur_depth_m``. A kernel
  rather than a rendered blur: rendering sub-frames multiplies Mesa's ~35 ms per frame, and
  the camera's own motion (head and base turns at up to 2 rad/s: up to 550 px/s) dominates;
  the scene's own motion (a walking person, ~1 m/s at 1.5 m: ~180 px/s) is not modelled.
- **Auto-exposure** (``camera_frame``): the camera scales the image by a gain that follows
  ``target / mean`` with a first-order lag ``ae_tau_s``: after a light change the image is
  too dark or too bright for a while; the exposure time grows with the gain (longer blur in
  the dark) up to ``ae_max_exposure_s``.
- **Frame drops, latency jitter** (``camera_frame``, ``depth_frame``): a new frame is lost
  with probability ``drop_prob`` (the previous one stays the newest) and arrives
  ``U(0, jitter_s)`` later than the world's fixed latency; the link runs every control
  period, whether or not the controller polls, and a poll gets the newest frame arrived.
- **Depth** (``depth_frame``): axial noise ``sigma_z(z) = a + b (z - 0.4)^2`` (Nguyen, Izadi
  and Lovell 2012, Kinect), disparity quantisation ``z = f b / (round(f b / z * n) / n)``,
  holes (0) where the depth jumps by more than ``edge_jump_m`` to a neighbour, and outside
  ``depth_range_m``.
- **Odometry** (``base_odometry``): the base's true motion, integrated with a seeded scale
  error on translation and rotation and a heading drift per metre (wheel slip).
- **Encoders** (``joint_positions``): Gaussian noise, then quantisation to ``2 pi / 4096``.
- **Actuation** (``set_joint_velocities``, ``set_base_velocity``, applied at ``advance``):
  deadband, first-order velocity lag, per-joint backlash, and a seeded scale error of the
  base twist.
- **Physics** (:func:`apply_physical_effects`, once per episode): the box's mass and
  friction and the hands' grip drawn from ranges, and a compliant right arm (lower servo
  stiffness: it sags under the box).

Every figure's source is named next to it; "estimate" says where it is ours.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.model import ARM_AND_HEAD_JOINTS
from core.robot import CameraFrame, DepthFrame, SentFrame, check_joint_names, sent_frame

PRESETS = ("ideal", "pepper")
RANGES = ("depth_range_m", "box_mass_kg", "box_friction", "grip_scale")  # (lo, hi) fields
ARM_AND_HEAD = ARM_AND_HEAD_JOINTS


@dataclass(frozen=True)
class RealismProfile:
    """Every figure of the realism models. ``ideal()``: all off; ``pepper()``: Pepper's."""

    name: str = "ideal"
    # --- RGB cameras (top and bottom, 320x240)
    read_noise_dn: float = 0.0  # [DN] Gaussian read noise, 8-bit
    shot_gain_e_per_dn: float = 0.0  # [e-/DN]; 0: no shot noise
    blur: bool = False  # motion blur over the exposure
    blur_depth_m: float = 1.0  # [m] reference depth of the translation blur
    exposure_s: float = 0.010  # [s] nominal exposure time at gain 1
    auto_exposure: bool = False
    ae_target: float = 0.0  # target mean brightness [DN]; 0: the first frame's mean
    ae_tau_s: float = 0.5  # [s] first-order lag of the exposure controller
    ae_max_gain: float = 4.0  # total gain limits of the exposure controller
    ae_min_gain: float = 0.25
    ae_max_exposure_s: float = 0.033  # [s] longest exposure (one frame at 30 fps)
    drop_prob: float = 0.0  # probability that a new colour or depth frame is lost
    jitter_s: float = 0.0  # [s] extra latency, uniform in [0, jitter_s]
    # --- depth camera
    depth_sigma_a_m: float = 0.0  # [m] sigma_z(z) = a + b (z - 0.4)^2
    depth_sigma_b_per_m: float = 0.0  # [1/m]
    depth_fb_px_m: float = 0.0  # [px m] focal x baseline of the disparity; 0: no quantisation
    depth_subpixel: int = 8  # disparity steps per pixel
    depth_edge_jump_m: float = 0.0  # [m] holes where a neighbour differs by more; 0: none
    depth_range_m: tuple[float, float] = (0.0, 100.0)  # [m] valid depth, 0 outside
    # --- odometry
    odom_scale_sigma: float = 0.0  # relative error of the translation (seeded per episode)
    odom_yaw_scale_sigma: float = 0.0  # relative error of the rotation
    odom_heading_drift_rad_per_m: float = 0.0  # [rad/m] heading drift per metre driven, sigma
    # --- encoders
    encoder_bits: int = 0  # 0: exact
    encoder_noise_rad: float = 0.0  # [rad] Gaussian, before quantisation
    # --- actuation
    deadband_rad_s: float = 0.0  # [rad/s] commands below this do not move the joint
    lag_tau_s: float = 0.0  # [s] first-order velocity lag
    backlash_rad: float = 0.0  # [rad] dead zone on a reversal (arm and head joints)
    base_scale_sigma: float = 0.0  # relative error of the executed base twist (seeded)
    # --- physics, drawn per episode (apply_physical_effects)
    box_mass_kg: tuple[float, float] = (0.06, 0.06)  # [kg] uniform range of the box's mass
    box_friction: tuple[float, float] = (1.2, 1.2)  # sliding friction of the box's surface
    grip_scale: tuple[float, float] = (1.0, 1.0)  # factor on the hands' force limit
    arm_stiffness_scale: float = 1.0  # factor on the arm joints' servo stiffness kp

    def __post_init__(self) -> None:
        if self.name not in PRESETS and not self.name.startswith("custom"):
            raise ConfigError(f"realism: unknown profile {self.name!r}; choose {PRESETS}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (v >= 0.0):
                raise ConfigError(f"realism.{f.name}: must be >= 0, got {v}")
        if not 0.0 <= self.drop_prob < 1.0:
            raise ConfigError(f"realism.drop_prob: must be in [0, 1), got {self.drop_prob}")
        lo, hi = self.depth_range_m
        if not 0.0 <= lo < hi:
            raise ConfigError(f"realism.depth_range_m: need 0 <= lo < hi, got {lo}, {hi}")
        for name in ("box_mass_kg", "box_friction", "grip_scale"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise ConfigError(f"realism.{name}: need 0 < lo <= hi, got {lo}, {hi}")
        if not 0.0 < self.arm_stiffness_scale <= 1.0:
            raise ConfigError("realism.arm_stiffness_scale: must be in (0, 1]")
        if not (self.ae_min_gain <= 1.0 <= self.ae_max_gain):
            raise ConfigError("realism: need ae_min_gain <= 1 <= ae_max_gain")
        if self.encoder_bits < 0 or self.depth_subpixel < 1:
            raise ConfigError("realism: encoder_bits >= 0 and depth_subpixel >= 1")

    @classmethod
    def ideal(cls) -> RealismProfile:
        """Exact data: every model off."""
        return cls(name="ideal")

    @classmethod
    def pepper(cls) -> RealismProfile:
        """Pepper 1.8's sensors and actuators (sources beside each figure)."""
        return cls(
            name="pepper",
            # OV5640 (Pepper's 2D cameras, Aldebaran documentation "Pepper - 2D cameras"):
            # 1.4 um pixels, full well ~4.5 ke- (estimate for this pixel size), so at 8 bits
            # ~18 e-/DN at unity gain; binned to 320x240 the read noise is ~2 DN (estimate)
            read_noise_dn=2.0,
            shot_gain_e_per_dn=18.0,
            blur=True,
            blur_depth_m=1.0,  # estimate: the table and the person are 0.5-1.5 m away
            exposure_s=0.010,  # estimate: indoor light, 10 ms at unity gain
            auto_exposure=True,
            ae_target=0.0,
            ae_tau_s=0.5,  # estimate: NAOqi's auto-exposure settles in ~1-2 s (3-4 tau)
            ae_max_gain=4.0,
            ae_min_gain=0.25,
            ae_max_exposure_s=0.033,
            drop_prob=0.02,  # estimate: NAOqi's video proxy over the robot's link
            jitter_s=0.02,  # estimate: 0-20 ms over the fixed 50/100 ms latency
            # ASUS Xtion (Pepper's 3D sensor): Kinect-class structured light; Nguyen, Izadi
            # and Lovell 2012 (3DIMPVT): sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 [m]
            depth_sigma_a_m=0.0012,
            depth_sigma_b_per_m=0.0019,
            # PrimeSense: f = 580 px at 640x480, baseline 7.5 cm, disparity in 1/8 px
            # (Khoshelham and Elberink 2012, Sensors 12(2))
            depth_fb_px_m=580.0 * 0.075,
            depth_subpixel=8,
            depth_edge_jump_m=0.10,  # estimate: no disparity match across a 10 cm step
            # Xtion specification 0.8-3.5 m; OpenNI returns depth from ~0.5 m (estimate), and
            # the hand-over needs the person at ~0.65 m
            depth_range_m=(0.5, 4.5),
            # wheel odometry on a carpet/tiles: 1-2 % scale, ~1 deg per metre (estimate; the
            # thesis: "the odometry of Pepper is not very accurate", chapter 3)
            odom_scale_sigma=0.02,
            odom_yaw_scale_sigma=0.02,
            odom_heading_drift_rad_per_m=math.radians(1.0),
            # Pepper's joints: 12-bit magnetic rotary encoders (MRE, Aldebaran "Pepper -
            # Joints" documentation: 4096 steps a turn); noise of half a step (estimate)
            encoder_bits=12,
            encoder_noise_rad=0.5 * 2.0 * math.pi / 4096,
            # estimates: NAOqi's joint controller ignores velocity set-points below ~0.01
            # rad/s, the joints lag ~50 ms, and the harmonic-free gear trains have ~0.3 deg of
            # backlash; the base executes its twist within ~3 %
            deadband_rad_s=0.01,
            lag_tau_s=0.05,
            backlash_rad=math.radians(0.3),
            base_scale_sigma=0.03,
            # physics per episode (estimates): a small cardboard box with contents, 40-200 g
            # (Pepper's payload is ~0.3 kg per arm; the grasp holds 0.25 kg at friction 0.5
            # and grip 0.5 in sim/, not 0.3 kg at 0.4/0.4); cardboard on the hand's rubber
            # 0.6-1.2; the hand motor's force 70-100 % of nominal (heating, spread); the arm
            # servo at a quarter of the MJCF's stiffness (kp 20 Nm/rad): a 0.2 kg box sags
            # the hand by ~14 mm, against ~3.5 mm with the MJCF's figure
            box_mass_kg=(0.04, 0.20),
            box_friction=(0.6, 1.2),
            grip_scale=(0.7, 1.0),
            arm_stiffness_scale=0.25,
        )

    @classmethod
    def named(cls, name: str, overrides: Mapping[str, Any] | None = None) -> RealismProfile:
        """A preset by name, with ``overrides`` (a ``[realism]`` table) applied."""
        if name not in PRESETS:
            raise ConfigError(f"world.realism: unknown profile {name!r}; choose {PRESETS}")
        base = cls.pepper() if name == "pepper" else cls.ideal()
        if not overrides:
            return base
        known = {f.name for f in dataclasses.fields(cls)} - {"name"}
        bad = set(overrides) - known
        if bad:
            raise ConfigError(f"realism: unknown key(s) {sorted(bad)}")
        values = dict(overrides)
        for key in RANGES:
            if key in values:
                values[key] = tuple(float(v) for v in values[key])
        return dataclasses.replace(base, **values)

    def to_dict(self) -> dict[str, Any]:
        """The parameters as JSON-able data (``report.json`` key ``realism``)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @property
    def is_ideal(self) -> bool:
        """True when no model changes anything."""
        return self == dataclasses.replace(RealismProfile.ideal(), name=self.name)


# ---------------------------------------------------------------------- pure image models


NORMAL_LEVELS = 1 << 16  # standard normal values of the noise table (one uint16 draw each)


@functools.cache
def _normal_table() -> np.ndarray:
    """(NORMAL_LEVELS,) float32 standard normal quantiles ``Phi^-1((i + 1/2) / N)``,
    rescaled to unit variance (the table's tails end at 4.3 sigma).

    A pixel's normal value is the table entry of a uniform 16-bit draw (inverse transform
    sampling, quantised to 1/65536 in probability): numpy's ``standard_normal`` took 5.6 ms
    for a 320x240 RGB frame on a 2-core machine, the draw and the lookup take 2.1 ms
    (issue #17)."""
    inv = statistics.NormalDist().inv_cdf
    half = np.array([inv((i + 0.5) / NORMAL_LEVELS) for i in range(NORMAL_LEVELS // 2)])
    # the upper half mirrors the lower: p and 1 - p are exact binary fractions, and
    # NormalDist's algorithm (Wichura's AS241) is odd in p - 1/2 to the bit
    z = np.concatenate([half, -half[::-1]])
    return (z / np.sqrt(np.mean(z * z))).astype(np.float32)


def uniform_uint16(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """``rng.integers(0, 2**16, shape, dtype=np.uint16)``, the same values twice as fast:
    a full-range 16-bit draw takes the bit generator's 64-bit outputs 16 bits at a time,
    low bits first, so it is their little-endian view (numpy's buffered draws; for a fresh
    generator, as each frame's is; tests/sim/test_sim_realism.py checks it on each call's shape
    kind). 1.27 -> 0.65 ms for a 320x240 RGB frame on this project's 2-core machine."""
    n = math.prod(shape)
    raw = rng.bit_generator.random_raw(-(-n // 4))  # uint64, four draws each
    return raw.view("<u2")[:n].reshape(shape)


def rgb_noise(image: np.ndarray, profile: RealismProfile, rng: np.random.Generator) -> np.ndarray:
    """Shot + read noise: ``sigma^2 = read^2 + I / gain_e`` [DN^2], rounded to uint8
    (normal values from :func:`_normal_table`)."""
    img = np.asarray(image, dtype=np.float32)  # read only: a float32 image is not copied
    read2 = np.float32(profile.read_noise_dn**2)
    # in place: sd = sqrt(I / gain + read^2), then I + z sd
    if profile.shot_gain_e_per_dn > 0:
        sd = img / np.float32(profile.shot_gain_e_per_dn)
        sd += read2
    else:
        sd = np.full(img.shape, read2, dtype=np.float32)
    np.sqrt(sd, out=sd)
    # every index is in the table: "wrap" skips the bounds check, not a value (issue #17)
    noisy = np.take(_normal_table(), uniform_uint16(rng, img.shape), mode="wrap")
    noisy *= sd
    noisy += img
    np.rint(noisy, out=noisy)
    np.clip(noisy, 0, 255, out=noisy)
    return noisy.astype(np.uint8)


def degrade_still(image: np.ndarray, profile: RealismProfile, seed: int, index: int) -> np.ndarray:
    """A still render (a bench frame, ``World.render_now``) through the profile's image
    models that need neither motion nor history: shot and read noise, seeded by ``index``
    (no blur, no exposure lag: the benches' frames have no camera motion of their own)."""
    if profile.read_noise_dn <= 0 and profile.shot_gain_e_per_dn <= 0:
        return image
    return rgb_noise(image, profile, np.random.default_rng([int(seed), 14, 5, int(index)]))


def line_kernel(du: float, dv: float) -> np.ndarray | None:
    """Normalised line kernel of a motion ``(du, dv)`` [px] over the exposure, or None."""
    length = math.hypot(du, dv)
    if length < 0.5:
        return None
    n = math.ceil(length) | 1  # odd size
    k = np.zeros((n, n), dtype=np.float32)
    c = n // 2
    steps = max(2 * n, 8)
    for s in np.linspace(-0.5, 0.5, steps):
        x, y = c + s * du, c + s * dv
        k[round(y), round(x)] += 1.0
    return k / k.sum()


def motion_blur(image: np.ndarray, du: float, dv: float) -> np.ndarray:
    """Blur ``image`` along the image-plane motion ``(du, dv)`` [px] of the exposure."""
    k = line_kernel(du, dv)
    if k is None:
        return image
    import cv2

    return cv2.filter2D(image, -1, k, borderType=cv2.BORDER_REPLICATE)


def depth_sigma(z: np.ndarray | float, profile: RealismProfile) -> np.ndarray | float:
    """Axial noise ``sigma_z(z) = a + b (z - 0.4)^2`` [m] (Nguyen et al. 2012)."""
    return profile.depth_sigma_a_m + profile.depth_sigma_b_per_m * (np.asarray(z) - 0.4) ** 2


def depth_model(depth: np.ndarray, profile: RealismProfile, rng: np.random.Generator) -> np.ndarray:
    """Noise, disparity quantisation, edge holes and range of a metric depth image [m]."""
    z = depth.astype(np.float64)
    valid = z > 0
    out = z.copy()
    if profile.depth_sigma_a_m > 0 or profile.depth_sigma_b_per_m > 0:
        out = out + rng.standard_normal(z.shape) * depth_sigma(z, profile)
    if profile.depth_fb_px_m > 0:
        fb, n = profile.depth_fb_px_m, profile.depth_subpixel
        disparity = np.where(out > 1e-6, fb / np.maximum(out, 1e-6), 0.0)
        dq = np.round(disparity * n) / n
        out = np.where(dq > 0, fb / np.maximum(dq, 1e-12), 0.0)
    if profile.depth_edge_jump_m > 0:
        jump = np.zeros(z.shape, dtype=bool)
        j = profile.depth_edge_jump_m
        dx = np.abs(np.diff(z, axis=1)) > j
        dy = np.abs(np.diff(z, axis=0)) > j
        jump[:, 1:] |= dx
        jump[:, :-1] |= dx
        jump[1:, :] |= dy
        jump[:-1, :] |= dy
        valid &= ~jump
    lo, hi = profile.depth_range_m
    valid &= (out >= lo) & (out <= hi)
    return np.where(valid, out, 0.0).astype(np.float32)


def quantise(q: np.ndarray, bits: int) -> np.ndarray:
    """Round angles to the encoder's ``2 pi / 2^bits`` step."""
    if bits <= 0:
        return q
    step = 2.0 * math.pi / (1 << bits)
    return np.round(q / step) * step


# ---------------------------------------------------------------------- actuation


@dataclass
class JointDrive:
    """Deadband, first-order lag and backlash of one joint's velocity drive.

    Per control period ``dt``: ``v_cmd`` below the deadband is 0; the motor velocity follows
    it with ``v_m += (v_cmd - v_m) (1 - exp(-dt / tau))``; the motor's travel ``v_m dt``
    first takes up the gear's slack ``s in [-b/2, b/2]`` and only the rest moves the joint:
    after a reversal the joint stands still while the motor crosses the dead zone ``b``.
    """

    deadband: float = 0.0  # [rad/s]
    tau: float = 0.0  # [s]
    backlash: float = 0.0  # [rad]
    motor_v: float = 0.0  # [rad/s]
    slack: float = 0.0  # [rad] in [-b/2, b/2]

    def step(self, v_cmd: float, dt: float) -> float:
        """Joint velocity [rad/s] over the next ``dt`` for the command ``v_cmd``."""
        v = 0.0 if abs(v_cmd) < self.deadband else v_cmd
        if self.tau > 0:
            self.motor_v += (v - self.motor_v) * (1.0 - math.exp(-dt / self.tau))
            if v == 0.0 and abs(self.motor_v) < 1e-4:
                self.motor_v = 0.0
        else:
            self.motor_v = v
        travel = self.motor_v * dt
        if self.backlash <= 0:
            return self.motor_v
        half = 0.5 * self.backlash
        new_slack = min(max(self.slack + travel, -half), half)
        moved = travel - (new_slack - self.slack)
        self.slack = new_slack
        return moved / dt

    def stop(self) -> None:
        """A stop is a stop: the motor halts at once (the slack stays where it is)."""
        self.motor_v = 0.0


# ---------------------------------------------------------------------- physics

ARM_PITCH_JOINTS = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
HANDS = ("RHand", "LHand")


def apply_physical_effects(world: Any, profile: RealismProfile, seed: int) -> dict[str, float]:
    """Draw this episode's physics from ``profile`` (seeded) and set them in the model:
    the box's mass (inertia scaled with it) and sliding friction, the hands' force limit
    and the right arm's servo stiffness (``kp``, and ``kv`` by its square root, so the
    joints keep their damping ratio). Returns what was drawn (``report.json``). The same
    ``seed`` gives the same draw; the model keeps it over resets.

    The arm's servo is a position loop ``tau = kp (q* - q) - kv dq``: a load torque
    ``tau_l`` leaves it ``tau_l / kp`` short, so the hand sags by ``J K^-1 J^T f`` under the
    box's weight ``f`` (``tests/sim/test_sim_realism.py`` measures it).
    """
    m = world.model
    rng = np.random.default_rng([int(seed), 14, 4])
    mass = float(rng.uniform(*profile.box_mass_kg))
    friction = float(rng.uniform(*profile.box_friction))
    grip = float(rng.uniform(*profile.grip_scale))
    box = m.body("box").id
    m.body_inertia[box] *= mass / float(m.body_mass[box])
    m.body_mass[box] = mass
    m.geom_friction[m.geom("box").id][0] = friction
    for name in HANDS:
        a = m.actuator(name).id
        base = _nominal(world, "forcerange", a, m.actuator_forcerange[a].copy())
        m.actuator_forcerange[a] = base * grip
    k = profile.arm_stiffness_scale
    for name in ARM_PITCH_JOINTS:
        a = m.actuator(name).id
        gain = _nominal(world, "gainprm", a, m.actuator_gainprm[a].copy())
        bias = _nominal(world, "biasprm", a, m.actuator_biasprm[a].copy())
        m.actuator_gainprm[a][0] = gain[0] * k
        m.actuator_biasprm[a][1] = bias[1] * k
        m.actuator_biasprm[a][2] = bias[2] * math.sqrt(k)
    import mujoco

    d = world.data
    state = (d.time, d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy())
    mujoco.mj_setConst(m, d)  # derived constants (invweight, M0) of the new masses
    d.time = state[0]
    d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = state[1:]  # mj_setConst works on qpos0
    mujoco.mj_forward(m, d)
    return {
        "box_mass_kg": round(mass, 4),
        "box_friction": round(friction, 4),
        "grip_scale": round(grip, 4),
        "arm_stiffness_scale": k,
    }


def _nominal(world: Any, field: str, index: int, value: np.ndarray) -> np.ndarray:
    """The model's value before any episode changed it (kept on the world, so a second call
    scales the nominal figure, not the last episode's)."""
    store = world.__dict__.setdefault("_realism_nominal", {})
    return store.setdefault((field, index), value)


# ---------------------------------------------------------------------- the wrapper


@dataclass
class _Stream:
    """Delivery state of one camera stream: what was delivered, what is still on the link."""

    delivered: Any = None  # the frame the controller sees as the newest (loaded)
    # (frame, arrival time [s]) on the link, not yet loaded
    pending: list[tuple[SentFrame, float]] = dataclasses.field(default_factory=list)
    last_inner_seq: int = -1


class RealisticRobot:
    """:class:`core.robot.RobotInterface` over a :class:`sim.robot.SimRobot`, with the
    realism models of ``profile`` (module docstring). Seeded: ``seed`` draws the episode's
    biases (odometry, base scale) and each frame's noise from its own stream."""

    def __init__(self, inner: Any, profile: RealismProfile, seed: int = 0) -> None:
        self.inner = inner
        self.world = inner.world
        self.profile = profile
        self.seed = int(seed)
        p = profile
        bias = np.random.default_rng([self.seed, 14, 0])
        self.odom_scale = 1.0 + p.odom_scale_sigma * float(bias.standard_normal())
        self.odom_yaw_scale = 1.0 + p.odom_yaw_scale_sigma * float(bias.standard_normal())
        self.odom_drift = p.odom_heading_drift_rad_per_m * float(bias.standard_normal())
        self.base_scale = 1.0 + p.base_scale_sigma * float(bias.standard_normal())
        self._rng = np.random.default_rng([self.seed, 14, 1])  # encoders, drops, jitter
        self._drives = {
            n: JointDrive(
                p.deadband_rad_s, p.lag_tau_s, p.backlash_rad if n in ARM_AND_HEAD else 0.0
            )
            for n in inner.joint_names()
            if n not in ("RHand", "LHand")
        }
        self._cmd: dict[str, float] = dict.fromkeys(self._drives, 0.0)
        self._base_cmd = np.zeros(3)
        self._streams: dict[str, _Stream] = {}
        self._odom = np.asarray(inner.base_odometry(), dtype=float).copy()
        self._truth_prev = self._odom.copy()
        self._cam_R: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
        self._ae_gain: dict[str, float] = {}
        self._ae_target: dict[str, float] = {}
        self._ae_time: dict[str, float] = {}
        self._processed: dict[str, Any] = {}  # the newest delivered frame, processed
        self._readings: dict[str, float] = {}  # each joint's last encoder reading

    # ------------------------------------------------------------------ pass-through
    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self.inner.time

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        return self.inner.control_dt

    def joint_names(self) -> Sequence[str]:
        """Commandable joints."""
        return self.inner.joint_names()

    def joint_limits(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lower, upper, vmax) per joint (the robot description: exact)."""
        return self.inner.joint_limits(names)

    def camera_intrinsics(self, name: str = "CameraBottom") -> CameraIntrinsics:
        """Nominal intrinsics of a camera."""
        return self.inner.camera_intrinsics(name)

    def set_hand(self, closed: float) -> None:
        """Right hand (position-controlled: no velocity models)."""
        self.inner.set_hand(closed)

    def sonar_ranges(self) -> dict[str, float]:
        """Sonar readings [m] (the simulator's, already at Pepper's range limits)."""
        return dict(self.inner.sonar_ranges())

    def bumpers(self) -> dict[str, bool]:
        """Bumper states (the simulator's)."""
        return dict(self.inner.bumpers())

    def teleport(self, positions: Mapping[str, float]) -> None:
        """Set-up only: teleport, and restart the odometry from the new pose."""
        self.inner.teleport(positions)
        self._odom = np.asarray(self.inner.base_odometry(), dtype=float).copy()
        self._truth_prev = self._odom.copy()

    # ------------------------------------------------------------------ encoders
    def joint_positions(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Encoder readings [rad]: noise, then the 12-bit step."""
        q = np.asarray(self.inner.joint_positions(names), dtype=float)
        p = self.profile
        if p.encoder_noise_rad > 0:
            q = q + p.encoder_noise_rad * self._rng.standard_normal(q.shape)
        q = quantise(q, p.encoder_bits)
        self._readings.update(zip(self.inner.joint_names() if names is None else names, q))
        return q

    def observed_joint_positions(self) -> np.ndarray:
        """Every joint's last encoder reading (a joint never read: its quantised true angle),
        drawing no noise: for recordings, which must not change the mission
        (:func:`core.robot.observed_joint_positions`)."""
        names = self.inner.joint_names()
        truth = quantise(
            np.asarray(self.inner.joint_positions(), dtype=float), self.profile.encoder_bits
        )
        return np.array([self._readings.get(n, t) for n, t in zip(names, truth)])

    # ------------------------------------------------------------------ actuation
    def set_joint_velocities(self, velocities: Mapping[str, float]) -> None:
        """Command joint velocities [rad/s]; executed through the drives at ``advance``."""
        hands = {n: v for n, v in velocities.items() if n in ("RHand", "LHand")}
        rest = {n: v for n, v in velocities.items() if n not in hands}
        check_joint_names(list(rest), self._cmd)  # unknown names: the inner robot's error
        for name, v in rest.items():
            v = float(v)
            if not math.isfinite(v):
                raise ConfigError(f"velocity for {name!r} is not finite: {v}")
            vmax = float(self.inner.joint_limits([name])[2][0])
            self._cmd[name] = min(max(v, -vmax), vmax)
        if hands:
            self.inner.set_joint_velocities(hands)

    def set_base_velocity(self, vx: float, vy: float, wz: float) -> None:
        """Command the base twist; executed with the episode's scale error."""
        cmd = np.array([vx, vy, wz], dtype=float)
        if not np.all(np.isfinite(cmd)):
            raise ConfigError(f"base velocity is not finite: {cmd}")
        self._base_cmd = cmd
        self.inner.set_base_velocity(*(self.base_scale * cmd))

    def stop(self) -> None:
        """Zero every command and halt the drives' motors at once."""
        self._cmd = dict.fromkeys(self._cmd, 0.0)
        self._base_cmd = np.zeros(3)
        for d in self._drives.values():
            d.stop()
        self.inner.stop()

    def is_stopped(self) -> bool:
        """True when no joint or base velocity is being commanded."""
        return (
            not any(self._cmd.values()) and not np.any(self._base_cmd) and self.inner.is_stopped()
        )

    def commands(self) -> tuple[dict[str, float], np.ndarray]:
        """The commands the controller gave (joints by name, base twist), for logging."""
        joints, _ = self.inner.commands()
        joints.update(self._cmd)
        return joints, self._base_cmd.copy()

    def advance(self) -> None:
        """One control period: the drives turn the commands into joint velocities."""
        dt = self.control_dt
        applied = {n: d.step(self._cmd[n], dt) for n, d in self._drives.items()}
        self.inner.set_joint_velocities(applied)
        self.inner.advance()
        self._integrate_odometry()
        self._record_cameras()
        for name in self._streams:  # the link runs whether or not the controller polls
            self._on_link(name)

    # ------------------------------------------------------------------ odometry
    def _integrate_odometry(self) -> None:
        truth = np.asarray(self.inner.base_odometry(), dtype=float)
        d = truth - self._truth_prev
        self._truth_prev = truth.copy()
        yaw0 = float(truth[2] - d[2])
        c, s = math.cos(yaw0), math.sin(yaw0)
        fwd, lat = c * d[0] + s * d[1], -s * d[0] + c * d[1]  # (2,) step in the base frame
        dist = math.hypot(fwd, lat)
        dyaw = math.atan2(math.sin(d[2]), math.cos(d[2]))
        oyaw = float(self._odom[2])
        co, so = math.cos(oyaw), math.sin(oyaw)
        k = self.odom_scale
        self._odom += np.array(
            [k * (co * fwd - so * lat), k * (so * fwd + co * lat), self.odom_yaw_scale * dyaw]
        )
        self._odom[2] += self.odom_drift * dist

    def base_odometry(self) -> np.ndarray:
        """(x, y, yaw) in the odometry frame: the true motion integrated with slip errors."""
        return self._odom.copy()

    # ------------------------------------------------------------------ cameras
    def _record_cameras(self) -> None:
        if not self.profile.blur:
            return
        d, m = self.world.data, self.world.model
        t = self.time
        for name in ("CameraBottom", "CameraTop"):
            cid = m.camera(name).id
            R = d.cam_xmat[cid].reshape(3, 3).copy()
            pos = d.cam_xpos[cid].copy()
            prev = self._cam_R.get(name)
            self._cam_R[name] = (t, R, pos)
            if prev is not None:
                self._cam_R[name + ":prev"] = prev

    def camera_motion_px(self, name: str, exposure: float) -> tuple[float, float]:
        """Image-plane motion ``(du, dv)`` [px] of the camera over ``exposure`` [s], from its
        last control period's rotation and translation (MuJoCo camera axes: x right, y up)."""
        now, prev = self._cam_R.get(name), self._cam_R.get(name + ":prev")
        if now is None or prev is None or now[0] <= prev[0]:
            return 0.0, 0.0
        dt = now[0] - prev[0]
        dR = prev[1].T @ now[1]
        w = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * dt)
        v = prev[1].T @ (now[2] - prev[2]) / dt  # camera axes [m/s]
        intr = self.inner.camera_intrinsics(name)
        zref = self.profile.blur_depth_m
        du = intr.px * (w[1] - v[0] / zref) * exposure
        dv = intr.py * (w[0] + v[1] / zref) * exposure
        return float(du), float(dv)

    def _on_link(self, name: str) -> _Stream:
        """Put the camera's newest frame on the link, once: lost with ``drop_prob``, else
        arriving ``U(0, jitter_s)`` after the world's latency. Called every control period
        for the streams the controller uses, so frames flow whether or not it polls (a
        NAOqi video proxy keeps the newest frame: after a pause the next poll is fresh). A
        frame travels unrendered (:class:`core.robot.SentFrame`): only one a poll delivers is
        rendered, so a stream nobody reads (the bottom camera while the arm rises) costs no
        rendering; the draws are the same either way."""
        p = self.profile
        st = self._streams.setdefault(name, _Stream())
        frame = sent_frame(self.inner, name)  # rendered only if delivered (_deliver)
        if frame is not None and frame.seq != st.last_inner_seq:
            st.last_inner_seq = frame.seq
            if not (p.drop_prob > 0 and self._rng.random() < p.drop_prob):  # else: lost
                delay = p.jitter_s * float(self._rng.random()) if p.jitter_s > 0 else 0.0
                st.pending.append((frame, self.time + delay))
        return st

    def _deliver(self, name: str) -> Any:
        """The newest frame that has arrived over the link by now (older ones still on the
        link are dropped: they would arrive out of date). A frame on the link is never
        displaced by a newer one that has not arrived yet: replacing it starved the stream
        whenever each poll saw a new frame (issue #14: stage 6 got 2 depth frames in 31 s).
        """
        st = self._on_link(name)
        arrived = [i for i, (_, at) in enumerate(st.pending) if at <= self.time + 1e-9]
        if arrived:
            newest = max(arrived, key=lambda i: st.pending[i][0].seq)
            seq = st.pending[newest][0].seq
            if st.delivered is None or seq > st.delivered.seq:
                st.delivered = st.pending[newest][0].load()
            st.pending = [(f, at) for f, at in st.pending if f.seq > seq]
        return st.delivered

    def _expose(self, frame: CameraFrame) -> CameraFrame:
        """Auto-exposure, motion blur and noise of one new colour frame."""
        p = self.profile
        img = frame.image
        gain = 1.0
        if p.auto_exposure:
            mean = float(img.mean())
            target = self._ae_target.setdefault(frame.name, p.ae_target or mean)
            g = self._ae_gain.get(frame.name, 1.0)
            t_prev = self._ae_time.get(frame.name, frame.stamp)
            want = float(np.clip(target / max(mean, 1.0), p.ae_min_gain, p.ae_max_gain))
            a = 1.0 - math.exp(-max(frame.stamp - t_prev, 0.0) / p.ae_tau_s)
            g = g + (want - g) * a
            self._ae_gain[frame.name], self._ae_time[frame.name] = g, frame.stamp
            gain = g
        exposure = min(p.exposure_s * max(gain, 1.0), p.ae_max_exposure_s)
        out = img
        if gain != 1.0:
            out = img.astype(np.float32)
            out *= gain  # float32 x float32(gain), as img * gain
        if p.blur:
            du, dv = self.camera_motion_px(frame.name, exposure)
            out = motion_blur(np.asarray(out), du, dv)
        if p.read_noise_dn > 0 or p.shot_gain_e_per_dn > 0:
            cam = 0 if frame.name == "CameraBottom" else 1
            rng = np.random.default_rng([self.seed, 14, 2, cam, frame.seq])
            if out is img or out.dtype != np.float32:  # the frame's own pixels stay as sent
                out = np.clip(out, 0, 255)
            else:  # a new float32 array of this exposure's: clipped in place
                np.clip(out, 0, 255, out=out)
            out = rgb_noise(out, p, rng)
        else:
            out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
        return dataclasses.replace(frame, image=out)

    def camera_frame(self, name: str = "CameraBottom") -> CameraFrame | None:
        """Newest colour frame delivered over the link, exposed, blurred and noisy."""
        if name not in ("CameraBottom", "CameraTop"):
            return self.inner.camera_frame(name)  # the inner robot's error
        st = self._streams.get(name)
        before = None if st is None else st.delivered
        frame = self._deliver(name)
        if frame is None or frame is before:
            return None if frame is None else self._processed.get(name)
        out = self._expose(frame)
        self._processed[name] = out
        return out

    def observed_camera_frame(self, name: str = "CameraBottom") -> CameraFrame | None:
        """The newest colour frame the controller was given, or None, sampling nothing (no
        frame put on the link, no drop drawn, no exposure): for recordings, which must not
        change the mission (:func:`core.robot.observed_camera_frame`)."""
        return self._processed.get(name)

    def depth_frame(self) -> DepthFrame | None:
        """Newest depth frame delivered over the link, with the depth models applied."""
        st = self._streams.get("CameraDepth")
        before = None if st is None else st.delivered
        frame = self._deliver("CameraDepth")
        if frame is None or frame is before:
            return None if frame is None else self._processed.get("CameraDepth")
        rng = np.random.default_rng([self.seed, 14, 3, frame.seq])
        out = dataclasses.replace(frame, depth=depth_model(frame.depth, self.profile, rng))
        self._processed["CameraDepth"] = out
        return out

    def __getattr__(self, name: str) -> Any:
        """Anything else (simulation-only helpers such as ``sync_targets``): the inner robot."""
        return getattr(self.inner, name)
