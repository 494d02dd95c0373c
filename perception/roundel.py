"""WhyCon roundel detection: flood-fill segmentation, ring tests and the adaptive threshold.

Thesis section 4.1 and appendix A.3.1 (Krajnik et al. 2014, "A practical multirobot
localization system"). A roundel is a black ring with a white centre. Detection of one
roundel, as WhyCon does it:

1. Segment the dark pixels (``I < tau``) connected to a seed (4-connectivity, the flood fill
   of Algorithm 1): while tracking, ``cv2.floodFill`` from the dark pixel nearest the
   previous detection in a small region of interest around it, so that tracking costs do not
   grow with the image size; if that segment is not a roundel, OpenCV's connected components
   of the whole region (and of the whole image in a search).
2. Outer-ring roundness: with the bounding box ``b_u x b_v`` and the segment area ``s``,
   ``rho = rho_exp b_u b_v / s`` must be within ``1 +- tol``, ``rho_exp = pi/4 (1 - r^2)``
   for the diameter ratio ``r = d_inner / d_outer``.
3. The white segment at the centre of the ring's bounding box: its own roundness
   (``rho_exp = pi / 4``), the area ratio ``s_outer / s_inner = (1 - r^2) / r^2`` and
   concentricity (bounding-box centres closer than ``abs + ratio * size``).
4. Circularity of the filled ellipse (ring + centre): ``4 pi sqrt(det S) / s = 1 +- tol``
   with ``S`` the covariance of its pixels (a uniform ellipse has ``S = diag(a^2, b^2) / 4``).

The threshold adapts (thesis eq. 4.1): after a hit ``tau = (mu_outer + mu_inner) / 2``, the
mean brightness of the ring and of the centre; after a miss, it sweeps the grey range by
binary subdivision (128, 64, 192, 32, 96, 160, 224, 16, ...) until a roundel is found.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from core.errors import ConfigError
from perception.roundel_pose import EllipseMoments


@dataclass(frozen=True)
class RoundelDetectorConfig:
    """Tolerances of the ring tests (WhyCon's defaults, loosened for 320x240 images).

    WhyCon (``CCircleDetect``) uses minSize 100 px, circularTolerance 0.3-0.8, ratioTolerance
    0.8-1.0, circularityTolerance 0.02 at 640x480; Pepper's 320x240 bottom camera sees a
    24 mm roundel at 0.6 m as an 11 px disc, so the minimum sizes are smaller and the
    circularity tolerance wider (pixel quantisation of a small disc).
    """

    diameter_ratio: float = 10.0 / 24.0  # inner / outer diameter (HandMarkerLayout)
    min_outer_area_px: int = 12  # ring pixels
    min_inner_area_px: int = 2  # centre pixels
    max_outer_area_px: int = 40000
    roundness_tol: float = 0.45  # |rho - 1| of the ring and of the centre
    ratio_tol: float = 0.6  # |s_outer / (areas_ratio s_inner) - 1|
    centre_tol_abs_px: float = 2.0  # concentricity: absolute part [px]
    centre_tol_ratio: float = 0.1  # concentricity: fraction of the ring's extent
    circularity_tol: float = 0.2  # |4 pi sqrt(det S) / s - 1|
    # tracking window: ring extent times (1 + 2 margin) ... (0.45: a ring offset by the
    # hand tracker's gate, 0.45 extent + 2 px, still lies inside the window)
    roi_margin: float = 0.45
    roi_pad_px: int = 4  # ... plus this many pixels on each side
    max_candidates: int = 64  # dark segments examined per full-image search

    def __post_init__(self) -> None:
        if not 0.0 < self.diameter_ratio < 1.0:
            raise ConfigError(
                f"roundel diameter ratio must be in (0, 1), got {self.diameter_ratio}"
            )
        if self.min_outer_area_px < 1 or self.min_inner_area_px < 1:
            raise ConfigError("roundel minimum areas must be >= 1 px")
        for name in ("roundness_tol", "ratio_tol", "circularity_tol", "roi_margin"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"roundel detector {name} must be > 0")

    @functools.cached_property
    def outer_area_ratio(self) -> float:
        """Expected ring area / bounding box area, ``pi/4 (1 - r^2)``."""
        return np.pi / 4.0 * (1.0 - self.diameter_ratio**2)

    @functools.cached_property
    def areas_ratio(self) -> float:
        """Expected ring area / centre area, ``(1 - r^2) / r^2``."""
        r2 = self.diameter_ratio**2
        return (1.0 - r2) / r2


@dataclass(frozen=True)
class Roundel:
    """One detected roundel."""

    outer: EllipseMoments  # filled outer ellipse (ring + centre pixels)
    inner: EllipseMoments  # white centre
    bbox: tuple[int, int, int, int]  # ring bounding box (u0, v0, u1, v1), exclusive end [px]
    mean_outer: float  # mean grey level of the ring
    mean_inner: float  # mean grey level of the centre
    threshold: float  # grey level used to segment it

    @property
    def centre(self) -> np.ndarray:
        """(2,) centroid of the filled outer ellipse [px]."""
        return self.outer.centre

    @property
    def xy(self) -> tuple[float, float]:
        """The centroid of the filled outer ellipse as two floats [px]."""
        return self.outer.features[:2]  # type: ignore[return-value]

    @property
    def extent_px(self) -> float:
        """Larger side of the bounding box [px]."""
        return float(max(self.bbox[2] - self.bbox[0], self.bbox[3] - self.bbox[1]))

    @property
    def next_threshold(self) -> float:
        """Thesis eq. 4.1: ``tau = (mu_outer + mu_inner) / 2``."""
        return 0.5 * (self.mean_outer + self.mean_inner)


def subdivision_threshold(k: int) -> float:
    """Grey threshold of the ``k``-th consecutive miss (k >= 1), WhyCon's binary sweep.

    With ``div = 2^floor(log2 k)`` and ``step = 256 / div``: ``tau = step (k - div) + step/2``,
    i.e. 128, 64, 192, 32, 96, 160, 224, 16, 48, ... The sweep restarts after ``k = 15``
    (step 16), the finest level WhyCon visits.
    """
    k = (int(k) - 1) % 15 + 1
    div = 1 << (k.bit_length() - 1)
    step = 256.0 / div
    return step * (k - div) + 0.5 * step


class AdaptiveThreshold:
    """The segmentation threshold of one roundel: eq. 4.1 after a hit, a sweep after a miss."""

    def __init__(self, initial: float = 128.0) -> None:
        self.value = float(initial)
        self.misses = 0

    def hit(self, roundel: Roundel) -> None:
        """Centre the threshold between the ring's and the centre's brightness."""
        self.value = roundel.next_threshold
        self.misses = 0

    def miss(self) -> None:
        """Move to the next threshold of the binary-subdivision sweep."""
        self.misses += 1
        self.value = subdivision_threshold(self.misses)


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey image from (H, W, 3) RGB or (H, W) uint8."""
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


# (h, w) -> (h w, 6) powers of the pixel coordinates of an (h, w) window, see _powers_of
_POWERS: dict[tuple[int, int], np.ndarray] = {}


def _powers_of(h: int, w: int) -> np.ndarray:
    """(h w, 6) rows ``(1, x, y, x^2, x y, y^2)`` [px^k] of the pixels of an (h, w) window in
    row-major order (``x`` the column, ``y`` the row), cached per window size."""
    c = _POWERS.get((h, w))
    if c is None:
        y, x = np.divmod(np.arange(h * w, dtype=np.float64), w)
        c = np.column_stack([np.ones(h * w), x, y, x * x, x * y, y * y])
        if len(_POWERS) >= 1024:
            _POWERS.clear()
        _POWERS[(h, w)] = c
    return c


def _two_mask_sums(
    centre: np.ndarray, ring: np.ndarray, g: np.ndarray
) -> tuple[list[float], list[float], float, float]:
    """Raw moments (m00, m10, m01, m20, m11, m02) of the disjoint 0/1 masks ``centre`` and
    ``ring`` (h, w) and the sums of the grey levels ``g`` (h, w) over each.

    Two matrix products of the stacked masks, with :func:`_powers_of` and with ``g``. Every
    term is an integer, and so is every partial sum (below 2^53), so the results are exact:
    ``cv2.moments`` of each mask and ``sum * (1 / count)`` as ``cv2.mean`` of ``g`` over it,
    to the last bit.
    """
    h, w = centre.shape
    masks = np.concatenate((centre, ring), dtype=np.float64).reshape(2, h * w)
    raw_centre, raw_ring = np.dot(masks, _powers_of(h, w)).tolist()
    s_centre, s_ring = np.dot(masks, g.reshape(-1)).tolist()
    return raw_centre, raw_ring, s_centre, s_ring


def _central(raw: list[float], ox: int, oy: int) -> EllipseMoments | None:
    """Centroid (image coordinates) and covariance from raw moments (m00, m10, m01, m20,
    m11, m02) of a window at offset (ox, oy)."""
    m00, m10, m01, m20, m11, m02 = raw
    if m00 <= 0:
        return None
    inv = 1.0 / m00
    cx, cy = m10 * inv, m01 * inv
    mu20, mu11, mu02 = m20 - m10 * cx, m11 - m10 * cy, m02 - m01 * cy
    return EllipseMoments((m10 / m00 + ox, m01 / m00 + oy, mu20 / m00, mu11 / m00, mu02 / m00), m00)


# flood-fill marks: the ring's pixels, then the white centre's, in a mask with a 1 px border
_RING, _CENTRE = 1, 2
_FLOOD_FLAGS = 4 | cv2.FLOODFILL_FIXED_RANGE | cv2.FLOODFILL_MASK_ONLY  # 4-connected


def _flood(
    grey: np.ndarray, mask: np.ndarray, seed: tuple[int, int], lo: int, hi: int, mark: int
) -> tuple[int, tuple[int, int, int, int]]:
    """Mark in ``mask`` the 4-connected pixels with ``lo <= I <= hi`` reached from ``seed``.

    ``seed`` (x, y) must itself be in the range; ``mask`` is (h + 2, w + 2) uint8, its
    non-zero pixels are barriers (OpenCV also sets its 1 px border to 1). Returns the area and
    the bounding box (x, y, w, h).
    """
    v = int(grey.item(seed[1], seed[0]))
    area, _, _, rect = cv2.floodFill(grey, mask, seed, 0, v - lo, hi - v, _FLOOD_FLAGS | mark << 8)
    return int(area), rect


def _dark_level(threshold: float) -> int:
    """The integer grey level ``t`` with ``I < threshold  <=>  I <= t - 1`` (clipped to 0..256)."""
    return min(max(math.ceil(threshold), 0), 256)


def _examine(
    g: np.ndarray,
    mk: np.ndarray,
    area: int,
    ox: int,
    oy: int,
    threshold: float,
    cfg: RoundelDetectorConfig,
) -> Roundel | None:
    """Ring tests 2-4 on a dark segment (its grey bounding box ``g``, at image offset (ox, oy)).

    ``mk`` (h + 2, w + 2) marks the segment's pixels ``_RING`` (and nothing else inside its
    1 px border). The white centre is the 4-connected non-dark segment at the centre of the
    ring's bounding box, flood-filled into a mask of its own (the dark ring stops it as the
    threshold does), which also gives its area and bounding box; the filled ellipse is the
    union of the two. Moments and grey sums of both 0/1 masks come from one
    :func:`_two_mask_sums` and are combined.
    """
    h, w = g.shape
    if area < cfg.min_outer_area_px or area > cfg.max_outer_area_px or w < 3 or h < 3:
        return None
    if abs(cfg.outer_area_ratio * w * h / area - 1.0) > cfg.roundness_tol:
        return None
    t = _dark_level(threshold)
    seed = (w // 2, h // 2)
    v = g.item(seed[1], seed[0])
    if v < t:  # the centre of the ring's box is dark: no white centre
        return None
    mc = np.zeros(mk.shape, np.uint8)
    ai, _, _, (xi, yi, wi, hi) = cv2.floodFill(
        g, mc, seed, 0, v - t, 255 - v, _FLOOD_FLAGS | _RING << 8
    )
    if xi == 0 or yi == 0 or xi + wi >= w or yi + hi >= h:  # not enclosed by the ring
        return None
    if ai < cfg.min_inner_area_px:
        return None
    if abs(np.pi / 4.0 * wi * hi / ai - 1.0) > cfg.roundness_tol:
        return None
    if abs(area / (cfg.areas_ratio * ai) - 1.0) > cfg.ratio_tol:
        return None
    # concentricity of the bounding-box centres (WhyCon), in pixels of the box
    if abs((xi + 0.5 * wi) - 0.5 * w) > cfg.centre_tol_abs_px + cfg.centre_tol_ratio * w:
        return None
    if abs((yi + 0.5 * hi) - 0.5 * h) > cfg.centre_tol_abs_px + cfg.centre_tol_ratio * h:
        return None
    ring = mk[1:-1, 1:-1]
    centre = mc[1:-1, 1:-1]
    raw_centre, raw_ring, s_centre, s_ring = _two_mask_sums(centre, ring, g)
    outer = _central([r + c for r, c in zip(raw_ring, raw_centre)], ox, oy)
    inner = _central(raw_centre, ox, oy)
    if outer is None or inner is None:
        return None
    _, _, sxx, sxy, syy = outer.features
    det = sxx * syy - sxy * sxy
    if det <= 0 or abs(4.0 * np.pi * math.sqrt(det) / outer.area - 1.0) > cfg.circularity_tol:
        return None
    # the mean grey levels as cv2.mean takes them: sum * (1 / count)
    mean_inner = s_centre * (1.0 / ai)
    mean_filled = (s_ring + s_centre) * (1.0 / outer.area)
    return Roundel(
        outer=outer,
        inner=inner,
        bbox=(ox, oy, ox + w, oy + h),
        mean_outer=(mean_filled * outer.area - mean_inner * ai) / area,
        mean_inner=mean_inner,
        threshold=float(threshold),
    )


def _examine_segment(
    grey: np.ndarray,
    labels: np.ndarray,
    stat: np.ndarray,
    label: int,
    ox: int,
    oy: int,
    threshold: float,
    cfg: RoundelDetectorConfig,
) -> Roundel | None:
    """:func:`_examine` on segment ``label`` of a labelled window at image offset (ox, oy)."""
    x, y, w, h, area = stat.tolist()
    mk = np.zeros((h + 2, w + 2), np.uint8)
    mk[1:-1, 1:-1] = labels[y : y + h, x : x + w] == label
    return _examine(grey[y : y + h, x : x + w], mk, area, ox + x, oy + y, threshold, cfg)


def _segment(window: np.ndarray, threshold: float) -> tuple[int, np.ndarray, np.ndarray]:
    """4-connected segments of the dark pixels (the flood fill of Algorithm 1, all at once)."""
    dark = (window < threshold).view(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=4)
    return n, labels, stats


def _window(
    shape: tuple[int, int], cu: float, cv: float, half: float
) -> tuple[int, int, int, int] | None:
    H, W = shape
    x0, y0 = max(int(cu - half), 0), max(int(cv - half), 0)
    x1, y1 = min(int(cu + half) + 2, W), min(int(cv + half) + 2, H)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    return x0, y0, x1, y1


def _seeded(
    grey: np.ndarray,
    box: tuple[int, int, int, int],
    cu: float,
    cv: float,
    threshold: float,
    cfg: RoundelDetectorConfig,
    max_offset_px: float,
) -> Roundel | None:
    """The flood fill from the dark pixel nearest the expected centre on its image row.

    WhyCon's tracking step: the segment grown from a seed at the previous detection. None if
    that segment is not an untruncated roundel inside the window (the caller then examines
    all the window's segments).
    """
    x0, y0, x1, y1 = box
    r, c = int(cv + 0.5) - y0, int(cu + 0.5) - x0
    if not (0 <= r < y1 - y0 and 0 <= c < x1 - x0):
        return None
    window = grey[y0:y1, x0:x1]
    t = _dark_level(threshold)
    row = window[r].tolist()
    for k in range(max(c + 1, len(row) - c)):  # the nearest dark pixel, left one first
        if c - k >= 0 and row[c - k] < t:
            seed = (c - k, r)
            break
        if c + k < len(row) and row[c + k] < t:
            seed = (c + k, r)
            break
    else:
        return None
    mk = np.zeros((y1 - y0 + 2, x1 - x0 + 2), np.uint8)
    area, (sx, sy, sw, sh) = _flood(window, mk, seed, 0, t - 1, _RING)
    H, W = grey.shape
    if sx == 0 or sy == 0 or sx + sw >= x1 - x0 or sy + sh >= y1 - y0:  # window edge
        return None
    if x0 + sx <= 0 or y0 + sy <= 0 or x0 + sx + sw >= W or y0 + sy + sh >= H:  # truncated
        return None
    if math.hypot(x0 + sx + 0.5 * sw - cu, y0 + sy + 0.5 * sh - cv) > max_offset_px:
        return None
    g = window[sy : sy + sh, sx : sx + sw]
    mk_box = mk[sy : sy + sh + 2, sx : sx + sw + 2]
    return _examine(g, mk_box, area, x0 + sx, y0 + sy, threshold, cfg)


def window_reach(extent_px: float, cfg: RoundelDetectorConfig, window_scale: float = 1.0) -> float:
    """How far [px] from its expected centre :func:`find_roundel_near` may read the image:
    the half-width of its window, doubled once when the roundel touches the window's edge,
    plus the window's 2 px of rounding."""
    half = 0.5 * max(extent_px, 4.0) * (1.0 + 2.0 * cfg.roi_margin) + cfg.roi_pad_px
    return 2.0 * window_scale * half + 2.0


def find_roundel_near(
    grey: np.ndarray,
    centre_px: np.ndarray,
    extent_px: float,
    threshold: float,
    cfg: RoundelDetectorConfig | None = None,
    max_offset_px: float = float("inf"),
    window_scale: float = 1.0,
) -> Roundel | None:
    """Track one roundel in a window around its expected centre (previous or predicted).

    The window is ``window_scale (extent (1 + 2 roi_margin) + 2 roi_pad)`` pixels wide. First
    the segment flood-filled from the dark pixel nearest the expected centre (WhyCon); if that
    is not a roundel, every dark segment of the window is examined, nearest first, and only
    those whose bounding-box centre is within ``max_offset_px`` of the expected centre (so
    that a neighbouring roundel is not taken for this one). A roundel touching the image
    border is rejected (truncated), one touching the window border is looked for again in a
    window twice as large.
    """
    cfg = cfg or RoundelDetectorConfig()
    H, W = grey.shape
    cu, cv = float(centre_px[0]), float(centre_px[1])
    if not (math.isfinite(cu) and math.isfinite(cv) and math.isfinite(extent_px)):
        return None
    half = window_scale * (
        0.5 * max(extent_px, 4.0) * (1.0 + 2.0 * cfg.roi_margin) + cfg.roi_pad_px
    )
    box = _window(grey.shape, cu, cv, half)
    if box is None:
        return None
    r = _seeded(grey, box, cu, cv, threshold, cfg, max_offset_px)
    if r is not None:
        return r
    for _ in range(2):
        if box is None:
            return None
        x0, y0, x1, y1 = box
        window = grey[y0:y1, x0:x1]
        n, labels, stats = _segment(window, threshold)
        if n <= 1:
            return None
        st = stats[1:]
        bc = st[:, :2] + 0.5 * st[:, 2:4] + (x0, y0)
        offset = np.hypot(bc[:, 0] - cu, bc[:, 1] - cv)
        order = np.argsort(offset)[:4].tolist()
        grow = False
        ww, wh = x1 - x0, y1 - y0
        for j in order:
            if offset[j] > max_offset_px:
                break
            s = st[j]
            sx, sy, sw, sh, sa = s.tolist()
            if sa < cfg.min_outer_area_px:
                continue
            # truncated by the image border
            if x0 + sx <= 0 or y0 + sy <= 0 or x0 + sx + sw >= W or y0 + sy + sh >= H:
                continue
            if sx == 0 or sy == 0 or sx + sw >= ww or sy + sh >= wh:  # at the window's edge
                grow = True
                continue
            r = _examine_segment(window, labels, s, j + 1, x0, y0, threshold, cfg)
            if r is not None:
                return r
        if not grow:
            return None
        half *= 2.0
        box = _window(grey.shape, cu, cv, half)
    return None


def detect_roundels(
    grey: np.ndarray, threshold: float, cfg: RoundelDetectorConfig | None = None
) -> list[Roundel]:
    """Every roundel in the whole image at one threshold (the search after a loss)."""
    cfg = cfg or RoundelDetectorConfig()
    n, labels, stats = _segment(grey, threshold)
    if n <= 1:
        return []
    st = stats[1:].astype(float)
    x, y, w, h, a = st.T
    H, W = grey.shape
    ok = (
        (a >= cfg.min_outer_area_px)
        & (a <= cfg.max_outer_area_px)
        & (w >= 3)
        & (h >= 3)
        & (x > 0)
        & (y > 0)
        & (x + w < W)
        & (y + h < H)
        & (np.abs(cfg.outer_area_ratio * w * h / np.maximum(a, 1.0) - 1.0) <= cfg.roundness_tol)
    )
    idx = np.flatnonzero(ok)
    idx = idx[np.argsort(-a[idx])][: cfg.max_candidates]
    out = []
    for j in idx:
        r = _examine_segment(grey, labels, stats[j + 1], int(j) + 1, 0, 0, threshold, cfg)
        if r is not None:
            out.append(r)
    return out
