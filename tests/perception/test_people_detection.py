"""People detection on synthetic depth frames (issue #6 acceptance numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from synthetic_depth import (
    depth_camera_pose,
    person_primitives,
    render_depth,
    room_primitives,
    table_primitives,
)

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from perception.people import (
    PeopleDetector,
    PeopleDetectorConfig,
    PeoplePerceptionError,
    backproject,
)

K = CameraIntrinsics()
BMC = depth_camera_pose()
HALF_FOV = math.atan(min(K.u0, K.width - K.u0) / K.px)  # [rad] narrower horizontal half-FOV


def _random_scene(rng: np.random.Generator) -> tuple[list, float, float]:
    """A person fully in view at 1-4 m, a table with the box elsewhere, three walls."""
    d = rng.uniform(1.0, 4.0)
    margin = math.atan2(0.35, d)  # keep the whole body (+-0.3 m with arms) inside the image
    b = rng.uniform(-(HALF_FOV - margin), HALF_FOV - margin)
    x, y = d * math.cos(b), d * math.sin(b)
    while True:
        tx, ty = rng.uniform(0.8, 3.5), rng.uniform(-1.5, 1.5)
        if math.hypot(tx - x, ty - y) > 0.8:
            break
    front = max(x + 0.5, rng.uniform(4.5, 6.0))
    scene = (
        person_primitives(x, y, rng.uniform(-math.pi, math.pi), rng.uniform(1.6, 1.85))
        + table_primitives(tx, ty, rng.uniform(0.6, 0.75))
        + room_primitives(front, rng.uniform(2.5, 3.5))
    )
    return scene, x, y


def test_person_detected_within_10cm_in_95_percent_of_frames() -> None:
    rng = np.random.default_rng(20240601)
    detector = PeopleDetector()
    errors, misses, extra = [], 0, 0
    n = 60
    for _ in range(n):
        scene, x, y = _random_scene(rng)
        result = detector.detect(render_depth(scene, BMC, K, rng=rng), K, BMC, stamp=0.0)
        if not result.ok:
            misses += 1
            continue
        e = [math.hypot(p.position_b[0] - x, p.position_b[1] - y) for p in result.detections]
        errors.append(min(e))
        extra += len(e) - 1
    errors = np.array(errors)
    assert misses / n <= 0.05
    assert np.mean(errors <= 0.10) >= 0.95
    assert np.median(errors) < 0.05
    assert extra == 0  # no false person from the table, the box or the walls


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6])
def test_no_false_person_from_table_box_and_walls(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scene = (
        table_primitives(rng.uniform(1.0, 2.5), rng.uniform(-0.8, 0.8), rng.uniform(0.6, 0.75))
        + table_primitives(rng.uniform(2.5, 3.5), rng.uniform(-1.5, 1.5), 0.72, with_box=False)
        + room_primitives(rng.uniform(2.0, 6.0), rng.uniform(1.0, 3.5))
    )
    result = PeopleDetector().detect(render_depth(scene, BMC, K, rng=rng), K, BMC, stamp=1.0)
    assert result.status == "no_person"
    assert result.detections == ()


def test_wall_seen_between_arm_and_torso_is_not_a_person() -> None:
    """A near person in front of a near wall leaves wall slivers in the gaps of the body."""
    rng = np.random.default_rng(7)
    scene = person_primitives(1.0, 0.0, 0.0) + room_primitives(3.2, 3.0)
    result = PeopleDetector().detect(render_depth(scene, BMC, K, rng=rng), K, BMC)
    assert len(result.detections) == 1
    np.testing.assert_allclose(result.detections[0].position_b[:2], [1.0, 0.0], atol=0.05)
    assert any("gap" in r.reason or "border" in r.reason for r in result.rejected)


def test_front_view_centre_without_noise() -> None:
    """Noise-free, facing the robot: the pi/4 body-depth model puts the centre within 5 cm
    (the orientation-averaged offset 0.12 m overshoots a frontal torso's 0.094 m)."""
    for d in (1.0, 2.0, 3.0, 4.0):
        depth = render_depth(person_primitives(d, 0.2, math.pi), BMC, K)
        (p,) = PeopleDetector().detect(depth, K, BMC).detections
        np.testing.assert_allclose(p.position_b, [d, 0.2, 0.0], atol=0.05)
        assert 0.3 <= p.width_m <= 0.7
        assert p.distance_m == pytest.approx(math.hypot(d, 0.2), abs=0.05)
        assert p.bearing_rad == pytest.approx(math.atan2(0.2, d), abs=0.02)


def test_person_cut_by_the_image_border_is_not_reported() -> None:
    x = 2.0
    y = x * math.tan(HALF_FOV)  # body axis on the image border: half the body out of view
    depth = render_depth(person_primitives(x, -y, 0.0), BMC, K)
    result = PeopleDetector().detect(depth, K, BMC)
    assert result.status == "no_person"
    assert any("border" in r.reason for r in result.rejected)


def test_short_object_and_tall_object_rejected_by_height() -> None:
    level = depth_camera_pose(pitch=0.0)  # sees up to 2.5 m at 3 m: the whole pole
    child = person_primitives(3.0, 0.0, 0.0, height=0.95)  # top below 1.0 m
    pole = person_primitives(3.0, 0.0, 0.0, height=2.25)  # top 2.25 m > 2.1 m
    adult = person_primitives(3.0, 0.0, 0.0, height=1.75)
    det = PeopleDetector()
    for scene in (child, pole):
        assert det.detect(render_depth(scene, level, K), K, level).detections == ()
    (p,) = det.detect(render_depth(adult, level, K), K, level).detections
    assert p.top_m == pytest.approx(1.75, abs=0.1)  # 98th percentile: a bit below the crown


def test_empty_nan_and_malformed_frames_fail_cleanly() -> None:
    det = PeopleDetector()
    zeros = det.detect(np.zeros((K.height, K.width), np.float32), K, BMC, stamp=2.0)
    assert zeros.status == "empty_frame" and "no depth return" in zeros.reason
    assert zeros.stamp == 2.0
    nans = det.detect(np.full((K.height, K.width), np.nan, np.float32), K, BMC)
    assert nans.status == "empty_frame" and "finite" in nans.reason
    wrong = det.detect(np.ones((10, 10), np.float32), K, BMC)
    assert wrong.status == "invalid_frame"
    flat = det.detect(np.ones(5, np.float32), K, BMC)
    assert flat.status == "invalid_frame"
    assert det.detect_frame(None, BMC).status == "empty_frame"
    with pytest.raises(PeoplePerceptionError):
        det.detect(np.ones((K.height, K.width), np.float32), K, np.eye(3))


def test_nan_and_inf_pixels_are_ignored() -> None:
    rng = np.random.default_rng(3)
    depth = render_depth(person_primitives(2.5, 0.0, 0.0), BMC, K, rng=rng)
    holes = rng.random(depth.shape) < 0.1
    depth[holes] = np.nan
    depth[rng.random(depth.shape) < 0.02] = np.inf
    (p,) = PeopleDetector().detect(depth, K, BMC).detections
    np.testing.assert_allclose(p.position_b[:2], [2.5, 0.0], atol=0.08)


def test_backproject_round_trip() -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 5.0, (K.height, K.width)).astype(np.float32)
    depth[0, 0] = 0.0
    p_c, uv = backproject(depth, K)
    assert len(p_c) == K.height * K.width - 1
    np.testing.assert_allclose(K.project(p_c), uv, atol=1e-6)
    np.testing.assert_allclose(p_c[:, 2], depth[uv[:, 1], uv[:, 0]], rtol=1e-6)


def test_config_validation() -> None:
    with pytest.raises(ConfigError):
        PeopleDetectorConfig(min_width_m=1.0, max_width_m=0.5)
    with pytest.raises(ConfigError):
        PeopleDetectorConfig(band_min_m=1.2)  # above min_top_m
    with pytest.raises(ConfigError):
        PeopleDetectorConfig(pixel_stride=0)
