"""What a run records as the tree ticks: the per-tick log, the stages' times, plot series, GIF.

:class:`Recorder` is called after every tick (``trees.runner.run_tree``'s ``on_tick``). It
writes one JSON line per tick to ``ticks.jsonl`` (every node's status and feedback, the task
errors from the blackboard, and the evaluation figures of :attr:`Recorder.evaluate`), keeps
the start, end and status of each stage of :data:`trees.stages.STAGE_TABLE`, the series the
plots draw (task errors, measured joint velocities and base twist) and the GIF's frames.
:class:`GraspWatch` is the grasp-success criterion, from the simulator's truth (evaluation).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from behaviours import keys
from behaviours.common import read
from core.robot import observed_camera_frame
from trees.report import retries_per_stage, statuses
from trees.stages import STAGE_TABLE

#: series name -> blackboard key of the task errors the run logs and plots
ERROR_KEYS: dict[str, str] = {
    "base_t": keys.BASE_SERVO_T,
    "base_r": keys.BASE_SERVO_THETA,
    "hand_t": keys.HAND_SERVO_T,
    "hand_r": keys.HAND_SERVO_THETA,
    "follow_t": keys.FOLLOW_T,
    "follow_r": keys.FOLLOW_THETA,
}
#: stage label prefix -> the series of its task error (the live progress line)
PROGRESS_ERRORS = {
    "base": ("base_t", "base_r"),
    "hand": ("hand_t", "hand_r"),
    "follow": ("follow_t", "follow_r"),
}


def stage_of(snapshot: dict[str, Status]) -> str:
    """The stage label the tree is in: the first RUNNING or FAILED stage, else the last done."""
    current = "-"
    for s in STAGE_TABLE:
        if snapshot.get(s.node) in (Status.RUNNING, Status.FAILURE):
            return s.label
        if snapshot.get(s.node) == Status.SUCCESS:
            current = s.label
    return current


class Recorder:
    """Per-tick log, stage bookkeeping, plot series and GIF frames of one run."""

    def __init__(self, out: Path, robot: Any, trackers: Any, quiet: bool, gif: bool) -> None:
        self.robot = robot
        self.trackers = trackers  # .box.last and .hand.last are drawn on the GIF
        self.quiet = quiet
        self.gif = gif
        self.ticks_file = (out / "ticks.jsonl").open("w", encoding="utf-8")
        self.bb = py_trees.blackboard.Client(name="run_recorder")
        for key in keys.ALL_KEYS:
            self.bb.register_key(key, access=py_trees.common.Access.READ)
        self.stages: dict[str, dict[str, Any]] = {}
        self.series: dict[str, list[float]] = {k: [] for k in ("t", *ERROR_KEYS)}
        self.series_stage: list[str] = []
        self.qdot: list[np.ndarray] = []
        self.vbase: list[np.ndarray] = []
        self.frames: list[np.ndarray] = []
        self._q_prev: np.ndarray | None = None
        self._odo_prev: np.ndarray | None = None
        self._t_prev = 0.0
        self._last_print = -1.0
        self._last_gif = -1.0
        self.evaluate: Any = None  # () -> dict of truth figures logged per tick (evaluation)
        # called after each tick with (root, t [s], stage, errors): the video, the recording
        self.listeners: list[Callable[[Any, float, str, dict[str, float]], None]] = []
        self.wall0 = time.perf_counter()  # [s] wall clock at the start, for the progress line

    def value(self, key: str) -> Any:
        """A blackboard value (its initial value before the first write)."""
        return read(self.bb, key)

    def __call__(self, root: py_trees.behaviour.Behaviour, tick: int) -> None:
        t = self.robot.time
        nodes = list(root.iterate())  # one walk of the tree per tick, for both
        stage = self._update_stages(statuses(root, nodes), t)
        errors = {name: self.value(key) for name, key in ERROR_KEYS.items()}
        self._log_tick(nodes, tick, t, stage, errors)
        self.series["t"].append(t)
        for name, value in errors.items():
            self.series[name].append(float(value))
        self.series_stage.append(stage)
        self._record_velocities(t)
        if not self.quiet and t - self._last_print >= 1.0:
            self._last_print = t
            self._print_progress(root, t, stage, errors)
        if self.gif and t - self._last_gif >= 0.5:
            self._last_gif = t
            self._keep_frame(t, stage)
        for listener in self.listeners:
            listener(root, t, stage, errors)

    def _update_stages(self, snapshot: dict[str, Status], t: float) -> str:
        for s in STAGE_TABLE:
            status = snapshot.get(s.node)
            rec = self.stages.setdefault(s.label, {"start": None, "end": None, "status": "INVALID"})
            if status in (Status.RUNNING, Status.SUCCESS, Status.FAILURE) and rec["start"] is None:
                rec["start"] = t
            if status in (Status.SUCCESS, Status.FAILURE) and rec["status"] in (
                "RUNNING",
                "INVALID",
            ):
                rec["end"] = t
                rec["status"] = status.name
            elif status == Status.RUNNING:
                rec["status"] = "RUNNING"
        return stage_of(snapshot)

    def _log_tick(
        self, tree: list[Any], tick: int, t: float, stage: str, errors: dict[str, float]
    ) -> None:
        nodes = {
            n.name: [n.status.name, n.feedback_message] for n in tree if n.status != Status.INVALID
        }
        line = {"tick": tick, "t": round(t, 4), "stage": stage, "nodes": nodes}
        line.update({a: (None if not math.isfinite(b) else b) for a, b in errors.items()})
        if self.evaluate is not None:
            line["eval"] = self.evaluate()
        self.ticks_file.write(json.dumps(line) + "\n")

    def _record_velocities(self, t: float) -> None:
        """Measured joint velocities and base twist (in the base frame) by differences."""
        q = np.asarray(self.robot.joint_positions(), dtype=float)
        odo = np.asarray(self.robot.base_odometry(), dtype=float)
        dt = t - self._t_prev
        if self._q_prev is not None and self._odo_prev is not None and dt > 0:
            self.qdot.append((q - self._q_prev) / dt)
            c, s = math.cos(odo[2]), math.sin(odo[2])
            dx, dy = odo[:2] - self._odo_prev[:2]
            dyaw = (odo[2] - self._odo_prev[2] + math.pi) % (2 * math.pi) - math.pi
            self.vbase.append(np.array([c * dx + s * dy, -s * dx + c * dy, dyaw]) / dt)
        else:
            self.qdot.append(np.zeros_like(q))
            self.vbase.append(np.zeros(3))
        self._q_prev, self._odo_prev, self._t_prev = q, odo, t

    def _print_progress(self, root: Any, t: float, stage: str, errors: dict[str, float]) -> None:
        wall = time.perf_counter() - self.wall0
        print(progress_line(root, t, wall, stage, errors), flush=True)

    def _keep_frame(self, t: float, stage: str) -> None:
        from pepper_task.video import annotated_camera

        frame = observed_camera_frame(self.robot, "CameraBottom")
        if frame is not None:
            self.frames.append(annotated_camera(frame, self.trackers, f"t={t:5.1f}s {stage}"))

    def close(self) -> None:
        """Close the per-tick log."""
        self.ticks_file.close()


def stage_error_text(stage: str, errors: dict[str, float]) -> str:
    """The task error of ``stage`` as text ("|t|=4.2 mm theta=0.50 deg"), "" when the stage
    has none or it is not measured (the progress line and the video's caption)."""
    for prefix, (a, b) in PROGRESS_ERRORS.items():
        if stage.startswith(prefix) and math.isfinite(errors[a]):
            return f"|t|={1000 * errors[a]:.1f} mm theta={math.degrees(errors[b]):.2f} deg"
    return ""


def progress_line(root: Any, t: float, wall: float, stage: str, errors: dict[str, float]) -> str:
    """The live progress line: sim and wall time, stage, its task error (when it has one and
    it is measured), the retries so far, and the running leaf with its feedback (if any)."""
    err = stage_error_text(stage, errors)
    err = f" {err}" if err else ""
    retries = sum(retries_per_stage(root).values())
    tip = root.tip()
    leaf = ""
    if tip is not None and tip is not root:
        leaf = f"  {tip.name}: {tip.feedback_message}" if tip.feedback_message else f"  {tip.name}"
    head = f"[sim {t:6.1f} s, wall {wall:6.1f} s] {stage:<14}{err} retries {retries}"
    return (head + leaf)[:160]


class GraspWatch:
    """Evaluation from the simulator's truth: the box lifted >= ``height`` above the table
    and held there for ``hold`` s of sim time (the grasp-success criterion of issue #7)."""

    def __init__(self, height: float = 0.05, hold: float = 2.0) -> None:
        self.height = height  # [m]
        self.hold = hold  # [s]
        self.since: float | None = None  # start of the current lifted streak [s]
        self.success_at: float | None = None  # start of the first streak held ``hold`` s

    def update(self, t: float, above_table: float) -> None:
        """One sample: time [s] and the box's height above the table [m]."""
        if above_table >= self.height:
            if self.since is None:
                self.since = t
            if self.success_at is None and t - self.since >= self.hold - 1e-9:
                self.success_at = self.since
        else:
            self.since = None
