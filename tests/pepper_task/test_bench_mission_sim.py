"""``pepper-task bench mission`` on the MuJoCo world: two runs of 2 trials, identical."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pepper_task.bench.mission import WALL_FIELDS
from pepper_task.cli import main

MISSION_KEYS = {
    "method", "trial", "seed", "grasp_success", "delivery_success", "time_to_grasp_s",
    "time_to_deliver_s", "final_t_mm", "final_r_deg", "retries", "failure_stage",
    "failure_reason", "sim_time_s", "wall_time_s", "calibration_error", "stages", "episode",
}  # fmt: skip


#: summary fields that measure the machine
MACHINE_SUMMARY_FIELDS = ("wall_time_s_total", "realtime_factor", "cpu_time_s_total",
                          "cpu_realtime_factor")  # fmt: skip


def _bench(out: Path) -> int:
    return main(
        [
            "bench", "mission", "--trials", "2", "--seed", "3", "--method", "pbvs6",
            "--jobs", "2", "--max-time", "12", "--gain-sweep-trials", "1",
            "--gain-sweep-time-limit", "3", "--no-progress", "--out", str(out),
        ]
    )  # fmt: skip


def _strip(value: object) -> object:
    """The value without the fields that measure the machine (wall time, real-time factor)."""
    if isinstance(value, dict):
        return {
            k: _strip(v)
            for k, v in value.items()
            if k not in (*WALL_FIELDS, *MACHINE_SUMMARY_FIELDS, "meta")
        }
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


@pytest.mark.slow
def test_two_runs_are_identical_and_complete(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert _bench(a) == 0
    assert _bench(b) == 0
    trials_a = [json.loads(x) for x in (a / "trials.jsonl").read_text().splitlines()]
    trials_b = [json.loads(x) for x in (b / "trials.jsonl").read_text().splitlines()]
    assert [(t["method"], t["seed"]) for t in trials_a] == [("pbvs6", 3), ("pbvs6", 4)]
    for t in trials_a:
        assert MISSION_KEYS <= set(t), MISSION_KEYS - set(t)
        assert not t["crashed"], t["failure_reason"]
        assert 0.0 < t["sim_time_s"] <= 12.0 + 0.06  # the --max-time cap, one tick of slack
        assert t["wall_time_s"] > 0.0
        assert t["calibration_error_unit"] == "mm" and t["calibration_error"] > 0.0
        if not t["grasp_success"]:
            assert t["failure_stage"] and t["failure_reason"]
    assert _strip(trials_a) == _strip(trials_b)
    sweep_a = json.loads((a / "gain_sweep.json").read_text())
    sweep_b = json.loads((b / "gain_sweep.json").read_text())
    assert set(sweep_a) == {"linf=0.02", "linf=0.07", "linf=0.1", "tuned"}
    assert _strip(sweep_a) == _strip(sweep_b)
    summary = json.loads((a / "summary.json").read_text())
    s = summary["pbvs6"]
    assert s["trials"] == 2
    n_grasp = sum(t["grasp_success"] for t in trials_a)
    np.testing.assert_allclose(s["grasp_success_rate"], n_grasp / 2, rtol=1e-12)
    total_sim = sum(t["sim_time_s"] for t in trials_a)
    total_wall = sum(t["wall_time_s"] for t in trials_a)
    np.testing.assert_allclose(s["realtime_factor"], total_sim / total_wall, rtol=1e-9)
    assert _strip(summary) == _strip(json.loads((b / "summary.json").read_text()))
    assert "Gain sweep against thesis table 7.1" in (a / "summary.md").read_text()
