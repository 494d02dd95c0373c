"""Constant-velocity Kalman people tracker, grace period, person-still detector."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from perception.people import PeoplePerceptionError
from perception.people_tracker import (
    PeopleTracker,
    PeopleTrackerConfig,
    PersonStillConfig,
    PersonStillDetector,
)

DT = 1.0 / 15.0  # [s] depth frame period


def _odom_pose(x: float, y: float, yaw: float) -> np.ndarray:
    M = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    M[:2, :2] = [[c, -s], [s, c]]
    M[:2, 3] = (x, y)
    return M


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_velocity_and_position_estimates_converge(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tracker = PeopleTracker()
    sigma = tracker.config.meas_std_m  # [m] detections as noisy as the filter assumes
    v = np.array([0.4, -0.2])  # [m/s]
    errs, verrs = [], []
    for k in range(int(6.0 / DT)):
        t = k * DT
        truth = np.array([2.0, 0.5]) + v * t
        tracker.update([truth + rng.normal(0.0, sigma, 2)], t)
        if t > 3.0:
            (tr,) = tracker.visible
            errs.append(np.linalg.norm(tr.position_odom - truth))
            verrs.append(np.linalg.norm(tr.velocity_odom - v))
    assert tracker.visible[0].track_id == 1
    raw_rms = sigma * math.sqrt(2.0)  # [m] 2-D rms error of one raw detection
    assert math.sqrt(np.mean(np.square(errs))) < 0.8 * raw_rms  # 30 seeds: <= 0.78 raw_rms
    assert max(verrs) < 0.25  # 30 seeds: <= 0.21 m/s
    assert np.mean(verrs) < 0.1  # 30 seeds: <= 0.072 m/s


def test_id_kept_through_short_occlusion_and_dropped_after_grace_period() -> None:
    cfg = PeopleTrackerConfig(grace_period_s=2.0)
    tracker = PeopleTracker(cfg)
    v = np.array([0.3, 0.0])
    t = 0.0
    for k in range(30):
        t = k * DT
        tracker.update([np.array([2.0, 0.0]) + v * t], t)
    (tr,) = tracker.visible
    # occlusion of 1.2 s < grace period: the track coasts in the not-visible list
    t_occ = t
    for k in range(1, 19):
        up = tracker.update([], t_occ + k * DT)
        assert up.visible == () and len(up.not_visible) == 1 and up.dropped == ()
    coasted = tracker.not_visible[0]
    np.testing.assert_allclose(
        coasted.position_odom, np.array([2.0, 0.0]) + v * (t_occ + 18 * DT), atol=0.05
    )
    t = t_occ + 19 * DT
    up = tracker.update([np.array([2.0, 0.0]) + v * t], t)
    assert [p.track_id for p in up.visible] == [tr.track_id]
    assert up.arrived == ()
    # now gone for good: dropped exactly at the first update past the grace period
    last = t
    k = 0
    while True:
        k += 1
        up = tracker.update([], last + k * DT)
        if up.dropped:
            break
        assert k * DT <= cfg.grace_period_s + 1e-9
    (gone,) = up.dropped
    assert gone.track_id == tr.track_id and gone.last_seen == last
    assert "grace period" in gone.reason
    assert k * DT > cfg.grace_period_s and (k - 1) * DT <= cfg.grace_period_s + 1e-9
    assert tracker.track(tr.track_id) is None and tracker.not_visible == ()
    # the same person coming back later is a new person
    up = tracker.update([np.array([3.0, 0.0])], last + k * DT + 0.1)
    up = tracker.update([np.array([3.0, 0.0])], last + k * DT + 0.2)
    assert up.arrived == (tr.track_id + 1,)


def test_tentative_blob_is_dropped_and_never_listed() -> None:
    tracker = PeopleTracker()
    up = tracker.update([np.array([1.0, 1.0])], 0.0)
    assert up.visible == () and up.arrived == ()
    up = tracker.update([], DT)
    assert up.visible == () and up.not_visible == ()
    assert "tentative" in up.dropped[0].reason


def test_two_people_keep_their_ids() -> None:
    rng = np.random.default_rng(5)
    tracker = PeopleTracker()
    a0, b0 = np.array([2.0, 1.0]), np.array([2.0, -1.0])
    va, vb = np.array([0.0, -0.3]), np.array([0.3, 0.0])
    for k in range(60):
        t = k * DT
        dets = [a0 + va * t + rng.normal(0, 0.04, 2), b0 + vb * t + rng.normal(0, 0.04, 2)]
        if k % 2:
            dets.reverse()  # order of detections is irrelevant
        tracker.update(dets, t)
    ids = {p.track_id: p for p in tracker.visible}
    assert set(ids) == {1, 2}
    np.testing.assert_allclose(ids[1].position_odom, a0 + va * 59 * DT, atol=0.08)
    np.testing.assert_allclose(ids[2].position_odom, b0 + vb * 59 * DT, atol=0.08)


def test_tracking_in_odometry_frame_while_the_robot_turns() -> None:
    """A standing person seen from a rotating, moving base has zero velocity in odom."""
    tracker = PeopleTracker()
    p_odom = np.array([2.5, 0.8, 0.0])
    for k in range(60):
        t = k * DT
        odomMb = _odom_pose(0.2 * t, 0.0, 0.5 * t)
        p_b = (np.linalg.inv(odomMb) @ np.append(p_odom, 1.0))[:3]
        tracker.update([p_b], t, odomMb)
    (tr,) = tracker.visible
    np.testing.assert_allclose(tr.velocity_odom, [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(tr.position_in_base(odomMb), p_b * [1, 1, 0], atol=1e-6)
    np.testing.assert_allclose(tr.velocity_in_base(odomMb), [0.0, 0.0, 0.0], atol=1e-6)
    assert tracker.select_target(None, odomMb).track_id == tr.track_id


def test_select_target_prefers_the_kept_id_then_the_nearest() -> None:
    tracker = PeopleTracker()
    for k in range(3):
        tracker.update([np.array([3.0, 0.0]), np.array([1.5, 0.5])], k * DT)
    far = min(tracker.visible, key=lambda p: -p.position_odom[0])
    near = max(tracker.visible, key=lambda p: -p.position_odom[0])
    assert tracker.select_target().track_id == near.track_id
    assert tracker.select_target(far.track_id).track_id == far.track_id
    tracker.update([np.array([1.5, 0.5])], 3 * DT)  # far one occluded: still the kept target
    assert tracker.select_target(far.track_id).track_id == far.track_id
    assert tracker.select_target(999).track_id == near.track_id


def test_time_and_config_errors() -> None:
    tracker = PeopleTracker()
    tracker.update([], 1.0)
    with pytest.raises(PeoplePerceptionError):
        tracker.update([], 0.5)
    with pytest.raises(PeoplePerceptionError):
        tracker.update([], math.nan)
    tracker.update([np.array([np.nan, 1.0])], 1.1)  # a non-finite detection is skipped
    assert tracker.update([], 1.2).dropped == ()
    with pytest.raises(ConfigError):
        PeopleTrackerConfig(grace_period_s=0.0)
    with pytest.raises(ConfigError):
        PersonStillConfig(speed_threshold_mps=0.0)


@pytest.mark.parametrize("seed", [10, 11, 12, 13, 14])
def test_person_still_detected_after_stop_never_while_walking(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tracker = PeopleTracker()
    still = PersonStillDetector()
    p = np.array([1.5, 0.0])
    v = np.array([0.5, 0.2])  # walking [m/s]
    t_stop = 5.0
    first_still = None
    for k in range(int(9.0 / DT)):
        t = k * DT
        if t < t_stop:
            p = p + v * DT if k else p
        tracker.update([p + rng.normal(0.0, tracker.config.meas_std_m, 2)], t)
        vis = tracker.visible
        if not vis:
            continue
        is_still = still.update(vis[0].speed, t)
        if t < t_stop:
            assert not is_still
        elif is_still and first_still is None:
            first_still = t
    assert first_still is not None
    # hold time 1.0 s plus the filter's lag to bring the speed under 0.2 m/s
    assert 1.0 <= first_still - t_stop <= 2.5


def test_person_still_detector_logic() -> None:
    det = PersonStillDetector(PersonStillConfig(speed_threshold_mps=0.1, hold_time_s=0.5))
    assert not det.update(0.05, 0.0)
    assert not det.update(0.05, 0.4)
    assert det.update(0.05, 0.5) and det.still_since == 0.0
    assert not det.update(0.2, 0.6) and det.still_since is None
    assert not det.update(0.0, 0.7)
    assert not det.update(math.nan, 1.3)
    assert not det.update(0.0, 1.4)
    assert not det.update(0.0, 1.0)  # time went back: the wait restarts at 1.0
    assert det.update(0.0, 1.5)


def _turn_back_run(cfg: PeopleTrackerConfig, seed: int) -> tuple[float, int, set[int]]:
    """A walker at 0.8 m/s turns back at t = 3 s (a velocity step to -0.8 m/s), 10 Hz
    detections; returns (|v error| two frames after the turn [m/s], frames flagged
    manoeuvring before the turn, ids seen)."""
    rng = np.random.default_rng(seed)
    tracker = PeopleTracker(cfg)
    dt, t_turn = 0.1, 3.0  # [s]
    p, v = np.array([1.0, 0.5]), np.array([0.8, 0.0])
    flagged, ids, err = 0, set(), math.nan
    for k in range(int(4.0 / dt) + 1):
        t = k * dt
        if k:
            p = p + v * dt
        if t >= t_turn - 1e-9:
            v = np.array([-0.8, 0.0])
        tracker.update([p + rng.normal(0.0, cfg.meas_std_m, 2)], t)
        if k == 0:
            continue  # tentative until its second detection
        (tr,) = tracker.visible
        ids.add(tr.track_id)
        flagged += int(tr.maneuvering and t < t_turn)
        if abs(t - (t_turn + 0.2)) < 1e-6:
            err = float(np.linalg.norm(tr.velocity_odom - v))
    return err, flagged, ids


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_manoeuvre_detection_follows_a_turn_back_within_two_frames(seed: int) -> None:
    err, flagged, ids = _turn_back_run(PeopleTrackerConfig(), seed)
    no_detect, _, _ = _turn_back_run(PeopleTrackerConfig(maneuver_chi2=1e9), seed)
    assert ids == {1}  # the turned-back walker keeps their track (the gate allows manoeuvres)
    assert flagged == 0  # steady walking is not a manoeuvre
    assert err < 0.5, err  # of a 1.6 m/s velocity step; 20 seeds: median 0.20, max 0.40 m/s
    assert no_detect > 0.55, no_detect  # the filter without it lags (20 seeds: >= 0.60 m/s)


def test_false_manoeuvres_are_rare_on_steady_walking() -> None:
    rng = np.random.default_rng(7)
    tracker = PeopleTracker()
    v = np.array([0.3, 0.6])
    flagged = 0
    n = 2000  # frames at 10 Hz
    for k in range(n):
        t = 0.1 * k
        tracker.update([np.array([1.0, -1.0]) + v * t + rng.normal(0.0, 0.02, 2)], t)
        flagged += int(k > 0 and tracker.visible[0].maneuvering)
    assert flagged / n < 0.01, flagged  # two chi^2 tests at 99.9 %: expect ~0.2 %


def test_snapshot_extrapolates_over_the_latency() -> None:
    tracker = PeopleTracker()
    v = np.array([0.5, -0.25])
    for k in range(30):
        tracker.update([np.array([2.0, 1.0]) + v * 0.1 * k], 0.1 * k)
    (tr,) = tracker.visible
    assert tr.stamp == pytest.approx(2.9)
    later = tr.at(3.05)
    np.testing.assert_allclose(later.position_odom, tr.position_odom + tr.velocity_odom * 0.15)
    np.testing.assert_allclose(later.position_odom, [2.0, 1.0] + v * 3.05, atol=5e-3)
    assert later.stamp == pytest.approx(3.05)
    assert np.trace(later.covariance) > np.trace(tr.covariance)
    assert tr.at(2.0) is tr and tr.at(math.nan) is tr  # never backwards
    with pytest.raises(ConfigError):
        PeopleTrackerConfig(maneuver_accel_std=0.5)  # below accel_std
