"""The hand tracker on a square code (QR, or ArUco) printed on Pepper's hand plate -> ``cMh``.

Thesis section 4.1 tried QR codes (OpenCV through ViSP) before the WhyCon roundels and found
them slower (160 vs 120 ms per update) and 25 % less often detected (figures 4.6, 4.7). This
tracker reproduces that alternative with OpenCV's own detectors so that the comparison can be
measured (``pepper-task bench hand-tracker --markers all``):

* **corners** -- ``cv2.QRCodeDetector.detectAndDecode`` (the code must decode to the plate's
  content, so nothing else in the scene is taken for the hand) or ``cv2.aruco.ArucoDetector``
  (the marker must carry the plate's id, subpixel corner refinement); the four corners come in
  the code's own order, top-left, top-right, bottom-right, bottom-left;
* **tracking** -- while the code is tracked only a window around its last corners (grown by
  ``roi_margin`` of its size) is searched; a miss there falls back to the whole image
  ("search", also the first frame);
* **pose** -- IPPE for a square (``cv2.SOLVEPNP_IPPE_SQUARE``, Collins & Bartoli 2014) gives
  the plane's two pose hypotheses in closed form; the better one is refined by Levenberg-
  Marquardt on the corner reprojection error (``cv2.solvePnPRefineLM``);
* **gating** -- a code too small (side < ``min_side_px``: its modules are then ~1 px and the
  corners no better than the blur) or seen at a grazing angle (tilt > ``max_tilt_deg``) is
  "not detected"; so is a pose whose reprojection error exceeds ``max_reprojection_px``, or an
  ambiguous one: a small planar square images nearly the same under its pose and that pose
  mirrored about the line of sight (the two IPPE hypotheses); unless the second reprojects
  ``min_ambiguity`` times worse, or both poses are within ``ambiguity_deg`` of each other, the
  hypothesis nearest the previous pose is taken while tracking, and none from a cold start.

The code frame is the hand frame h (the code is centred on the plate, :mod:`sim.hand_plate`):
corners at (-s/2, +s/2), (+s/2, +s/2), (+s/2, -s/2), (-s/2, -s/2) in h, s = ``side``.
Output: :class:`perception.hand_tracker.HandObservation`, the roundel tracker's contract, with
the four corners in ``centres_px``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from core.errors import ConfigError
from core.frames import make_pose
from perception.hand_tracker import LOST, TRACKING, HandObservation, check_image

__all__ = [
    "ArucoHandTracker",
    "CodeHandTracker",
    "CodeLayout",
    "CodeTrackerConfig",
    "QrHandTracker",
]


@dataclass(frozen=True)
class CodeLayout:
    """The printed code on the hand plate (fixed design shared with :mod:`sim.hand_plate`)."""

    side: float = 0.060  # [m] printed side (QR: the 21 modules; ArUco: the black border)
    qr_content: str = "PEPPER-RH"  # what the QR code decodes to
    aruco_dictionary: int = cv2.aruco.DICT_4X4_50
    aruco_id: int = 7

    def __post_init__(self) -> None:
        if not self.side > 0.0:
            raise ConfigError(f"code side must be > 0 m, got {self.side}")

    def corners_h(self) -> np.ndarray:
        """(4, 3) corners in h [m]: top-left, top-right, bottom-right, bottom-left."""
        s = 0.5 * self.side
        return np.array([[-s, s, 0.0], [s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0]])


@dataclass(frozen=True)
class CodeTrackerConfig:
    """Configuration of :class:`CodeHandTracker`."""

    layout: CodeLayout = field(default_factory=CodeLayout)
    min_side_px: float = 20.0  # shortest imaged side of the code [px]
    max_tilt_deg: float = 65.0  # code normal off the direction to the camera [deg]
    max_reprojection_px: float = 1.5  # RMS corner residual of the refined pose [px]
    min_ambiguity: float = 3.0  # second IPPE hypothesis' error / the best's, to take the best
    ambiguity_deg: float = 3.0  # hypotheses this close in rotation are one pose [deg]
    distance_range: tuple[float, float] = (0.05, 3.0)  # plausible hand distance [m]
    roi_margin: float = 0.6  # tracking window: the last corners' box grown by this share

    def __post_init__(self) -> None:
        if self.min_side_px <= 0 or self.max_reprojection_px <= 0 or self.min_ambiguity < 1:
            raise ConfigError("invalid code tracker gate")
        if not 0.0 < self.max_tilt_deg < 90.0:
            raise ConfigError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg}")


def detect_qr(
    grey: np.ndarray, layout: CodeLayout, detector: cv2.QRCodeDetector
) -> np.ndarray | None:
    """Corners of the QR code that decodes to ``layout.qr_content``, or None."""
    text, points, _ = detector.detectAndDecode(grey)
    if points is None or text != layout.qr_content:
        return None
    return np.asarray(points, dtype=np.float64).reshape(4, 2)


def detect_aruco(
    grey: np.ndarray, layout: CodeLayout, detector: cv2.aruco.ArucoDetector
) -> np.ndarray | None:
    """Corners of the ArUco marker ``layout.aruco_id``, or None."""
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return None
    for c, i in zip(corners, ids.ravel(), strict=True):
        if int(i) == layout.aruco_id:
            return np.asarray(c, dtype=np.float64).reshape(4, 2)
    return None


def _rotation_angle(R: np.ndarray) -> float:
    """Angle of the rotation R [rad]."""
    return math.acos(max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0))))


@dataclass(frozen=True)
class CodePose:
    """The pose from one set of corners, or why there is none."""

    cMh: np.ndarray | None  # (4, 4)
    reprojection_px: float  # RMS corner residual [px]
    reason: str  # "" when cMh is given


class CodeHandTracker:
    """Track the hand plate's code and estimate ``cMh`` (see the module docstring).

    ``track`` each frame; ``last`` is the newest observation (kept across :meth:`reset`).
    """

    def __init__(
        self,
        detect: Callable[[np.ndarray], np.ndarray | None],
        intrinsics: CameraIntrinsics | None = None,
        config: CodeTrackerConfig | None = None,
    ) -> None:
        self._detect = detect
        self.intrinsics = intrinsics or CameraIntrinsics()
        self.config = config or CodeTrackerConfig()
        self._object = self.config.layout.corners_h()  # (4, 3) [m]
        self.last: HandObservation | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the previous detection (the next frame searches the whole image)."""
        self._corners: np.ndarray | None = None  # (4, 2) [px] last corners
        self._cMh: np.ndarray | None = None

    @property
    def tracking(self) -> bool:
        """Whether the next frame starts from the previous detection."""
        return self._cMh is not None

    def track(
        self, image: np.ndarray, intrinsics: CameraIntrinsics | None = None, stamp: float = 0.0
    ) -> HandObservation:
        """Locate the code in one (H, W, 3) uint8 RGB frame exposed at ``stamp`` [s]."""
        cam = intrinsics or self.intrinsics
        grey, reason = check_image(image, cam)
        if grey is None:
            self.last = self._lost(reason, stamp)
            return self.last
        corners, mode = None, "search"
        if self._corners is not None:
            corners, mode = self._detect_near(grey, self._corners), "track"
        if corners is None:
            corners, mode = self._detect(grey), "search"
        if corners is None:
            self.last = self._lost("code not found", stamp)
            return self.last
        pose = self.estimate(corners, cam)
        if pose.cMh is None:
            self.last = self._lost(pose.reason, stamp, corners)
            return self.last
        self._corners, self._cMh = corners, pose.cMh
        self.last = HandObservation(
            status=TRACKING,
            reason="",
            cMh=pose.cMh,
            markers_found=4,
            marker_ids=(0, 1, 2, 3),
            centres_px=corners.copy(),
            reprojection_error_px=pose.reprojection_px,
            stamp=float(stamp),
            residual_rms_px=pose.reprojection_px,
            mode=mode,
        )
        return self.last

    def _detect_near(self, grey: np.ndarray, last: np.ndarray) -> np.ndarray | None:
        """The code detected in a window around its last corners (offset back), or None."""
        lo, hi = last.min(axis=0), last.max(axis=0)
        grow = self.config.roi_margin * (hi - lo) + 4.0  # [px]
        h, w = grey.shape
        x0, y0 = (int(max(0, v)) for v in np.floor(lo - grow))
        x1, y1 = int(min(w, math.ceil(hi[0] + grow[0]))), int(min(h, math.ceil(hi[1] + grow[1])))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        found = self._detect(np.ascontiguousarray(grey[y0:y1, x0:x1]))
        return None if found is None else found + np.array([x0, y0], dtype=float)

    def estimate(self, corners: np.ndarray, cam: CameraIntrinsics) -> CodePose:
        """Gated pose of the code from its (4, 2) image corners [px]."""
        cfg = self.config
        sides = np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1)
        if float(sides.min()) < cfg.min_side_px:
            return CodePose(None, math.nan, f"code too small ({sides.min():.1f} px side)")
        hyps = self._hypotheses(corners, cam.K)
        if not hyps:
            return CodePose(None, math.nan, "no pose from the corners")
        cMh, err = self._choose(hyps)
        if cMh is None:
            return CodePose(None, math.nan, "pose ambiguous (mirror hypothesis fits as well)")
        t = cMh[:3, 3]
        d = float(np.linalg.norm(t))
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(-cMh[:3, 2] @ t) / max(d, 1e-12)))))
        if tilt > cfg.max_tilt_deg:
            return CodePose(None, math.nan, f"code seen at a grazing angle ({tilt:.0f} deg)")
        if not cfg.distance_range[0] <= d <= cfg.distance_range[1]:
            return CodePose(None, math.nan, f"implausible distance {d:.2f} m")
        if not err <= cfg.max_reprojection_px:
            return CodePose(None, math.nan, f"reprojection error {err:.2f} px")
        return CodePose(cMh, err, "")

    def _hypotheses(self, corners: np.ndarray, K: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """IPPE's pose hypotheses, each refined (LM), as (cMh, RMS residual [px]), best first."""
        img = corners.reshape(4, 1, 2).astype(np.float64)
        obj = self._object.reshape(4, 1, 3)
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        out = []
        for rvec, tvec in zip(rvecs[:n], tvecs[:n], strict=True):
            r, t = cv2.solvePnPRefineLM(obj, img, K, None, rvec.copy(), tvec.copy())
            proj, _ = cv2.projectPoints(obj, r, t, K, None)
            err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - corners) ** 2, axis=1))))
            if float(t[2, 0]) > 0.0:
                out.append((make_pose(cv2.Rodrigues(r)[0], t.ravel()), err))
        return sorted(out, key=lambda h: h[1])

    def _choose(self, hyps: list[tuple[np.ndarray, float]]) -> tuple[np.ndarray | None, float]:
        """The hypothesis to report (see the module docstring), or (None, nan)."""
        cfg = self.config
        best, err = hyps[0]
        if len(hyps) == 1:
            return best, err
        other, err2 = hyps[1]
        apart = math.degrees(_rotation_angle(best[:3, :3].T @ other[:3, :3]))
        if apart <= cfg.ambiguity_deg or err2 >= cfg.min_ambiguity * max(err, 0.05):
            return best, err
        if self._cMh is None:
            return None, math.nan
        prev = self._cMh[:3, :3]
        near = min(hyps[:2], key=lambda h: _rotation_angle(prev.T @ h[0][:3, :3]))
        return near

    def _lost(
        self, reason: str, stamp: float, corners: np.ndarray | None = None
    ) -> HandObservation:
        self.reset()
        centres = np.full((4, 2), np.nan) if corners is None else corners.copy()
        return HandObservation(
            status=LOST,
            reason=reason,
            cMh=None,
            markers_found=0 if corners is None else 4,
            marker_ids=(),
            centres_px=centres,
            reprojection_error_px=math.nan,
            stamp=float(stamp),
        )


class QrHandTracker(CodeHandTracker):
    """:class:`CodeHandTracker` on ``cv2.QRCodeDetector`` (the thesis's QR alternative)."""

    def __init__(
        self, intrinsics: CameraIntrinsics | None = None, config: CodeTrackerConfig | None = None
    ) -> None:
        config = config or CodeTrackerConfig()
        detector = cv2.QRCodeDetector()
        super().__init__(lambda g: detect_qr(g, config.layout, detector), intrinsics, config)


class ArucoHandTracker(CodeHandTracker):
    """:class:`CodeHandTracker` on ``cv2.aruco.ArucoDetector`` (subpixel corners)."""

    def __init__(
        self, intrinsics: CameraIntrinsics | None = None, config: CodeTrackerConfig | None = None
    ) -> None:
        config = config or CodeTrackerConfig()
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        dictionary = cv2.aruco.getPredefinedDictionary(config.layout.aruco_dictionary)
        detector = cv2.aruco.ArucoDetector(dictionary, params)
        super().__init__(lambda g: detect_aruco(g, config.layout, detector), intrinsics, config)
