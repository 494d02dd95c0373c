"""Moving edges on a rendered box: sites land on the true projected lines."""

import numpy as np
import pytest
from box_scene import BoxScene, orbit_pose

from perception.moving_edges import MovingEdgeConfig, to_grey, track_lines
from perception.vvs import apply_twist, edge_residuals


@pytest.fixture(scope="module")
def scene() -> BoxScene:
    s = BoxScene()
    yield s
    s.close()


def test_config_defaults_are_thesis_table_a2() -> None:
    c = MovingEdgeConfig()
    assert (c.mask_size, c.sample_step, c.mu1, c.mu2, c.good_moving_threshold) == (
        5,
        4.0,
        0.5,
        0.5,
        0.4,
    )
    assert c.likelihood_threshold == 1000.0
    with pytest.raises(ValueError):
        MovingEdgeConfig(mask_size=4)


@pytest.mark.parametrize("seed", range(3))
def test_sites_on_true_lines_from_offset_pose(scene: BoxScene, seed: int) -> None:
    """From a pose ~2-3 px off, >= 80% of the sites are found and their median distance to
    the true projected model line is below 0.35 px."""
    rng = np.random.default_rng(seed)
    wMc = orbit_pose(scene, 0.45, rng.uniform(0, 2 * np.pi), rng.uniform(0.3, 0.7))
    grey = to_grey(scene.render(wMc))
    cMo = scene.cMo(wMc)
    start = apply_twist(cMo, np.r_[rng.normal(0, 0.002, 3), rng.normal(0, 0.004, 3)])
    lines = scene.box_model.tracked_lines(start)
    sites = track_lines(grey, start, lines, scene.K)
    assert sites.n_found >= 0.8 * sites.n_expected and sites.n_found > 40
    d0, _ = edge_residuals(start, sites.P0, sites.P1, sites.points, scene.K)
    d, _ = edge_residuals(cMo, sites.P0, sites.P1, sites.points, scene.K)
    assert np.median(np.abs(d)) < 0.35, np.median(np.abs(d))
    assert np.median(np.abs(d0)) > 3 * np.median(np.abs(d))


def test_no_sites_on_a_blank_image(scene: BoxScene) -> None:
    wMc = orbit_pose(scene, 0.45, 0.3, 0.5)
    cMo = scene.cMo(wMc)
    blank = np.full((240, 320), 128.0, np.float32)
    sites = track_lines(blank, cMo, scene.box_model.tracked_lines(cMo), scene.K)
    assert sites.n_found == 0 and sites.n_expected > 40
