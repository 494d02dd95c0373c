"""``pepper-task bench mission``: Wilson intervals, aggregation, tables, plots and the
parallel machinery, against a stand-in trial function (no simulator)."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from pepper_task.bench import jobs as bench_jobs
from pepper_task.bench import mission
from pepper_task.bench.jobs import median
from pepper_task.bench.mission_report import (
    THESIS_TABLE_8_1,
    Z_95,
    binned_success,
    markdown_report,
    markdown_table,
    summarise,
    summarise_method,
    wilson_interval,
)
from pepper_task.cli import main as cli_main


def fake_trial(job: tuple[str, int]) -> dict:
    """Stand-in for a mission: a deterministic function of (method, seed) only.

    It sleeps a seeded few milliseconds so that the workers finish out of order.
    """
    method, seed = job
    rng = np.random.default_rng([seed, {"pbvs6": 6, "pbvs5": 5, "openloop": 0}[method]])
    time.sleep(float(rng.uniform(0.0, 0.05)))
    p = {"pbvs6": 0.9, "pbvs5": 0.4, "openloop": 0.2}[method]
    grasp = bool(rng.uniform() < p)
    deliver = grasp and bool(rng.uniform() < 0.8)
    sim = float(rng.uniform(20.0, 90.0))
    return {
        "method": method,
        "trial": seed,
        "seed": seed,
        "grasp_success": grasp,
        "delivery_success": deliver,
        "time_to_grasp_s": float(rng.uniform(15.0, 40.0)) if grasp else None,
        "time_to_deliver_s": float(rng.uniform(45.0, 80.0)) if deliver else None,
        "final_t_mm": float(rng.uniform(0.5, 8.0)),
        "final_r_deg": float(rng.uniform(0.2, 5.0)),
        "retries": int(rng.integers(0, 3)),
        "failure_stage": None if deliver else ("deliver" if grasp else "hand_servo"),
        "sim_time_s": sim,
        "wall_time_s": sim / 2.0,
        "calibration_error": float(rng.uniform(2.0, 30.0)),
        "calibration_error_unit": "mm",
        "crashed": False,
    }


def fake_records(n: int = 12) -> list[dict]:
    return [fake_trial((m, s)) for m in mission.METHODS for s in range(n)]


# ------------------------------------------------------------------------------ Wilson


def test_wilson_matches_published_values() -> None:
    # Brown, Cai & DasGupta (2001) / any statistics table: 1 of 10 -> [0.0179, 0.4042]
    np.testing.assert_allclose(wilson_interval(1, 10), (0.017876, 0.404150), atol=2e-6)
    np.testing.assert_allclose(wilson_interval(0, 10), (0.0, 0.277533), atol=2e-6)
    np.testing.assert_allclose(wilson_interval(10, 10), (0.722467, 1.0), atol=2e-6)
    np.testing.assert_allclose(wilson_interval(5, 10), (0.236593, 0.763407), atol=2e-6)


@pytest.mark.parametrize(("k", "n"), [(1, 7), (18, 25), (33, 144), (29, 30), (3, 15)])
def test_wilson_bounds_solve_the_score_equation(k: int, n: int) -> None:
    """Both bounds p solve (k/n - p)^2 = z^2 p (1 - p) / n (the Wilson definition)."""
    for p in wilson_interval(k, n):
        np.testing.assert_allclose((k / n - p) ** 2, Z_95**2 * p * (1 - p) / n, atol=1e-12)
    lo, hi = wilson_interval(k, n)
    assert lo < k / n < hi


def test_wilson_rejects_bad_counts_and_empty_is_uninformative() -> None:
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    with pytest.raises(ValueError):
        wilson_interval(-1, 2)


# ------------------------------------------------------------------------------ aggregation


def test_summarise_method_counts_rates_medians_and_realtime_factor() -> None:
    trials = [
        {"grasp_success": True, "delivery_success": True, "time_to_grasp_s": 20.0,
         "time_to_deliver_s": 60.0, "final_t_mm": 1.0, "final_r_deg": 0.5, "retries": 0,
         "sim_time_s": 60.0, "wall_time_s": 30.0},
        {"grasp_success": True, "delivery_success": False, "time_to_grasp_s": 30.0,
         "time_to_deliver_s": None, "final_t_mm": 3.0, "final_r_deg": 1.5, "retries": 2,
         "failure_stage": "deliver", "sim_time_s": 90.0, "wall_time_s": 40.0},
        {"grasp_success": False, "delivery_success": False, "time_to_grasp_s": 99.0,
         "final_t_mm": None, "final_r_deg": float("nan"), "retries": 1,
         "failure_stage": "hand_servo", "sim_time_s": 30.0, "wall_time_s": 30.0,
         "crashed": True},
    ]  # fmt: skip
    s = summarise_method(trials)
    assert s["trials"] == 3 and s["grasp_successes"] == 2 and s["delivery_successes"] == 1
    np.testing.assert_allclose(s["grasp_success_rate"], 2 / 3, rtol=1e-12)
    np.testing.assert_allclose(s["delivery_success_rate"], 1 / 3, rtol=1e-12)
    np.testing.assert_allclose(
        (s["grasp_success_ci95_low"], s["grasp_success_ci95_high"]), wilson_interval(2, 3)
    )
    # the failed trial's 99 s is not a time to grasp
    np.testing.assert_allclose(s["median_time_to_grasp_s"], 25.0, rtol=1e-12)
    np.testing.assert_allclose(s["median_time_to_deliver_s"], 60.0, rtol=1e-12)
    np.testing.assert_allclose(s["median_final_t_mm"], 2.0, rtol=1e-12)  # None dropped
    np.testing.assert_allclose(s["median_final_r_deg"], 1.0, rtol=1e-12)  # NaN dropped
    np.testing.assert_allclose(s["mean_retries"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(s["realtime_factor"], 180.0 / 100.0, rtol=1e-12)
    assert s["failure_stages"] == {"deliver": 1, "hand_servo": 1}
    assert s["grasp_failure_stages"] == {"hand_servo": 1}
    assert s["crashed"] == 1


def test_summarise_groups_by_method_in_report_order() -> None:
    records = fake_records(8)
    s = summarise(list(reversed(records)))
    assert list(s) == ["pbvs6", "pbvs5", "openloop"]
    for m in s:
        mine = [r for r in records if r["method"] == m]
        assert s[m]["trials"] == 8
        assert s[m]["grasp_successes"] == sum(r["grasp_success"] for r in mine)
    assert summarise(records, ["pbvs5"]).keys() == {"pbvs5"}


def test_median_ignores_non_numbers() -> None:
    assert median([None, "x", True, float("inf"), float("nan")]) is None
    np.testing.assert_allclose(median([3, None, 1, 2.0]), 2.0)


def test_binned_success_splits_by_x_in_equal_groups() -> None:
    x = [5.0, 1.0, 3.0, 2.0, 8.0, 7.0, 4.0, 6.0]
    ok = [False, True, True, True, False, False, True, False]
    bins = binned_success(x, ok, bins=4)
    assert [b[2] for b in bins] == [2, 2, 2, 2]
    np.testing.assert_allclose([b[0] for b in bins], [1.5, 3.5, 5.5, 7.5])
    assert [b[1] for b in bins] == [2, 2, 0, 0]
    assert len(binned_success([1.0], [True], bins=4)) == 1


# ------------------------------------------------------------------------------ tables


def test_markdown_table_puts_thesis_beside_ours() -> None:
    records = fake_records(10)
    s = summarise(records)
    table = markdown_table(s)
    lines = table.splitlines()
    assert lines[0].count("|") == 1 + 1 + 2 * 3  # metric + (thesis, ours) x 3 methods
    assert "72.0% (18/25)" in table and "(3/15)" in table and "(33/144)" in table
    k = s["pbvs6"]["grasp_successes"]
    lo, hi = wilson_interval(k, 10)
    assert f"({k}/10) [{100 * lo:.0f}-{100 * hi:.0f}%]" in table
    assert f"{s['pbvs6']['median_time_to_grasp_s']:.1f}" in table
    assert THESIS_TABLE_8_1["pbvs6"].time_s == 28.0


def test_markdown_report_has_gain_sweep_against_table_7_1() -> None:
    sweep = {
        "linf=0.1": {
            "trials": 3,
            "convergence_rate": 2 / 3,
            "table_threshold_rate": 1.0,
            "median_time_to_table_threshold_s": 7.25,
            "median_time_to_1mm_1deg_s": 11.5,
            "grasp_rate": 1.0,
            "gain": {"lambda_0": 0.06, "lambda_inf": 0.1, "lambda_prime_0": 3.0},
            "table_threshold": {"translation_m": 0.006, "rotation_deg": 8.0},
        }
    }
    text = markdown_report(summarise(fake_records(4)), {"trials_per_method": 4}, sweep)
    row = next(line for line in text.splitlines() if line.startswith("| linf=0.1"))
    for cell in ("0.06/0.1/3", "6 mm / 8 deg", "12 s", "100.0%", "7.2", "66.7%", "11.5"):
        assert cell in row, cell


# ------------------------------------------------------------------------------ machinery


def test_run_jobs_in_order_and_independent_of_scheduling() -> None:
    jobs = [(m, s) for m in ("pbvs6", "openloop") for s in range(3)]
    here = bench_jobs.run_jobs(fake_trial, jobs, 1, isolate=False, progress=False)
    seen: list[str] = []
    spawned = bench_jobs.run_jobs(
        fake_trial, jobs, 2, on_result=lambda r, bar: seen.append(r["method"]), progress=False
    )
    assert spawned == here
    assert [(r["method"], r["seed"]) for r in spawned] == jobs
    assert len(seen) == len(jobs)


_STATE: list[int] = []  # a module global a job changes: a fresh process starts without it


def stateful_job(job: int) -> tuple[int, str | None, bool]:
    """(entries of _STATE after adding one, the test's variable, mujoco already imported)."""
    import os
    import sys

    preloaded = "mujoco" in sys.modules
    _STATE.append(job)
    return len(_STATE), os.environ.get("PEPPER_TASK_TEST_JOB_VAR"), preloaded


def test_pool_jobs_start_fresh_with_the_callers_environment(monkeypatch) -> None:
    import multiprocessing as mp

    monkeypatch.setenv("PEPPER_TASK_TEST_JOB_VAR", "first")
    out = bench_jobs.run_jobs(stateful_job, [0, 1, 2], 1, progress=False)
    assert [n for n, _, _ in out] == [1, 1, 1]  # nothing of one job is left for the next
    assert {v for _, v, _ in out} == {"first"}
    if "forkserver" in mp.get_all_start_methods():  # forked with the imports done
        assert all(pre for _, _, pre in out)
    # set after the fork server started: still what the jobs see
    monkeypatch.setenv("PEPPER_TASK_TEST_JOB_VAR", "second")
    out = bench_jobs.run_jobs(stateful_job, [3, 4], 2, progress=False)
    assert out == [(1, "second", out[0][2]), (1, "second", out[1][2])]


def render_ahead_job(job: int) -> bool:
    """Whether a world made in this job's process may render ahead (sim.render_ahead)."""
    from sim.render_ahead import render_ahead_allowed

    return render_ahead_allowed()


def test_pool_jobs_render_ahead_only_when_they_run_one_at_a_time(monkeypatch) -> None:
    monkeypatch.delenv(bench_jobs.RENDER_AHEAD_VAR, raising=False)
    # two at once share the cores: no render-ahead thread in either
    assert bench_jobs.run_jobs(render_ahead_job, [0, 1, 2], 2, progress=False) == [False] * 3
    # one at a time (or a single job): the second core is the job's own
    assert bench_jobs.run_jobs(render_ahead_job, [0, 1], 1, progress=False) == [True] * 2
    assert bench_jobs.run_jobs(render_ahead_job, [0], 2, progress=False) == [True]
    # a caller's own setting wins
    monkeypatch.setenv(bench_jobs.RENDER_AHEAD_VAR, "1")
    assert bench_jobs.run_jobs(render_ahead_job, [0, 1], 2, progress=False) == [True] * 2


def flaky_trial(job: tuple[str, int]) -> dict:
    """Stand-in that raises for seed 1 and kills its own process for seed 2."""
    import os

    _method, seed = job
    if seed == 1:
        raise RuntimeError("tracker exploded")
    if seed == 2:
        os._exit(3)
    return fake_trial(job)


def test_run_jobs_turns_raising_and_dying_workers_into_crash_records() -> None:
    jobs = [("pbvs6", s) for s in range(4)]
    crashes: list[tuple[tuple[str, int], str]] = []

    def on_crash(job: tuple[str, int], message: str) -> dict:
        crashes.append((job, message))
        return {"method": job[0], "seed": job[1], "crashed": True}

    out = bench_jobs.run_jobs(flaky_trial, jobs, 2, on_crash=on_crash, progress=False)
    assert [r["seed"] for r in out] == [0, 1, 2, 3]
    assert out[0] == fake_trial(jobs[0]) and out[3] == fake_trial(jobs[3])
    assert out[1]["crashed"] and out[2]["crashed"]
    messages = dict(crashes)
    assert messages[("pbvs6", 1)] == "RuntimeError: tracker exploded"
    assert messages[("pbvs6", 2)] == "worker died (exit code 3)"
    here = bench_jobs.run_jobs(flaky_trial, jobs[:2], 1, isolate=False, on_crash=on_crash,
                            progress=False)  # fmt: skip
    assert here[1] == {"method": "pbvs6", "seed": 1, "crashed": True}
    with pytest.raises(mission.PepperTaskError, match="job 1 failed: RuntimeError"):
        bench_jobs.run_jobs(flaky_trial, jobs[:2], 2, progress=False)


def test_crash_records_count_as_failures() -> None:
    from pepper_task.config import Config

    rec = mission.crash_record(mission.MissionTrial("pbvs6", 1, 5, Config()), "boom")
    assert rec["crashed"] and not rec["grasp_success"] and rec["seed"] == 5
    assert rec["failure_reason"] == "crash: boom"
    s = summarise_method([rec, {**rec, "grasp_success": True, "crashed": False}])
    assert s["grasp_successes"] == 1 and s["crashed"] == 1
    gain = mission.crash_record(mission.GainTrial("linf=0.1", 0, 5), "boom")
    from pepper_task.bench import servo as bench_servo

    g = bench_servo.summarise([gain])
    assert g["convergence_rate"] == 0.0 and g["grasp_rate"] == 0.0


def test_stage_times_of_the_grasps() -> None:
    def trial(grasp: bool, hand: float, base: float) -> dict:
        return {
            "grasp_success": grasp,
            "stages": [
                {"name": "base_servo", "sim_time_s": base},
                {"name": "hand_servo", "sim_time_s": hand},
            ],
        }

    s = summarise_method([trial(True, 10.0, 5.0), trial(True, 20.0, 7.0), trial(False, 90.0, 1)])
    np.testing.assert_allclose(s["median_hand_servo_time_s"], 15.0, rtol=1e-12)
    np.testing.assert_allclose(s["median_base_servo_time_s"], 6.0, rtol=1e-12)
    assert summarise_method([{"grasp_success": True}])["median_hand_servo_time_s"] is None


def test_report_only_rebuilds_the_summary(tmp_path: Path) -> None:
    records = fake_records(5)
    meta = {"trials_per_method": 5, "seed": 0, "last_seed": 4, "jobs": 2}
    first = mission.write_outputs(tmp_path, records, None, meta, list(mission.METHODS))
    (tmp_path / "summary.md").unlink()
    assert cli_main(["bench", "mission", "--report-only", "--no-plots", "--out",
                     str(tmp_path)]) == 0  # fmt: skip
    again = json.loads((tmp_path / "summary.json").read_text())
    first = json.loads(json.dumps(first))
    assert again.pop("meta")["seed"] == first.pop("meta")["seed"] == 0
    assert again == first
    assert "Results against thesis table 8.1" in (tmp_path / "summary.md").read_text()
    assert cli_main(["bench", "mission", "--report-only", "--out", str(tmp_path / "x")]) == 2


def test_progress_tally_text() -> None:
    p = mission.Progress()
    for r in ({"method": "pbvs6", "grasp_success": True}, {"method": "pbvs6"},
              {"method": "pbvs5", "grasp_success": True}):  # fmt: skip
        p.add(r)
    assert p.text() == "pbvs6 1/2 pbvs5 1/1"


def test_write_outputs_files_and_schema(tmp_path: Path) -> None:
    records = fake_records(6)
    meta = {"trials_per_method": 6, "seed": 0, "last_seed": 5, "jobs": 2}
    full = mission.write_outputs(tmp_path, records, None, meta, list(mission.METHODS))
    lines = (tmp_path / "trials.jsonl").read_text().splitlines()
    assert [json.loads(line) for line in lines] == records
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary == json.loads(json.dumps(full))
    for m in mission.METHODS:
        s = summary[m]
        for key in (
            "trials", "grasp_success_rate", "delivery_success_rate", "median_time_to_grasp_s",
            "median_final_t_mm", "median_final_r_deg", "realtime_factor",
            "grasp_success_ci95_low", "grasp_success_ci95_high",
            "delivery_success_ci95_low", "delivery_success_ci95_high",
        ):  # fmt: skip
            assert key in s, key
        np.testing.assert_allclose(s["realtime_factor"], 2.0, rtol=1e-12)
    assert summary["meta"]["calibration_error_unit"] == "mm"
    for name in ("success_rate.png", "time_to_grasp.png", "success_vs_calibration.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    assert "![success_rate](success_rate.png)" in (tmp_path / "summary.md").read_text()


# ------------------------------------------------------------------------------ options


def _args(**kw: object) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    mission.add_arguments(parser)
    ns = parser.parse_args([])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def test_methods_and_set_parsing() -> None:
    assert mission.parse_methods("all") == ["pbvs6", "pbvs5", "openloop"]
    assert mission.parse_methods("openloop,pbvs6") == ["pbvs6", "openloop"]
    with pytest.raises(mission.ConfigError):
        mission.parse_methods("moveit")
    assert mission.parse_set(["world.light_range=[0.2, 0.9]", "mission.max_time=50"]) == {
        "world.light_range": [0.2, 0.9],
        "mission.max_time": 50,
    }
    with pytest.raises(mission.ConfigError):
        mission.parse_set(["novalue"])


def test_options_override_the_world_section() -> None:
    from pepper_task.config import Config, with_overrides

    args = _args(calib_scale=2.5, light_range=[0.3, 0.6], start_distance_range=[0.5, 1.0],
                 set=["world.box_yaw_range=[-0.1, 0.1]"])  # fmt: skip
    over = mission.benchmark_overrides(args)
    cfg = with_overrides(Config(), over)
    assert cfg.world.calibration_scale == 2.5
    assert cfg.world.light_range == (0.3, 0.6)
    assert cfg.world.robot_distance_range == (0.5, 1.0)
    assert cfg.world.box_yaw_range == (-0.1, 0.1)
    missions, sweep = mission.build_jobs(
        _args(trials=3, seed=7, gain_sweep_trials=2), cfg, ["pbvs6", "pbvs5"]
    )
    assert [(j.method, j.index, j.seed) for j in missions] == [
        (m, i, 7 + i) for m in ("pbvs6", "pbvs5") for i in range(3)
    ]
    assert all(j.config is cfg and j.out is None for j in missions)
    assert [(g.gain, g.seed) for g in sweep] == [
        (g, 7 + i) for g in mission.SWEEP_GAINS for i in range(2)
    ]
    assert all(g.calibration_scale == 2.5 for g in sweep)


@pytest.mark.parametrize(
    "argv",
    [
        ["--trials", "0"],
        ["--jobs", "0"],
        ["--method", "moveit"],
        ["--set", "world.nope=1"],
        ["--light-range", "-1", "1"],
        ["--max-time", "-3"],
    ],
)
def test_bad_input_is_one_line_exit_2(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    code = cli_main(["bench", "mission", "--out", str(tmp_path / "o"), *argv])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pepper-task: error:")
    assert not (tmp_path / "o" / "summary.json").exists()


# ------------------------------------------------------------------------------ calibration


def test_calibration_error_is_the_hand_error_at_the_camera() -> None:
    """Zero for an exact model, ~linear in the calibration scale (small errors), and the
    trial record recognises run_mission's calibration draw."""
    from pepper_task.config import Config, with_overrides
    from pepper_task.report import calibration_summary
    from servo.kinematics import CalibrationError

    cfg = Config()
    assert mission.hand_error_at_camera_mm(CalibrationError(), cfg.servo) == 0.0
    e1 = mission.hand_error_at_camera_mm(
        CalibrationError.sample(np.random.default_rng([4, 11]), 1.0), cfg.servo
    )
    e_half = mission.hand_error_at_camera_mm(
        CalibrationError.sample(np.random.default_rng([4, 11]), 0.5), cfg.servo
    )
    assert 1.0 < e1 < 60.0  # "about 1 cm at the camera" (CalibrationError.sample)
    np.testing.assert_allclose(e_half, 0.5 * e1, rtol=0.05)
    cfg2 = with_overrides(cfg, {"world.calibration_scale": 0.5})
    trial = mission.MissionTrial("pbvs6", 0, 4, cfg2)
    cal = CalibrationError.sample(np.random.default_rng([4, 11]), 0.5)
    value, unit = mission.calibration_error({"calibration": calibration_summary(cal)}, trial)
    assert unit == "mm"
    np.testing.assert_allclose(value, e_half, atol=1e-3)
    # a summary the redraw does not reproduce: the largest joint offset is reported instead
    value, unit = mission.calibration_error({"calibration": {"max_joint_offset_deg": 1.25}}, trial)
    assert (value, unit) == (1.25, "deg (largest joint offset)")


def test_trial_record_from_a_report() -> None:
    from pepper_task.config import Config

    report = {
        "grasp_success": True,
        "delivery_success": False,
        "success": False,
        "time_to_grasp_s": 31.5,
        "time_to_deliver_s": None,
        "final_truth_t_mm": 2.5,
        "final_truth_r_deg": 0.75,
        "final_estimate_t_mm": 9.0,  # the vision estimate: not the bench's figure
        "retries": {"hand_servo": 2, "follow": 1},
        "failure_stage": "deliver",
        "failure_reason": "person lost",
        "sim_time_s": 80.0,
        "stages": [{"name": "deliver", "status": "FAILURE", "sim_time_s": 30.0, "retries": 1,
                    "extra": 5}],
    }  # fmt: skip
    rec = mission.trial_record(report, mission.MissionTrial("pbvs5", 2, 9, Config()), 12.3456)
    assert rec["method"] == "pbvs5" and rec["trial"] == 2 and rec["seed"] == 9
    assert rec["retries"] == 3 and rec["wall_time_s"] == 12.346
    assert rec["grasp_success"] is True and rec["delivery_success"] is False
    assert rec["stages"] == [
        {"name": "deliver", "status": "FAILURE", "sim_time_s": 30.0, "retries": 1}
    ]
    assert rec["calibration_error"] is None and not rec["crashed"]
    assert math.isclose(rec["time_to_grasp_s"], 31.5)
    assert rec["final_t_mm"] == 2.5 and rec["final_r_deg"] == 0.75  # against the truth


def test_failure_reasons_group_across_numbers() -> None:
    from pepper_task.bench.mission_report import reason_key, reasons_table

    a = "BackOffIntoView: hand markers not found after searching for 1.35 s | x"
    b = "BackOffIntoView: hand markers not found after searching for 2.5 s | x"
    assert (
        reason_key(a)
        == reason_key(b)
        == ("BackOffIntoView: hand markers not found after searching for # s / x")
    )
    assert len(reason_key("y" * 500, width=40)) == 40
    trials = [
        {"method": "pbvs6", "failure_stage": "hand_servo", "failure_reason": a},
        {"method": "pbvs6", "failure_stage": "hand_servo", "failure_reason": b},
        {"method": "pbvs6", "delivery_success": True},
    ]
    rows = reasons_table(trials).splitlines()[2:]
    assert rows == [f"| pbvs6 | 2 | hand_servo | {reason_key(a)} |"]


def test_lift_verdicts_confusion_matrix() -> None:
    from pepper_task.bench.mission_report import lift_verdicts

    def trial(verdict: str, grasp: bool) -> dict:
        return {"grasp_success": grasp, "stages": [{"name": "close_and_lift", "status": verdict}]}

    trials = [trial("SUCCESS", True)] * 3 + [trial("SUCCESS", False), trial("FAILURE", True)]
    trials += [trial("NOT_RUN", False)] * 2
    v = lift_verdicts(trials)
    assert (v["tp"], v["fp"], v["fn"], v["tn"]) == (3, 1, 1, 2)
    np.testing.assert_allclose(v["sensitivity"], 0.75, rtol=1e-12)
    assert lift_verdicts([trial("NOT_RUN", False)])["sensitivity"] is None


def test_interrupt_keeps_the_finished_results_and_ends_the_workers() -> None:
    import multiprocessing as mp

    def stop(result: dict, bar: object) -> None:
        raise KeyboardInterrupt

    jobs = [("pbvs5", s) for s in range(4)]
    out = bench_jobs.run_jobs(
        fake_trial, jobs, 2, on_result=stop, progress=False, interruptible=True
    )
    assert sum(r is not None for r in out) == 1
    done = next(r for r in out if r is not None)
    assert done == fake_trial(("pbvs5", done["seed"]))
    assert mp.active_children() == []
    with pytest.raises(KeyboardInterrupt):
        bench_jobs.run_jobs(fake_trial, jobs[:1], 1, isolate=False, on_result=stop, progress=False)


def test_plots_with_all_and_no_successes(tmp_path: Path) -> None:
    """Rates of exactly 1 and 0 (CI bars of zero length on one side) still plot."""
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0
    records = [
        {**fake_trial(("pbvs6", s)), "grasp_success": True, "delivery_success": True}
        for s in range(10)
    ] + [
        {**fake_trial(("pbvs5", s)), "grasp_success": False, "delivery_success": False}
        for s in range(10)
    ]
    full = mission.write_outputs(tmp_path, records, None, {}, ["pbvs6", "pbvs5"])
    assert "plots_error" not in full["meta"]
    assert full["meta"]["plots"] == [
        "success_rate.png", "time_to_grasp.png", "success_vs_calibration.png"
    ]  # fmt: skip
    assert full["pbvs6"]["grasp_success_rate"] == 1.0 and full["pbvs5"]["grasp_success_rate"] == 0
