"""Roundel geometry: from measured ellipses to 3D circle centres, the layout fit and ``cMh``.

Conventions
-----------
Pixels ``(u, v)`` as in :mod:`core.camera`; ``K`` is the calibration matrix. An ellipse is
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

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import exp_rot, make_pose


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
    """Region moments of one filled ellipse in the image: centroid ``m``, covariance ``S``."""

    features: tuple[float, float, float, float, float]  # (m_x, m_y, S_00, S_01, S_11) [px, px^2]
    area: float  # [px^2]

    @classmethod
    def from_arrays(cls, centre: np.ndarray, cov: np.ndarray, area: float) -> EllipseMoments:
        """From the centroid (2,) [px] and the covariance (2, 2) [px^2]."""
        f = (centre[0], centre[1], cov[0, 0], cov[0, 1], cov[1, 1])
        return cls(tuple(float(x) for x in f), float(area))  # type: ignore[arg-type]

    @functools.cached_property
    def centre(self) -> np.ndarray:
        """(2,) centroid [px]."""
        return np.array(self.features[:2])

    @functools.cached_property
    def cov(self) -> np.ndarray:
        """(2, 2) covariance of the pixel coordinates [px^2]."""
        _, _, sxx, sxy, syy = self.features
        return np.array([[sxx, sxy], [sxy, syy]])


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
    # quadratically, the next step being ~8-25 |delta|^2 [1/m] on the bench's tracked frames:
    # after a 2e-3 step (e.g. 0.1 deg) what remains is ~0.03-0.1 mm / 0.002-0.006 deg, far
    # below the pose noise (0.6 mm / 0.2 deg median)
    converged_step: float = 2e-3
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


class EllipseModel:
    """Predicted ellipses of fixed plate circles seen from one pose or a batch of poses.

    A circle of the plate (centre ``c_n = (x, y, 0, 1)`` in homogeneous plate coordinates,
    radius ``rho_n``) has the dual conic ``C*_n = c_n c_n^T - rho_n^2 diag(1, 1, 0, 0)``; a
    pose gives ``G = K [r_1 r_2 r_3 t]`` (3, 4) and the pixel dual conic

    .. math:: Q^*_n = G C^*_n G^T = p_n p_n^T - \\rho_n^2 M, \\qquad
              p_n = G c_n, \\quad M = g_1 g_1^T + g_2 g_2^T

    (``g_1, g_2`` the first two columns of G; ``p_n`` the image of the circle centre): one
    product per pose for all circles. Each ellipse is described by its five *features*
    ``f = (m_x, m_y, S_00, S_01, S_11)``: with ``(m, A) = (Q*_{1:2,3}, Q*_{1:2,1:2}) / Q*_33``,
    ``S_ab = (m_a m_b - A_ab) / 4`` (the module equations).
    """

    def __init__(self, circles_h: np.ndarray, radii: np.ndarray, K: np.ndarray) -> None:
        c = np.asarray(circles_h, dtype=float)
        self.K = np.asarray(K, dtype=float)
        self.KI = self.K @ np.eye(3, 4)  # (3, 4): G = K [I 0] cMh
        self.n = n = len(c)
        ch = np.zeros((n, 4))  # (N, 4) homogeneous plate points (x, y, 0, 1)
        ch[:, :2] = c
        ch[:, 3] = 1.0
        self.chT = ch.T.copy()
        self.rho2 = np.asarray(radii, dtype=float) ** 2  # (N,) [m^2]
        # (5 N,) where the features, ellipse by ellipse, lie in the (6, N) rows
        # (m_x, m_y, S_00, S_01, S_10, S_11) of _six
        rows = (0, 1, 2, 3, 5)
        self._gather = np.array([r * n + i for i in range(n) for r in rows])

    def map(self, cMh: np.ndarray) -> np.ndarray:
        """(..., 3, 4) plate-to-pixel maps ``G = K [I 0] cMh`` of poses (..., 4, 4)."""
        return self.KI @ cMh

    def six(self, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``(m_x, m_y, S_00, S_01, S_10, S_11)`` (..., 6, N) of the ellipses seen
        through the maps ``G`` (..., 3, 4) and the depths (..., N) [m] of the circle centres."""
        lead = G.shape[:-2]
        p = G @ self.chT  # (..., 3, N)
        g = G[..., :2]
        M = g @ g.swapaxes(-1, -2)  # (..., 3, 3)
        Q = p[..., :, None, :] * p[..., None, :, :] - self.rho2 * M[..., None]  # (..., 3, 3, N)
        u = Q / Q[..., 2:, 2:, :]
        m = u[..., :2, 2, :]  # (..., 2, N) ellipse centres [px]
        S = 0.25 * (m[..., :, None, :] * m[..., None, :, :] - u[..., :2, :2, :])
        return np.concatenate([m, S.reshape(*lead, 4, self.n)], axis=-2), p[..., 2, :]

    def features_of_maps(self, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Features (..., N, 5) and depths (..., N) [m] seen through the maps ``G``."""
        F, z = self.six(G)
        lead = G.shape[:-2]
        return F.reshape(*lead, 6 * self.n)[..., self._gather].reshape(*lead, self.n, 5), z

    def features(self, cMh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Features (..., N, 5) [px, px^2] and depths (..., N) [m] for poses ``cMh`` (..., 4, 4)."""
        return self.features_of_maps(self.map(cMh))

    def predict(self, cMh: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (..., N, 2) [px], covariances (..., N, 2, 2) [px^2], depths (..., N) [m]."""
        f, z = self.features(cMh)
        return f[..., :2], f[..., [2, 3, 3, 4]].reshape(*f.shape[:-1], 2, 2), z


def _exp_rows(w0: float, w1: float, w2: float) -> tuple[tuple[float, float, float], ...]:
    """The rows of ``exp([w]x)`` (3 x 3): :func:`core.frames.exp_rot` to the last bit (the
    same operations in the same order), on three floats."""
    t2 = (w0 * w0 + w1 * w1) + w2 * w2
    t = math.sqrt(t2)
    if t > _EXP_TAYLOR:
        st, ct = math.sin(t), math.cos(t)
        a, b = (1.0 - ct) / t2, st / t
    else:
        a, b, ct = 0.5 - t2 / 24.0, 1.0 - t2 / 6.0, 1.0 - t2 / 2.0
    a0, a1, a2 = a * w0, a * w1, a * w2
    return (
        (a0 * w0 + ct, a0 * w1 - b * w2, a0 * w2 + b * w1),
        (a1 * w0 + b * w2, a1 * w1 + ct, a1 * w2 - b * w0),
        (a2 * w0 - b * w1, a2 * w1 + b * w0, a2 * w2 + ct),
    )


_EXP_TAYLOR = float(np.finfo(float).eps) ** 0.25  # exp_rot's series below this |w|


def _apply_step(cMh: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Pose update of the fit: t += delta[:3], R = R exp(delta[3:]) (on floats, one array
    construction)."""
    d0, d1, d2, w0, w1, w2 = np.asarray(delta, dtype=float).tolist()
    (e00, e01, e02), (e10, e11, e12), (e20, e21, e22) = _exp_rows(w0, w1, w2)
    rows = cMh.tolist()
    for row, d in zip(rows, (d0, d1, d2)):
        a, b, c, t = row
        row[:] = (
            a * e00 + b * e10 + c * e20,
            a * e01 + b * e11 + c * e21,
            a * e02 + b * e12 + c * e22,
            t + d,
        )
    return np.array(rows)


_SHAPE_SCALE = np.array([1.0, np.sqrt(2.0), 1.0])  # so that the shape residual norm is |dS|_F
# forward-difference step of the fit's Jacobian [m, rad]: truncation ~h |f''| / |f'| ~ h / z
# ~ 3e-7 relative, rounding ~eps |f| / (h |f'|) ~ 1e-9 relative
_FD_STEP = 1e-7
# the pose and its six perturbations: P_k = L_k cMh R_k, L_k translating by h e_k (k = 1..3),
# R_k rotating by exp(h [e_k]x) in the hand frame (k = 4..6), the update of _apply_step
_FD_LEFT = np.tile(np.eye(4), (7, 1, 1))
_FD_LEFT[1:4, :3, 3] = _FD_STEP * np.eye(3)
_FD_RIGHT = np.tile(np.eye(4), (7, 1, 1))
_FD_RIGHT[4:7, :3, :3] = [exp_rot(_FD_STEP * e) for e in np.eye(3)]


# (ids, layout, intrinsics, config) -> model and weights, keyed by the objects' identities
_MODELS: dict[tuple, tuple] = {}


def _stacked_model(
    ids: tuple[int, ...],
    layout: HandMarkerLayout,
    intrinsics: CameraIntrinsics,
    cfg: PoseRefinementConfig,
) -> tuple[EllipseModel, np.ndarray, np.ndarray, np.ndarray]:
    """The constants of the fit to markers ``ids``' outer-then-inner ellipses (2N of them).

    Returns the :class:`EllipseModel` of the 2N circles; the weights (2, 3, 2N) of the
    residual rows of :class:`_FitProblem` (the ``4 S_10`` row weighs 0: it repeats
    ``4 S_01``), still to be divided by each measured ellipse's mean semi-axis; the
    (7 x 3 x (2N + 2), 16) matrix taking ``cMh`` (row-major) to the images ``P_k = K [I 0]
    L_k cMh R_k [c_1 .. c_2N, e_1, e_2]`` of the pose's forward-difference perturbations
    (``c_n`` the homogeneous circle centres, ``e_1, e_2`` the plate axes; row-major
    ``vec(A X B) = (A kron B^T) vec(X)``); and the (2N + 2, 2N) combination ``W``
    with ``Q*_n = sum_j W_jn P_j P_j^T`` over those columns' images ``P_j`` (the module
    equations: ``Q*_n = p_n p_n^T - rho_n^2 (g_1 g_1^T + g_2 g_2^T)``).

    Cached by identity (a tracker passes the same layout, camera and config every frame):
    hashing the frozen dataclasses cost more than the lookup.
    """
    key = (ids, id(layout), id(intrinsics), id(cfg))
    hit = _MODELS.get(key)
    if hit is not None and hit[0] is layout and hit[1] is intrinsics and hit[2] is cfg:
        return hit[3]
    n = len(ids)
    centres = np.asarray(layout.centres, dtype=float)[list(ids)]
    radii = np.repeat([0.5 * layout.outer_diameter, 0.5 * layout.inner_diameter], n)
    model = EllipseModel(np.vstack([centres, centres]), radii, intrinsics.K)
    w_centre = np.repeat([cfg.w_outer_centre, cfg.w_inner_centre], n)
    # shape residual w_s 2 / a (S_00, sqrt2 S_01, S_11): on the rows 4 S, a quarter of it
    w_shape = 0.5 * np.repeat([cfg.w_outer_shape, cfg.w_inner_shape], n)
    w = np.empty((2, 3, 2 * n))
    w[:, 2] = w_centre
    w[0, 0] = w[1, 1] = w_shape
    w[0, 1] = _SHAPE_SCALE[1] * w_shape
    w[1, 0] = 0.0
    columns = np.zeros((4, 2 * n + 2))
    columns[:, : 2 * n] = model.chT
    columns[0, 2 * n] = columns[1, 2 * n + 1] = 1.0
    combine = np.zeros((2 * n + 2, 2 * n))
    combine[: 2 * n] = np.eye(2 * n)
    combine[2 * n :] = -model.rho2
    maps, plate = model.KI @ _FD_LEFT, _FD_RIGHT @ columns
    images = np.concatenate([np.kron(maps[k], plate[k].T) for k in range(7)])
    out = (model, w, images, combine)
    if len(_MODELS) > 256:
        _MODELS.clear()
    _MODELS[key] = (layout, intrinsics, cfg, out)
    return out


# (3, 1) row mask of u_ab in the residual rows m_a u_2b - s_b u_ab (u_2b = (m_0, m_1, 1))
_NOT_CENTRE = np.array([[1.0], [1.0], [0.0]])
# (10,) where the features (m_x, m_y, S_00, S_01, S_11) lie among the (a, b) rows of 2 x 3
_FEATURE_ROWS = (2, 5, 0, 1, 4)


class _FitProblem:
    """Stacked measurements and the weighted residuals (with their Jacobian) of the fit.

    Residuals: per ellipse (outer ellipses first, then inner) ``w_c (m - m_meas)`` and
    ``w_s 2 / a (S_00, sqrt2 S_01, S_11) - ...`` [px] (``a`` the measured mean semi-axis):
    10 N of them. They are held as rows ``(a, b)`` of a (2, 3, 2N) array: with
    ``u = Q* / Q*_33``, row ``(a, b)`` is ``m_a u_2b - s_b u_ab`` (``s = (1, 1, 0)``), i.e.
    ``4 S_ab`` for ``b < 2`` and ``m_a`` for ``b = 2``, minus the measurement, times its
    weight (the ``4 S_10`` row weighs 0): a (12 N,) vector.

    The Jacobian w.r.t. the pose update of :func:`_apply_step` is taken by forward
    differences in the same vectorised evaluation as the residuals: the features at the pose
    and at its six perturbations ``t + h e_k``, ``R exp(h [e_k]x)`` (``h = 1e-7``), in one
    batched pass of a few array operations, agreeing with central differences to ~1e-7
    relative (tests/perception/test_roundel_jacobian.py).
    """

    def __init__(
        self,
        measurements: Sequence[RoundelMeasurement],
        layout: HandMarkerLayout,
        intrinsics: CameraIntrinsics,
        cfg: PoseRefinementConfig,
    ) -> None:
        ids = tuple(m.marker_id for m in measurements)
        n = len(ids)
        self.n = n
        self.model, w_base, self._images, self._combine = _stacked_model(
            ids, layout, intrinsics, cfg
        )
        feats = [m.outer.features for m in measurements] + [m.inner.features for m in measurements]
        m_x, m_y, s00, s01, s11 = zip(*feats)
        # shape weights over each measured ellipse's mean semi-axis sqrt(2 (S_00 + S_11)) [px]
        a = [max(math.sqrt(2.0 * (x + y)), 0.5) for x, y in zip(s00, s11)]
        ones = [1.0] * (2 * n)
        q00, q01, q11 = ([4.0 * v for v in s] for s in (s00, s01, s11))
        rows = np.array(q00 + q01 + list(m_x) + q01 + q11 + list(m_y) + a + a + ones + a + a + ones)
        rows = rows.reshape(4, 3, 2 * n)
        self.f_meas = rows[:2]  # (2, 3, 2N) measured rows 4 S_ab | m_a
        self.w = w_base / rows[2:]  # (2, 3, 2N)

    def stacked(self, cMh: np.ndarray) -> np.ndarray | None:
        """(7, 12 N): the weighted residuals at ``cMh`` (row 0) over their forward differences
        ``h J^T`` (rows 1-6), so that ``D D^T`` holds ``r^T r``, ``h J^T r`` and ``h^2 J^T J``;
        None for a pose putting a marker behind the camera."""
        e = 2 * self.n
        P = (self._images @ cMh.reshape(16)).reshape(7, 3, e + 2)  # p_n, g_1, g_2 per pose
        if not min(P[0, 2, :e].tolist()) > 1e-3:
            return None
        u = (P[:, :, None, :] * P[:, None, :, :]) @ self._combine  # (7, 3, 3, 2N): Q*
        u = u / u[:, 2:, 2:]
        X = u[:, :2, 2:] * u[:, 2:] - u[:, :2] * _NOT_CENTRE  # (7, 2, 3, 2N)
        D = ((X - self.f_meas) * self.w).reshape(7, -1)
        D[1:] -= D[0]
        return D

    def invalid(self) -> np.ndarray:
        """(12 N,) the residuals of an invalid pose: 1e6 [px] each."""
        r = np.full((2, 3, 2 * self.n), 1e6)
        r[1, 0] = 0.0
        return r.reshape(-1)

    def _features_order(self) -> np.ndarray:
        """(10 N,) indices of the residuals ellipse by ellipse, features ``(m_x, m_y, S_00,
        S_01, S_11)``, in the (12 N,) vector."""
        e = 2 * self.n
        return np.array([k * e + i for i in range(e) for k in _FEATURE_ROWS])

    def evaluate(
        self, cMh: np.ndarray, jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Weighted residuals (10 N,) [px] at ``cMh`` and their Jacobian (10 N, 6), ellipse by
        ellipse (outer, then inner), features ``(m_x, m_y, S_00, S_01, S_11)``.

        A pose putting a marker behind the camera is invalid: residuals 1e6, Jacobian None.
        """
        D = self.stacked(cMh)
        if D is None:
            return np.full(10 * self.n, 1e6), None
        order = self._features_order()
        return D[0, order], ((D[1:, order]) * (1.0 / _FD_STEP)).T if jacobian else None

    def centre_residuals(self, r: np.ndarray, cMh: np.ndarray) -> np.ndarray:
        """(N, 2) predicted - measured outer-ellipse centres [px] (residuals ``r`` at ``cMh``,
        the (12 N,) vector of :meth:`stacked`)."""
        n = self.n
        if self.w[0, 2, 0] > 0:
            return (r.reshape(2, 3, 2 * n)[:, 2, :n] / self.w[:, 2, :n]).T
        return self.model.features(cMh)[0][:n, :2] - self.f_meas[:, 2, :n].T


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
    :class:`EllipseModel`, the step solving ``(J^T J + lambda diag(J^T J)) delta = -J^T r``.
    A step shorter than ``cfg.converged_step`` ends the fit without a new evaluation: the
    residuals reported are the linear model's ``r + J delta`` (their second-order error is
    ~``|delta|^2 f / z^2``, ~1e-2 px for the default).
    """
    cfg = cfg or PoseRefinementConfig()
    prob = _FitProblem(measurements, layout, intrinsics, cfg)
    cMh = np.array(cMh0, dtype=float)
    lam = cfg.lm_lambda0
    D = prob.stacked(cMh)  # (7, 12 N): r over h J^T
    r = D[0] if D is not None else prob.invalid()
    it = 0
    if D is not None:
        B = D @ D.T  # [[r^T r, h (J^T r)^T], [h J^T r, h^2 J^T J]]
    for it in range(1, cfg.max_iterations + 1):  # noqa: B007 (reported below)
        if D is None:  # the start puts a marker behind the camera
            break
        cost = B[0, 0]
        H = B[1:, 1:]
        dH = H.diagonal() + _FD_STEP**2 * 1e-12  # (6,) the LM scaling h^2 diag(J^T J)
        done = True
        for _ in range(6):
            A = H.copy()
            A.flat[::7] += lam * dH
            ok, x = cv2.solve(A, B[1:, :1], flags=cv2.DECOMP_CHOLESKY)
            if not ok:
                lam *= 10.0
                continue
            x = x[:, 0]  # (J^T J + lambda diag(J^T J))^-1 J^T r / h
            delta = x * -_FD_STEP
            step = math.sqrt(float(delta @ delta))
            if not step >= cfg.step_tol:  # converged (or not finite)
                break
            cand = _apply_step(cMh, delta)
            if step < cfg.converged_step:  # the last step: its residuals by the linear model
                cMh, r = cand, r - x @ D[1:]
                break
            D_new = prob.stacked(cand)
            if D_new is not None:
                B_new = D_new @ D_new.T
                c_new = B_new[0, 0]
                if c_new <= cost:
                    done = cost - c_new <= 1e-6 * cost + 1e-14
                    cMh, D, B = cand, D_new, B_new
                    r = D[0]
                    lam = max(lam * 0.3, 1e-9)
                    break
            lam *= 10.0
        if done:
            break
    cres = prob.centre_residuals(r, cMh)
    n = prob.n
    return PoseFit(
        cMh=cMh,
        reprojection_error_px=math.sqrt(float(cres.ravel() @ cres.ravel()) / n),
        residual_rms_px=math.sqrt(float(r @ r) / (10 * n)),
        iterations=it,
        centre_residuals_px=cres,
    )
