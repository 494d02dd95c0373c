"""Analytic derivatives of the ellipse model and the merged ring/centre moments (issue #4)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from synthetic_roundels import look_at_plate

from perception.camera import CameraIntrinsics
from perception.roundel import _filled_moments
from perception.roundel_pose import (
    EllipseModel,
    EllipseMoments,
    HandMarkerLayout,
    PoseRefinementConfig,
    RoundelMeasurement,
    _apply_step,
    _FitProblem,
    predict_ellipses,
    predict_ellipses_jacobian,
)

CAM = CameraIntrinsics()
LAYOUT = HandMarkerLayout()


def _pose(rng: np.random.Generator) -> np.ndarray:
    p = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06), rng.uniform(0.25, 0.6)])
    return look_at_plate(p, rng.uniform(0, 60), rng.uniform(0, 2 * np.pi), rng.uniform(-3, 3))


def _central_difference(f, cMh: np.ndarray, h: float) -> np.ndarray:
    """(..., 6) derivative of f along the pose update of the fit (t + d_t, R exp(d_w))."""
    cols = []
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        cols.append((f(_apply_step(cMh, d)) - f(_apply_step(cMh, -d))) / (2.0 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("seed", range(5))
def test_ellipse_jacobian_matches_central_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cMh = _pose(rng)
    c = rng.uniform(-0.04, 0.04, (6, 2))
    rho = rng.uniform(0.004, 0.012, 6)
    m, S, z, dm, dS = predict_ellipses_jacobian(cMh, c, rho, CAM.K)
    m0, S0, z0 = predict_ellipses(cMh, c, rho, CAM.K)
    np.testing.assert_allclose(m, m0, rtol=0, atol=1e-9)  # [px]
    np.testing.assert_allclose(S, S0, rtol=0, atol=1e-9)  # [px^2]
    np.testing.assert_allclose(z, z0, rtol=0, atol=1e-12)  # [m]
    h = 1e-6  # [m, rad]
    dm_fd = _central_difference(lambda M: predict_ellipses(M, c, rho, CAM.K)[0], cMh, h)
    dS_fd = _central_difference(lambda M: predict_ellipses(M, c, rho, CAM.K)[1], cMh, h)
    # derivatives reach ~1e3 px/m and ~1e2 px^2/rad: the FD error (h^2 and rounding) is far
    # below these absolute tolerances
    np.testing.assert_allclose(dm, dm_fd, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(dS, dS_fd, rtol=1e-5, atol=1e-3)
    assert np.abs(dm).max() > 100.0  # the check is not vacuous


def test_rotation_about_the_plate_normal_leaves_a_centred_circle_unchanged() -> None:
    """A circle centred on the rotation axis: d/dw_z of its image is exactly zero."""
    cMh = look_at_plate(np.array([0.02, -0.01, 0.4]), 35.0, 0.7, 0.3)
    _, _, _, dm, dS = predict_ellipses_jacobian(cMh, np.zeros((1, 2)), np.array([0.012]), CAM.K)
    np.testing.assert_allclose(dm[..., 5], 0.0, atol=1e-9)
    np.testing.assert_allclose(dS[..., 5], 0.0, atol=1e-9)


def test_fit_problem_jacobian_matches_central_differences() -> None:
    rng = np.random.default_rng(7)
    cMh = _pose(rng)
    ids = (0, 1, 3)
    c = np.asarray(LAYOUT.centres)[list(ids)]
    model_o = EllipseModel(c, np.full(3, LAYOUT.outer_diameter / 2), CAM.K)
    model_i = EllipseModel(c, np.full(3, LAYOUT.inner_diameter / 2), CAM.K)
    # measurements of a slightly different pose: non-zero residuals
    M = _apply_step(cMh, np.array([0.002, -0.001, 0.003, 0.02, -0.01, 0.03]))
    mo, So, _, _ = model_o.predict(M)
    mi, Si, _, _ = model_i.predict(M)
    meas = [
        RoundelMeasurement(i, EllipseMoments(mo[k], So[k], 1.0), EllipseMoments(mi[k], Si[k], 1.0))
        for k, i in enumerate(ids)
    ]
    prob = _FitProblem(meas, LAYOUT, CAM.K, PoseRefinementConfig())
    r, cache = prob.residuals(cMh)
    assert cache is not None and r.shape == (30,)
    J = prob.jacobian(cache)
    J_fd = _central_difference(lambda X: prob.residuals(X)[0], cMh, 1e-6)
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-4)
    assert np.linalg.matrix_rank(J) == 6
    # a pose behind the camera: flagged, no Jacobian
    back = cMh.copy()
    back[2, 3] = -0.3
    r_b, cache_b = prob.residuals(back)
    assert cache_b is None
    np.testing.assert_allclose(r_b, 1e6)


def test_filled_moments_equal_the_moments_of_the_union() -> None:
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:31, 0:37]
    for _ in range(5):
        cx, cy = rng.uniform(14, 22), rng.uniform(12, 18)
        q = ((xx - cx) / rng.uniform(9, 12)) ** 2 + ((yy - cy) / rng.uniform(7, 11)) ** 2
        ring = ((q <= 1.0) & (q > 0.2)).astype(np.uint8)
        centre = (q <= 0.2).astype(np.uint8)
        got = _filled_moments(
            cv2.moments(ring, binaryImage=True), cv2.moments(centre, binaryImage=True), 5, 9
        )
        mo = cv2.moments(ring | centre, binaryImage=True)
        a = mo["m00"]
        assert got is not None
        assert got.area == a
        np.testing.assert_allclose(got.centre, [mo["m10"] / a + 5, mo["m01"] / a + 9], atol=1e-9)
        S = np.array([[mo["mu20"], mo["mu11"]], [mo["mu11"], mo["mu02"]]]) / a
        np.testing.assert_allclose(got.cov, S, rtol=1e-9, atol=1e-9)
    empty = np.zeros((5, 5), np.uint8)
    assert _filled_moments(cv2.moments(empty, True), cv2.moments(empty, True), 0, 0) is None
