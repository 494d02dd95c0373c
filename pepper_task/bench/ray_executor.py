"""The benchmarks' jobs as Ray tasks (``pepper-task bench ... --executor ray``, issue #17).

:func:`run_on_ray` is the Ray half of :func:`pepper_task.bench.jobs.run_jobs`: the same
jobs, the same results in the same order, the same crash records; only where the work runs
changes. Ray is an optional extra (``pip install -e '.[ray]'``): it is imported only here,
and only when asked for, so everything else runs without it.

* One task per job, ``num_cpus=1``, at most ``n_jobs`` in flight; results are collected
  with ``ray.wait`` as they complete (the progress bar and ``trials.partial.jsonl`` of
  ``bench mission`` advance as with the process pool).
* ``max_calls=1``: every task runs in a fresh worker process that exits after it, as the
  pool starts one fresh process per job, so no state survives from one trial to the next.
* A worker lost mid-task (``os._exit``, a signal, the OOM killer, a node that died) is
  re-run by Ray up to ``max_retries`` times; if it is still lost the job is reported to
  ``finish`` as an error (``worker lost on Ray (WorkerCrashedError) after 2 retries: ...``),
  which ``run_jobs`` turns into the job's crash record. An exception raised by the job
  itself is not retried (it would raise again): it is the same ``"TypeName: message"`` the
  pool reports.
* The workers get the pool's environment through ``runtime_env`` ``env_vars``
  (BLAS/OpenMP pinned to one thread, the driver's ``MUJOCO_GL``).
* Without an address a local Ray is started for the campaign (``address="local"``, never
  one found on the machine): headless, no dashboard, ``num_cpus=n_jobs``, warnings only,
  workers' output not forwarded; it is shut down at the end, on errors and on Ctrl-C (the
  tasks still running are cancelled first). With an address the driver connects to that
  cluster, and disconnects at the end.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from core.errors import ConfigError

INSTALL_HINT = "pip install -e '.[ray]'"

#: [bytes] object store of a local Ray: results are small records (Ray's minimum is 75 MiB)
LOCAL_OBJECT_STORE_BYTES = 100 * 1024 * 1024


@dataclass(frozen=True)
class RaySettings:
    """Where and how :func:`run_on_ray` runs the tasks."""

    address: str | None = None  # a running cluster, "HEAD:6379"; None: a local Ray
    max_retries: int = 2  # re-runs of a task whose worker was lost
    env: Mapping[str, str] = field(default_factory=dict)  # the workers' environment variables

    def __post_init__(self) -> None:
        if self.max_retries < 0:
            raise ConfigError(f"Ray max_retries must be >= 0, got {self.max_retries}")


def import_ray() -> ModuleType:
    """The ``ray`` module, or one clear :class:`ConfigError` line when it is not installed."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            f"--executor ray needs Ray, which is not installed: {INSTALL_HINT}"
        ) from None
    return ray


def _host_port(address: str) -> tuple[str, int]:
    """(host, port) of ``HOST:PORT`` or ``ray://HOST:PORT``. Ray's ``auto`` is refused: it
    follows ``/tmp/ray/ray_current_cluster`` even to a cluster long stopped, and then waits
    for it for minutes."""
    bare = address.removeprefix("ray://")
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--ray-address: expected HOST:PORT, got {address!r}")
    return host.strip("[]"), int(port)


def check_address(address: str) -> None:
    """One clear line for an address that is malformed or where nothing listens (Ray itself
    would retry for minutes, logging every few seconds)."""
    target = _host_port(address)
    try:
        with socket.create_connection(target, timeout=5.0):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"--ray-address {address}: no Ray head answers ({reason})") from None


@contextlib.contextmanager
def ray_session(ray: ModuleType, address: str | None, n_cpus: int) -> Iterator[None]:
    """Ray initialised for the block: connected to ``address``, or a local Ray of ``n_cpus``
    CPUs started for it; shut down (disconnected) afterwards, whatever happens. A Ray this
    process already initialised is used as it is, and left running."""
    if ray.is_initialized():
        yield
        return
    quiet: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main_thread else None
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # nothing sent home
    try:
        if address is None:
            ray.init(
                address="local",
                num_cpus=n_cpus,
                include_dashboard=False,
                object_store_memory=LOCAL_OBJECT_STORE_BYTES,
                **quiet,
            )
        else:
            check_address(address)
            ray.init(address=address, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        with contextlib.suppress(Exception):  # whatever the failed start left running
            ray.shutdown()
        where = "a local Ray" if address is None else f"Ray at {address}"
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ConfigError(f"cannot start or reach {where}: {first}") from None
    finally:
        if previous is not None:  # ray.init installs its own SIGTERM handler (sys.exit)
            signal.signal(signal.SIGTERM, previous)
    try:
        yield
    finally:
        ray.shutdown()


def _ray_child(fn: Callable[[Any], Any], job: Any) -> tuple[str, Any]:
    """Body of one Ray task: ``("ok", fn(job))`` or ``("error", "TypeName: message")``, as
    the pool's spawned child reports. Ctrl-C is the driver's to handle: it cancels the task."""
    with contextlib.suppress(ValueError):  # ValueError: not the worker's main thread
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return "ok", fn(job)
    except BaseException as exc:  # reported to the driver, which decides
        return "error", f"{type(exc).__name__}: {exc}"


def lost_message(exc: BaseException, max_retries: int) -> str:
    """What a job whose worker Ray could not keep alive is reported as."""
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    tries = f"after {max_retries} retries" if max_retries else "not retried"
    return f"worker lost on Ray ({type(exc).__name__}) {tries}: {first[:200]}".rstrip(": ")


def run_on_ray(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    n_jobs: int,
    finish: Callable[[int, str, Any], None],
    settings: RaySettings,
) -> None:
    """Run ``fn(job)`` for every job as a Ray task, at most ``n_jobs`` in flight, submitted
    in job order; ``finish(index, "ok" | "error", result | message)`` is called for each in
    completion order. ``fn`` and the jobs must be importable by the workers (module-level
    functions of an installed package)."""
    ray = import_ray()
    with ray_session(ray, settings.address, n_jobs):
        task = ray.remote(
            num_cpus=1,
            max_calls=1,  # a fresh worker process per task, as the pool's spawn
            max_retries=settings.max_retries,
            retry_exceptions=False,  # _ray_child returns the job's own errors
            runtime_env={"env_vars": dict(settings.env)},
        )(_ray_child)
        pending = list(range(len(jobs)))[::-1]  # popped from the end: job 0 first
        running: dict[Any, int] = {}  # ObjectRef -> job index
        try:
            while pending or running:
                while pending and len(running) < n_jobs:
                    i = pending.pop()
                    running[task.remote(fn, jobs[i])] = i
                # a timeout, so that Ctrl-C and SIGTERM are handled between waits
                ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                for ref in ready:
                    i = running.pop(ref)
                    try:
                        status, value = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        status, value = "error", lost_message(exc, settings.max_retries)
                    finish(i, status, value)
        finally:
            for ref in running:  # interrupted or failed: nothing left running
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
