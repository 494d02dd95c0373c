"""Plots of a mission run (thesis figures 7.8-7.17): task errors and velocities per stage.

Matplotlib's Agg canvas (headless), without pyplot. One figure per servo stage that ran: the
translation error ``|t|`` [mm] and rotation error ``theta`` [deg] of the task over sim time,
the measured arm joint velocities [rad/s] and the measured base twist [m/s, rad/s].

The margins are fixed (:data:`MARGINS`) rather than found by ``tight_layout``, which draws
every figure once more to measure its labels: that was a third of the plots' time (issue
#17, about 0.4 s of a run's CPU). ``pepper-task run`` draws them in a :class:`PlotWorker`
process started with the run, so that importing matplotlib overlaps the mission.
"""

from __future__ import annotations

import math
import multiprocessing
import signal
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from trees.stages import STAGES

ARM = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw")
# stage label -> (series prefix of its task error, title)
SERVO_STAGES = {
    "base_servo": ("base", "Stage 2: base PBVS"),
    "hand_servo": ("hand", "Stage 4: hand PBVS"),
    "deliver": ("follow", "Stage 6: follow the person"),
}
# subplot margins (figure fractions) that fit the labels at these sizes: 8 x 8 in servo
# figures (a y label on both sides of the top axes), the 8 x 3 in mission figure
MARGINS = {"left": 0.1, "right": 0.9, "top": 0.96, "bottom": 0.07, "hspace": 0.18}
MISSION_MARGINS = {"left": 0.17, "right": 0.97, "top": 0.9, "bottom": 0.17}
DPI = 80


DRAW_TIMEOUT = 120.0  # [s] for the plot worker to draw a run's figures


@dataclass(frozen=True)
class PlotData:
    """What the plots read of a :class:`pepper_task.recorder.Recorder` (picklable)."""

    series: dict[str, list[float]]  # "t" [s] and the task errors per tick
    series_stage: list[str]  # the stage per tick
    qdot: list[np.ndarray]  # measured joint velocities per tick [rad/s]
    vbase: list[np.ndarray]  # measured base twist per tick [m/s, m/s, rad/s]
    joint_names: list[str]  # of the qdot columns

    @classmethod
    def of(cls, recorder: Any) -> PlotData:
        return cls(
            {k: list(v) for k, v in recorder.series.items()},
            list(recorder.series_stage),
            list(recorder.qdot),
            list(recorder.vbase),
            list(recorder.robot.joint_names()),
        )


def _plot_worker(conn: Connection) -> None:
    """The plot process: matplotlib imported while the mission runs, then one request
    ``(out, PlotData)`` answered with ``("ok", written)`` or ``("error", message)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run ends itself on Ctrl-C
    import matplotlib.backends.backend_agg
    import matplotlib.figure  # noqa: F401

    try:
        msg = conn.recv()
    except (EOFError, OSError):
        return
    if msg is None:
        return
    out, data = msg
    try:
        reply: tuple[str, Any] = ("ok", write_plots(Path(out), data))
    except Exception as exc:
        reply = ("error", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(reply)
    except (BrokenPipeError, EOFError, OSError):
        pass


class PlotWorker:
    """The run's plots drawn by a process of its own, spawned when the run starts: importing
    matplotlib (~1.5 s of CPU) then overlaps the mission on the machine's other core, and
    only the drawing is left at the end (issue #17). :meth:`draw` falls back to drawing
    here when the worker cannot (it died, or never started)."""

    def __init__(self) -> None:
        self._conn: Connection | None = None
        self._proc: Any = None
        self._request: tuple[Path, PlotData] | None = None  # submitted, not yet collected
        try:
            ctx = multiprocessing.get_context("spawn")  # no fork of a process holding GL
            parent, child = ctx.Pipe()
            self._proc = ctx.Process(
                target=_plot_worker, args=(child,), name="pepper-task-plots", daemon=True
            )
            self._proc.start()
            child.close()
            self._conn = parent
        except Exception:  # no worker: draw() draws in this process
            self._conn = self._proc = None

    def submit(self, out: Path, data: PlotData) -> None:
        """Hand the plots of ``out`` to the worker, which draws them while this process
        goes on (the run closes its video meanwhile); :meth:`result` collects them."""
        self._request = (out, data)
        conn = self._conn
        if conn is not None:
            try:
                conn.send((str(out), data))
            except (BrokenPipeError, EOFError, OSError):
                self.close()  # the worker is gone: result() draws here

    def result(self) -> list[str]:
        """The file names of the submitted plots (:func:`write_plots`), drawn by the worker,
        or here when it cannot (it died, or never started)."""
        if self._request is None:
            raise RuntimeError("PlotWorker.result() before submit()")
        (out, data), self._request = self._request, None
        conn = self._conn
        if conn is not None:
            try:
                if conn.poll(DRAW_TIMEOUT):
                    status, value = conn.recv()
                    if status == "ok":
                        return value
                    raise RuntimeError(value)
            except (BrokenPipeError, EOFError, OSError):
                pass  # the worker is gone: draw here
            finally:
                self.close()
        return write_plots(out, data)

    def draw(self, out: Path, data: PlotData) -> list[str]:
        """Write the plots into ``out`` (:func:`write_plots`); the file names."""
        self.submit(out, data)
        return self.result()

    def __enter__(self) -> PlotWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the worker (idempotent)."""
        conn, proc = self._conn, self._proc
        self._conn = self._proc = None
        if conn is not None:
            try:
                conn.send(None)
            except (BrokenPipeError, EOFError, OSError):
                pass
            conn.close()
        if proc is not None:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.kill()
                proc.join()


def write_plots(out: Path, data: PlotData) -> list[str]:
    """Write ``plot_<stage>.png`` for each servo stage that ran and ``plot_mission.png``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(data.series["t"])
    if t.size == 0:
        return []
    stage = np.asarray(data.series_stage)
    qdot = np.asarray(data.qdot)
    vbase = np.asarray(data.vbase)
    names = list(data.joint_names)
    arm_idx = [names.index(j) for j in ARM if j in names]
    written = []
    for label, (prefix, title) in SERVO_STAGES.items():
        sel = stage == label
        if not np.any(sel):
            continue
        fig = Figure(figsize=(8, 8))
        FigureCanvasAgg(fig)
        ax = fig.subplots(3, 1, sharex=True)
        fig.subplots_adjust(**MARGINS)
        ts = t[sel]
        et = np.asarray(data.series[f"{prefix}_t"])[sel] * 1000.0
        er = np.degrees(np.asarray(data.series[f"{prefix}_r"])[sel])
        ax[0].plot(ts, et, label="|t| [mm]")
        ax0b = ax[0].twinx()
        ax0b.plot(ts, er, color="tab:red", label="theta [deg]")
        ax[0].set_ylabel("|t| [mm]")
        ax0b.set_ylabel("theta [deg]", color="tab:red")
        ax[0].set_title(f"{title}: task error")
        for i in arm_idx:
            ax[1].plot(ts, qdot[sel, i], label=names[i])
        ax[1].set_ylabel("joint velocity [rad/s]")
        ax[1].legend(fontsize=7, loc="upper right")
        for i, lab in enumerate(("vx [m/s]", "vy [m/s]", "wz [rad/s]")):
            ax[2].plot(ts, vbase[sel, i], label=lab)
        ax[2].set_ylabel("base twist")
        ax[2].set_xlabel("simulation time [s]")
        ax[2].legend(fontsize=7, loc="upper right")
        path = out / f"plot_{label}.png"
        fig.savefig(path, dpi=DPI)
        written.append(path.name)
    fig = Figure(figsize=(8, 3))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    fig.subplots_adjust(**MISSION_MARGINS)
    labels = list(STAGES)
    idx = np.array([labels.index(s) if s in labels else -1 for s in stage])
    ax.step(t, idx, where="post")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("simulation time [s]")
    ax.set_title("mission stages")
    fig.savefig(out / "plot_mission.png", dpi=DPI)
    written.append("plot_mission.png")
    return written


def finite_or_nan(values: list[float]) -> np.ndarray:
    """Array with non-finite entries as NaN (matplotlib leaves gaps)."""
    a = np.asarray(values, dtype=float)
    a[~np.isfinite(a)] = math.nan
    return a
