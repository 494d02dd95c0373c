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

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from perception.box_model import BoxModel
from perception.vvs import TUKEY_C, _median, apply_twist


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


@dataclass(frozen=True)
class Linearisation:
    """Residual and Jacobian of the alignment at one pose (:meth:`PhotometricAligner.linearise`)."""

    box: tuple[int, int, int, int]  # (x0, y0, x1, y1) region of interest [px]
    valid: np.ndarray  # (h, w) bool pixels used
    coef: np.ndarray  # (2 x faces,) photometric parameters (a_k, b_k) per face
    r: np.ndarray  # (N,) [grey levels] M - I_sigma at the used pixels
    weights: np.ndarray  # (N,) Tukey weights of r
    J: np.ndarray | None  # (N, 6) dr/dv [grey levels per (m, rad)] for cMo <- exp(v)^-1 cMo
    A: np.ndarray  # (N, 2F) photometric basis of the faces present
    y: np.ndarray  # (N,) [grey levels] the blurred image I_sigma at the used pixels


@dataclass
class _Render:
    """Model appearance of the region of interest at one pose."""

    x0: int
    y0: int
    covered: np.ndarray  # (h, w) bool: a face covers the pixel by at least a half
    faces: list[int]  # faces present
    coverage: list[np.ndarray]  # per present face: (h, w) float32 pixel coverage c_k in [0, 1]
    layers: list[np.ndarray]  # per present face: (h, w) float32 texture T_k (extended outside)
    # per present face, when rendered with gradients: (grad_u c_k, grad_u T_k, Z_k), each
    # gradient a pair of (h, w) arrays (d/du, d/dv) [1/px], Z_k [m] the depth of face k's plane
    # (0 where the ray misses it)
    grads: list[tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray], np.ndarray]]
    # the same, stacked over the present faces: coverage and texture (F, h, w) float32, and
    # with gradients (grad_u c, grad_u T) (F, 2, h, w) float32, the depths Z_k and their
    # inverses 1 / Z_k (0 where the ray misses) (F, h, w): keys cov, tex, gc, gt, Z, iZ
    stacks: dict[str, np.ndarray] = field(default_factory=dict)
    # (the largest coverage per pixel (h, w), the faces' depths Z (F, h, w)) for ``face``
    # and ``depth``, worked out when first read (the alignment reads neither)
    _best_z: tuple[np.ndarray, np.ndarray] | None = None
    _face_depth: tuple[np.ndarray, np.ndarray] | None = None

    def _face_and_depth(self) -> tuple[np.ndarray, np.ndarray]:
        if self._face_depth is None:
            if self._best_z is None or not self.faces:
                face = np.full(self.covered.shape, -1, np.int8)
                self._face_depth = face, np.zeros(self.covered.shape)
            else:
                best, Z = self._best_z
                j = np.argmax(self.stacks["cov"], axis=0)  # the first of equal coverages
                face = np.array(self.faces)[j].astype(np.int8)
                face[~self.covered] = -1
                depth = np.where(best > 0, np.take_along_axis(Z, j[None], 0)[0], 0.0)
                self._face_depth = face, depth
        return self._face_depth

    @property
    def face(self) -> np.ndarray:
        """(h, w) int8 face index of the largest coverage per pixel, -1 off the box."""
        return self._face_and_depth()[0]

    @property
    def depth(self) -> np.ndarray:
        """(h, w) [m] depth Z of that face's point seen at each pixel (0 off the box)."""
        return self._face_and_depth()[1]

    @property
    def tex(self) -> np.ndarray:
        """(h, w) float32 coverage-weighted model grey level ``sum_k c_k T_k``."""
        out = np.zeros(self.covered.shape, np.float32)
        for c, t in zip(self.coverage, self.layers):
            out += c * t
        return out


def _empty_render(x0: int, y0: int, h: int, w: int) -> _Render:
    """A render with no face in the box."""
    return _Render(x0, y0, np.zeros((h, w), bool), [], [], [], [])


_NEXT = np.array([1, 2, 3, 0])  # the next corner of a quadrilateral


def _edge_ramps(
    q: np.ndarray, us: np.ndarray, vs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nrm (F, 4, 2), ramps (F, 4, h, w), cov (F, h, w)) of the projected quadrilaterals
    ``q`` (F, 4, 2) [px] over the pixel columns ``us`` (1, w) and rows ``vs`` (h, 1): the
    unit inward normals of the edge lines, ``clip(1/2 + d_i, 0, 1)`` of each pixel's signed
    distance d_i to edge i, and their product, the face's coverage (see ``render``)."""
    e = q[:, _NEXT] - q  # (F, 4, 2) edge vectors
    nrm = np.empty_like(e)
    nrm[..., 0] = -e[..., 1]
    nrm[..., 1] = e[..., 0]
    nrm /= np.maximum(np.sqrt(e[..., 0] ** 2 + e[..., 1] ** 2), 1e-9)[..., None]
    d = q.mean(axis=1, keepdims=True) - q
    inward = nrm[..., 0] * d[..., 0] + nrm[..., 1] * d[..., 1] < 0
    nrm[inward] = -nrm[inward]
    n0 = nrm[..., 0][..., None, None].astype(np.float32)  # (F, 4, 1, 1)
    n1 = nrm[..., 1][..., None, None].astype(np.float32)
    c_edge = (0.5 - (nrm * q).sum(-1))[..., None, None].astype(np.float32)
    ramps = n0 * us + n1 * vs + c_edge  # (F, 4, h, w): 1/2 + signed distance [px]
    np.clip(ramps, 0.0, 1.0, out=ramps)
    cov = ramps[:, 0] * ramps[:, 1] * ramps[:, 2] * ramps[:, 3]
    return nrm, ramps, cov


@functools.cache
def _ridge(n: int, eps: float) -> np.ndarray:
    """``eps`` x the (n, n) identity (read only: shared by every call)."""
    out = eps * np.eye(n)
    out.flags.writeable = False
    return out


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
        self._cell_grads: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        # face planes n_k . X = e_k in o; in-plane axes for the inside test
        self._normal = np.array([f.normal for f in model.faces])
        self._e = np.array([f.normal @ f.centre for f in model.faces])
        self._corners = model.points[np.array([f.corners for f in model.faces])]  # (6, 4, 3)
        # cell coordinates s = P . c / |c|^2 - P_0 . c / |c|^2 (likewise t), per face
        axes = np.array([[f.cell_s, f.cell_t] for f in model.faces])  # (6, 2, 3)
        n2 = np.einsum("kij,kij->ki", axes, axes)  # (6, 2)
        self._cell_axes = axes / n2[..., None]
        self._cell_c0 = -np.einsum(
            "kj,kij->ki", np.array([f.cell_origin for f in model.faces]), axes
        )
        self._cell_c0 /= n2

    # ------------------------------------------------------------------ rendering
    def _cell(self, k: int, sigma_texel: float) -> np.ndarray:
        """Face ``k``'s grey cell blurred by ~``sigma_texel`` (quantised to 2^(i/4))."""
        if sigma_texel < 0.35:
            return self._cells[k]
        q = round(4.0 * math.log2(sigma_texel))
        hit = self._blurred.get((k, q))
        if hit is None:
            hit = cv2.GaussianBlur(self._cells[k], (0, 0), 2.0 ** (q / 4.0))
            if len(self._blurred) > 256:
                self._blurred.clear()
            self._blurred[(k, q)] = hit
        return hit

    def _gradient_cells(self, k: int, sigma_texel: float) -> tuple[np.ndarray, np.ndarray]:
        """Sobel gradients / 8 [grey levels per texel] (d/ds, d/dt) of :meth:`_cell`."""
        key = (k, -99 if sigma_texel < 0.35 else round(4.0 * math.log2(sigma_texel)))
        hit = self._cell_grads.get(key)
        if hit is None:
            cell = self._cell(k, sigma_texel)
            hit = (
                cv2.Sobel(cell, cv2.CV_32F, 1, 0, ksize=3) / 8.0,
                cv2.Sobel(cell, cv2.CV_32F, 0, 1, ksize=3) / 8.0,
            )
            if len(self._cell_grads) > 256:
                self._cell_grads.clear()
            self._cell_grads[key] = hit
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

    def texel_sigmas(self, cMo: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
        """(faces,) texture pre-filter [texels] at ``cMo``: ``texel_blur`` x footprint."""
        return np.array(
            [self.config.texel_blur * self._footprint(k, cMo, K) for k in range(len(self._cells))]
        )

    def roi(self, cMo: np.ndarray, K: CameraIntrinsics, pad: int) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) pixel box around the projected corners, ``pad`` wider, clipped."""
        cX = self.model.points @ cMo[:3, :3].T + cMo[:3, 3]
        z = cX[:, 2]
        if not z.min() > 0.02 or not np.isfinite(cX).all():
            return 0, 0, 0, 0
        u = K.px * cX[:, 0] / z + K.u0
        v = K.py * cX[:, 1] / z + K.v0
        x0 = max(0, math.floor(u.min()) - pad)
        y0 = max(0, math.floor(v.min()) - pad)
        x1 = min(K.width, math.ceil(u.max()) + pad + 1)
        y1 = min(K.height, math.ceil(v.max()) + pad + 1)
        return x0, y0, max(x0, x1), max(y0, y1)

    def render(
        self,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        box: tuple[int, int, int, int],
        gradients: bool = False,
        texel_sigma: np.ndarray | None = None,
    ) -> _Render:
        """Ray-cast the visible faces into the pixel box ``box`` = (x0, y0, x1, y1).

        With the ray ``(x, y, 1)``: ``Z = e_c / (n_c . (x, y, 1))`` and the cell coordinate
        ``s = (R^T (Z ray - t) - P_0) . c_s / |c_s|^2 = Z (ray . R c_s) / |c_s|^2 + const``
        (likewise t): all per-pixel work is on arrays (faces, h, w), all visible faces at once.

        Face k covers the pixel u by the anti-aliased fraction

            c_k(u) = prod_i clip(1/2 + d_i(u), 0, 1),

        ``d_i`` the signed distance [px] of u to the i-th edge of the face's projected
        quadrilateral (positive inside): a box filter of the face indicator across each edge,
        so that the model moves continuously with the pose (a point-sampled mask jumps by whole
        pixels, and those jumps swamp the weakly observed directions of a small box). Two
        visible faces sharing an edge sum to 1 along it.

        With ``gradients`` the image gradients of c_k (analytic, from the edge normals) and of
        T_k (the chain rule ``grad_u T = (d(s, t)/du)^T grad_(s,t) T`` through the cell's own
        gradient, exact for the pre-filtered texture) are returned too:
        ``grad c = sum_i n_i 1[0 < 1/2 + d_i < 1] prod_(j != i) clip(1/2 + d_j)``; with
        ``g = a . (x, y, 1)`` and ``den = n_c . (x, y, 1)``, ``s = e_c g / den + s_0`` gives
        ``ds/du = e_c (a_x den - g n_x) / (px den^2)`` (likewise v, and t). ``texel_sigma``
        (per face [texels]) fixes the texture pre-filter (default: :meth:`texel_sigmas` at
        ``cMo``); :meth:`refine` holds it during an alignment so that the model is a smooth
        function of the pose (the quantised pre-filter would jump)."""
        x0, y0, x1, y1 = box
        h, w = y1 - y0, x1 - x0
        R, t = cMo[:3, :3], cMo[:3, 3]
        # per-pixel arrays in float32 (texel coordinates to ~1e-5 texel): half the memory
        # traffic of float64, which is what the render's time is
        us = np.arange(x0, x1, dtype=np.float32)[None, :]  # (1, w) [px]
        vs = np.arange(y0, y1, dtype=np.float32)[:, None]  # (h, 1) [px]
        xs = (us - np.float32(K.u0)) / np.float32(K.px)
        ys = (vs - np.float32(K.v0)) / np.float32(K.py)
        ks, q = self._projected_faces(cMo, K)
        if len(ks) == 0:
            return _empty_render(x0, y0, h, w)
        nrm, ramps, cov = _edge_ramps(q, us, vs)
        nc, ec, den, Z = self._plane_depths(ks, R, t, xs, ys)
        hit = Z > 0
        cov[~hit] = 0.0
        keep = np.any(cov > 0, axis=(1, 2))
        if not keep.all():
            ks, cov, Z, hit, den, ramps, nrm = (a[keep] for a in (ks, cov, Z, hit, den, ramps, nrm))
            ec, nc = ec[keep], nc[keep]
        if len(ks) == 0:
            return _empty_render(x0, y0, h, w)
        A, g_st, m_st = self._texel_coordinates(ks, R, t, xs, ys, Z)
        sig = self.texel_sigmas(cMo, K) if texel_sigma is None else texel_sigma
        tex = np.empty(cov.shape, np.float32)
        for i, k in enumerate(ks.tolist()):
            cv2.remap(
                self._cell(k, float(sig[k])),
                m_st[i, 0],
                m_st[i, 1],
                cv2.INTER_LINEAR,
                dst=tex[i],
                borderMode=cv2.BORDER_REPLICATE,
            )
        tex[cov <= 0] = 0.0
        grads: list = []
        if gradients:
            grads = self._gradients(ks, sig, m_st, ramps, nrm, hit, Z, den, ec, nc, g_st, A, K)
        best = cov.max(axis=0)
        stacks = {"cov": cov, "tex": tex}
        if gradients:
            stacks.update(zip(("gc", "gt", "Z", "iZ"), self._grad_stacks))
        covered = best >= 0.5
        return _Render(x0, y0, covered, ks.tolist(), list(cov), list(tex), grads, stacks, (best, Z))

    def _projected_faces(
        self, cMo: np.ndarray, K: CameraIntrinsics
    ) -> tuple[np.ndarray, np.ndarray]:
        """(ks, q): the faces facing the camera more than ``min_cos`` with every corner in
        front of it, and their corners in the image (F, 4, 2) [px]."""
        R, t = cMo[:3, :3], cMo[:3, 3]
        ks = np.nonzero(self.model.face_cosines(cMo) > self.config.min_cos)[0]
        cX = self._corners[ks] @ R.T + t  # (F, 4, 3) face corners in the camera
        ks = ks[np.all(cX[..., 2] > 1e-3, axis=1)]
        cX = self._corners[ks] @ R.T + t
        q = np.stack(
            [K.px * cX[..., 0] / cX[..., 2] + K.u0, K.py * cX[..., 1] / cX[..., 2] + K.v0], -1
        )
        return ks, q

    def _plane_depths(
        self, ks: np.ndarray, R: np.ndarray, t: np.ndarray, xs: np.ndarray, ys: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(n_c (F, 3), e_c (F, 1, 1), den, Z (F, h, w)), float32: each face plane's depth
        along the rays, ``Z = e_c / den``, ``den = n_c . (x, y, 1)``; -1 where a ray misses
        its front."""
        nc = self._normal[ks] @ R.T  # (F, 3)
        ec = (self._e[ks] + nc @ t)[:, None, None].astype(np.float32)
        nc = nc.astype(np.float32)
        den = xs * nc[:, 0, None, None] + ys * nc[:, 1, None, None] + nc[:, 2, None, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            Z = np.where(den < -1e-9, ec / den, np.float32(-1.0))  # (F, h, w) [m]
        return nc, ec, den, Z

    def _texel_coordinates(
        self,
        ks: np.ndarray,
        R: np.ndarray,
        t: np.ndarray,
        xs: np.ndarray,
        ys: np.ndarray,
        Z: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A (F, 2, 3), g_st (F, 2, h, w), m_st (F, 2, h, w)), float32: the cell axes in
        the camera ``R c / |c|^2``, ``g = A . (x, y, 1)`` and the texel coordinates of each
        pixel's face point, ``(Z g + s_0) n - 1/2`` clipped to the cell (cells of n texels)."""
        A = self._cell_axes[ks] @ R.T  # (F, 2, 3): R c / |c|^2 for s and t
        c0 = (self._cell_c0[ks] - A @ t).astype(np.float32)  # (F, 2)
        A = A.astype(np.float32)
        g_st = xs * A[..., 0, None, None] + ys * A[..., 1, None, None] + A[..., 2, None, None]
        n = self._n
        m_st = (Z[:, None] * g_st + c0[..., None, None]) * np.float32(n) - np.float32(0.5)
        np.clip(m_st, -1.0, n, out=m_st)
        return A, g_st, m_st

    def _gradients(
        self,
        ks: np.ndarray,
        sig: np.ndarray,
        m_st: np.ndarray,
        ramps: np.ndarray,
        nrm: np.ndarray,
        hit: np.ndarray,
        Z: np.ndarray,
        den: np.ndarray,
        ec: np.ndarray,
        nc: np.ndarray,
        g_st: np.ndarray,
        A: np.ndarray,
        K: CameraIntrinsics,
    ) -> list:
        """Per face (grad_u c_k, grad_u T_k, Z_k) of the batched render (see :meth:`render`);
        ``m_st`` (F, 2, h, w) the pixels' texel coordinates."""
        r0, r1, r2, r3 = ramps[:, 0], ramps[:, 1], ramps[:, 2], ramps[:, 3]
        r01, r12, r02 = r0 * r1, r1 * r2, r0 * r2
        others = np.stack([r12 * r3, r02 * r3, r01 * r3, r01 * r2], 1)  # (F, 4, h, w)
        slope = ((ramps > 0) & (ramps < 1) & hit[:, None]) * others
        nf = nrm.astype(np.float32)
        gcu = np.einsum("fi,fihw->fhw", nf[..., 0], slope)
        gcv = np.einsum("fi,fihw->fhw", nf[..., 1], slope)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv2 = np.where(hit, ec / (den * den), 0.0)  # (F, h, w)
        n = self._n
        gtu = np.zeros(Z.shape, np.float32)
        gtv = np.zeros(Z.shape, np.float32)
        ncx, ncy = nc[:, 0, None, None], nc[:, 1, None, None]
        # (2, F, h, w) [grey levels per texel]: the cells' d/ds and d/dt at the pixels
        # (one-channel remaps: OpenCV interpolates float maps of one channel exactly, of two
        # in fixed point)
        gst = np.empty((2, *Z.shape), np.float32)
        for i, k in enumerate(ks.tolist()):
            cells = self._gradient_cells(k, float(sig[k]))
            for a in (0, 1):
                cv2.remap(
                    cells[a],
                    m_st[i, 0],
                    m_st[i, 1],
                    cv2.INTER_LINEAR,
                    dst=gst[a, i],
                    borderMode=cv2.BORDER_CONSTANT,
                )
        for a in (0, 1):  # s, then t
            gcell = gst[a]
            ax, ay = A[:, a, 0, None, None], A[:, a, 1, None, None]
            g = g_st[:, a]
            gtu += gcell * ((n / K.px) * inv2 * (ax * den - g * ncx))  # ds/du [texels/px]
            gtv += gcell * ((n / K.py) * inv2 * (ay * den - g * ncy))
        Zh = np.where(hit, Z, np.float32(0.0))
        iZ = np.zeros(Z.shape, np.float32)  # 1 / Z_k, 0 off the face
        np.divide(np.float32(1.0), Zh, out=iZ, where=Zh > 0)
        gc = np.stack([gcu, gcv], 1)  # (F, 2, h, w)
        gt = np.stack([gtu, gtv], 1)
        self._grad_stacks = (gc, gt, Zh, iZ)
        return [((gc[i, 0], gc[i, 1]), (gt[i, 0], gt[i, 1]), Zh[i]) for i in range(len(ks))]

    # ------------------------------------------------------------------ alignment
    def refine(
        self,
        grey: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        sigmas: tuple[float, ...] | None = None,
        iterations: int | None = None,
        keep_going: Callable[[np.ndarray, float], bool] | None = None,
    ) -> PhotometricResult:
        """Align the textured model to ``grey`` (H, W) float32 from ``cMo``; coarse to fine
        over ``sigmas`` [px] (default: the config's).

        ``keep_going(cMo, ncc)``, when given, is asked after every level but the last with
        the pose and the level's ncc: False abandons the alignment (the result's ``ncc`` is
        NaN), so that a caller comparing hypotheses stops refining one that cannot win."""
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
        texel_sigma = self.texel_sigmas(cMo, K)  # held during the alignment
        for li, sigma in enumerate(levels):
            if li and keep_going is not None and not keep_going(cMo, last[0]):
                return PhotometricResult(cMo, float("nan"), float("nan"), 0, total, False)
            converged = False
            fine = li == len(levels) - 1
            stop = cfg.stop_px if fine else cfg.coarse_stop_px
            for _ in range(n_it):
                step = self._step(grey, cMo, K, sigma, True, texel_sigma)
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
        final = self._step(grey, cMo, K, levels[-1], False, texel_sigma)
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

    def linearise(
        self,
        grey: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        sigma: float,
        jacobian: bool = True,
        box: tuple[int, int, int, int] | None = None,
        valid: np.ndarray | None = None,
        coef: np.ndarray | None = None,
        texel_sigma: np.ndarray | None = None,
    ) -> Linearisation | None:
        """Residual ``r = M - I_sigma`` (and its (N, 6) Jacobian ``dr/dv``) at ``cMo``.

        ``box``, ``valid`` and ``coef`` default to the region of interest of ``cMo``, the
        pixels inside the silhouette and the robust least-squares photometric parameters;
        passing those of another linearisation evaluates the same residual at another pose
        (finite differences). None when too few pixels are usable."""
        cfg = self.config
        if box is None:
            box = self.roi(cMo, K, cfg.pad + int(np.ceil(3.0 * sigma)))
        x0, y0, x1, y1 = box
        if x1 - x0 < 3 or y1 - y0 < 3:
            return None
        rd = self.render(cMo, K, box, gradients=jacobian, texel_sigma=texel_sigma)
        if not rd.faces:
            return None
        img = grey[y0:y1, x0:x1].astype(np.float32)
        blur = (lambda a: cv2.GaussianBlur(a, (0, 0), sigma)) if sigma > 0.05 else (lambda a: a)
        Ib = blur(img)
        h, w = img.shape
        F = len(rd.faces)
        cov, tex = rd.stacks["cov"], rd.stacks["tex"]
        # the photometric basis (c_k T_k, c_k) of the present faces as channels (h, w, 2F),
        # blurred at once
        stack = np.empty((h, w, F, 2), np.float32)
        stack[..., 0] = (cov * tex).transpose(1, 2, 0)
        stack[..., 1] = cov.transpose(1, 2, 0)
        basis = blur(stack.reshape(h, w, 2 * F)).reshape(h, w, 2 * F)
        if valid is None:
            valid = basis[..., 1::2].sum(axis=-1) > 0.995
            valid = cv2.erode(valid.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            valid &= rd.covered
            valid[0] = valid[-1] = False
            valid[:, 0] = valid[:, -1] = False
        npx = int(np.count_nonzero(valid))
        if npx < cfg.min_pixels:
            return None
        cols = [2 * k + j for k in rd.faces for j in (0, 1)]
        A = basis[valid].astype(float)  # (N, 2F) photometric basis, columns ``cols``
        y = Ib[valid].astype(float)
        if coef is None:
            # photometric parameters by weighted linear least squares (two rounds: robust)
            reg = _ridge(2 * F, 1e-6)
            wts = np.ones(npx)
            for _ in range(2):
                Aw = A * wts[:, None]
                c = np.linalg.solve(Aw.T @ A + reg, Aw.T @ y)
                r = A @ c - y
                wts = self._weights(r)
            coef = np.zeros(2 * len(self.model.faces))
            coef[cols] = c
        r = A @ coef[cols] - y
        wts = self._weights(r)
        J = self._jacobian(rd, coef, K, blur, valid) if jacobian else None
        return Linearisation(box, valid, coef, r, wts, J, A, y)

    def _weights(self, r: np.ndarray) -> np.ndarray:
        """Tukey weights of ``r``: scale ``max(1.4826 MAD, min_sigma)`` about the median."""
        med = _median(r)
        s = max(1.4826 * _median(np.abs(r - med)), self.config.min_sigma)
        z = (r - med) / (TUKEY_C * s)
        return np.where(np.abs(z) < 1.0, (1.0 - z * z) ** 2, 0.0)

    def _step(
        self,
        grey: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        sigma: float,
        compute_step: bool,
        texel_sigma: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float, float, int] | None:
        """One variable-projection Gauss-Newton step: (twist (6,), ncc, rms, pixels).

        ``v = -(J_p^T W J_p)^-1 J_p^T W r`` with ``J_p = J - A (A^T W A)^-1 A^T W J``
        (Kaufman's variable projection: the part of J the photometric parameters absorb
        removed), A the photometric basis."""
        lin = self.linearise(grey, cMo, K, sigma, compute_step, texel_sigma=texel_sigma)
        if lin is None:
            return None
        r, wts, npx = lin.r, lin.weights, len(lin.r)
        rms = float(np.sqrt(np.sum(wts * r * r) / max(float(wts.sum()), 1e-9)))
        m_v = r + lin.y
        mc, yc = m_v - m_v.mean(), lin.y - lin.y.mean()
        ncc = float(mc @ yc / max(np.sqrt((mc @ mc) * (yc @ yc)), 1e-9))
        if lin.J is None:
            return np.zeros(6), ncc, rms, npx
        A = lin.A
        Aw = A * wts[:, None]
        J = lin.J - A @ np.linalg.solve(Aw.T @ A + _ridge(A.shape[1], 1e-6), Aw.T @ lin.J)
        JW = J * wts[:, None]
        H = JW.T @ J
        H = H + _ridge(6, 1e-9)
        g = JW.T @ r
        try:
            v = -np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            return None
        return v, ncc, rms, npx

    def _jacobian(
        self,
        rd: _Render,
        coef: np.ndarray,
        K: CameraIntrinsics,
        blur,
        valid: np.ndarray,
    ) -> np.ndarray:
        """(N, 6) derivative of the model ``M = G_sigma * sum_k c_k (a_k T_k + b_k)`` at the
        ``valid`` pixels w.r.t. the camera twist v (``cMo <- exp(v)^-1 cMo``).

        The face k's appearance at a fixed pixel changes as the face moves under it by the
        point flow ``du = L_u(Z_k(u)) v``:

            dM/dv = -G_sigma * sum_k (grad_u [c_k (a_k T_k + b_k)]) L_u(Z_k),

        with ``grad_u [c (a T + b)] = (a T + b) grad c + a c grad T`` (:meth:`_gradients`);
        the blur is applied after the product (the flow varies over the blur support)."""
        h, w = rd.covered.shape
        xs = ((np.arange(rd.x0, rd.x0 + w) - K.u0) / K.px)[None, :].astype(np.float32)
        ys = ((np.arange(rd.y0, rd.y0 + h) - K.v0) / K.py)[:, None].astype(np.float32)
        px, py = K.px, K.py
        ks = np.array(rd.faces)
        c, tex = rd.stacks["cov"], rd.stacks["tex"]
        gc, gt, iz = rd.stacks["gc"], rd.stacks["gt"], rd.stacks["iZ"]  # iz: 1 / Z_k, 0 off it
        a_k = coef[2 * ks][:, None, None].astype(np.float32)
        b_k = coef[2 * ks + 1][:, None, None].astype(np.float32)
        app = a_k * tex + b_k  # (F, h, w)
        ac = a_k * c
        gu = app * gc[:, 0] + ac * gt[:, 0]  # grad_u of each face's appearance
        gv = app * gc[:, 1] + ac * gt[:, 1]
        U, V = gu.sum(0), gv.sum(0)
        Ui, Vi = (gu * iz).sum(0), (gv * iz).sum(0)
        # -(gu L_u[0] + gv L_u[1]) summed over the faces,  L_u = diag(px, py) L_x (perception.vvs)
        D = np.empty((h, w, 6), np.float32)
        D[..., 0] = px * Ui
        D[..., 1] = py * Vi
        D[..., 2] = -(px * xs * Ui + py * ys * Vi)
        D[..., 3] = -(px * xs * ys * U + py * (1.0 + ys * ys) * V)
        D[..., 4] = px * (1.0 + xs * xs) * U + py * xs * ys * V
        D[..., 5] = -(px * ys * U - py * xs * V)
        return blur(D)[valid].astype(float)
