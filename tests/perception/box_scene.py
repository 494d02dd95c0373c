"""Private test scene for the box tracker's unit tests (texture layout, moving edges, KLT):
the textured box on a medium-grey table, a camera with the thesis intrinsics, a scalable light
and a hand-like occluder, rendered by MuJoCo from arbitrary camera poses. The end-to-end tests
and the benchmark use the real world instead (pepper_task/bench/box_tracker.py).

Camera rendering: ``focal``/``sensorsize`` give (px, py) and ``principalpixel`` =
(W/2 - 0.5 - u0, H/2 - 0.5 - v0) puts the principal point at (u0, v0) with pixel centres at
integer coordinates (checked to 0.25 px in test_box_texture.py). The camera is a mocap body;
``wMc`` is the optical frame, MuJoCo's camera frame is ``wMc diag(1,-1,-1)``.
"""

from __future__ import annotations

import numpy as np

from core.camera import CameraIntrinsics
from core.frames import make_pose
from perception.box_model import DEFAULT_MODEL, BoxModel

FLIP = np.diag([1.0, -1.0, -1.0])
TABLE_TOP = 0.72  # [m] height of the table surface


def scene_xml(K: CameraIntrinsics, texture: str) -> str:
    """MJCF of the test scene (the box snippet is what the main scene should use)."""
    return f"""
<mujoco model="box_test">
  <visual>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <global offwidth="{K.width}" offheight="{K.height}"/>
  </visual>
  <asset>
    <texture name="box_tex" type="cube" gridsize="3 4" gridlayout=".U..LFRB.D.."
             file="{texture}"/>
    <material name="box_mat" texture="box_tex" specular="0.1" shininess="0.1"/>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.35 0.3 0.25"
             rgb2="0.25 0.22 0.2" width="64" height="64"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0.4 -0.6 2.2" dir="-0.2 0.3 -1" directional="true"
           diffuse="0.55 0.55 0.55" specular="0 0 0"/>
    <geom name="floor" type="plane" size="4 4 0.1" material="floor_mat"/>
    <geom name="wall" type="box" pos="2.2 0 1" size="0.05 4 1" rgba="0.75 0.75 0.72 1"/>
    <geom name="table" type="box" pos="0 0 {TABLE_TOP - 0.02}" size="0.6 0.5 0.02"
          rgba="0.5 0.5 0.5 1"/>
    <body name="box" mocap="true" pos="0 0 {TABLE_TOP + 0.05}">
      <geom name="box" type="box" size="0.0225 0.0225 0.05" material="box_mat"/>
    </body>
    <body name="occluder" mocap="true" pos="0 0 -5">
      <geom type="box" size="0.04 0.012 0.045" rgba="0.85 0.65 0.55 1"/>
      <geom type="capsule" fromto="0.03 0 0.045 0.03 0 0.09" size="0.009"
            rgba="0.85 0.65 0.55 1"/>
      <geom type="capsule" fromto="0.0 0 0.045 0.0 0 0.1" size="0.009" rgba="0.85 0.65 0.55 1"/>
      <geom type="capsule" fromto="-0.03 0 0.045 -0.03 0 0.095" size="0.009"
            rgba="0.85 0.65 0.55 1"/>
    </body>
    <body name="cam" mocap="true" pos="0 0 1.5">
      <camera name="cam" resolution="{K.width} {K.height}"
              sensorsize="{K.width / K.px:.9f} {K.height / K.py:.9f}" focal="1 1"
              principalpixel="{K.width / 2 - 0.5 - K.u0:.7f} {K.height / 2 - 0.5 - K.v0:.7f}"/>
    </body>
  </worldbody>
</mujoco>"""


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """``wMc`` of an optical frame at ``eye`` looking at ``target``, x level, rolled [rad]."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], 1)
    c, s = np.cos(roll), np.sin(roll)
    R = R @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return make_pose(R, eye)


def _quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
    return q


class BoxScene:
    """Render the box on the table from arbitrary camera poses."""

    def __init__(self, K: CameraIntrinsics | None = None) -> None:
        from pepper_task.gl import configure_headless_gl

        configure_headless_gl()
        import mujoco

        self._mj = mujoco
        self.K = K or CameraIntrinsics()
        self.box_model = BoxModel.load(DEFAULT_MODEL)
        self.model = mujoco.MjModel.from_xml_string(
            scene_xml(self.K, str(self.box_model.texture_path))
        )
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, self.K.height, self.K.width)
        self._light0 = self.model.light_diffuse.copy()
        self._amb0 = self.model.vis.headlight.ambient.copy()
        self._dif0 = self.model.vis.headlight.diffuse.copy()
        self._mocap = {n: self.model.body(n).mocapid[0] for n in ("box", "occluder", "cam")}
        self.set_box(0.0, 0.0, 0.0)

    def set_box(self, x: float, y: float, yaw: float) -> None:
        """Box standing on the table at (x, y) [m] with yaw [rad]."""
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        self.wMo = make_pose(R, [x, y, TABLE_TOP + 0.05])
        i = self._mocap["box"]
        self.data.mocap_pos[i] = self.wMo[:3, 3]
        self.data.mocap_quat[i] = _quat(R)

    def set_light(self, scale: float) -> None:
        """Scale every light (sun and headlight) by ``scale``."""
        self.model.light_diffuse[:] = self._light0 * scale
        self.model.vis.headlight.ambient[:] = self._amb0 * scale
        self.model.vis.headlight.diffuse[:] = self._dif0 * scale

    def set_occluder(self, wMh: np.ndarray | None) -> None:
        """Place the hand-like occluder (None: out of the way)."""
        i = self._mocap["occluder"]
        if wMh is None:
            self.data.mocap_pos[i] = [0, 0, -5]
            self.data.mocap_quat[i] = [1, 0, 0, 0]
        else:
            self.data.mocap_pos[i] = wMh[:3, 3]
            self.data.mocap_quat[i] = _quat(wMh[:3, :3])

    def render(self, wMc: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 RGB image seen from optical frame ``wMc``."""
        i = self._mocap["cam"]
        self.data.mocap_pos[i] = wMc[:3, 3]
        self.data.mocap_quat[i] = _quat(wMc[:3, :3] @ FLIP)
        self._mj.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera="cam")
        return self.renderer.render().copy()

    def cMo(self, wMc: np.ndarray) -> np.ndarray:
        """Pose of the box in the camera (what the tracker should report)."""
        return np.linalg.inv(wMc) @ self.wMo

    def close(self) -> None:
        self.renderer.close()


def orbit_pose(
    scene: BoxScene,
    distance: float,
    azimuth: float,
    elevation: float,
    roll: float = 0.0,
    aim: np.ndarray | None = None,
) -> np.ndarray:
    """Camera ``wMc`` at ``distance`` [m] from the box centre, azimuth/elevation [rad] in the
    world, looking at the box centre shifted by ``aim`` (3,) [m] in the world."""
    c = scene.wMo[:3, 3]
    eye = c + distance * np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    target = c if aim is None else c + np.asarray(aim)
    return look_at(eye, target, roll)
