"""Robust virtual visual servoing (VVS): the pose that best explains tracked features.

Comport, Marchand, Pressigout, Chaumette 2006 ("Real-time markerless tracking for augmented
reality: the virtual visual servoing framework"), as ViSP's ``vpMbEdgeKltTracker``: a virtual
camera is servoed until the model's projection matches the image features.

Features (all residuals in pixels)
---------------------------------
* edge site i (moving edges): the signed distance of the measured image point m_i to the
  projection of its 3D model line through the projected end points a, b:
  ``r_i = n^T (m_i - a)``,  ``n = J (b - a) / |b - a|``,  ``J = [[0, -1], [1, 0]]``;
* KLT point j: ``r_j = pi(cMo oX_j) - m_j`` (2 rows), ``pi`` the pinhole projection.

Interaction matrices: for the camera moving with the twist ``v = (v, w)`` (camera frame),
a point ``cX = (X, Y, Z)`` with ``x = X/Z, y = Y/Z`` moves as ``d(x, y)/dt = L_x v`` with the
classical (Chaumette & Hutchinson 2006)

    L_x = [[-1/Z, 0, x/Z, x y, -(1 + x^2), y],
           [0, -1/Z, y/Z, 1 + y^2, -x y, -x]],

in pixels ``L_u = diag(px, py) L_x``. The edge rows follow by the chain rule through a and b.

Pose update (ViSP ``vpExponentialMap::direct``): with the stacked residual r, Jacobian L and
M-estimator weights W (Tukey, scale = 1.4826 MAD),

    v = -(L^T W L + mu diag(L^T W L))^-1 L^T W r,    cMo <- exp(v)^-1 cMo,

Levenberg-Marquardt damping ``mu`` (0 gives Gauss-Newton). An optional prior
``E_p = sum_k wp_k delta_k^2`` on the accumulated motion ``delta`` from the start pose adds
``diag(wp)`` to ``L^T W L`` and ``wp delta`` to the gradient (tracking: the previous pose).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import skew

TUKEY_C = 4.6851  # 95% efficiency under Gaussian noise


def exp_se3(v: np.ndarray) -> np.ndarray:
    """(4, 4) ``exp([v])`` of the twist v = (v, w) (6,) [m, rad]:

    ``R = exp([w]x)``, ``t = V v`` with
    ``V = I + (1 - cos th)/th^2 [w]x + (th - sin th)/th^3 [w]x^2``.
    """
    v = np.asarray(v, dtype=float)
    u, w = v[:3], v[3:]
    th = float(np.linalg.norm(w))
    W = skew(w)
    W2 = W @ W
    if th < 1e-8:
        R = np.eye(3) + W + 0.5 * W2
        V = np.eye(3) + 0.5 * W + W2 / 6.0
    else:
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th**2
        c = (th - np.sin(th)) / th**3
        R = np.eye(3) + a * W + b * W2
        V = np.eye(3) + b * W + c * W2
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = V @ u
    return M


def apply_twist(cMo: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``exp(v)^-1 cMo``: the pose seen by the camera after it moved by ``v``."""
    E = exp_se3(v)
    R, t = E[:3, :3], E[:3, 3]
    Einv = np.eye(4)
    Einv[:3, :3] = R.T
    Einv[:3, 3] = -R.T @ t
    return Einv @ cMo


def point_interaction(cX: np.ndarray, K: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of camera-frame points cX (N, 3) and their (N, 2, 6) interaction
    matrices ``L_u = diag(px, py) L_x`` [px per (m, rad)]."""
    iz = 1.0 / cX[:, 2]
    x = cX[:, 0] * iz
    y = cX[:, 1] * iz
    L = np.empty((len(cX), 2, 6))
    px, py = K.px, K.py
    L[:, 0, 0] = -px * iz
    L[:, 0, 1] = 0.0
    L[:, 0, 2] = px * x * iz
    L[:, 0, 3] = px * x * y
    L[:, 0, 4] = -px * (1.0 + x * x)
    L[:, 0, 5] = px * y
    L[:, 1, 0] = 0.0
    L[:, 1, 1] = -py * iz
    L[:, 1, 2] = py * y * iz
    L[:, 1, 3] = py * (1.0 + y * y)
    L[:, 1, 4] = -py * x * y
    L[:, 1, 5] = -py * x
    uv = np.empty((len(cX), 2))
    uv[:, 0] = px * x + K.u0
    uv[:, 1] = py * y + K.v0
    return uv, L


def edge_residuals(
    cMo: np.ndarray,
    P0: np.ndarray,
    P1: np.ndarray,
    m: np.ndarray,
    K: CameraIntrinsics,
) -> tuple[np.ndarray, np.ndarray]:
    """Point-to-line distances (N,) [px] and Jacobian (N, 6) [px per (m, rad)].

    ``P0``, ``P1`` (N, 3): end points in o of the model line of each site; ``m`` (N, 2): the
    measured sites [px]. ``r = n^T (m - a)``; with ``u = b - a``, ``l = |u|``,
    ``f = (m - a)^T J u``: ``df/da = -J u - J^T (m - a)``, ``df/db = J^T (m - a)``,
    ``dl/db = -dl/da = u / l`` and ``dr = df / l - f dl / l^2``.
    """
    R, t = cMo[:3, :3], cMo[:3, 3]
    n = len(m)
    uv, L = point_interaction(np.concatenate([P0, P1]) @ R.T + t, K)
    a, b = uv[:n], uv[n:]
    La, Lb = L[:n], L[n:]
    u = b - a
    l = np.maximum(np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2), 1e-9)
    d = m - a
    # J u = (-u_y, u_x); J^T d = (d_y, -d_x)
    f = -d[:, 0] * u[:, 1] + d[:, 1] * u[:, 0]
    r = f / l
    il = 1.0 / l
    c = f * il * il * il  # f / l^3
    # dr/db = J^T d / l - f u / l^3 ; dr/da = (-J u - J^T d) / l + f u / l^3
    gb0 = d[:, 1] * il - c * u[:, 0]
    gb1 = -d[:, 0] * il - c * u[:, 1]
    ga0 = u[:, 1] * il - gb0
    ga1 = -u[:, 0] * il - gb1
    Jr = (
        ga0[:, None] * La[:, 0]
        + ga1[:, None] * La[:, 1]
        + gb0[:, None] * Lb[:, 0]
        + gb1[:, None] * Lb[:, 1]
    )
    return r, Jr


def point_residuals(
    cMo: np.ndarray, oX: np.ndarray, m: np.ndarray, K: CameraIntrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """Reprojection errors (2N,) [px] ``pi(cMo oX) - m`` and Jacobian (2N, 6)."""
    R, t = cMo[:3, :3], cMo[:3, 3]
    uv, L = point_interaction(oX @ R.T + t, K)
    return (uv - m).reshape(-1), L.reshape(-1, 6)


def _median(x: np.ndarray) -> float:
    """Median of a 1-D array (``np.partition``, no NaN checks)."""
    n = len(x)
    h = n // 2
    part = np.partition(x, h)
    if n % 2:
        return float(part[h])
    return 0.5 * float(part[:h].max() + part[h])  # the (h-1)-th is the largest below


_SMALL = 8  # tukey_weights of at most this many residuals in scalar arithmetic (same values)


def _median_list(x: list[float]) -> float:
    """Median of a non-empty list (the same value as :func:`_median`)."""
    s = sorted(x)
    h = len(s) // 2
    return s[h] if len(s) % 2 else 0.5 * (s[h - 1] + s[h])


def _tukey_list(r: list[float], min_sigma: float) -> list[float]:
    """:func:`tukey_weights` of a few residuals, operation for operation in floats."""
    med = _median_list(r)
    sigma = max(1.4826 * _median_list([abs(x - med) for x in r]), min_sigma)
    c = TUKEY_C * sigma
    out = []
    for x in r:
        z = (x - med) / c
        z *= z
        out.append(0.0 if z >= 1.0 else (1.0 - z) * (1.0 - z))
    return out


def tukey_weights(r: np.ndarray, min_sigma: float) -> np.ndarray:
    """Tukey biweight ``w = (1 - (r/c)^2)^2`` for ``|r| < c``, else 0, where
    ``c = 4.6851 sigma`` and ``sigma = max(1.4826 median|r - median r|, min_sigma)``
    (ViSP ``vpRobust``)."""
    if r.size == 0:
        return np.ones(0)
    if r.size <= _SMALL:
        return np.array(_tukey_list(r.tolist(), min_sigma))
    med = _median(r)
    sigma = max(1.4826 * _median(np.abs(r - med)), min_sigma)
    z = (r - med) / (TUKEY_C * sigma)
    z *= z
    w = 1.0 - z
    w *= w
    w[z >= 1.0] = 0.0  # |z| >= 1 exactly when z^2 >= 1 (rounding is monotonic)
    return w


@dataclass(frozen=True)
class VVSConfig:
    """Virtual visual servoing settings (ViSP ``vpMbTracker`` defaults where they apply)."""

    max_iterations: int = 15  # ViSP setMaxIter default 30; converges in < 8 from a frame away
    lambda_gain: float = 1.0  # ViSP setLambda default 1
    mu: float = 0.0  # Levenberg-Marquardt damping (relative to the diagonal); 0: Gauss-Newton
    stop_twist: float = 1e-5  # stop when |v| below this [m, rad]
    min_sigma_edge: float = 0.35  # [px] floor of the M-estimator scale for edge sites
    min_sigma_klt: float = 0.5  # [px] floor of the M-estimator scale for KLT points
    klt_weight: float = 1.0  # ViSP hybrid factor (edge factor 1, KLT factor 1)
    max_step_rotation: float = 0.2  # [rad] per iteration
    max_step_translation: float = 0.1  # per iteration, as a fraction of the object's depth
    prior_translation: float = 0.0  # [px^2 / m^2] pull towards the start pose (0: none)
    prior_rotation: float = 0.0  # [px^2 / rad^2] pull towards the start pose (0: none)

    def __post_init__(self) -> None:
        if self.max_iterations < 1 or self.lambda_gain <= 0 or self.mu < 0:
            raise ConfigError(f"invalid VVS config: {self}")


@dataclass(frozen=True)
class VVSResult:
    """Outcome of :func:`solve_pose`."""

    cMo: np.ndarray  # (4, 4)
    edge_weights: np.ndarray  # (N_edge,) final M-estimator weights in [0, 1]
    klt_weights: np.ndarray  # (N_klt,) per point (the lower of its two rows)
    edge_residuals: np.ndarray  # (N_edge,) [px]
    klt_residuals: np.ndarray  # (N_klt,) [px] reprojection error norms
    residual_px: float  # weighted RMS residual [px]
    iterations: int
    covariance: np.ndarray  # (6, 6) (L^T W L)^-1 sigma^2 [m^2, rad^2]


def _twist_inverse(v: list[float]) -> np.ndarray:
    """(4, 4) ``exp([v])^-1`` of the twist ``v = (v, w)`` [m, rad] (as :func:`exp_se3`, in
    scalar arithmetic: ``R = I + a W + b W^2``, ``t = (I + b W + c W^2) v``, the inverse
    ``(R^T, -R^T t)``; ``W^2 = w w^T - th^2 I``)."""
    vx, vy, vz, wx, wy, wz = v
    th2 = wx * wx + wy * wy + wz * wz
    th = math.sqrt(th2)
    if th < 1e-8:
        a, b, c = 1.0, 0.5, 1.0 / 6.0
    else:
        sn = math.sin(th)
        a, b, c = sn / th, (1.0 - math.cos(th)) / th2, (th - sn) / (th2 * th)
    xx, yy, zz = wx * wx - th2, wy * wy - th2, wz * wz - th2  # diagonal of W^2
    xy, xz, yz = wx * wy, wx * wz, wy * wz
    r00, r01, r02 = 1.0 + b * xx, -a * wz + b * xy, a * wy + b * xz
    r10, r11, r12 = a * wz + b * xy, 1.0 + b * yy, -a * wx + b * yz
    r20, r21, r22 = -a * wy + b * xz, a * wx + b * yz, 1.0 + b * zz
    tx = (1.0 + c * xx) * vx + (-b * wz + c * xy) * vy + (b * wy + c * xz) * vz
    ty = (b * wz + c * xy) * vx + (1.0 + c * yy) * vy + (-b * wx + c * yz) * vz
    tz = (-b * wy + c * xz) * vx + (b * wx + c * yz) * vy + (1.0 + c * zz) * vz
    return np.array(
        [
            [r00, r10, r20, -(r00 * tx + r10 * ty + r20 * tz)],
            [r01, r11, r21, -(r01 * tx + r11 * ty + r21 * tz)],
            [r02, r12, r22, -(r02 * tx + r12 * ty + r22 * tz)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


_REL_FLOOR = 1e-9  # damping floor of the normal equations, relative to trace(H) / 6


def _damped_step(
    H: np.ndarray, g: np.ndarray, depth: float, config: VVSConfig
) -> list[float] | None:
    """(6,) Levenberg-Marquardt step ``v = -lambda (H + mu diag(H))^-1 g`` scaled into the
    trust region (at most ``max_step_rotation`` [rad] and ``max_step_translation * depth``
    [m]); None when the system is singular."""
    A = H + config.mu * np.diag(np.diag(H)) if config.mu else H.copy()
    # a floor relative to the mean eigenvalue (as ViSP's pseudo-inverse cuts singular values
    # relative to the largest): a direction the features do not observe gets no step driven
    # by rounding noise up to the trust region; it leaves the fixed point where it was
    A.flat[::7] += 1e-12 + _REL_FLOOR / 6.0 * float(H.trace())
    ok, x = cv2.solve(A, g, flags=cv2.DECOMP_LU)
    if not ok:
        return None
    v = (-config.lambda_gain * x[:, 0]).tolist()
    scale = max(
        math.sqrt(v[3] ** 2 + v[4] ** 2 + v[5] ** 2) / config.max_step_rotation,
        math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) / (config.max_step_translation * depth),
        1.0,
    )
    return [x / scale for x in v]


def _residual_statistics(
    we: np.ndarray, re: np.ndarray, wk: np.ndarray, rk: np.ndarray, H: np.ndarray
) -> tuple[float, np.ndarray]:
    """(weighted RMS residual [px], (6, 6) covariance ``H^-1 rms^2``) at the final pose."""
    wsum = float(we.sum() + 2 * wk.sum())
    ss = float((we * re**2).sum() + (np.repeat(wk, 2) * rk**2).sum())
    rms = float(np.sqrt(ss / wsum)) if wsum > 0 else float("inf")
    A = H.copy()
    A.flat[::7] += 1e-12
    ok, Hinv = cv2.invert(A, flags=cv2.DECOMP_LU)
    if not ok:
        return rms, np.full((6, 6), np.inf)
    return rms, Hinv * min(max(rms, 1e-3), 1e6) ** 2


def _line_runs(P0: np.ndarray, P1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(starts (L,), lid (N,))``: the runs of consecutive sites sharing a model line
    (equal ``P0`` and ``P1`` rows) and each site's run."""
    n = len(P0)
    new = np.empty(n, dtype=bool)
    new[0] = True
    new[1:] = np.any(P0[1:] != P0[:-1], axis=1) | np.any(P1[1:] != P1[:-1], axis=1)
    starts = np.flatnonzero(new)
    return starts, np.cumsum(new) - 1


def _projection_matrix(K: CameraIntrinsics) -> np.ndarray:
    """(12, 14) ``C`` with ``f C = (u, v, L_u row 0, L_u row 1)`` (:func:`point_interaction`)
    for the features ``f = (P / Z, P P^T)`` of a point, ``P = (1, x, y)``, flattened:
    ``(1/Z, x/Z, y/Z, 1, x, y, x, x^2, x y, y, x y, y^2)``."""
    px, py = K.px, K.py
    C = np.zeros((12, 14))
    C[4, 0], C[3, 0] = px, K.u0  # u = px x + u0
    C[5, 1], C[3, 1] = py, K.v0  # v = py y + v0
    # row u: px (-1/Z, 0, x/Z, x y, -(1 + x^2), y)
    C[0, 2], C[1, 4], C[8, 5], C[3, 6], C[7, 6], C[5, 7] = -px, px, px, -px, -px, px
    # row v: py (0, -1/Z, y/Z, 1 + y^2, -x y, -x)
    C[0, 9], C[2, 10], C[3, 11], C[11, 11], C[8, 12], C[4, 13] = -py, py, py, py, -py, -py
    return C


def _project_points(cX: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (M, 2) and interaction matrices (M, 2, 6) of camera-frame points ``cX``
    (M, 3) [m] in one product with ``C`` of :func:`_projection_matrix`."""
    M = len(cX)
    iz = 1.0 / cX[:, 2:]
    P = np.empty((M, 3))
    P[:, 0] = 1.0
    np.multiply(cX[:, :2], iz, out=P[:, 1:])
    F = np.empty((M, 4, 3))
    np.multiply(P, iz, out=F[:, 0])
    np.multiply(P[:, :, None], P[:, None, :], out=F[:, 1:])
    out = F.reshape(M, 12) @ C
    return out[:, :2], out[:, 2:].reshape(M, 2, 6)


_TN = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, -1.0, 0.0]])  # u -> (t, n) l, n = J t


def _line_jacobians(
    uv: np.ndarray, L: np.ndarray, nl: int, ref: np.ndarray, jacobian: bool = True
) -> np.ndarray:
    """Lines through projected ends ``a_l = uv[2 l]``, ``b_l = uv[2 l + 1]`` [px] with the
    ends' interaction matrices ``L[:2 nl]`` (2 nl, 2, 6), in that order.

    Returns ``[D | q]`` (nl, 3, 7) (only ``q`` filled unless ``jacobian``): a pixel ``m`` is
    at the signed distance ``r = q . h`` [px] of its line, ``h = (m - ref, 1)``, ``ref``
    (nl, 2) [px] a fixed point per line (it keeps the moments small), and ``dr/dv = h^T D``.
    With ``u = b - a``, ``l = |u|``, ``t = u / l``, ``n = J t``, ``a' = a - ref``:
    ``q = (n, -n . a')``. The normal turns by ``dn = -t n^T (db - da) / l``, so with
    ``n_a = n^T L_a``, ``n_b = n^T L_b`` (6,) and ``lambda = (m - a) . t / l = p . h``,
    ``p = (t, -a' . t) / l``, the site moves as the ends interpolated at ``lambda``:
    ``dr = -(n_a + lambda (n_b - n_a))``, i.e. ``D = -p (n_b - n_a)^T - e_3 n_a^T``.
    """
    ab = uv[: 2 * nl].reshape(nl, 2, 2)
    a = ab[:, 0] - ref
    u = ab[:, 1] - ab[:, 0]
    il = 1.0 / np.sqrt(np.maximum((u * u).sum(axis=1), 1e-18))[:, None, None]
    tn = (u @ _TN).reshape(nl, 2, 2) * il  # rows t, n
    pq = np.empty((nl, 2, 3))  # rows p l, q
    pq[:, :, :2] = tn
    np.negative(tn @ a[:, :, None], out=pq[:, :, 2:])
    Dq = np.empty((nl, 3, 7))
    Dq[:, :, 6] = pq[:, 1]
    if jacobian:
        nab = (tn[:, 1:2, None, :] @ L[: 2 * nl].reshape(nl, 2, 2, 6))[:, :, 0]  # (nl, 2, 6)
        np.multiply(
            (pq[:, 0] * -il[:, 0])[:, :, None],
            (nab[:, 1] - nab[:, 0])[:, None, :],
            out=Dq[:, :, :6],
        )
        Dq[:, 2, :6] -= nab[:, 0]
    return Dq


@dataclass(frozen=True)
class _EdgeLines:
    """The edge sites of one solve grouped by model line (:func:`solve_pose`)."""

    starts: np.ndarray  # (L,) index of each line's first site
    lid: np.ndarray  # (N,) each site's line
    ref: np.ndarray  # (L, 2) [px] each line's first site: the origin of its moments
    h: np.ndarray  # (N, 3) (m - ref, 1) per site
    hh: np.ndarray  # (N, 9) h h^T per site, flattened
    ends: np.ndarray  # (L, 2, 3) [m] each line's end points in o

    def residuals(self, Dq: np.ndarray) -> np.ndarray:
        """(N,) [px] the sites' residuals ``q_l . h_i`` from the lines' ``[D | q]``."""
        return (self.h * Dq[self.lid, :, 6]).sum(axis=1)

    def normal_matrix(self, Dq: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(7, 7) ``sum_l [D_l | q_l]^T S_l [D_l | q_l]`` with the sites' weights ``w``:
        ``[[L^T W L, L^T W r], [., r^T W r]]`` of the stacked edge residuals."""
        S = np.add.reduceat(self.hh * w[:, None], self.starts).reshape(-1, 3, 3)
        return Dq.reshape(-1, 7).T @ (S @ Dq).reshape(-1, 7)


def _edge_lines(
    P0: np.ndarray | None,
    P1: np.ndarray | None,
    m: np.ndarray | None,
    line: np.ndarray | None,
) -> _EdgeLines:
    """:class:`_EdgeLines` of the sites ``m`` (N, 2) [px] on the model lines ``P0``-``P1``
    (N, 3) [m]; ``line`` (N,) the sites' line ids, None: told apart by their end points."""
    ne = 0 if m is None else len(m)
    if not ne:
        starts, lid = np.zeros(0, int), np.zeros(0, int)
    elif line is not None:
        new = np.empty(ne, dtype=bool)
        new[0] = True
        np.not_equal(line[1:], line[:-1], out=new[1:])
        starts, lid = np.flatnonzero(new), np.cumsum(new) - 1
    else:
        starts, lid = _line_runs(P0, P1)  # type: ignore[arg-type]
    ref = m[starts] if ne else np.zeros((0, 2))  # type: ignore[index]
    h = np.ones((ne, 3))
    if ne:
        h[:, :2] = m - ref[lid]  # type: ignore[operator]
    hh = (h[:, :, None] * h[:, None, :]).reshape(ne, 9)
    ends = np.empty((len(starts), 2, 3))
    if ne:
        ends[:, 0] = P0[starts]  # type: ignore[index]
        ends[:, 1] = P1[starts]  # type: ignore[index]
    return _EdgeLines(starts, lid, ref, h, hh, ends)


def solve_pose(
    cMo0: np.ndarray,
    K: CameraIntrinsics,
    edge_P0: np.ndarray | None = None,
    edge_P1: np.ndarray | None = None,
    edge_m: np.ndarray | None = None,
    klt_X: np.ndarray | None = None,
    klt_m: np.ndarray | None = None,
    config: VVSConfig | None = None,
    edge_line: np.ndarray | None = None,
) -> VVSResult:
    """Robust Gauss-Newton / Levenberg-Marquardt VVS from ``cMo0`` on edges and KLT points.

    ``edge_line`` (N,): an id of each site's model line (e.g. ``EdgeSites.line``); None:
    the lines are told apart by their end points.

    The edge sites of one model line share its projected ends: per line ``l`` the residual
    is ``r_i = q_l . h_i`` with ``h_i = (m_i - ref_l, 1)`` and the Jacobian ``h_i^T D_l``
    (:func:`_line_jacobians`), so ``L^T W L`` and ``L^T W r`` are, with the weighted
    moments ``S_l = sum_i w_i h_i h_i^T``, the blocks of ``sum_l [D_l | q_l]^T S_l
    [D_l | q_l]`` (the same normal equations as stacking :func:`edge_residuals`; the KLT
    rows ``[L | r]`` add theirs). Sites of one line must be consecutive (else a line counts
    as several, which is still exact)."""
    cfg = config or VVSConfig()
    ne = 0 if edge_m is None else len(edge_m)
    nk = 0 if klt_m is None else len(klt_m)
    cMo = np.array(cMo0, dtype=float)
    we = np.ones(ne)
    wk = np.ones(nk)
    re = np.zeros(ne)
    rk = np.zeros(2 * nk)
    H = np.eye(6)
    it = 0
    wp = np.array([cfg.prior_translation] * 3 + [cfg.prior_rotation] * 3)
    prior = bool(wp.any())
    acc = np.zeros(6)  # accumulated twist from the start pose (first order)
    lines = _edge_lines(edge_P0, edge_P1, edge_m, edge_line)
    nl = len(lines.starts)
    X = np.concatenate([lines.ends.reshape(-1, 3), np.zeros((0, 3)) if klt_X is None else klt_X])
    C = _projection_matrix(K)
    Jk = np.empty((2 * nk, 7))  # KLT rows [L | r]

    def project(jacobian: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels and interaction matrices of ``X`` (line ends a, b interleaved, then the
        KLT anchors) at ``cMo``, and the lines' ``[D | q]`` (:func:`_line_jacobians`)."""
        uv, L = _project_points(X @ cMo[:3, :3].T + cMo[:3, 3], C)
        return uv, L, _line_jacobians(uv, L, nl, lines.ref, jacobian)

    for it in range(1, cfg.max_iterations + 1):  # noqa: B007
        if not ne and not nk:
            break
        uv, L, Dq = project()
        Ha = np.zeros((7, 7))
        if ne:
            re = lines.residuals(Dq)
            we = tukey_weights(re, cfg.min_sigma_edge)
            Ha = lines.normal_matrix(Dq, we)
        if nk:
            rk = (uv[2 * nl :] - klt_m).reshape(-1)
            Jk[:, :6] = L[2 * nl :].reshape(-1, 6)
            Jk[:, 6] = rk
            wk = tukey_weights(rk, cfg.min_sigma_klt).reshape(-1, 2).min(axis=1)
            Ha = Ha + (Jk * (cfg.klt_weight * np.repeat(wk, 2))[:, None]).T @ Jk
        H, g = Ha[:6, :6], Ha[:6, 6:]
        if prior:
            # Tikhonov prior E_p = sum wp (delta)^2 on the motion from the start pose: it keeps
            # weakly observed directions (the yaw of a face seen head-on) where they were
            H = H + np.diag(wp)
            g = g + (wp * acc)[:, None]
        v = _damped_step(H, g, max(float(cMo[2, 3]), 1e-3), cfg)
        if v is None:
            break
        if prior:
            acc = acc + v
        cMo = _twist_inverse(v) @ cMo
        if math.sqrt(sum(x * x for x in v)) < cfg.stop_twist:
            break
    # Final residuals at the returned pose.
    if ne or nk:
        uv, _, Dq = project(jacobian=False)
        if ne:
            re = lines.residuals(Dq)
        if nk:
            rk = (uv[2 * nl :] - klt_m).reshape(-1)
    rms, cov = _residual_statistics(we, re, wk, rk, np.ascontiguousarray(H))
    return VVSResult(
        cMo=cMo,
        edge_weights=we,
        klt_weights=wk,
        edge_residuals=re,
        klt_residuals=np.linalg.norm(rk.reshape(-1, 2), axis=1) if nk else np.zeros(0),
        residual_px=rms,
        iterations=it,
        covariance=cov,
    )
