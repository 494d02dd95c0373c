"""``pepper-task bench mission``: seeded whole-mission trials per method (issue #8).

Reproduces thesis table 8.1 (MoveIt 23.2 %, 5-DOF PBVS 20 %, 6-DOF PBVS 72 % grasp success)
in the MuJoCo world. Trial ``i`` of every method runs episode seed ``S + i``
(:func:`pepper_task.run_cmd.run_mission`): the box position and yaw on the table, the robot's
start pose (0.4-0.8 m from the box, up to 30 deg off its heading), the controller's
calibration error, the light level and the person's path all come from that seed and the
``[world]`` section of the configuration, so every method meets the same scenarios (a
paired comparison). ``openloop`` (Pinocchio IK, no visual feedback on the hand) stands for
the thesis's motion-planning column.

Each trial runs in a fresh process of its own (one task per child, forked from
``multiprocessing``'s fork server that has only imported the modules of
:data:`pepper_task.bench.jobs.PRELOAD`), so a trial's result depends on its seed and options
only, never on which worker ran it or in what order; BLAS/OpenMP threads are pinned to one
per process. With
``--executor ray`` every trial is a Ray task in a fresh worker process instead, on a local Ray
or on the cluster at ``--ray-address`` (:mod:`pepper_task.bench.ray_executor`), with the same
results. Results are sorted by (method, trial) before anything is written.

Written to ``--out``: ``trials.jsonl`` (one line per trial, :func:`trial_record`),
``summary.json`` (method -> rates with 95 % Wilson intervals, medians, real-time factor;
plus ``gain_sweep`` and ``meta``), ``summary.md`` (side by side with thesis tables 8.1 and
7.1), ``gain_sweep.json`` (:mod:`pepper_task.bench.servo` per gain set of table 7.1) and
the plots of :func:`pepper_task.bench.mission_report.write_plots`.

The simulator's truth is read only to score the trials (inside ``run_mission``'s evaluation
and the servo benchmark's); the controllers never see it with ``--perception real``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.errors import ConfigError, PepperTaskError
from pepper_task.bench.jobs import (
    Executor,
    add_executor_arguments,
    executor_from_args,
    run_jobs,
)
from pepper_task.bench.mission_report import markdown_report, summarise, write_plots
from pepper_task.bench.profile import add_realism_argument, realism_overrides, realism_record
from pepper_task.errors import AppError
from pepper_task.mission import controller_calibration
from pepper_task.report import calibration_summary
from trees.stages import METHODS

HELP = "seeded whole-mission trials per method against thesis table 8.1"

#: Gain sets of thesis table 7.1 swept on the hand PBVS (names of bench.servo.GAIN_SETS),
#: plus our tuned set for comparison.
SWEEP_GAINS: tuple[str, ...] = ("linf=0.02", "linf=0.07", "linf=0.1", "tuned")

#: Benchmark options that override one key of the configuration's ``[world]`` section.
RANGE_OPTIONS: dict[str, str] = {
    "box_x_range": "world.box_x_range",  # [m] box centre - table centre
    "box_y_range": "world.box_y_range",  # [m]
    "box_yaw_range": "world.box_yaw_range",  # [rad]
    "start_distance_range": "world.robot_distance_range",  # [m] base centre to box centre
    "start_approach_range": "world.robot_approach_range_deg",  # [deg]
    "start_bearing_range": "world.robot_bearing_range_deg",  # [deg]
    "light_range": "world.light_range",  # factor on the lights' diffuse colour
}

#: Record fields that measure the machine, not the simulation (left out of determinism checks).
WALL_FIELDS: tuple[str, ...] = ("wall_time_s", "cpu_time_s", "mission_wall_time_s")

# --------------------------------------------------------------------------------------------
# jobs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionTrial:
    """One seeded mission of one method."""

    method: str  # "pbvs6", "pbvs5" or "openloop"
    index: int  # trial number within the method (0-based)
    seed: int  # episode seed
    config: Any  # pepper_task.config.Config with the benchmark's overrides applied
    perception: str = "real"  # "truth" is the labelled TEST MODE
    max_time: float | None = None  # [s] simulated; None: config.mission.max_time
    out: str | None = None  # directory for the run's own files (None: none written)
    gif: bool = False
    faults: str | None = None  # "random": a seeded fault schedule (pepper_task/faults.py)


@dataclass(frozen=True)
class GainTrial:
    """One hand-servo trial of the table 7.1 gain sweep (:mod:`pepper_task.bench.servo`)."""

    gain: str  # key of bench.servo.GAIN_SETS
    index: int
    seed: int
    time_limit: float = 60.0  # [s] simulated hand-servo limit
    calibration_scale: float = 1.0


@dataclass
class Progress:
    """Running tally shown on the progress bar."""

    grasps: dict[str, int] = field(default_factory=dict)
    done: dict[str, int] = field(default_factory=dict)

    def add(self, result: Mapping[str, Any]) -> None:
        """Count one finished mission trial."""
        m = str(result.get("method"))
        self.done[m] = self.done.get(m, 0) + 1
        self.grasps[m] = self.grasps.get(m, 0) + int(bool(result.get("grasp_success")))

    def text(self) -> str:
        """``pbvs6 3/4 pbvs5 1/4`` (grasps / finished trials)."""
        return " ".join(f"{m} {self.grasps[m]}/{n}" for m, n in self.done.items())


# --------------------------------------------------------------------------------------------
# one trial
# --------------------------------------------------------------------------------------------


def _total_retries(value: Any) -> int:
    if isinstance(value, Mapping):
        return int(sum(int(v) for v in value.values()))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return int(value)
    return 0


def hand_error_at_camera_mm(calibration: Any, servo: Any) -> float:
    """Position error [mm] of the hand as the controller's model predicts it in the bottom
    camera, at the head and raise postures of ``servo`` (a servo.config.ServoConfig):

    .. math:: \\| {}^c t_h(\\hat q; \\hat\\theta) - {}^c t_h(q; \\theta) \\|

    (model with ``calibration`` against the exact model): one number for "how wrong the
    controller's kinematics are" where the hand servo works.
    """
    import numpy as np

    from servo.kinematics import KinematicModel

    exact, model = KinematicModel(), KinematicModel(calibration)
    posture = {**dict(servo.head_posture), **servo.arm_raise.posture_dict}
    q = exact.q_from(posture)
    a = exact.relative_pose("CameraBottom_optical", "r_gripper", q)
    b = model.relative_pose("CameraBottom_optical", "r_gripper", q)
    return float(1000.0 * np.linalg.norm(a[:3, 3] - b[:3, 3]))


def calibration_error(report: Mapping[str, Any], trial: MissionTrial) -> tuple[float | None, str]:
    """(value, unit) of the trial's calibration error for the plots.

    The controller's miscalibration is redrawn the way ``run_mission`` draws it (seed
    ``[seed, 11]``, ``world.calibration_scale``) and accepted only if it reproduces the
    report's ``calibration`` summary; then the value is :func:`hand_error_at_camera_mm`.
    Otherwise the report's largest joint offset [deg] is used.
    """
    summary = report.get("calibration")
    try:
        cal = controller_calibration(trial.seed, trial.config.world.calibration_scale)
        if isinstance(summary, Mapping) and calibration_summary(cal) == dict(summary):
            return round(hand_error_at_camera_mm(cal, trial.config.servo), 3), "mm"
    except (AttributeError, TypeError, ValueError, PepperTaskError):
        pass
    if isinstance(summary, Mapping) and "max_joint_offset_deg" in summary:
        return float(summary["max_joint_offset_deg"]), "deg (largest joint offset)"
    return None, "-"


def trial_record(
    report: Mapping[str, Any],
    trial: MissionTrial,
    wall_time: float,
    crashed: bool = False,
    cpu_time: float | None = None,
) -> dict[str, Any]:
    """One ``trials.jsonl`` line from a ``run_mission`` report (times of the machine:
    ``wall_time`` [s] and ``cpu_time`` [s] of the trial's process, all threads)."""
    cal, unit = (None, "-") if crashed else calibration_error(report, trial)
    stages = [
        {k: s.get(k) for k in ("name", "status", "sim_time_s", "retries")}
        for s in report.get("stages", [])
    ]
    return {
        "method": trial.method,
        "trial": trial.index,
        "seed": trial.seed,
        "grasp_success": bool(report.get("grasp_success")),
        "delivery_success": bool(report.get("delivery_success")),
        "success": bool(report.get("success")),
        "time_to_grasp_s": report.get("time_to_grasp_s"),
        "time_to_deliver_s": report.get("time_to_deliver_s"),
        # the bench's final hand error is against the simulator's truth (table 8.1)
        "final_t_mm": report.get("final_truth_t_mm"),
        "final_r_deg": report.get("final_truth_r_deg"),
        "retries": _total_retries(report.get("retries")),
        "failure_stage": report.get("failure_stage"),
        "failure_reason": report.get("failure_reason"),
        "sim_time_s": report.get("sim_time_s"),
        "wall_time_s": round(wall_time, 3),
        "cpu_time_s": None if cpu_time is None else round(cpu_time, 3),
        "calibration_error": cal,
        "calibration_error_unit": unit,
        "calibration": report.get("calibration"),
        "episode": report.get("episode"),
        "stages": stages,
        "crashed": crashed,
    }


def run_mission_trial(trial: MissionTrial) -> dict[str, Any]:
    """Run one mission (:func:`pepper_task.run_cmd.run_mission`) and return its record.

    An exception inside the mission is a failed, ``crashed`` trial, not a failed benchmark.
    """
    from pepper_task import run_cmd

    injector = None
    if trial.faults == "random":
        from pepper_task.faults import FaultInjector, random_schedule

        injector = FaultInjector(random_schedule(trial.seed))
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        report = run_cmd.run_mission(
            trial.config,
            trial.seed,
            method=trial.method,
            out=None if trial.out is None else Path(trial.out),
            perception=trial.perception,
            gif=trial.gif,
            video=trial.gif,  # pictures only when asked for (--gif): a campaign needs none
            quiet=True,
            max_time=trial.max_time,
            overwrite=True,  # the bench's own runs/ folder: a re-run replaces its trials
            on_tick=injector,
        )
        crashed = False
    except Exception as exc:  # recorded, the other trials go on
        report = {
            "failure_reason": f"crash: {type(exc).__name__}: {exc}",
            "failure_stage": None,
            "sim_time_s": None,
        }
        crashed = True
    record = trial_record(
        report, trial, time.perf_counter() - wall0, crashed, time.process_time() - cpu0
    )
    if injector is not None:
        on_disk = trial.out is None or (Path(trial.out) / "report.json").is_file()
        record["faults"] = {
            **injector.record(),
            "report_missing": crashed or "success" not in report or not on_disk,
            "robot_stopped": report.get("robot_stopped"),
        }
    return record


def run_gain_trial(trial: GainTrial) -> dict[str, Any]:
    """One hand trial of :mod:`pepper_task.bench.servo` (6-DOF, gain ``trial.gain``)."""
    from pepper_task.bench import servo as bench_servo

    config = bench_servo.TrialConfig(
        seed=trial.seed,
        dofs=bench_servo.CONFIGS["pbvs6"],
        gain=bench_servo.GAIN_SETS[trial.gain],
        time_limit=trial.time_limit,
        calibration_scale=trial.calibration_scale,
    )
    wall0 = time.perf_counter()
    out = bench_servo.run_hand_trial(config, trial.gain)
    out["gain_set"] = trial.gain
    out["trial"] = trial.index
    out["wall_time_s"] = round(time.perf_counter() - wall0, 3)
    return out


def fault_summary(records: Sequence[Mapping[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """``--faults``: success per method, crashes, trials with commands over a velocity
    limit, trials whose report is missing and trials that ended with the robot moving."""
    faulty = [r for r in records if "faults" in r or r.get("crashed")]
    per_method = {}
    for m in methods:
        mine = [r for r in faulty if r.get("method") == m]
        if mine:
            per_method[m] = {
                "trials": len(mine),
                "success_rate": sum(bool(r.get("success")) for r in mine) / len(mine),
                "grasp_rate": sum(bool(r.get("grasp_success")) for r in mine) / len(mine),
            }

    def count(test: Any) -> int:
        return sum(bool(test(r.get("faults") or {})) for r in faulty)

    return {
        "trials": len(faulty),
        "success": per_method,
        "crashes": sum(bool(r.get("crashed")) for r in faulty),
        "commands_over_limit_trials": count(lambda f: f.get("commands_over_limit", 0) > 0),
        "report_missing": sum(
            bool(r.get("crashed")) or bool((r.get("faults") or {}).get("report_missing"))
            for r in faulty
        ),
        "ended_moving": count(lambda f: f.get("robot_stopped") is False),
        "faults_applied": sum(len((r.get("faults") or {}).get("applied", [])) for r in faulty),
    }


def crash_record(job: MissionTrial | GainTrial, message: str) -> dict[str, Any]:
    """The record of a job whose worker process died or raised: a failed trial."""
    if isinstance(job, GainTrial):
        return {
            "seed": job.seed,
            "gain_set": job.gain,
            "trial": job.index,
            "converged": False,
            "law_converged": False,
            "time_to_1mm_1deg_s": None,
            "time_to_table_threshold_s": None,
            "final_t_m": math.nan,
            "final_r_deg": math.nan,
            "peak_joint_velocity_ratio": 0.0,
            "residual_velocity": 0.0,
            "grasp": {"success": False},
            "crashed": True,
            "error": message,
        }
    report = {"failure_reason": f"crash: {message}", "failure_stage": None, "sim_time_s": None}
    return trial_record(report, job, 0.0, crashed=True)


def run_job(job: MissionTrial | GainTrial) -> dict[str, Any]:
    """Worker entry point: one job of either kind (headless GL set up first)."""
    from pepper_task.gl import configure_headless_gl

    configure_headless_gl()
    if isinstance(job, GainTrial):
        return run_gain_trial(job)
    return run_mission_trial(job)


# --------------------------------------------------------------------------------------------
# the benchmark
# --------------------------------------------------------------------------------------------


def parse_methods(text: str) -> list[str]:
    """``all`` or a comma list of :data:`METHODS`, in report order."""
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words or "all" in words:
        return list(METHODS)
    bad = [w for w in words if w not in METHODS]
    if bad:
        raise ConfigError(f"--method: unknown {bad} (known: {', '.join(METHODS)}, all)")
    return [m for m in METHODS if m in words]


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs, VALUE in TOML syntax (``world.light_range=[0.3, 1.0]``)."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set: expected KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value.strip()  # a bare word: a string
    return out


def benchmark_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Configuration overrides from the benchmark's options (``--set`` last, it wins)."""
    out: dict[str, Any] = {}
    if args.calib_scale is not None:
        out["world.calibration_scale"] = float(args.calib_scale)
    for option, key in RANGE_OPTIONS.items():
        value = getattr(args, option, None)
        if value is not None:
            out[key] = [float(v) for v in value]
    out.update(realism_overrides(args))
    out.update(parse_set(args.set or ()))
    return out


def build_jobs(
    args: argparse.Namespace, config: Any, methods: Sequence[str]
) -> tuple[list[MissionTrial], list[GainTrial]]:
    """The mission trials (trial ``i`` of every method: seed ``args.seed + i``) and the gain
    sweep's hand trials (same seeds, ``args.gain_sweep_trials`` per gain set)."""
    runs = None if args.keep_runs is False else Path(args.out) / "runs"
    missions = [
        MissionTrial(
            method=m,
            index=i,
            seed=args.seed + i,
            config=config,
            perception=args.perception,
            max_time=args.max_time,
            out=None if runs is None else str(runs / m / f"seed_{args.seed + i}"),
            gif=bool(args.gif),
            faults=getattr(args, "faults", None),
        )
        for m in methods
        for i in range(args.trials)
    ]
    sweep = [
        GainTrial(
            gain=g,
            index=i,
            seed=args.seed + i,
            time_limit=args.gain_sweep_time_limit,
            calibration_scale=config.world.calibration_scale,
        )
        for g in SWEEP_GAINS
        for i in range(args.gain_sweep_trials)
    ]
    return missions, sweep


def summarise_sweep(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """gain set -> :func:`pepper_task.bench.servo.summarise` plus its gains and thresholds."""
    from pepper_task.bench import servo as bench_servo

    out: dict[str, dict[str, Any]] = {}
    for g in SWEEP_GAINS:
        mine = sorted((r for r in results if r.get("gain_set") == g), key=lambda r: r["trial"])
        if not mine:
            continue
        s = bench_servo.summarise(mine)
        tt, rr = bench_servo.TABLE_THRESHOLDS[g]
        gain = bench_servo.GAIN_SETS[g]
        s["table_threshold"] = {"translation_m": tt, "rotation_deg": rr}
        s["gain"] = {
            "lambda_0": gain.gain_at_zero,
            "lambda_inf": gain.gain_at_infinity,
            "lambda_prime_0": gain.slope_at_zero,
        }
        out[g] = s
    return out


def _json_default(value: Any) -> Any:
    try:
        return float(value)
    except (TypeError, ValueError):
        return repr(value)


def write_outputs(
    out: Path,
    records: Sequence[Mapping[str, Any]],
    sweep: Mapping[str, Mapping[str, Any]] | None,
    meta: Mapping[str, Any],
    methods: Sequence[str],
    plots: bool = True,
) -> dict[str, Any]:
    """Write trials.jsonl, summary.json, summary.md, gain_sweep.json and the plots."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / "trials.jsonl").open("w", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r, default=_json_default) + "\n")
    summary: dict[str, Any] = summarise(records, methods)
    units = sorted({str(r.get("calibration_error_unit")) for r in records} - {"-"})
    unit = units[0] if len(units) == 1 else ", ".join(units)
    meta = {**meta, "calibration_error_unit": unit}
    full: dict[str, Any] = dict(summary)
    if "realism" in meta:
        full["realism"] = meta["realism"]
    if any("faults" in r for r in records):
        full["faults"] = fault_summary(records, methods)
    if sweep:
        compact = {g: {k: v for k, v in s.items() if k != "per_trial"} for g, s in sweep.items()}
        full["gain_sweep"] = compact
        (out / "gain_sweep.json").write_text(json.dumps(sweep, indent=2, default=_json_default))

    def write_summary(plot_paths: Sequence[str], plot_error: str | None) -> None:
        full["meta"] = {**meta, "plots": [Path(p).name for p in plot_paths]}
        if plot_error is not None:
            full["meta"]["plots_error"] = plot_error
        (out / "summary.json").write_text(json.dumps(full, indent=2, default=_json_default))
        (out / "summary.md").write_text(markdown_report(summary, meta, sweep, plot_paths, records))

    write_summary([], None)  # the numbers first: a failing plot never loses them
    if plots and records:
        try:
            write_summary(write_plots(out, records, summary, unit), None)
        except Exception as exc:  # reported in summary.json, the tables stay
            write_summary([], f"{type(exc).__name__}: {exc}")
    return full


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pepper-task bench mission``."""
    parser.add_argument("--trials", type=int, default=10, help="trials per method (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of trial 0 (default 0)")
    parser.add_argument(
        "--method", default="all", help=f"{'|'.join(METHODS)}|all or a comma list (default all)"
    )
    add_executor_arguments(parser)
    parser.add_argument(
        "--out", type=Path, default=Path("out/bench_mission"), help="output directory"
    )
    parser.add_argument("--config", type=Path, default=None, help="TOML configuration file")
    parser.add_argument(
        "--perception",
        choices=("real", "truth"),
        default="real",
        help="'truth' is a TEST MODE: trackers read the simulator (default real)",
    )
    parser.add_argument(
        "--max-time", type=float, default=None, help="sim-time limit per mission [s]"
    )
    parser.add_argument(
        "--calib-scale",
        type=float,
        default=None,
        help="scale of the controller's calibration error (world.calibration_scale)",
    )
    for option, key in RANGE_OPTIONS.items():
        parser.add_argument(
            f"--{option.replace('_', '-')}",
            type=float,
            nargs=2,
            metavar=("LO", "HI"),
            default=None,
            help=f"override {key}",
        )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override any configuration key, VALUE in TOML (repeatable)",
    )
    parser.add_argument(
        "--gain-sweep-trials",
        type=int,
        default=3,
        help="hand-servo trials per table 7.1 gain set (0: no sweep; default 3)",
    )
    parser.add_argument(
        "--gain-sweep-time-limit",
        type=float,
        default=60.0,
        help="simulated s per sweep hand servo (default 60; thesis table 7.1: up to 30 s)",
    )
    parser.add_argument(
        "--keep-runs", action="store_true", help="write each mission's own report under runs/"
    )
    parser.add_argument(
        "--gif", action="store_true", help="with --keep-runs: camera GIFs and mission videos too"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: rebuild the summary, tables and plots from --out/trials.jsonl",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--faults",
        choices=("random",),
        default=None,
        help="random: each trial gets a seeded schedule of 2-4 faults (pepper_task/faults.py: "
        "occlusion, light, NaN pose, dropped frames, latency, person away, grasp slip)",
    )
    add_realism_argument(parser)


def _check(args: argparse.Namespace) -> None:
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    if args.gain_sweep_trials < 0:
        raise ConfigError(f"--gain-sweep-trials must be >= 0, got {args.gain_sweep_trials}")
    if args.max_time is not None and not (args.max_time > 0 and math.isfinite(args.max_time)):
        raise ConfigError(f"--max-time must be > 0, got {args.max_time}")
    if not (args.gain_sweep_time_limit > 0 and math.isfinite(args.gain_sweep_time_limit)):
        raise ConfigError(f"--gain-sweep-time-limit must be > 0, got {args.gain_sweep_time_limit}")


def _fmt(v: float | None, spec: str) -> str:
    width = int(spec.split(".")[0] or 0)
    return "-".rjust(width) if v is None else format(v, spec)


def print_table(summary: Mapping[str, Any]) -> None:
    """The per-method summary on stdout."""
    print(
        f"{'method':9s} {'n':>3s} {'grasp':>6s} {'95% CI':>13s} {'deliver':>7s} "
        f"{'t_grasp':>7s} {'t_deliv':>7s} {'fin_mm':>6s} {'fin_deg':>7s} {'rtf':>5s}"
    )
    for m in METHODS:
        s = summary.get(m)
        if s is None:
            continue
        ci = f"[{s['grasp_success_ci95_low']:.2f},{s['grasp_success_ci95_high']:.2f}]"
        print(
            f"{m:9s} {s['trials']:3d} {s['grasp_success_rate']:6.2f} {ci:>13s} "
            f"{s['delivery_success_rate']:7.2f} {_fmt(s['median_time_to_grasp_s'], '7.1f')} "
            f"{_fmt(s['median_time_to_deliver_s'], '7.1f')} "
            f"{_fmt(s['median_final_t_mm'], '6.1f')} {_fmt(s['median_final_r_deg'], '7.2f')} "
            f"{_fmt(s['realtime_factor'], '5.2f')}"
        )


def report_only(out: Path, plots: bool = True) -> int:
    """Rebuild summary.json, summary.md and the plots from ``out``'s trials.jsonl (and the
    per-trial gain-sweep results in gain_sweep.json, and the meta of summary.json)."""
    try:
        lines = (out / "trials.jsonl").read_text(encoding="utf-8").splitlines()
        records = [json.loads(line) for line in lines if line.strip()]
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"--report-only: cannot read {out / 'trials.jsonl'}: {exc}") from None
    sweep = None
    if (out / "gain_sweep.json").is_file():
        old = json.loads((out / "gain_sweep.json").read_text(encoding="utf-8"))
        sweep = summarise_sweep([t for s in old.values() for t in s.get("per_trial", [])])
    meta: dict[str, Any] = {}
    if (out / "summary.json").is_file():
        meta = json.loads((out / "summary.json").read_text(encoding="utf-8")).get("meta", {})
    methods = [m for m in METHODS if any(r.get("method") == m for r in records)]
    full = write_outputs(out, records, sweep, meta, methods, plots=plots)
    print_table(full)
    print(f"rebuilt {out}/summary.md and summary.json from {len(records)} trials")
    return 0


def _bench_config(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """The configuration the trials run with, and the benchmark's overrides of it."""
    from pepper_task.config import load_config, with_overrides

    overrides = benchmark_overrides(args)
    config = load_config(args.config)
    if overrides:
        config = with_overrides(config, overrides)
    return config, overrides


def _run_streaming(
    jobs: Sequence[MissionTrial | GainTrial],
    args: argparse.Namespace,
    out: Path,
    executor: Executor,
) -> tuple[list[dict[str, Any] | None], float]:
    """:func:`run_jobs` on ``jobs``, each result appended to ``trials.partial.jsonl`` as it
    finishes (the file is kept only if the run is interrupted; SIGTERM counts as Ctrl-C).
    Returns the results in job order (None: unfinished) and the wall time [s]."""
    import signal

    tally = Progress()
    partial = (out / "trials.partial.jsonl").open("w", encoding="utf-8")

    def on_result(result: Mapping[str, Any], bar: Any) -> None:
        # completion order: kept only if the run is interrupted (trials.jsonl is sorted)
        partial.write(json.dumps(result, default=_json_default) + "\n")
        partial.flush()
        if "method" in result:
            tally.add(result)
            bar.set_postfix_str(f"grasps {tally.text()}", refresh=False)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_term)
    wall0 = time.perf_counter()
    try:
        results = run_jobs(
            run_job,
            jobs,
            args.jobs,
            desc="mission bench",
            on_result=on_result,
            progress=not args.no_progress,
            on_crash=crash_record,
            interruptible=True,
            executor=executor,
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
        partial.close()
    if not any(r is None for r in results):
        (out / "trials.partial.jsonl").unlink()
    return results, time.perf_counter() - wall0


def _run_meta(
    args: argparse.Namespace,
    config: Any,
    methods: Sequence[str],
    overrides: Mapping[str, Any],
    wall: float,
    unfinished: int,
) -> dict[str, Any]:
    """``summary.json``'s ``meta``: how the benchmark was run."""
    return {
        "trials_per_method": args.trials,
        "seed": args.seed,
        "last_seed": args.seed + args.trials - 1,
        "methods": list(methods),
        "jobs": args.jobs,
        "executor": getattr(args, "executor", "pool"),
        "ray_address": getattr(args, "ray_address", None),
        "perception": args.perception,
        "max_time_s": args.max_time if args.max_time is not None else config.mission.max_time,
        "overrides": overrides,
        "randomisation": config.world.to_dict(),
        "realism": realism_record(config.realism),
        "faults": getattr(args, "faults", None),
        "safety": dict(vars(config.safety)),
        "gain_sweep_trials": args.gain_sweep_trials,
        "wall_time_s": round(wall, 1),
        "command": "pepper-task " + " ".join(sys.argv[1:]),
        "interrupted": bool(unfinished),
        "unfinished_jobs": unfinished,
    }


def main(args: argparse.Namespace) -> int:
    """Run the trials, write the files, print the table; 0 unless the input was bad."""
    from pepper_task import run_cmd

    _check(args)
    if args.report_only:
        return report_only(args.out, not args.no_plots)
    if not callable(getattr(run_cmd, "run_mission", None)):
        raise AppError("pepper_task.run_cmd.run_mission is not available")
    methods = parse_methods(args.method)
    executor = executor_from_args(args)
    config, overrides = _bench_config(args)
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output directory {out}: {exc.strerror}") from None
    missions, sweep_jobs = build_jobs(args, config, methods)
    # dispatched: the (short) gain sweep, then the missions trial-major (seed 0 of every
    # method, then seed 1, ...) so that the partial results of an interrupted run stay
    # paired; the order of the results written does not change
    dispatch = sorted(range(len(missions)), key=lambda i: (missions[i].index, i))
    jobs: list[MissionTrial | GainTrial] = [*sweep_jobs, *(missions[i] for i in dispatch)]
    results, wall = _run_streaming(jobs, args, out, executor)
    unfinished = sum(r is None for r in results)
    sweep_results = [r for r in results[: len(sweep_jobs)] if r is not None]
    ordered: list[dict[str, Any] | None] = [None] * len(missions)
    for k, i in enumerate(dispatch):
        ordered[i] = results[len(sweep_jobs) + k]
    records = [r for r in ordered if r is not None]
    sweep = summarise_sweep(sweep_results) if sweep_results else None
    meta = _run_meta(args, config, methods, overrides, wall, unfinished)
    full = write_outputs(out, records, sweep, meta, methods, plots=not args.no_plots)
    print_table(full)
    crashed = sum(bool(r.get("crashed")) for r in records)
    if crashed:
        print(f"{crashed} trial(s) crashed: see failure_reason in trials.jsonl", file=sys.stderr)
    print(f"wrote {out}/summary.md, summary.json, trials.jsonl in {wall:.0f} s wall")
    if unfinished:
        print(f"interrupted: {unfinished} job(s) unfinished, the summary covers the rest")
        return 130
    return 0
