"""``pepper-task run``: the whole fetch-and-deliver mission, headless, with a report.

:func:`build_setup` builds the seeded world, the robot, the controller's (miscalibrated)
model, the trackers and laws (:mod:`pepper_task.wiring`) and the mission tree
(:mod:`trees.mission`); :func:`run_mission` ticks it at the configured rate on simulation
time. Live progress (stage, status, task error) goes to the terminal; into ``--out`` go
``report.json`` (:mod:`pepper_task.report`), the tree (``tree.{txt,dot,svg,png}``, the files
``pepper-task tree`` writes), ``ticks.jsonl`` (every node's status and feedback per tick,
:mod:`pepper_task.recorder`), plots of the task errors and velocities per stage, and
``camera.gif`` (the bottom camera with the tracked box, markers and frames drawn),
``mission.mp4`` (the third-person video, :mod:`pepper_task.video`; ``--no-video`` skips it)
and, with ``--rerun``, ``recording.rrd`` (:mod:`pepper_task.rerun_log`). Exit 0
when the box was delivered, 1 when the mission failed (the report is still written and the
robot stopped), 2 on bad input (one line).

The simulator's truth is used ONLY for evaluation in the report (final hand error against
the truth, box height, handover), and for the clearly labelled test mode
``--perception truth``; never in the control loop of the default run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from py_trees.common import Status

from core.errors import ConfigError
from pepper_task.config import Config, load_config
from pepper_task.mission import MissionSetup, build_setup
from pepper_task.outputs import prepare_out_dir
from pepper_task.recorder import GraspWatch, Recorder
from pepper_task.report import RunResult, build_report
from trees.stages import METHODS

HELP = "run the whole fetch-and-deliver mission headless and write a report"
PERCEPTION_MODES = ("real", "truth")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pepper-task run``."""
    parser.add_argument("--config", type=Path, default=None, help="TOML configuration file")
    parser.add_argument("--seed", type=int, default=None, help="episode seed (default: config)")
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output directory")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="clear --out (an earlier pepper-task output) first; without it a non-empty "
        "--out is refused",
    )
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="pbvs6",
        help="hand stage: 6-DOF PBVS (arm + base yaw), 5-DOF PBVS (arm), open-loop IK baseline",
    )
    parser.add_argument(
        "--perception",
        choices=PERCEPTION_MODES,
        default="real",
        help="'truth' is a TEST MODE: trackers read the simulator (never the default)",
    )
    parser.add_argument("--max-time", type=float, default=None, help="sim-time limit [s]")
    parser.add_argument("--no-gif", action="store_true", help="do not write camera.gif")
    parser.add_argument(
        "--no-video", action="store_true", help="do not write mission.mp4 (third-person video)"
    )
    parser.add_argument(
        "--rerun",
        action="store_true",
        help="also write recording.rrd for the Rerun viewer (needs pip install -e '.[rerun]')",
    )
    parser.add_argument("--quiet", action="store_true", help="no live progress")
    parser.add_argument("--viewer", action="store_true", help="watch in MuJoCo's viewer")
    parser.add_argument(
        "--robot",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on a NAOqi robot (or pepper-task naoqi-sim) over qi instead of the simulator: "
        "robot clock, no ground truth, no mission.mp4",
    )
    parser.add_argument(
        "--remove-box-at",
        type=float,
        default=None,
        help="fault injection: take the box off the table at this sim time [s]",
    )


def viewer_unavailable() -> str:
    """Why MuJoCo's viewer cannot open a window here ("" if it can).

    Its native side ends the process when GLFW cannot initialise (no display), so this is
    asked first, of GLFW itself.
    """
    import os
    import warnings

    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return "no display: DISPLAY and WAYLAND_DISPLAY are unset"
    try:
        import glfw
    except Exception as exc:  # not installed, or its shared library cannot be loaded
        return f"GLFW cannot be loaded ({exc})"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ok = bool(glfw.init())
        except Exception as exc:  # GLFW's own error type when it cannot load
            return f"GLFW cannot start ({exc})"
    if not ok:
        return "GLFW cannot open the display"
    glfw.terminate()
    return ""


@dataclass(frozen=True)
class RunOptions:
    """How one mission is run (``pepper-task run``'s options)."""

    method: str = "pbvs6"
    out: Path | None = None  # None: nothing is written
    perception: str = "real"  # "truth": the labelled TEST MODE
    gif: bool = True
    video: bool = True  # mission.mp4, the third-person video
    rerun: bool = False  # recording.rrd (needs rerun-sdk)
    quiet: bool = True
    max_time: float | None = None  # [s] sim time; None: config.mission.max_time
    remove_box_at: float | None = None  # [s] fault injection
    viewer: bool = False
    overwrite: bool = False  # clear a non-empty ``out`` of an earlier run (else refused)
    world_overrides: Mapping[str, Any] = field(default_factory=dict)
    on_tick: Callable[..., None] | None = None  # (root, tick, context) after each tick
    robot: str | None = None  # tcp://HOST:PORT of a NAOqi robot; None: the simulator

    def validated(self, config: Config, seed: int) -> RunOptions:
        """These options with ``max_time`` resolved; ConfigError on a bad one."""
        from dataclasses import replace

        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.perception not in PERCEPTION_MODES:
            raise ConfigError(f"perception must be 'real' or 'truth', got {self.perception!r}")
        if seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {seed}")
        max_time = config.mission.max_time if self.max_time is None else float(self.max_time)
        if not (max_time > 0 and math.isfinite(max_time)):
            raise ConfigError(f"--max-time must be > 0, got {max_time}")
        at = self.remove_box_at
        if at is not None and not (math.isfinite(at) and at >= 0):
            raise ConfigError(f"--remove-box-at must be a sim time >= 0 s, got {at}")
        if self.robot is not None:
            _check_robot_options(self)
        if self.rerun:
            from pepper_task.rerun_log import rerun_missing

            if rerun_missing():
                raise ConfigError(rerun_missing())
        return replace(self, max_time=max_time)


def _check_robot_options(opts: RunOptions) -> None:
    """ConfigError for what needs the simulator when running on a robot."""
    from pepper_task.naoqi.robot import check_url

    check_url(opts.robot or "")
    for wanted, option in (
        (opts.perception != "real", "--perception truth"),
        (opts.remove_box_at is not None, "--remove-box-at"),
        (opts.viewer, "--viewer"),
        (opts.rerun, "--rerun"),
        (bool(opts.world_overrides), "world overrides"),
    ):
        if wanted:
            raise ConfigError(f"{option} needs the simulator; not with --robot")


def run_mission(config: Config, seed: int, **options: Any) -> dict[str, Any]:
    """Run one mission and return its report (the content of ``report.json``).

    ``options`` are the fields of :class:`RunOptions`: ``out`` None writes nothing (no
    report, tree, log, plots or GIF); ``perception`` "truth" is the labelled TEST MODE
    (trackers read the simulator); ``max_time`` None: the configuration's
    ``mission.max_time``; ``remove_box_at`` (fault injection) takes the box off the table at
    that sim time; ``world_overrides`` are passed to :class:`sim.world.WorldConfig` (tests:
    camera timing, person scenario); ``on_tick`` ``(root, tick, context)`` is called after
    each tick (tests inject faults with it).
    """
    try:
        opts = RunOptions(**options).validated(config, seed)
    except TypeError as exc:
        raise ConfigError(f"run_mission: {exc}") from None
    if opts.out is None:
        with tempfile.TemporaryDirectory(prefix="pepper-run-") as scratch:
            return _run(config, seed, opts, Path(scratch), write=False)
    prepare_out_dir(opts.out, opts.overwrite)
    with _sigterm_as_interrupt():
        return _run(config, seed, opts, opts.out, write=True)


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises ``KeyboardInterrupt("SIGTERM")`` (as SIGINT does) while the run lasts,
    so that both stop the robot and leave a report (main thread only: signals go there)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt("SIGTERM")

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class _FaultsAndEvaluation:
    """Called after every tick: the recorder, the truth evaluation, fault injection, the
    caller's hook."""

    def __init__(self, setup: MissionSetup, opts: RunOptions, recorder: Recorder) -> None:
        self.setup, self.opts, self.recorder = setup, opts, recorder
        self.evaluation: dict[str, Any] = {}
        self.context = {
            "world": setup.world,
            "robot": setup.robot,
            "mission": setup.mission,
            "truth": setup.truth,
        }

    def __call__(self, tree: Any, tick: int) -> None:
        from core.frames import inv, pose_error

        setup, evaluation = self.setup, self.evaluation
        self.recorder(tree, tick)
        if setup.truth is None:  # a robot: no truth, no faults to inject
            if self.opts.on_tick is not None:
                self.opts.on_tick(tree, tick, self.context)
            return
        at = self.opts.remove_box_at
        if at is not None and setup.robot.time >= at and "box_removed_at" not in evaluation:
            setup.world.set_box_pose(np.array([5.0, -5.0, 0.05]), 0.0)
            evaluation["box_removed_at"] = setup.robot.time
        if (
            "search_wMc" not in evaluation
            and self.recorder.stages.get("init_tracker", {}).get("status") == "RUNNING"
        ):  # the camera as the box search starts (explains a far start)
            evaluation["search_wMc"] = setup.truth.wMc.copy()
        hand = self.recorder.stages.get("hand_servo", {})
        if hand.get("status") == "RUNNING" or "hand_truth" not in evaluation:
            truth = setup.truth
            error = inv(truth.cMo @ setup.oMhd) @ truth.cMh
            evaluation["hand_truth"] = pose_error(error, np.eye(4))
        if self.opts.on_tick is not None:
            self.opts.on_tick(tree, tick, self.context)


def _open_viewer(setup: MissionSetup, wanted: bool) -> Any:
    """MuJoCo's passive viewer following the run, or None (one line if it cannot open)."""
    if not wanted:
        return None
    why_not = viewer_unavailable()
    if why_not:
        print(f"pepper-task: viewer unavailable ({why_not}); running headless", file=sys.stderr)
        return None
    try:
        import mujoco.viewer

        viewer = mujoco.viewer.launch_passive(setup.world.model, setup.world.data)
        setup.world.add_pre_step(lambda w: viewer.sync() if viewer.is_running() else None)
        return viewer
    except Exception as exc:
        print(f"pepper-task: viewer unavailable ({exc}); running headless", file=sys.stderr)
        return None


def _tick_until_done(
    setup: MissionSetup, config: Config, opts: RunOptions, hook: Any, out: Path, write: bool
) -> tuple[Any, str | None]:
    """Run the tree; the outcome (None if it raised) and why it failed (None on success)."""
    from sim.rest import measure_rest
    from trees.runner import run_tree

    robot = setup.robot
    at_end = None
    if setup.world is None:
        robot.resync()  # a robot: the first tick on a fresh snapshot, not the one of connect
    else:

        def at_end() -> None:  # the tree's commands still in force: does the simulator rest?
            hook.evaluation["rest"] = measure_rest(setup.world, robot)

    try:
        outcome = run_tree(
            setup.root, robot, config.tree.tick_rate_hz, opts.max_time, hook, on_end=at_end
        )
    except Exception as exc:
        robot.stop()
        if write:
            (out / "traceback.txt").write_text(traceback.format_exc())
        return None, f"{type(exc).__name__}: {exc}"
    finally:
        robot.stop()
    if outcome.succeeded:
        return outcome, None
    failure = outcome.reason or "mission failed"
    if outcome.status == Status.RUNNING and not outcome.interrupted:
        why = f" ({outcome.reason})" if outcome.reason else ""
        failure = f"max time {opts.max_time:g} s reached{why}"
    return outcome, failure


def _robot_setup(config: Config, seed: int, opts: RunOptions) -> MissionSetup:
    """The mission on the NAOqi robot at ``opts.robot`` (connected and prepared)."""
    from pepper_task.mission import build_robot_setup
    from pepper_task.naoqi.robot import NaoqiRobot, NaoqiSettings

    settings = NaoqiSettings(control_dt=config.tree.tick_period)
    robot = NaoqiRobot(opts.robot or "", settings).connect()
    try:
        setup = build_robot_setup(config, seed, robot, opts.method)
    except BaseException:
        robot.close()
        raise
    return setup


def _run(config: Config, seed: int, opts: RunOptions, out: Path, write: bool) -> dict[str, Any]:
    wall0 = time.perf_counter()
    from pepper_task.plots import PlotWorker, StagePlotFeed

    # the plot worker imports matplotlib on the other core while the mission runs
    with PlotWorker() if write else contextlib.nullcontext() as plotter:
        if opts.robot is not None:
            setup = _robot_setup(config, seed, opts)
        else:
            setup = build_setup(config, seed, opts.method, opts.perception, opts.world_overrides)
        finish_tree = None
        if write:
            from pepper_task.tree_cmd import start_tree_files

            finish_tree = start_tree_files(setup.root, out)  # graphviz beside the mission
        recorder = Recorder(out, setup.robot, setup.mission, opts.quiet, opts.gif and write)
        if write:  # a servo stage's figure is drawn as soon as it ends
            recorder.listeners.append(StagePlotFeed(plotter, out, recorder))
        grasp_watch = GraspWatch()

        def evaluate() -> dict[str, Any]:
            truth = setup.truth
            grasp_watch.update(setup.robot.time, float(truth.box_height_above_table()))
            return {
                "box_z": round(float(truth.wMo[2, 3]), 4),
                "taken": setup.handover.taken,
                "person_d": round(float(np.hypot(*truth.bMp[:2, 3])), 3),
            }

        recorder.evaluate = evaluate if setup.truth is not None else None
        finishers = _pictures(setup, opts, recorder, out) if write else []
        hook = _FaultsAndEvaluation(setup, opts, recorder)
        viewer = _open_viewer(setup, opts.viewer)
        try:
            outcome, failure = _tick_until_done(setup, config, opts, hook, out, write)
        finally:
            recorder.close()
            if finish_tree is not None and "svg" not in finish_tree():
                from pepper_task.tree_cmd import GRAPHVIZ_MISSING

                print(f"pepper-task run: {GRAPHVIZ_MISSING}", file=sys.stderr)
            if viewer is not None:
                viewer.close()
            if setup.world is None:
                setup.robot.close()  # stopped, cameras unsubscribed, watchdog dismissed
        lost = getattr(setup.robot, "connection_lost", "")
        if lost:
            failure = f"lost connection to the robot: {lost}"
        result = RunResult(
            seed, opts.method, opts.perception, setup, recorder, grasp_watch, outcome, failure,
            hook.evaluation,
        )  # fmt: skip
        result.wall_time_s = time.perf_counter() - wall0
        result.config = config.to_dict()
        report = build_report(result)
        if setup.world is not None:
            setup.world.close()
        report["wall_time_s"] = round(time.perf_counter() - wall0, 2)
        if write and lost:  # end within the lost-connection bound: the plots take seconds
            report["plots_error"] = "not drawn: the connection to the robot was lost"
            (out / "report.json").write_text(json.dumps(report, indent=2))
        elif write:
            _write_outputs(out, report, recorder, wall0, finishers, plotter)
        return report


def _pictures(
    setup: MissionSetup, opts: RunOptions, recorder: Recorder, out: Path
) -> list[Callable[[], dict[str, Any]]]:
    """The video and the Rerun recording, as the recorder's listeners; their ``finish``es."""
    finishers = []
    if opts.video and setup.world is None:
        print(
            "pepper-task run: no mission.mp4 with --robot (it films the simulated world)",
            file=sys.stderr,
        )
    elif opts.video:
        from pepper_task.recorder import stage_error_text
        from pepper_task.video import MissionVideo
        from sim.video_camera import FollowCamera

        video = MissionVideo(out, FollowCamera(setup.world), stage_error_text)
        recorder.listeners.append(video)
        finishers.append(video.finish)
    if opts.rerun:
        from pepper_task.rerun_log import RerunLog

        log = RerunLog(out, setup)
        recorder.listeners.append(log)
        finishers.append(log.finish)
    return finishers


def _write_outputs(
    out: Path,
    report: dict[str, Any],
    recorder: Recorder,
    wall0: float,
    finishers: list[Callable[[], dict[str, Any]]],
    plotter: Any,
) -> None:
    """``report.json`` first, so that a failing plot, GIF, video or recording never loses it;
    then those, and the report again with them (the plots by ``plotter``, a
    :class:`pepper_task.plots.PlotWorker`)."""
    from pepper_task.plots import PlotData

    (out / "report.json").write_text(json.dumps(report, indent=2))
    submitted = False
    try:  # the plot worker draws while the GIF, the video and the recording are closed here
        plotter.submit(out, PlotData.of(recorder))
        submitted = True
    except Exception as exc:
        report["plots_error"] = str(exc)
    if recorder.frames:
        from pepper_task.video import write_gif

        try:
            write_gif(out / "camera.gif", recorder.frames)
        except Exception as exc:
            report["gif_error"] = str(exc)
    for finish in finishers:
        report.update(finish())
    if submitted:
        try:
            report["plots"] = plotter.result()
        except Exception as exc:
            report["plots_error"] = str(exc)
    report["wall_time_s"] = round(time.perf_counter() - wall0, 2)
    (out / "report.json").write_text(json.dumps(report, indent=2))


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run one mission from the command line; returns the report (also in ``report.json``)."""
    config = load_config(args.config)
    seed = config.mission.seed if args.seed is None else int(args.seed)
    return run_mission(
        config,
        seed,
        method=args.method,
        out=args.out,
        perception=args.perception,
        gif=not args.no_gif,
        video=not args.no_video,
        rerun=args.rerun,
        quiet=args.quiet,
        max_time=args.max_time,
        remove_box_at=args.remove_box_at,
        viewer=args.viewer,
        overwrite=args.overwrite,
        robot=args.robot,
    )


#: exit code of a run stopped by a signal (128 + its number, as shells report it)
INTERRUPT_EXIT = {"SIGINT": 130, "SIGTERM": 143}


def summary_lines(report: dict[str, Any]) -> list[str]:
    """The summary ``main`` prints: the outcome, then one line per stage that ran."""
    verdict = "SUCCESS" if report["success"] else "FAILURE"
    clock = "sim" if report.get("ground_truth", True) else "robot"
    lines = [
        f"pepper-task run: {verdict} in {report['sim_time_s']:.1f} s {clock}, "
        f"{report['wall_time_s']:.1f} s wall"
        + ("" if report["success"] else f": {report['failure_reason']}")
    ]
    for s in report["stages"]:
        if s["sim_time_s"] is None:
            lines.append(f"  {s['name']:<15} {s['status']}")
            continue
        extra = ""
        if s.get("final_estimate_t_mm") is not None:
            extra = (
                f"  final |t| {s['final_estimate_t_mm']:.1f} mm, "
                f"theta {s['final_estimate_r_deg']:.2f} deg (vision estimate)"
            )
        if s.get("final_truth_t_mm") is not None:
            extra += f"; truth {s['final_truth_t_mm']:.1f} mm, {s['final_truth_r_deg']:.2f} deg"
        lines.append(
            f"  {s['name']:<15} {s['status']:<8} {s['sim_time_s']:.2f} s  "
            f"retries {s['retries']}{extra}"
        )
    return lines


def main(args: argparse.Namespace) -> int:
    """Run, print a summary, exit 0 delivered / 1 failed / 130, 143 interrupted."""
    report = run(args)
    print("\n".join(summary_lines(report)))
    print(f"  report: {args.out / 'report.json'}")
    if report.get("interrupted"):
        return INTERRUPT_EXIT.get(report["interrupted_by"], 130)
    return 0 if report["success"] else 1
