"""The hand tracker: four WhyCon roundels on Pepper's right hand -> ``cMh`` per camera frame.

Per frame (thesis chapter 4, made faster and more accurate):

* **tracking** -- each roundel known from the previous frame is looked for in a small window
  around its last position with its own adaptive threshold (:mod:`perception.roundel`);
* with >= 3 roundels the pose is fitted to their ellipses (:func:`refine_pose`, starting from
  the previous pose); a roundel missing from its window is looked for again where the
  fitted pose predicts it, so a marker coming back is picked up in the same frame;
* **search** -- if tracking fails, the whole image is segmented at the thresholds of the
  binary-subdivision sweep until >= 3 roundels are found whose 3D centres (thesis eq. 4.2)
  match the layout's distances (identities), then the pose is initialised by the rigid fit
  of eq. 4.3 and refined.

Each frame yields a :class:`HandObservation`: ``status`` "tracking" with ``cMh`` and quality
figures, or "lost" with a reason -- never an exception for a bad image.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np

from pepper_task.errors import ConfigError
from perception.camera import CameraIntrinsics
from perception.roundel import (
    AdaptiveThreshold,
    Roundel,
    RoundelDetectorConfig,
    detect_roundels,
    find_roundel_near,
    subdivision_threshold,
    to_grey,
)
from perception.roundel_pose import (
    HandMarkerLayout,
    PoseFit,
    PoseRefinementConfig,
    RoundelMeasurement,
    assign_identities,
    ellipse_conic,
    localise_roundels,
    pose_hypotheses,
    predict_ellipses,
    projected_circle_centre,
    refine_pose,
)

__all__ = [
    "HandMarkerLayout",
    "HandObservation",
    "HandTracker",
    "HandTrackerConfig",
]

TRACKING = "tracking"
LOST = "lost"


@dataclass(frozen=True)
class HandTrackerConfig:
    """Configuration of :class:`HandTracker`."""

    layout: HandMarkerLayout = field(default_factory=HandMarkerLayout)
    detector: RoundelDetectorConfig = field(default_factory=RoundelDetectorConfig)
    refinement: PoseRefinementConfig = field(default_factory=PoseRefinementConfig)
    min_markers: int = 3  # roundels needed for a pose
    max_reprojection_error_px: float = 1.0  # gate on the RMS centre residual [px]
    max_residual_rms_px: float = 0.6  # gate on the RMS of all (centre + shape) residuals [px]
    # three markers found by a search (identities not known from tracking) fit any pose by
    # their centres alone (P3P); only the ellipse shapes can reject a wrong assignment
    max_residual_rms_search3_px: float = 0.14
    distance_range: tuple[float, float] = (0.05, 3.0)  # plausible hand distance [m]
    search_thresholds: int = 15  # thresholds tried per frame in a full search (whole sweep)
    identity_rel_tol: float = 0.35  # layout distance match: relative part
    identity_abs_tol: float = 0.004  # layout distance match: absolute part [m]

    def __post_init__(self) -> None:
        if not 3 <= self.min_markers <= self.layout.n_markers:
            raise ConfigError(
                f"min_markers must be in [3, {self.layout.n_markers}], got {self.min_markers}"
            )
        if self.max_reprojection_error_px <= 0 or self.search_thresholds < 1:
            raise ConfigError("invalid hand tracker gate or search budget")
        expected = self.layout.inner_diameter / self.layout.outer_diameter
        if abs(self.detector.diameter_ratio - expected) > 1e-9:
            raise ConfigError(
                f"detector diameter_ratio {self.detector.diameter_ratio} does not match the "
                f"layout ({expected})"
            )


@dataclass(frozen=True)
class HandObservation:
    """What the hand tracker measured in one frame (the servo leaf gates on it)."""

    status: str  # "tracking" | "lost"
    reason: str  # why lost ("" when tracking)
    cMh: np.ndarray | None  # (4, 4) hand pose in the camera optical frame
    markers_found: int  # roundels used for the pose (or found, when lost)
    marker_ids: tuple[int, ...]  # their layout indices
    centres_px: np.ndarray  # (N_layout, 2) image of each roundel centre [px]; NaN if missing
    reprojection_error_px: float  # RMS ellipse-centre residual of the fit [px]; NaN if lost
    stamp: float  # [s] exposure time of the frame
    residual_rms_px: float = float("nan")  # RMS of all ellipse residuals (centres + shapes)
    mode: str = ""  # "track" | "search": which path produced the pose

    @property
    def ok(self) -> bool:
        return self.status == TRACKING


class _FrameLike(Protocol):
    image: np.ndarray
    stamp: float
    intrinsics: CameraIntrinsics


def _check_image(image: object, intrinsics: CameraIntrinsics) -> tuple[np.ndarray | None, str]:
    """(grey image, "") or (None, reason) for anything that is not a usable camera image."""
    if image is None:
        return None, "no image"
    if not isinstance(image, np.ndarray):
        return None, f"image is not an array ({type(image).__name__})"
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3, 4)):
        return None, f"image has shape {image.shape}, expected (H, W, 3)"
    if image.shape[:2] != (intrinsics.height, intrinsics.width):
        return None, (
            f"image is {image.shape[1]}x{image.shape[0]}, intrinsics are "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    img = image
    if img.dtype != np.uint8:
        if not np.issubdtype(img.dtype, np.number):
            return None, f"image dtype {img.dtype} is not numeric"
        if not np.all(np.isfinite(img)):
            return None, "image contains NaN or infinite values"
        scale = 255.0 if img.dtype.kind == "f" and float(np.max(img, initial=0.0)) <= 1.0 else 1.0
        img = np.clip(np.rint(img.astype(np.float64) * scale), 0, 255).astype(np.uint8)
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[:, :, 0]
        elif img.shape[2] == 4:
            img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGBA2GRAY)
    grey = to_grey(np.ascontiguousarray(img))
    return grey, ""


class HandTracker:
    """Track the hand plate's roundels and estimate ``cMh`` (see the module docstring)."""

    def __init__(
        self, intrinsics: CameraIntrinsics | None = None, config: HandTrackerConfig | None = None
    ) -> None:
        self.intrinsics = intrinsics or CameraIntrinsics()
        self.config = config or HandTrackerConfig()
        n = self.config.layout.n_markers
        self._thresholds = [AdaptiveThreshold() for _ in range(n)]
        self._search_threshold = AdaptiveThreshold()
        self.reset()

    def reset(self) -> None:
        """Forget the previous detections (the next frame searches the whole image)."""
        n = self.config.layout.n_markers
        # expected image centre [px] and extent [px] of each roundel in the next frame
        self._expect: list[tuple[np.ndarray, float, float] | None] = [None] * n
        self._cMh: np.ndarray | None = None

    @property
    def tracking(self) -> bool:
        """Whether the next frame starts from the previous detection."""
        return self._cMh is not None

    # ------------------------------------------------------------------------------------------
    def update_frame(self, frame: _FrameLike) -> HandObservation:
        """:meth:`update` on a camera frame (``image``, ``intrinsics``, ``stamp``)."""
        return self.update(frame.image, frame.intrinsics, frame.stamp)

    def update(
        self,
        image: np.ndarray,
        intrinsics: CameraIntrinsics | None = None,
        stamp: float = float("nan"),
    ) -> HandObservation:
        """Process one (H, W, 3) uint8 RGB image; never raises for bad image content."""
        cam = intrinsics or self.intrinsics
        if cam != self.intrinsics:
            self.intrinsics = cam
            self.reset()
        grey, why = _check_image(image, cam)
        if grey is None:
            self.reset()
            return self._lost(why, stamp, {})
        found: dict[int, Roundel] = {}
        if self._cMh is not None:
            found = self._track(grey)
            obs = self._fit(found, self._cMh, grey, stamp, mode="track")
            if obs.ok:
                return obs
        return self._search(grey, stamp, found)

    # ------------------------------------------------------------------------------------------
    def _track(self, grey: np.ndarray) -> dict[int, Roundel]:
        found: dict[int, Roundel] = {}
        for i, expect in enumerate(self._expect):
            if expect is None:
                continue
            tau = self._thresholds[i].value
            r = find_roundel_near(grey, expect[0], expect[1], tau, self.config.detector)
            for f in (0.7, 0.45):  # merged with a dark surrounding: segment darker
                if r is not None or expect[2] >= tau:
                    break
                tau_low = expect[2] + f * (tau - expect[2])
                r = find_roundel_near(grey, expect[0], expect[1], tau_low, self.config.detector)
            if r is not None:
                found[i] = r
        return found

    def _measurements(self, found: dict[int, Roundel]) -> list[RoundelMeasurement]:
        return [RoundelMeasurement(i, r.outer, r.inner) for i, r in sorted(found.items())]

    def _fit(
        self,
        found: dict[int, Roundel],
        cMh0: np.ndarray | None,
        grey: np.ndarray,
        stamp: float,
        mode: str,
    ) -> HandObservation:
        cfg = self.config
        if len(found) < cfg.min_markers:
            return self._lost(
                f"only {len(found)} of {cfg.layout.n_markers} markers found", stamp, found
            )
        meas = self._measurements(found)
        fit = self._best_fit(meas, cMh0)
        if fit is None:
            return self._lost("markers do not fit the hand layout", stamp, found)
        # a roundel missing from its window: look where the pose predicts it
        missing = [i for i in range(cfg.layout.n_markers) if i not in found]
        if missing and fit.reprojection_error_px <= cfg.max_reprojection_error_px:
            extra = self._find_predicted(grey, fit.cMh, missing, found)
            if extra:
                found = {**found, **extra}
                meas = self._measurements(found)
                fit = refine_pose(fit.cMh, meas, cfg.layout, self.intrinsics, cfg.refinement)
        if not self._plausible(fit, len(found), mode):
            return self._lost(
                f"pose fit rejected (reprojection error {fit.reprojection_error_px:.2f} px, "
                f"residual {fit.residual_rms_px:.2f} px, distance "
                f"{np.linalg.norm(fit.cMh[:3, 3]):.2f} m)",
                stamp,
                found,
            )
        return self._accept(found, fit, stamp, mode)

    def _best_fit(self, meas: list[RoundelMeasurement], cMh0: np.ndarray | None) -> PoseFit | None:
        """Refine from the previous pose, or from every start hypothesis; keep the best."""
        cfg = self.config
        starts = (
            [cMh0] if cMh0 is not None else pose_hypotheses(meas, cfg.layout, self.intrinsics.K)
        )
        best: PoseFit | None = None
        for M0 in starts:
            fit = refine_pose(M0, meas, cfg.layout, self.intrinsics, cfg.refinement)
            if not np.all(np.isfinite(fit.cMh)):
                continue
            if best is None or (self._plausible(fit), -fit.residual_rms_px) > (
                self._plausible(best),
                -best.residual_rms_px,
            ):
                best = fit
        return best

    def _plausible(self, fit: PoseFit, n_markers: int = 4, mode: str = "track") -> bool:
        cfg = self.config
        cMh = fit.cMh
        dist = float(np.linalg.norm(cMh[:3, 3]))
        res_max = cfg.max_residual_rms_px
        if mode == "search" and n_markers < cfg.layout.n_markers:
            res_max = min(res_max, cfg.max_residual_rms_search3_px)
        return bool(
            np.all(np.isfinite(cMh))
            and fit.reprojection_error_px <= cfg.max_reprojection_error_px
            and fit.residual_rms_px <= res_max
            and cfg.distance_range[0] <= dist <= cfg.distance_range[1]
            and cMh[:3, 2] @ cMh[:3, 3] < 0.0  # plate faces the camera
        )

    def _find_predicted(
        self, grey: np.ndarray, cMh: np.ndarray, missing: list[int], found: dict[int, Roundel]
    ) -> dict[int, Roundel]:
        lay = self.config.layout
        c = np.asarray(lay.centres, dtype=float)[missing]
        m, S, z = predict_ellipses(
            cMh, c, np.full(len(missing), 0.5 * lay.outer_diameter), self.intrinsics.K
        )
        tau = float(np.mean([self._thresholds[i].value for i in found]))
        out: dict[int, Roundel] = {}
        for k, i in enumerate(missing):
            if z[k] <= 0:
                continue
            extent = 4.0 * np.sqrt(max(np.linalg.eigvalsh(S[k]).max(), 0.0))  # 2 a [px]
            r = find_roundel_near(grey, m[k], extent, tau, self.config.detector)
            if r is not None and np.hypot(*(r.centre - m[k])) < 0.5 * extent + 2.0:
                out[i] = r
        return out

    def _search(
        self, grey: np.ndarray, stamp: float, tracked: dict[int, Roundel]
    ) -> HandObservation:
        cfg = self.config
        st = self._search_threshold
        best: HandObservation | None = None
        pool: list[Roundel] = []
        tried: list[float] = []
        queue = [st.value]
        while len(tried) < cfg.search_thresholds:
            tau = queue.pop(0) if queue else st.value
            if any(abs(tau - t) < 4.0 for t in tried):
                st.miss()
                continue
            tried.append(tau)
            new = [
                r
                for r in detect_roundels(grey, tau, cfg.detector)
                if all(np.hypot(*(r.centre - p.centre)) > 0.5 * p.extent_px for p in pool)
            ]
            if new:  # eq. 4.1 from what was found: the next threshold to try
                queue.insert(0, float(np.mean([r.next_threshold for r in new])))
            pool.extend(new)
            if new and len(pool) >= cfg.min_markers:
                obs = self._identify_and_fit(pool, grey, stamp)
                if obs is not None and obs.ok and obs.markers_found == cfg.layout.n_markers:
                    return self._found_by_search(obs)
                if obs is not None and (
                    best is None or (obs.ok, obs.markers_found) >= (best.ok, best.markers_found)
                ):
                    best = obs
            if not queue:
                st.miss()
        if best is not None and best.ok:  # fewer than all markers: only after the full sweep
            return self._found_by_search(best)
        self.reset()
        if best is not None:
            return best
        if pool:
            return self._lost(
                f"only {len(pool)} roundels found (searched {len(tried)} thresholds)", stamp, {}
            )
        return self._lost(f"no roundels found (searched {len(tried)} thresholds)", stamp, tracked)

    def _found_by_search(self, obs: HandObservation) -> HandObservation:
        st = self._search_threshold
        st.value = float(np.mean([self._thresholds[i].value for i in obs.marker_ids]))
        st.misses = 0
        return obs

    def _identify_and_fit(
        self, cands: list[Roundel], grey: np.ndarray, stamp: float
    ) -> HandObservation | None:
        cfg = self.config
        if len(cands) < cfg.min_markers:
            return (
                self._lost(f"only {len(cands)} of {cfg.layout.n_markers} markers found", stamp, {})
                if cands
                else None
            )
        cands = cands[:8]
        K = self.intrinsics.K
        provisional = [RoundelMeasurement(0, r.outer, r.inner) for r in cands]
        X = []
        for p in provisional:
            loc = localise_roundels([p], cfg.layout, K)
            if loc is None:
                return None
            X.append(loc[0][0])
        hyps = assign_identities(
            np.array(X), cfg.layout, cfg.identity_rel_tol, cfg.identity_abs_tol
        )
        if not hyps:
            return self._lost("roundels found do not match the hand layout", stamp, {})
        best: HandObservation | None = None
        for assign, _ in hyps:
            found = {li: cands[j] for j, li in enumerate(assign) if li >= 0}
            obs = self._fit(found, None, grey, stamp, mode="search")
            if obs.ok:
                return obs
            best = best or obs
        return best

    # ------------------------------------------------------------------------------------------
    def _accept(
        self, found: dict[int, Roundel], fit: PoseFit, stamp: float, mode: str
    ) -> HandObservation:
        lay = self.config.layout
        n = lay.n_markers
        normal = fit.cMh[:3, 2]
        centres = np.full((n, 2), np.nan)
        for i, r in found.items():
            centres[i] = projected_circle_centre(
                ellipse_conic(r.outer.centre, r.outer.cov), self.intrinsics.K, normal
            )
        missing = [i for i in range(n) if i not in found]
        if missing:  # keep a predicted window so that they can come back
            m, S, z = predict_ellipses(
                fit.cMh,
                np.asarray(lay.centres, dtype=float)[missing],
                np.full(len(missing), 0.5 * lay.outer_diameter),
                self.intrinsics.K,
            )
        for i in range(n):
            if i in found:
                self._thresholds[i].hit(found[i])
                self._expect[i] = (found[i].centre, found[i].extent_px, found[i].mean_outer)
            else:
                self._thresholds[i].miss()
                k = missing.index(i)
                ext = 4.0 * float(np.sqrt(max(np.linalg.eigvalsh(S[k]).max(), 0.0)))
                last = self._expect[i]
                dark = last[2] if last is not None else 0.0
                ok = z[k] > 0 and np.all(np.isfinite(m[k]))
                self._expect[i] = (m[k], ext, dark) if ok else None
        self._cMh = fit.cMh
        return HandObservation(
            status=TRACKING,
            reason="",
            cMh=fit.cMh.copy(),
            markers_found=len(found),
            marker_ids=tuple(sorted(found)),
            centres_px=centres,
            reprojection_error_px=fit.reprojection_error_px,
            stamp=float(stamp),
            residual_rms_px=fit.residual_rms_px,
            mode=mode,
        )

    def _lost(self, reason: str, stamp: float, found: dict[int, Roundel]) -> HandObservation:
        n = self.config.layout.n_markers
        centres = np.full((n, 2), np.nan)
        for i, r in found.items():
            centres[i] = r.centre
        return HandObservation(
            status=LOST,
            reason=reason,
            cMh=None,
            markers_found=len(found),
            marker_ids=tuple(sorted(found)),
            centres_px=centres,
            reprojection_error_px=float("nan"),
            stamp=float(stamp),
            mode="",
        )


def threshold_sweep(n: int) -> list[float]:
    """The first ``n`` thresholds of the binary-subdivision sweep (for reports and tests)."""
    return [subdivision_threshold(k) for k in range(1, n + 1)]
