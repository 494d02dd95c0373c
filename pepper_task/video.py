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
every platform, needing no system ffmpeg. The run hands each frame's state to a worker
process that renders and streams it to ffmpeg as the run goes (a long run never holds its
video in memory, and the rendering runs beside the mission, not in it) into
``mission.partial.mp4``, which :meth:`MissionVideo.finish` closes and renames after
``report.json`` is written.
"""

from __future__ import annotations

import multiprocessing
import pickle
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from core.camera import CameraIntrinsics
from pepper_task.outputs import as_output_worker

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
FINISH_TIMEOUT = 120.0  # [s] wall: the worker renders its backlog (~30 ms a frame) within it


#: x264's "veryfast" preset (default "medium"): seed 3's 185 frames re-encoded took 1.7-1.8 s
#: of ffmpeg CPU against 3.9-4.3 s, into a smaller file (469 KB against 490 KB at the same
#: default CRF 23): CPU the mission shares its 2 cores with (issue #17).
X264_PRESET = "veryfast"


def _open_writer(path: Path, fps: float) -> Any:
    import imageio.v2 as imageio

    return imageio.get_writer(
        path,
        format="FFMPEG",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=8,
        ffmpeg_log_level="error",
        ffmpeg_params=["-preset", X264_PRESET],
    )


def _video_worker(conn: Connection, model_bytes: bytes, path: str, fps: float) -> None:
    """The video's process: renders each ``(FreeShot, caption lines)`` it receives with a
    GL context and a copy of the model of its own, and streams the frames to ffmpeg; on
    ``None`` (or the run's end of the pipe closing) it closes the file and answers
    ``(frames, error)``."""
    as_output_worker()  # ^C is the run's; below the mission's priority
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()  # before mujoco is imported (by unpickling the model)
    frames, error, renderer, writer = 0, "", None, None
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the run is gone: close what there is
            break
        if msg is None:
            break
        if error:
            continue
        try:
            if renderer is None:
                from sim.world import ShotRenderer

                renderer = ShotRenderer(pickle.loads(model_bytes))
                writer = _open_writer(Path(path), fps)
            shot, lines = msg
            writer.append_data(caption(renderer.render(shot), lines))
            frames += 1
        except Exception as exc:  # reported by finish(), the run goes on
            error = f"{type(exc).__name__}: {exc}"
    try:
        if writer is not None:
            writer.close()
    except Exception as exc:
        error = error or f"{type(exc).__name__}: {exc}"
    if renderer is not None:
        renderer.close()
    try:
        conn.send((frames, error))
    except (BrokenPipeError, EOFError, OSError):
        pass


class MissionVideo:
    """The third-person video of a run (module doc), a listener of
    :class:`pepper_task.recorder.Recorder`: ``(root, t, stage, errors)`` after each tick.

    Off the mission's critical path: each due frame costs the run only a copy of the state
    (:meth:`sim.video_camera.FollowCamera.shot`); a process of its own renders it
    (:class:`sim.world.ShotRenderer`, the same pixels as rendering in the run) and encodes,
    on the machine's other core. A full pipe makes the run wait for the worker, so memory
    stays bounded. A failure while rendering or encoding never stops the mission: the video
    stops there and :meth:`finish` reports the error.
    """

    def __init__(
        self, out: Path, camera: Any, error_text: Callable[[str, dict[str, float]], str]
    ) -> None:
        self.out = out
        self.camera = camera  # sim.video_camera.FollowCamera
        self.error_text = error_text  # (stage, errors) -> the stage's task error as text
        self.frames = 0  # sent to the worker; finish() takes the worker's count
        self.error = ""
        self._conn: Connection | None = None
        self._worker: Any = None
        self._starter: threading.Thread | None = None
        self._pending: list[tuple[Any, list[str]]] = []  # frames awaiting the worker's start

    def _begin(self) -> None:
        """Spawn the worker from a thread: the spawn blocks while the new process imports
        (~0.9 s), and the mission goes on meanwhile (issue #17); frames wait in
        ``_pending`` until it has started."""
        model = pickle.dumps(self.camera.world.model)  # here, between two steps of the world
        self._starter = threading.Thread(
            target=self._start, args=(model,), name="pepper-task-video-start", daemon=True
        )
        self._starter.start()

    def _start(self, model: bytes) -> None:
        try:
            ctx = multiprocessing.get_context("spawn")  # no fork of a process holding GL
            parent, child = ctx.Pipe()
            fps = 1.0 / self.camera.config.period
            worker = ctx.Process(
                target=_video_worker,
                args=(child, model, str(self.out / PARTIAL_NAME), fps),
                name="pepper-task-video",
                daemon=True,
            )
            worker.start()
            child.close()
            self._worker, self._conn = worker, parent
        except Exception as exc:
            self.error = self.error or f"video worker not started: {type(exc).__name__}: {exc}"

    def _flush(self, wait: bool) -> None:
        """Hand the pending frames to the worker once it has started (``wait``: until it
        has)."""
        starter = self._starter
        if starter is None:
            return
        if starter.is_alive():
            if not wait:
                return
            starter.join()
        pending, self._pending = self._pending, []
        if self._conn is None:  # not started: the error says why
            return
        for msg in pending:
            self._conn.send(msg)
            self.frames += 1

    def __call__(self, root: Any, t: float, stage: str, errors: dict[str, float]) -> None:
        if self.error or not self.camera.due():
            return
        try:
            shot = self.camera.shot()
            lines = [f"t = {t:5.1f} s   {stage}", self.error_text(stage, errors)]
            if self._starter is None:
                self._begin()
            self._pending.append((shot, [x for x in lines if x]))
            self._flush(wait=False)
        except Exception as exc:  # a broken video must not stop the mission
            self.error = f"{type(exc).__name__}: {exc}"

    def _collect(self) -> None:
        """End the worker: its frame count and error, the process joined."""
        try:
            self._flush(wait=True)
        except (BrokenPipeError, EOFError, OSError) as exc:
            self.error = self.error or f"video worker lost: {type(exc).__name__}: {exc}"
        conn, worker = self._conn, self._worker
        self._conn = self._worker = None
        if conn is None:
            return
        try:
            conn.send(None)
            if not conn.poll(FINISH_TIMEOUT):
                raise TimeoutError(f"the video worker did not finish in {FINISH_TIMEOUT:.0f} s")
            frames, error = conn.recv()
            self.frames = frames
            self.error = self.error or error
        except (BrokenPipeError, EOFError, OSError, TimeoutError) as exc:
            self.error = self.error or f"video worker lost: {type(exc).__name__}: {exc}"
        finally:
            conn.close()
            worker.join(timeout=5.0)
            if worker.is_alive():
                worker.kill()
                worker.join()

    def finish(self) -> dict[str, Any]:
        """Close the video and name it ``mission.mp4``; what the report says about it."""
        self._collect()
        try:  # a video cut short by an error keeps its partial name
            if not self.error and (self.out / PARTIAL_NAME).exists():
                (self.out / PARTIAL_NAME).replace(self.out / VIDEO_NAME)
        except Exception as exc:
            self.error = self.error or f"{type(exc).__name__}: {exc}"
        if self.error:
            return {"video_error": self.error, "video_frames": self.frames}
        period = self.camera.config.period
        return {"video": VIDEO_NAME, "video_frames": self.frames, "video_fps": 1.0 / period}
