"""``pepper-task bench person``: people perception and following in the MuJoCo world.

Each trial is one seeded episode (``sim.world.World``) with a walking person. The robot
searches by turning in place until the tracker has a person, then runs the follow servo on the
tracked person (:class:`pepper_task.person_follower.PersonFollower`: depth camera ->
:class:`perception.people.PeopleDetector` -> :class:`perception.people_tracker.PeopleTracker`
-> :class:`servo.follow.FollowServo`).
Measured against the simulator's truth (allowed here, in a benchmark):

- ``detection_rate``: depth frames with the person fully in view at 1-4 m in which a
  detection lies within 0.3 m of the true person, over all such frames;
- ``position_err_m_median``: median horizontal error of those detections [m];
- ``follow_distance_err_m_median``: median ``|d - Z*|`` once the servo first converged [m];
- ``min_distance_m``: smallest true robot-person distance while following [m];
- ``handover_ready_rate``: trials in which the person was judged still while the robot stood
  within 0.3 m of ``Z*`` facing the person (within 10 deg): the moment delivery would start;
- ``delivery_success_rate``: ``null`` here: this bench runs no arm and no box, so it cannot tell
  whether a box reached the person; the mission benchmark measures delivery.

Trials run in ``--jobs`` worker processes (spawned, one GL context each); the per-trial table
and the summary are printed. The depth camera's mount ``bMc`` is read from the simulator
(the head does not move during following); a controller takes it from ``servo.kinematics``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from pepper_task.errors import ConfigError

HELP = "measure people detection and person following in the simulated world"

SCENARIOS = ("static", "straight", "turning", "stopping")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int, default=4, help="number of episodes (default 4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument("--duration", type=float, default=40.0, help="simulated s per trial")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")


def _in_view(bMp: np.ndarray, bMc: np.ndarray, half_fov: float) -> bool:
    """Person (body axis) at 1-4 m and its +-0.35 m width inside the horizontal field."""
    d = float(np.hypot(*(bMp[:2, 3] - bMc[:2, 3])))
    if not 1.0 <= d <= 4.0:
        return False
    p_c = np.linalg.inv(bMc) @ np.array([bMp[0, 3], bMp[1, 3], 1.2, 1.0])
    if p_c[2] <= 0.0:
        return False
    return abs(math.atan2(p_c[0], p_c[2])) + math.atan2(0.35, d) < half_fov


def run_trial(seed: int, scenario: str, duration: float) -> dict:
    """One episode; returns the raw per-trial measurements."""
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()  # a spawned worker imports mujoco afresh
    from pepper_task.person_follower import PersonFollower
    from perception.people_tracker import PersonStillDetector
    from sim.ground_truth import GroundTruth
    from sim.robot import SimRobot
    from sim.world import World, WorldConfig

    world = World(WorldConfig(seed=seed, person=scenario))
    try:
        robot = SimRobot(world)
        truth = GroundTruth(world)
        follower = PersonFollower(robot)
        servo = follower.servo
        still = PersonStillDetector()
        in_view = hits = 0
        pos_err: list[float] = []
        follow_err: list[float] = []
        distances: list[float] = []
        converged_once = ready = False
        final_status, final_reason = "searching", ""
        K = robot.camera_intrinsics("CameraDepth")
        half_fov = math.atan(min(K.u0, K.width - K.u0) / K.px)  # [rad]
        while robot.time < duration:
            bMc = truth.relative("b", "c_depth")
            out = follower.step(bMc)
            robot.set_base_velocity(*out.base_velocity)
            final_status, final_reason = out.status, out.reason
            bMp = truth.bMp
            if out.detection is not None:
                if _in_view(bMp, bMc, half_fov):
                    in_view += 1
                    errs = [
                        float(np.hypot(*(d.position_b[:2] - bMp[:2, 3])))
                        for d in out.detection.detections
                    ]
                    if errs and min(errs) < 0.3:
                        hits += 1
                        pos_err.append(min(errs))
            if out.command is not None:
                d_true = float(np.hypot(bMp[0, 3], bMp[1, 3]))
                distances.append(d_true)
                converged_once = converged_once or out.command.converged
                if converged_once:
                    follow_err.append(abs(d_true - servo.config.desired_distance_m))
                target = follower.tracker.track(out.target_id)
                speed = target.speed if target is not None else math.nan
                is_still = still.update(speed, robot.time)
                facing = abs(math.atan2(bMp[1, 3], bMp[0, 3])) < math.radians(10.0)
                if is_still and facing and abs(d_true - servo.config.desired_distance_m) < 0.3:
                    ready = True
            robot.advance()
        robot.stop()
    finally:
        world.close()
    return {
        "seed": seed,
        "scenario": scenario,
        "frames_in_view": in_view,
        "frames_detected": hits,
        "position_err_m": pos_err,
        "follow_err_m": follow_err,
        "min_distance_m": min(distances) if distances else math.nan,
        "handover_ready": ready,
        "final_status": final_status,
        "final_reason": final_reason,
    }


def _trial_job(job: tuple[int, str, float]) -> dict:
    return run_trial(*job)


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def main(args: argparse.Namespace) -> int:
    if args.trials < 1 or not args.duration > 0.0 or args.jobs < 1:
        raise ConfigError("--trials and --jobs must be >= 1 and --duration > 0")
    jobs = [
        (args.seed + i, SCENARIOS[i % len(SCENARIOS)], float(args.duration))
        for i in range(args.trials)
    ]
    if args.jobs == 1 or len(jobs) == 1:
        trials = [_trial_job(j) for j in jobs]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(min(args.jobs, len(jobs))) as pool:
            trials = pool.map(_trial_job, jobs)
    for i, trial in enumerate(trials):
        seed = trial["seed"]
        print(
            f"trial {i} seed {seed} {trial['scenario']:9s} "
            f"detected {trial['frames_detected']}/{trial['frames_in_view']} "
            f"pos_err_med {_median(trial['position_err_m']):.3f} m "
            f"follow_err_med {_median(trial['follow_err_m']):.3f} m "
            f"min_d {trial['min_distance_m']:.2f} m handover-ready {trial['handover_ready']} "
            f"status {trial['final_status']}"
        )
    in_view = sum(t["frames_in_view"] for t in trials)
    mins = [t["min_distance_m"] for t in trials if math.isfinite(t["min_distance_m"])]
    summary = {
        "trials": args.trials,
        "seed": args.seed,
        "duration_s": args.duration,
        "detection_rate": sum(t["frames_detected"] for t in trials) / in_view if in_view else 0.0,
        "position_err_m_median": _median([e for t in trials for e in t["position_err_m"]]),
        "follow_distance_err_m_median": _median([e for t in trials for e in t["follow_err_m"]]),
        "min_distance_m": min(mins) if mins else math.nan,
        "handover_ready_rate": sum(t["handover_ready"] for t in trials) / len(trials),
        "delivery_success_rate": None,
        "per_trial": [
            {k: v for k, v in t.items() if k not in ("position_err_m", "follow_err_m")}
            for t in trials
        ],
    }
    for key in (
        "detection_rate",
        "position_err_m_median",
        "follow_distance_err_m_median",
        "min_distance_m",
        "handover_ready_rate",
    ):
        print(f"{key:30s} {summary[key]:.3f}")
    print(f"{'delivery_success_rate':30s} n/a (no arm or box in this bench: see bench mission)")
    if args.out is not None:
        args.out.write_text(json.dumps(summary, indent=2))
    return 0
