"""Roundel geometry: from measured ellipses to 3D circle centres, the layout fit and ``cMh``.

Conventions
-----------
Pixels ``(u, v)`` as in :mod:`perception.camera`; ``K`` is the calibration matrix. An ellipse is
carried by its region moments: centroid ``m`` (2,) [px] and covariance ``S`` (2, 2) [px^2] of the
filled ellipse, so that the ellipse is ``(x - m)^T (4 S)^{-1} (x - m) = 1`` (a uniform disk of
radius ``a`` has ``S = a^2 / 4 I``).

Hand frame ``h``: centre of the marker plate, z along the plate normal (towards the camera when
the markers are visible), x/y in the plate. The circles lie in the plane ``z_h = 0``.

Projection of a circle (the model the refinement fits)
------------------------------------------------------
A circle of radius ``rho`` centred at ``(x_i, y_i)`` in the plate has the dual conic
``C* = diag(-rho^2, -rho^2, 1)`` in coordinates centred on it. The plate-to-pixel homography is
``G = K [r1 r2 t] T_i`` (``T_i`` translates to the circle centre), and dual conics map as

.. math:: Q^* = G \\, C^* \\, G^T, \\qquad
          m = Q^*_{1:2,3} / Q^*_{33}, \\qquad
          4 S = m m^T - Q^*_{1:2,1:2} / Q^*_{33}

(the dual of the ellipse ``(x-m)^T A (x-m) = 1`` is ``-C^{-1} \\propto [[m m^T - A^{-1}, m],
[m^T, 1]]``). So the predicted ellipse centre ``m`` is *not* the projected circle centre
``G (0, 0, 1)^T``; the fit compares like with like (ellipse moments with ellipse moments).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from pepper_task.errors import ConfigError
from perception.camera import CameraIntrinsics
from servo.frames import exp_rot, make_pose


@dataclass(frozen=True)
class HandMarkerLayout:
    """The four roundels on the hand plate (fixed design shared with the simulator).

    Plate 0.096 x 0.080 m on the back of Pepper's right hand; the frame ``h`` is its centre.
    The layout is asymmetric so that each marker's identity (and the pose) is unique.
    """

    outer_diameter: float = 0.024  # black ring outer diameter [m]
    inner_diameter: float = 0.010  # white centre diameter [m]
    plate_size: tuple[float, float] = (0.096, 0.080)  # plate extent along x_h, y_h [m]
    centres: tuple[tuple[float, float], ...] = field(
        default=(
            (-0.026, -0.018),  # m0
            (0.026, -0.018),  # m1
            (0.026, 0.018),  # m2
            (-0.006, 0.018),  # m3
        )
    )  # roundel centres (x_h, y_h) [m]

    def __post_init__(self) -> None:
        if not 0.0 < self.inner_diameter < self.outer_diameter:
            raise ConfigError(
                f"roundel diameters must satisfy 0 < inner < outer, got "
                f"{self.inner_diameter} / {self.outer_diameter}"
            )
        if len(self.centres) < 3:
            raise ConfigError(f"a hand layout needs at least 3 roundels, got {len(self.centres)}")
        P = self.points_h()
        d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
        np.fill_diagonal(d, np.inf)
        if d.min() < self.outer_diameter:
            raise ConfigError("roundels of the hand layout overlap")

    @property
    def n_markers(self) -> int:
        return len(self.centres)

    @property
    def diameter_ratio(self) -> float:
        """Inner / outer diameter."""
        return self.inner_diameter / self.outer_diameter

    def points_h(self) -> np.ndarray:
        """(N, 3) roundel centres in the hand frame [m] (z = 0)."""
        c = np.asarray(self.centres, dtype=float)
        return np.column_stack([c, np.zeros(len(c))])


@dataclass(frozen=True)
class EllipseMoments:
    """Region moments of one filled ellipse in the image."""

    centre: np.ndarray  # (2,) [px]
    cov: np.ndarray  # (2, 2) [px^2]
    area: float  # [px^2]


@dataclass(frozen=True)
class RoundelMeasurement:
    """What the pose fit needs of one detected roundel: its two filled ellipses."""

    marker_id: int  # index into HandMarkerLayout.centres
    outer: EllipseMoments  # ring + white centre (outer boundary)
    inner: EllipseMoments  # white centre (inner boundary)


@dataclass(frozen=True)
class PoseRefinementConfig:
    """Weights and stopping rule of the Levenberg-Marquardt fit of ``cMh`` to the ellipses.

    Residuals are in pixels: centre residuals ``w (m_pred - m_meas)`` and shape residuals
    ``w * 2 (S_pred - S_meas) / a`` (``a`` the mean semi-axis), which is the change of the
    semi-axes in pixels. Centres carry the position, shapes help the orientation at tilts.
    """

    w_outer_centre: float = 1.0
    w_inner_centre: float = 0.5
    w_outer_shape: float = 0.5
    w_inner_shape: float = 0.25
    max_iterations: int = 12
    step_tol: float = 1e-6  # stop when |delta| [m, rad] falls below this
    # stop after an accepted step smaller than this [m, rad]: Gauss-Newton converges
    # quadratically: after a 0.5 mm / 0.03 deg step what remains is ~100 times smaller
    converged_step: float = 5e-4
    lm_lambda0: float = 1e-3

    def __post_init__(self) -> None:
        if min(self.w_outer_centre, self.w_inner_centre, self.w_outer_shape) < 0:
            raise ConfigError("pose refinement weights must be non-negative")
        if self.max_iterations < 1 or self.step_tol <= 0 or self.lm_lambda0 <= 0:
            raise ConfigError("invalid pose refinement stopping rule")


@dataclass(frozen=True)
class PoseFit:
    """Result of :func:`refine_pose`."""

    cMh: np.ndarray  # (4, 4)
    reprojection_error_px: float  # RMS of the outer-ellipse centre residuals [px]
    residual_rms_px: float  # RMS of all weighted residuals [px]
    iterations: int
    centre_residuals_px: np.ndarray  # (N, 2) predicted - measured outer centres [px]


# ----------------------------------------------------------------------------------------------
# Ellipses and conics
# ----------------------------------------------------------------------------------------------


def ellipse_conic(centre: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(3, 3) point conic ``C`` of the ellipse with region moments (centre, cov), in pixels.

    ``x^T C x = 0`` for homogeneous boundary points: ``C = [[A, -A m], [-m^T A, m^T A m - 1]]``
    with ``A = (4 S)^{-1}``.
    """
    A = np.linalg.inv(4.0 * np.asarray(cov, dtype=float))
    m = np.asarray(centre, dtype=float)
    C = np.empty((3, 3))
    C[:2, :2] = A
    C[:2, 2] = C[2, :2] = -A @ m
    C[2, 2] = m @ A @ m - 1.0
    return C


def circle_poses_from_conic(
    C_px: np.ndarray, K: np.ndarray, diameter: float
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The two 3D poses (centre, unit normal) of a circle of known diameter seen as conic C.

    WhyCon localisation (thesis eq. 4.2, Krajnik et al. 2014): with the normalised conic
    ``Q = K^T C K`` scaled so that its eigenvalues are ``l0 >= l1 > 0 > l2`` (eigenvectors
    ``q0, q1, q2``),

    .. math:: x_c = \\pm \\frac{d_0 / 2}{\\sqrt{-l_0 l_2}} \\left( q_0 l_2
              \\sqrt{\\frac{l_0 - l_1}{l_0 - l_2}} \\pm q_2 l_0
              \\sqrt{\\frac{l_1 - l_2}{l_0 - l_2}} \\right),
       \\qquad n \\propto q_0 \\sqrt{l_0 - l_1} \\pm q_2 \\sqrt{l_1 - l_2}

    (the thesis prints ``q2 l2``; ``q2 l0`` is the correct coefficient, and ``d_0/2`` is the
    radius). The outer sign puts the centre in front of the camera (z > 0); the inner sign is
    the two-fold ambiguity, resolved by the other markers. Normals are returned pointing
    towards the camera (``n . x_c < 0``).
    """
    Q = K.T @ np.asarray(C_px, dtype=float) @ K
    Q = 0.5 * (Q + Q.T)
    lam, V = np.linalg.eigh(Q)  # ascending
    if np.sum(lam > 0) == 1:  # make two eigenvalues positive
        lam, V = -lam[::-1], V[:, ::-1]
    else:
        lam, V = lam[::-1], V[:, ::-1]
    l0, l1, l2 = lam
    if not (l0 >= l1 > 0 > l2):
        return []
    q0, q2 = V[:, 0], V[:, 2]
    a = np.sqrt(max(l0 - l1, 0.0) / (l0 - l2))
    b = np.sqrt(max(l1 - l2, 0.0) / (l0 - l2))
    scale = 0.5 * diameter / np.sqrt(-l0 * l2)
    out = []
    for s in (1.0, -1.0):
        x = scale * (q0 * l2 * a + s * q2 * l0 * b)
        if x[2] < 0:
            x = -x
        n = _circle_normal(q0, q2, l0, l1, l2, s)
        if n @ x > 0:
            n = -n
        out.append((x, n))
    return out


def _circle_normal(
    q0: np.ndarray, q2: np.ndarray, l0: float, l1: float, l2: float, s: float
) -> np.ndarray:
    """Unit normal of the supporting plane for ambiguity branch ``s`` (see above)."""
    n = q0 * np.sqrt(max(l0 - l1, 0.0)) + s * q2 * np.sqrt(max(l1 - l2, 0.0))
    return n / np.linalg.norm(n)


def projected_circle_centre(C_px: np.ndarray, K: np.ndarray, normal_c: np.ndarray) -> np.ndarray:
    """Image (2,) [px] of the centre of a circle with conic C lying in a plane of normal n.

    The centre is the pole of the plane's vanishing line ``l = K^{-T} n``: ``x ~ C^{-1} l``.
    """
    line = np.linalg.solve(K.T, np.asarray(normal_c, dtype=float))
    x = np.linalg.solve(C_px, line)
    return x[:2] / x[2]


# ----------------------------------------------------------------------------------------------
# Layout fit
# ----------------------------------------------------------------------------------------------


def rigid_fit(P_h: np.ndarray, X_c: np.ndarray) -> np.ndarray:
    """Least-squares rigid transform ``cMh`` with ``X_c ~ R P_h + t`` (Kabsch/Umeyama, no scale).

    .. math:: \\min_{R \\in SO(3), t} \\sum_i \\| R p_i + t - x_i \\|^2
    """
    P = np.asarray(P_h, dtype=float)
    X = np.asarray(X_c, dtype=float)
    pm, xm = P.mean(0), X.mean(0)
    H = (P - pm).T @ (X - xm)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    return make_pose(R, xm - R @ pm)


def _best_branch_combination(normals: list[list[np.ndarray]]) -> tuple[int, ...]:
    """Choose one of the two circle solutions per marker so that the normals agree best."""
    best, best_score = (0,) * len(normals), -np.inf
    for combo in itertools.product(*(range(len(n)) for n in normals)):
        N = np.array([normals[i][k] for i, k in enumerate(combo)])
        score = float(np.sum(N @ N.T))
        if score > best_score:
            best, best_score = combo, score
    return best


def localise_roundels(
    measurements: Sequence[RoundelMeasurement], layout: HandMarkerLayout, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """3D centres (N, 3) [m] and the common plate normal (3,) from each outer ellipse alone.

    Each ellipse gives two (centre, normal) solutions (:func:`circle_poses_from_conic`); the
    branch per marker is the one whose normal agrees with the others'. None when a conic is
    not an ellipse.
    """
    sols = []
    for m in measurements:
        s = circle_poses_from_conic(
            ellipse_conic(m.outer.centre, m.outer.cov), K, layout.outer_diameter
        )
        if not s:
            return None
        sols.append(s)
    combo = _best_branch_combination([[n for _, n in s] for s in sols])
    X = np.array([sols[i][k][0] for i, k in enumerate(combo)])
    N = np.array([sols[i][k][1] for i, k in enumerate(combo)])
    n = N.sum(0)
    return X, n / np.linalg.norm(n)


def initial_pose(
    measurements: Sequence[RoundelMeasurement], layout: HandMarkerLayout, K: np.ndarray
) -> np.ndarray | None:
    """``cMh`` from the localised 3D centres and the layout (thesis eq. 4.3, rigid fit).

    With three markers the fit is exact up to noise. None when fewer than 3 markers, a
    degenerate conic, or when the plate would be seen from behind (``z_h`` must point
    towards the camera).
    """
    if len(measurements) < 3:
        return None
    loc = localise_roundels(measurements, layout, K)
    if loc is None:
        return None
    X, _ = loc
    P = layout.points_h()[[m.marker_id for m in measurements]]
    cMh = rigid_fit(P, X)
    if cMh[:3, 2] @ cMh[:3, 3] > 0:
        return None
    return cMh


def pose_hypotheses(
    measurements: Sequence[RoundelMeasurement], layout: HandMarkerLayout, K: np.ndarray
) -> list[np.ndarray]:
    """Starting poses for the refinement when there is no previous pose.

    The rigid fit of the localised centres (:func:`initial_pose`) and the planar PnP
    solutions of the ellipse centres (OpenCV IPPE for 4 markers, SQPnP for 3), which cover
    the two-fold ambiguity of a nearly fronto-parallel plate. Only poses with the plate in
    front of the camera and facing it are returned.
    """
    out = []
    M0 = initial_pose(measurements, layout, K)
    if M0 is not None:
        out.append(M0)
    P = layout.points_h()[[m.marker_id for m in measurements]]
    uv = np.array([m.outer.centre for m in measurements], dtype=np.float64)
    flag = cv2.SOLVEPNP_IPPE if len(measurements) >= 4 else cv2.SOLVEPNP_SQPNP
    try:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(P, uv, K, None, flags=flag)
    except cv2.error:
        n, rvecs, tvecs = 0, (), ()
    for k in range(n):
        R, _ = cv2.Rodrigues(rvecs[k])
        M = make_pose(R, tvecs[k].ravel())
        if M[2, 3] > 0 and M[:3, 2] @ M[:3, 3] < 0 and np.all(np.isfinite(M)):
            out.append(M)
    return out


def assign_identities(
    centres_c: np.ndarray,
    layout: HandMarkerLayout,
    rel_tol: float = 0.35,
    abs_tol: float = 0.004,
    max_hypotheses: int = 4,
) -> list[tuple[tuple[int, ...], float]]:
    """Match localised candidate centres (M, 3) [m] to layout markers by pairwise distances.

    Distances are invariant to the pose, and the layout is asymmetric, so the assignment that
    reproduces the layout's distance matrix is unique. Returns up to ``max_hypotheses``
    assignments, best first: ``ids`` (the layout index of each candidate, -1 if unused) and
    the worst normalised distance error ``|d_c - d_l| / (abs_tol + rel_tol d_l)`` (<= 1);
    assignments with more markers come first. Empty when no 3 candidates fit.
    """
    M = len(centres_c)
    n = layout.n_markers
    P = layout.points_h()
    DL = np.linalg.norm(P[:, None] - P[None], axis=2)
    DC = np.linalg.norm(centres_c[:, None] - centres_c[None], axis=2)
    out: list[tuple[tuple[int, ...], float]] = []
    for k in range(min(n, M), 2, -1):
        pairs = np.array(list(itertools.combinations(range(k), 2)))
        perms = np.array(list(itertools.permutations(range(M), k)))  # (P, k) candidates
        level = []
        for ids in itertools.combinations(range(n), k):
            ids_a = np.asarray(ids)
            dl = DL[ids_a[pairs[:, 0]], ids_a[pairs[:, 1]]]  # (np,)
            dc = DC[perms[:, pairs[:, 0]], perms[:, pairs[:, 1]]]  # (P, np)
            worst = (np.abs(dc - dl) / (abs_tol + rel_tol * dl)).max(1)
            for j in np.flatnonzero(worst <= 1.0):
                assign = [-1] * M
                for li, ci in zip(ids, perms[j]):
                    assign[int(ci)] = li
                level.append((tuple(assign), float(worst[j])))
        level.sort(key=lambda a: a[1])
        out.extend(level)
        if len(out) >= max_hypotheses:
            break
    return out[:max_hypotheses]


# ----------------------------------------------------------------------------------------------
# Prediction and refinement
# ----------------------------------------------------------------------------------------------


def predict_ellipses(
    cMh: np.ndarray,
    circles_h: np.ndarray,
    radii: np.ndarray,
    K: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted region moments of circles in the plate seen from (a batch of) poses.

    ``cMh`` (..., 4, 4); ``circles_h`` (N, 2) centres in the plate [m]; ``radii`` (N,) [m].
    Returns centres (..., N, 2) [px], covariances (..., N, 2, 2) [px^2] and the depth (..., N)
    [m] of each circle centre (from the module equations: ``Q* = G C* G^T``).
    """
    cMh = np.asarray(cMh, dtype=float)
    R = cMh[..., :3, :3]
    t = cMh[..., :3, 3]
    c = np.asarray(circles_h, dtype=float)
    # centre of each circle in the camera: t + R [x, y, 0]                       (..., N, 3)
    p = t[..., None, :] + np.einsum("...ij,nj->...ni", R[..., :, :2], c)
    r1 = R[..., None, :, 0]  # (..., 1, 3)
    r2 = R[..., None, :, 1]
    rho2 = (np.asarray(radii, dtype=float) ** 2)[:, None]  # (N, 1)
    # Q*_norm = -rho^2 (r1 r1^T + r2 r2^T) + p p^T in normalised coordinates, then K . K^T
    Qn = (
        -rho2[..., None]
        * (r1[..., :, None] * r1[..., None, :] + r2[..., :, None] * r2[..., None, :])
        + p[..., :, None] * p[..., None, :]
    )
    Qp = K @ Qn @ K.T
    q33 = Qp[..., 2, 2]
    m = Qp[..., :2, 2] / q33[..., None]
    S = 0.25 * (m[..., :, None] * m[..., None, :] - Qp[..., :2, :2] / q33[..., None, None])
    return m, S, p[..., 2]


# E_k = [e_k x e_1, e_k x e_2, 0] (3, 3, 3): dG / dw_k = K R E_k (see EllipseModel)
_E_ROT = np.array(
    [
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]],  # e_x x e_1 = 0, e_x x e_2 = e_z
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],  # e_y x e_1 = -e_z, e_y x e_2 = 0
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],  # e_z x e_1 = e_y, e_z x e_2 = -e_x
    ]
)


class EllipseModel:
    """Predicted outer/inner ellipses of fixed plate circles, and their pose derivatives.

    The circles are fixed (centres ``c_n`` (N, 2) [m] in the plate, radii ``rho_n`` [m]), so
    their dual conics ``C*_n = c^ c^T - rho_n^2 diag(1, 1, 0)`` (``c^ = (x, y, 1)``) are
    precomputed; a pose gives the homography ``G = K [r_1 r_2 t]`` and ``Q*_n = G C*_n G^T``.

    The pose is perturbed as ``t <- t + delta_t``, ``R <- R exp([delta_w]_x)`` (the update of
    :func:`refine_pose`), so ``dG = K [dr_1 dr_2 dt]`` with ``dt / dt_k = e_k`` and
    ``dr_j / dw_k = R (e_k x e_j)``, and

    .. math:: dQ^* = B + B^T, \\quad B = dG \\, C^* G^T, \\qquad
              dm = (dQ^*_{1:2,3} - m \\, dq_{33}) / q_{33}, \\quad
              4 \\, dS = dm \\, m^T + m \\, dm^T
              - (dQ^*_{1:2,1:2} - Q^*_{1:2,1:2} dq_{33} / q_{33}) / q_{33}

    (from ``m = Q*_{1:2,3} / q_33`` and ``4 S = m m^T - Q*_{1:2,1:2} / q_33``).
    """

    def __init__(self, circles_h: np.ndarray, radii: np.ndarray, K: np.ndarray) -> None:
        c = np.asarray(circles_h, dtype=float)
        rho2 = np.asarray(radii, dtype=float) ** 2
        self.K = np.asarray(K, dtype=float)
        self.ch = np.column_stack([c, np.ones(len(c))])  # (N, 3) homogeneous plate points
        self.Cs = self.ch[:, :, None] * self.ch[:, None, :]  # (N, 3, 3) dual conics C*
        self.Cs[:, 0, 0] -= rho2
        self.Cs[:, 1, 1] -= rho2
        # dG / dt_k = K e_k in the third column (constant)
        self.dG_t = np.zeros((3, 3, 3))
        self.dG_t[:, :, 2] = self.K.T

    def predict(self, cMh: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
        """Centres (N, 2) [px], covariances (N, 2, 2) [px^2], depths (N,) [m], and a cache.

        The cache (intermediate products) is what :meth:`jacobian` needs at the same pose.
        """
        Mr = cMh[:3, [0, 1, 3]]  # [r_1 r_2 t]
        G = self.K @ Mr  # (3, 3) plate-to-pixel homography
        GC = G @ self.Cs  # (N, 3, 3)
        Q = GC @ G.T  # (N, 3, 3) pixel dual conics
        z = self.ch @ Mr[2]  # (N,) depth of the circle centres [m]
        q33 = Q[:, 2, 2]
        m = Q[:, :2, 2] / q33[:, None]
        A = Q[:, :2, :2] / q33[:, None, None]
        S = 0.25 * (m[:, :, None] * m[:, None, :] - A)
        return m, S, z, (cMh, GC, m, A, q33)

    def jacobian(self, cache: tuple) -> tuple[np.ndarray, np.ndarray]:
        """``dm`` (N, 6, 2) [px / (m, rad)] and ``dS`` (N, 6, 2, 2) [px^2 / (m, rad)].

        Parameters ordered ``(t_x, t_y, t_z, w_x, w_y, w_z)``; ``cache`` from :meth:`predict`.
        """
        cMh, GC, m, A, q33 = cache
        dG = np.concatenate([self.dG_t, (self.K @ cMh[:3, :3]) @ _E_ROT])  # (6, 3, 3)
        B = dG @ GC.transpose(0, 2, 1)[:, None]  # (N, 6, 3, 3): dG C* G^T
        dQ = B + B.transpose(0, 1, 3, 2)
        dq33 = dQ[:, :, 2, 2]  # (N, 6)
        inv_q = (1.0 / q33)[:, None, None]
        dm = (dQ[:, :, :2, 2] - m[:, None, :] * dq33[:, :, None]) * inv_q  # (N, 6, 2)
        dA = (dQ[:, :, :2, :2] - A[:, None] * dq33[:, :, None, None]) * inv_q[..., None]
        mdm = m[:, None, :, None] * dm[:, :, None, :]  # (N, 6, 2, 2): m dm^T
        dS = 0.25 * (mdm + mdm.transpose(0, 1, 3, 2) - dA)
        return dm, dS


def predict_ellipses_jacobian(
    cMh: np.ndarray,
    circles_h: np.ndarray,
    radii: np.ndarray,
    K: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`predict_ellipses` for one pose with the derivatives of :class:`EllipseModel`.

    ``cMh`` (4, 4); ``circles_h`` (N, 2) [m]; ``radii`` (N,) [m]. Returns ``m`` (N, 2) [px],
    ``S`` (N, 2, 2) [px^2], depths ``z`` (N,) [m], ``dm`` (N, 2, 6) [px / (m, rad)] and ``dS``
    (N, 2, 2, 6) [px^2 / (m, rad)], parameters ordered ``(t_x, t_y, t_z, w_x, w_y, w_z)``
    (``t <- t + delta_t``, ``R <- R exp([delta_w]_x)``).
    """
    model = EllipseModel(circles_h, radii, K)
    m, S, z, cache = model.predict(np.asarray(cMh, dtype=float))
    dm, dS = model.jacobian(cache)
    return m, S, z, dm.transpose(0, 2, 1), dS.transpose(0, 2, 3, 1)


def _apply_step(cMh: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Pose update of the fit: t += delta[:3], R = R exp(delta[3:])."""
    out = cMh.copy()
    out[:3, 3] += delta[:3]
    out[:3, :3] = cMh[:3, :3] @ exp_rot(delta[3:])
    return out


_SHAPE = [0, 1, 3]  # entries (S_00, S_01, S_11) of a flattened 2x2 covariance
_SHAPE_SCALE = np.array([1.0, np.sqrt(2.0), 1.0])  # so that the residual norm is |dS|_F


class _FitProblem:
    """Stacked measurements and the weighted residuals (with their Jacobian) of the fit.

    Residuals: ``w_c (m - m_meas)`` (2N, 2) then ``w_s (S_00, sqrt2 S_01, S_11) - ...``
    (2N, 3), outer ellipses first, flattened.
    """

    def __init__(
        self,
        measurements: Sequence[RoundelMeasurement],
        layout: HandMarkerLayout,
        K: np.ndarray,
        cfg: PoseRefinementConfig,
    ) -> None:
        ids = [m.marker_id for m in measurements]
        n = len(ids)
        centres = np.asarray(layout.centres, dtype=float)[ids]
        self.n = n
        self.K = np.asarray(K, dtype=float)
        self.circles = np.vstack([centres, centres])  # outer then inner (2N, 2)
        self.radii = np.repeat([0.5 * layout.outer_diameter, 0.5 * layout.inner_diameter], n)
        self.model = EllipseModel(self.circles, self.radii, self.K)
        ells = [m.outer for m in measurements] + [m.inner for m in measurements]
        self.m_meas = np.array([e.centre for e in ells])  # (2N, 2)
        S_meas = np.array([e.cov for e in ells]).reshape(2 * n, 4)  # (2N, 4)
        a = np.sqrt(2.0 * (S_meas[:, 0] + S_meas[:, 3]))  # mean semi-axis [px]
        wc = np.repeat([cfg.w_outer_centre, cfg.w_inner_centre], n)
        ws = np.repeat([cfg.w_outer_shape, cfg.w_inner_shape], n)
        self.wc = wc[:, None]  # (2N, 1)
        self.ws3 = (ws * 2.0 / np.maximum(a, 0.5))[:, None] * _SHAPE_SCALE  # (2N, 3)
        self.s_meas = S_meas[:, _SHAPE] * self.ws3  # (2N, 3) weighted

    def residuals(self, cMh: np.ndarray) -> tuple[np.ndarray, tuple | None]:
        """Weighted residuals (10 N,) [px] at one pose, and the cache for :meth:`jacobian`.

        A pose putting a marker behind the camera is invalid: residuals 1e6, cache None.
        """
        m, S, z, cache = self.model.predict(cMh)
        if z.min() <= 1e-3:
            return np.full(10 * self.n, 1e6), None
        rc = (m - self.m_meas) * self.wc  # (2N, 2)
        rs = S.reshape(-1, 4)[:, _SHAPE] * self.ws3 - self.s_meas  # (2N, 3)
        return np.concatenate([rc.ravel(), rs.ravel()]), cache

    def jacobian(self, cache: tuple) -> np.ndarray:
        """(10 N, 6) Jacobian of :meth:`residuals` w.r.t. ``(delta_t, delta_w)``."""
        dm, dS = self.model.jacobian(cache)  # (2N, 6, 2), (2N, 6, 2, 2)
        Jc = (dm * self.wc[:, :, None]).transpose(0, 2, 1).reshape(-1, 6)
        Js = dS.reshape(len(dS), 6, 4)[:, :, _SHAPE] * self.ws3[:, None, :]
        return np.concatenate([Jc, Js.transpose(0, 2, 1).reshape(-1, 6)])


def refine_pose(
    cMh0: np.ndarray,
    measurements: Sequence[RoundelMeasurement],
    layout: HandMarkerLayout,
    intrinsics: CameraIntrinsics,
    cfg: PoseRefinementConfig | None = None,
) -> PoseFit:
    """Levenberg-Marquardt fit of ``cMh`` to the measured ellipses of >= 3 roundels.

    .. math:: \\min_{cMh} \\sum_{i, k} w_c^2 \\| m_{ik}(cMh) - \\hat m_{ik} \\|^2
              + w_s^2 \\| 2 (S_{ik}(cMh) - \\hat S_{ik}) / a_{ik} \\|^2

    over markers ``i`` and their outer/inner boundary ``k``; ``m, S`` from
    :func:`predict_ellipses`, the analytic Jacobian of
    :func:`predict_ellipses_jacobian`, the step solving
    ``(J^T J + lambda diag(J^T J)) delta = -J^T r``.
    """
    cfg = cfg or PoseRefinementConfig()
    prob = _FitProblem(measurements, layout, intrinsics.K, cfg)
    cMh = np.asarray(cMh0, dtype=float).copy()
    lam = cfg.lm_lambda0
    r, cache = prob.residuals(cMh)
    cost = float(r @ r)
    it = 0
    for it in range(1, cfg.max_iterations + 1):  # noqa: B007 (reported below)
        if cache is None:  # the start puts a marker behind the camera
            break
        J = prob.jacobian(cache)
        g = J.T @ r
        H = J.T @ J
        dH = H.diagonal() + 1e-12  # (6,) the LM scaling diag(J^T J)
        done = True
        for _ in range(6):
            A = H.copy()
            A.flat[::7] += lam * dH
            try:
                delta = -np.linalg.solve(A, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            step = float(np.sqrt(delta @ delta))
            if step < cfg.step_tol:
                break
            cand = _apply_step(cMh, delta)
            r_new, cache_new = prob.residuals(cand)
            c_new = float(r_new @ r_new)
            if c_new <= cost:
                done = cost - c_new <= 1e-6 * cost + 1e-14 or step < cfg.converged_step
                cMh, r, cache, cost = cand, r_new, cache_new, c_new
                lam = max(lam * 0.3, 1e-9)
                break
            lam *= 10.0
        if done:
            break
    n = prob.n
    cres = (r[: 2 * n].reshape(n, 2)) / cfg.w_outer_centre if cfg.w_outer_centre > 0 else None
    if cres is None:
        m, _, _ = predict_ellipses(cMh, prob.circles[:n], prob.radii[:n], prob.K)
        cres = m - prob.m_meas[:n]
    return PoseFit(
        cMh=cMh,
        reprojection_error_px=float(np.sqrt(np.mean(np.sum(cres**2, axis=1)))),
        residual_rms_px=float(np.sqrt(np.mean(r**2))),
        iterations=it,
        centre_residuals_px=cres,
    )
