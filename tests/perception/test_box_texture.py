"""The generated cube texture: deterministic, shipped identically to sim and perception, and
mapped by MuJoCo onto the box exactly as the CAD file says (checked by rendering)."""

import cv2
import numpy as np
import pytest
from box_scene import BoxScene, orbit_pose

from perception.box_model import DEFAULT_MODEL, BoxModel
from perception.models.make_box_texture import SIM_TEXTURE, make_texture


@pytest.fixture(scope="module")
def scene() -> BoxScene:
    s = BoxScene()
    yield s
    s.close()


def test_texture_deterministic_and_shipped() -> None:
    model = BoxModel.load(DEFAULT_MODEL)
    tex = make_texture(model, seed=5, cell=256)
    np.testing.assert_array_equal(tex, make_texture(model, seed=5, cell=256))
    np.testing.assert_array_equal(tex, model.texture_rgb)
    sim = cv2.imread(str(SIM_TEXTURE))[..., ::-1]
    np.testing.assert_array_equal(sim, model.texture_rgb)
    assert not np.array_equal(tex, make_texture(model, seed=6, cell=256))


@pytest.mark.parametrize("k", range(5))
def test_render_matches_model_texture(scene: BoxScene, k: int) -> None:
    """Render each face head-on-ish and compare with the model's face texture sampled at the
    same points projected with the thesis intrinsics: the cube-map cell mapping and the
    camera's principal point are right when the two agree (NCC > 0.9)."""
    model = scene.box_model
    f = model.faces[k]
    n = scene.wMo[:3, :3] @ f.normal
    az = np.arctan2(n[1], n[0]) + 0.25
    el = np.arcsin(np.clip(n[2], -1, 1)) * 0.8 + 0.3
    wMc = orbit_pose(scene, 0.35, az, el)
    img = cv2.cvtColor(scene.render(wMc), cv2.COLOR_RGB2GRAY).astype(np.float32)
    cMo = scene.cMo(wMc)
    ppm = 4000.0
    ref = cv2.cvtColor(model.face_image(k, ppm), cv2.COLOR_RGB2GRAY).astype(np.float32)
    ref = cv2.GaussianBlur(ref, (0, 0), 6.0)
    a, b = np.meshgrid(np.linspace(0.1, 0.9, 12), np.linspace(0.1, 0.9, 24))
    P = model.points[f.corners[0]] + a.reshape(-1, 1) * f.right + b.reshape(-1, 1) * f.up
    uv = scene.K.project(P @ cMo[:3, :3].T + cMo[:3, 3]).astype(np.float32)
    seen = cv2.remap(cv2.GaussianBlur(img, (0, 0), 0.8), uv[:, :1], uv[:, 1:], cv2.INTER_LINEAR)
    H = model.face_homography(k, ppm)
    q = np.column_stack([a.reshape(-1) * f.width, b.reshape(-1) * f.height, np.ones(a.size)])
    q = q @ H.T
    want = cv2.remap(
        ref, q[:, :1].astype(np.float32), q[:, 1:2].astype(np.float32), cv2.INTER_LINEAR
    )
    s, w = seen.reshape(-1), want.reshape(-1)
    ncc = float(np.mean((s - s.mean()) * (w - w.mean())) / (s.std() * w.std()))
    assert ncc > 0.9, ncc
