"""Render camera exposures ahead of their first read, on a thread of its own (issue #17).

A camera's image becomes available ``latency`` after its exposure (50-100 ms of sim time),
and the world renders it lazily, on the first read (:meth:`sim.world.World.available`). A
mission reads every frame of the camera its stage's tracker uses, and that read waits for
llvmpipe to rasterise the frame (~5-7 ms of a 320x240 colour frame on this project's 2-core
machine), while the second core idles. :class:`RenderAhead` renders an exposure of a camera
that is being read (a frame of it was read within the last :data:`HOT_WINDOW` exposures) as
soon as it is exposed, on a worker thread with a GL context, a copy of the model and an
``MjData`` of its own, while the physics steps on to the moment the image is due. MuJoCo's
calls release the GIL, so the two overlap.

The pixels are the ones the world renders itself (tests/sim/test_sim_render_ahead.py
compares them bit for bit, and seeds' ``ticks.jsonl`` do not change): the same function
draws both (:func:`sim.world.render_exposure`), from the snapshot the exposure recorded
(joints, mocap poses, its light level), on a model copy whose fields that change during a
run are set from the job: the lights' diffuse colours and the headlight (the world's light
level), the cameras' intrinsics (calibration faults) and the geoms' and materials' colours
(which callers may change to show or hide things); any other change to the world's model
after the worker's copy was made is not seen by it, nor is a change of those between an
exposure and its read (a frame rendered in place shows the model as it is when read). A
frame rendered ahead that nobody reads costs the worker's CPU only; an exposure of a camera
nobody reads is not rendered at all.
"""

from __future__ import annotations

import copy
import os
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # mujoco is imported where a worker is made (MUJOCO_GL must be set first)
    import mujoco

# a camera counts as read while a frame of it was read within this many exposures
HOT_WINDOW = 3
#: "0" turns render ahead off whatever the world's config says: the benchmarks' worker
#: processes run with it (pepper_task.bench.jobs), as they run with one BLAS thread, since
#: they share the cores with each other and a thread more only adds contention
RENDER_AHEAD_VAR = "PEPPER_TASK_RENDER_AHEAD"


def render_ahead_allowed() -> bool:
    """False when :data:`RENDER_AHEAD_VAR` is "0" in the environment."""
    return os.environ.get(RENDER_AHEAD_VAR, "1") != "0"


@dataclass(frozen=True)
class RenderJob:
    """What the worker needs to render one exposure exactly as the world would."""

    camera: str
    size: tuple[int, int, bool]  # (width, height, depth)
    stamp: float  # [s]
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    light_diffuse: np.ndarray  # the model's light colours at the exposure's light level
    headlight: tuple[np.ndarray, np.ndarray]  # (ambient, diffuse) likewise
    cam_intrinsic: np.ndarray  # the model's camera intrinsics now (calibration faults)
    geom_rgba: np.ndarray  # the model's colours now (a test may hide or show geoms)
    mat_rgba: np.ndarray


# draw(model, data, renderer, job): the image of the job (sim.world.render_exposure)
Draw = Callable[[Any, Any, Any, RenderJob], np.ndarray]


class RenderAhead:
    """One worker thread rendering :class:`RenderJob`s with ``draw(model, data, renderer,
    job)`` on its own copy of ``model``; ``make_renderer(model)`` makes its GL context (on
    the worker thread, which then owns it)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        draw: Draw,
        make_renderer: Callable[[mujoco.MjModel], object],
    ) -> None:
        import mujoco

        self._model = copy.deepcopy(model)
        self._data = mujoco.MjData(self._model)
        self._draw = draw
        self._make_renderer = make_renderer
        self._renderer: object | None = None
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()
        self.failed: BaseException | None = None  # the worker's first error: ahead off

    def _started(self) -> tuple[ThreadPoolExecutor, Future | None]:
        """The worker (made on first use, its GL context first: the frames queued behind
        it are rendered in place if read before the worker gets to them, see :meth:`take`)
        and, when just made, the future of that warm-up."""
        with self._lock:
            if self._pool is not None:
                return self._pool, None
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="render-ahead")
            return self._pool, self._pool.submit(self._warm_up)

    def start(self) -> None:
        """Start the worker and wait until its GL context is made. Making an
        ``MjrContext`` holds the GIL (~0.4 s on a 2-core machine), so the world does this
        where it makes its own renderer, on the first frame read, rather than let it
        stall the physics later (a robot's clock does not wait)."""
        _, warm = self._started()
        if warm is not None:
            try:
                warm.result()
            except Exception:  # recorded in self.failed: frames are rendered in place
                pass

    def submit(self, job: RenderJob) -> Future | None:
        """Start rendering ``job``; None when the worker failed before (render in place)."""
        if self.failed is not None:
            return None
        pool, _ = self._started()
        return pool.submit(self._render, job)

    def _warm_up(self) -> None:
        try:
            if self._renderer is None:
                self._renderer = self._make_renderer(self._model)
        except BaseException as exc:
            self.failed = exc
            raise

    @staticmethod
    def take(ahead: Future) -> np.ndarray | None:
        """The image of a render started with :meth:`submit`, or None to render it in place:
        a render the worker has not started is cancelled (waiting for it could take longer
        than rendering it), one it is drawing is waited for, a failed one is None."""
        if ahead.cancel():
            return None
        try:
            return ahead.result()
        except Exception:  # the worker failed: rendered in place instead
            return None

    def _render(self, job: RenderJob) -> np.ndarray:
        self._warm_up()  # made already unless the warm-up failed (then it fails again here)
        try:
            m = self._model
            m.light_diffuse[:] = job.light_diffuse
            m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:] = job.headlight
            m.cam_intrinsic[:] = job.cam_intrinsic
            m.geom_rgba[:] = job.geom_rgba
            m.mat_rgba[:] = job.mat_rgba
            return self._draw(m, self._data, self._renderer, job)
        except BaseException as exc:
            self.failed = exc
            raise

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()  # type: ignore[attr-defined]
            self._renderer = None

    def close(self) -> None:
        """Finish the jobs in flight, free the GL context on its thread, stop the worker
        (idempotent)."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.submit(self._close_renderer)
            pool.shutdown(wait=True)
