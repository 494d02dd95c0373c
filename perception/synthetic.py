"""Synthetic renderer of the hand plate with its four roundels at a known pose ``cMh``.

Used by the tests and by ``pepper-task bench hand-tracker`` (its "synthetic" set).

Exact projective geometry: every pixel is supersampled on an ``s x s`` grid, each sample's
ray ``d = K^{-1} (u, v, 1)`` is intersected with the plate plane ``z_h = 0`` and the plate
pattern (white plate, black rings, white centres) is evaluated at the hit point, so the
anti-aliased image is the area integral of the true pattern over each pixel. Optional
Gaussian blur (optics), Gaussian noise (sensor), lighting gain, background texture and
occluding rectangles. Deterministic given the seed.

Also samples test poses: the plate at a distance along a ray inside the field of view,
its normal tilted by at most ``max_tilt_deg`` from the direction to the camera, with every
roundel (and optionally the whole plate) inside the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.frames import exp_rot, make_pose
from perception.errors import PerceptionError
from perception.roundel_pose import HandMarkerLayout


@dataclass(frozen=True)
class RenderOptions:
    """Appearance of a synthetic frame."""

    supersample: int = 4  # samples per pixel along each axis
    white: float = 225.0  # plate / roundel centre brightness [0..255]
    black: float = 25.0  # ring brightness [0..255]
    gain: float = 1.0  # lighting: multiplies the scene radiance
    background: float = 120.0  # mean background brightness
    background_texture: float = 0.0  # amplitude of a smooth random background texture
    blur_sigma_px: float = 0.0  # Gaussian PSF sigma [px]
    noise_sigma: float = 0.0  # additive Gaussian noise [grey levels]
    occluders: tuple[tuple[int, int, int, int], ...] = ()  # (u0, v0, u1, v1) dark rectangles


def render_plate(
    cMh: np.ndarray,
    intrinsics: CameraIntrinsics | None = None,
    layout: HandMarkerLayout | None = None,
    options: RenderOptions | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of the plate at ``cMh`` (plate frame h, see roundel_pose)."""
    cam = intrinsics or CameraIntrinsics()
    lay = layout or HandMarkerLayout()
    opt = options or RenderOptions()
    rng = rng or np.random.default_rng(0)
    H, W, s = cam.height, cam.width, opt.supersample
    offs = (np.arange(s) + 0.5) / s - 0.5  # sub-pixel sample offsets [px]
    uu = (np.arange(W)[None, :, None, None] + offs[None, None, None, :]).astype(float)
    vv = (np.arange(H)[:, None, None, None] + offs[None, None, :, None]).astype(float)
    x = np.broadcast_to((uu - cam.u0) / cam.px, (H, W, s, s))
    y = np.broadcast_to((vv - cam.v0) / cam.py, (H, W, s, s))
    R, t = cMh[:3, :3], cMh[:3, 3]
    n = R[:, 2]
    denom = n[0] * x + n[1] * y + n[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (n @ t) / denom  # ray parameter: X = lam (x, y, 1)
    valid = np.isfinite(lam) & (lam > 0)
    # hit point in the plate frame: R^T (X - t)
    Xx, Xy, Xz = lam * x - t[0], lam * y - t[1], lam - t[2]
    px_ = R[0, 0] * Xx + R[1, 0] * Xy + R[2, 0] * Xz
    py_ = R[0, 1] * Xx + R[1, 1] * Xy + R[2, 1] * Xz
    half_w, half_h = 0.5 * lay.plate_size[0], 0.5 * lay.plate_size[1]
    on_plate = valid & (np.abs(px_) <= half_w) & (np.abs(py_) <= half_h)
    val = np.full((H, W, s, s), opt.white)
    ro2, ri2 = (0.5 * lay.outer_diameter) ** 2, (0.5 * lay.inner_diameter) ** 2
    for cx, cy in lay.centres:
        d2 = (px_ - cx) ** 2 + (py_ - cy) ** 2
        val = np.where((d2 <= ro2) & (d2 > ri2), opt.black, val)
    cover = on_plate.mean(axis=(2, 3))
    plate_mean = np.where(on_plate, val, 0.0).sum(axis=(2, 3)) / (s * s)
    bg = np.full((H, W), opt.background)
    if opt.background_texture > 0:
        tex = rng.normal(size=(H // 8 + 2, W // 8 + 2))
        tex = cv2.resize(tex, (W, H), interpolation=cv2.INTER_CUBIC)
        bg = bg + opt.background_texture * tex / max(tex.std(), 1e-9)
    img = plate_mean + (1.0 - cover) * bg
    img = img * opt.gain
    for u0, v0, u1, v1 in opt.occluders:
        img[max(v0, 0) : max(v1, 0), max(u0, 0) : max(u1, 0)] = 10.0
    if opt.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), opt.blur_sigma_px)
    if opt.noise_sigma > 0:
        img = img + rng.normal(scale=opt.noise_sigma, size=img.shape)
    grey = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def look_at_plate(
    position_c: np.ndarray, tilt_deg: float = 0.0, tilt_dir_rad: float = 0.0, yaw_rad: float = 0.0
) -> np.ndarray:
    """``cMh`` of a plate at ``position_c`` facing the camera, then tilted and spun.

    The plate normal ``z_h`` starts along ``-position_c / |position_c|`` (towards the camera),
    is tilted by ``tilt_deg`` about an in-plane axis at angle ``tilt_dir_rad``, and the plate
    is turned by ``yaw_rad`` about its normal.
    """
    p = np.asarray(position_c, dtype=float)
    z = -p / np.linalg.norm(p)
    x0 = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x0) < 1e-6:
        x0 = np.cross([1.0, 0.0, 0.0], z)
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    R0 = np.column_stack([x0, y0, z])
    axis = np.array([np.cos(tilt_dir_rad), np.sin(tilt_dir_rad), 0.0])
    R = R0 @ exp_rot(np.radians(tilt_deg) * axis) @ exp_rot([0.0, 0.0, yaw_rad])
    return make_pose(R, p)


def plate_corners_h(layout: HandMarkerLayout) -> np.ndarray:
    """(4, 3) plate corners in h [m]."""
    hw, hh = 0.5 * layout.plate_size[0], 0.5 * layout.plate_size[1]
    return np.array([[-hw, -hh, 0], [hw, -hh, 0], [hw, hh, 0], [-hw, hh, 0]], dtype=float)


def in_view(
    cMh: np.ndarray,
    intrinsics: CameraIntrinsics,
    layout: HandMarkerLayout,
    margin_px: float = 3.0,
    whole_plate: bool = True,
) -> bool:
    """Whether every roundel (and the plate, if asked) projects inside the image."""
    pts = [layout.points_h()]
    if whole_plate:
        pts.append(plate_corners_h(layout))
    r = 0.5 * layout.outer_diameter
    ring = np.array(
        [
            [cx + r * np.cos(a), cy + r * np.sin(a), 0.0]
            for cx, cy in layout.centres
            for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)
        ]
    )
    pts.append(ring)
    P = np.vstack(pts)
    X = (cMh[:3, :3] @ P.T).T + cMh[:3, 3]
    if (X[:, 2] <= 0.05).any():
        return False
    uv = intrinsics.project(X)
    return bool(
        (uv[:, 0] >= margin_px).all()
        and (uv[:, 0] <= intrinsics.width - 1 - margin_px).all()
        and (uv[:, 1] >= margin_px).all()
        and (uv[:, 1] <= intrinsics.height - 1 - margin_px).all()
    )


def sample_pose(
    rng: np.random.Generator,
    intrinsics: CameraIntrinsics | None = None,
    layout: HandMarkerLayout | None = None,
    distance: tuple[float, float] = (0.25, 0.6),
    max_tilt_deg: float = 60.0,
) -> np.ndarray:
    """A random ``cMh`` with the plate fully in view; tilt uniform on the spherical cap."""
    cam = intrinsics or CameraIntrinsics()
    lay = layout or HandMarkerLayout()
    cos_max = np.cos(np.radians(max_tilt_deg))
    for _ in range(1000):
        d = rng.uniform(*distance)
        u = rng.uniform(0.15, 0.85) * cam.width
        v = rng.uniform(0.15, 0.85) * cam.height
        ray = np.array([(u - cam.u0) / cam.px, (v - cam.v0) / cam.py, 1.0])
        p = d * ray / np.linalg.norm(ray)
        tilt = np.degrees(np.arccos(rng.uniform(cos_max, 1.0)))
        M = look_at_plate(p, tilt, rng.uniform(0, 2 * np.pi), rng.uniform(-np.pi, np.pi))
        if in_view(M, cam, lay):
            return M
    raise PerceptionError("could not sample a pose with the plate in view")
