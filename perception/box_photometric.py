"""Direct (photometric) pose refinement of the box against its known face textures.

The box's printed textures are known exactly (``perception/models/box_texture.png``), so the
pose can be refined by aligning the *rendered model appearance* with the image, a
Lucas-Kanade / ESM alignment (Benhimane & Malis 2004) parametrised by the 6-DOF pose instead
of one homography per face.

Image formation model
---------------------
For every pixel u of a region of interest around the box, the viewing ray
``X_c = Z (x, y, 1)``, ``x = (u - u0)/px``, ``y = (v - v0)/py``, meets the plane of the visible
face k (``n_c . X_c = e_c`` with ``n_c = R n_k``, ``e_c = n_k . P_k + n_c . t``) at depth

    Z = e_c / (n_c . (x, y, 1)),

the face point ``X_o = R^T (X_c - t)`` gives the cube-map cell coordinates (s, t) and the model
grey level ``T_k(s, t)``: the cell's grey texture pre-filtered by a Gaussian of
``texel_blur`` x the pixel's footprint in texels (what the renderer's mip-mapping does). The
camera sees each face through an affine photometric change (gain a_k and bias b_k: light level
and shading per face):

    M(u) = G_sigma * sum_k m_k(u) (a_k T_k(u) + b_k),

``m_k`` the indicator of face k and ``G_sigma`` the Gaussian of the current pyramid level
(coarse to fine, applied to the image as well). Only pixels whose blur support lies inside the
box's silhouette are used (``G_sigma * sum_k m_k > 0.995``), so the unknown background never
enters.

Optimisation
------------
Residual ``r(u) = M(u) - I_sigma(u)``. For a camera twist ``v = (v, w)`` the face point seen at
u moves by ``du = L_u(X_c) v`` (the point interaction matrix of :mod:`perception.vvs`), so
``dM/dv = -grad M . L_u`` and, ESM's symmetric gradient,

    J(u) = -(1/2) (grad M(u) + grad I_sigma(u))^T L_u(X_c(u))      (1 x 6),

``v = -(J^T W J)^-1 J^T W r`` with Tukey weights W (scale ``1.4826 MAD``, floor
``min_sigma``), ``cMo <- exp(v)^-1 cMo``. Between pose steps the photometric parameters
(a_k, b_k) are re-estimated by weighted linear least squares (variable projection).

The outcome's ``ncc`` (normalised cross-correlation of M and I over the used pixels) tells how
well the textured model explains the image; the tracker uses it to choose between poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pepper_task.errors import ConfigError
from perception.box_model import BoxModel
from perception.camera import CameraIntrinsics
from perception.vvs import TUKEY_C, apply_twist


@dataclass(frozen=True)
class PhotometricConfig:
    """Direct alignment settings (no thesis counterpart: the thesis tracks edges and KLT)."""

    sigmas: tuple[float, ...] = (2.0, 1.0, 0.0)  # [px] Gaussian blur per pyramid level
    iterations: int = 8  # Gauss-Newton steps per level
    min_cos: float = 0.12  # faces seen more grazing than acos(0.12) ~ 83 deg are not used
    texel_blur: float = 0.5  # texture pre-filter, x the pixel footprint [texels]
    min_sigma: float = 3.0  # [grey levels] floor of the M-estimator scale
    max_step_rotation: float = 0.1  # [rad] per step
    max_step_translation: float = 0.05  # per step, as a fraction of the box's depth
    stop_px: float = 0.02  # [px] end the finest level when a step moves no box corner further
    coarse_stop_px: float = 0.1  # [px] likewise for the coarser levels
    max_blur_ratio: float = 8.0  # blur sigma <= the box's apparent width / this
    min_pixels: int = 30  # fewer usable pixels: no refinement
    pad: int = 3  # [px] region of interest margin around the projected box

    def __post_init__(self) -> None:
        if not self.sigmas or any(s < 0 for s in self.sigmas) or self.iterations < 1:
            raise ConfigError(f"invalid photometric config: {self}")
        if not 0 < self.min_cos < 1 or self.texel_blur < 0 or self.min_sigma <= 0:
            raise ConfigError(f"invalid photometric config: {self}")


@dataclass(frozen=True)
class PhotometricResult:
    """Outcome of :meth:`PhotometricAligner.refine`."""

    cMo: np.ndarray  # (4, 4) refined pose
    ncc: float  # normalised cross-correlation of model and image on the used pixels
    residual: float  # [grey levels] weighted RMS of r at the returned pose
    n_pixels: int  # pixels used at the finest level
    iterations: int  # pose steps taken over all levels
    converged: bool  # the last level ended on a small step


@dataclass
class _Render:
    """Model appearance of the region of interest at one pose."""

    x0: int
    y0: int
    face: np.ndarray  # (h, w) int8 face index per pixel, -1 off the box
    tex: np.ndarray  # (h, w) float32 model grey level T_k(u)
    depth: np.ndarray  # (h, w) [m] depth Z of the face point seen at each pixel
    faces: list[int]  # faces present


class PhotometricAligner:
    """Refines box poses against the textured model (see the module docstring)."""

    def __init__(self, model: BoxModel, config: PhotometricConfig | None = None) -> None:
        self.model = model
        self.config = config or PhotometricConfig()
        self._cells: list[np.ndarray] = []
        for k in range(len(model.faces)):
            r0, c0, n = model.cell_rect(k)
            cell = model.texture_rgb[r0 : r0 + n, c0 : c0 + n]
            grey = cv2.cvtColor(np.ascontiguousarray(cell), cv2.COLOR_RGB2GRAY)
            self._cells.append(grey.astype(np.float32))
        self._n = self._cells[0].shape[0]
        self._blurred: dict[tuple[int, int], np.ndarray] = {}
        # face planes n_k . X = e_k in o; in-plane axes for the inside test
        self._normal = np.array([f.normal for f in model.faces])
        self._e = np.array([f.normal @ f.centre for f in model.faces])

    # ------------------------------------------------------------------ rendering
    def _cell(self, k: int, sigma_texel: float) -> np.ndarray:
        """Face ``k``'s grey cell blurred by ~``sigma_texel`` (quantised to 2^(i/4))."""
        if sigma_texel < 0.35:
            return self._cells[k]
        q = round(4.0 * float(np.log2(sigma_texel)))
        hit = self._blurred.get((k, q))
        if hit is None:
            hit = cv2.GaussianBlur(self._cells[k], (0, 0), 2.0 ** (q / 4.0))
            if len(self._blurred) > 256:
                self._blurred.clear()
            self._blurred[(k, q)] = hit
        return hit

    def _footprint(self, k: int, cMo: np.ndarray, K: CameraIntrinsics) -> float:
        """Texels per image pixel on face ``k`` at its centre (the larger of the two axes)."""
        f = self.model.faces[k]
        R, t = cMo[:3, :3], cMo[:3, 3]
        n = self._n
        P = np.stack([f.centre, f.centre + f.cell_s / n, f.centre + f.cell_t / n])
        uv = K.project(P @ R.T + t)
        ds = np.linalg.norm(uv[1] - uv[0])  # pixels per texel along s
        dt = np.linalg.norm(uv[2] - uv[0])
        return 1.0 / max(min(ds, dt), 1e-6)

    def roi(self, cMo: np.ndarray, K: CameraIntrinsics, pad: int) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) pixel box around the projected corners, ``pad`` wider, clipped."""
        cX = self.model.points @ cMo[:3, :3].T + cMo[:3, 3]
        if np.any(cX[:, 2] <= 0.02):
            return 0, 0, 0, 0
        uv = K.project(cX)
        x0 = int(max(0, np.floor(uv[:, 0].min()) - pad))
        y0 = int(max(0, np.floor(uv[:, 1].min()) - pad))
        x1 = int(min(K.width, np.ceil(uv[:, 0].max()) + pad + 1))
        y1 = int(min(K.height, np.ceil(uv[:, 1].max()) + pad + 1))
        return x0, y0, max(x0, x1), max(y0, y1)

    def render(
        self, cMo: np.ndarray, K: CameraIntrinsics, box: tuple[int, int, int, int]
    ) -> _Render:
        """Ray-cast the visible faces into the pixel box ``box`` = (x0, y0, x1, y1).

        With the ray ``(x, y, 1)``: ``Z = e_c / (n_c . (x, y, 1))`` and the cell coordinate
        ``s = (R^T (Z ray - t) - P_0) . c_s / |c_s|^2 = Z (ray . R c_s) / |c_s|^2 + const``
        (likewise t): all per-pixel work is on 2-D arrays."""
        cfg = self.config
        x0, y0, x1, y1 = box
        h, w = y1 - y0, x1 - x0
        R, t = cMo[:3, :3], cMo[:3, 3]
        cos = self.model.face_cosines(cMo)
        xs = ((np.arange(x0, x1) - K.u0) / K.px)[None, :]  # (1, w)
        ys = ((np.arange(y0, y1) - K.v0) / K.py)[:, None]  # (h, 1)
        face = np.full((h, w), -1, np.int8)
        tex = np.zeros((h, w), np.float32)
        depth = np.zeros((h, w))
        present = []
        n = self._n
        for k in np.nonzero(cos > cfg.min_cos)[0]:
            f = self.model.faces[k]
            nc = R @ self._normal[k]
            ec = self._e[k] + nc @ t
            den = xs * nc[0] + ys * nc[1] + nc[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                Z = np.where(den < -1e-9, ec / den, -1.0)
            coords = []
            for axis in (f.cell_s, f.cell_t):
                a = R @ axis / float(axis @ axis)
                c0 = -(t @ a) - float(f.cell_origin @ axis) / float(axis @ axis)
                coords.append(Z * (xs * a[0] + ys * a[1] + a[2]) + c0)
            s, tt = coords
            inside = (Z > 0) & (s >= 0) & (s <= 1) & (tt >= 0) & (tt <= 1)
            if not inside.any():
                continue
            sig = cfg.texel_blur * self._footprint(int(k), cMo, K)
            cell = self._cell(int(k), sig)
            mx = (s * n - 0.5).astype(np.float32)
            my = (tt * n - 0.5).astype(np.float32)
            val = cv2.remap(cell, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            face[inside] = k
            tex[inside] = val[inside]
            depth[inside] = Z[inside]
            present.append(int(k))
        return _Render(x0, y0, face, tex, depth, present)

    # ------------------------------------------------------------------ alignment
    def refine(
        self,
        grey: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        sigmas: tuple[float, ...] | None = None,
        iterations: int | None = None,
    ) -> PhotometricResult:
        """Align the textured model to ``grey`` (H, W) float32 from ``cMo``; coarse to fine
        over ``sigmas`` [px] (default: the config's)."""
        cfg = self.config
        sigmas = cfg.sigmas if sigmas is None else sigmas
        n_it = cfg.iterations if iterations is None else iterations
        cMo = np.array(cMo, dtype=float)
        total, converged = 0, False
        last = (float("nan"), float("nan"), 0)
        # the blur must leave pixels inside the silhouette: sigma <= box size / max_blur_ratio
        box_px = K.px * float(np.min(self.model.size)) / max(float(cMo[2, 3]), 1e-3)
        cap = box_px / cfg.max_blur_ratio
        levels = sorted({min(s, cap) for s in sigmas}, reverse=True)
        corners = self.model.points
        for li, sigma in enumerate(levels):
            converged = False
            fine = li == len(levels) - 1
            stop = cfg.stop_px if fine else cfg.coarse_stop_px
            for _ in range(n_it):
                step = self._step(grey, cMo, K, sigma, compute_step=True)
                if step is None:
                    break
                v, ncc, res, npx = step
                last = (ncc, res, npx)
                depth = max(float(cMo[2, 3]), 1e-3)
                scale = max(
                    float(np.linalg.norm(v[3:])) / cfg.max_step_rotation,
                    float(np.linalg.norm(v[:3])) / (cfg.max_step_translation * depth),
                    1.0,
                )
                new = apply_twist(cMo, v / scale)
                # image motion of the box corners caused by the step [px]
                a = K.project(corners @ cMo[:3, :3].T + cMo[:3, 3])
                b = K.project(corners @ new[:3, :3].T + new[:3, 3])
                cMo = new
                total += 1
                if float(np.max(np.linalg.norm(a - b, axis=1))) < stop:
                    converged = True
                    break
        final = self._step(grey, cMo, K, levels[-1], compute_step=False)
        if final is not None:
            last = final[1:]
        return PhotometricResult(cMo, last[0], last[1], last[2], total, converged)

    def score(
        self, grey: np.ndarray, cMo: np.ndarray, K: CameraIntrinsics, sigma: float = 0.5
    ) -> tuple[float, float, int]:
        """(ncc, weighted RMS residual [grey levels], pixels) of the model at ``cMo``."""
        out = self._step(grey, cMo, K, sigma, compute_step=False)
        if out is None:
            return float("nan"), float("nan"), 0
        return out[1], out[2], out[3]

    def _step(
        self,
        grey: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        sigma: float,
        compute_step: bool,
    ) -> tuple[np.ndarray, float, float, int] | None:
        """One variable-projection Gauss-Newton step: (twist (6,), ncc, rms, pixels)."""
        cfg = self.config
        pad = cfg.pad + int(np.ceil(3.0 * sigma))
        box = self.roi(cMo, K, pad)
        x0, y0, x1, y1 = box
        if x1 - x0 < 3 or y1 - y0 < 3:
            return None
        rd = self.render(cMo, K, box)
        if not rd.faces:
            return None
        img = grey[y0:y1, x0:x1].astype(np.float32)
        blur = (lambda a: cv2.GaussianBlur(a, (0, 0), sigma)) if sigma > 0.05 else (lambda a: a)
        Ib = blur(img)
        basis = []
        cover = np.zeros(img.shape, np.float32)
        for k in rd.faces:
            m = (rd.face == k).astype(np.float32)
            b0 = blur(m)
            basis.append((blur(m * rd.tex), b0))
            cover += b0
        valid = cover > 0.995
        valid = cv2.erode(valid.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        valid &= rd.face >= 0
        valid[[0, -1], :] = False
        valid[:, [0, -1]] = False
        npx = int(valid.sum())
        if npx < cfg.min_pixels:
            return None
        # photometric parameters by weighted linear least squares (two rounds: robust)
        A = np.stack([b for pair in basis for b in pair], axis=-1)[valid]  # (N, 2F)
        y = Ib[valid]
        wts = np.ones(npx)
        for _ in range(2):
            Aw = A * wts[:, None]
            coef = np.linalg.solve(Aw.T @ A + 1e-6 * np.eye(A.shape[1]), Aw.T @ y)
            r = A @ coef - y
            med = float(np.median(r))
            s = max(1.4826 * float(np.median(np.abs(r - med))), cfg.min_sigma)
            z = (r - med) / (TUKEY_C * s)
            wts = np.where(np.abs(z) < 1.0, (1.0 - z * z) ** 2, 0.0)
        Mfull = np.tensordot(np.stack([b for pair in basis for b in pair], axis=-1), coef, 1)
        Mfull = Mfull.astype(np.float32)
        m_v = Mfull[valid]
        rms = float(np.sqrt(np.sum(wts * r * r) / max(float(wts.sum()), 1e-9)))
        mc, yc = m_v - m_v.mean(), y - y.mean()
        ncc = float(mc @ yc / max(np.sqrt((mc @ mc) * (yc @ yc)), 1e-9))
        if not compute_step:
            return np.zeros(6), ncc, rms, npx
        gx = (
            cv2.Sobel(Mfull, cv2.CV_32F, 1, 0, ksize=3) / 8.0
            + cv2.Sobel(Ib, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        )
        gy = (
            cv2.Sobel(Mfull, cv2.CV_32F, 0, 1, ksize=3) / 8.0
            + cv2.Sobel(Ib, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        )
        gu = 0.5 * gx[valid].astype(float)
        gv = 0.5 * gy[valid].astype(float)
        iz = 1.0 / rd.depth[valid]
        vy, vx = np.nonzero(valid)
        x = (vx + x0 - K.u0) / K.px
        yy = (vy + y0 - K.v0) / K.py
        px, py = K.px, K.py
        J = np.empty((npx, 6))
        # J = -(gu L_u[0] + gv L_u[1]),  L_u = diag(px, py) L_x
        J[:, 0] = -(gu * (-px * iz))
        J[:, 1] = -(gv * (-py * iz))
        J[:, 2] = -(gu * px * x * iz + gv * py * yy * iz)
        J[:, 3] = -(gu * px * x * yy + gv * py * (1.0 + yy * yy))
        J[:, 4] = -(gu * (-px * (1.0 + x * x)) + gv * (-py * x * yy))
        J[:, 5] = -(gu * px * yy + gv * (-py * x))
        JW = J * wts[:, None]
        H = JW.T @ J + 1e-9 * np.eye(6)
        g = JW.T @ r
        try:
            v = -np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            return None
        return v, ncc, rms, npx
