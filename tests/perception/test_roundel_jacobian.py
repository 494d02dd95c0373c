"""The ellipse model of the pose fit and the fit's Jacobian (issue #4)."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_roundels import look_at_plate

from core.camera import CameraIntrinsics
from perception.roundel_pose import (
    EllipseModel,
    EllipseMoments,
    HandMarkerLayout,
    PoseRefinementConfig,
    RoundelMeasurement,
    _apply_step,
    _FitProblem,
    predict_ellipses,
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
def test_ellipse_model_matches_the_reference_projection_for_a_batch_of_poses(seed: int) -> None:
    """EllipseModel (Q* = G C* G^T with G = K [r1 r2 r3 t]) against predict_ellipses (the
    normalised-coordinate form of the module docstring), for one pose and a batch."""
    rng = np.random.default_rng(seed)
    poses = np.stack([_pose(rng) for _ in range(3)])
    c = rng.uniform(-0.04, 0.04, (6, 2))
    rho = rng.uniform(0.004, 0.012, 6)
    model = EllipseModel(c, rho, CAM.K)
    m, S, z = model.predict(poses)
    assert m.shape == (3, 6, 2) and S.shape == (3, 6, 2, 2) and z.shape == (3, 6)
    m0, S0, z0 = predict_ellipses(poses, c, rho, CAM.K)
    np.testing.assert_allclose(m, m0, rtol=0, atol=1e-9)  # [px]
    np.testing.assert_allclose(S, S0, rtol=0, atol=1e-9)  # [px^2]
    np.testing.assert_allclose(z, z0, rtol=0, atol=1e-12)  # [m]
    m1, S1, z1 = model.predict(poses[1])
    np.testing.assert_allclose(z1, z0[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m1, m0[1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(S1, S0[1], rtol=0, atol=1e-9)
    assert np.abs(S0[..., 0, 1]).max() > 0.1  # tilted: the check covers the off-diagonal


def _measurements_near(cMh: np.ndarray, ids: tuple[int, ...]) -> list[RoundelMeasurement]:
    """Exact ellipses of the markers ``ids`` seen from a pose slightly off ``cMh``."""
    c = np.asarray(LAYOUT.centres)[list(ids)]
    model_o = EllipseModel(c, np.full(len(ids), LAYOUT.outer_diameter / 2), CAM.K)
    model_i = EllipseModel(c, np.full(len(ids), LAYOUT.inner_diameter / 2), CAM.K)
    M = _apply_step(cMh, np.array([0.002, -0.001, 0.003, 0.02, -0.01, 0.03]))
    mo, So, _ = model_o.predict(M)
    mi, Si, _ = model_i.predict(M)
    return [
        RoundelMeasurement(
            i,
            EllipseMoments.from_arrays(mo[k], So[k], 1.0),
            EllipseMoments.from_arrays(mi[k], Si[k], 1.0),
        )
        for k, i in enumerate(ids)
    ]


@pytest.mark.parametrize("seed", range(4))
def test_fit_problem_jacobian_matches_central_differences(seed: int) -> None:
    """The fit's forward-difference Jacobian (one batched evaluation) against central
    differences of its residuals: pose update convention, ordering and weights."""
    rng = np.random.default_rng(7 + seed)
    cMh = _pose(rng)
    ids = ((0, 1, 3), (0, 1, 2, 3))[seed % 2]
    prob = _FitProblem(_measurements_near(cMh, ids), LAYOUT, CAM, PoseRefinementConfig())
    r, J = prob.evaluate(cMh)
    assert J is not None and r.shape == (10 * len(ids),) and J.shape == (10 * len(ids), 6)
    r_only, none = prob.evaluate(cMh, jacobian=False)
    assert none is None
    np.testing.assert_array_equal(r_only, r)
    J_cd = _central_difference(lambda X: prob.evaluate(X, jacobian=False)[0], cMh, 1e-6)
    # entries reach ~1e3 px/m: forward differences with h = 1e-7 agree to ~1e-7 relative
    assert np.abs(J_cd).max() > 300.0
    np.testing.assert_allclose(J, J_cd, rtol=1e-5, atol=1e-3 * 1e-3 * np.abs(J_cd).max())
    assert np.linalg.matrix_rank(J) == 6
    # a pose behind the camera: flagged, no Jacobian
    back = cMh.copy()
    back[2, 3] = -0.3
    r_b, J_b = prob.evaluate(back)
    assert J_b is None
    np.testing.assert_allclose(r_b, 1e6)


def test_rotation_about_the_plate_normal_leaves_a_centred_circle_unchanged() -> None:
    """A circle centred on the rotation axis: its image does not change when the plate turns
    about its normal (the w_z column of a one-circle fit's Jacobian is zero)."""
    cMh = look_at_plate(np.array([0.02, -0.01, 0.4]), 35.0, 0.7, 0.3)
    lay = HandMarkerLayout(centres=((0.0, 0.0), (0.03, 0.0), (0.0, 0.03)))
    c = np.asarray(lay.centres)
    mo, So, _ = EllipseModel(c, np.full(3, lay.outer_diameter / 2), CAM.K).predict(cMh)
    mi, Si, _ = EllipseModel(c, np.full(3, lay.inner_diameter / 2), CAM.K).predict(cMh)
    meas = [
        RoundelMeasurement(
            i,
            EllipseMoments.from_arrays(mo[i], So[i], 1.0),
            EllipseMoments.from_arrays(mi[i], Si[i], 1.0),
        )
        for i in range(3)
    ]
    _, J = _FitProblem(meas, lay, CAM, PoseRefinementConfig()).evaluate(cMh)
    assert J is not None
    rows = J.reshape(6, 5, 6)  # (outer 0, 1, 2, inner 0, 1, 2) x features x parameters
    np.testing.assert_allclose(rows[[0, 3], :, 5], 0.0, atol=1e-4)  # the centred circle
    assert np.abs(rows[1, :2, 5]).max() > 10.0  # an off-axis circle moves
