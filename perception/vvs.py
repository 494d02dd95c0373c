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

from dataclasses import dataclass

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
    if n % 2:
        return float(np.partition(x, h)[h])
    part = np.partition(x, (h - 1, h))
    return 0.5 * float(part[h - 1] + part[h])


def tukey_weights(r: np.ndarray, min_sigma: float) -> np.ndarray:
    """Tukey biweight ``w = (1 - (r/c)^2)^2`` for ``|r| < c``, else 0, where
    ``c = 4.6851 sigma`` and ``sigma = max(1.4826 median|r - median r|, min_sigma)``
    (ViSP ``vpRobust``)."""
    if r.size == 0:
        return np.ones(0)
    med = _median(r)
    sigma = max(1.4826 * _median(np.abs(r - med)), min_sigma)
    z = (r - med) / (TUKEY_C * sigma)
    w = (1.0 - z * z) ** 2
    w[np.abs(z) >= 1.0] = 0.0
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


def _damped_step(
    H: np.ndarray, g: np.ndarray, depth: float, config: VVSConfig
) -> np.ndarray | None:
    """(6,) Levenberg-Marquardt step ``v = -lambda (H + mu diag(H))^-1 g`` scaled into the
    trust region (at most ``max_step_rotation`` [rad] and ``max_step_translation * depth``
    [m]); None when the system is singular."""
    A = H + config.mu * np.diag(np.diag(H)) + 1e-12 * np.eye(6)
    try:
        v = -config.lambda_gain * np.linalg.solve(A, g)
    except np.linalg.LinAlgError:
        return None
    scale = max(
        float(np.linalg.norm(v[3:])) / config.max_step_rotation,
        float(np.linalg.norm(v[:3])) / (config.max_step_translation * depth),
        1.0,
    )
    return v / scale


def _residual_statistics(
    we: np.ndarray, re: np.ndarray, wk: np.ndarray, rk: np.ndarray, H: np.ndarray
) -> tuple[float, np.ndarray]:
    """(weighted RMS residual [px], (6, 6) covariance ``H^-1 rms^2``) at the final pose."""
    wsum = float(we.sum() + 2 * wk.sum())
    ss = float((we * re**2).sum() + (np.repeat(wk, 2) * rk**2).sum())
    rms = float(np.sqrt(ss / wsum)) if wsum > 0 else float("inf")
    try:
        with np.errstate(invalid="ignore", over="ignore"):
            cov = np.linalg.inv(H + 1e-12 * np.eye(6)) * min(max(rms, 1e-3), 1e6) ** 2
    except np.linalg.LinAlgError:
        cov = np.full((6, 6), np.inf)
    return rms, cov


def solve_pose(
    cMo0: np.ndarray,
    K: CameraIntrinsics,
    edge_P0: np.ndarray | None = None,
    edge_P1: np.ndarray | None = None,
    edge_m: np.ndarray | None = None,
    klt_X: np.ndarray | None = None,
    klt_m: np.ndarray | None = None,
    config: VVSConfig | None = None,
) -> VVSResult:
    """Robust Gauss-Newton / Levenberg-Marquardt VVS from ``cMo0`` on edges and KLT points."""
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
    acc = np.zeros(6)  # accumulated twist from the start pose (first order)
    for it in range(1, cfg.max_iterations + 1):  # noqa: B007
        rows, jacs, ws = [], [], []
        if ne:
            re, Je = edge_residuals(cMo, edge_P0, edge_P1, edge_m, K)  # type: ignore[arg-type]
            we = tukey_weights(re, cfg.min_sigma_edge)
            rows.append(re)
            jacs.append(Je)
            ws.append(we)
        if nk:
            rk, Jk = point_residuals(cMo, klt_X, klt_m, K)  # type: ignore[arg-type]
            wk2 = tukey_weights(rk, cfg.min_sigma_klt).reshape(-1, 2).min(axis=1)
            wk = wk2
            rows.append(rk)
            jacs.append(Jk)
            ws.append(cfg.klt_weight * np.repeat(wk2, 2))
        if not rows:
            break
        r = np.concatenate(rows)
        J = np.concatenate(jacs)
        w = np.concatenate(ws)
        JW = J * w[:, None]
        H = JW.T @ J
        g = JW.T @ r
        if wp.any():
            # Tikhonov prior E_p = sum wp (delta)^2 on the motion from the start pose: it keeps
            # weakly observed directions (the yaw of a face seen head-on) where they were
            H = H + np.diag(wp)
            g = g + wp * acc
        v = _damped_step(H, g, max(float(cMo[2, 3]), 1e-3), cfg)
        if v is None:
            break
        acc = acc + v
        cMo = apply_twist(cMo, v)
        if float(np.linalg.norm(v)) < cfg.stop_twist:
            break
    # Final residuals at the returned pose.
    if ne:
        re, _ = edge_residuals(cMo, edge_P0, edge_P1, edge_m, K)  # type: ignore[arg-type]
    if nk:
        rk, _ = point_residuals(cMo, klt_X, klt_m, K)  # type: ignore[arg-type]
    rms, cov = _residual_statistics(we, re, wk, rk, H)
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
