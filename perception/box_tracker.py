"""Hybrid model-based box tracker (moving edges + KLT + robust VVS) that initialises itself.

Thesis chapter 5 and appendix A.4 (ViSP ``vpMbEdgeKltTracker``), without the mouse clicks:

* **initialising**: :class:`perception.box_detector.BoxDetector` proposes poses from the face
  colours; each distinct one is refined by direct alignment of the textured model
  (:class:`perception.box_photometric.PhotometricAligner`, coarse to fine), scored by colour
  and texture agreement ``hue + ncc``; the box's symmetric poses of the best one are tried too
  (the texture tells them apart, which also settles the yaw of a face seen head-on); the edges
  at the chosen pose (search range ``init_range``) give its quality; above ``init_quality``,
  ``init_min_ncc`` and ``init_min_hue`` it starts the tracking (KLT points are seeded on it);
* **tracking**: KLT points are tracked, the moving edges searched from the previous pose, and
  the pose re-estimated by robust VVS on both (two passes, the second with a short range);
* **lost / not_in_view**: when the quality falls below ``quality_threshold`` the tracker
  re-detects in the same frame; "not_in_view" when no face of the box is seen at all, "lost"
  when the box is seen but no pose could be confirmed.

Quality in [0, 1]: the geometric mean of the edge figure ``q_e = sum_i w_i / N_expected``
(M-estimator weight mass of the edge sites over the sites expected on the visible lines inside
the image) and the colour figure ``q_c`` (fraction of label samples, projected with the pose,
showing their face's hue): ``q = sqrt(q_e q_c)``; ViSP's good-moving threshold 40% is the
default gate.

Light changes: the grey image is normalised to a median of 128 grey levels before tracking
(a global gain cancels), and the moving-edge contrast is re-learnt when it jumps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import pose_error
from perception.box_detector import BoxDetector, BoxDetectorConfig
from perception.box_model import DEFAULT_MODEL, BoxModel
from perception.box_photometric import PhotometricAligner, PhotometricConfig
from perception.klt import KltConfig, KltTracker
from perception.moving_edges import EdgeSites, MovingEdgeConfig, track_lines
from perception.vvs import VVSConfig, VVSResult, edge_residuals, solve_pose, tukey_weights

STATUSES = ("tracking", "initialising", "lost", "not_in_view")


def _symmetries() -> list[np.ndarray]:
    """The 8 rotations ``oMo'`` mapping the box (square x-y section) onto itself."""
    out = []
    for flip in (np.eye(3), np.diag([1.0, -1.0, -1.0])):
        for k in range(4):
            c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
            M = np.eye(4)
            M[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ flip
            out.append(M)
    return out


_SYMMETRIES = _symmetries()


def _jump(cMo: np.ndarray, cMo_ref: np.ndarray) -> tuple[float, float]:
    """``(|t - t_ref| [m], angle of R_ref^T R [rad])``: :func:`core.frames.pose_error`'s
    translation and rotation errors (the same to rounding) from the trace,
    ``angle = acos((tr(R_ref^T R) - 1) / 2)``."""
    tr = float(np.einsum("ij,ij->", cMo_ref[:3, :3], cMo[:3, :3]))
    d = cMo[:3, 3] - cMo_ref[:3, 3]
    return math.sqrt(float(d @ d)), math.acos(min(1.0, max(-1.0, 0.5 * (tr - 1.0))))


@dataclass(frozen=True)
class BoxTrackerConfig:
    """Box tracker settings (thesis appendix A.4 inside ``moving_edges`` and ``klt``)."""

    moving_edges: MovingEdgeConfig = field(default_factory=MovingEdgeConfig)
    klt: KltConfig = field(default_factory=KltConfig)
    # stop at steps below 0.1 mm / 0.1 mrad: the VVS converges ~10x per iteration, so the
    # pose is then within ~0.01 mm of where 1e-5 would stop, one iteration earlier
    vvs: VVSConfig = field(default_factory=lambda: VVSConfig(stop_twist=1e-4))
    detector: BoxDetectorConfig = field(default_factory=BoxDetectorConfig)
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)
    use_klt: bool = True
    quality_threshold: float = 0.4  # good moving threshold 40% (table A.2)
    init_quality: float = 0.55  # edge quality to accept a detected pose
    init_min_ncc: float = 0.7  # photometric agreement (NCC) to accept a detected pose
    symmetry_margin: float = 0.3  # refine symmetric poses scoring within this of the best
    init_min_hue: float = 0.45  # fraction of face samples of the right colour to accept it
    upright_prior: bool = True  # the box stands on its bottom face, the camera is not upside down
    init_range: int = 2  # [px] edge search range of the check of an initial pose
    track_ranges: tuple[int, ...] = (6,)  # [px] search range of the tracking pass
    max_jump_rotation: float = 0.15  # [rad] larger frame-to-frame pose change: re-detect
    max_jump_translation: float = 0.08  # [m] likewise (the camera moves ~2 cm per frame)
    track_prior_translation: float = 0.0  # [px^2/m^2] VVS pull towards the previous pose
    track_prior_rotation: float = 0.0  # [px^2/rad^2] (off: it held wrong locks in tests)
    max_candidates: int = 4  # detector hypotheses refined per initialisation
    # a hypothesis whose hue + ncc after a coarse level trails the best by more is dropped
    prune_margin: float = 0.05
    normalise_light: bool = True
    min_sites: int = 16  # quality denominator floor: fewer expected sites cannot score 1
    max_range_fraction: float = 0.3  # search range <= this x the box's apparent width
    # [s] of image time before another initialisation after one that saw the box but
    # confirmed no pose: one costs 100-250 ms of CPU, and a frame later (15 fps) the view has
    # barely changed (a box held in the hand failed 16 times in a row in a mission, 2.5 s of
    # CPU). 0: try on every frame. A frame with no box face in it costs ~2 ms, no wait.
    init_retry_interval: float = 0.2

    def __post_init__(self) -> None:
        if not 0 <= self.quality_threshold <= 1 or not 0 <= self.init_quality <= 1:
            raise ConfigError("box tracker: quality thresholds must be in [0, 1]")
        if self.init_range < 1 or not self.track_ranges:
            raise ConfigError("box tracker: empty search ranges")
        if not (self.init_retry_interval >= 0 and math.isfinite(self.init_retry_interval)):
            raise ConfigError(
                f"box tracker: init_retry_interval must be >= 0, got {self.init_retry_interval}"
            )


@dataclass(frozen=True)
class BoxObservation:
    """What the tracker reports for one frame."""

    status: str  # "tracking" | "initialising" | "lost" | "not_in_view"
    reason: str  # human-readable cause of the status
    cMo: np.ndarray | None  # (4, 4) pose of the box in the camera optical frame
    quality: float  # [0, 1]
    n_edge_points: int  # edge sites used (weight > 0.5)
    n_klt_points: int  # KLT points used (weight > 0.5)
    residual_px: float  # weighted RMS residual [px]
    stamp: float  # [s] exposure time of the image


@dataclass(frozen=True)
class _Hypothesis:
    cMo: np.ndarray
    score: float  # hue + ncc
    hue: float
    ncc: float


@dataclass
class _Fit:
    cMo: np.ndarray
    quality: float
    vvs: VVSResult
    sites: EdgeSites


class BoxTracker:
    """Markerless box tracker: ``track`` each frame; it (re)initialises itself.

    ``last`` is the newest observation (kept across :meth:`reset`, for the run's video).
    """

    def __init__(self, model: BoxModel | None = None, config: BoxTrackerConfig | None = None):
        self.model = model or BoxModel.load(DEFAULT_MODEL)
        self.config = config or BoxTrackerConfig()
        self.detector = BoxDetector(self.model, self.config.detector)
        self.klt = KltTracker(self.model, self.config.klt)
        self.photometric = PhotometricAligner(self.model, self.config.photometric)
        # the VVS of a tracking pass with KLT points or learnt contrasts: the tracking priors
        self._track_vvs = replace(
            self.config.vvs,
            prior_translation=self.config.track_prior_translation,
            prior_rotation=self.config.track_prior_rotation,
        )
        self.last: BoxObservation | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the pose; the next frame is initialised from scratch."""
        self.cMo: np.ndarray | None = None
        self._contrast: dict = {}
        self.klt.reset()
        self.n_initialisations = 0
        self._retry_at = -math.inf  # [s] image time of the next initialisation allowed

    # ------------------------------------------------------------------ helpers
    def _grey(self, image: np.ndarray) -> np.ndarray:
        """float32 grey image, normalised to a median of 128 grey levels when configured."""
        g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        gain = self._light_gain(g)
        g = g.astype(np.float32)
        if gain is not None:
            g *= gain
        return g

    def _light_gain(self, g: np.ndarray) -> float | None:
        """The factor ``128 / median`` on the grey image ``g`` (median of every 4th pixel in
        both directions; uint8 by its histogram), None when not normalising (or median <= 1)."""
        if not self.config.normalise_light:
            return None
        sub = g[::4, ::4]
        if sub.dtype == np.uint8:
            cum = np.cumsum(np.bincount(sub.ravel(), minlength=256))
            n = sub.size
            lo, hi = np.searchsorted(cum, [(n - 1) // 2 + 1, n // 2 + 1])
            med = 0.5 * float(lo + hi)
        else:
            med = float(np.median(sub.astype(np.float32)))
        return 128.0 / med if med > 1.0 else None

    def _tracking_grey(
        self, image: np.ndarray, cMo: np.ndarray, K: CameraIntrinsics
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(grey, grey8)`` of a tracking frame: grey8 the full uint8 frame for the KLT
        (``clip(grey, 0, 255)`` truncated), grey the float32 image of :meth:`_grey` inside the
        box's projected bounding box at ``cMo`` grown by the edge search reach (what the
        moving edges of a single tracking pass read), zero elsewhere; the whole frame with
        several passes or when the box is not in front of the camera."""
        g8 = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        gain = self._light_gain(g8)
        if g8.dtype != np.uint8:
            grey = self._grey(image)
            return grey, np.clip(grey, 0, 255).astype(np.uint8)
        levels = np.arange(256, dtype=np.float32)
        if gain is not None:
            levels *= gain
        lut8 = np.clip(levels, 0, 255).astype(np.uint8)
        grey8 = g8 if gain is None else cv2.LUT(g8, lut8)
        reach = max(self.config.track_ranges) + self.config.moving_edges.mask_size // 2 + 3
        # a second pass searches from the first pass's pose: no bound on where it reads
        one_pass = len(self.config.track_ranges) == 1
        roi = self._box_roi(cMo, K, g8.shape, reach) if one_pass else None
        if roi is None:
            grey = g8.astype(np.float32)
            if gain is not None:
                grey *= gain
            return grey, grey8
        y0, y1, x0, x1 = roi
        grey = np.zeros(g8.shape, np.float32)
        grey[y0:y1, x0:x1] = g8[y0:y1, x0:x1]
        if gain is not None:
            grey[y0:y1, x0:x1] *= gain
        return grey, grey8

    def _box_roi(
        self, cMo: np.ndarray, K: CameraIntrinsics, shape: tuple[int, ...], margin: int
    ) -> tuple[int, int, int, int] | None:
        """``(y0, y1, x0, x1)`` [px] bounding box of the 8 projected box corners at ``cMo``
        grown by ``margin`` and clipped to the image (a point of the box projects inside it),
        None when a corner is not in front of the camera or the pose is not finite."""
        cX = self.model.points @ cMo[:3, :3].T + cMo[:3, 3]
        z = cX[:, 2]
        if not z.min() > 1e-3 or not np.isfinite(cX).all():
            return None
        x = cX[:, 0] / z
        y = cX[:, 1] / z
        H, W = shape[:2]
        x0 = max(math.floor(K.px * float(x.min()) + K.u0) - margin, 0)
        x1 = min(math.ceil(K.px * float(x.max()) + K.u0) + margin + 1, W)
        y0 = max(math.floor(K.py * float(y.min()) + K.v0) - margin, 0)
        y1 = min(math.ceil(K.py * float(y.max()) + K.v0) + margin + 1, H)
        return y0, max(y1, y0), x0, max(x1, x0)

    def _hsv(self, image: np.ndarray, cMo: np.ndarray, K: CameraIntrinsics) -> np.ndarray:
        """HSV of ``image`` where :meth:`BoxDetector.hue_agreement` samples at ``cMo`` (the
        box's projected bounding box, 2 px margin), zero elsewhere; the whole frame when the
        box is not in front of the camera."""
        roi = self._box_roi(cMo, K, image.shape, 2)
        if roi is None:
            return cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
        y0, y1, x0, x1 = roi
        hsv = np.zeros_like(image)
        if y1 > y0 and x1 > x0:
            hsv[y0:y1, x0:x1] = cv2.cvtColor(
                np.ascontiguousarray(image[y0:y1, x0:x1]), cv2.COLOR_RGB2HSV
            )
        return hsv

    def _fit(
        self,
        grey: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        ranges: tuple[int, ...],
        use_klt: bool,
        contrast: dict,
    ) -> _Fit:
        """Moving edges + VVS passes from ``cMo`` (search ranges ``ranges`` [px])."""
        res: VVSResult | None = None
        used: EdgeSites | None = None
        box_px = K.px * float(np.min(self.model.size)) / max(float(cMo[2, 3]), 1e-3)
        for rng in ranges:
            # never search further than a fraction of the box's apparent size
            rng = int(max(2, min(rng, round(self.config.max_range_fraction * box_px))))
            lines = self.model.tracked_lines(cMo)
            sites = track_lines(
                grey, cMo, lines, K, self.config.moving_edges, contrast, search_range=rng
            )
            kx = self.klt.X if use_klt and len(self.klt.points) else None
            km = self.klt.points.astype(float) if kx is not None else None
            if sites.n_found < 6 and kx is None:
                break
            vcfg = self._track_vvs if use_klt or contrast else self.config.vvs
            res = solve_pose(
                cMo, K, sites.P0, sites.P1, sites.points, kx, km, vcfg, edge_line=sites.line
            )
            cMo = res.cMo
            used = sites
            contrast = {**contrast, **sites.line_contrast}
        if res is None or used is None:
            empty = solve_pose(cMo, K, config=VVSConfig(max_iterations=1))
            return _Fit(cMo, 0.0, empty, track_lines(grey, cMo, [], K))
        q = float(res.edge_weights.sum()) / max(used.n_expected, self.config.min_sites)
        return _Fit(cMo, min(1.0, q), res, used)

    def _observation(
        self, status: str, reason: str, fit: _Fit | None, stamp: float
    ) -> BoxObservation:
        if fit is None:
            return BoxObservation(status, reason, None, 0.0, 0, 0, float("nan"), stamp)
        return BoxObservation(
            status=status,
            reason=reason,
            cMo=fit.cMo.copy() if status in ("tracking", "initialising") else None,
            quality=fit.quality,
            n_edge_points=int((fit.vvs.edge_weights > 0.5).sum()),
            n_klt_points=int((fit.vvs.klt_weights > 0.5).sum()),
            residual_px=fit.vvs.residual_px,
            stamp=stamp,
        )

    def _evaluate(self, grey: np.ndarray, cMo: np.ndarray, K: CameraIntrinsics, rng: int) -> _Fit:
        """Edge figure of ``cMo`` without moving it: sites searched ``rng`` px around the
        projected lines, Tukey weights of their point-to-line residuals,
        ``q_e = sum_i w_i / max(N_expected, min_sites)``."""
        lines = self.model.tracked_lines(cMo)
        sites = track_lines(grey, cMo, lines, K, self.config.moving_edges, {}, search_range=rng)
        if sites.n_found:
            re, _ = edge_residuals(cMo, sites.P0, sites.P1, sites.points, K)
            we = tukey_weights(re, self.config.vvs.min_sigma_edge)
            rms = float(np.sqrt(np.sum(we * re**2) / max(float(we.sum()), 1e-9)))
        else:
            re, we, rms = np.zeros(0), np.zeros(0), float("nan")
        res = VVSResult(
            cMo=cMo,
            edge_weights=we,
            klt_weights=np.zeros(0),
            edge_residuals=re,
            klt_residuals=np.zeros(0),
            residual_px=rms,
            iterations=0,
            covariance=np.full((6, 6), np.nan),
        )
        q = float(we.sum()) / max(sites.n_expected, self.config.min_sites)
        return _Fit(cMo, min(1.0, q), res, sites)

    def _hypothesis(
        self,
        grey: np.ndarray,
        hsv: np.ndarray,
        cMo: np.ndarray,
        K: CameraIntrinsics,
        bound: float = -np.inf,
    ) -> _Hypothesis | None:
        """Photometric refinement of one start pose, scored by colour + texture.

        A refinement whose ``hue + ncc`` after a pyramid level is below ``bound`` is
        abandoned (None): the coarser level's ncc is the higher (the blur smooths what the
        finer levels must explain), so a start already that far behind the best hypothesis
        does not overtake it in the finer, costlier levels."""

        def keep_going(M: np.ndarray, ncc: float) -> bool:
            return bool(self.detector.hue_agreement(hsv, M, K) + ncc >= bound)

        r = self.photometric.refine(
            grey, cMo, K, keep_going=keep_going if np.isfinite(bound) else None
        )
        if not np.isfinite(r.ncc) or not np.all(np.isfinite(r.cMo)) or r.cMo[2, 3] <= 0.05:
            return None
        hue = self.detector.hue_agreement(hsv, r.cMo, K)
        return _Hypothesis(r.cMo, hue + r.ncc, hue, r.ncc)

    # ------------------------------------------------------------------ main
    def _initialise(
        self, image: np.ndarray, grey: np.ndarray, K: CameraIntrinsics, stamp: float, why: str
    ) -> BoxObservation:
        """Detect, refine every distinct detector hypothesis against the textured model
        (:mod:`perception.box_photometric`), keep the best by colour + texture agreement
        ``hue + ncc``, try the box's symmetric poses of it, confirm it with the edges."""
        cfg = self.config
        cands = self.detector.candidates(image, K, cfg.max_candidates)
        if not cands:
            self.cMo = None
            return self._observation("not_in_view", f"{why}; no box face in the image", None, stamp)
        self.klt.reset()
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
        tried: list[np.ndarray] = []
        hyps: list[_Hypothesis] = []
        for det in cands:
            if any(pose_error(det.cMo, c)[0] < 0.005 for c in tried):
                continue
            best_score = max((h.score for h in hyps), default=-np.inf)
            if best_score >= 2.0 - cfg.prune_margin:
                break  # hue + ncc <= 2: no other start can beat it by more than the margin
            tried.append(det.cMo)
            bound = best_score - cfg.prune_margin
            h = self._hypothesis(grey, hsv, det.cMo, K, bound)
            if h is not None:
                hyps.append(h)
        if not hyps:
            self.cMo = None
            self._retry_at = stamp + cfg.init_retry_interval
            return self._observation("lost", f"{why}; box seen, no pose converged", None, stamp)
        best = max(hyps, key=lambda h: h.score)
        # The box's geometry is symmetric (square section): a symmetric pose that the colours
        # and the texture explain better is refined too.
        for S in _SYMMETRIES[1:]:
            c = best.cMo @ S
            if cfg.upright_prior and c[1, 2] > 0.0:  # box z must point up in the image
                continue
            ncc = self.photometric.score(grey, c, K)[0]
            hue = self.detector.hue_agreement(hsv, c, K)
            if np.isfinite(ncc) and hue + ncc > best.score - cfg.symmetry_margin:
                h = self._hypothesis(grey, hsv, c, K, best.score - cfg.prune_margin)
                if h is not None and h.score > best.score:
                    best = h
        fit = self._evaluate(grey, best.cMo, K, cfg.init_range)
        self.n_initialisations += 1
        if (
            fit.quality < cfg.init_quality
            or best.ncc < cfg.init_min_ncc
            or (best.hue < cfg.init_min_hue)
        ):
            self.cMo = None
            self._retry_at = stamp + cfg.init_retry_interval
            return self._observation(
                "lost",
                f"{why}; box seen but not confirmed (quality {fit.quality:.2f}, "
                f"texture {best.ncc:.2f}, colour {best.hue:.2f})",
                fit,
                stamp,
            )
        self.cMo = fit.cMo
        self._contrast = dict(fit.sites.line_contrast)
        if cfg.use_klt:
            self.klt.seed(np.clip(grey, 0, 255).astype(np.uint8), fit.cMo, K)
        return self._observation("initialising", f"{why}; detected and refined", fit, stamp)

    def track(
        self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float
    ) -> BoxObservation:
        """Track (or find) the box in one RGB uint8 image exposed at ``stamp`` [s]."""
        self.last = self._track(image, intrinsics, stamp)
        return self.last

    def _track(
        self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float
    ) -> BoxObservation:
        cfg = self.config
        K = intrinsics
        if self.cMo is None:
            grey = self._grey(image)
            if stamp < self._retry_at - 1e-9:
                return self._observation(
                    "lost",
                    f"no pose yet; next initialisation at {self._retry_at:.2f} s "
                    "(the last saw the box but confirmed no pose)",
                    None,
                    stamp,
                )
            return self._initialise(image, grey, K, stamp, "no pose yet")
        grey, grey8 = self._tracking_grey(image, self.cMo, K)
        use_klt = cfg.use_klt and self.klt.track(grey8) > 0
        fit = self._fit(grey, self.cMo, K, cfg.track_ranges, use_klt, self._contrast)
        # the colours must still be where the pose puts the faces (catches a wrong lock)
        hue = self.detector.hue_agreement(self._hsv(image, fit.cMo, K), fit.cMo, K)
        fit.quality = float(np.sqrt(fit.quality * hue))
        if fit.quality < cfg.quality_threshold or not np.all(np.isfinite(fit.cMo)):
            self.cMo = None
            return self._initialise(
                image, self._grey(image), K, stamp, f"tracking quality {fit.quality:.2f} too low"
            )
        dt, dr = _jump(fit.cMo, self.cMo)
        if dr > cfg.max_jump_rotation or dt > cfg.max_jump_translation:
            self.cMo = None
            return self._initialise(
                image,
                self._grey(image),
                K,
                stamp,
                f"pose jumped {np.degrees(dr):.0f} deg / {dt * 1000:.0f} mm",
            )
        self.cMo = fit.cMo
        self._contrast.update(fit.sites.line_contrast)
        if use_klt and len(fit.vvs.klt_weights) == len(self.klt.points):
            self.klt.keep(fit.vvs.klt_weights > 0.0)
        if cfg.use_klt and self.klt.needs_reseed():
            self.klt.seed(grey8, fit.cMo, K)
        return self._observation("tracking", "edges and KLT agree", fit, stamp)
