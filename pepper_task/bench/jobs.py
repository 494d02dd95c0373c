"""The benchmarks' shared machinery: one job runner and one set of summary statistics.

* :func:`run_jobs` -- ``[fn(j) for j in jobs]`` in job order, each job in a fresh process of
  its own (at most ``n_jobs`` at a time, BLAS/OpenMP pinned to one thread per process;
  forked from a server that has imported :data:`PRELOAD` and run nothing else, where the
  platform has one, else spawned), or here one after the other, or as Ray tasks (:class:`Executor`,
  :mod:`pepper_task.bench.ray_executor`); a crashed job becomes a record or one clear error.
  ``pepper-task bench mission``, ``bench servo`` and ``bench person`` run their trials with it.
* :func:`add_executor_arguments`, :func:`executor_from_args` -- their ``--executor pool|ray``
  and ``--ray-address`` options.
* :func:`finite`, :func:`median` -- the statistics the summaries report: medians over the
  finite numbers of a list (None, NaN, inf and non-numbers are skipped).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from core.errors import ConfigError
from pepper_task.errors import AppError
from sim.render_ahead import RENDER_AHEAD_VAR

J = TypeVar("J")
R = TypeVar("R")


# --------------------------------------------------------------------------------------------
# summary statistics
# --------------------------------------------------------------------------------------------


def finite(values: Iterable[Any]) -> list[float]:
    """The values that are finite numbers (None, NaN, inf and non-numbers dropped)."""
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if math.isfinite(v):
            out.append(float(v))
    return out


def median(values: Iterable[Any], empty: float | None = None) -> float | None:
    """Median of the finite values; ``empty`` (None unless given) when there are none."""
    v = finite(values)
    return float(np.median(v)) if v else empty


# --------------------------------------------------------------------------------------------
# the job runner
# --------------------------------------------------------------------------------------------


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def _worker_defaults(concurrent: int) -> dict[str, str]:
    """What a worker's environment defaults to when ``concurrent`` jobs run at once: one
    BLAS/OpenMP thread, and with more than one job at a time no render-ahead thread either
    (sim.render_ahead: the workers share the cores; bench mission --jobs 2, 6 trials twice:
    per-trial real-time factor 1.84 / 1.99 with it against 2.20 / 2.18 without, the trials
    field for field the same)."""
    out = dict.fromkeys(_THREAD_VARS, "1")
    if concurrent > 1:
        out[RENDER_AHEAD_VAR] = "0"
    return out


#: Headless rendering as chosen here (pepper_task.gl): the workers render the same way.
_GL_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM")

#: What the pool's fork server imports, once (issue #17): each job's process is forked from
#: it with these loaded rather than importing them afresh, ~1.3 s of CPU a trial (90 in a
#: campaign). Only imports run there, so a job still starts from a fresh process's state.
PRELOAD = (
    "numpy",
    "cv2",
    "mujoco",
    "pinocchio",
    "py_trees",
    "pepper_task.run_cmd",
    "pepper_task.mission",
    "pepper_task.bench.mission",
)

#: Where :func:`run_jobs` can run the jobs.
EXECUTORS: tuple[str, ...] = ("pool", "ray")


@dataclass(frozen=True)
class Executor:
    """Where :func:`run_jobs` runs the jobs: ``pool`` (spawned processes on this machine) or
    ``ray`` (Ray tasks: on a local Ray started for the run, or on the cluster at ``address``;
    a task whose worker is lost is re-run up to ``max_retries`` times)."""

    kind: str = "pool"
    address: str | None = None  # Ray only: "HEAD:6379"; None: a local Ray
    max_retries: int = 2  # Ray only

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise ConfigError(
                f"--executor must be one of {', '.join(EXECUTORS)}, got {self.kind!r}"
            )
        if self.address is not None and self.kind != "ray":
            raise ConfigError("--ray-address needs --executor ray")
        if self.max_retries < 0:
            raise ConfigError(f"max_retries must be >= 0, got {self.max_retries}")


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--jobs``, ``--executor pool|ray`` and ``--ray-address``, as every campaign bench
    offers them."""
    parser.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="worker processes (default 2); with --executor ray: trials in flight, and the "
        "CPUs of the local Ray",
    )
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="pool",
        help="where the trials run: spawned processes here (pool, default) or Ray tasks "
        "(ray: needs pip install -e '.[ray]')",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="with --executor ray: a running Ray cluster (HEAD:6379); "
        "default: a local Ray started for the run with --jobs CPUs",
    )


def executor_from_args(args: argparse.Namespace) -> Executor:
    """The :class:`Executor` of the options, checked before anything runs: ``--ray-address``
    without ``--executor ray``, Ray not installed, or no Ray at the address is one
    :class:`ConfigError` line (exit 2)."""
    executor = Executor(getattr(args, "executor", "pool"), getattr(args, "ray_address", None))
    if executor.kind == "ray":
        from pepper_task.bench import ray_executor

        ray_executor.import_ray()
        if executor.address is not None:
            ray_executor.check_address(executor.address)
    return executor


def worker_environment(concurrent: int) -> dict[str, str]:
    """The environment variables a worker process runs with on top of its own, when
    ``concurrent`` jobs run at once: :func:`_worker_defaults` (unless set here) and this
    process's headless-GL choice."""
    env = {k: os.environ.get(k, v) for k, v in _worker_defaults(concurrent).items()}
    env.update({k: os.environ[k] for k in _GL_VARS if os.environ.get(k)})
    return env


@contextlib.contextmanager
def _single_threaded_children(concurrent: int) -> Iterator[None]:
    """Children spawned inside inherit :func:`_worker_defaults` of ``concurrent`` jobs at
    once (restored afterwards)."""
    defaults = _worker_defaults(concurrent)
    saved = {k: os.environ.get(k) for k in defaults}
    for k, v in defaults.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _child(fn: Callable[[J], R], job: J, conn: Any, env: dict[str, str]) -> None:
    """Body of one worker: run ``fn(job)`` and send ``("ok", result)`` or ``("error",
    message)`` back. ``env``: the parent's environment when it started the job (a forked
    worker has its server's, from the server's start). Ctrl-C is the parent's to handle: it
    ends the children."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if env != os.environ:
        os.environ.clear()
        os.environ.update(env)
    try:
        result = fn(job)
        message: tuple[str, Any] = ("ok", result)
    except BaseException as exc:  # reported to the parent, which decides
        message = ("error", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(message)
    finally:
        conn.close()


def run_jobs(
    fn: Callable[[J], R],
    jobs: Sequence[J],
    n_jobs: int,
    desc: str = "trials",
    isolate: bool = True,
    on_result: Callable[[R, Any], None] | None = None,
    progress: bool = True,
    on_crash: Callable[[J, str], R] | None = None,
    interruptible: bool = False,
    executor: Executor | str = "pool",
) -> list[R]:
    """``[fn(j) for j in jobs]``, computed by ``n_jobs`` processes, in the order of ``jobs``.

    ``isolate``: every job in its own freshly spawned process, at most ``n_jobs`` at a time,
    so no state survives from one job to the next and a result cannot depend on which
    worker ran it; otherwise the jobs run here, one after the other. ``fn`` must be a
    module-level function (it is pickled by name). A job whose process raises or dies
    (signal, ``os._exit``) becomes ``on_crash(job, message)``, or a
    :class:`~core.errors.PepperTaskError` without ``on_crash``. ``on_result(result,
    bar)`` is called as each job finishes (in completion order) with the tqdm bar.
    ``interruptible``: on Ctrl-C (KeyboardInterrupt) the running jobs are ended and the
    list is returned with None for the unfinished jobs, instead of raising.

    ``executor`` ``"ray"`` (or an :class:`Executor`): every job is a Ray task in a fresh
    worker process (``isolate`` does not apply), at most ``n_jobs`` in flight, with the
    environment the pool's processes get; a local Ray of ``n_jobs`` CPUs is started for
    the call unless ``executor.address`` names a cluster. A task whose worker is lost is
    re-run ``executor.max_retries`` times before it counts as a crashed job.
    """
    from tqdm import tqdm

    if n_jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {n_jobs}")
    if isinstance(executor, str):
        executor = Executor(executor)
    results: list[Any] = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress, file=sys.stderr, smoothing=0)

    def finish(i: int, status: str, value: Any) -> None:
        if status != "ok":
            if on_crash is None:
                raise AppError(f"{desc}: job {i} failed: {value}")
            value = on_crash(jobs[i], str(value))
        results[i] = value
        if on_result is not None:
            on_result(value, bar)
        bar.update()

    try:
        if not isolate and executor.kind == "pool":
            for i, job in enumerate(jobs):
                try:
                    out: tuple[str, Any] = ("ok", fn(job))
                except Exception as exc:
                    out = ("error", f"{type(exc).__name__}: {exc}")
                finish(i, *out)
        elif executor.kind == "ray":
            from pepper_task.bench import ray_executor

            settings = ray_executor.RaySettings(
                executor.address,
                executor.max_retries,
                worker_environment(min(n_jobs, len(jobs))),
            )
            ray_executor.run_on_ray(fn, jobs, n_jobs, finish, settings)
        else:
            _run_isolated(fn, jobs, n_jobs, finish)
    except KeyboardInterrupt:
        if not interruptible:
            raise
    finally:
        bar.close()
    return results


def _pool_context() -> Any:
    """The pool's multiprocessing context: a fork server preloading :data:`PRELOAD` (no fork
    of a process that holds GL or threads: the server is a fresh interpreter that only
    imports), or "spawn" where there is none. The headless GL choice is made here first, as
    the server's mujoco reads it when imported."""
    import multiprocessing as mp

    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(PRELOAD))
    return ctx


def _run_isolated(
    fn: Callable[[J], R],
    jobs: Sequence[J],
    n_jobs: int,
    finish: Callable[[int, str, Any], None],
) -> None:
    """At most ``n_jobs`` processes, one job each, results through pipes."""
    from multiprocessing.connection import wait

    ctx = _pool_context()
    pending = list(range(len(jobs)))[::-1]  # popped from the end: job 0 first
    running: dict[Any, tuple[int, Any]] = {}  # receiving connection -> (job index, process)
    try:
        with _single_threaded_children(min(n_jobs, len(jobs))):
            while pending or running:
                while pending and len(running) < n_jobs:
                    i = pending.pop()
                    recv, send = ctx.Pipe(duplex=False)
                    args = (fn, jobs[i], send, dict(os.environ))
                    proc = ctx.Process(target=_child, args=args, daemon=True)
                    proc.start()
                    send.close()  # the child holds the only writer: EOF when it dies
                    running[recv] = (i, proc)
                for conn in wait(list(running)):
                    i, proc = running.pop(conn)  # type: ignore[index]
                    try:
                        status, value = conn.recv()  # type: ignore[union-attr]
                    except EOFError:
                        proc.join()
                        status, value = "error", f"worker died (exit code {proc.exitcode})"
                    conn.close()  # type: ignore[union-attr]
                    proc.join()
                    finish(i, status, value)
    finally:
        for conn, (_i, proc) in running.items():
            proc.terminate()
            proc.join()
            conn.close()
