"""``pepper-task run``: the whole fetch-and-deliver mission, headless, with a report.

Builds the seeded world, the robot, the controller's (miscalibrated) model, the trackers
and laws (:mod:`pepper_task.modules`), the mission tree (:mod:`trees.mission`), and ticks
it at the configured rate on simulation time. Live progress (stage, status, task error)
goes to the terminal; into ``--out`` go ``report.json``, the tree (``tree.dot/svg/png/txt``),
``ticks.jsonl`` (every node's status and feedback per tick), plots of the task errors and
velocities per stage, and ``camera.gif`` (the bottom camera with the tracked box, markers
and frames drawn). Exit 0 when the box was delivered, 1 when the mission failed (the report
is still written and the robot stopped), 2 on bad input (one line).

The simulator's truth is used ONLY for evaluation in the report (final hand error against
the truth, box height, handover), and for the clearly labelled test mode
``--perception truth``; never in the control loop of the default run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import py_trees
from py_trees.common import Status

from core.errors import ConfigError
from pepper_task.config import Config, WorldSection, load_config

if TYPE_CHECKING:
    from servo.kinematics import CalibrationError

METHODS = ("pbvs6", "pbvs5", "openloop")
HELP = "run the whole fetch-and-deliver mission headless and write a report"

STAGE_NODES: tuple[tuple[str, str], ...] = (
    ("init_tracker", "1 InitTracker"),
    ("base_servo", "2 BaseServo"),
    ("raise_arm", "3 RaiseArm"),
    ("hand_servo", "4 HandServo"),
    ("close_and_lift", "5 CloseAndLift"),
    ("deliver", "6 Deliver"),
)
# which recovery labels count as retries of which stage
STAGE_RETRIES = {
    "base_servo": ("base_servo",),
    "hand_servo": ("hand_servo", "grasp"),
    "deliver": ("follow",),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pepper-task run``."""
    parser.add_argument("--config", type=Path, default=None, help="TOML configuration file")
    parser.add_argument("--seed", type=int, default=None, help="episode seed (default: config)")
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output directory")
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="pbvs6",
        help="hand stage: 6-DOF PBVS (arm + base yaw), 5-DOF PBVS (arm), open-loop IK baseline",
    )
    parser.add_argument(
        "--perception",
        choices=("real", "truth"),
        default="real",
        help="'truth' is a TEST MODE: trackers read the simulator (never the default)",
    )
    parser.add_argument("--max-time", type=float, default=None, help="sim-time limit [s]")
    parser.add_argument("--no-gif", action="store_true", help="do not write camera.gif")
    parser.add_argument("--quiet", action="store_true", help="no live progress")
    parser.add_argument("--viewer", action="store_true", help="watch in MuJoCo's viewer")
    parser.add_argument(
        "--remove-box-at",
        type=float,
        default=None,
        help="fault injection: take the box off the table at this sim time [s]",
    )


def _stage_of(statuses: dict[str, Status]) -> str:
    current = "-"
    for label, node in STAGE_NODES:
        if statuses.get(node) in (Status.RUNNING, Status.FAILURE):
            return label
        if statuses.get(node) == Status.SUCCESS:
            current = label
    return current


class _Recorder:
    """Per-tick log, stage bookkeeping, plot series and GIF frames."""

    def __init__(self, out: Path, robot: Any, mission: Any, quiet: bool, gif: bool) -> None:
        from behaviours import keys

        self.keys = keys
        self.robot = robot
        self.mission = mission
        self.quiet = quiet
        self.gif = gif
        self.ticks_file = (out / "ticks.jsonl").open("w", encoding="utf-8")
        self.bb = py_trees.blackboard.Client(name="run_recorder")
        for key in keys.ALL_KEYS:
            self.bb.register_key(key, access=py_trees.common.Access.READ)
        self.stages: dict[str, dict[str, Any]] = {}
        self.series: dict[str, list[float]] = {
            k: [] for k in ("t", "base_t", "base_r", "hand_t", "hand_r", "follow_t", "follow_r")
        }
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

    def value(self, key: str) -> Any:
        from behaviours.common import read

        return read(self.bb, key)

    def __call__(self, root: py_trees.behaviour.Behaviour, tick: int) -> None:
        from trees.report import statuses

        t = self.robot.time
        st = statuses(root)
        stage = _stage_of(st)
        for label, node in STAGE_NODES:
            s = st.get(node)
            rec = self.stages.setdefault(label, {"start": None, "end": None, "status": "INVALID"})
            if s in (Status.RUNNING, Status.SUCCESS, Status.FAILURE) and rec["start"] is None:
                rec["start"] = t
            if s in (Status.SUCCESS, Status.FAILURE) and rec["status"] in ("RUNNING", "INVALID"):
                rec["end"] = t
                rec["status"] = s.name
            elif s == Status.RUNNING:
                rec["status"] = "RUNNING"
        nodes = {
            n.name: [n.status.name, n.feedback_message]
            for n in root.iterate()
            if n.status != Status.INVALID
        }
        k = self.keys
        vals = {
            "base_t": self.value(k.BASE_SERVO_T),
            "base_r": self.value(k.BASE_SERVO_THETA),
            "hand_t": self.value(k.HAND_SERVO_T),
            "hand_r": self.value(k.HAND_SERVO_THETA),
            "follow_t": self.value(k.FOLLOW_T),
            "follow_r": self.value(k.FOLLOW_THETA),
        }
        line = {"tick": tick, "t": round(t, 4), "stage": stage, "nodes": nodes}
        line.update({a: (None if not math.isfinite(b) else b) for a, b in vals.items()})
        if self.evaluate is not None:
            line["eval"] = self.evaluate()
        self.ticks_file.write(json.dumps(line) + "\n")
        self.series["t"].append(t)
        for a, b in vals.items():
            self.series[a].append(float(b))
        self.series_stage.append(stage)
        q = np.asarray(self.robot.joint_positions(), dtype=float)
        odo = np.asarray(self.robot.base_odometry(), dtype=float)
        dt = t - self._t_prev
        if self._q_prev is not None and dt > 0:
            self.qdot.append((q - self._q_prev) / dt)
            c, s = math.cos(odo[2]), math.sin(odo[2])
            dx, dy = odo[:2] - self._odo_prev[:2]  # type: ignore[index]
            dyaw = (odo[2] - self._odo_prev[2] + math.pi) % (2 * math.pi) - math.pi  # type: ignore[index]
            self.vbase.append(np.array([c * dx + s * dy, -s * dx + c * dy, dyaw]) / dt)
        else:
            self.qdot.append(np.zeros_like(q))
            self.vbase.append(np.zeros(3))
        self._q_prev, self._odo_prev, self._t_prev = q, odo, t
        if not self.quiet and t - self._last_print >= 1.0:
            self._last_print = t
            err = ""
            for name, (a, b) in {
                "base": ("base_t", "base_r"),
                "hand": ("hand_t", "hand_r"),
                "follow": ("follow_t", "follow_r"),
            }.items():
                if stage.startswith(name) and math.isfinite(vals[a]):
                    err = f" |t|={1000 * vals[a]:.1f} mm theta={math.degrees(vals[b]):.2f} deg"
            leaf = next(
                (n for n in reversed(list(root.iterate())) if n.status == Status.RUNNING), None
            )
            msg = f"{leaf.name}: {leaf.feedback_message}" if leaf is not None else ""
            print(f"[t={t:6.1f}s] {stage:<14} {root.status.name:<8}{err}  {msg}"[:160], flush=True)
        if self.gif and t - self._last_gif >= 0.5:
            self._last_gif = t
            frame = self.robot.camera_frame("CameraBottom")
            if frame is not None:
                from pepper_task.video import annotate

                self.frames.append(
                    annotate(
                        frame.image,
                        frame.intrinsics,
                        self.mission.box.last,
                        self.mission.hand.last,
                        f"t={t:5.1f}s {stage}",
                    )
                )

    def close(self) -> None:
        self.ticks_file.close()


def _write_tree(root: py_trees.behaviour.Behaviour, out: Path) -> None:
    import shutil
    import subprocess

    (out / "tree.txt").write_text(py_trees.display.ascii_tree(root, show_status=False))
    graph = py_trees.display.dot_tree(root)
    (out / "tree.dot").write_text(graph.to_string())
    if shutil.which("dot"):
        for fmt in ("svg", "png"):
            subprocess.run(
                ["dot", f"-T{fmt}", str(out / "tree.dot"), "-o", str(out / f"tree.{fmt}")],
                check=False,
                capture_output=True,
            )


def release_box_tracker(delivery: Any, perception: str, truth: Any) -> Any:
    """The box tracker of the retract's release check (:class:`pepper_task.delivery.
    ConfirmedRetract`): a second :class:`perception.box_tracker.BoxTracker` for the
    ``release_camera`` images, or the labelled truth test mode's tracker of that camera."""
    if perception == "truth":
        from pepper_task.truth_perception import TruthBoxTracker

        return TruthBoxTracker(truth, "c_top" if delivery.release_camera == "CameraTop" else "c")
    from perception.box_tracker import BoxTracker

    return BoxTracker()


def release_report(retract: Any) -> dict[str, Any] | None:
    """What the retract's vision release check saw (None without one, or before it ran):
    ``verdict`` ("confirmed" or why not), frames processed and box sightings."""
    evidence = getattr(retract, "evidence", None)
    if evidence is None or not evidence.frames:
        return None
    return {
        "verdict": evidence.verdict or "not finished",
        "frames": int(evidence.frames),
        "box_sightings": len(evidence.box_b),
    }


def make_world(world: WorldSection, seed: int, **overrides: object) -> Any:
    """The seeded :class:`sim.world.World` of episode ``seed`` for the ``[world]`` section.

    The box, light and person come from :meth:`WorldSection.world_config`; the robot's start
    pose is drawn relative to the placed box (:meth:`WorldSection.robot_start`) and applied
    as the base joints' initial values (``WorldConfig.initial_joints``), then the episode is
    reset so that t = 0 starts there.
    """
    from dataclasses import replace

    from sim.world import World

    config = world.world_config(seed, **overrides)
    sim_world = World(config)
    if getattr(config, "robot_placement", None) == "relative":
        return sim_world
    start = world.robot_start(seed, sim_world.episode.box_xyyaw)
    sim_world.config = replace(config, initial_joints={**config.initial_joints, **start})
    sim_world.reset()
    return sim_world


def calibration_summary(calibration: Any) -> dict[str, float]:
    """Magnitude of the controller's model error (report): largest joint offset [deg],
    largest link-length error [%], camera mount translation [mm] and rotation [deg]."""
    offsets = [abs(float(v)) for v in calibration.joint_offsets.values()] or [0.0]
    scales = [abs(float(v)) for v in calibration.link_scales.values()] or [0.0]
    return {
        "max_joint_offset_deg": round(math.degrees(max(offsets)), 4),
        "max_link_scale_pct": round(100.0 * max(scales), 4),
        "camera_translation_mm": round(
            1000.0 * float(np.linalg.norm(calibration.camera_translation)), 3
        ),
        "camera_rotation_deg": round(
            math.degrees(float(np.linalg.norm(calibration.camera_rotation))), 4
        ),
    }


class _GraspWatch:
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


def controller_calibration(seed: int, scale: float) -> CalibrationError:
    """The calibration error of the controller's model in the mission of ``seed``.

    One seeded draw (its own stream, independent of the world's), shared by ``pepper-task run``
    and the benchmarks so that a trial's controller is the one the mission would have.
    """
    from servo.kinematics import CalibrationError

    return CalibrationError.sample(np.random.default_rng([seed, 11]), scale)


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


def run_mission(
    config: Config,
    seed: int,
    method: str = "pbvs6",
    out: Path | None = None,
    perception: str = "real",
    gif: bool = True,
    quiet: bool = True,
    max_time: float | None = None,
    remove_box_at: float | None = None,
    viewer: bool = False,
    world_overrides: dict[str, Any] | None = None,
    on_tick: Any = None,
) -> dict[str, Any]:
    """Run one mission and return its report (the content of ``report.json``).

    ``out`` None writes nothing (no report, tree, log, plots or GIF). ``perception`` "truth"
    is the labelled TEST MODE (trackers read the simulator). ``max_time`` None: the
    configuration's ``mission.max_time``. ``remove_box_at`` (fault injection) takes the box
    off the table at that sim time; ``world_overrides`` are passed to
    :class:`sim.world.WorldConfig` (tests: camera timing, person scenario); ``on_tick``
    ``(root, tick, context)`` is called after each tick (tests inject faults with it).
    """
    import tempfile

    if method not in METHODS:
        raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if perception not in ("real", "truth"):
        raise ConfigError(f"perception must be 'real' or 'truth', got {perception!r}")
    if seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {seed}")
    max_time = config.mission.max_time if max_time is None else float(max_time)
    if not (max_time > 0 and math.isfinite(max_time)):
        raise ConfigError(f"--max-time must be > 0, got {max_time}")
    scratch = None
    if out is None:
        scratch = tempfile.TemporaryDirectory(prefix="pepper-run-")
        out_dir = Path(scratch.name)
        gif = False
    else:
        out_dir = out
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create output directory {out_dir}: {exc.strerror}") from None
    try:
        return _run_mission(
            config, seed, method, out_dir, out is not None, perception, gif, quiet, max_time,
            remove_box_at, viewer, world_overrides or {}, on_tick,
        )  # fmt: skip
    finally:
        if scratch is not None:
            scratch.cleanup()


def _run_mission(
    config: Config,
    seed: int,
    method: str,
    out: Path,
    write: bool,
    perception: str,
    gif: bool,
    quiet: bool,
    max_time: float,
    remove_box_at: float | None,
    viewer_on: bool,
    world_overrides: dict[str, Any],
    user_tick: Any,
) -> dict[str, Any]:
    from behaviours.common import reset_blackboard
    from core.frames import inv, pose_error
    from pepper_task.delivery import build_delivery_modules
    from pepper_task.modules import build_modules
    from perception.hand_tracker import HandTracker
    from servo.kinematics import KinematicModel
    from sim.ground_truth import GroundTruth
    from sim.handover import PersonHandover
    from sim.robot import SimRobot
    from trees.mission import build_mission_tree
    from trees.runner import run_tree

    wall0 = time.perf_counter()
    world = make_world(config.world, seed, **world_overrides)
    robot = SimRobot(world)
    truth = GroundTruth(world)  # evaluation only (and the --perception truth test mode)
    handover = PersonHandover(world)
    model = KinematicModel(controller_calibration(seed, config.world.calibration_scale))
    servo = config.servo
    if perception == "truth":
        from pepper_task.truth_perception import TruthBoxTracker, TruthHandTracker

        box_tracker: Any = TruthBoxTracker(truth)
        hand_tracker: Any = TruthHandTracker(truth)
    else:
        from perception.box_tracker import BoxTracker

        box_tracker = BoxTracker()
        hand_tracker = HandTracker(robot.camera_intrinsics("CameraBottom"))
    mission = build_modules(robot, model, servo, box_tracker, hand_tracker, method=method)
    # stage 6 (pepper_task/delivery.py); the retract confirms the release by vision with a
    # box tracker of its own on the release camera (the person holds the box up ahead)
    delivery_cfg = config.delivery.delivery_config()
    delivery = build_delivery_modules(
        robot,
        model,
        box_tracker=release_box_tracker(delivery_cfg, perception, truth),
        config=delivery_cfg,
    )
    modules = delivery.into(mission.modules, open_loop_reach=mission.open_loop, look=mission.look)
    reset_blackboard()
    root = build_mission_tree(modules, config.tree, open_loop=method == "openloop")
    root.setup_with_descendants()
    if write:
        _write_tree(root, out)
    recorder = _Recorder(out, robot, mission, quiet, gif)
    evaluation: dict[str, Any] = {}
    grasp_watch = _GraspWatch()

    def evaluate() -> dict[str, Any]:
        above = float(truth.box_height_above_table())
        grasp_watch.update(robot.time, above)
        return {
            "box_z": round(float(truth.wMo[2, 3]), 4),
            "taken": handover.taken,
            "person_d": round(float(np.hypot(*truth.bMp[:2, 3])), 3),
        }

    recorder.evaluate = evaluate
    oMhd = mission.modules.hand_servo.servo.oMhd  # type: ignore[attr-defined]
    context = {
        "world": world,
        "robot": robot,
        "mission": mission,
        "delivery": delivery,
        "truth": truth,
    }

    def on_tick(tree: py_trees.behaviour.Behaviour, tick: int) -> None:
        recorder(tree, tick)
        if remove_box_at is not None and robot.time >= remove_box_at:
            if "box_removed_at" not in evaluation:
                world.set_box_pose(np.array([5.0, -5.0, 0.05]), 0.0)
                evaluation["box_removed_at"] = robot.time
        st = recorder.stages.get("hand_servo", {})
        if st.get("status") == "RUNNING" or "hand_truth" not in evaluation:
            cMo, cMh = truth.cMo, truth.cMh
            t_err, r_err = pose_error(inv(cMo @ oMhd) @ cMh, np.eye(4))
            evaluation["hand_truth"] = (t_err, r_err)
        if user_tick is not None:
            user_tick(tree, tick, context)

    viewer = None
    why_not = viewer_unavailable() if viewer_on else ""
    if why_not:
        print(f"pepper-task: viewer unavailable ({why_not}); running headless", file=sys.stderr)
    elif viewer_on:
        try:
            import mujoco.viewer

            viewer = mujoco.viewer.launch_passive(world.model, world.data)
            world.add_pre_step(lambda w: viewer.sync() if viewer.is_running() else None)
        except Exception as exc:
            print(f"pepper-task: viewer unavailable ({exc}); running headless", file=sys.stderr)
    failure: str | None = None
    outcome = None
    try:
        outcome = run_tree(root, robot, config.tree.tick_rate_hz, max_time, on_tick)
        if not outcome.succeeded:
            failure = outcome.reason or "mission failed"
            if outcome.status == Status.RUNNING:
                failure = f"max time {max_time:g} s reached" + (
                    f" ({outcome.reason})" if outcome.reason else ""
                )
    except Exception as exc:
        robot.stop()
        failure = f"{type(exc).__name__}: {exc}"
        if write:
            (out / "traceback.txt").write_text(traceback.format_exc())
    finally:
        robot.stop()
        recorder.close()
        if viewer is not None:
            viewer.close()
    # --- evaluation against the simulator's truth (report only)
    box_z = float(truth.wMo[2, 3])
    delivered = bool(handover.taken and box_z > 0.3)
    success = bool(outcome is not None and outcome.succeeded and delivered)
    if outcome is not None and outcome.succeeded and not delivered:
        failure = "tree succeeded but the person did not get the box"
    retries = outcome.retries if outcome is not None else {}
    stages = []
    k = recorder.keys
    failure_stage: str | None = None
    for label, _node in STAGE_NODES:
        rec = recorder.stages.get(label, {"start": None, "end": None, "status": "INVALID"})
        status = rec["status"] if rec["start"] is not None else "NOT_RUN"
        if status == "RUNNING" and outcome is not None and outcome.status != Status.RUNNING:
            status = "INTERRUPTED"
        entry: dict[str, Any] = {
            "name": label,
            "status": status,
            "sim_time_s": (
                None
                if rec["start"] is None
                else round((rec["end"] if rec["end"] is not None else robot.time) - rec["start"], 3)
            ),
            "retries": int(sum(retries.get(r, 0) for r in STAGE_RETRIES.get(label, ()))),
        }
        if status in ("FAILURE", "RUNNING", "INTERRUPTED") and not success:
            failure_stage = label
        if label == "base_servo":
            tn, th = recorder.value(k.BASE_SERVO_T), recorder.value(k.BASE_SERVO_THETA)
            entry["final_t_mm"] = None if not math.isfinite(tn) else round(1000 * tn, 2)
            entry["final_r_deg"] = None if not math.isfinite(th) else round(math.degrees(th), 3)
        if label == "hand_servo":
            tn, th = recorder.value(k.HAND_SERVO_T), recorder.value(k.HAND_SERVO_THETA)
            entry["final_t_mm"] = None if not math.isfinite(tn) else round(1000 * tn, 2)
            entry["final_r_deg"] = None if not math.isfinite(th) else round(math.degrees(th), 3)
            if "hand_truth" in evaluation:
                te, re = evaluation["hand_truth"]
                entry["truth_t_mm"] = round(1000 * te, 2)
                entry["truth_r_deg"] = round(math.degrees(re), 3)
        stages.append(entry)
    if failure_stage is None and not success:
        ran = [s["name"] for s in stages if s["status"] != "NOT_RUN"]
        failure_stage = ran[-1] if ran else STAGE_NODES[0][0]
    hand_truth = evaluation.get("hand_truth")
    ran_hand = recorder.stages.get("hand_servo", {}).get("start") is not None
    report: dict[str, Any] = {
        "success": success,
        "seed": seed,
        "method": method,
        "perception": perception,
        "sim_time_s": round(robot.time, 3),
        "wall_time_s": round(time.perf_counter() - wall0, 2),
        "failure_reason": None if success else (failure or "mission failed"),
        "failure_stage": None if success else failure_stage,
        "grasp_success": grasp_watch.success_at is not None,
        "delivery_success": delivered,
        "time_to_grasp_s": (
            None if grasp_watch.success_at is None else round(grasp_watch.success_at, 3)
        ),
        "time_to_deliver_s": (
            None if handover.taken_at is None else round(float(handover.taken_at), 3)
        ),
        "final_t_mm": (
            round(1000 * hand_truth[0], 2) if hand_truth is not None and ran_hand else None
        ),
        "final_r_deg": (
            round(math.degrees(hand_truth[1]), 3) if hand_truth is not None and ran_hand else None
        ),
        "retries": int(sum(retries.values())),
        "retries_per_recovery": retries,
        "calibration": calibration_summary(model.calibration),
        "stages": stages,
        "timeouts": outcome.timeouts if outcome is not None else {},
        "robot_stopped": bool(robot.is_stopped()),
        "release_check": release_report(delivery.retract),
        "episode": {
            "box_xyyaw": [round(float(v), 4) for v in world.episode.box_xyyaw],
            "robot_xyyaw": [round(float(v), 4) for v in world.episode.robot_xyyaw],
            "light": round(float(world.episode.light), 4),
            "person": world.config.person,
        },
        "evaluation": {
            "box_delivered_to_person": delivered,
            "handover_time_s": handover.taken_at,
            "box_height_m": round(box_z, 4),
            "box_height_above_table_m": round(truth.box_height_above_table(), 4),
            "box_removed_at_s": evaluation.get("box_removed_at"),
            "calibration": repr(model.calibration),
        },
        "ticks": outcome.ticks if outcome is not None else None,
    }
    world.close()
    report["wall_time_s"] = round(time.perf_counter() - wall0, 2)
    if write:
        # The report first, so that a failing plot or GIF never loses it; then again with them.
        (out / "report.json").write_text(json.dumps(report, indent=2))
        from pepper_task.plots import write_plots

        try:
            report["plots"] = write_plots(out, recorder, STAGE_NODES)
        except Exception as exc:
            report["plots_error"] = str(exc)
        if recorder.frames:
            from pepper_task.video import write_gif

            try:
                write_gif(out / "camera.gif", recorder.frames)
            except Exception as exc:
                report["gif_error"] = str(exc)
        report["wall_time_s"] = round(time.perf_counter() - wall0, 2)
        (out / "report.json").write_text(json.dumps(report, indent=2))
    return report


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
        quiet=args.quiet,
        max_time=args.max_time,
        remove_box_at=args.remove_box_at,
        viewer=args.viewer,
    )


def main(args: argparse.Namespace) -> int:
    """Run, print a summary, exit 0 delivered / 1 failed."""
    report = run(args)
    print(
        f"pepper-task run: {'SUCCESS' if report['success'] else 'FAILURE'} in "
        f"{report['sim_time_s']:.1f} s sim, {report['wall_time_s']:.1f} s wall"
        + ("" if report["success"] else f": {report['failure_reason']}")
    )
    for s in report["stages"]:
        extra = ""
        if s.get("final_t_mm") is not None:
            extra = f"  final |t| {s['final_t_mm']:.1f} mm, theta {s['final_r_deg']:.2f} deg"
        print(
            f"  {s['name']:<15} {s['status']:<8} {s['sim_time_s']} s  retries {s['retries']}{extra}"
        )
    print(f"  report: {args.out / 'report.json'}")
    return 0 if report["success"] else 1
