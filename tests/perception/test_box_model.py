"""Box CAD model: geometry, visibility, tracked lines, face images, bad files."""

from pathlib import Path

import numpy as np
import pytest

from core.errors import ConfigError
from core.frames import make_pose
from perception.box_model import DEFAULT_MODEL, BoxModel


@pytest.fixture(scope="module")
def model() -> BoxModel:
    return BoxModel.load(DEFAULT_MODEL)


def _camera_on_axis(axis: np.ndarray, dist: float = 0.5) -> np.ndarray:
    """cMo of a camera on ``axis`` (in o) looking at the box centre."""
    z = -axis / np.linalg.norm(axis)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    oMc = make_pose(np.stack([x, y, z], 1), -z * dist)
    return np.linalg.inv(oMc)


def test_geometry(model: BoxModel) -> None:
    np.testing.assert_allclose(model.size, [0.045, 0.045, 0.1])
    np.testing.assert_allclose(np.ptp(model.points, axis=0), model.size, atol=1e-12)
    assert len(model.edges) == 12
    normals = np.array([f.normal for f in model.faces])
    np.testing.assert_allclose(np.abs(normals).sum(axis=0), [2, 2, 2], atol=1e-12)
    for k, f in enumerate(model.faces):
        lab = model.face_label_corners(k)
        np.testing.assert_allclose(np.linalg.norm(lab[1] - lab[0]), f.width - 2 * model.border)


@pytest.mark.parametrize("k", range(6))
def test_visibility_from_each_axis(model: BoxModel, k: int) -> None:
    cMo = _camera_on_axis(model.faces[k].normal)
    vis = model.visible_faces(cMo)
    assert vis.sum() == 1 and vis[k]
    lines = model.tracked_lines(cMo)
    # a face seen head-on: its 4 silhouette edges and its 4 printed lines
    assert sum(line.kind == "silhouette" for line in lines) == 4
    assert sum(line.kind == "printed" for line in lines) == 4


def test_three_faces_visible_gives_six_silhouettes(model: BoxModel) -> None:
    cMo = _camera_on_axis(np.array([1.0, 0.8, 1.2]))
    assert model.visible_faces(cMo).sum() == 3
    lines = model.tracked_lines(cMo)
    assert sum(line.kind == "silhouette" for line in lines) == 6


def test_face_image_matches_label_colour(model: BoxModel) -> None:
    img = model.face_image(0, 2000.0)
    assert img.shape == (200, 90, 3)
    # the band is dark, a point in the clean margin has the label colour
    np.testing.assert_allclose(img[2, 45], model.border_rgb, atol=6)
    b = round((model.border + 0.5 * model.clean_margin) * 2000)
    np.testing.assert_allclose(img[100, b], model.faces[0].rgb, atol=8)


def test_bad_file_is_config_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("size = [1, 1, 1]\npoints = [[0, 0, 0]]\n")
    with pytest.raises(ConfigError):
        BoxModel.load(p)
    with pytest.raises(ConfigError):
        BoxModel.load(tmp_path / "missing.toml")
