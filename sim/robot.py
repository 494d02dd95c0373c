"""``SimRobot``: :class:`core.robot.RobotInterface` on the MuJoCo world.

Joints are commanded in velocity as ``pepper_control`` does (thesis chapter 6): each joint
has a stiff position actuator whose target integrates the commanded velocity every physics
step,

.. math:: q^*_{k+1} = \\mathrm{clip}(q^*_k + \\dot q_{cmd}\\, \\Delta t, q_{min}, q_{max}),

so in steady state the joint moves at exactly the commanded velocity (the actuator's
``kp (q^* - q) - kv \\dot q`` settles at a constant lag ``kv \\dot q / kp``). MuJoCo does
this: the actuators are ``intvelocity`` (``sim/assets/pepper.xml``; ctrl = the velocity,
activation = the target, clamped to the joint range, ``actearly`` so a step's force uses
:math:`q^*_{k+1}`); a command is written to ``ctrl`` once. Commands are clipped to the
joints' velocity limits (URDF figures, in the MJCF).

The base takes a twist (vx, vy, wz) in the base frame, clipped to 0.55 m/s (norm of vx, vy)
and 2.0 rad/s (qibullet's limits) and rate-limited by ``BaseConfig`` accelerations; the
planar joints' targets integrate the twist rotated into the world frame at the mid-step
target yaw. That rotation and the rate limit stay in Python, before each physics step, but
only while they change something: an idle base, or one driving straight at the commanded
twist, has a constant world-frame velocity in ``ctrl`` and costs nothing per step.

The hand: ``set_hand(closed)`` takes 0 open ... 1 closed and drives ``RHand`` (NAOqi
convention: 1 open, 0 closed) to ``1 - closed``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.model import COMMANDABLE_JOINTS, read_velocity_limits
from core.robot import CameraFrame, DepthFrame, SentFrame, check_joint_names
from sim.world import INTRINSICS, PEPPER_XML, World

COMMANDABLE: tuple[str, ...] = COMMANDABLE_JOINTS


# Safety sensors (pepper.xml; Aldebaran "Pepper - Sonars", NAOqi 2.5: 42 kHz, 0.03 m
# resolution, "0 - 5 m, closer than 0.3 will range as 0.3 m", 60 deg cone): each sonar is five
# rangefinder rays (0, +-8, +-20 deg); bumpers are touch sensors on the base's collision hull.
SONARS: dict[str, tuple[str, ...]] = {
    name: tuple(f"{site}{ray}" for ray in ("", "_l8", "_r8", "_l20", "_r20"))
    for name, site in (("front", "SonarFront"), ("back", "SonarBack"))
}
SONAR_RANGE_M: tuple[float, float] = (0.3, 5.0)  # [m] nearer reads 0.3, nothing reads 5.0
BUMPERS: dict[str, str] = {"front_left": "BumperFL", "front_right": "BumperFR", "back": "BumperB"}
BUMPER_FORCE_N = 1.0  # [N] contact force that presses a bumper (estimate: a micro-switch)


@dataclass(frozen=True)
class BaseConfig:
    """Limits of the omnidirectional base (qibullet's clip; accelerations are ours)."""

    max_linear: float = 0.55  # [m/s] norm of (vx, vy)
    max_angular: float = 2.0  # [rad/s]
    max_linear_acc: float = 1.0  # [m/s^2]
    max_angular_acc: float = 3.0  # [rad/s^2]

    def __post_init__(self) -> None:
        for name in ("max_linear", "max_angular", "max_linear_acc", "max_angular_acc"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"base {name} must be a positive number, got {v}")


class SimRobot:
    """The simulated Pepper as a controller sees it (no ground truth here)."""

    def __init__(self, world: World, base: BaseConfig | None = None) -> None:
        self.world = world
        self.base_config = base if base is not None else BaseConfig()
        m = world.model
        self._vmax = read_velocity_limits(PEPPER_XML)
        measurable = [m.joint(j).name for j in range(m.njnt) if m.jnt_type[j] == 3]  # hinges
        self._jid = {n: m.joint(n).id for n in measurable}
        self._qadr = {n: int(m.jnt_qposadr[j]) for n, j in self._jid.items()}
        self._act = {n: m.actuator(n).id for n in COMMANDABLE}
        self._actadr = {n: int(m.actuator_actadr[a]) for n, a in self._act.items()}
        self._range = {n: tuple(m.jnt_range[j]) for n, j in self._jid.items()}
        self._base_act = [m.actuator(n).id for n in ("base_x", "base_y", "base_yaw")]
        self._base_yaw_actadr = int(m.actuator_actadr[self._base_act[2]])
        self._base_qadr = [
            int(m.jnt_qposadr[m.joint(n).id]) for n in ("base_x", "base_y", "base_yaw")
        ]
        self._cmd = dict.fromkeys(COMMANDABLE, 0.0)  # [rad/s], as in ctrl
        self._base_cmd = np.zeros(3)  # commanded twist (vx, vy, wz), base frame
        # rate-limited twist being executed (vx, vy, wz) [m/s, m/s, rad/s], base frame
        self._base_twist = (0.0, 0.0, 0.0)
        self._base_ctrl_valid = False  # ctrl holds the world velocity of _base_twist
        self._dt = world.config.physics_dt
        self.sync_targets()
        world.add_pre_step(self._pre_step)

    # ------------------------------------------------------------------ physics hook
    def _pre_step(self, world: World) -> None:
        """Base only: rate-limit the twist, rotate it into the world frame at the mid-step
        target yaw, into the planar actuators' ctrl (their targets integrate it)."""
        cx, cy, cw = self._base_cmd_t
        vx, vy, wz = self._base_twist
        if self._base_ctrl_valid and wz == 0.0 and (vx, vy, wz) == (cx, cy, cw):
            return  # constant world-frame velocity: ctrl holds it
        dt, c = self._dt, self.base_config
        dx, dy = cx - vx, cy - vy
        n = math.sqrt(dx * dx + dy * dy)
        if n > c.max_linear_acc * dt:
            s = c.max_linear_acc * dt / n
            dx, dy = dx * s, dy * s
        dw = min(max(cw - wz, -c.max_angular_acc * dt), c.max_angular_acc * dt)
        vx, vy, wz = vx + dx, vy + dy, wz + dw
        self._base_twist = (vx, vy, wz)
        yaw = world.data.act[self._base_yaw_actadr] + 0.5 * wz * dt
        cos, sin = math.cos(yaw), math.sin(yaw)
        ctrl, (ax, ay, aw) = world.data.ctrl, self._base_act
        ctrl[ax] = cos * vx - sin * vy
        ctrl[ay] = sin * vx + cos * vy
        ctrl[aw] = wz
        self._base_ctrl_valid = True

    def sync_targets(self) -> None:
        """After the world was reset or teleported: no command, the base at rest."""
        ctrl = self.world.data.ctrl
        self._cmd = dict.fromkeys(COMMANDABLE, 0.0)
        for a in self._act.values():
            ctrl[a] = 0.0
        self._base_cmd = np.zeros(3)
        self._base_cmd_t = (0.0, 0.0, 0.0)
        self._base_twist = (0.0, 0.0, 0.0)
        for a in self._base_act:
            ctrl[a] = 0.0
        self._base_ctrl_valid = True

    # ------------------------------------------------------------------ RobotInterface
    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self.world.time

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        return self.world.config.control_dt

    def joint_names(self) -> Sequence[str]:
        """Commandable joints: head, both arms, both hands."""
        return COMMANDABLE

    def joint_positions(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Measured joint angles [rad]: any hinge (legs and fingers too); default: commandable."""
        names = COMMANDABLE if names is None else names
        check_joint_names(names, self._qadr)
        q = self.world.data.qpos
        return np.array([q[self._qadr[n]] for n in names])

    def joint_targets(self, names: Sequence[str] | None = None) -> np.ndarray:
        """The position targets [rad] of commandable joints (default: all of them), as the
        last physics step left them: the intvelocity actuators' activations (``data.ctrl``
        holds the commanded velocities). The next step moves each to
        ``clip(target + v dt, lo, hi)``, ``v`` the command in force."""
        names = COMMANDABLE if names is None else names
        check_joint_names(names, self._actadr)
        act = self.world.data.act
        return np.array([act[self._actadr[n]] for n in names])

    def joint_limits(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lower [rad], upper [rad], max velocity [rad/s]) per joint."""
        check_joint_names(names, self._qadr)
        lo = np.array([self._range[n][0] for n in names])
        hi = np.array([self._range[n][1] for n in names])
        vmax = np.array([self._vmax[n] for n in names])
        return lo, hi, vmax

    def set_joint_velocities(self, velocities: Mapping[str, float]) -> None:
        """Command joint velocities [rad/s], clipped to the limits; other joints keep theirs."""
        check_joint_names(list(velocities), self._cmd)
        for name, v in velocities.items():
            v = float(v)
            if not math.isfinite(v):
                raise ConfigError(f"velocity for {name!r} is not finite: {v}")
            vmax = self._vmax[name]
            self._cmd[name] = min(max(v, -vmax), vmax)
            self.world.data.ctrl[self._act[name]] = self._cmd[name]

    def set_base_velocity(self, vx: float, vy: float, wz: float) -> None:
        """Command the base twist in the base frame [m/s, m/s, rad/s], clipped, rate-limited."""
        cmd = np.array([vx, vy, wz], dtype=float)
        if not np.all(np.isfinite(cmd)):
            raise ConfigError(f"base velocity is not finite: {cmd}")
        c = self.base_config
        n = float(np.linalg.norm(cmd[:2]))
        if n > c.max_linear:
            cmd[:2] *= c.max_linear / n
        cmd[2] = float(np.clip(cmd[2], -c.max_angular, c.max_angular))
        self._base_cmd = cmd
        self._base_cmd_t = (float(cmd[0]), float(cmd[1]), float(cmd[2]))

    def base_odometry(self) -> np.ndarray:
        """(x [m], y [m], yaw [rad]) of the base in the odometry (= world) frame."""
        q = self.world.data.qpos
        return np.array([q[a] for a in self._base_qadr])

    def set_hand(self, closed: float) -> None:
        """Right hand: 0 open ... 1 closed (RHand = 1 - closed, NAOqi: 1 open)."""
        closed = float(closed)
        if not math.isfinite(closed):
            raise ConfigError(f"hand command is not finite: {closed}")
        self._cmd["RHand"] = 0.0
        self.world.data.ctrl[self._act["RHand"]] = 0.0
        self.world.data.act[self._actadr["RHand"]] = 1.0 - min(max(closed, 0.0), 1.0)

    def camera_frame(self, name: str = "CameraBottom") -> CameraFrame | None:
        """Newest colour frame that has arrived by now, or None."""
        if name not in ("CameraBottom", "CameraTop"):
            raise ConfigError(f"unknown colour camera {name!r}")
        sent = self.sent_frame(name)
        return None if sent is None else sent.load()  # type: ignore[return-value]

    def depth_frame(self) -> DepthFrame | None:
        """Newest depth frame that has arrived by now, or None."""
        sent = self.sent_frame("CameraDepth")
        return None if sent is None else sent.load()  # type: ignore[return-value]

    def sent_frame(self, name: str) -> SentFrame | None:
        """The newest frame of camera ``name`` that has arrived by now (``"CameraDepth"``:
        the depth camera), rendered only when it is loaded (:class:`core.robot.SentFrame`)."""
        if name not in ("CameraBottom", "CameraTop", "CameraDepth"):
            raise ConfigError(f"unknown camera {name!r}")
        got = self.world.available(name)
        if got is None:
            return None
        stamp, seq, image = got
        kind = DepthFrame if name == "CameraDepth" else CameraFrame
        load = functools.cache(lambda: kind(name, image(), stamp, INTRINSICS[name], seq))
        return SentFrame(name, stamp, seq, load)

    def camera_intrinsics(self, name: str = "CameraBottom") -> CameraIntrinsics:
        """Intrinsics of a camera."""
        try:
            return INTRINSICS[name]
        except KeyError:
            raise ConfigError(f"unknown camera {name!r}") from None

    def advance(self) -> None:
        """Let one control period pass."""
        self.world.step_control()

    def sonar_ranges(self) -> dict[str, float]:
        """Sonar readings [m] by name (``front``, ``back``): the nearest echo of each sonar's
        rays, in ``SONAR_RANGE_M`` (nearer than 0.3 m reads 0.3, no echo reads 5.0)."""
        m, data = self.world.model, self.world.sensor_data()
        lo, hi = SONAR_RANGE_M
        out = {}
        for name, rays in SONARS.items():
            hits = [float(data[m.sensor_adr[m.sensor(r).id]]) for r in rays]
            echo = [h for h in hits if h >= 0.0]
            out[name] = min(max(min(echo), lo), hi) if echo else hi
        return out

    def bumpers(self) -> dict[str, bool]:
        """Bumpers by name (``front_left``, ``front_right``, ``back``): pressed or not."""
        m, data = self.world.model, self.world.sensor_data()
        return {
            name: float(data[m.sensor_adr[m.sensor(s).id]]) > BUMPER_FORCE_N
            for name, s in BUMPERS.items()
        }

    def stop(self) -> None:
        """Zero every joint and base velocity command at once."""
        ctrl = self.world.data.ctrl
        for name in self._cmd:
            self._cmd[name] = 0.0
            ctrl[self._act[name]] = 0.0
        self._base_cmd = np.zeros(3)
        self._base_cmd_t = (0.0, 0.0, 0.0)

    def commands(self) -> tuple[dict[str, float], np.ndarray]:
        """The velocity commands in force: joints [rad/s] by name, base twist (3,) (vx, vy
        [m/s], wz [rad/s]) in the base frame, after clipping (a copy; for logging)."""
        return dict(self._cmd), self._base_cmd.copy()

    def is_stopped(self) -> bool:
        """True when no joint or base velocity is being commanded."""
        return not any(self._cmd.values()) and not np.any(self._base_cmd)

    # ------------------------------------------------------------------ simulation only
    def teleport(self, positions: Mapping[str, float]) -> None:
        """Set joints (incl. ``base_x``, ``base_y``, ``base_yaw``) at once; tests/set-up only."""
        import mujoco

        for name, value in positions.items():
            self.world.set_joint(name, float(value))
        mujoco.mj_forward(self.world.model, self.world.data)
        cmd, base_cmd = dict(self._cmd), self._base_cmd.copy()
        self.sync_targets()
        self.set_joint_velocities(cmd)  # already clipped: written as they were
        self._base_cmd, self._base_cmd_t = base_cmd, tuple(float(v) for v in base_cmd)
