"""The box tracker end to end on frames rendered from the MuJoCo world (sim/world.py World,
SimRobot, GroundTruth): the base driven towards the table, the robot's own hand occluding the
box, the light doubling via World.set_light; automatic initialisation, explicit statuses and
recovery after loss."""

import numpy as np
import pytest

from core.frames import pose_error
from pepper_task.bench.box_tracker import BoxWorld, init_ok, random_placement, world_sequence
from perception.box_tracker import BoxObservation, BoxTracker, BoxTrackerConfig


@pytest.fixture(scope="module")
def bw() -> BoxWorld:
    w = BoxWorld(seed=0)
    yield w
    w.close()


@pytest.fixture(scope="module")
def run_sequence() -> tuple[list, list[BoxObservation]]:
    # a world of its own: the module's ``bw`` is moved by the tests that use it, and the
    # sequence must start where world_sequence puts the robot whichever test ran first
    w = BoxWorld(seed=0)
    try:
        tracker = BoxTracker(w.box_model)
        frames, obs = [], []
        for f in world_sequence(w, 96, seed=3):
            frames.append(f)
            obs.append(tracker.track(f.image, w.K, f.stamp))
    finally:
        w.close()
    return frames, obs


def _errors(frames, obs, phase):
    e = [
        pose_error(o.cMo, f.cMo)
        for f, o in zip(frames, obs)
        if f.phase == phase and o.cMo is not None
    ]
    return np.array([x[0] for x in e]) * 1000, np.degrees([x[1] for x in e])


def test_scenario_is_what_the_issue_asks(run_sequence) -> None:
    """The base brings the camera from ~0.9 m to 0.45 m; the hand enters; light x2."""
    frames, _ = run_sequence
    d = np.array([np.linalg.norm(f.cMo[:3, 3]) for f in frames])
    assert d[0] > 0.85
    hold = d[[f.phase == "hold" for f in frames]]
    np.testing.assert_allclose(np.median(hold[len(hold) // 2 :]), 0.45, atol=0.03)
    light = [f.light for f in frames]
    np.testing.assert_allclose(light[-1] / light[0], 2.0, rtol=1e-6)


def test_first_frame_initialises_itself(run_sequence) -> None:
    _, obs = run_sequence
    assert obs[0].status == "initialising"
    assert obs[0].cMo is not None and 0.5 < obs[0].quality <= 1.0
    assert all(o.status in ("tracking", "initialising", "lost", "not_in_view") for o in obs)
    assert sum(o.status == "tracking" for o in obs) >= 0.85 * len(obs)


def test_accuracy_at_045_m(run_sequence) -> None:
    """Median error <= 3 mm and 1 deg while holding at 0.45 m (issue #5)."""
    t, r = _errors(*run_sequence, "hold")
    assert len(t) >= 20
    assert np.median(t) <= 3.0, np.median(t)
    assert np.median(r) <= 1.0, np.median(r)


def test_occlusion_by_the_robots_hand(run_sequence) -> None:
    t, r = _errors(*run_sequence, "occlusion")
    assert len(t) >= 18
    assert np.median(t) <= 3.0 and np.median(r) <= 1.0, (np.median(t), np.median(r))


def test_light_doubling(run_sequence) -> None:
    t, r = _errors(*run_sequence, "light_change")
    assert len(t) >= 20
    assert np.median(t) <= 3.0 and np.median(r) <= 1.0, (np.median(t), np.median(r))


def test_quality_and_counts_reported(run_sequence) -> None:
    _, obs = run_sequence
    tr = [o for o in obs if o.status == "tracking"]
    assert all(0.4 <= o.quality <= 1.0 and o.n_edge_points > 10 for o in tr)
    assert all(np.isfinite(o.residual_px) and o.residual_px < 3.0 for o in tr)


def test_not_in_view_then_recovery(bw: BoxWorld) -> None:
    """Head turned away: explicit "not_in_view" with no pose; turned back: re-initialised."""
    rng = np.random.default_rng(5)
    random_placement(bw, rng)
    tracker = BoxTracker(bw.box_model)
    on = bw.robot.joint_positions(("HeadYaw", "HeadPitch"))
    assert tracker.track(bw.render(), bw.K, 0.0).status == "initialising"
    assert tracker.track(bw.render(), bw.K, 0.1).status == "tracking"
    bw.robot.teleport({"HeadYaw": on[0] + 1.2, "HeadPitch": -0.6})
    o = tracker.track(bw.render(), bw.K, 0.2)
    assert o.status == "not_in_view" and o.cMo is None and o.quality == 0.0
    bw.robot.teleport({"HeadYaw": on[0], "HeadPitch": on[1]})
    o = tracker.track(bw.render(), bw.K, 0.3)
    assert o.status == "initialising"
    t, r = pose_error(o.cMo, bw.cMo())
    assert t < 0.01 and r < np.radians(3), (t, r)


@pytest.mark.slow
def test_initialisation_success_rate(bw: BoxWorld) -> None:
    """Seeded random placements, box 0.35-1.0 m in view, within 2 px / 10 deg.

    Issue #5 asks for >= 95%: with the direct alignment of the textured model measured 100%
    on these 40 placements (seeds 0, 1, 2 of the bench: 100%, 97.5%, 100%)."""
    rng = np.random.default_rng(11)
    tracker = BoxTracker(bw.box_model)
    n, ok = 40, 0
    for _ in range(n):
        random_placement(bw, rng)
        tracker.reset()
        o = tracker.track(bw.render(), bw.K, 0.0)
        ok += init_ok(bw.box_model, bw.K, o.cMo, bw.cMo())
    assert ok / n >= 0.95, ok / n


def test_config_validation() -> None:
    with pytest.raises(ValueError):
        BoxTrackerConfig(quality_threshold=1.5)


@pytest.mark.parametrize("interval", [0.2, 0.0])
def test_a_failed_initialisation_waits_its_retry_interval(bw, run_sequence, interval) -> None:
    """An initialisation that saw the box but confirmed no pose (here: a texture agreement
    nothing can reach) is tried again only ``init_retry_interval`` s of image time later;
    the frames between are ``lost`` at ~no cost; 0 tries on every frame."""
    frames, _ = run_sequence
    f = frames[0]
    tracker = BoxTracker(config=BoxTrackerConfig(init_min_ncc=1.01, init_retry_interval=interval))
    statuses, counts = [], []
    for k in range(6):  # 15 fps: 0, 0.067, ..., 0.333 s after the first frame
        statuses.append(tracker.track(f.image, bw.K, f.stamp + k / 15.0).status)
        counts.append(tracker.n_initialisations)
    assert statuses == ["lost"] * 6
    if interval > 0:
        assert counts == [1, 1, 1, 2, 2, 2]  # tried at 0, then at 0.2 s
    else:
        assert counts == [1, 2, 3, 4, 5, 6]
    tracker.reset()  # a reset forgets the wait
    tracker.track(f.image, bw.K, f.stamp + 0.4)
    assert tracker.n_initialisations == 1
