"""Pictures of a run: the bottom camera GIF with the trackers' overlays, and the third-person
mission video.

``camera.gif``: OpenCV draws on each kept frame the box's projected wireframe and its frame
axes (x red, y green, z blue, 3 cm) when the box tracker tracks, the hand plate's frame and
the roundel centres when the hand tracker tracks, and a caption. imageio writes the GIF.

``mission.mp4`` (:class:`MissionVideo`): MuJoCo's free camera following the robot
(:class:`sim.video_camera.FollowCamera`, every 0.2 s of sim time, played at 5 fps: real
time), captioned by OpenCV with the sim time, the stage and its task error. It is written
with imageio + imageio-ffmpeg rather than OpenCV's ``VideoWriter``: the pip wheel of
``opencv-python-headless`` encodes MP4 only as MPEG-4 part 2 (``mp4v``), which browsers and
GitHub do not play, while imageio-ffmpeg ships an ffmpeg with libx264 (H.264, yuv420p) on
every platform, needing no system ffmpeg. Frames are streamed to ffmpeg as the run goes (a
long run never holds its video in memory) into ``mission.partial.mp4``, which
:meth:`MissionVideo.finish` closes and renames after ``report.json`` is written.
"""

from __future__ import annotations

from collections.abc import Callable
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


def annotated_camera(frame: Any, trackers: Any, caption: str) -> np.ndarray:
    """The RGB of a bottom camera ``frame`` (:class:`core.robot.CameraFrame`) with what the
    trackers (``trackers.box.last``, ``trackers.hand.last``) reported on THIS image drawn:
    an older observation is not drawn."""
    box, hand = (
        obs if obs is not None and getattr(obs, "stamp", None) == frame.stamp else None
        for obs in (trackers.box.last, trackers.hand.last)
    )
    return annotate(frame.image, frame.intrinsics, box, hand, caption)


def caption(image: np.ndarray, lines: list[str]) -> np.ndarray:
    """A copy of ``image`` with ``lines`` of white text on a dark band across its top."""
    img = np.ascontiguousarray(image.copy())
    band = 8 + 16 * len(lines)
    img[:band] = (img[:band] * 0.35).astype(np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(img, line, (6, 17 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
    return img


VIDEO_NAME = "mission.mp4"
PARTIAL_NAME = "mission.partial.mp4"  # the video while the run lasts


class MissionVideo:
    """The third-person video of a run (module doc), a listener of
    :class:`pepper_task.recorder.Recorder`: ``(root, t, stage, errors)`` after each tick.

    A failure while rendering or encoding never stops the mission: the video stops there
    and :meth:`finish` reports the error.
    """

    def __init__(
        self, out: Path, camera: Any, error_text: Callable[[str, dict[str, float]], str]
    ) -> None:
        self.out = out
        self.camera = camera  # sim.video_camera.FollowCamera
        self.error_text = error_text  # (stage, errors) -> the stage's task error as text
        self.frames = 0
        self.error = ""
        self._writer: Any = None

    def _open(self) -> Any:
        import imageio.v2 as imageio

        return imageio.get_writer(
            self.out / PARTIAL_NAME,
            format="FFMPEG",
            fps=1.0 / self.camera.config.period,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=8,
            ffmpeg_log_level="error",
        )

    def __call__(self, root: Any, t: float, stage: str, errors: dict[str, float]) -> None:
        if self.error or not self.camera.due():
            return
        try:
            image = self.camera.frame()
            lines = [f"t = {t:5.1f} s   {stage}", self.error_text(stage, errors)]
            if self._writer is None:
                self._writer = self._open()
            self._writer.append_data(caption(image, [x for x in lines if x]))
            self.frames += 1
        except Exception as exc:  # a broken video must not stop the mission
            self.error = f"{type(exc).__name__}: {exc}"

    def finish(self) -> dict[str, Any]:
        """Close the video and name it ``mission.mp4``; what the report says about it."""
        try:
            if self._writer is not None:
                self._writer.close()
                (self.out / PARTIAL_NAME).replace(self.out / VIDEO_NAME)
        except Exception as exc:
            self.error = self.error or f"{type(exc).__name__}: {exc}"
        if self.error:
            return {"video_error": self.error, "video_frames": self.frames}
        period = self.camera.config.period
        return {"video": VIDEO_NAME, "video_frames": self.frames, "video_fps": 1.0 / period}
