"""Tracker leaves: status mapping, blackboard writes, one call per frame, faults."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status
from tree_fakes import (
    BOX_INITIALISING,
    BOX_LOST,
    BOX_NAN,
    BOX_NOT_IN_VIEW,
    BOX_TRACKING,
    HAND_LOST,
    HAND_TRACKING,
    PERSON_LOST,
    PERSON_VISIBLE,
    BoxObs,
    FakeBoxTracker,
    FakeHandTracker,
    FakePersonTracker,
    FakeRobot,
)

from behaviours import keys
from behaviours.common import INITIAL_VALUES, BehavioursError
from behaviours.track_box import TrackBox
from behaviours.track_hand import TrackHand
from behaviours.track_person import TrackPerson
from core.errors import PepperTaskError


def reader(*names: str) -> py_trees.blackboard.Client:
    client = py_trees.blackboard.Client(name="test-reader")
    for name in names:
        client.register_key(name, access=Access.READ)
    return client


def tick(leaf: py_trees.behaviour.Behaviour, robot: FakeRobot, n: int = 1) -> list[Status]:
    out = []
    for _ in range(n):
        leaf.tick_once()
        out.append(leaf.status)
        robot.advance()
    return out


@pytest.mark.parametrize(
    ("obs", "status"),
    [
        (BOX_TRACKING, Status.SUCCESS),
        (BOX_INITIALISING, Status.RUNNING),
        (BOX_LOST, Status.FAILURE),
        (BOX_NOT_IN_VIEW, Status.FAILURE),
        (BOX_NAN, Status.FAILURE),
        (BoxObs("confused"), Status.FAILURE),
    ],
)
def test_track_box_maps_observation_to_status(obs: BoxObs, status: Status) -> None:
    robot, tracker = FakeRobot(), FakeBoxTracker(obs)
    leaf = TrackBox("Box?", robot, tracker)
    leaf.setup()
    assert tick(leaf, robot) == [status]
    assert robot.is_stopped() and robot.stops == 0  # a perception leaf commands nothing


def test_track_box_writes_the_observation() -> None:
    robot, tracker = FakeRobot(), FakeBoxTracker(BOX_TRACKING)
    leaf = TrackBox("Box?", robot, tracker)
    tick(leaf, robot, 3)  # t = 0, 0.05, 0.1 -> frames 0, 0, 1
    bb = reader(*leaf.bb.write)
    np.testing.assert_allclose(bb.get(keys.BOX_CMO), BOX_TRACKING.cMo, atol=0.0)
    assert bb.get(keys.BOX_STATUS) == "tracking"
    assert bb.get(keys.BOX_SEQ) == 1
    np.testing.assert_allclose(bb.get(keys.BOX_STAMP), 0.1, atol=1e-12)
    np.testing.assert_allclose(bb.get(keys.BOX_QUALITY), 0.9, atol=1e-12)
    assert "quality 0.90" in leaf.feedback_message


def test_track_box_processes_each_frame_once_across_leaves() -> None:
    robot, tracker = FakeRobot(frame_rate=10.0), FakeBoxTracker(BOX_TRACKING)
    a, b = TrackBox("Box? a", robot, tracker), TrackBox("Box? b", robot, tracker)
    for _ in range(20):  # 1 s at 20 Hz, camera at 10 Hz -> 10 frames
        a.tick_once()
        b.tick_once()
        robot.advance()
    np.testing.assert_allclose(tracker.stamps, np.arange(10) * 0.1, atol=1e-9)


def test_track_box_nan_pose_is_a_clean_failure() -> None:
    robot, tracker = FakeRobot(), FakeBoxTracker(BOX_NAN)
    leaf = TrackBox("Box?", robot, tracker)
    assert tick(leaf, robot) == [Status.FAILURE]
    bb = reader(keys.BOX_STATUS, keys.BOX_CMO, keys.BOX_REASON)
    assert bb.get(keys.BOX_STATUS) == "lost"
    assert bb.get(keys.BOX_CMO) is None
    assert "non-finite" in bb.get(keys.BOX_REASON)


def test_track_box_recovers_when_the_box_comes_into_view() -> None:
    robot, tracker = FakeRobot(), FakeBoxTracker(BOX_NOT_IN_VIEW)
    tracker.schedule(0.2, BOX_INITIALISING)
    tracker.schedule(0.4, BOX_TRACKING)
    leaf = TrackBox("Box?", robot, tracker)
    F, R, S = Status.FAILURE, Status.RUNNING, Status.SUCCESS
    assert tick(leaf, robot, 10) == [F, F, F, F, R, R, R, R, S, S]


def test_track_box_fails_on_a_stale_camera() -> None:
    robot, tracker = FakeRobot(), FakeBoxTracker(BOX_TRACKING)
    leaf = TrackBox("Box?", robot, tracker, max_age=0.5)
    assert tick(leaf, robot, 2) == [Status.SUCCESS] * 2
    robot.camera_on = False
    robot._last_frame = None  # the camera delivers nothing any more
    statuses = tick(
        leaf, robot, 12
    )  # t = 0.1 ... 0.65; newest frame exposed at 0 -> stale at t > 0.5
    assert statuses == [Status.SUCCESS] * 9 + [Status.FAILURE] * 3
    assert "no new camera frame for 0.65 s" in leaf.feedback_message


def test_track_box_waits_for_the_first_frame() -> None:
    robot, tracker = FakeRobot(), FakeBoxTracker(BOX_TRACKING)
    robot.camera_on = False
    leaf = TrackBox("Box?", robot, tracker)
    assert tick(leaf, robot, 3) == [Status.RUNNING] * 3
    assert tracker.stamps == []


def test_track_box_tracker_error_is_a_failure() -> None:
    class Broken:
        def track(self, image, intrinsics, stamp):
            raise PepperTaskError("model file unreadable")

    robot = FakeRobot()
    leaf = TrackBox("Box?", robot, Broken())  # type: ignore[arg-type]
    assert tick(leaf, robot) == [Status.FAILURE]
    assert "tracker error: model file unreadable" in leaf.feedback_message


def test_setup_rejects_a_module_that_does_not_fit() -> None:
    leaf = TrackBox("Box?", FakeRobot(), object())  # type: ignore[arg-type]
    with pytest.raises(BehavioursError, match="does not implement BoxTracker"):
        leaf.setup()


def test_track_hand_status_and_writes() -> None:
    robot, tracker = FakeRobot(), FakeHandTracker(HAND_TRACKING)
    tracker.schedule(0.1, HAND_LOST)
    leaf = TrackHand("Markers?", robot, tracker)
    leaf.setup()
    assert tick(leaf, robot, 3) == [Status.SUCCESS, Status.SUCCESS, Status.FAILURE]
    bb = reader(keys.HAND_STATUS, keys.HAND_CMH, keys.HAND_MARKERS, keys.HAND_REASON)
    assert bb.get(keys.HAND_STATUS) == "lost"
    assert bb.get(keys.HAND_CMH) is None
    assert bb.get(keys.HAND_MARKERS) == 2
    assert leaf.feedback_message == "lost: 2 roundels found"
    assert robot.stops == 0


def test_track_hand_nan_pose_is_a_clean_failure() -> None:
    from tree_fakes import NAN_POSE, HandObs

    robot = FakeRobot()
    leaf = TrackHand("Markers?", robot, FakeHandTracker(HandObs("tracking", NAN_POSE, "", 4)))
    assert tick(leaf, robot) == [Status.FAILURE]
    assert "non-finite" in leaf.feedback_message


def test_track_person_status_and_writes() -> None:
    robot = FakeRobot()
    tracker = FakePersonTracker(PERSON_LOST)
    tracker.schedule(0.1, PERSON_VISIBLE)
    leaf = TrackPerson("Person?", robot, tracker)
    leaf.setup()
    assert tick(leaf, robot, 3) == [Status.FAILURE, Status.FAILURE, Status.SUCCESS]
    bb = reader(keys.PERSON_CMP, keys.PERSON_STATUS)
    np.testing.assert_allclose(bb.get(keys.PERSON_CMP), PERSON_VISIBLE.cMp, atol=0.0)
    assert bb.get(keys.PERSON_STATUS) == "visible"


def test_initial_values_cover_every_key() -> None:
    assert set(INITIAL_VALUES) == set(keys.ALL_KEYS)
