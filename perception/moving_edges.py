"""Moving edges (thesis section 5.1.2; ViSP ``vpMe`` / ``vpMeLine``; Bouthemy 1989).

For every model line visible from the predicted pose, sites are sampled every
``sample_step`` pixels along its projection. Each site searches along the line's image normal
``n`` (pointing away from the face interior) for the intensity step the model predicts:

* the grey image is sampled (bilinear) on a ``mask_size x mask_size`` grid aligned with the
  edge, around every candidate ``p + k n``, ``k = -range .. range`` (integer pixels): this
  evaluates Bouthemy's oriented convolution mask exactly at the line's angle instead of
  picking one of 180 pre-rotated masks;
* the mask ``M(i, j) = sign(i)`` (i across the edge, j along it, the centre row 0) scaled by
  100 as ViSP's masks, so a step of dI grey levels gives the likelihood
  ``|sum M I| = 100 * 2 * mask_size * dI / 2 = 1000 dI`` for the 5x5 mask;
* a candidate must have the model's polarity (``polarity * response > likelihood_threshold``),
  be a local maximum along the normal and, when the line's contrast ``E`` of the previous frame
  is known, lie within the contrast tolerance ``(1 - mu1) E <= response <= (1 + mu2) E``;
  the strongest such candidate wins, refined to sub-pixel by a parabola through its
  neighbours;
* a line whose fraction of found sites is below ``good_moving_threshold`` is dropped
  (ViSP: too few good moving-edge points). If the tolerance rejects it but the polarity test
  alone would keep it, the contrast is re-learnt (sudden light changes).

The error fed to the VVS is the distance from each found site to the projected model line.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from perception.box_model import ModelLine


@dataclass(frozen=True)
class MovingEdgeConfig:
    """Moving-edge settings; defaults from thesis appendix A.4, table A.2."""

    mask_size: int = 5  # convolution mask 5x5 [px] (table A.2)
    likelihood_threshold: float = 1000.0  # likelihood test (table A.2), ViSP +-100 mask units
    mu1: float = 0.5  # contrast tolerance, lower 50% (table A.2)
    mu2: float = 0.5  # contrast tolerance, upper 50% (table A.2)
    sample_step: float = 4.0  # [px] between sites (table A.2)
    good_moving_threshold: float = 0.4  # keep a line with >= 40% sites found (table A.2)
    range: int = 6  # [px] search half-length along the normal (ViSP vpMe::setRange)
    end_margin: float = 3.0  # [px] no sites this close to a segment's projected ends
    min_length: float = 10.0  # [px] shorter projected lines are not tracked

    def __post_init__(self) -> None:
        if self.mask_size < 3 or self.mask_size % 2 == 0:
            raise ConfigError("moving edges: mask_size must be odd and >= 3")
        if self.sample_step <= 0 or self.range < 1 or not 0 <= self.good_moving_threshold <= 1:
            raise ConfigError(f"invalid moving-edge config: {self}")
        if not (0 <= self.mu1 <= 1 and self.mu2 >= 0):
            raise ConfigError("moving edges: contrast tolerance out of range")


@dataclass(frozen=True)
class EdgeSites:
    """Sites found in one image (inputs to :func:`perception.vvs.solve_pose`)."""

    points: np.ndarray  # (N, 2) [px] measured edge positions
    P0: np.ndarray  # (N, 3) [m] first end of each site's model line (in o)
    P1: np.ndarray  # (N, 3) [m] second end
    line: np.ndarray  # (N,) index into the ``lines`` list given to track_lines
    contrast: np.ndarray  # (N,) signed likelihood of the chosen candidate
    n_expected: int  # sites sampled on lines that were searched
    n_lines: int  # lines searched
    line_contrast: dict  # line key -> median contrast of its found sites

    @property
    def n_found(self) -> int:
        return len(self.points)


_KEYS: dict[int, tuple[ModelLine, tuple]] = {}


def line_key(line: ModelLine) -> tuple:
    """Hashable identity of a model line across frames (cached per line object)."""
    hit = _KEYS.get(id(line))
    if hit is not None and hit[0] is line:
        return hit[1]
    key = (line.kind, *np.round(np.concatenate([line.p0, line.p1]) * 1e4).astype(int).tolist())
    if len(_KEYS) > 4096:
        _KEYS.clear()
    _KEYS[id(line)] = (line, key)
    return key


def to_grey(image: np.ndarray) -> np.ndarray:
    """float32 grey image from RGB uint8 (or pass a grey image through)."""
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    return image.astype(np.float32, copy=False)


def _empty(n_expected: int, n_lines: int, contrast: dict) -> EdgeSites:
    return EdgeSites(
        np.zeros((0, 2)),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros(0, int),
        np.zeros(0),
        n_expected,
        n_lines,
        contrast,
    )


@dataclass(frozen=True)
class _LineSet:
    """Per-line constants of one list of model lines (cached while the same objects recur)."""

    lines: tuple[ModelLine, ...]
    P0: np.ndarray  # (L, 3) [m] first end of each line (in o)
    P1: np.ndarray  # (L, 3) [m] second end
    X4: np.ndarray  # (4L, 3) [m] P0, P1, midpoints, midpoints + 2 mm outwards (in o)
    polarity: np.ndarray  # (L,) float, +-1
    keys: list  # (L,) :func:`line_key` of each line


_LINE_SETS: dict[tuple[int, ...], _LineSet] = {}


def _line_set(lines: list[ModelLine]) -> _LineSet:
    """The :class:`_LineSet` of ``lines``, cached by the identity of the line objects."""
    ids = tuple(map(id, lines))
    hit = _LINE_SETS.get(ids)
    if hit is not None and all(x is y for x, y in zip(hit.lines, lines)):
        return hit
    P0 = np.array([ln.p0 for ln in lines])
    P1 = np.array([ln.p1 for ln in lines])
    out = np.array([ln.outward for ln in lines])
    mid = 0.5 * (P0 + P1)
    hit = _LineSet(
        lines=tuple(lines),
        P0=P0,
        P1=P1,
        X4=np.concatenate([P0, P1, mid, mid + 0.002 * out]),
        polarity=np.array([ln.polarity for ln in lines], dtype=float),
        keys=[line_key(ln) for ln in lines],
    )
    if len(_LINE_SETS) > 256:
        _LINE_SETS.clear()
    _LINE_SETS[ids] = hit
    return hit


@dataclass(frozen=True)
class _Projection:
    """The model lines projected from ``cMo``: image segments, their normals, what to track."""

    P0: np.ndarray  # (L, 3) [m] first end of each line (in o)
    P1: np.ndarray  # (L, 3) [m] second end
    a: np.ndarray  # (L, 2) [px] projected first end
    length: np.ndarray  # (L,) [px] projected length
    tdir: np.ndarray  # (L, 2) unit tangent, from a to the second end
    n: np.ndarray  # (L, 2) unit normal, away from the face interior
    good: np.ndarray  # (L,) in front of the camera and at least min_length long


def _project(
    ls: _LineSet, cMo: np.ndarray, K: CameraIntrinsics, cfg: MovingEdgeConfig
) -> _Projection:
    """All lines at once: end points, and a point 2 mm outwards of each midpoint."""
    R, t = cMo[:3, :3], cMo[:3, 3]
    nl = len(ls.lines)
    cX = ls.X4 @ R.T + t  # (4L, 3)
    z = cX[:, 2]
    ok_z = np.all(z.reshape(4, nl) >= 0.02, axis=0)
    zs = np.where(z > 1e-6, z, 1e-6)
    uv = np.empty((4 * nl, 2))
    uv[:, 0] = K.px * cX[:, 0] / zs + K.u0
    uv[:, 1] = K.py * cX[:, 1] / zs + K.v0
    a, b, q0, q1 = uv.reshape(4, nl, 2)
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    good = ok_z & (length >= cfg.min_length)
    tdir = d / np.maximum(length, 1e-9)[:, None]
    n = np.empty((nl, 2))
    n[:, 0] = -tdir[:, 1]
    n[:, 1] = tdir[:, 0]
    dq = q1 - q0
    n[n[:, 0] * dq[:, 0] + n[:, 1] * dq[:, 1] < 0] *= -1.0
    return _Projection(ls.P0, ls.P1, a, length, tdir, n, good)


def _sites(
    proj: _Projection, cfg: MovingEdgeConfig, margin: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(p (N, 2) [px], lid (N,))``: sites every sample_step, centred on each segment,
    end_margin from both ends, ``margin`` inside the image; None when there are none."""
    H, W = shape
    length = proj.length
    n_s = np.where(
        proj.good,
        np.floor((length - 2 * cfg.end_margin) / cfg.sample_step + 1e-9).astype(int) + 1,
        0,
    )
    n_s = np.maximum(n_s, 0)
    if n_s.sum() == 0:
        return None
    lid = np.repeat(np.arange(len(length)), n_s)
    first = np.repeat(np.cumsum(n_s) - n_s, n_s)
    k = np.arange(len(lid)) - first
    span = (n_s - 1) * cfg.sample_step
    s0 = 0.5 * (length - span)  # first site, centred
    sp = s0[lid] + k * cfg.sample_step
    p = proj.a[lid] + sp[:, None] * proj.tdir[lid]
    inside = (
        (p[:, 0] >= margin)
        & (p[:, 0] < W - 1 - margin)
        & (p[:, 1] >= margin)
        & (p[:, 1] < H - 1 - margin)
    )
    p, lid = p[inside], lid[inside]
    if len(p) == 0:
        return None
    return p, lid


def _mask_response(
    grey: np.ndarray, p: np.ndarray, nrm: np.ndarray, tan: np.ndarray, R_: int, half: int
) -> np.ndarray:
    """(N, 2 R + 1) oriented mask response of every site at normal offsets ``-R .. R``.

    The grey image is sampled (bilinear) on the edge-aligned grid around each candidate
    and summed along the edge; the response at ``k`` is
    ``100 sum_{i=1..half} prof(k + i) - prof(k - i)``.
    """
    N = len(p)
    ks = np.arange(-R_ - half, R_ + half + 1, dtype=float)  # normal offsets
    js = np.arange(-half, half + 1, dtype=float)  # tangent offsets
    # coordinates (N, mask, K)
    X = (
        p[:, 0, None, None]
        + ks[None, None, :] * nrm[:, 0, None, None]
        + js[None, :, None] * tan[:, 0, None, None]
    )
    Y = (
        p[:, 1, None, None]
        + ks[None, None, :] * nrm[:, 1, None, None]
        + js[None, :, None] * tan[:, 1, None, None]
    )
    mx = X.reshape(N * len(js), len(ks)).astype(np.float32)
    my = Y.reshape(N * len(js), len(ks)).astype(np.float32)
    vals = cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = vals.reshape(N, len(js), len(ks)).sum(axis=1)  # (N, K) summed along the edge
    c = half
    resp = np.zeros((N, 2 * R_ + 1))
    for i in range(1, half + 1):
        resp += prof[:, c + i : c + i + 2 * R_ + 1] - prof[:, c - i : c - i + 2 * R_ + 1]
    resp *= 100.0
    return resp


def _valid_candidates(
    sgn: np.ndarray,
    lid: np.ndarray,
    nl: int,
    E_line: np.ndarray,
    cnt: np.ndarray,
    cfg: MovingEdgeConfig,
) -> np.ndarray:
    """(N, 2R+1) candidates with the model's polarity, local maxima above the likelihood
    threshold and, where the line's contrast ``E_line`` (L,) is known (not NaN), inside the
    contrast tolerance; a line the tolerance kills falls back to the polarity test alone
    (the contrast is re-learnt). ``cnt`` (L,): sites per line (at least 1)."""
    peak = sgn > cfg.likelihood_threshold
    peak[:, 1:] &= sgn[:, 1:] >= sgn[:, :-1]
    peak[:, :-1] &= sgn[:, :-1] >= sgn[:, 1:]
    known = ~np.isnan(E_line)
    if not known.any():
        return peak
    E = E_line[lid][:, None]
    with np.errstate(invalid="ignore"):
        ok = (sgn >= (1 - cfg.mu1) * E) & (sgn <= (1 + cfg.mu2) * E)
    ok |= ~known[lid][:, None]
    valid = peak & ok
    # per line: fall back to the polarity test alone if the tolerance kills the line
    frac_tol = np.bincount(lid, valid.any(axis=1), minlength=nl) / cnt
    frac_peak = np.bincount(lid, peak.any(axis=1), minlength=nl) / cnt
    relearn = (
        known & (frac_tol < cfg.good_moving_threshold) & (frac_peak >= cfg.good_moving_threshold)
    )
    if relearn.any():
        back = relearn[lid]
        valid[back] = peak[back]
    return valid


_NEIGHBOURS = np.array([-1, 0, 1])


def _subpixel_offset(sgn: np.ndarray, best: np.ndarray, R_: int, rows: np.ndarray) -> np.ndarray:
    """(N,) [px] offset along the normal of the chosen candidate, refined by a parabola
    through its neighbours (none at the ends of the search range); ``rows``: the flat
    index of each row's first candidate in ``sgn`` (C-contiguous)."""
    kk = np.clip(best, 1, 2 * R_ - 1)
    y0, y1, y2 = sgn.reshape(-1)[(rows + kk)[:, None] + _NEIGHBOURS].T
    den = y0 - 2 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
    delta = np.where(best == kk, np.clip(delta, -0.5, 0.5), 0.0)
    return best - R_ + delta


def _line_medians(
    lid: np.ndarray, chosen: np.ndarray, keep: np.ndarray, keys: list, nl: int
) -> dict:
    """Line key -> median of the chosen contrasts of its kept sites."""
    if not keep.any():
        return {}
    # per-line median of the chosen contrasts: sort by (line, value), take the middle
    kl, kv = lid[keep], chosen[keep]
    kv = kv[np.lexsort((kv, kl))]
    count = np.bincount(kl, minlength=nl)
    ids = np.flatnonzero(count)
    count = count[ids]
    start = np.cumsum(count) - count
    med = 0.5 * (kv[start + (count - 1) // 2] + kv[start + count // 2])
    return {keys[i]: v for i, v in zip(ids.tolist(), med.tolist())}


def track_lines(
    grey: np.ndarray,
    cMo: np.ndarray,
    lines: list[ModelLine],
    K: CameraIntrinsics,
    config: MovingEdgeConfig | None = None,
    expected_contrast: dict | None = None,
    search_range: int | None = None,
) -> EdgeSites:
    """Search every line's sites along its normal in ``grey`` (float32), from pose ``cMo``."""
    cfg = config or MovingEdgeConfig()
    R_ = cfg.range if search_range is None else int(search_range)
    half = cfg.mask_size // 2
    nl = len(lines)
    if nl == 0:
        return _empty(0, 0, {})
    ls = _line_set(lines)
    proj = _project(ls, cMo, K, cfg)
    sites = _sites(proj, cfg, R_ + half + 2, grey.shape)
    if sites is None:
        return _empty(0, 0, {})
    p, lid = sites
    per_line = np.bincount(lid, minlength=nl)
    n_lines = int(np.count_nonzero(per_line))
    cnt = np.maximum(per_line, 1)
    nrm = proj.n[lid]
    N = len(p)
    rows = np.arange(0, N * (2 * R_ + 1), 2 * R_ + 1)  # flat index of each site's row
    resp = _mask_response(grey, p, nrm, proj.tdir[lid], R_, half)
    sgn = resp * ls.polarity[lid][:, None]
    keys = ls.keys
    expected_contrast = expected_contrast or {}
    E_line = np.array([expected_contrast.get(k, np.nan) for k in keys])
    valid = _valid_candidates(sgn, lid, nl, E_line, cnt, cfg)
    best = np.argmax(np.where(valid, sgn, -np.inf), axis=1)
    found = valid.any(axis=1)
    meas = p + _subpixel_offset(sgn, best, R_, rows)[:, None] * nrm
    # good-moving test per line
    frac_found = np.bincount(lid, found, minlength=nl) / cnt
    keep = found & (frac_found[lid] >= cfg.good_moving_threshold)
    chosen = sgn.reshape(-1)[rows + best]
    line_contrast = _line_medians(lid, chosen, keep, keys, nl)
    if not keep.any():
        return _empty(N, n_lines, line_contrast)
    idx = np.nonzero(keep)[0]
    return EdgeSites(
        points=meas[idx],
        P0=proj.P0[lid[idx]],
        P1=proj.P1[lid[idx]],
        line=lid[idx],
        contrast=chosen[idx],
        n_expected=N,
        n_lines=n_lines,
        line_contrast=line_contrast,
    )
