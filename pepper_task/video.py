"""The bottom camera as an animated GIF, with the tracked box, markers and frames drawn.

OpenCV draws on each kept frame: the box's projected wireframe and its frame axes (x red,
y green, z blue, 3 cm) when the box tracker tracks, the hand plate's frame and the roundel
centres when the hand tracker tracks, and a caption. imageio writes the GIF.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from core.camera import CameraIntrinsics

BOX_HALF = (0.0225, 0.0225, 0.05)  # [m] the box's half sizes (the tracker's CAD model)


def _project(K: CameraIntrinsics, cM: np.ndarray, pts: np.ndarray) -> np.ndarray | None:
    p = pts @ cM[:3, :3].T + cM[:3, 3]
    if np.any(p[:, 2] <= 1e-3):
        return None
    return np.column_stack([K.px * p[:, 0] / p[:, 2] + K.u0, K.py * p[:, 1] / p[:, 2] + K.v0])


def _axes(img: np.ndarray, K: CameraIntrinsics, cM: np.ndarray, length: float) -> None:
    uv = _project(K, cM, np.array([[0, 0, 0], [length, 0, 0], [0, length, 0], [0, 0, length]]))
    if uv is None:
        return
    o = tuple(int(v) for v in uv[0])
    for i, colour in zip((1, 2, 3), ((255, 0, 0), (0, 255, 0), (0, 0, 255))):
        cv2.line(img, o, tuple(int(v) for v in uv[i]), colour, 1, cv2.LINE_AA)


def annotate(
    image: np.ndarray, K: CameraIntrinsics, box: Any, hand: Any, caption: str
) -> np.ndarray:
    """A copy of the RGB ``image`` with the observations drawn on it."""
    img = np.ascontiguousarray(image.copy())
    if box is not None and getattr(box, "status", "") == "tracking" and box.cMo is not None:
        hx, hy, hz = BOX_HALF
        corners = np.array(
            [[sx * hx, sy * hy, sz * hz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
        )
        uv = _project(K, box.cMo, corners)
        if uv is not None:
            for a, b in ((0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4),
                         (0, 4), (1, 5), (2, 6), (3, 7)):  # fmt: skip
                cv2.line(img, tuple(int(v) for v in uv[a]), tuple(int(v) for v in uv[b]),
                         (255, 255, 0), 1, cv2.LINE_AA)  # fmt: skip
        _axes(img, K, box.cMo, 0.03)
    if hand is not None and getattr(hand, "status", "") == "tracking" and hand.cMh is not None:
        _axes(img, K, hand.cMh, 0.03)
        centres = getattr(hand, "centres_px", None)
        if centres is not None:
            for u, v in np.asarray(centres, dtype=float).reshape(-1, 2):
                if np.isfinite(u) and np.isfinite(v):
                    cv2.circle(img, (int(u), int(v)), 3, (255, 0, 255), 1, cv2.LINE_AA)
    cv2.putText(img, caption, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
    return img


def write_gif(path: Path, frames: list[np.ndarray], fps: float = 8.0) -> None:
    """Write the frames as a looping GIF, ``1 / fps`` s per frame (imageio's GIF writer takes
    the frame duration in milliseconds)."""
    import imageio.v2 as imageio

    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    imageio.mimsave(path, frames, duration=1000.0 / fps, loop=0)
