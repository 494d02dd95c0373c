"""VVS: SE(3) exponential, interaction matrices by finite differences, robust convergence."""

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from core.frames import exp_rot, make_pose, pose_error
from perception.vvs import (
    VVSConfig,
    apply_twist,
    edge_residuals,
    exp_se3,
    point_residuals,
    solve_pose,
    tukey_weights,
)

K = CameraIntrinsics()


def _pose(rng: np.random.Generator) -> np.ndarray:
    t = np.array([0.02, -0.01, 0.45]) + rng.normal(0, 0.02, 3)
    return make_pose(exp_rot(rng.normal(0, 0.6, 3)), t)


def test_exp_se3_matches_pinocchio() -> None:
    import pinocchio as pin

    rng = np.random.default_rng(0)
    for _ in range(10):
        v = rng.normal(0, 0.7, 6)
        np.testing.assert_allclose(exp_se3(v), pin.exp6(pin.Motion(v)).homogeneous, atol=1e-12)
    np.testing.assert_allclose(exp_se3(np.zeros(6)), np.eye(4), atol=0)


@pytest.mark.parametrize("seed", range(4))
def test_edge_jacobian_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cMo = _pose(rng)
    P0 = rng.uniform(-0.05, 0.05, (20, 3))
    P1 = rng.uniform(-0.05, 0.05, (20, 3))
    m = rng.uniform(50, 250, (20, 2))
    _r, J = edge_residuals(cMo, P0, P1, m, K)
    h = 1e-6
    Jfd = np.zeros_like(J)
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        rp, _ = edge_residuals(apply_twist(cMo, d), P0, P1, m, K)
        rm, _ = edge_residuals(apply_twist(cMo, -d), P0, P1, m, K)
        Jfd[:, k] = (rp - rm) / (2 * h)
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-4 * np.abs(J).max())


@pytest.mark.parametrize("seed", range(4))
def test_point_jacobian_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    cMo = _pose(rng)
    X = rng.uniform(-0.05, 0.05, (15, 3))
    m = rng.uniform(50, 250, (15, 2))
    _r, J = point_residuals(cMo, X, m, K)
    h = 1e-6
    Jfd = np.zeros_like(J)
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        Jfd[:, k] = (
            point_residuals(apply_twist(cMo, d), X, m, K)[0]
            - point_residuals(apply_twist(cMo, -d), X, m, K)[0]
        ) / (2 * h)
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-4 * np.abs(J).max())


def test_edge_residual_is_signed_distance() -> None:
    cMo = make_pose(t=[0, 0, 1.0])
    # Line along x through (u0, v0): y = 0 at Z = 1.
    P0, P1 = np.array([[-0.1, 0, 0]]), np.array([[0.1, 0, 0]])
    m = np.array([[K.u0 + 10, K.v0 + 3.0]])
    r, _ = edge_residuals(cMo, P0, P1, m, K)
    np.testing.assert_allclose(np.abs(r), [3.0], atol=1e-12)


def test_tukey_rejects_gross_outliers() -> None:
    rng = np.random.default_rng(3)
    r = np.concatenate([rng.normal(0, 1, 200), [30.0, -25.0]])
    w = tukey_weights(r, 0.1)
    assert np.all(w[-2:] == 0)
    assert np.median(w[:200]) > 0.8
    np.testing.assert_allclose(tukey_weights(np.zeros(5), 0.5), np.ones(5))


def _box_lines() -> tuple[np.ndarray, np.ndarray]:
    h = np.array([0.0225, 0.0225, 0.05])
    c = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)]) * h
    e = [
        (0, 1),
        (0, 2),
        (1, 3),
        (2, 3),
        (4, 5),
        (4, 6),
        (5, 7),
        (6, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ]
    return c[[i for i, _ in e]], c[[j for _, j in e]]


def test_solve_pose_recovers_truth_with_outliers() -> None:
    """Noisy sites (0.3 px) on the 12 box edges + KLT points, 15% gross outliers: converge
    from a pose 1 cm / 5 deg off to within 1.5 mm / 0.1 deg (noise-free: 1e-9)."""
    rng = np.random.default_rng(7)
    cMo = make_pose(exp_rot([0.4, 0.5, 0.2]), [0.01, 0.02, 0.45])
    A, B = _box_lines()
    s = rng.uniform(0.1, 0.9, (12, 15))
    P0 = np.repeat(A, 15, axis=0)
    P1 = np.repeat(B, 15, axis=0)
    X = P0 + s.reshape(-1, 1) * (P1 - P0)
    m = K.project(X @ cMo[:3, :3].T + cMo[:3, 3]) + rng.normal(0, 0.3, (len(X), 2))
    bad = rng.random(len(m)) < 0.15
    m[bad] += rng.normal(0, 8, (bad.sum(), 2))
    kx = rng.uniform(-0.02, 0.02, (40, 3))
    km = K.project(kx @ cMo[:3, :3].T + cMo[:3, 3]) + rng.normal(0, 0.3, (40, 2))
    km[:5] += 15.0
    cMo0 = apply_twist(cMo, np.array([0.006, -0.005, 0.006, 0.05, -0.06, 0.04]))
    res = solve_pose(cMo0, K, P0, P1, m, kx, km, VVSConfig())
    dt, dr = pose_error(res.cMo, cMo)
    assert dt < 1.5e-3 and np.degrees(dr) < 0.1, (dt, np.degrees(dr))
    assert np.all(res.klt_weights[:5] == 0)
    assert res.residual_px < 0.6
    exact = K.project(X @ cMo[:3, :3].T + cMo[:3, 3])
    res0 = solve_pose(cMo0, K, P0, P1, exact, config=VVSConfig(max_iterations=5))
    dt0, dr0 = pose_error(res0.cMo, cMo)
    assert dt0 < 1e-9 and dr0 < 1e-9


def test_line_moments_give_the_stacked_normal_equations() -> None:
    """Per-line moments (solve_pose's path): residuals and Jacobians equal the site-by-site
    edge_residuals, and the twist inverse equals apply_twist."""
    from perception.vvs import _line_jacobians, _project_points, _projection_matrix, _twist_inverse

    rng = np.random.default_rng(5)
    cMo = _pose(rng)
    A, B = _box_lines()
    lid = np.repeat(np.arange(12), 7)
    m = rng.uniform(60, 260, (len(lid), 2))
    r0, J0 = edge_residuals(cMo, A[lid], B[lid], m, K)
    ends = np.stack([A, B], axis=1).reshape(-1, 3)
    uv, L = _project_points(ends @ cMo[:3, :3].T + cMo[:3, 3], _projection_matrix(K))
    ref = m[::7]
    Dq = _line_jacobians(uv, L, 12, ref)
    q, D = Dq[:, :, 6], Dq[:, :, :6]
    np.testing.assert_array_equal(_line_jacobians(uv, L, 12, ref, jacobian=False)[:, :, 6], q)
    h = np.ones((len(lid), 3))
    h[:, :2] = m - ref[lid]
    np.testing.assert_allclose((h * q[lid]).sum(axis=1), r0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ni,nij->nj", h, D[lid]), J0, atol=1e-9 * np.abs(J0).max())
    for _ in range(5):
        v = rng.normal(0, 0.3, 6)
        np.testing.assert_allclose(
            _twist_inverse(v.tolist()) @ cMo, apply_twist(cMo, v), atol=1e-12
        )
    v = np.r_[1e-4, -2e-4, 3e-4, 1e-10, -2e-10, 1e-10]
    np.testing.assert_allclose(_twist_inverse(v.tolist()) @ cMo, apply_twist(cMo, v), atol=1e-15)


def test_tukey_of_few_residuals_matches_the_array_path() -> None:
    """Up to 8 residuals take a scalar path: the same weights to the last bit."""
    from perception.vvs import TUKEY_C, _median

    rng = np.random.default_rng(11)
    for n in range(1, 9):
        for _ in range(200):
            r = rng.normal(0, rng.uniform(0.1, 5), n)
            r[rng.random(n) < 0.2] *= 30
            med = _median(r)
            z = (r - med) / (TUKEY_C * max(1.4826 * _median(np.abs(r - med)), 0.5))
            expected = np.where(z * z >= 1.0, 0.0, (1.0 - z * z) ** 2)
            np.testing.assert_array_equal(tukey_weights(r, 0.5), expected)
