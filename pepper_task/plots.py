"""Plots of a mission run (thesis figures 7.8-7.17): task errors and velocities per stage.

Matplotlib's Agg canvas (headless), without pyplot. One figure per servo stage that ran: the
translation error ``|t|`` [mm] and rotation error ``theta`` [deg] of the task over sim time,
the measured arm joint velocities [rad/s] and the measured base twist [m/s, rad/s].

The margins are fixed (:data:`MARGINS`) rather than found by ``tight_layout``, which draws
every figure once more to measure its labels: that was a third of the plots' time (issue
#17, about 0.4 s of a run's CPU). ``pepper-task run`` draws them in a :class:`PlotWorker`
process started with the run, so that importing matplotlib overlaps the mission, and a servo
stage's figure is drawn there as soon as the stage ends (:class:`StagePlotFeed`): only the
last stage's and the mission's figures are left when the mission ends. A figure drawn early
is drawn again at the end if its stage ran again since (a grasp retry).
"""

from __future__ import annotations

import math
import multiprocessing
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from pepper_task.outputs import as_output_worker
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
# zlib level 1: a quarter of the figures' drawing time was PIL's PNG encoder at its default
# level 6 (0.22 of 1.4 s for a run's four figures), for files ~1.3x the size
PNG_OPTIONS = {"compress_level": 1}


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
    """The plot process: matplotlib imported while the mission runs, then requests
    ``("stage", out, label, PlotData)`` (draw that stage's figure now, no reply) and one
    ``("all", out, PlotData)`` answered with ``("ok", written)`` or ``("error", message)``:
    every figure, the stage figures drawn earlier from the same ticks kept."""
    as_output_worker()  # ^C is the run's; below the mission's priority
    import matplotlib.backends.backend_agg
    import matplotlib.figure  # noqa: F401

    drawn: dict[str, tuple] = {}  # stage label -> fingerprint of the ticks its figure shows
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        if msg[0] == "stage":
            _, out, label, data = msg
            drawn.pop(label, None)
            try:
                if write_stage_plot(Path(out), data, label) is not None:
                    drawn[label] = stage_fingerprint(data, label)
            except Exception:  # drawn again, and its error reported, with the rest
                pass
            continue
        _, out, data = msg
        try:
            reply: tuple[str, Any] = ("ok", write_plots(Path(out), data, drawn))
        except Exception as exc:
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(reply)
        except (BrokenPipeError, EOFError, OSError):
            pass
        return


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

    def submit_stage(self, out: Path, label: str, data: PlotData) -> None:
        """Have the worker draw stage ``label``'s figure into ``out`` now, while the run goes
        on (:class:`StagePlotFeed`); :meth:`submit` keeps it unless that stage ran again.
        Nothing happens without a worker: :meth:`result` then draws everything."""
        conn = self._conn
        if conn is not None:
            try:
                conn.send(("stage", str(out), label, data))
            except (BrokenPipeError, EOFError, OSError):
                self.close()

    def submit(self, out: Path, data: PlotData) -> None:
        """Hand the plots of ``out`` to the worker, which draws them while this process
        goes on (the run closes its video meanwhile); :meth:`result` collects them."""
        self._request = (out, data)
        conn = self._conn
        if conn is not None:
            try:
                conn.send(("all", str(out), data))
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


class StagePlotFeed:
    """A :class:`pepper_task.recorder.Recorder` listener: when a servo stage ends (the
    recorded stage moves on from it), its figure is handed to ``plotter``
    (:meth:`PlotWorker.submit_stage`) with the data recorded so far."""

    def __init__(self, plotter: PlotWorker, out: Path, recorder: Any) -> None:
        self.plotter = plotter
        self.out = out
        self.recorder = recorder
        self._stage = ""

    def __call__(self, root: Any, t: float, stage: str, errors: dict[str, float]) -> None:
        ended, self._stage = self._stage, stage
        if ended != stage and ended in SERVO_STAGES:
            self.plotter.submit_stage(self.out, ended, PlotData.of(self.recorder))


def stage_fingerprint(data: PlotData, label: str) -> tuple:
    """What stage ``label``'s figure shows of ``data``: its ticks' count, first and last
    time (a stage that ran again has more ticks; its ticks never change once recorded)."""
    t = [ti for ti, s in zip(data.series["t"], data.series_stage) if s == label]
    return (len(t), t[0], t[-1]) if t else (0,)


def write_stage_plot(out: Path, data: PlotData, label: str) -> str | None:
    """Write ``plot_<label>.png`` of servo stage ``label``; its file name, or None when the
    stage has no ticks in ``data``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    prefix, title = SERVO_STAGES[label]
    t = np.asarray(data.series["t"])
    sel = np.asarray(data.series_stage) == label
    if t.size == 0 or not np.any(sel):
        return None
    qdot = np.asarray(data.qdot)
    vbase = np.asarray(data.vbase)
    names = list(data.joint_names)
    arm_idx = [names.index(j) for j in ARM if j in names]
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
    fig.savefig(path, dpi=DPI, pil_kwargs=PNG_OPTIONS)
    return path.name


def write_plots(out: Path, data: PlotData, drawn: dict[str, tuple] | None = None) -> list[str]:
    """Write ``plot_<stage>.png`` for each servo stage that ran and ``plot_mission.png``;
    a stage in ``drawn`` (label -> :func:`stage_fingerprint` of the data its file was drawn
    from) whose ticks are still those is kept as drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(data.series["t"])
    if t.size == 0:
        return []
    drawn = drawn or {}
    written = []
    for label in SERVO_STAGES:
        fingerprint = stage_fingerprint(data, label)
        if fingerprint[0] and drawn.get(label) == fingerprint:
            written.append(f"plot_{label}.png")
            continue
        name = write_stage_plot(out, data, label)
        if name is not None:
            written.append(name)
    stage = np.asarray(data.series_stage)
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
    fig.savefig(out / "plot_mission.png", dpi=DPI, pil_kwargs=PNG_OPTIONS)
    written.append("plot_mission.png")
    return written


def finite_or_nan(values: list[float]) -> np.ndarray:
    """Array with non-finite entries as NaN (matplotlib leaves gaps)."""
    a = np.asarray(values, dtype=float)
    a[~np.isfinite(a)] = math.nan
    return a
