"""Direct alignment of the textured box model (perception/box_photometric.py): the rendering
model and convergence on MuJoCo renders of the box (tests/perception/box_scene.py), including
the head-on face whose yaw the edges alone leave ambiguous."""

import numpy as np
import pytest
from box_scene import BoxScene, orbit_pose

from perception.box_model import DEFAULT_MODEL, BoxModel
from perception.box_photometric import PhotometricAligner, PhotometricConfig
from perception.camera import CameraIntrinsics
from servo.frames import make_pose, pose_error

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
        np.testing.assert_allclose(oX[sel] @ f.normal, f.normal @ f.centre, atol=1e-9)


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
