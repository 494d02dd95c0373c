"""Run the mission tree on the fakes and record what every node did at every tick."""

from __future__ import annotations

from dataclasses import dataclass, field

import py_trees
from py_trees.common import Status
from tree_fakes import Fakes

from behaviours.common import reset_blackboard
from behaviours.play_motion import PlayMotion
from behaviours.servo_step import ServoStep
from behaviours.set_hand import SetHand
from trees.config import TreeConfig
from trees.mission import build_mission_tree
from trees.report import statuses
from trees.runner import MissionOutcome, run_tree

COMMANDING = (ServoStep, PlayMotion, SetHand)


@dataclass
class Record:
    outcome: MissionOutcome
    root: py_trees.behaviour.Behaviour
    rows: list[dict[str, Status]] = field(default_factory=list)  # every node, every tick
    times: list[float] = field(default_factory=list)  # [s] sim time of each tick
    unsafe_ticks: list[int] = field(default_factory=list)  # robot moving, no commander

    def phases(self) -> list[tuple[tuple[str, ...], int]]:
        """Consecutive ticks with the same set of RUNNING leaves, as (leaves, ticks)."""
        out: list[tuple[tuple[str, ...], int]] = []
        leaves = {n.name for n in self.root.iterate() if not n.children}
        for row in self.rows:
            running = tuple(
                sorted(k for k, v in row.items() if k in leaves and v == Status.RUNNING)
            )
            if out and out[-1][0] == running:
                out[-1] = (running, out[-1][1] + 1)
            else:
                out.append((running, 1))
        return out

    def first_tick(self, name: str, status: Status) -> int:
        return next(i for i, row in enumerate(self.rows) if row[name] == status)


def run_mission(fakes: Fakes, config: TreeConfig | None = None, max_time: float = 120.0) -> Record:
    reset_blackboard()
    # default: the watched delivery (the fakes keep the box and the hand in view)
    cfg = config or TreeConfig(watch_grasp_while_delivering=True)
    root = build_mission_tree(fakes.modules(), cfg)
    root.setup_with_descendants()
    commanders = [n for n in root.iterate() if isinstance(n, COMMANDING)]
    rows: list[dict[str, Status]] = []
    times: list[float] = []
    unsafe: list[int] = []

    def on_tick(tree: py_trees.behaviour.Behaviour, ticks: int) -> None:
        rows.append(statuses(tree))
        times.append(fakes.robot.time)
        if not any(n.status == Status.RUNNING for n in commanders) and not fakes.robot.is_stopped():
            unsafe.append(ticks - 1)

    outcome = run_tree(root, fakes.robot, cfg.tick_rate_hz, max_time, on_tick)
    return Record(outcome, root, rows, times, unsafe)
