"""One OpenGL context for all of a world's views: colour and depth images of MuJoCo scenes.

``mujoco.Renderer`` makes a GL context and an ``MjrContext`` per instance, i.e. per image
size here: the robot's colour cameras, its depth camera and the third-person video each had
one. An ``MjrContext`` costs ~0.2 s of CPU to make (it uploads the textures and compiles a
display list per plane: the floor is 200 x 200 cells), and all of them hold the same
model. :class:`SceneRenderer` makes one, offscreen (the model's ``offwidth`` x
``offheight`` buffer), and renders any view that fits into the lower-left corner of it,
which is what ``mujoco.Renderer`` does too.

Each view keeps its own ``MjvScene`` (:meth:`SceneRenderer.scene`, by a key): MuJoCo
centres an infinite plane's grid on the camera of the scene's previous update, so a scene
shared by two views would shade the floor of one from the other's last position.

The pixels are ``mujoco.Renderer``'s (tests/sim/test_sim_renderer.py compares them bit for
bit): colour read as RGB, flipped to top-down rows; depth rendered with segmentation
colours (flat, unlit: it only needs the depth buffer), read with ``mjDEPTH_ZEROFAR`` (reverse
z) and linearised to metres along the optical axis with the same float32 coefficients.

Callers must have called :func:`pepper_task.gl.configure_headless_gl` before ``mujoco`` is
first imported (see :mod:`sim.world`).
"""

from __future__ import annotations

import threading
from collections.abc import Hashable

import mujoco
import numpy as np
from mujoco.rendering.classic import gl_context

_SEGMENT = int(mujoco.mjtRndFlag.mjRND_SEGMENT)
_IDCOLOR = int(mujoco.mjtRndFlag.mjRND_IDCOLOR)
MAX_GEOM = 1000  # scene capacity; the world has ~70 geoms
_ORPHANS: list[tuple[object, object]] = []  # contexts closed from another thread: kept


class SceneRenderer:
    """One GL context + ``MjrContext`` for ``model``; scenes by key; RGB and depth reads."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.max_width = int(model.vis.global_.offwidth)
        self.max_height = int(model.vis.global_.offheight)
        self._owner = threading.get_ident()  # a GL context belongs to the thread that made it
        self._gl = gl_context.GLContext(self.max_width, self.max_height)
        self._gl.make_current()
        self._con: mujoco.MjrContext | None = mujoco.MjrContext(
            model, mujoco.mjtFontScale.mjFONTSCALE_150.value
        )
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scenes: dict[Hashable, mujoco.MjvScene] = {}
        # depth linearisation, in float32 as mujoco.Renderer computes it (perspective)
        extent = model.stat.extent
        znear = np.float32(model.vis.map.znear * extent)
        zfar = np.float32(model.vis.map.zfar * extent)
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        self._c = np.float32(-0.5) * c - np.float32(0.5)  # reverse z
        self._d = np.float32(-0.5) * d

    def scene(self, key: Hashable) -> mujoco.MjvScene:
        """The scene of view ``key`` (made on first use)."""
        scene = self._scenes.get(key)
        if scene is None:
            scene = self._scenes[key] = mujoco.MjvScene(self.model, maxgeom=MAX_GEOM)
        return scene

    def update(
        self,
        key: Hashable,
        data: mujoco.MjData,
        camera: str | mujoco.MjvCamera,
        option: mujoco.MjvOption,
    ) -> mujoco.MjvScene:
        """Update view ``key``'s scene from ``data`` seen by ``camera`` (a model camera's name
        or a free ``MjvCamera``); returns the scene (to adjust before :meth:`rgb`)."""
        if isinstance(camera, str):
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = self.model.camera(camera).id
            camera = cam
        scene = self.scene(key)
        mujoco.mjv_updateScene(
            self.model, data, option, None, camera, mujoco.mjtCatBit.mjCAT_ALL.value, scene
        )
        return scene

    def _draw(self, scene: mujoco.MjvScene, width: int, height: int) -> mujoco.MjrRect:
        if self._con is None:
            raise RuntimeError("SceneRenderer used after close()")
        if width > self.max_width or height > self.max_height:
            raise ValueError(
                f"{width}x{height} exceeds the offscreen buffer "
                f"{self.max_width}x{self.max_height} (visual/global offwidth, offheight)"
            )
        self._gl.make_current()
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(rect, scene, self._con)
        return rect

    def rgb(self, scene: mujoco.MjvScene, width: int, height: int) -> np.ndarray:
        """(height, width, 3) uint8, rows top-down: a new array."""
        rect = self._draw(scene, width, height)
        buf = np.empty((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(buf, None, rect, self._con)
        return buf[::-1].copy()

    def depth(self, scene: mujoco.MjvScene, width: int, height: int) -> np.ndarray:
        """(height, width) float32 depth [m] along the optical axis, rows top-down: a new
        array. Rendered with segmentation colours (no lighting, no textures)."""
        seg, idc = scene.flags[_SEGMENT], scene.flags[_IDCOLOR]
        scene.flags[_SEGMENT] = scene.flags[_IDCOLOR] = 1
        try:
            rect = self._draw(scene, width, height)
        finally:
            scene.flags[_SEGMENT], scene.flags[_IDCOLOR] = seg, idc
        buf = np.empty((height, width), dtype=np.float32)
        mujoco.mjr_readPixels(None, buf, rect, self._con)
        if scene.camera[0].orthographic:
            raise ValueError("orthographic depth is not supported")
        metric = (self._d / (buf.astype(np.float64) + self._c)).astype(np.float32)
        return metric[::-1].copy()

    def close(self) -> None:
        """Free the contexts (idempotent). Only the thread that made them may: from another
        (the garbage collector runs ``__del__`` on whichever thread it is on) they are left
        to the process's exit, as making a context current on a second thread can crash."""
        if self._con is not None and threading.get_ident() != self._owner:
            _ORPHANS.append((self._gl, self._con))  # never freed from a foreign thread
            self._con = None
            self._scenes.clear()
            return
        if self._con is not None:
            with self._gl.as_current():
                self._con.free()
            self._con = None
            self._gl.free()
        self._scenes.clear()

    def __del__(self) -> None:
        try:
            self.close()
        except (AttributeError, TypeError):  # at interpreter exit, modules already torn down
            pass
