"""``pepper-task bench person``: people perception, person following and box delivery.

Trial ``i`` runs seed ``S + i`` with person scenario ``scenarios[i % len(scenarios)]``
(``--scenarios``, default ``SCENARIOS``) and is two seeded
episodes of the MuJoCo world, one after the other in the same worker:

1. **follow** (``sim.world.World``, ``--duration`` s): the robot searches by turning in place
   until the tracker has a person, then runs the follow servo on the tracked person
   with the mission's own stage-6 modules (:class:`MissionFollower`: the person target
   :class:`perception.person_target.PersonTarget` -- depth camera ->
   :class:`perception.people.PeopleDetector` -> :class:`perception.people_tracker.PeopleTracker`
   -- and the hand-over law :class:`servo.handover.HandoverFollowLaw`, ``Z* = 1.2 m``, thesis
   A.5, then the approach to the hand-over distance once the person stands still in zone 1;
   the person search while nobody is visible). No arm, no box: this episode measures
   perception and following alone.
2. **deliver** (the mission's world, :func:`pepper_task.mission.make_world`): the box is
   grasped and lifted by :func:`pepper_task.scripted.scripted_grasp` (set-up, reads the simulator's
   truth), the head is put where stages 1-5 leave it, then the mission's own ``6 Deliver``
   subtree (:func:`trees.stages.build_stage` of the stage table's "deliver") runs on the stage-6
   modules of :func:`pepper_task.wiring.build_mission` with the mission's
   ``[delivery]`` and ``[tree]`` settings, until it ends or its stage timeout. The simulated
   person takes the box when it is released within reach (:class:`sim.handover.PersonHandover`).

The simulated person gives way to the robot as pedestrians do (:class:`sim.person.Pedestrian`);
``--blind-walkers`` makes them walk their path whatever is on it (the worst case: a person
walking back through the robot at up to 1 m/s, faster than the base).

Measured against the simulator's truth (allowed here, in a benchmark):

- ``detection_rate`` (follow): depth frames with the person fully in view at 1-4 m in which
  a detection lies within 0.3 m of the true person, over all such frames;
- ``position_err_m_median`` (follow): median horizontal error of those detections [m];
- ``follow_distance_err_m_median`` (follow): median ``|d - Z*|`` once the servo first
  converged in the law's current phase, ``Z*`` that phase's (1.2 m following, the hand-over
  distance in the approach) [m]; ``follow_distance_err_m_max``: the largest of them over every
  trial [m];
- ``min_distance_m`` (follow): smallest true robot-person distance while following [m];
- ``delivery_success_rate`` (deliver): trials whose box ended with the person (taken by the
  person and held there, above ``HandoverConfig.min_height``, not on the floor) over all
  trials;
- ``delivery_time_s_median`` (deliver): median time from the start of stage 6 until the
  person took the box, over delivered trials [s];
- ``delivery_min_distance_m`` (deliver): smallest true base-to-person distance (floor point,
  horizontal) during stage 6 over all trials [m];
- ``deliver_stage_success_rate`` (deliver): trials in which the ``6 Deliver`` subtree itself
  returned SUCCESS (the box can be with the person while a later leaf, e.g. the retract,
  failed).

The controllers never read the truth: the truth sets the delivery scene up (scripted grasp),
provides the labelled test-mode box and hand trackers of the grasp watch (the mission's
``--perception truth``; its grasp reference is the scripted grasp, not the hand servo's
``oMhd``) and scores the outcome. The retract's release check runs on a real box tracker
(CameraTop), as in ``pepper-task run``. Trials run in ``--jobs`` fresh worker processes (one GL
context each), or as Ray tasks with ``--executor ray`` (:mod:`pepper_task.bench.ray_executor`);
each trial depends only on its seed and the options. The per-trial table and
the summary are printed; ``--out`` gets the JSON.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import ConfigError
from pepper_task.bench.jobs import add_executor_arguments, executor_from_args, median, run_jobs
from pepper_task.bench.profile import add_realism_argument, realism_overrides, realism_record

HELP = "measure people detection, person following and box delivery in the simulated world"

SCENARIOS = ("static", "straight", "turning", "stopping")
WALKS = ("static", "straight", "turning", "stopping", "leave_and_return")  # --scenarios choices
FLOOR_BOX_Z = 0.2  # [m] a box centre below this lies on the floor (half height 0.05 m)
NEAR_M = 0.6  # [m] the follow servo's safety distance: walkers nearer are counted


def _config(config_path: Path | None, overrides: dict[str, Any] | None) -> Any:
    """The mission configuration of a trial: the file (or the defaults) with the bench's
    overrides (``--realism``, ``--no-safety``)."""
    from pepper_task.config import load_config, with_overrides

    config = load_config(config_path)
    return with_overrides(config, overrides) if overrides else config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int, default=8, help="number of trials (default 8)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial")
    parser.add_argument(
        "--duration", type=float, default=40.0, help="simulated s of each follow episode"
    )
    parser.add_argument(
        "--deliver-time",
        type=float,
        default=None,
        help="simulated s budget of each delivery (default: the config's tree.timeouts.deliver)",
    )
    parser.add_argument(
        "--config", type=Path, default=None, help="mission TOML (default: built-in defaults)"
    )
    parser.add_argument(
        "--scenarios",
        default=",".join(SCENARIOS),
        help=f"comma-separated person scenarios cycled over the trials, of {', '.join(WALKS)} "
        f"(default {','.join(SCENARIOS)})",
    )
    parser.add_argument(
        "--blind-walkers",
        action="store_true",
        help="the person does not give way to the robot (worst case)",
    )
    parser.add_argument(
        "--no-safety",
        action="store_true",
        help="without the base's safety layer (servo/safety.py; on by default)",
    )
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    add_executor_arguments(parser)
    add_realism_argument(parser)


def _in_view(bMp: np.ndarray, bMc: np.ndarray, half_fov: float) -> bool:
    """Person (body axis) at 1-4 m and its +-0.35 m width inside the horizontal field."""
    d = float(np.hypot(*(bMp[:2, 3] - bMc[:2, 3])))
    if not 1.0 <= d <= 4.0:
        return False
    p_c = np.linalg.inv(bMc) @ np.array([bMp[0, 3], bMp[1, 3], 1.2, 1.0])
    if p_c[2] <= 0.0:
        return False
    return abs(math.atan2(p_c[0], p_c[2])) + math.atan2(0.35, d) < half_fov


@dataclass(frozen=True)
class FollowStep:
    """One control step of :class:`MissionFollower`."""

    status: str  # "searching", "not_found", or the law's "<phase>:<servo status>[:coasting]"
    reason: str
    base_velocity: tuple[float, float, float]  # (vx [m/s], vy [m/s], wz [rad/s]) to apply
    joint_velocities: dict[str, float]  # head [rad/s] to apply
    observation: Any  # perception.person_target.PersonObservation
    detection: Any = None  # PeopleDetectionResult of a depth frame processed in this step
    desired_distance_m: float = math.nan  # [m] Z* of the law's phase (NaN while searching)
    converged: bool = False

    @property
    def failed(self) -> bool:
        """True once the search is exhausted (nobody found)."""
        return self.status == "not_found"


class MissionFollower:
    """The mission's stage-6 following without its tree: the person target, the hand-over law
    and the person search of :func:`pepper_task.wiring.build_delivery`, composed as the
    ``6 Deliver`` subtree composes them.

    Each new bottom-camera frame clocks the target (``TrackPerson``); while it is "visible"
    the law steps on its ``cMp`` (``FollowPerson``), otherwise the search turns the base
    (``Search``), exhausted after ``DeliveryConfig.search_turns`` turns (``not_found``). The
    caller applies the twist and the head velocities.
    """

    def __init__(self, robot: Any, model: Any, config: Any = None) -> None:
        from pepper_task.wiring import build_delivery
        from servo.handover import DeliveryConfig
        from servo.motion_config import MotionsConfig

        self.robot = robot
        cfg = config if config is not None else DeliveryConfig()
        stage6 = build_delivery(robot, model, cfg, MotionsConfig())
        self.target, self.law, self.search = (
            stage6.person_tracker,
            stage6.follow,
            stage6.person_search,
        )
        self._seq = -1
        self._search_since: float | None = None

    def step(self) -> FollowStep:
        """One control step (see the class docstring)."""
        robot = self.robot
        frame = robot.camera_frame("CameraBottom")
        detection = None
        if frame is not None and frame.seq != self._seq:
            self._seq = frame.seq
            self.target.track(frame.image, frame.intrinsics, frame.stamp)
            detection = self.target.detection
        obs = self.target.last
        if obs.status == "visible":
            self._search_since = None
            out = self.law.step(obs.cMp)
            return FollowStep(
                self.law.last_status,
                obs.reason,
                tuple(out.base_velocity),  # type: ignore[arg-type]
                dict(out.joint_velocities),
                obs,
                detection,
                self.law.servo.config.desired_distance_m,
                bool(out.converged),
            )
        if self._search_since is None:
            self._search_since = float(robot.time)
        elapsed = float(robot.time) - self._search_since
        names = list(self.search.joint_names)
        q = dict(zip(names, (float(v) for v in robot.joint_positions(names))))
        cmd = self.search.step(elapsed, q)
        status = "not_found" if cmd.done else "searching"
        why = f"{obs.reason}; searched for {elapsed:.2f} s"
        return FollowStep(
            status, why, tuple(cmd.base_velocity), dict(cmd.joint_velocities), obs, detection
        )  # type: ignore[arg-type]


def run_follow_trial(
    seed: int,
    scenario: str,
    duration: float,
    blind: bool = False,
    config_path: Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Follow-only episode of ``duration`` [s]; returns the raw measurements.

    ``blind``: the person walks their path without giving way to the robot. The follower is
    the mission's (:class:`MissionFollower`, the ``[delivery]`` settings of ``config_path``)
    on the controller's model, drawn as ``pepper-task run`` draws it.
    """
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()  # a spawned worker imports mujoco afresh
    from pepper_task.mission import controller_calibration, controller_robot
    from servo.kinematics import KinematicModel
    from sim.camera_intrinsics import apply_calibration
    from sim.ground_truth import GroundTruth
    from sim.person import YieldConfig
    from sim.robot import SimRobot
    from sim.world import INTRINSICS, World, WorldConfig

    config = _config(config_path, overrides)
    world = World(
        WorldConfig(seed=seed, person=scenario, person_yield=YieldConfig(enabled=not blind))
    )
    try:
        calibration = controller_calibration(seed, config.world.calibration_scale)
        apply_calibration(world, calibration, INTRINSICS)  # the real cameras, as in a run
        robot, _ = controller_robot(SimRobot(world), config, seed)
        truth = GroundTruth(world)
        model = KinematicModel(calibration)
        follower = MissionFollower(robot, model, config.delivery.delivery_config())
        in_view = hits = 0
        pos_err: list[float] = []
        follow_err: list[float] = []
        distances: list[float] = []
        phase, converged_once = "", False  # the law's phase; converged since entering it
        final_status, final_reason = "searching", ""
        K = robot.camera_intrinsics("CameraDepth")
        half_fov = math.atan(min(K.u0, K.width - K.u0) / K.px)  # [rad]
        while robot.time < duration:
            bMcz = truth.relative("b", "c_depth")  # evaluation only
            out = follower.step()
            robot.set_joint_velocities(out.joint_velocities)
            robot.set_base_velocity(*out.base_velocity)
            final_status, final_reason = out.status, out.reason
            bMp = truth.bMp
            if out.detection is not None and _in_view(bMp, bMcz, half_fov):
                in_view += 1
                errs = [
                    float(np.hypot(*(d.position_b[:2] - bMp[:2, 3])))
                    for d in out.detection.detections
                ]
                if errs and min(errs) < 0.3:
                    hits += 1
                    pos_err.append(min(errs))
            if out.observation.status == "visible":
                d_true = float(np.hypot(bMp[0, 3], bMp[1, 3]))
                distances.append(d_true)
                now_phase = out.status.split(":")[0]
                converged_once = now_phase == phase and converged_once
                phase = now_phase
                converged_once = converged_once or out.status.endswith(":converged")
                if converged_once:
                    follow_err.append(abs(d_true - out.desired_distance_m))
            robot.advance()
        robot.stop()
    finally:
        world.close()
    return {
        "frames_in_view": in_view,
        "frames_detected": hits,
        "position_err_m": pos_err,
        "follow_err_m": follow_err,
        "min_distance_m": min(distances) if distances else math.nan,
        "final_status": final_status,
        "final_reason": final_reason,
        "safety_limited_s": _limited_s(robot),
    }


def _limited_s(robot: Any) -> float:
    """[s] control periods in which the safety layer limited the base (0 without it)."""
    return float(getattr(robot, "limited_periods", 0)) * float(robot.control_dt)


def _delivery_modules(robot: Any, truth: Any, config: Any, seed: int) -> Any:
    """The mission's modules for the delivery episode: the controller's model drawn as
    ``pepper-task run`` draws it, the labelled truth test-mode box and hand trackers of the
    grasp watch (its reference: the scripted grasp, taken at the first comparison) and a
    real box tracker for the release check."""
    from pepper_task.mission import controller_calibration, release_box_tracker
    from pepper_task.truth_perception import TruthBoxTracker, TruthHandTracker
    from pepper_task.wiring import Settings, Trackers, build_mission, with_scripted_grasp_reference
    from servo.kinematics import KinematicModel

    model = KinematicModel(controller_calibration(seed, config.world.calibration_scale))
    settings = Settings.of(config)
    release = release_box_tracker(settings.delivery, "real", truth)
    trackers = Trackers(TruthBoxTracker(truth), TruthHandTracker(truth), release)
    return with_scripted_grasp_reference(build_mission(robot, model, settings, trackers))


def run_delivery_trial(
    seed: int,
    scenario: str,
    config_path: Path | None = None,
    max_time: float | None = None,
    blind: bool = False,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Scripted lifted box, then the mission's ``6 Deliver`` subtree; returns the outcome.

    ``max_time`` [s] bounds the stage (default: the config's ``tree.timeouts.deliver``, which
    the subtree's own :class:`~trees.timeout.SimTimeout` enforces as well).
    """
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()

    import py_trees

    from behaviours.common import reset_blackboard
    from pepper_task.mission import controller_robot, make_world
    from pepper_task.scripted import scripted_grasp
    from sim.ground_truth import GroundTruth
    from sim.handover import PersonHandover
    from sim.robot import SimRobot
    from trees.clock import robot_clock
    from trees.runner import run_tree
    from trees.stages import StageContext, build_stage

    config = _config(config_path, overrides)
    tree_cfg = config.tree
    budget = float(max_time) if max_time is not None else float(tree_cfg.timeouts.deliver)
    from sim.person import YieldConfig

    world = make_world(
        config.world, seed, person=scenario, person_yield=YieldConfig(enabled=not blind)
    )
    try:
        inner, truth = SimRobot(world), GroundTruth(world)
        robot, _ = controller_robot(inner, config, seed)  # the episode's physics drawn here
        handover = PersonHandover(world)
        grasp = scripted_grasp(inner, truth)  # set-up: the box lifted in the right hand
        robot.teleport(dict(getattr(config.servo, "head_posture", ())))  # after stages 1-5
        modules = _delivery_modules(robot, truth, config, seed)
        stage6 = build_stage("deliver", StageContext(modules, tree_cfg, robot_clock(robot)))
        reset_blackboard()
        stage6.setup_with_descendants()
        distances: list[float] = []
        t0 = robot.time
        outcome = run_tree(
            stage6,
            robot,
            tree_cfg.tick_rate_hz,
            budget,
            lambda _tree, _tick: distances.append(float(np.hypot(*truth.bMp[:2, 3]))),
        )
        py_trees.blackboard.Blackboard.clear()
        box_z = float(truth.wMo[2, 3])  # [m] box centre above the floor
        box_person = handover.box_distance()  # [m]
        held = box_z > handover.config.min_height and box_person <= handover.config.reach
        taken_at = handover.taken_at
    finally:
        world.close()
    return {
        "grasp_lift_m": grasp.lift_height,
        "delivered": bool(handover.taken and held),
        "deliver_time_s": (taken_at - t0) if taken_at is not None else math.nan,
        "deliver_min_distance_m": min(distances) if distances else math.nan,
        "deliver_final_distance_m": distances[-1] if distances else math.nan,
        "box_z_m": box_z,
        "box_on_floor": box_z < FLOOR_BOX_Z,
        "box_person_m": box_person,
        "deliver_status": outcome.status.name,
        "deliver_reason": outcome.reason,
        "deliver_stage_s": robot.time - t0,
        "follow_retries": int(outcome.retries.get("follow", 0)),
        "deliver_safety_limited_s": _limited_s(robot),
    }


def run_trial(
    seed: int,
    scenario: str,
    duration: float,
    config_path: Path | None = None,
    deliver_time: float | None = None,
    blind: bool = False,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One trial: the follow episode, then the delivery episode, of the same seed."""
    follow = run_follow_trial(seed, scenario, duration, blind, config_path, overrides)
    deliver = run_delivery_trial(seed, scenario, config_path, deliver_time, blind, overrides)
    return {"seed": seed, "scenario": scenario, **follow, **deliver}


def _trial_job(
    job: tuple[int, str, float, Path | None, float | None, bool, dict[str, Any]],
) -> dict[str, Any]:
    return run_trial(*job)


def _nan_median(values: Iterable[float]) -> float:
    """Median of the finite values, NaN when there are none (the JSON writes null)."""
    return median(values, empty=math.nan)  # type: ignore[return-value]


def _finite_max(values: Iterable[float]) -> float:
    v = [x for x in values if math.isfinite(x)]
    return max(v) if v else math.nan


def _finite_min(values: Iterable[float]) -> float:
    v = [x for x in values if math.isfinite(x)]
    return min(v) if v else math.nan


def summarize(trials: Sequence[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """The bench's summary of per-trial records (``run_trial``'s dicts).

    Rates: ``detection_rate = sum(detected) / sum(in_view)`` over all follow frames;
    ``delivery_success_rate = #delivered / #trials``; medians and minima skip NaN.
    """
    n = len(trials)
    if n == 0:
        raise ConfigError("no trials to summarise")
    in_view = sum(t["frames_in_view"] for t in trials)
    detected = sum(t["frames_detected"] for t in trials)
    delivered = [t for t in trials if t["delivered"]]
    return {
        **{k: meta[k] for k in ("trials", "seed", "duration_s") if k in meta},
        "detection_rate": detected / in_view if in_view else 0.0,
        "position_err_m_median": _nan_median(e for t in trials for e in t["position_err_m"]),
        "follow_distance_err_m_median": _nan_median(e for t in trials for e in t["follow_err_m"]),
        "follow_distance_err_m_max": _finite_max(e for t in trials for e in t["follow_err_m"]),
        "min_distance_m": _finite_min(t["min_distance_m"] for t in trials),
        "delivery_success_rate": len(delivered) / n,
        "delivery_time_s_median": _nan_median(t["deliver_time_s"] for t in delivered),
        "delivery_min_distance_m": _finite_min(t["deliver_min_distance_m"] for t in trials),
        "deliver_stage_success_rate": sum(t["deliver_status"] == "SUCCESS" for t in trials) / n,
        "boxes_on_floor": sum(bool(t["box_on_floor"]) for t in trials),
        # trials whose walker came nearer than the follow servo's 0.6 m safety distance
        "walkers_nearer_than_0_6_m": sum(t["min_distance_m"] < NEAR_M for t in trials),
        "deliver_walkers_nearer_than_0_6_m": sum(
            t["deliver_min_distance_m"] < NEAR_M for t in trials
        ),
        "safety_limited_s": sum(
            t.get("safety_limited_s", 0.0) + t.get("deliver_safety_limited_s", 0.0) for t in trials
        ),
        **{k: meta[k] for k in ("realism", "safety") if k in meta},
        "meta": meta,
        "per_trial": [
            {k: v for k, v in t.items() if k not in ("position_err_m", "follow_err_m")}
            for t in trials
        ],
    }


def _meta(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "trials": args.trials,
        "seed": args.seed,
        "duration_s": args.duration,
        "deliver_time_s": args.deliver_time,
        "config": str(args.config) if args.config is not None else None,
        "scenarios": list(_scenarios(args.scenarios)),
        "person_gives_way": not args.blind_walkers,
        "realism": realism_record(_config(args.config, _overrides(args)).realism),
        "safety": dict(vars(_config(args.config, _overrides(args)).safety)),
        "episodes": (
            "each trial = a follow-only episode (sim.world.World, --duration s, no arm/box: "
            "detection_rate, position_err_m_median, follow_distance_err_m_median, "
            "min_distance_m) then a delivery episode of the same seed (the mission's world, "
            "scripted lifted box, the mission's '6 Deliver' subtree and stage-6 modules: "
            "delivery_* keys, deliver_stage_success_rate, boxes_on_floor)"
        ),
        "delivered": (
            "sim.handover: the person took the box and holds it at the end (box centre above "
            "HandoverConfig.min_height, within reach of the person's axis)"
        ),
        "grasp_watch": (
            "tree.watch_grasp_while_delivering as configured, with the labelled truth test-mode "
            "box and hand trackers; grasp reference = the scripted grasp"
        ),
        "release_check": (
            "the retract confirms the release by vision (perception.release_check.ReleaseCheck) "
            "with a real box tracker on CameraTop, as pepper-task run wires stage 6"
        ),
    }


def _jsonable(value: Any) -> Any:
    """NaN -> None (strict JSON), numpy scalars -> Python, recursively."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _print_trial(i: int, t: dict[str, Any]) -> None:
    print(
        f"trial {i} seed {t['seed']} {t['scenario']:9s} "
        f"detected {t['frames_detected']}/{t['frames_in_view']} "
        f"pos_err_med {_nan_median(t['position_err_m']):.3f} m "
        f"follow_err_med {_nan_median(t['follow_err_m']):.3f} m "
        f"min_d {t['min_distance_m']:.2f} m | "
        f"delivered {t['delivered']} in {t['deliver_time_s']:.1f} s "
        f"min_d {t['deliver_min_distance_m']:.2f} m box_z {t['box_z_m']:.2f} m "
        f"stage6 {t['deliver_status']} {t['deliver_reason']}".rstrip()
    )


def _scenarios(text: str) -> tuple[str, ...]:
    """``--scenarios`` parsed and checked (one-line ConfigError)."""
    names = tuple(n.strip() for n in str(text).split(",") if n.strip())
    bad = [n for n in names if n not in WALKS]
    if not names or bad:
        raise ConfigError(f"--scenarios: unknown {bad or text!r}; choose from {', '.join(WALKS)}")
    return names


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The configuration overrides of ``--realism`` and ``--no-safety``."""
    out = realism_overrides(args)
    if getattr(args, "no_safety", False):
        out["safety.enabled"] = False
    return out


def main(args: argparse.Namespace) -> int:
    if args.trials < 1 or not args.duration > 0.0 or args.jobs < 1:
        raise ConfigError("--trials and --jobs must be >= 1 and --duration > 0")
    if args.deliver_time is not None and not args.deliver_time > 0.0:
        raise ConfigError("--deliver-time must be > 0")
    if args.config is not None:
        from pepper_task.config import load_config

        load_config(args.config)  # bad files fail here with one line, before any trial
    scenarios = _scenarios(args.scenarios)
    executor = executor_from_args(args)
    jobs = [
        (
            args.seed + i,
            scenarios[i % len(scenarios)],
            float(args.duration),
            args.config,
            args.deliver_time,
            bool(args.blind_walkers),
            _overrides(args),
        )
        for i in range(args.trials)
    ]
    # results in job order; one spawned process (or Ray task) per trial unless there is
    # one worker of the pool
    trials = run_jobs(
        _trial_job,
        jobs,
        args.jobs,
        desc="person trials",
        isolate=min(args.jobs, len(jobs)) > 1,
        executor=executor,
    )
    for i, trial in enumerate(trials):
        _print_trial(i, trial)
    summary = summarize(trials, _meta(args))
    for key in (
        "detection_rate",
        "position_err_m_median",
        "follow_distance_err_m_median",
        "follow_distance_err_m_max",
        "min_distance_m",
        "delivery_success_rate",
        "delivery_time_s_median",
        "delivery_min_distance_m",
        "deliver_stage_success_rate",
    ):
        print(f"{key:30s} {summary[key]:.3f}")
    print(f"{'boxes_on_floor':30s} {summary['boxes_on_floor']}")
    for key in ("walkers_nearer_than_0_6_m", "deliver_walkers_nearer_than_0_6_m"):
        print(f"{key:30s} {summary[key]}")
    print(f"{'safety_limited_s':30s} {summary['safety_limited_s']:.1f}")
    print(f"{'realism':30s} {summary['meta']['realism']['name']}")
    if args.out is not None:
        from pepper_task.outputs import write_result

        write_result(args.out, json.dumps(_jsonable(summary), indent=2, allow_nan=False))
    return 0
