"""The MuJoCo world: model, fixed-step physics, control period, cameras, seeded randomisation.

:class:`World` owns ``MjModel``/``MjData``. Physics advances in fixed steps of
``WorldConfig.physics_dt`` (2 ms); a control period (``control_dt``, 0.05 s = the thesis's
20 Hz loop) is a whole number of physics steps. Everything runs on simulation time and is
deterministic for a given :class:`WorldConfig` (seed included).

Cameras are simulated as a real robot's: each camera exposes at its own frame rate; the image
of an exposure at ``stamp`` becomes available ``latency`` seconds later. At an exposure the world
only records the scene state (joint positions, mocap poses); the image is rendered from that
record when somebody asks for it, so frames nobody reads cost nothing.

Randomisation (seeded, :class:`WorldConfig`): the box pose on the table, the robot's start pose
(by default 0.4-0.8 m from the box and up to 30 deg off facing it, issue #8), the light level (a
factor on the lights' diffuse colour) and the person's path.

Callers that import this module must have called
:func:`pepper_task.gl.configure_headless_gl` before ``mujoco`` is first imported (the CLI and
the tests do).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from sim.errors import SimError
from sim.hand_plate import HAND_MARKERS, apply_hand_markers
from sim.person import SCENARIOS, Pedestrian, PersonPath, YieldConfig, scripted_path
from sim.render_ahead import HOT_WINDOW, RenderAhead, RenderJob, render_ahead_allowed
from sim.renderer import SceneRenderer

ASSETS = Path(__file__).resolve().parent / "assets"
SCENE_XML = ASSETS / "scene.xml"
PEPPER_XML = ASSETS / "pepper.xml"
BOX_TEXTURE_PNG = ASSETS / "box_texture.png"

TABLE_TOP_Z = 0.70  # [m] height of the table top (scene.xml)
BOX_HALF = (0.0225, 0.0225, 0.05)  # [m] half sizes of the box (scene.xml)

# Camera intrinsics. CameraBottom/CameraTop: thesis appendix A.1 at 320x240 (both of Pepper's
# 2-D cameras are the same part). CameraDepth: 160x120, 142.5 px focal length (scene.xml).
DEPTH_INTRINSICS = CameraIntrinsics(px=142.5, py=142.5, u0=79.5, v0=59.5, width=160, height=120)
INTRINSICS: dict[str, CameraIntrinsics] = {
    "CameraBottom": CameraIntrinsics(),
    "CameraTop": CameraIntrinsics(),
    "CameraDepth": DEPTH_INTRINSICS,
}


ROBOT_PLACEMENTS = ("relative", "absolute")


@dataclass(frozen=True)
class CameraConfig:
    """Timing of one simulated camera."""

    fps: float = 15.0  # [Hz] exposures per second (Pepper's loop in the thesis ran ~10 Hz)
    latency: float = 0.05  # [s] from exposure until the image is available

    def __post_init__(self) -> None:
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise ConfigError(f"camera fps must be > 0, got {self.fps}")
        if not (self.latency >= 0 and math.isfinite(self.latency)):
            raise ConfigError(f"camera latency must be >= 0, got {self.latency}")


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines one simulated episode. Same config, same episode."""

    seed: int = 0
    physics_dt: float = 0.002  # [s] fixed physics step
    control_dt: float = 0.05  # [s] control period: the thesis's 20 Hz loop
    randomize: bool = True  # False: the nominal box/robot/light/person below
    # box centre on the table, relative to the table centre [m]; yaw [rad]. The table's near
    # edge is at x -0.40: the box stands 5-9 cm in from it (issue #8: position and yaw on the
    # table). With these ranges the base, where it grasps (servo.motion_config.SIM_CDMO), keeps
    # clear of the table legs and the left arm of the table (tests/sim/test_sim_table_clearance.py).
    box_x_range: tuple[float, float] = (-0.35, -0.31)
    box_y_range: tuple[float, float] = (-0.25, 0.10)
    box_yaw_range: tuple[float, float] = (-0.5, 0.5)
    box_nominal: tuple[float, float, float] = (-0.33, -0.10, 0.0)  # (x, y, yaw) without randomize
    # robot start pose. Default (issue #8): relative to the box, ``robot_distance_range`` [m]
    # from the box centre, standing at ``robot_bearing_range`` [rad] around it (0: straight in
    # front of the table, on the -x side), heading ``robot_heading_range`` [rad] off the line
    # of sight to the box (0: facing it). ``robot_placement = "absolute"`` uses the world-frame
    # ranges ``robot_x_range``, ``robot_y_range``, ``robot_yaw_range`` instead.
    robot_placement: str = "relative"  # "relative" (to the box) or "absolute"
    robot_distance_range: tuple[float, float] = (0.4, 0.8)  # [m] issue #8
    robot_bearing_range: tuple[float, float] = (-0.35, 0.35)  # [rad] ours (+-20 deg)
    robot_heading_range: tuple[float, float] = (-math.radians(30.0), math.radians(30.0))  # #8
    # absolute start pose in the world (x [m], y [m], yaw [rad]); the table centre is at x 1.05
    robot_x_range: tuple[float, float] = (-0.20, 0.10)
    robot_y_range: tuple[float, float] = (-0.25, 0.25)
    robot_yaw_range: tuple[float, float] = (-0.25, 0.25)
    robot_nominal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    light_range: tuple[float, float] = (0.5, 1.5)  # factor on the lights' diffuse colour
    light_nominal: float = 1.0
    person: str = "random"  # one of sim.person.SCENARIOS, or "random"
    person_start_time: float = 0.0  # [s]
    person_yield: YieldConfig = field(default_factory=YieldConfig)  # gives way (sim.person)
    initial_joints: Mapping[str, float] = field(default_factory=dict)  # [rad] over the home key
    bottom_camera: CameraConfig = CameraConfig(fps=15.0, latency=0.05)
    top_camera: CameraConfig = CameraConfig(fps=15.0, latency=0.05)
    depth_camera: CameraConfig = CameraConfig(fps=10.0, latency=0.1)
    depth_range: tuple[float, float] = (0.4, 6.0)  # [m] valid depth; 0 outside
    box_texture: Path | None = None  # cube texture PNG (default: sim/assets/box_texture.png)
    hand_markers: str = "roundels"  # the hand plate's markers: sim.hand_plate.HAND_MARKERS
    # render the exposures of a camera that is being read on a worker thread as they are
    # exposed (sim.render_ahead: the same pixels, overlapped with the physics); False, or
    # PEPPER_TASK_RENDER_AHEAD=0 in the environment (the benchmarks' workers): on the first
    # read only
    render_ahead: bool = True

    def __post_init__(self) -> None:
        if not (self.physics_dt > 0 and self.control_dt >= self.physics_dt):
            raise ConfigError("need 0 < physics_dt <= control_dt")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError(
                f"control_dt {self.control_dt} must be a multiple of physics_dt {self.physics_dt}"
            )
        if self.person != "random" and self.person not in SCENARIOS:
            raise ConfigError(f"unknown person scenario {self.person!r}")
        for name in (
            "box_x_range",
            "box_y_range",
            "box_yaw_range",
            "robot_x_range",
            "robot_y_range",
            "robot_yaw_range",
            "robot_distance_range",
            "robot_bearing_range",
            "robot_heading_range",
            "light_range",
            "depth_range",
        ):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ConfigError(f"{name}: lower bound {lo} above upper bound {hi}")
        if self.light_range[0] <= 0 or self.light_nominal <= 0:
            raise ConfigError("light factors must be > 0")
        if self.robot_placement not in ROBOT_PLACEMENTS:
            raise ConfigError(
                f"robot_placement must be one of {ROBOT_PLACEMENTS}, got {self.robot_placement!r}"
            )
        if self.hand_markers not in HAND_MARKERS:
            raise ConfigError(
                f"hand_markers must be one of {HAND_MARKERS}, got {self.hand_markers!r}"
            )
        if self.robot_distance_range[0] <= 0:
            raise ConfigError(f"robot_distance_range must be > 0, got {self.robot_distance_range}")


@dataclass(frozen=True)
class EpisodeDraw:
    """What the seeded randomisation chose for this episode."""

    box_xyyaw: tuple[float, float, float]  # world box centre x, y [m], yaw [rad]
    robot_xyyaw: tuple[float, float, float]  # world base pose
    light: float
    person: PersonPath


@dataclass
class _Snapshot:
    stamp: float
    seq: int
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    light: float  # World.light_factor at the exposure
    image: np.ndarray | None = None
    ahead: Future | None = None  # its image being rendered by the render-ahead worker


class _CameraStream:
    """Exposure schedule and lazily rendered frames of one camera."""

    def __init__(self, name: str, config: CameraConfig, depth: bool) -> None:
        self.name = name
        self.config = config
        self.depth = depth
        self.period = 1.0 / config.fps
        self.next_seq = 0
        keep = math.ceil(config.latency * config.fps) + 2
        self.snapshots: deque[_Snapshot] = deque(maxlen=keep)
        self.last_read = -1  # seq of the newest frame read (-1: none yet)

    def clear(self) -> None:
        """Forget the snapshots (renders ahead not started yet are cancelled)."""
        for snap in self.snapshots:
            if snap.ahead is not None:
                snap.ahead.cancel()
        self.snapshots.clear()
        self.last_read = -1

    def next_stamp(self) -> float:
        return self.next_seq * self.period


def _velocity_servos(model: mujoco.MjModel) -> None:
    """``actearly`` on the velocity-commanded joints' ``intvelocity`` actuators
    (sim/assets/pepper.xml; the MJCF element has no such attribute): a step's force uses the
    target integrated in that step, :math:`q^*_{k+1} = \\mathrm{clip}(q^*_k + \\dot q_{cmd}
    \\Delta t)`, as the integration in Python before each step did."""
    for i in range(model.nu):
        if model.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_INTEGRATOR:
            model.actuator_actearly[i] = 1


_SENSORS_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)
_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_NONE = int(mujoco.mjtGeom.mjGEOM_NONE)
_SKYBOX = int(mujoco.mjtRndFlag.mjRND_SKYBOX)
CULL_MARGIN = 1e-3  # [m] added to the bounding spheres (float32 scene positions, tessellation)
SKY_HIDDEN_WITHIN = 20.0  # [m] the view is all floor when each corner ray hits it nearer


def _cull_out_of_view(
    scene: mujoco.MjvScene,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    floor: int | None,
    aspect: float,
) -> None:
    """Drop from an updated ``scene`` what its camera cannot see in a viewport of ``aspect``
    (width / height); every pixel stays as it was.

    A geom whose bounding sphere (``geom_rbound`` + :data:`CULL_MARGIN` around ``geom_xpos``)
    lies wholly outside the view frustum is given type ``mjGEOM_NONE``, which ``mjr_render``
    skips: llvmpipe's cost is vertex work, and most of the robot's own body and the person
    behind it are out of view. The skybox is not drawn when the ``floor`` fills the view
    (:func:`_floor_fills_view`). Nothing is lit or shadowed across geoms (no shadow map, no
    reflection), so what is left renders as before (tests/sim/test_sim_cameras.py checks it
    pixel for pixel).
    """
    cam = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])  # the mono view
    if cam.orthographic:
        return
    pos, fwd, up = (np.array(v, dtype=float) for v in (cam.pos, cam.forward, cam.up))
    (fx, fy, fz), (ux, uy, uz) = fwd.tolist(), up.tolist()
    right = np.array([fy * uz - fz * uy, fz * ux - fx * uz, fx * uy - fy * ux])  # fwd x up
    near, far = float(cam.frustum_near), float(cam.frustum_far)
    bottom, top = float(cam.frustum_bottom), float(cam.frustum_top)
    # mjr_render takes the half width from the viewport's aspect when the camera has none
    # (the free camera): the wider of the two bounds the view either way
    half = max(float(cam.frustum_width), 0.5 * aspect * (top - bottom))
    left, rgt = cam.frustum_center - half, cam.frustum_center + half
    geoms = scene.geoms[: scene.ngeom]
    slots, ids = [], []
    for i, g in enumerate(geoms):
        if g.objtype == _GEOM and g.type != _PLANE:
            slots.append(i)
            ids.append(g.objid)
    # the frustum's six planes: inward unit normals (columns, world frame) and offsets [m]
    normals = np.array(
        [
            fwd,
            -fwd,
            (near * right - left * fwd) / math.hypot(near, left),
            (rgt * fwd - near * right) / math.hypot(near, rgt),
            (near * up - bottom * fwd) / math.hypot(near, bottom),
            (top * fwd - near * up) / math.hypot(near, top),
        ]
    ).T
    offsets = np.array([near, -far, 0.0, 0.0, 0.0, 0.0])
    c = data.geom_xpos[ids] - pos  # (n, 3) geom centres from the camera [m]
    r = model.geom_rbound[ids] + CULL_MARGIN
    # seen: the bounding sphere reaches inside every plane (signed distance > -r)
    seen = (c @ normals - offsets > -r[:, None]).all(axis=1)
    for k in np.flatnonzero(~seen).tolist():
        geoms[slots[k]].type = _NONE
    corners = [fwd * near + right * u + up * v for u in (left, rgt) for v in (bottom, top)]
    hidden = floor is not None and _floor_fills_view(
        pos, corners, near, data.geom_xpos[floor], model.geom_size[floor, :2]
    )
    scene.flags[_SKYBOX] = not hidden


def _floor_fills_view(
    pos: np.ndarray, corners: list[np.ndarray], near: float, centre: np.ndarray, half: np.ndarray
) -> bool:
    """True when every corner ray ``pos + s * corner`` of the frustum (``corners`` at the
    near plane, distance ``near`` along the view) hits the floor plane z = ``centre[2]``
    within :data:`SKY_HIDDEN_WITHIN` [m] of the camera in depth, and inside the floor: within
    its half extents ``half`` (x, y) [m] of its ``centre``, or within SKY_HIDDEN_WITHIN
    horizontally of the camera for an infinite plane (``half`` <= 0, drawn ~42 m around the
    camera). Every ray between them then hits the floor inside the corners' quadrilateral (a
    central projection maps the frustum's section onto it), which the floor's rectangle
    contains (it is convex), well inside the far plane (40 m): the floor hides the whole sky.
    """
    height = pos[2] - centre[2]
    if height <= 0:
        return False
    infinite = bool(np.all(half <= 0))
    for ray in corners:
        if ray[2] >= 0:
            return False
        s = height / -ray[2]
        if s * near > SKY_HIDDEN_WITHIN:
            return False
        if infinite:
            if s * math.hypot(ray[0], ray[1]) > SKY_HIDDEN_WITHIN:
                return False
        elif (
            abs(pos[0] + s * ray[0] - centre[0]) > half[0]
            or abs(pos[1] + s * ray[1] - centre[1]) > half[1]
        ):
            return False
    return True


def render_exposure(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    renderer: SceneRenderer,
    job: RenderJob,
    option: mujoco.MjvOption,
    floor: int | None,
    depth_range: tuple[float, float],
) -> np.ndarray:
    """The image of one camera exposure, ``job``'s state put into ``data`` (kinematics
    only), seen by ``job.camera`` with ``model``'s lights and intrinsics as they are: colour
    (h, w, 3) uint8, or depth (h, w) float32 [m], 0 outside ``depth_range``. The world and
    its render-ahead worker (:mod:`sim.render_ahead`) both draw with it."""
    data.qpos[:] = job.qpos
    data.mocap_pos[:] = job.mocap_pos
    data.mocap_quat[:] = job.mocap_quat
    data.time = job.stamp
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    width, height, depth = job.size
    scene = renderer.update(job.size, data, job.camera, option)
    _cull_out_of_view(scene, model, data, floor, width / height)
    if not depth:
        return renderer.rgb(scene, width, height)
    img = renderer.depth(scene, width, height)
    lo, hi = depth_range
    img[(img < lo) | (img > hi) | ~np.isfinite(img)] = 0.0
    return img


def _opaque_floor(model: mujoco.MjModel, option: mujoco.MjvOption) -> int | None:
    """The id of the opaque, upward floor plane that ``option`` shows (it hides the skybox
    when it fills a view): infinite, or finite with its axes along the world's (the extent
    check of :func:`_floor_fills_view`); or None."""
    m = model
    try:
        g = m.geom("floor").id
    except KeyError:
        return None
    mat = m.geom_matid[g]
    alpha = m.mat_rgba[mat, 3] if mat >= 0 else m.geom_rgba[g, 3]
    frame = np.zeros(9)
    mujoco.mju_quat2Mat(frame, m.geom_quat[g])
    upward = m.geom_bodyid[g] == 0 and np.allclose(frame[[2, 5, 8]], [0.0, 0.0, 1.0])
    # infinite, or finite (a plane's size: half extents > 0): _floor_fills_view checks that a
    # view's corner rays all land on it
    half = m.geom_size[g, :2]
    aligned = np.allclose(frame, np.eye(3).ravel())
    plane = m.geom_type[g] == _PLANE and bool(np.all(half <= 0) or (np.all(half > 0) and aligned))
    shown = bool(option.geomgroup[m.geom_group[g]])
    return g if plane and alpha >= 1.0 and upward and shown else None


@dataclass(frozen=True)
class FreeShot:
    """One frame of MuJoCo's free camera, to render here or in another process: the state
    it shows (copied from the world) and the view."""

    time: float  # [s] sim time of the state
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    light_diffuse: np.ndarray  # the lights (World.set_light changes them)
    headlight: tuple[np.ndarray, np.ndarray]  # its (ambient, diffuse)
    lookat: np.ndarray  # (3,) [m]
    view: tuple[float, float, float]  # distance [m], azimuth [deg], elevation [deg]
    width: int  # [px]
    height: int  # [px]


def _pose_shot(model: mujoco.MjModel, data: mujoco.MjData, shot: FreeShot) -> mujoco.MjvCamera:
    """Put ``shot``'s state into ``data`` (kinematics only) and return its free camera."""
    data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = shot.qpos, shot.mocap_pos, shot.mocap_quat
    data.time = shot.time
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = shot.lookat
    cam.distance, cam.azimuth, cam.elevation = shot.view
    return cam


def view_scene_option() -> mujoco.MjvOption:
    """The third-person view's geom groups: the robot's (0-2) and its head shell (4)."""
    option = mujoco.MjvOption()
    option.geomgroup[4] = 1
    return option


class ShotRenderer:
    """Renders :class:`FreeShot`s of a world's model with a GL context of its own: in a
    process other than the world's (the mission video's worker), from a copy of the model
    (``MjModel`` pickles). The pixels are :meth:`World.render_free`'s
    (tests/sim/test_sim_video_camera.py compares them)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._data = mujoco.MjData(model)
        self._option = view_scene_option()
        self._floor = _opaque_floor(model, mujoco.MjvOption())
        self._renderer = SceneRenderer(model)

    def render(self, shot: FreeShot) -> np.ndarray:
        """(height, width, 3) uint8 RGB of ``shot``."""
        m = self.model
        m.light_diffuse[:] = shot.light_diffuse
        m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:] = shot.headlight
        cam = _pose_shot(m, self._data, shot)
        size = (shot.width, shot.height, False)
        scene = self._renderer.update(size, self._data, cam, self._option)
        _cull_out_of_view(scene, m, self._data, self._floor, shot.width / shot.height)
        return self._renderer.rgb(scene, shot.width, shot.height)

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        self._renderer.close()


class World:
    """MuJoCo model + data + fixed-step physics + cameras for one seeded episode."""

    def __init__(
        self,
        config: WorldConfig | None = None,
        spec_hook: Callable[[mujoco.MjSpec], None] | None = None,
    ) -> None:
        self.config = config if config is not None else WorldConfig()
        spec = mujoco.MjSpec.from_file(str(SCENE_XML))
        texture = self.config.box_texture or (
            BOX_TEXTURE_PNG if BOX_TEXTURE_PNG.is_file() else None
        )
        if texture is not None:
            if not Path(texture).is_file():
                raise ConfigError(f"box texture not found: {texture}")
            tex = spec.texture("box_tex")
            tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_NONE
            tex.file = str(Path(texture).resolve())
            tex.gridsize = [3, 4]
            tex.gridlayout = ".U..LFRB.D.."
            tex.width = 0
            tex.height = 0
            tex.mark = mujoco.mjtMark.mjMARK_NONE
        apply_hand_markers(spec, self.config.hand_markers)
        if spec_hook is not None:
            spec_hook(spec)
        try:
            self.model: mujoco.MjModel = spec.compile()
        except ValueError as exc:
            raise SimError(f"cannot compile the scene: {exc}") from exc
        self.spec = spec
        _velocity_servos(self.model)
        self.model.opt.timestep = self.config.physics_dt
        # the sensors are computed when read (sensor_data), not at every physics step
        self.model.opt.disableflags |= _SENSORS_OFF
        self.data = mujoco.MjData(self.model)
        self.substeps = round(self.config.control_dt / self.config.physics_dt)
        self._pre_step: list[Callable[[World], None]] = []
        self._render_data = mujoco.MjData(self.model)
        self._view_data: mujoco.MjData | None = None  # render_free's copy of the state
        self._renderer: SceneRenderer | None = None  # one GL context for every view
        self._ahead: RenderAhead | None = None  # the render-ahead worker (sim.render_ahead)
        self._ahead_on = self.config.render_ahead and render_ahead_allowed()
        self._light_diffuse0 = self.model.light_diffuse.copy()
        self._headlight0 = (
            self.model.vis.headlight.ambient.copy(),
            self.model.vis.headlight.diffuse.copy(),
        )
        self._robot_scene_option = mujoco.MjvOption()  # groups 0-2: no head shell, no sites
        self._view_scene_option = view_scene_option()  # the third-person view shows the head
        self.box_body = self.model.body("box").id
        self._floor = self._opaque_floor()
        self.person_mocap = int(self.model.body("person").mocapid[0])
        self._base_qadr = [
            int(self.model.jnt_qposadr[self.model.joint(n).id]) for n in ("base_x", "base_y")
        ]
        self._box_qadr = int(self.model.jnt_qposadr[self.model.joint("box_free").id])
        self._box_vadr = int(self.model.jnt_dofadr[self.model.joint("box_free").id])
        self.streams: dict[str, _CameraStream] = {
            "CameraBottom": _CameraStream("CameraBottom", self.config.bottom_camera, False),
            "CameraTop": _CameraStream("CameraTop", self.config.top_camera, False),
            "CameraDepth": _CameraStream("CameraDepth", self.config.depth_camera, True),
        }
        self.reset()

    # ------------------------------------------------------------------ episode
    def draw_episode(self) -> EpisodeDraw:
        """The seeded random choices of this episode (pure function of the config)."""
        c = self.config
        rng = np.random.default_rng(c.seed)
        u = rng.uniform
        table = self.model.body("table").pos
        if c.randomize:
            bx, by, byaw = u(*c.box_x_range), u(*c.box_y_range), u(*c.box_yaw_range)
            bx, by = float(table[0] + bx), float(table[1] + by)
            if c.robot_placement == "relative":
                dist, bearing = u(*c.robot_distance_range), u(*c.robot_bearing_range)
                heading = u(*c.robot_heading_range)
                rx, ry = bx - dist * math.cos(bearing), by - dist * math.sin(bearing)
                ryaw = bearing + heading  # the line of sight to the box is at yaw = bearing
            else:
                rx, ry, ryaw = u(*c.robot_x_range), u(*c.robot_y_range), u(*c.robot_yaw_range)
            light = u(*c.light_range)
        else:
            bx, by, byaw = c.box_nominal
            bx, by = float(table[0] + bx), float(table[1] + by)
            rx, ry, ryaw = c.robot_nominal
            light = c.light_nominal
        kind = c.person
        if kind == "random":
            kind = str(rng.choice([s for s in SCENARIOS if s != "absent"]))
        person_rng = np.random.default_rng([c.seed, 7])
        path = scripted_path(kind, person_rng, start_time=c.person_start_time)
        return EpisodeDraw(
            (bx, by, float(byaw)),
            (float(rx), float(ry), float(ryaw)),
            float(light),
            path,
        )

    def reset(self) -> None:
        """Back to t = 0: home posture, randomised box/robot/light/person, empty camera queues."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        self.episode = self.draw_episode()
        x, y, yaw = self.episode.robot_xyyaw
        for name, value in (("base_x", x), ("base_y", y), ("base_yaw", yaw)):
            self.set_joint(name, value)
        for name, value in self.config.initial_joints.items():
            self.set_joint(name, value)
        bx, by, byaw = self.episode.box_xyyaw
        self.set_box_pose(np.array([bx, by, TABLE_TOP_Z + BOX_HALF[2] + 1e-4]), byaw)
        self.set_light(self.episode.light)
        self.use_person_path(self.episode.person)
        for stream in self.streams.values():
            stream.clear()
            stream.next_seq = 0
        mujoco.mj_forward(m, d)
        self._expose_due()

    def set_joint(self, name: str, value: float) -> None:
        """Teleport a robot joint (and its actuator's position target) to ``value``.

        The target is the activation of a velocity-commanded (intvelocity) actuator, the
        ctrl of a position actuator (the legs).
        """
        try:
            jid = self.model.joint(name).id
        except KeyError:
            raise ConfigError(f"unknown joint {name!r}") from None
        self.data.qpos[self.model.jnt_qposadr[jid]] = value
        self.data.qvel[self.model.jnt_dofadr[jid]] = 0.0
        try:
            aid = self.model.actuator(name).id
        except KeyError:
            aid = None
        if aid is not None and self.model.actuator_actadr[aid] >= 0:
            self.data.act[self.model.actuator_actadr[aid]] = value
        elif aid is not None:
            self.data.ctrl[aid] = value
        # joints coupled to this one (the fingers of a hand) follow their polynomial
        m = self.model
        for e in range(m.neq):
            if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and m.eq_obj2id[e] == jid:
                c = m.eq_data[e, :5]
                j1 = m.eq_obj1id[e]
                self.data.qpos[m.jnt_qposadr[j1]] = sum(c[k] * value**k for k in range(5))
                self.data.qvel[m.jnt_dofadr[j1]] = 0.0

    def set_box_pose(self, p: np.ndarray, yaw: float) -> None:
        """Place the box centre at ``p`` (3,) [m] with its z axis up and the given yaw."""
        a = self._box_qadr
        self.data.qpos[a : a + 3] = p
        self.data.qpos[a + 3 : a + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        self.data.qvel[self._box_vadr : self._box_vadr + 6] = 0.0

    def set_light(self, factor: float) -> None:
        """Scale every light's diffuse colour (and the headlight) by ``factor``."""
        if not factor > 0:
            raise ConfigError(f"light factor must be > 0, got {factor}")
        self.light_factor = float(factor)
        m = self.model
        m.light_diffuse[:], (m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:]) = self._lights(
            factor
        )

    def _lights(self, factor: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """(the lights' diffuse colours, (headlight ambient, diffuse)) at light ``factor``."""
        amb, dif = self._headlight0
        return np.clip(self._light_diffuse0 * factor, 0.0, 1.0), (
            np.clip(amb * factor, 0.0, 1.0),
            np.clip(dif * factor, 0.0, 1.0),
        )

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def add_pre_step(self, callback: Callable[[World], None]) -> None:
        """Call ``callback(world)`` before every physics step (actuator targets, ...)."""
        self._pre_step.append(callback)

    def use_person_path(self, path: PersonPath) -> None:
        """Make ``path`` the person's plan from now on (a :class:`sim.person.Pedestrian`
        walking it, starting on it at the current time) and place the person."""
        self.person_path = path
        self.pedestrian = Pedestrian(path, self.config.person_yield)
        self.pedestrian.reset(self.time)
        self._person_placed: tuple[float, float, float] | None = None  # pose of the mocap body
        self._update_person()

    def person_pose(self) -> tuple[float, float, float]:
        """(x [m], y [m], yaw [rad]) of the person on the floor now (world frame)."""
        return self.pedestrian.pose()

    def _update_person(self) -> None:
        d, (ax, ay) = self.data, self._base_qadr
        q = d.qpos
        pose = self.pedestrian.advance(d.time, (q[ax], q[ay]))
        if pose == self._person_placed:
            return  # standing still: the mocap body is where it was
        x, y, yaw = self._person_placed = pose
        pos, quat = d.mocap_pos[self.person_mocap], d.mocap_quat[self.person_mocap]
        pos[0], pos[1], pos[2] = x, y, 0.0
        quat[0], quat[1], quat[2], quat[3] = math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)

    def step(self) -> None:
        """One physics step of ``physics_dt``; records camera exposures that fall due."""
        for callback in self._pre_step:
            callback(self)
        self._update_person()
        mujoco.mj_step(self.model, self.data)
        if not np.isfinite(self.data.qpos).all():
            raise SimError(f"physics diverged at t = {self.time:.3f} s")
        if self.data.time + 1e-9 >= self._next_exposure:
            self._expose_due()

    def step_control(self) -> None:
        """One control period: ``control_dt / physics_dt`` physics steps."""
        for _ in range(self.substeps):
            self.step()

    def sensor_data(self) -> np.ndarray:
        """``data.sensordata`` of the current state, computed now.

        The model's sensors (the sonars' rangefinder rays, the bumpers' touch sums) cost ~20 %
        of a physics step and are read at the control rate, so ``mjDSBL_SENSOR`` keeps
        ``mj_step`` from computing them; this runs MuJoCo's sensor stages on what the last
        step left (its kinematics, contacts and constraint forces), i.e. what the step itself
        would have computed (tests/sim/test_sim_safety_sensors.py checks it bit for bit)."""
        m, d = self.model, self.data
        m.opt.disableflags &= ~_SENSORS_OFF
        try:
            mujoco.mj_sensorPos(m, d)
            mujoco.mj_sensorVel(m, d)
            mujoco.mj_sensorAcc(m, d)
        finally:
            m.opt.disableflags |= _SENSORS_OFF
        return d.sensordata

    def warnings(self) -> dict[str, int]:
        """MuJoCo warning counters that are non-zero (e.g. contact buffer full, bad qacc)."""
        out = {}
        for i, w in enumerate(self.data.warning):
            if w.number:
                out[mujoco.mjtWarning(i).name] = int(w.number)
        return out

    # ------------------------------------------------------------------ cameras
    def _opaque_floor(self) -> int | None:
        return _opaque_floor(self.model, self._robot_scene_option)

    def _expose_due(self) -> None:
        """Record the exposures due by now; ``_next_exposure`` [s]: the first one still to come."""
        t = self.time + 1e-9
        for stream in self.streams.values():
            while stream.next_stamp() <= t:
                d = self.data
                snap = _Snapshot(
                    stream.next_stamp(),
                    stream.next_seq,
                    d.qpos.copy(),
                    d.mocap_pos.copy(),
                    d.mocap_quat.copy(),
                    self.light_factor,
                )
                if len(stream.snapshots) == stream.snapshots.maxlen:
                    old = stream.snapshots[0]  # dropped by the append
                    if old.ahead is not None:
                        old.ahead.cancel()
                stream.snapshots.append(snap)
                stream.next_seq += 1
                if (
                    self._ahead_on
                    and stream.last_read >= 0
                    and snap.seq - stream.last_read <= HOT_WINDOW
                ):
                    snap.ahead = self._render_ahead(stream, snap)
        self._next_exposure = min(stream.next_stamp() for stream in self.streams.values())

    def _render_worker(self) -> RenderAhead:
        """The render-ahead worker (made on first use)."""
        if self._ahead is None:
            option, floor, depth_range = mujoco.MjvOption(), self._floor, self.config.depth_range

            def draw(m: mujoco.MjModel, d: mujoco.MjData, r: object, job: RenderJob):
                return render_exposure(m, d, r, job, option, floor, depth_range)  # type: ignore[arg-type]

            self._ahead = RenderAhead(self.model, draw, SceneRenderer)
        return self._ahead

    def _render_ahead(self, stream: _CameraStream, snap: _Snapshot) -> Future | None:
        """Hand ``snap`` to the render-ahead worker; None if it failed."""
        return self._render_worker().submit(self._exposure_job(stream, snap))

    def _exposure_job(self, stream: _CameraStream, snap: _Snapshot) -> RenderJob:
        """What rendering ``snap`` needs: its state, its exposure's lights and the model's
        intrinsics and colours now (copies)."""
        intr = INTRINSICS[stream.name]
        light, head = self._lights(snap.light)
        m = self.model
        return RenderJob(
            camera=stream.name,
            size=(intr.width, intr.height, stream.depth),
            stamp=snap.stamp,
            qpos=snap.qpos,
            mocap_pos=snap.mocap_pos,
            mocap_quat=snap.mocap_quat,
            light_diffuse=light,
            headlight=head,
            cam_intrinsic=m.cam_intrinsic.copy(),
            geom_rgba=m.geom_rgba.copy(),
            mat_rgba=m.mat_rgba.copy(),
        )

    def _draw(
        self,
        data: mujoco.MjData,
        camera: str | mujoco.MjvCamera,
        size: tuple[int, int, bool],
        option: mujoco.MjvOption,
    ) -> np.ndarray:
        """A new image of ``data`` seen by ``camera``; ``size`` = (width, height, depth)
        names the view's scene too (views of one size share it, as they shared a
        ``mujoco.Renderer``): colour (h, w, 3) uint8, or depth (h, w) float32 [m]."""
        if self._renderer is None:
            self._renderer = SceneRenderer(self.model)
        width, height, depth = size
        scene = self._renderer.update(size, data, camera, option)
        _cull_out_of_view(scene, self.model, data, self._floor, width / height)
        if depth:
            return self._renderer.depth(scene, width, height)
        return self._renderer.rgb(scene, width, height)

    def _render_snapshot(self, stream: _CameraStream, snap: _Snapshot) -> np.ndarray:
        """The image of ``snap``: the scene and the light as they were at its exposure
        (rendering may come later: :meth:`available`)."""
        if snap.light != self.light_factor:
            now = self.light_factor
            self.set_light(snap.light)
            try:
                return self._render_scene(stream, snap)
            finally:
                self.set_light(now)
        return self._render_scene(stream, snap)

    def _render_scene(self, stream: _CameraStream, snap: _Snapshot) -> np.ndarray:
        if self._renderer is None:
            self._renderer = SceneRenderer(self.model)
            if self._ahead_on:  # its context too, now rather than mid-run (RenderAhead.start)
                self._render_worker().start()
        return render_exposure(
            self.model,
            self._render_data,
            self._renderer,
            self._exposure_job(stream, snap),
            self._robot_scene_option,
            self._floor,
            self.config.depth_range,
        )

    def latest(self, name: str) -> tuple[np.ndarray, float, int] | None:
        """(image, stamp, seq) of the newest frame of camera ``name`` available now, or None."""
        got = self.available(name)
        if got is None:
            return None
        stamp, seq, image = got
        return image(), stamp, seq

    def available(self, name: str) -> tuple[float, int, Callable[[], np.ndarray]] | None:
        """(stamp, seq, image) of the newest frame of camera ``name`` available now, or
        None, unrendered: ``image()`` renders it on its first call (the scene as it was
        exposed, whenever that call comes) and returns that same array on every call, so a
        frame nobody looks at costs no rendering (issue #17)."""
        stream = self.streams.get(name)
        if stream is None:
            raise ConfigError(f"unknown camera {name!r}; choose from {', '.join(self.streams)}")
        now = self.time + 1e-9
        for snap in reversed(stream.snapshots):
            if snap.stamp + stream.config.latency <= now:

                def image(stream: _CameraStream = stream, snap: _Snapshot = snap) -> np.ndarray:
                    stream.last_read = max(stream.last_read, snap.seq)
                    if snap.image is None and snap.ahead is not None:
                        ahead, snap.ahead = snap.ahead, None
                        snap.image = RenderAhead.take(ahead)
                    if snap.image is None:
                        snap.image = self._render_snapshot(stream, snap)
                    return snap.image

                return snap.stamp, snap.seq, image
        return None

    def render_now(
        self,
        camera: str,
        width: int | None = None,
        height: int | None = None,
        depth: bool = False,
        robot_view: bool = True,
    ) -> np.ndarray:
        """Render the current state from ``camera`` immediately (evaluation and tools)."""
        intr = INTRINSICS.get(camera)
        w = width or (intr.width if intr else 640)
        h = height or (intr.height if intr else 480)
        option = self._robot_scene_option if robot_view else self._view_scene_option
        return self._draw(self.data, camera, (w, h, depth), option)

    def free_shot(
        self, lookat: np.ndarray, view: tuple[float, float, float], width: int, height: int
    ) -> FreeShot:
        """The current state seen by MuJoCo's free camera looking at ``lookat`` (3,) [m]
        from ``view`` = (distance [m], azimuth [deg], elevation [deg]), as a
        :class:`FreeShot` (copies: the world may step on while it is rendered elsewhere)."""
        d, m = self.data, self.model
        return FreeShot(
            time=float(d.time),
            qpos=d.qpos.copy(),
            mocap_pos=d.mocap_pos.copy(),
            mocap_quat=d.mocap_quat.copy(),
            light_diffuse=m.light_diffuse.copy(),
            headlight=(m.vis.headlight.ambient.copy(), m.vis.headlight.diffuse.copy()),
            lookat=np.array(lookat, dtype=float),
            view=(float(view[0]), float(view[1]), float(view[2])),
            width=int(width),
            height=int(height),
        )

    def render_free(
        self, lookat: np.ndarray, view: tuple[float, float, float], width: int, height: int
    ) -> np.ndarray:
        """(height, width, 3) RGB of the current state from MuJoCo's free camera (the
        third-person view, head shell shown), see :meth:`free_shot`.

        The physics is not touched: the state (joints, mocap poses) is copied into a private
        ``MjData`` whose kinematics alone are computed, so a run renders or not alike.
        """
        return self.render_shot(self.free_shot(lookat, view, width, height))

    def render_shot(self, shot: FreeShot) -> np.ndarray:
        """(height, width, 3) RGB of a :meth:`free_shot` of this world, rendered here (its
        lights as they are now, which are the shot's unless the light changed since)."""
        if self._view_data is None:
            self._view_data = mujoco.MjData(self.model)
        cam = _pose_shot(self.model, self._view_data, shot)
        size = (shot.width, shot.height, False)
        return self._draw(self._view_data, cam, size, self._view_scene_option)

    def close(self) -> None:
        """Stop the render-ahead worker, free the renderers' GL contexts."""
        if self._ahead is not None:
            self._ahead.close()
            self._ahead = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
