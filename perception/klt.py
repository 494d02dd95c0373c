"""KLT feature points on the box's visible faces (thesis section 5.1.1; ViSP ``vpKltOpencv``).

Seeding: Shi-Tomasi/Harris corners (``cv2.goodFeaturesToTrack`` with the Harris score
``det(M) - k trace(M)^2``) inside the projection of each visible face shrunk by
``mask_border`` pixels. Each corner's 3D position on its face plane is the intersection of
its viewing ray with the plane ``n . X = d`` (in o) at the current pose:

    X_c = lambda K^-1 (u, v, 1)^T,   lambda = (n_c . P_c) / (n_c . K^-1 (u, v, 1)^T).

Tracking: pyramidal Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``) minimising eq. 5.3 over the
window, checked forward-backward (a point tracked back must land within ``fb_threshold``),
on the region of the two frames around the points that the pyramid reads.
When fewer than half of the seeded points remain the reference is renewed (eq. 5.6): all
points are re-detected and re-anchored from the current pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from perception.box_model import BoxModel


@dataclass(frozen=True)
class KltConfig:
    """KLT settings; defaults from thesis appendix A.4, table A.1."""

    window_size: int = 5  # [px] LK window 5x5 (table A.1)
    mask_border: int = 5  # [px] no features this close to a face's projected border (A.1)
    max_features: int = 1000  # (table A.1)
    min_distance: float = 5.0  # [px] between features (table A.1)
    harris_k: float = 0.01  # Harris free parameter (table A.1)
    block_size: int = 3  # [px] 3x3 derivative covariation block (table A.1)
    quality_level: float = 0.01  # ViSP vpKltOpencv default
    pyramid_levels: int = 3  # ViSP vpKltOpencv default
    fb_threshold: float = 1.0  # [px] forward-backward consistency
    reseed_fraction: float = 0.5  # renew the reference below half of the points (eq. 5.6)
    min_face_cos: float = 0.3  # do not seed on faces seen more grazing than ~72 deg

    def __post_init__(self) -> None:
        if self.window_size < 3 or self.max_features < 1 or self.min_distance <= 0:
            raise ConfigError(f"invalid KLT config: {self}")
        if not 0 < self.reseed_fraction <= 1:
            raise ConfigError("KLT: reseed_fraction must be in (0, 1]")


def face_polygon(model: BoxModel, k: int, cMo: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
    """(4, 2) [px] projection of face ``k``'s label (inside the dark band)."""
    C = model.face_label_corners(k, model.border + 0.5 * model.clean_margin)
    cX = C @ cMo[:3, :3].T + cMo[:3, 3]
    return K.project(cX)


def backproject_to_face(
    uv: np.ndarray, model: BoxModel, k: int, cMo: np.ndarray, K: CameraIntrinsics
) -> np.ndarray:
    """(N, 3) [m] points of face ``k`` (in o) seen at pixels ``uv`` (N, 2) from ``cMo``."""
    f = model.faces[k]
    R, t = cMo[:3, :3], cMo[:3, 3]
    n_c = R @ f.normal
    P_c = R @ f.centre + t
    rays = np.column_stack([K.to_normalized(uv), np.ones(len(uv))])
    lam = float(n_c @ P_c) / (rays @ n_c)
    X_c = rays * lam[:, None]
    return (X_c - t) @ R  # R^T (X_c - t)


class KltTracker:
    """Tracks corners on the box faces from frame to frame; keeps their 3D anchors."""

    def __init__(self, model: BoxModel, config: KltConfig | None = None) -> None:
        self.model = model
        self.config = config or KltConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every point."""
        self._prev: np.ndarray | None = None
        self.points = np.zeros((0, 2), np.float32)  # (N, 2) [px]
        self.X = np.zeros((0, 3))  # (N, 3) [m] anchors in o
        self.face = np.zeros(0, int)
        self.n_seeded = 0
        self.n_reseeds = 0

    def seed(self, grey: np.ndarray, cMo: np.ndarray, K: CameraIntrinsics) -> int:
        """Detect corners on the visible faces of ``grey`` (uint8) and anchor them at ``cMo``."""
        cfg = self.config
        cos = self.model.face_cosines(cMo)
        pts, Xs, fs = [], [], []
        for k in range(len(self.model.faces)):
            if cos[k] < cfg.min_face_cos:
                continue
            poly = face_polygon(self.model, k, cMo, K)
            mask = np.zeros(grey.shape, np.uint8)
            cv2.fillConvexPoly(mask, np.round(poly).astype(np.int32), 255)
            if cfg.mask_border > 0:
                mask = cv2.erode(mask, np.ones((3, 3), np.uint8), iterations=cfg.mask_border)
            if not mask.any():
                continue
            c = cv2.goodFeaturesToTrack(
                grey,
                cfg.max_features,
                cfg.quality_level,
                cfg.min_distance,
                mask=mask,
                blockSize=cfg.block_size,
                useHarrisDetector=True,
                k=cfg.harris_k,
            )
            if c is None:
                continue
            c = c.reshape(-1, 2)
            pts.append(c)
            Xs.append(backproject_to_face(c.astype(float), self.model, k, cMo, K))
            fs.append(np.full(len(c), k))
        if pts:
            self.points = np.concatenate(pts).astype(np.float32)
            self.X = np.concatenate(Xs)
            self.face = np.concatenate(fs)
        else:
            self.points = np.zeros((0, 2), np.float32)
            self.X = np.zeros((0, 3))
            self.face = np.zeros(0, int)
        self.n_seeded = len(self.points)
        self.n_reseeds += 1
        self._prev = grey
        return self.n_seeded

    def track(self, grey: np.ndarray) -> int:
        """Track the points into ``grey`` (uint8); drop the lost ones. Returns the count."""
        cfg = self.config
        if self._prev is None or len(self.points) == 0:
            self._prev = grey
            return 0
        win = (cfg.window_size, cfg.window_size)
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01)
        h, w = grey.shape
        y0, y1, x0, x1 = self._support((h, w))
        prev, cur = self._prev[y0:y1, x0:x1], grey[y0:y1, x0:x1]
        off = np.array([x0, y0], np.float32)
        p0 = (self.points - off).reshape(-1, 1, 2)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            prev, cur, p0, None, winSize=win, maxLevel=cfg.pyramid_levels, criteria=crit
        )
        ok = st.reshape(-1) == 1
        if ok.any():
            pb, stb, _ = cv2.calcOpticalFlowPyrLK(
                cur, prev, p1, None, winSize=win, maxLevel=cfg.pyramid_levels, criteria=crit
            )
            fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
            ok &= (stb.reshape(-1) == 1) & (fb < cfg.fb_threshold)
        q = p1.reshape(-1, 2) + off
        ok &= (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
        self.points = q[ok].astype(np.float32)
        self.X = self.X[ok]
        self.face = self.face[ok]
        self._prev = grey
        return len(self.points)

    def _support(self, shape: tuple[int, int]) -> tuple[int, int, int, int]:
        """``(y0, y1, x0, x1)`` [px] of the image region the pyramidal LK of the current
        points reads: their bounding box grown by the window at the coarsest level plus the
        pyramid filters' reach, ``(window + 3) 2^levels``, and 32 px of motion, the top-left
        corner on a multiple of ``2^levels`` (the crop's pyramid samples the same pixels as
        the frame's), clipped to the image ``shape`` (H, W)."""
        cfg = self.config
        step = 2**cfg.pyramid_levels
        margin = (cfg.window_size + 3) * step + 32
        lo = self.points.min(axis=0)
        hi = self.points.max(axis=0)
        x0 = max(math.floor(float(lo[0])) - margin, 0) // step * step
        y0 = max(math.floor(float(lo[1])) - margin, 0) // step * step
        x1 = min(math.ceil(float(hi[0])) + margin + 1, shape[1])
        y1 = min(math.ceil(float(hi[1])) + margin + 1, shape[0])
        return y0, y1, x0, x1

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the points where ``mask`` (N,) is True (e.g. VVS inliers)."""
        self.points = self.points[mask]
        self.X = self.X[mask]
        self.face = self.face[mask]

    def needs_reseed(self) -> bool:
        """Fewer than ``reseed_fraction`` of the seeded points remain (eq. 5.6)."""
        return len(self.points) < self.config.reseed_fraction * max(self.n_seeded, 1) or (
            self.n_seeded == 0
        )
