"""Where a command writes: checked before any work, never mixed with an earlier run, never lost.

* :func:`prepare_out_dir` (``run``, ``tree``, ``sim-check``): the output folder must be
  writable (checked by writing a probe file, which also holds for root, whom permission bits
  do not stop) and empty. ``--overwrite`` clears a folder that an earlier pepper-task command
  wrote (it holds :data:`MARKER`) before the new run starts; a non-empty folder without the
  marker is never cleared. Either way one run's files never sit beside another's.
* :func:`check_writable` (benchmarks, before they start): the file's or folder's place can be
  written.
* :func:`write_result` (benchmarks, after the work): write the results; if that fails, save
  them in a temporary file and fail naming it, so computed results are never lost.
* :func:`as_output_worker` (the video's and the plots' processes of ``run``): they draw at a
  lower priority than the mission.

Every refusal is a :class:`~core.errors.ConfigError` (one line, exit 2); a failure after the
work is an :class:`~pepper_task.errors.AppError` (exit 1).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from core.errors import ConfigError
from pepper_task.errors import AppError

#: the file that marks a folder as written by pepper-task (so ``--overwrite`` may clear it)
MARKER = ".pepper-task"

#: niceness added to the processes that write a run's pictures (:func:`as_output_worker`)
OUTPUT_WORKER_NICENESS = 10


def as_output_worker() -> None:
    """Make the calling process one of a run's output workers (the video's, the plots'):
    Ctrl-C is the run's to handle (it ends them), and the process, with the encoder it
    starts, runs :data:`OUTPUT_WORKER_NICENESS` steps below the mission. The mission's
    main thread, and the render-ahead thread whose frames it waits for, then get the cores
    first; a picture only has to be ready when the run ends. What the run computes does
    not depend on it (issue #17)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(OUTPUT_WORKER_NICENESS)
    except OSError:  # not allowed here: the pictures are drawn all the same
        pass


def _probe(folder: Path) -> None:
    """ConfigError unless a file can be created in the existing ``folder``."""
    try:
        fd, name = tempfile.mkstemp(prefix=".probe-", dir=folder)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise ConfigError(f"--out {folder}: not writable ({exc.strerror or exc})") from None


def _make_dir(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {folder}: cannot create it ({exc.strerror or exc})") from None


def prepare_out_dir(out: Path, overwrite: bool = False) -> Path:
    """Make ``out`` an empty, writable folder marked as pepper-task's (see the module doc)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    _make_dir(out)
    _probe(out)
    entries = [p for p in out.iterdir() if p.name != MARKER]
    if entries and not overwrite:
        raise ConfigError(
            f"--out {out}: holds {len(entries)} files of an earlier run; "
            "pass --overwrite to replace them, or choose another folder"
        )
    if entries:
        if not (out / MARKER).exists():
            raise ConfigError(
                f"--out {out}: not written by pepper-task (no {MARKER}); not cleared, "
                "choose another folder"
            )
        for entry in entries:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    (out / MARKER).write_text("written by pepper-task; --overwrite may clear this folder\n")
    return out


def check_writable(path: Path, kind: str = "file") -> None:
    """ConfigError unless ``path`` (a ``"file"`` to be written, or a ``"dir"``) can be written."""
    if kind == "dir":
        if path.exists() and not path.is_dir():
            raise ConfigError(f"--out {path}: exists and is not a folder")
        _make_dir(path)
        _probe(path)
        return
    if path.is_dir():
        raise ConfigError(f"--out {path}: is a folder, expected a file name")
    _make_dir(path.parent)
    _probe(path.parent)
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"--out {path}: not writable")


def write_result(path: Path, text: str) -> Path:
    """Write ``text`` to ``path``; if that fails, to a temporary file, then raise AppError."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        return path
    except OSError as exc:
        why = exc.strerror or str(exc)
    fd, name = tempfile.mkstemp(prefix="pepper-task-results-", suffix=path.suffix or ".json")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    raise AppError(f"could not write {path} ({why}); the results are saved in {name}")
