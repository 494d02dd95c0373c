"""The box tracker end to end on MuJoCo-rendered sequences: automatic initialisation,
accuracy at 0.45 m, occlusion by a hand, light doubling, explicit statuses, recovery."""

import numpy as np
import pytest
from box_scene import BoxScene, orbit_pose, sequence

from pepper_task.bench.box_tracker import corner_error_px, random_placement
from perception.box_tracker import BoxObservation, BoxTracker, BoxTrackerConfig
from servo.frames import pose_error


@pytest.fixture(scope="module")
def scene() -> BoxScene:
    s = BoxScene()
    yield s
    s.close()


@pytest.fixture(scope="module")
def run_sequence(scene: BoxScene) -> tuple[list, list[BoxObservation], BoxScene]:
    scene.set_box(0.0, 0.0, 0.7)
    seq = sequence(scene, 64, seed=3)
    tracker = BoxTracker(scene.box_model)
    obs = []
    for f in seq:
        scene.set_light(f.light)
        scene.set_occluder(f.wMh)
        obs.append(tracker.process(scene.render(f.wMc), scene.K, f.stamp))
    scene.set_light(1.0)
    scene.set_occluder(None)
    return seq, obs, scene


def _errors(seq, obs, scene, phase):
    e = [
        pose_error(o.cMo, scene.cMo(f.wMc))
        for f, o in zip(seq, obs)
        if f.phase == phase and o.cMo is not None
    ]
    t = np.array([x[0] for x in e]) * 1000
    r = np.degrees([x[1] for x in e])
    return t, r


def test_first_frame_initialises_itself(run_sequence) -> None:
    _seq, obs, _scene = run_sequence
    assert obs[0].status == "initialising"
    assert obs[0].cMo is not None and 0.5 < obs[0].quality <= 1.0
    assert all(o.status in ("tracking", "initialising", "lost", "not_in_view") for o in obs)
    assert sum(o.status == "tracking" for o in obs) >= 0.85 * len(obs)


def test_accuracy_at_045_m(run_sequence) -> None:
    """Median error <= 3 mm and 1 deg while holding at 0.45 m (issue #5)."""
    t, r = _errors(*run_sequence, "hold")
    assert len(t) >= 14
    assert np.median(t) <= 3.0, np.median(t)
    assert np.median(r) <= 1.0, np.median(r)


def test_occlusion_by_a_hand(run_sequence) -> None:
    t, r = _errors(*run_sequence, "occlusion")
    assert len(t) >= 12
    assert np.median(t) <= 4.0 and np.median(r) <= 2.0, (np.median(t), np.median(r))


def test_light_doubling(run_sequence) -> None:
    t, r = _errors(*run_sequence, "light_change")
    assert len(t) >= 14
    assert np.median(t) <= 3.0 and np.median(r) <= 1.5, (np.median(t), np.median(r))


def test_quality_and_counts_reported(run_sequence) -> None:
    _, obs, _ = run_sequence
    tr = [o for o in obs if o.status == "tracking"]
    assert all(0.4 <= o.quality <= 1.0 and o.n_edge_points > 10 for o in tr)
    assert all(np.isfinite(o.residual_px) and o.residual_px < 2.0 for o in tr)


def test_not_in_view_then_recovery(scene: BoxScene) -> None:
    """Looking away: explicit "not_in_view" with no pose; looking back: re-initialised."""
    scene.set_box(0.0, 0.0, 0.3)
    tracker = BoxTracker(scene.box_model)
    on = orbit_pose(scene, 0.5, 0.4, 0.5)
    assert tracker.process(scene.render(on), scene.K, 0.0).status == "initialising"
    assert tracker.process(scene.render(on), scene.K, 0.1).status == "tracking"
    away = orbit_pose(scene, 0.5, 0.4, 0.5, aim=np.array([0.0, 0.0, 0.6]))
    o = tracker.process(scene.render(away), scene.K, 0.2)
    assert o.status == "not_in_view" and o.cMo is None and o.quality == 0.0
    o = tracker.process(scene.render(on), scene.K, 0.3)
    assert o.status == "initialising"
    t, r = pose_error(o.cMo, scene.cMo(on))
    assert t < 0.005 and r < np.radians(2)


@pytest.mark.slow
def test_initialisation_success_rate(scene: BoxScene) -> None:
    """Seeded random placements, box 0.35-1.0 m in view: corners within 2 px."""
    rng = np.random.default_rng(11)
    tracker = BoxTracker(scene.box_model)
    ok = 0
    n = 24
    for _ in range(n):
        wMc, _ = random_placement(scene, rng)
        tracker.reset()
        o = tracker.process(scene.render(wMc), scene.K, 0.0)
        if o.cMo is not None:
            ref = scene.cMo(wMc)
            ok += corner_error_px(scene.box_model, scene.K, o.cMo, ref) < 2.0 and (
                pose_error(o.cMo, ref)[1] < np.radians(10)
            )
    assert ok / n >= 0.8, ok / n


def test_config_validation() -> None:
    with pytest.raises(ValueError):
        BoxTrackerConfig(quality_threshold=1.5)
