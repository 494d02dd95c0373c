"""The hand plate's printed marker: WhyCon roundels (``sim/assets/pepper.xml``) or a square code.

Thesis section 4.1 tried QR codes on Pepper's hand before choosing the roundels (figures 4.6,
4.7). ``WorldConfig.hand_markers`` selects what the plate on the back of the right hand carries:

* ``"roundels"`` -- the four roundels of ``pepper.xml``, untouched (the default);
* ``"qr"`` -- a QR code (version 1, 21 x 21 modules, error correction H) encoding
  :data:`QR_CONTENT`, printed :data:`CODE_SIDE` = 60 mm square (2.86 mm modules) in the centre
  of the same 96 x 80 mm white plate, whose margin (>= 10 mm = 3.5 modules) is the quiet zone;
* ``"aruco"`` -- ArUco marker :data:`ARUCO_ID` of OpenCV's ``DICT_4X4_50`` (4 x 4 bits in a
  one-cell black border, 6 x 6 cells of 10 mm), the same 60 mm square.

The code is generated at build time with OpenCV's encoders (no checked-in image) and drawn as a
2-D texture on a thin box whose top face lies in the plane of the site ``r_hand_markers``
(frame h). MuJoCo maps the texture's first row to the face's +y edge and its first column to
the -x edge, so, seen from above the plate, the code reads upright with its top-left corner at
h (-s/2, +s/2), top-right (+s/2, +s/2), bottom-right (+s/2, -s/2), bottom-left (-s/2, -s/2).
:mod:`perception.qr_hand_tracker` holds the same numbers (``tests/perception`` checks that a
rendered plate decodes and round-trips its pose).
"""

from __future__ import annotations

import numpy as np

from core.errors import ConfigError

HAND_MARKERS = ("roundels", "qr", "aruco")
QR_CONTENT = "PEPPER-RH"  # 9 alphanumeric characters: fits version 1 at level H
CODE_SIDE = 0.060  # [m] printed side of the code (QR: its 21 modules; ArUco: outer border)
ARUCO_ID = 7  # in cv2.aruco.DICT_4X4_50
PLATE_SITE = "r_hand_markers"
CODE_MATERIAL = "marker_code"  # "marker_" prefix: the bench's replica plate copies it
_PIXELS_PER_CELL = 8  # texture resolution (the plate is ~35 px wide in a 320x240 frame)


def code_cells(kind: str, content: str = QR_CONTENT) -> np.ndarray:
    """(n, n) uint8 cells of the printed code, 0 black / 255 white, without quiet zone
    (``content``: what a QR code encodes; tests print other texts)."""
    import cv2

    if kind == "qr":
        params = cv2.QRCodeEncoder.Params()
        params.version = 1
        params.correction_level = cv2.QRCODE_ENCODER_CORRECT_LEVEL_H
        img = cv2.QRCodeEncoder.create(params).encode(content)  # 21 modules + quiet zone
        dark = np.argwhere(img < 128)
        (r0, c0), (r1, c1) = dark.min(axis=0), dark.max(axis=0)
        cells = img[r0 : r1 + 1, c0 : c1 + 1]
        if cells.shape != (21, 21):
            raise ConfigError(f"QR encoder gave {cells.shape} modules, expected version 1")
        return np.where(cells < 128, 0, 255).astype(np.uint8)
    if kind == "aruco":
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        return cv2.aruco.generateImageMarker(dictionary, ARUCO_ID, 6)
    raise ConfigError(f"no printed code for hand markers {kind!r}")


def code_texture(kind: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB texture of the code, :data:`_PIXELS_PER_CELL` pixels per cell."""
    cells = code_cells(kind)
    big = np.kron(cells, np.ones((_PIXELS_PER_CELL, _PIXELS_PER_CELL), dtype=np.uint8))
    return np.repeat(big[:, :, None], 3, axis=2)


def apply_hand_markers(spec: object, kind: str) -> None:
    """Put ``kind``'s markers on the hand plate of ``spec`` (an ``mujoco.MjSpec``).

    ``"roundels"`` leaves the spec as it is; otherwise the roundel discs (the ``marker_black``
    / ``marker_white`` cylinders beside the site) are removed and the code is added.
    """
    import mujoco

    if kind not in HAND_MARKERS:
        raise ConfigError(f"hand_markers must be one of {HAND_MARKERS}, got {kind!r}")
    if kind == "roundels":
        return
    site = spec.site(PLATE_SITE)
    body = site.parent
    discs = [
        g
        for g in body.geoms
        if g.type == mujoco.mjtGeom.mjGEOM_CYLINDER and str(g.material).startswith("marker_")
    ]
    for g in discs:
        spec.delete(g)
    tex = code_texture(kind)
    texture = spec.add_texture(name="hand_code", type=mujoco.mjtTexture.mjTEXTURE_2D)
    texture.width, texture.height, texture.nchannel = tex.shape[1], tex.shape[0], 3
    texture.data = tex.tobytes()
    material = spec.add_material(name=CODE_MATERIAL, specular=0.0, shininess=0.0, reflectance=0.0)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "hand_code"
    half_thickness = 0.0002  # [m] the top face lies in h's plane, above the white plate
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.5 * CODE_SIDE, 0.5 * CODE_SIDE, half_thickness],
        pos=np.asarray(site.pos, dtype=float) - np.array([0.0, 0.0, half_thickness]),
        material=CODE_MATERIAL,
        group=2,
        contype=0,
        conaffinity=0,
    )
