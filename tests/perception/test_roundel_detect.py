"""WhyCon roundel detection: threshold sweep, eq. 4.1, segmentation and ring tests."""

from __future__ import annotations

import numpy as np
from synthetic_roundels import RenderOptions, look_at_plate, render_plate

import perception.roundel as roundel_module
from core.camera import CameraIntrinsics
from perception.roundel import (
    AdaptiveThreshold,
    RoundelDetectorConfig,
    detect_roundels,
    find_roundel_near,
    subdivision_threshold,
    to_grey,
)
from perception.roundel_pose import HandMarkerLayout, predict_ellipses

CAM = CameraIntrinsics()
LAYOUT = HandMarkerLayout()


def _predicted(M: np.ndarray, diameter: float) -> tuple[np.ndarray, np.ndarray]:
    c = np.asarray(LAYOUT.centres)
    m, S, _ = predict_ellipses(M, c, np.full(4, diameter / 2), CAM.K)
    return m, S


def test_subdivision_sweep_matches_whycon() -> None:
    seq = [subdivision_threshold(k) for k in range(1, 16)]
    assert seq[:8] == [128, 64, 192, 32, 96, 160, 224, 16]
    assert seq[-1] == 240
    assert sorted(seq) == [16.0 * k for k in range(1, 16)]  # every level-16 grey once
    assert subdivision_threshold(16) == 128  # the sweep restarts


def test_adaptive_threshold_eq_4_1_after_hit_and_sweep_after_miss() -> None:
    M = look_at_plate(np.array([0.0, 0.0, 0.35]))
    grey = to_grey(render_plate(M, CAM, LAYOUT, RenderOptions(supersample=3)))
    r = detect_roundels(grey, 128.0)[0]
    th = AdaptiveThreshold()
    th.hit(r)
    np.testing.assert_allclose(th.value, 0.5 * (r.mean_outer + r.mean_inner))
    assert 25.0 < r.mean_outer < th.value < r.mean_inner < 225.0
    th.miss()
    th.miss()
    assert th.value == 64.0 and th.misses == 2


def test_detects_four_roundels_with_subpixel_centres() -> None:
    M = look_at_plate(np.array([0.01, -0.02, 0.4]), 35.0, 0.7, 0.4)
    img = render_plate(M, CAM, LAYOUT, RenderOptions(blur_sigma_px=0.6, noise_sigma=2.0))
    rs = detect_roundels(to_grey(img), 128.0)
    assert len(rs) == 4
    m_out, S_out = _predicted(M, LAYOUT.outer_diameter)
    m_in, _ = _predicted(M, LAYOUT.inner_diameter)
    for r in rs:
        k = int(np.argmin(np.linalg.norm(m_out - r.centre, axis=1)))
        assert np.linalg.norm(r.centre - m_out[k]) < 0.1  # [px]
        assert np.linalg.norm(r.inner.centre - m_in[k]) < 0.2  # [px]
        np.testing.assert_allclose(
            r.outer.area, np.pi * 4 * np.sqrt(np.linalg.det(S_out[k])), rtol=0.05
        )


def test_tracking_window_follows_a_moved_roundel_and_rejects_blank() -> None:
    M = look_at_plate(np.array([0.0, 0.0, 0.3]))
    grey = to_grey(render_plate(M, CAM, LAYOUT, RenderOptions(supersample=3)))
    m, _ = _predicted(M, LAYOUT.outer_diameter)
    r = find_roundel_near(grey, m[0] + (3.0, -2.0), 22.0, 128.0)
    assert r is not None
    np.testing.assert_allclose(r.centre, m[0], atol=0.15)  # [px] binary moments, no blur
    assert find_roundel_near(np.full_like(grey, 200), m[0], 22.0, 128.0) is None
    assert find_roundel_near(grey, np.array([np.nan, 3.0]), 22.0, 128.0) is None


def test_rejects_non_roundels() -> None:
    grey = np.full((240, 320), 220, np.uint8)
    grey[50:70, 50:90] = 20  # a black bar
    yy, xx = np.mgrid[:240, :320]
    grey[(xx - 200) ** 2 + (yy - 120) ** 2 < 100] = 20  # a filled disc (no white centre)
    assert detect_roundels(grey, 128.0, RoundelDetectorConfig()) == []


def _drawn_roundel(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 60x70 grey image with one elliptic roundel: (image, ring mask, centre mask)."""
    yy, xx = np.mgrid[0:60, 0:70]
    cx, cy = rng.uniform(30, 38), rng.uniform(26, 32)
    q = ((xx - cx) / rng.uniform(11, 14)) ** 2 + ((yy - cy) / rng.uniform(9, 13)) ** 2
    ring, centre = (q <= 1.0) & (q > 0.18), q <= 0.18
    img = rng.normal(150, 4, q.shape)
    img[ring] = rng.normal(30, 4, ring.sum())
    img[centre] = rng.normal(220, 4, centre.sum())
    return np.clip(img, 0, 255).astype(np.uint8), ring, centre


def test_seeded_flood_fill_measures_the_ring_and_its_centre() -> None:
    """Tracking (flood fill from the dark pixel nearest the expected centre) gives the moments
    of ring + centre, of the centre, and the two mean intensities of eq. 4.1, exactly; with a
    dark speck where the roundel is expected the seeded segment is no roundel, and the
    examination of all the window's segments finds it."""
    rng = np.random.default_rng(4)
    cfg = RoundelDetectorConfig()
    for speck in (False, True):
        img, ring, centre = _drawn_roundel(rng)
        ys, xs = np.nonzero(ring | centre)
        expect = np.array([xs.mean() + 1.5, ys.mean() - 1.0])
        if speck:
            u, v = int(expect[0] + 0.5), int(expect[1] + 0.5)
            img[v, u] = 0
            centre[v, u] = False
            box = roundel_module._window(img.shape, *expect, 20.0)
            assert box is not None
            assert roundel_module._seeded(img, box, *expect, 125.0, cfg, 10.0) is None
        r = find_roundel_near(img, expect, 26.0, 125.0, cfg, max_offset_px=10.0)
        assert r is not None
        filled = ring | centre
        ys, xs = np.nonzero(filled)
        np.testing.assert_allclose(r.outer.centre, [xs.mean(), ys.mean()], atol=1e-9)
        np.testing.assert_allclose(r.outer.cov, np.cov(xs, ys, bias=True), atol=1e-9)
        assert r.outer.area == filled.sum() and r.inner.area == centre.sum()
        yc, xc = np.nonzero(centre)
        np.testing.assert_allclose(r.inner.centre, [xc.mean(), yc.mean()], atol=1e-9)
        assert abs(r.mean_outer - img[ring].mean()) < 1e-9
        assert abs(r.mean_inner - img[centre].mean()) < 1e-9
