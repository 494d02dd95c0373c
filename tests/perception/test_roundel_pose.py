"""Roundel geometry: circle localisation (eq. 4.2), centre correction, layout fit, refinement."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_roundels import look_at_plate

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import exp_rot, make_pose, pose_error
from perception.roundel_pose import (
    EllipseMoments,
    HandMarkerLayout,
    PoseRefinementConfig,
    RoundelMeasurement,
    assign_identities,
    circle_poses_from_conic,
    ellipse_conic,
    initial_pose,
    pose_hypotheses,
    predict_ellipses,
    projected_circle_centre,
    refine_pose,
    rigid_fit,
)

CAM = CameraIntrinsics()
LAYOUT = HandMarkerLayout()


def _random_pose(rng: np.random.Generator, tilt_max: float = 60.0) -> np.ndarray:
    p = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06), rng.uniform(0.25, 0.6)])
    return look_at_plate(p, rng.uniform(0, tilt_max), rng.uniform(0, 2 * np.pi), rng.uniform(-3, 3))


def _exact_measurements(cMh: np.ndarray, ids=(0, 1, 2, 3)) -> list[RoundelMeasurement]:
    c = np.asarray(LAYOUT.centres)[list(ids)]
    n = len(ids)
    mo, So, _ = predict_ellipses(cMh, c, np.full(n, LAYOUT.outer_diameter / 2), CAM.K)
    mi, Si, _ = predict_ellipses(cMh, c, np.full(n, LAYOUT.inner_diameter / 2), CAM.K)
    return [
        RoundelMeasurement(
            i,
            EllipseMoments.from_arrays(mo[k], So[k], 1.0),
            EllipseMoments.from_arrays(mi[k], Si[k], 1.0),
        )
        for k, i in enumerate(ids)
    ]


def test_layout_defaults_and_validation() -> None:
    np.testing.assert_allclose(LAYOUT.points_h()[3], [-0.006, 0.018, 0.0])
    assert LAYOUT.n_markers == 4
    with pytest.raises(ConfigError):
        HandMarkerLayout(inner_diameter=0.03)
    with pytest.raises(ConfigError):
        HandMarkerLayout(centres=((0.0, 0.0), (0.01, 0.0), (0.05, 0.05)))


def test_predicted_ellipse_passes_through_projected_circle() -> None:
    rng = np.random.default_rng(1)
    for _ in range(10):
        M = _random_pose(rng)
        m, S, z = predict_ellipses(M, np.array([[0.026, 0.018]]), np.array([0.012]), CAM.K)
        th = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        P = np.column_stack([0.026 + 0.012 * np.cos(th), 0.018 + 0.012 * np.sin(th), 0 * th])
        uv = CAM.project((M[:3, :3] @ P.T).T + M[:3, 3])
        d = uv - m[0]
        q = np.einsum("ni,ij,nj->n", d, np.linalg.inv(4 * S[0]), d)
        np.testing.assert_allclose(q, 1.0, atol=1e-9)
        np.testing.assert_allclose(z[0], (M @ [0.026, 0.018, 0, 1])[2], rtol=1e-12)


def test_circle_localisation_recovers_centre_and_normal() -> None:
    """Eq. 4.2: one of the two solutions is the true circle (centre and normal)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        M = _random_pose(rng)
        m, S, _ = predict_ellipses(M, np.array([[0.0, 0.0]]), np.array([0.012]), CAM.K)
        sols = circle_poses_from_conic(ellipse_conic(m[0], S[0]), CAM.K, 0.024)
        assert len(sols) == 2
        err = [np.linalg.norm(x - M[:3, 3]) + np.linalg.norm(n - M[:3, 2]) for x, n in sols]
        assert min(err) < 1e-8


def test_projected_centre_is_not_the_ellipse_centre() -> None:
    M = look_at_plate(np.array([0.05, 0.03, 0.3]), 50.0, 0.3, 0.2)
    m, S, _ = predict_ellipses(M, np.array([[0.0, 0.0]]), np.array([0.012]), CAM.K)
    true_c = CAM.project(M[:3, 3][None])[0]
    corrected = projected_circle_centre(ellipse_conic(m[0], S[0]), CAM.K, M[:3, 2])
    np.testing.assert_allclose(corrected, true_c, atol=1e-9)
    assert np.linalg.norm(m[0] - true_c) > 0.05  # [px] the bias the correction removes


def test_rigid_fit_round_trip() -> None:
    rng = np.random.default_rng(3)
    M = make_pose(exp_rot(rng.normal(size=3)), rng.normal(size=3))
    P = rng.normal(size=(5, 3))
    X = (M[:3, :3] @ P.T).T + M[:3, 3]
    np.testing.assert_allclose(rigid_fit(P, X), M, atol=1e-12)


def test_assign_identities_with_permutation_and_outlier() -> None:
    M = look_at_plate(np.array([0.0, 0.0, 0.4]), 30.0, 1.0, 0.5)
    X = (M[:3, :3] @ LAYOUT.points_h().T).T + M[:3, 3]
    order = [2, 0, 3, 1]
    cands = np.vstack([X[order], [[0.05, 0.05, 0.45]]])
    hyps = assign_identities(cands, LAYOUT)
    assert hyps[0][0] == (2, 0, 3, 1, -1)
    assert hyps[0][1] < 1e-9
    # three markers only: still unique
    hyps3 = assign_identities(X[[3, 1, 0]], LAYOUT)
    assert hyps3[0][0] == (3, 1, 0)
    assert assign_identities(np.array([[0, 0, 0.4], [0.2, 0, 0.4], [0, 0.3, 0.4]]), LAYOUT) == []


def test_initial_pose_and_hypotheses_from_exact_ellipses() -> None:
    rng = np.random.default_rng(4)
    for _ in range(10):
        M = _random_pose(rng, tilt_max=55.0)
        meas = _exact_measurements(M)
        M0 = initial_pose(meas, LAYOUT, CAM.K)
        assert M0 is not None
        et, er = pose_error(M0, M)
        assert et < 1e-6 and er < 1e-6
        hyps = pose_hypotheses(meas, LAYOUT, CAM.K)
        assert min(sum(pose_error(H, M)) for H in hyps) < 1e-6


@pytest.mark.parametrize("ids", [(0, 1, 2, 3), (0, 2, 3), (1, 2, 3)])
def test_refine_pose_converges_from_a_perturbed_start(ids) -> None:
    rng = np.random.default_rng(5)
    for _ in range(5):
        M = _random_pose(rng)
        start = make_pose(
            M[:3, :3] @ exp_rot(np.radians(5.0) * rng.normal(size=3) / np.sqrt(3)),
            M[:3, 3] + rng.normal(scale=0.01, size=3),
        )
        meas = _exact_measurements(M, ids)
        # run to full convergence (no early stop after a small step): exact data, exact pose
        fit = refine_pose(start, meas, LAYOUT, CAM, PoseRefinementConfig(converged_step=1e-9))
        et, er = pose_error(fit.cMh, M)
        assert et < 1e-6, et
        assert er < 1e-5, er
        assert fit.reprojection_error_px < 1e-5
        assert fit.iterations <= 12
        # the default stops after a step below 0.5 mm / 0.03 deg: what remains is tiny
        quick = refine_pose(start, meas, LAYOUT, CAM)
        et, er = pose_error(quick.cMh, M)
        assert et < 1e-5 and er < 1e-4 and quick.reprojection_error_px < 1e-3
        assert quick.iterations <= fit.iterations


def test_refine_pose_error_scales_with_centre_noise() -> None:
    """0.05 px of centre noise moves the pose by well under a millimetre."""
    rng = np.random.default_rng(6)
    errs = []
    for _ in range(20):
        M = _random_pose(rng, tilt_max=50.0)
        meas = [
            RoundelMeasurement(
                m.marker_id,
                EllipseMoments.from_arrays(
                    m.outer.centre + rng.normal(scale=0.05, size=2), m.outer.cov, 1.0
                ),
                EllipseMoments.from_arrays(
                    m.inner.centre + rng.normal(scale=0.05, size=2), m.inner.cov, 1.0
                ),
            )
            for m in _exact_measurements(M)
        ]
        fit = refine_pose(M, meas, LAYOUT, CAM)
        errs.append(pose_error(fit.cMh, M)[0])
    assert np.median(errs) < 0.001  # [m]
