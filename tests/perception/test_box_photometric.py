"""Direct alignment of the textured box model (perception/box_photometric.py): the rendering
model, a finite-difference check of its Jacobian, one step and convergence on the model's own
noise-free image, and convergence on MuJoCo renders of the box (tests/perception/box_scene.py
and the bench world), including the head-on face whose yaw the edges alone leave ambiguous."""

import numpy as np
import pytest
from box_scene import BoxScene, orbit_pose

from core.camera import CameraIntrinsics
from core.frames import exp_rot, make_pose, pose_error
from pepper_task.bench.box_tracker import BoxWorld, random_placement
from perception.box_model import DEFAULT_MODEL, BoxModel
from perception.box_photometric import PhotometricAligner, PhotometricConfig
from perception.vvs import apply_twist

K = CameraIntrinsics()


@pytest.fixture(scope="module")
def model() -> BoxModel:
    return BoxModel.load(DEFAULT_MODEL)


@pytest.fixture(scope="module")
def scene() -> BoxScene:
    s = BoxScene()
    yield s
    s.close()


def _pose(distance: float, yaw: float, tilt: float = 0.9) -> np.ndarray:
    """Box at ``distance`` [m] on the optical axis, seen from above by ``tilt`` [rad]."""
    cz, sz = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ct, st = np.cos(tilt), np.sin(tilt)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
    flip = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # box z up in image
    return make_pose(Rx @ flip @ Rz, np.array([0.0, 0.0, distance]))


def _synthetic(al: PhotometricAligner, cMo: np.ndarray, background: float = 90.0) -> np.ndarray:
    """(H, W) float32 noise-free image of the model itself: per-face gain and bias
    ``0.8 + 0.1 k``, ``5 k`` over a uniform ``background``, anti-aliased face coverage."""
    rd = al.render(cMo, K, (0, 0, K.width, K.height))
    img = np.full((K.height, K.width), background, np.float32)
    rest = np.ones_like(img)
    for k, c, t in zip(rd.faces, rd.coverage, rd.layers):
        img += c * ((0.8 + 0.1 * k) * t + 5.0 * k - background)
        rest -= c
    return img


def _perturbed(cMo: np.ndarray, rng: np.random.Generator, dt: float, dr: float) -> np.ndarray:
    """``cMo`` moved by ``dt`` [m] and turned by ``dr`` [rad] about its own centre, random
    directions."""
    a, b = rng.normal(size=3), rng.normal(size=3)
    return cMo @ make_pose(exp_rot(dr * b / np.linalg.norm(b)), dt * a / np.linalg.norm(a))


POSES = [(0.5, 0.4, 0.9), (0.45, 0.7, 0.5), (0.8, -0.3, 0.6), (0.35, 0.2, 0.8)]


@pytest.mark.parametrize("sigma", [2.0, 0.0])
def test_jacobian_matches_finite_differences(model: BoxModel, sigma: float) -> None:
    """``dr/dv`` against central differences of r (same pixels, same photometric parameters)
    along each camera axis and, unblurred, along the Hessian's two weakest directions (the
    box's rotation about its own centre, seen only through foreshortening), at four poses."""
    al = PhotometricAligner(model)
    for dist, yaw, tilt in POSES:
        cMo = _pose(dist, yaw, tilt)
        img = _synthetic(al, _perturbed(cMo, np.random.default_rng(1), 0.002, 0.02))
        ts = al.texel_sigmas(cMo, K)  # texture pre-filter held, as refine() does
        lin = al.linearise(img, cMo, K, sigma, texel_sigma=ts)
        assert lin is not None and lin.J is not None
        _, V = np.linalg.eigh(lin.J.T @ lin.J)
        dirs = list(np.eye(6) * 1e-3)  # 1 mm / 1 mrad
        if sigma == 0.0:
            dirs += [V[:, j] * 1e-3 for j in range(2)]
        for d in dirs:
            h = 0.2  # x d: 0.2 mm / 0.2 mrad
            rp = al.linearise(
                img, apply_twist(cMo, h * d), K, sigma, False, lin.box, lin.valid, lin.coef, ts
            )
            rm = al.linearise(
                img, apply_twist(cMo, -h * d), K, sigma, False, lin.box, lin.valid, lin.coef, ts
            )
            fd = (rp.r - rm.r) / (2.0 * h)
            an = lin.J @ d
            # relative error of the whole (N,) derivative image
            err = np.linalg.norm(an - fd) / np.linalg.norm(fd)
            assert err < 0.1, (dist, d, err)  # measured <= 0.065


def _corner_px(model: BoxModel, a: np.ndarray, b: np.ndarray) -> float:
    """[px] largest image distance between the box corners projected with a and with b."""
    ua = K.project(model.points @ a[:3, :3].T + a[:3, 3])
    ub = K.project(model.points @ b[:3, :3].T + b[:3, 3])
    return float(np.max(np.linalg.norm(ua - ub, axis=1)))


def test_one_step_on_the_models_own_image(model: BoxModel) -> None:
    """Noise-free image of the model, one Gauss-Newton step (blur 1 px) from 1 mm along each
    camera axis and 2 mrad about each: the well-conditioned z motions are removed to 10%, and no
    step increases the box corners' image error (measured: x shifts keep 19-77% of it, the
    x translation / y rotation pair of a small box is weakly observable)."""
    al = PhotometricAligner(model)
    for dist, yaw, tilt in POSES:
        truth = _pose(dist, yaw, tilt)
        img = _synthetic(al, truth)
        for axis in range(6):
            d = np.zeros(6)
            d[axis] = 0.001 if axis < 3 else 0.002  # [m] / [rad]
            start = apply_twist(truth, d)
            v = al._step(img, start, K, 1.0, True)[0]
            before, after = (
                _corner_px(model, start, truth),
                _corner_px(model, apply_twist(start, v), truth),
            )
            assert after < 0.8 * before, (dist, axis, before, after)
            if axis in (2, 5):
                assert after < 0.1 * before, (dist, axis, before, after)
                np.testing.assert_allclose(v, -d, atol=0.1 * abs(d[axis]))


def test_converges_on_the_models_own_image(model: BoxModel) -> None:
    """From 4 mm and 3 deg (random directions, about the box centre) to < 0.5 mm and
    0.1 deg, at four poses 0.35-0.8 m."""
    al = PhotometricAligner(model)
    rng = np.random.default_rng(0)
    for dist, yaw, tilt in POSES:
        truth = _pose(dist, yaw, tilt)
        img = _synthetic(al, truth)
        for _ in range(3):
            r = al.refine(img, _perturbed(truth, rng, 0.004, np.radians(3.0)), K)
            dt, dr = pose_error(r.cMo, truth)
            assert dt < 0.5e-3 and np.degrees(dr) < 0.1, (dist, dt * 1e3, np.degrees(dr))
            assert r.converged and r.ncc > 0.995


def test_converges_on_mujoco_renders_of_the_world() -> None:
    """The bench world (sim/ scene, the robot's head camera), random placements with the box
    within 0.6 m (the grasping range): from 4 mm and 3 deg to within 1.5 mm and 0.5 deg.
    (Farther, 0.66-1.0 m, the minimum is measured 2-5 mm off along the line of sight.)"""
    bw = BoxWorld(seed=0)
    try:
        al = PhotometricAligner(bw.box_model)
        rng = np.random.default_rng(7)
        errs = []
        while len(errs) < 8:
            random_placement(bw, rng)
            if bw.cMo()[2, 3] > 0.6:
                continue
            img = bw.render()
            grey = (0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]).astype(
                np.float32
            )
            truth = bw.cMo()
            for _ in range(2):
                r = al.refine(grey, _perturbed(truth, rng, 0.004, np.radians(3.0)), bw.K)
                dt, dr = pose_error(r.cMo, truth)
                errs.append((dt * 1e3, np.degrees(dr)))
        errs = np.array(errs)
        assert np.all(errs[:, 0] < 1.5) and np.all(errs[:, 1] < 0.5), errs
    finally:
        bw.close()


def test_render_depth_matches_projection(model: BoxModel) -> None:
    """A pixel's ray-cast depth and face point reproject onto that pixel."""
    al = PhotometricAligner(model)
    cMo = _pose(0.5, 0.4)
    box = al.roi(cMo, K, 2)
    rd = al.render(cMo, K, box)
    vy, vx = np.nonzero(rd.face >= 0)
    assert len(vx) > 500
    u, v = vx + box[0], vy + box[1]
    Z = rd.depth[vy, vx]
    cX = np.stack([(u - K.u0) / K.px * Z, (v - K.v0) / K.py * Z, Z], 1)
    np.testing.assert_allclose(K.project(cX), np.stack([u, v], 1), atol=1e-9)
    # the points lie on their faces' planes: n . oX = n . centre
    oX = (cX - cMo[:3, 3]) @ cMo[:3, :3]
    for k in np.unique(rd.face[rd.face >= 0]):
        f = model.faces[k]
        sel = rd.face[vy, vx] == k
        # the render works in float32: depths to ~1e-8 m
        np.testing.assert_allclose(oX[sel] @ f.normal, f.normal @ f.centre, atol=1e-7)


def test_head_on_face_yaw_on_a_mujoco_render(model: BoxModel, scene: BoxScene) -> None:
    """A face seen head-on at 0.9 m (the edges' yaw ambiguity): from 4 deg of yaw error the
    textured model brings the pose within 1.5 deg and 2 px of box-corner error."""
    import cv2

    wMc = orbit_pose(scene, 0.9, np.pi, 0.45)
    img = cv2.cvtColor(scene.render(wMc), cv2.COLOR_RGB2GRAY).astype(np.float32)
    truth = scene.cMo(wMc)
    al = PhotometricAligner(model)
    for yaw in (-0.07, 0.07):  # [rad] about the box's z axis
        c, s = np.cos(yaw), np.sin(yaw)
        start = truth @ make_pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]))
        r = al.refine(img, start, K)
        _, dr = pose_error(r.cMo, truth)
        a = K.project(model.points @ r.cMo[:3, :3].T + r.cMo[:3, 3])
        b = K.project(model.points @ truth[:3, :3].T + truth[:3, 3])
        assert np.degrees(dr) < 1.5, np.degrees(dr)
        assert np.linalg.norm(a - b, axis=1).mean() < 2.0
        assert r.ncc > 0.9


def test_config_validation() -> None:
    with pytest.raises(ValueError):
        PhotometricConfig(sigmas=())
    with pytest.raises(ValueError):
        PhotometricConfig(min_cos=1.5)
