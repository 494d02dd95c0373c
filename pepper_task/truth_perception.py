"""TEST MODE ONLY (``pepper-task run --perception truth``): trackers that read the simulator.

These stand in for the real trackers while developing the tree and the motions; they are
never the default and never used by the tests of the real pipeline. Each returns what the
real tracker would (same attributes), computed from :class:`sim.ground_truth.GroundTruth`,
with a visibility test (the frame's origin must project inside the image, in front).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.camera import CameraIntrinsics
from core.frames import inv
from sim.ground_truth import GroundTruth


@dataclass(frozen=True)
class TruthBoxObservation:
    """Box observation from the simulator (test mode)."""

    status: str
    cMo: np.ndarray | None
    quality: float
    reason: str
    stamp: float


@dataclass(frozen=True)
class TruthHandObservation:
    """Hand observation from the simulator (test mode)."""

    status: str
    cMh: np.ndarray | None
    reason: str
    markers_found: int
    reprojection_error_px: float
    stamp: float
    centres_px: np.ndarray | None = None


def _in_view(cM: np.ndarray, K: CameraIntrinsics, margin: float = 5.0) -> bool:
    x, y, z = cM[:3, 3]
    if z <= 0.05:
        return False
    u, v = K.px * x / z + K.u0, K.py * y / z + K.v0
    return margin <= u <= K.width - margin and margin <= v <= K.height - margin


class TruthBoxTracker:
    """``track`` returning the true cMo when the box is in view (test mode); keeps ``last``.

    ``camera``: the frame letter of :class:`sim.ground_truth.GroundTruth` whose images are
    processed, ``"c"`` (CameraBottom, the default) or ``"c_top"`` (CameraTop).
    """

    def __init__(self, truth: GroundTruth, camera: str = "c") -> None:
        self.truth = truth
        self.camera = camera
        self.last: TruthBoxObservation | None = None

    def track(
        self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float
    ) -> TruthBoxObservation:
        """The true box pose in the camera."""
        cMo = self.truth.relative(self.camera, "o")
        if not _in_view(cMo, intrinsics):
            self.last = TruthBoxObservation(
                "not_in_view", None, 0.0, "box outside the image", stamp
            )
        else:
            self.last = TruthBoxObservation("tracking", cMo, 1.0, "", stamp)
        return self.last

    def reset(self) -> None:
        """Nothing to forget."""


class TruthHandTracker:
    """``track`` returning the true cMh when the plate is in view and faces the camera;
    keeps ``last``."""

    def __init__(self, truth: GroundTruth) -> None:
        self.truth = truth
        self.last: TruthHandObservation | None = None

    def track(
        self, image: np.ndarray, intrinsics: CameraIntrinsics, stamp: float
    ) -> TruthHandObservation:
        """The true hand-plate pose in the bottom camera."""
        cMh = self.truth.cMh
        facing = float(cMh[:3, 2] @ (-cMh[:3, 3] / np.linalg.norm(cMh[:3, 3]))) > 0.2
        if not (_in_view(cMh, intrinsics) and facing):
            self.last = TruthHandObservation(
                "lost", None, "hand out of view", 0, float("nan"), stamp
            )
        else:
            self.last = TruthHandObservation("tracking", cMh, "", 4, 0.0, stamp)
        return self.last

    def reset(self) -> None:
        """Nothing to forget."""


def truth_cMp(truth: GroundTruth) -> np.ndarray:
    """The person in the bottom camera (for the truth person source)."""
    return inv(truth.wMc) @ truth.wM("p")
