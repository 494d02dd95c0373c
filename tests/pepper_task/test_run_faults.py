"""Failure injection in the MuJoCo world with the REAL perception modules (issue #7).

Each test runs :func:`pepper_task.run_cmd.run_mission` on a seeded episode, injects one
fault through the ``on_tick`` hook (box out of view, box occluded mid base servo, a NaN pose
from the tracker, the box slipping out of the hand) and asserts from ``ticks.jsonl`` which
leaves ran with which status, the tree's recovery path (retries), and that the robot was
left at zero velocity.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pepper_task.config import Config
from pepper_task.run_cmd import run_mission


def _ticks(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "ticks.jsonl").read_text().splitlines()]


def _status_seen(ticks: list[dict[str, Any]], node: str, status: str) -> list[float]:
    """Sim times at which ``node`` had ``status``."""
    return [t["t"] for t in ticks if t["nodes"].get(node, [None])[0] == status]


def _box_off_table(world: Any) -> None:
    world.set_box_pose(np.array([5.0, -5.0, 0.05]), 0.0)


@pytest.mark.slow
def test_box_not_in_view_at_start_searches_then_initialises(tmp_path: Path) -> None:
    """Robot turned 80 deg away from the box: the search turns the base until it is seen."""
    out = tmp_path / "search"
    report = run_mission(
        Config(),
        seed=2,
        out=out,
        gif=False,
        max_time=14.0,
        world_overrides={"robot_heading_range": (math.radians(80.0), math.radians(80.0))},
    )
    ticks = _ticks(out)
    searching = _status_seen(ticks, "SearchBox", "RUNNING")
    assert len(searching) >= 10  # >= 0.5 s of turning
    assert ticks[0]["nodes"].get("SearchBox", ["INVALID"])[0] in ("INVALID", "RUNNING")
    found = _status_seen(ticks, "1 InitTracker", "SUCCESS")
    assert found and found[0] > searching[0]
    assert report["stages"][0]["status"] == "SUCCESS"
    assert report["robot_stopped"] is True


@pytest.mark.slow
def test_occlusion_mid_base_servo_stops_reacquires_and_resumes(tmp_path: Path) -> None:
    """The box vanishes for 1.5 s during the base servo: stop, find it again, converge."""
    out = tmp_path / "occl"
    saved: dict[str, Any] = {}

    def inject(root: Any, tick: int, ctx: dict[str, Any]) -> None:
        world, t = ctx["world"], ctx["robot"].time
        if "servo_from" not in saved:
            if any(n.name == "ServoBase" and n.status.name == "RUNNING" for n in root.iterate()):
                saved["servo_from"] = t
            return
        t0 = saved["servo_from"] + 1.0  # 1 s into the base servo
        if t0 <= t < t0 + 1.5 and "pose" not in saved:
            saved["pose"] = world.data.qpos[world._box_qadr : world._box_qadr + 7].copy()
            saved["gone"] = t
            _box_off_table(world)
        if t >= t0 + 1.5 and "pose" in saved and "back" not in saved:
            a = world._box_qadr
            world.data.qpos[a : a + 7] = saved["pose"]
            world.data.qvel[world._box_vadr : world._box_vadr + 6] = 0.0
            saved["back"] = t

    report = run_mission(Config(), seed=1, out=out, gif=False, max_time=25.0, on_tick=inject)
    ticks = _ticks(out)
    lost = _status_seen(ticks, "BoxLost? base", "SUCCESS")
    assert lost and saved["gone"] <= lost[0] <= saved["gone"] + 1.5
    assert report["retries_per_recovery"]["base_servo"] >= 1
    # the base stopped while the box was away (the servo leaf's terminate, then the search
    # turns in place: no forward motion)
    assert _status_seen(ticks, "ServoBase", "RUNNING")[-1] > saved["back"]
    assert report["stages"][1]["status"] == "SUCCESS"
    assert report["stages"][1]["final_t_mm"] < 10.0 + 1e-6
    assert report["robot_stopped"] is True


@pytest.mark.slow
def test_nan_pose_from_the_tracker_is_a_lost_box_and_recovered(tmp_path: Path) -> None:
    """The tracker returns a NaN pose for 0.5 s mid base servo: treated as lost, recovered."""
    out = tmp_path / "nan"
    state: dict[str, Any] = {}

    class NanOnce:
        def __init__(self, inner: Any, robot: Any) -> None:
            self.inner, self.robot = inner, robot

        def process(self, image: Any, intrinsics: Any, stamp: float) -> Any:
            obs = self.inner.process(image, intrinsics, stamp)
            if 2.5 <= self.robot.time < 3.0 and obs.status == "tracking":
                state["injected"] = state.get("injected", 0) + 1
                return type(
                    "NanObs", (), {"status": "tracking", "cMo": np.full((4, 4), np.nan),
                                   "quality": 0.9, "reason": ""}
                )()  # fmt: skip
            return obs

        def reset(self) -> None:
            self.inner.reset()

    def inject(root: Any, tick: int, ctx: dict[str, Any]) -> None:
        box = ctx["mission"].box
        if not isinstance(box.tracker, NanOnce):
            box.tracker = NanOnce(box.tracker, ctx["robot"])

    report = run_mission(Config(), seed=3, out=out, gif=False, max_time=20.0, on_tick=inject)
    ticks = _ticks(out)
    assert state["injected"] >= 1
    messages = [
        t["nodes"]["Box? base"][1] for t in ticks if "Box? base" in t["nodes"] and t["t"] < 3.2
    ]
    assert any("non-finite pose" in m for m in messages)
    assert report["retries_per_recovery"]["base_servo"] >= 1
    assert report["stages"][1]["status"] == "SUCCESS"
    assert report["robot_stopped"] is True


@pytest.mark.slow
def test_grasp_slip_during_lift_is_seen_by_vision_and_retried(tmp_path: Path) -> None:
    """The box is put back on the table while the hand lifts it: the vision check sees the
    box stay behind, the tree opens the hand, backs off and servos the hand again."""
    out = tmp_path / "slip"
    state: dict[str, Any] = {}

    def inject(root: Any, tick: int, ctx: dict[str, Any]) -> None:
        world, truth = ctx["world"], ctx["truth"]
        if "start" not in state:
            a = world._box_qadr
            state["start"] = world.data.qpos[a : a + 7].copy()
        if "slipped" not in state and truth.box_height_above_table() > 0.03:
            a = world._box_qadr
            world.data.qpos[a : a + 7] = state["start"]
            world.data.qvel[world._box_vadr : world._box_vadr + 6] = 0.0
            state["slipped"] = ctx["robot"].time

    report = run_mission(Config(), seed=1, out=out, gif=False, max_time=45.0, on_tick=inject)
    ticks = _ticks(out)
    assert "slipped" in state
    failed = _status_seen(ticks, "BoxMovesWithHand lift", "FAILURE")
    assert failed and failed[0] >= state["slipped"]
    retry = _status_seen(ticks, "OpenHandRetry", "RUNNING")
    assert retry and retry[0] >= failed[0]
    assert report["retries_per_recovery"]["grasp"] >= 1
    assert report["robot_stopped"] is True
