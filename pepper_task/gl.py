"""Headless OpenGL selection for MuJoCo rendering.

MuJoCo reads ``MUJOCO_GL`` when ``mujoco`` is first imported, so this must run before
that import. EGL is the default (Mesa's llvmpipe on a machine without a GPU); if no EGL
display can be created, OSMesa is used instead. A user's explicit ``MUJOCO_GL`` wins.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os


def _egl_usable() -> bool:
    name = ctypes.util.find_library("EGL")
    if name is None:
        return False
    try:
        egl = ctypes.CDLL(name)
        egl.eglGetDisplay.restype = ctypes.c_void_p
        egl.eglGetDisplay.argtypes = [ctypes.c_void_p]
        egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        # Without a window system Mesa only offers the default display on its surfaceless
        # platform, which is what MuJoCo's device-platform context ends up using too.
        previous = os.environ.get("EGL_PLATFORM")
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        try:
            display = egl.eglGetDisplay(None)  # EGL_DEFAULT_DISPLAY
            ok = bool(display) and bool(egl.eglInitialize(display, None, None))
            if ok:
                egl.eglTerminate.argtypes = [ctypes.c_void_p]
                egl.eglTerminate(display)
            return ok
        finally:
            if previous is None:
                os.environ.pop("EGL_PLATFORM", None)
    except (OSError, AttributeError):
        return False


def configure_headless_gl() -> str:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) if the user has not; return the choice."""
    backend = os.environ.get("MUJOCO_GL")
    if not backend:
        backend = "egl" if _egl_usable() else "osmesa"
        os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend
