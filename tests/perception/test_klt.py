"""KLT on the box faces: back-projection round trip, tracking accuracy, re-seeding rule."""

import numpy as np
import pytest
from box_scene import BoxScene, orbit_pose

from perception.klt import KltConfig, KltTracker, backproject_to_face
from perception.vvs import point_residuals


@pytest.fixture(scope="module")
def scene() -> BoxScene:
    s = BoxScene()
    yield s
    s.close()


def test_defaults_are_thesis_table_a1() -> None:
    c = KltConfig()
    assert (
        c.window_size,
        c.mask_border,
        c.max_features,
        c.min_distance,
        c.harris_k,
        c.block_size,
    ) == (5, 5, 1000, 5.0, 0.01, 3)


def test_backprojection_round_trip(scene: BoxScene) -> None:
    model = scene.box_model
    cMo = scene.cMo(orbit_pose(scene, 0.5, 0.4, 0.5))
    rng = np.random.default_rng(0)
    for k in np.nonzero(model.visible_faces(cMo))[0]:
        f = model.faces[k]
        P = (
            model.points[f.corners[0]]
            + rng.uniform(0.1, 0.9, (20, 1)) * f.right
            + rng.uniform(0.1, 0.9, (20, 1)) * f.up
        )
        uv = scene.K.project(P @ cMo[:3, :3].T + cMo[:3, 3])
        np.testing.assert_allclose(backproject_to_face(uv, model, k, cMo, scene.K), P, atol=1e-9)


def test_tracks_points_between_frames(scene: BoxScene) -> None:
    """Seed at frame 0 (true pose), track into frame 1 (camera moved 5 mm, 0.6 deg): the
    tracked points reproject with the true second pose to within 0.5 px (median)."""
    w0 = orbit_pose(scene, 0.4, 0.5, 0.5)
    w1 = orbit_pose(scene, 0.395, 0.51, 0.505)
    import cv2

    g0 = cv2.cvtColor(scene.render(w0), cv2.COLOR_RGB2GRAY)
    g1 = cv2.cvtColor(scene.render(w1), cv2.COLOR_RGB2GRAY)
    klt = KltTracker(scene.box_model)
    n = klt.seed(g0, scene.cMo(w0), scene.K)
    assert n >= 4  # small faces at 320x240 with the 5 px mask border of table A.1
    m = klt.track(g1)
    assert m >= 0.7 * n
    r, _ = point_residuals(scene.cMo(w1), klt.X, klt.points.astype(float), scene.K)
    err = np.linalg.norm(r.reshape(-1, 2), axis=1)
    assert np.median(err) < 0.5, np.median(err)
    assert not klt.needs_reseed()
    klt.keep(np.arange(m) < 0.3 * n)
    assert klt.needs_reseed()
