"""SimTimeout and Recovery on scripted stub leaves: every node's status at every tick."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from py_trees.composites import Sequence

from core.errors import ConfigError
from trees.recovery import Recovery, RetryEvent
from trees.report import retries_per_stage, retry_events, statuses, timeouts_per_stage
from trees.timeout import SimTimeout

R, S, F, I = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID


class Clock:
    """A settable simulation clock."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Scripted(py_trees.behaviour.Behaviour):
    """Returns the next status of its script each tick (the last one repeats)."""

    def __init__(self, name: str, script: list[Status]) -> None:
        super().__init__(name)
        self.script = list(script)
        self.updates = 0
        self.terminations: list[Status] = []

    def update(self) -> Status:
        status = self.script[min(self.updates, len(self.script) - 1)]
        self.updates += 1
        self.feedback_message = f"step {self.updates}"
        return status

    def terminate(self, new_status: Status) -> None:
        self.terminations.append(new_status)


def table(root: py_trees.behaviour.Behaviour, clock: Clock, ticks: int, dt: float = 0.05):
    """Tick ``ticks`` times, ``dt`` [s] apart; the status of every node after each tick."""
    rows = []
    for _ in range(ticks):
        root.tick_once()
        rows.append(statuses(root))
        clock.t += dt
    return rows


def test_sim_timeout_expires_on_sim_time_only() -> None:
    clock = Clock()
    work = Scripted("Work", [R])
    root = SimTimeout("Budget", work, duration=0.2, clock=clock, stage="stage")
    rows = table(root, clock, 6)  # ticks at t = 0, 0.05, ..., 0.25
    assert [(r["Budget"], r["Work"]) for r in rows] == [
        (R, R),
        (R, R),
        (R, R),
        (R, R),
        (F, I),  # t = 0.2 >= 0.2: the child is stopped, the decorator fails
        (R, R),  # entered afresh: a new budget
    ]
    assert work.terminations == [I]
    assert root.feedback_message == "0.20 s left"  # restarted at t = 0.25
    assert timeouts_per_stage(root) == {"stage": 1}


def test_sim_timeout_ignores_wall_time() -> None:
    clock = Clock()
    root = SimTimeout("Budget", Scripted("Work", [R]), duration=1e-6, clock=clock)
    for _ in range(50):  # wall time passes, sim time does not
        root.tick_once()
    assert root.status == R and root.expirations == 0


def test_sim_timeout_passes_the_child_result_through() -> None:
    clock = Clock()
    root = SimTimeout("Budget", Scripted("Work", [R, S]), duration=1.0, clock=clock)
    rows = table(root, clock, 2)
    assert [(r["Budget"], r["Work"]) for r in rows] == [(R, R), (S, S)]
    assert root.feedback_message == "child finished after 0.05 s"
    with pytest.raises(ConfigError, match="timeout must be > 0"):
        SimTimeout("Bad", Scripted("W", [R]), duration=0.0, clock=clock)


def test_recovery_retries_then_succeeds() -> None:
    clock = Clock()
    work = Scripted("Work", [R, F, R, F, R, S, R, F])
    fix = Scripted("Fix", [R, S, R, S])
    root = Recovery("Rec", work, fix, num_retries=2, clock=clock, stage="servo")
    rows = table(root, clock, 8)
    got = [(r["Rec"], r["Work"], r["Fix"]) for r in rows]
    assert got == [
        (R, R, I),  # t 0.00 work running
        (R, F, R),  # t 0.05 work failed -> recovery ticked in the same tick
        (R, R, S),  # t 0.10 recovery succeeded: retry 1, work ticked again at once
        (R, F, R),  # t 0.15 failed again -> recovery runs again
        (R, R, S),  # t 0.20 retry 2
        (S, S, S),  # t 0.25 work succeeds
        (R, R, I),  # t 0.30 entered afresh: stale statuses cleared
        (F, F, S),  # t 0.35 budget reset: fail, retry, fail, retry, fail -> give up
    ]
    events = root.events
    assert [e.stage for e in events] == ["servo"] * 4
    assert [round(e.time, 9) for e in events] == [0.1, 0.2, 0.35, 0.35]
    assert events[0] == RetryEvent("servo", events[0].time, "Work: step 2")
    assert retries_per_stage(root) == {"servo": 4}
    assert retry_events(root) == events


def test_recovery_is_bounded() -> None:
    clock = Clock()
    work = Scripted("Work", [F])
    fix = Scripted("Fix", [S])
    root = Recovery("Rec", work, fix, num_retries=2, clock=clock)
    rows = table(root, clock, 2)
    # each tick: fail, recover (retry 1), fail, recover (retry 2), fail, give up
    assert [(r["Rec"], r["Work"], r["Fix"]) for r in rows] == [(F, F, S), (F, F, S)]
    assert work.updates == 6 and fix.updates == 4
    assert root.feedback_message == "gave up after 2 retries: Work: step 6"
    assert len(root.events) == 4


def test_recovery_fails_when_the_recovery_fails() -> None:
    clock = Clock()
    root = Recovery(
        "Rec", Scripted("Work", [F]), Scripted("Fix", [R, F]), num_retries=5, clock=clock
    )
    rows = table(root, clock, 2)
    assert [(r["Rec"], r["Work"], r["Fix"]) for r in rows] == [(R, F, R), (F, F, F)]
    assert root.feedback_message == "recovery failed (Fix: step 2) after Work: step 1"
    assert root.events == []


def test_recovery_preempted_stops_the_running_branch() -> None:
    clock = Clock()
    work, fix = Scripted("Work", [F]), Scripted("Fix", [R])
    rec = Recovery("Rec", work, fix, num_retries=1, clock=clock)
    root = Sequence("Root", memory=False, children=[rec])
    table(root, clock, 2)
    assert (rec.status, fix.status) == (R, R)
    root.stop(I)
    assert (rec.status, work.status, fix.status) == (I, I, I)
    assert fix.terminations[-1] == I


def test_recovery_rejects_negative_retries() -> None:
    with pytest.raises(ConfigError, match="num_retries"):
        Recovery("Rec", Scripted("W", [S]), Scripted("F", [S]), num_retries=-1, clock=Clock())


def test_sim_timeout_carry_over_counts_every_activation() -> None:
    """A stage's budget with ``carry_over`` spans its re-entries: 0.1 s used in the first
    activation leave 0.1 s of a 0.2 s budget for the second; a third finds none and fails
    without ticking its child."""
    clock = Clock()
    work = Scripted("Work", [R, S])  # RUNNING once, then SUCCESS
    node = SimTimeout("Budget", work, duration=0.2, clock=clock, stage="s", carry_over=True)
    rows = table(node, clock, 2, dt=0.05)  # t = 0, 0.05 (SUCCESS)
    assert [r["Budget"] for r in rows] == [R, S]
    np.testing.assert_allclose(node.spent, 0.05, atol=1e-12)
    work.script = [R]  # the retry never finishes
    clock.t = 1.0
    rows = table(node, clock, 4, dt=0.05)  # t = 1.0 ... 1.15
    # 0.15 s left: RUNNING at 1.00, 1.05, 1.10, FAILURE at 1.15 (elapsed 0.15 + 0.05 spent)
    assert [r["Budget"] for r in rows] == [R, R, R, F]
    assert node.feedback_message == "timed out after 0.20 s over 2 attempts"
    updates = work.updates
    node.tick_once()  # entered again with nothing left: fails, the child is not ticked
    assert node.status == F and work.updates == updates
    assert "none left" in node.feedback_message and node.expirations == 2
    node.reset_budget()
    node.tick_once()
    assert node.status == R and work.updates == updates + 1


def test_sim_timeout_without_carry_over_restarts_its_budget() -> None:
    clock = Clock()
    work = Scripted("Work", [R])
    node = SimTimeout("Wait", work, duration=0.1, clock=clock)
    for _ in range(2):  # each activation gets the full 0.1 s: R, R, F
        assert [r["Wait"] for r in table(node, clock, 3, dt=0.06)] == [R, R, F]
