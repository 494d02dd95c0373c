"""HandTracker on frames rendered from the MuJoCo world (bottom camera, two light levels).

Frames come from the benchmark's scene (:class:`pepper_task.bench.hand_tracker.MujocoHandScene`):
seeded right-arm/head configurations driven by SimRobot velocity commands, and, for 0.5-0.6 m
(beyond the arm's reach with every roundel in view), a replica of the hand plate on a mocap body.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.frames import pose_error
from perception.hand_tracker import HandTracker

pytest.importorskip("mujoco")
bench = pytest.importorskip("pepper_task.bench.hand_tracker")


@pytest.fixture(scope="module")
def scene():
    s = bench.MujocoHandScene()
    yield s
    s.close()


@pytest.fixture(scope="module")
def sequences(scene) -> list:
    """Six sequences of 12 frames (arm, arm, arm, far, arm, arm...), lights alternating."""
    return list(scene.frames(np.random.default_rng(5), 72, 12, far_fraction=0.25))


def _errors(frames: list, tracker: HandTracker, fresh_each: bool) -> tuple[int, int, list, list]:
    found = eligible = 0
    t_err, r_err = [], []
    for f in frames:
        if fresh_each or f.index == 0:
            tracker.reset()
        obs = tracker.track(f.image, stamp=f.stamp)
        if not f.eligible:
            continue
        eligible += 1
        if obs.ok:
            found += 1
            et, er = pose_error(obs.cMh, f.cMh)
            t_err.append(et)
            r_err.append(np.degrees(er))
    return found, eligible, t_err, r_err


def test_rendered_views_cover_the_working_range(sequences: list) -> None:
    d = np.array([f.distance for f in sequences if f.eligible])
    assert d.min() < 0.32 and d.max() > 0.55  # [m] 0.25-0.6 m working range
    assert {f.kind for f in sequences} == {"arm", "far"}
    assert sum(f.eligible for f in sequences) >= 0.9 * len(sequences)


def test_cold_search_on_rendered_views(sequences: list) -> None:
    """Every frame searched from scratch. Measured: 72/72 found, median 0.63 mm, 0.23 deg."""
    found, eligible, t_err, r_err = _errors(sequences, HandTracker(), fresh_each=True)
    assert found / eligible >= 0.97
    assert np.median(t_err) < 0.002  # [m]
    assert np.median(r_err) < 1.0  # [deg]
    assert np.percentile(t_err, 90) < 0.004


def test_frame_to_frame_tracking_on_rendered_sequences(sequences: list) -> None:
    """Tracked sequences: every eligible frame found, all but the first by the window path."""
    tracker = HandTracker()
    modes = []
    found = eligible = 0
    t_err = []
    for f in sequences:
        if f.index == 0:
            tracker.reset()
        obs = tracker.track(f.image, stamp=f.stamp)
        assert obs.stamp == f.stamp
        if f.eligible:
            eligible += 1
            found += obs.ok
            if obs.ok:
                t_err.append(pose_error(obs.cMh, f.cMh)[0])
                modes.append((f.index == 0, obs.mode))
    assert found / eligible >= 0.99
    assert all(m == "track" for first, m in modes if not first)
    assert np.median(t_err) < 0.002  # [m]


def test_occluded_roundels_are_not_eligible(scene) -> None:
    """The ray test sees the table top hiding the replica plate placed under it."""
    import mujoco

    from sim.world import TABLE_TOP_Z

    wMc = scene.truth.wM("c")
    table = scene.world.model.body("table").pos
    p_w = np.array([table[0], table[1], TABLE_TOP_Z - 0.05])  # under the table top
    cMh = np.linalg.inv(wMc) @ np.block([[np.eye(3), p_w[:, None]], [np.zeros((1, 3)), 1.0]])
    scene._place_replica(cMh)
    mujoco.mj_forward(scene.world.model, scene.world.data)
    assert not scene.roundels_unoccluded(cMh, scene._replica_body)
    # the same plate in front of the camera is seen
    front = np.eye(4)
    front[:3, 3] = (0.0, 0.0, 0.4)
    front[:3, :3] = np.diag([1.0, -1.0, -1.0])  # z_h towards the camera
    scene._place_replica(front)
    assert scene.roundels_unoccluded(front, scene._replica_body)
    scene._place_replica(None)
