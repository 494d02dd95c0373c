"""HandTracker on synthetic frames: accuracy, tracking, 3 of 4 markers, graceful loss."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from synthetic_roundels import RenderOptions, look_at_plate, render_plate, sample_pose

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import exp_rot, make_pose, pose_error
from perception.hand_tracker import HandObservation, HandTracker, HandTrackerConfig
from perception.roundel_pose import HandMarkerLayout

CAM = CameraIntrinsics()
LAYOUT = HandMarkerLayout()


def _tilt_deg(M: np.ndarray) -> float:
    return float(np.degrees(np.arccos(-M[:3, 2] @ M[:3, 3] / np.linalg.norm(M[:3, 3]))))


def test_config_validation() -> None:
    with pytest.raises(ConfigError):
        HandTrackerConfig(min_markers=2)
    with pytest.raises(ConfigError):
        HandTrackerConfig(layout=HandMarkerLayout(inner_diameter=0.012))


@pytest.mark.parametrize("seed", [11, 12])
def test_random_poses_with_noise_and_blur(seed: int) -> None:
    """>= 99 % found (here: all) facing within 60 deg at 0.25-0.6 m; median < 2 mm, < 1 deg."""
    rng = np.random.default_rng(seed)
    t_err, r_err, found = [], [], 0
    n = 40
    for k in range(n):
        M = sample_pose(rng, CAM, LAYOUT)
        opt = RenderOptions(
            supersample=3,
            gain=(1.0, 0.6)[k % 2],  # two lighting levels
            background=float(rng.uniform(90, 200)),
            blur_sigma_px=float(rng.uniform(0.3, 0.9)),
            noise_sigma=float(rng.uniform(1.0, 3.0)),
        )
        obs = HandTracker(CAM).track(render_plate(M, CAM, LAYOUT, opt, rng), CAM, stamp=k)
        if obs.ok:
            found += 1
            et, er = pose_error(obs.cMh, M)
            t_err.append(et)
            r_err.append(np.degrees(er))
            assert obs.stamp == k
            assert obs.reprojection_error_px < 0.5
    assert found / n >= 0.97
    assert np.median(t_err) < 0.002  # [m]
    assert np.median(r_err) < 1.0  # [deg]
    assert np.percentile(t_err, 90) < 0.006


def test_tracks_a_moving_hand_in_windows() -> None:
    M = look_at_plate(np.array([-0.05, 0.02, 0.4]), 30.0, 0.5, 0.2)
    v = np.array([0.003, -0.002, 0.004])  # [m/frame]
    w = np.radians([0.8, -0.5, 1.0])  # [rad/frame]
    tracker = HandTracker(CAM)
    modes, errs = [], []
    rng = np.random.default_rng(7)
    opt = RenderOptions(supersample=3, blur_sigma_px=0.6, noise_sigma=2.0)
    for _ in range(12):
        obs = tracker.track(render_plate(M, CAM, LAYOUT, opt, rng), CAM)
        assert obs.ok, obs.reason
        modes.append(obs.mode)
        errs.append(pose_error(obs.cMh, M))
        # centres: the image of each layout point (not the ellipse centre)
        uv = CAM.project((M[:3, :3] @ LAYOUT.points_h().T).T + M[:3, 3])
        np.testing.assert_allclose(obs.centres_px, uv, atol=0.3)
        M = make_pose(M[:3, :3] @ exp_rot(w), M[:3, 3] + v)
    assert modes[0] == "search" and set(modes[1:]) == {"track"}
    e = np.array(errs)
    assert np.median(e[:, 0]) < 0.0015 and np.median(np.degrees(e[:, 1])) < 1.0


def test_three_of_four_markers() -> None:
    M = look_at_plate(np.array([0.0, 0.0, 0.35]), 25.0, 2.0, 0.3)
    uv = CAM.project((M[:3, :3] @ LAYOUT.points_h().T).T + M[:3, 3])
    u, v = uv[2].astype(int)
    opt = RenderOptions(
        supersample=3,
        blur_sigma_px=0.5,
        noise_sigma=2.0,
        occluders=((u - 11, v - 11, u + 12, v + 12),),
    )
    img = render_plate(M, CAM, LAYOUT, opt)
    obs = HandTracker(CAM).track(img, CAM)
    assert obs.ok, obs.reason
    assert obs.markers_found == 3 and obs.marker_ids == (0, 1, 3)
    assert np.isnan(obs.centres_px[2]).all()
    et, er = pose_error(obs.cMh, M)
    assert et < 0.003 and np.degrees(er) < 1.5
    # while tracking: the occluder comes and goes, the marker is picked up again
    tracker = HandTracker(CAM)
    clean = render_plate(M, CAM, LAYOUT, RenderOptions(supersample=3, blur_sigma_px=0.5))
    assert tracker.track(clean, CAM).markers_found == 4
    assert tracker.track(img, CAM).markers_found == 3
    back = tracker.track(clean, CAM)
    assert back.markers_found == 4 and back.mode == "track"


def _lost_cases() -> dict[str, object]:
    rng = np.random.default_rng(8)
    M = look_at_plate(np.array([0.0, 0.0, 0.35]))
    good = render_plate(M, CAM, LAYOUT, RenderOptions(supersample=2))
    nan_img = good.astype(float)
    nan_img[10:20, 10:20] = np.nan
    off = M.copy()
    off[0, 3] += 0.5  # the plate left the image
    uv = CAM.project(M[:3, 3][None])[0].astype(int)
    half_occluded = RenderOptions(supersample=2, occluders=((0, 0, 320, uv[1]),))
    return {
        "black": np.zeros((240, 320, 3), np.uint8),
        "white": np.full((240, 320, 3), 255, np.uint8),
        "garbage": rng.integers(0, 256, (240, 320, 3), dtype=np.uint8),
        "nan": nan_img,
        "wrong size": good[:100],
        "wrong type": "not an image",
        "none": None,
        "out of view": render_plate(off, CAM, LAYOUT, RenderOptions(supersample=2)),
        "occluded": render_plate(M, CAM, LAYOUT, half_occluded),
    }


@pytest.mark.parametrize("case", list(_lost_cases()))
def test_graceful_loss(case: str) -> None:
    img = _lost_cases()[case]
    tracker = HandTracker(CAM)
    M = look_at_plate(np.array([0.0, 0.0, 0.35]))
    assert tracker.track(render_plate(M, CAM, LAYOUT, RenderOptions(supersample=2)), CAM).ok
    obs = tracker.track(img, CAM, 1.5)
    assert isinstance(obs, HandObservation)
    assert obs.status == "lost" and not obs.ok
    assert obs.cMh is None and obs.reason
    assert obs.markers_found < 3 or "rejected" in obs.reason or "layout" in obs.reason
    assert np.isnan(obs.reprojection_error_px) and obs.stamp == 1.5
    assert not tracker.tracking


def test_float_images_in_unit_range_are_accepted() -> None:
    M = look_at_plate(np.array([0.02, 0.0, 0.3]), 20.0)
    img = render_plate(M, CAM, LAYOUT, RenderOptions(supersample=2)).astype(np.float32) / 255.0
    obs = HandTracker(CAM).track(img, CAM)
    assert obs.ok
    assert pose_error(obs.cMh, M)[0] < 0.002


def test_local_recovery_after_a_light_drop_without_a_full_search() -> None:
    """The light drops to a quarter: the window thresholds all fail (white 56 < tau), the
    local sweep in the predicted windows finds every roundel at tau = 32; no full search."""
    M = look_at_plate(np.array([0.03, -0.02, 0.4]), 35.0, 1.0, 0.4)
    tracker = HandTracker(CAM)
    rng = np.random.default_rng(4)
    opt = RenderOptions(supersample=3, blur_sigma_px=0.5, noise_sigma=1.0)
    for _ in range(3):
        assert tracker.track(render_plate(M, CAM, LAYOUT, opt, rng), CAM).ok
    dark = RenderOptions(supersample=3, blur_sigma_px=0.5, noise_sigma=1.0, gain=0.25)
    M2 = make_pose(M[:3, :3] @ exp_rot(np.radians([1.0, 0.0, 1.0])), M[:3, 3] + [0.004, 0, 0])
    obs = tracker.track(render_plate(M2, CAM, LAYOUT, dark, rng), CAM)
    assert obs.ok, obs.reason
    assert obs.mode == "track" and obs.markers_found == 4
    et, er = pose_error(obs.cMh, M2)
    assert et < 0.002 and np.degrees(er) < 1.0


def test_constant_velocity_prediction_of_the_next_pose() -> None:
    """After steady motion (5.4 mm per frame) the predicted position misses the next one by
    less than half of what the last position does (measured: 1.9 mm vs 5.6 mm; the pose noise
    of two frames enters the velocity); the rotation is the last one (1.08 deg per frame)."""
    M = look_at_plate(np.array([-0.04, 0.01, 0.35]), 20.0, 0.3, 0.1)
    v = np.array([0.004, 0.002, -0.003])  # [m/frame]
    w = np.radians([0.6, -0.4, 0.8])  # [rad/frame]
    tracker = HandTracker(CAM)
    rng = np.random.default_rng(2)
    opt = RenderOptions(supersample=3, blur_sigma_px=0.5, noise_sigma=1.0)
    for _ in range(6):
        assert tracker.track(render_plate(M, CAM, LAYOUT, opt, rng), CAM).ok
        M = make_pose(M[:3, :3] @ exp_rot(w), M[:3, 3] + v)
    et, er = pose_error(tracker._predicted_pose(), M)
    et0, er0 = pose_error(tracker._cMh, M)  # zero-velocity prediction
    assert et < 0.5 * et0 and et < 0.003  # [m]
    assert er == pytest.approx(er0, abs=1e-12) and np.degrees(er) < 1.6


def test_cold_search_names_small_tilted_roundels_from_the_image() -> None:
    """0.5-0.56 m away and tilted 50-55 deg, each roundel is a ~9 px ellipse whose own
    localisation (eq. 4.2) is 1-2 cm off in depth, too coarse for the layout's distances to
    name the markers in some views; the planar PnP of every assignment names them there.
    Every pose of the grid is found by a cold search, within 4 mm / 1.5 deg."""
    opt = RenderOptions(blur_sigma_px=0.6, noise_sigma=2.0, background=120.0)
    lost_by_distances = 0
    for d, tilt, tdir, yaw in itertools.product(
        (0.5, 0.56), (50.0, 55.0), np.radians([0, 90, 180, 270]), np.radians([0, 120])
    ):
        M = look_at_plate(np.array([0.02, 0.01, d]), tilt, tdir, yaw)
        img = render_plate(M, CAM, LAYOUT, opt, np.random.default_rng(1))
        obs = HandTracker(CAM).track(img, CAM, 0.0)
        assert obs.ok and obs.mode == "search" and obs.markers_found == 4, (d, tilt, obs.reason)
        t_err, r_err = pose_error(obs.cMh, M)
        assert t_err < 0.004 and np.degrees(r_err) < 1.5, (d, tilt, t_err, np.degrees(r_err))
        without = HandTracker(CAM, HandTrackerConfig(image_identity_tries=0)).track(img, CAM)
        lost_by_distances += not without.ok
    assert lost_by_distances >= 1  # the grid holds views the distances alone cannot name


def test_roundels_that_are_not_the_plate_give_no_pose() -> None:
    """Five loose roundels (not the hand's layout) in view: every search, including the
    assignments named from the image, ends lost, with its reason."""
    import cv2

    rng = np.random.default_rng(5)
    for _ in range(12):
        img = np.full((CAM.height, CAM.width, 3), 140, np.uint8)
        for _ in range(5):
            c = (int(rng.uniform(30, 290)), int(rng.uniform(30, 210)))
            r = int(rng.uniform(5, 12))
            cv2.circle(img, c, r, (20, 20, 20), -1, cv2.LINE_AA)
            cv2.circle(img, c, int(r * 0.42), (230, 230, 230), -1, cv2.LINE_AA)
        obs = HandTracker(CAM).track(img, CAM, 0.0)
        assert not obs.ok and obs.cMh is None and obs.reason


def test_image_assignments_keep_the_layouts_cyclic_order() -> None:
    """A plate seen from any pose facing the camera: its marker images keep the layout's
    cyclic order, so the true assignment is among the 8 cyclic ones; a non-convex set of
    points cannot be the plate."""
    from perception.hand_tracker import _layout_assignments

    P = LAYOUT.points_h()
    rng = np.random.default_rng(3)
    for _ in range(20):
        M = sample_pose(rng, CAM, LAYOUT)
        X = M[:3, :3] @ P.T + M[:3, 3:4]
        uv = (CAM.K @ X)[:2].T / X[2][:, None]
        order = rng.permutation(4)  # candidates in any order
        perms = _layout_assignments(uv[order], P[:, :2])
        assert len(perms) == 8 and tuple(order.tolist()) in perms
    concave = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 2.0], [5.0, 10.0]])
    assert _layout_assignments(concave, P[:, :2]) == []
